//! Fuzzes the scenario reader `Scenario::from_toml_str` (TOML parse and validation) on
//! arbitrary text.
//!
//! It may refuse the input with an error, never panic. A scenario it accepts must
//! validate again, write itself back as TOML (`to_toml_string`) and read back equal; and
//! when its world is small (at most 200 landmarks, so that one run stays fast) the world
//! must build from it and its simulator (`Simulator::ptz`) must run its first steps (or
//! refuse with an error) with finite times and poses.

#![no_main]

use libfuzzer_sys::fuzz_target;
use vslam_sim::scenario::WorldConfig;
use vslam_sim::{Scenario, Simulator, world_from_config};

/// The most landmarks a world may have for the target to build it and simulate.
const MAX_LANDMARKS: f64 = 200.0;
/// Steps simulated of an accepted scenario.
const STEPS: usize = 5;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scenario) = Scenario::from_toml_str(text) else {
        return;
    };
    scenario.validate().expect("an accepted scenario validates");
    assert!(scenario.step_count() >= 1);
    let written = scenario
        .to_toml_string()
        .expect("an accepted scenario writes as TOML");
    let back = Scenario::from_toml_str(&written)
        .unwrap_or_else(|e| panic!("the written scenario reads back: {e}\n{written}"));
    assert_eq!(back, scenario, "TOML round trip\n{written}");

    if !(landmark_bound(&scenario.world) <= MAX_LANDMARKS) {
        return;
    }
    if let Ok(world) = world_from_config(&scenario.world, scenario.seed) {
        assert!(!world.landmarks.is_empty());
        for l in &world.landmarks {
            assert!(l.position.iter().all(|v| v.is_finite()), "{:?}", l.position);
        }
    }
    let Ok(mut sim) = Simulator::ptz(&scenario) else {
        return;
    };
    for _ in 0..STEPS {
        let Some(step) = sim.next_step() else {
            break;
        };
        assert!(step.t.is_finite() && step.dt.is_finite() && step.dt >= 0.0);
        let p = step.true_pose;
        assert!(
            [p.x, p.y, p.theta].iter().all(|v| v.is_finite()),
            "true pose {p:?} at step {}",
            step.index
        );
    }
});

/// An upper bound of the number of landmarks the world config makes (NaN if unknown).
fn landmark_bound(world: &WorldConfig) -> f64 {
    match world {
        WorldConfig::Random(f) => f64::from(f.count),
        WorldConfig::Room(r) => match (r.per_wall, r.spacing) {
            (Some(n), _) => 4.0 * f64::from(n),
            (None, Some(s)) => 2.0 * (r.width.abs() + r.depth.abs()) / s + 4.0,
            (None, None) => 4.0,
        },
    }
}
