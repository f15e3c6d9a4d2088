//! Hostile scenarios (issue 17): limits on what a run may cost, faults outside the run,
//! pairs of the wrong length, a true path that leaves the world, endless files, and the
//! camera outage; each refused with an error naming the key (or file) and the limit.

mod common;

use common::{edited, parse_err, run};
use vslam_sim::scenario::{FaultConfig, WorldConfig};
use vslam_sim::{Scenario, SimError, Simulator};

/// The limits of issue 17's reproducers: each value used to be accepted and gave a run
/// that never ends; now each is an error naming the key and the limit, before any work.
#[test]
fn runs_that_would_never_end_are_refused_naming_the_key_and_the_limit() {
    for (old, new, key, limit) in [
        (
            "duration = 120.0\n",
            "duration = 1e7\n",
            "duration",
            "1000000 steps",
        ),
        (
            "duration = 120.0\n",
            "steps = 100000000\n",
            "steps",
            "1000000 steps",
        ),
        (
            "spacing = 0.5\n",
            "per_wall = 100000\n",
            "world.per_wall",
            "100000 landmarks",
        ),
        (
            "spacing = 0.5\n",
            "spacing = 1e-4\n",
            "world.spacing",
            "limit of 100000",
        ),
    ] {
        let err = parse_err(&edited(old, new));
        assert_eq!(err.key(), Some(key), "{new}: {err}");
        assert!(err.to_string().contains(limit), "{new}: {err}");
    }
    let mut s = Scenario::default_scenario();
    s.world = WorldConfig::Random(vslam_sim::scenario::RandomFieldConfig {
        count: 10_000_000,
        x: [-2.0, 8.0],
        y: [-2.0, 6.0],
        z: [0.0, 2.0],
    });
    let err = s.validate().unwrap_err();
    assert_eq!(err.key(), Some("world.count"), "{err}");
    assert!(err.to_string().contains("100000"), "{err}");
    // Within the world's limit, but an unbounded map of 20 000 landmarks would need a
    // 29 GB covariance: refused unless the map is bounded.
    let WorldConfig::Random(field) = &mut s.world else {
        unreachable!()
    };
    field.count = 20_000;
    let err = s.validate().unwrap_err();
    assert_eq!(err.key(), Some("slam.retire.map_limit"), "{err}");
    assert!(err.to_string().contains("10000"), "{err}");
    s.slam.retire.map_limit = Some(vslam_map::MapLimit {
        max_landmarks: std::num::NonZeroUsize::new(200).unwrap(),
        rule: Default::default(),
    });
    s.validate().unwrap();
}

/// A fault that ends after the run could never be recovered from (it was reported as
/// never recovered); an outage must last.
#[test]
fn faults_outside_the_run_are_refused() {
    let err = parse_err(&edited("at = 75.0\n", "at = 130.0\n"));
    assert_eq!(err.key(), Some("faults[1].at"), "{err}");
    let err = parse_err(&edited("at = 75.0\n", "at = 119.5\n"));
    assert_eq!(err.key(), Some("faults[1].duration"), "{err}");
    assert!(err.to_string().contains("ends at 120.5 s"), "{err}");
    let outage = "[[faults]]\nkind = \"outage\"\nat = 50.0\nduration = 10.0\n\n[camera]\n";
    let s = Scenario::from_toml_str(&edited("[camera]\n", outage)).unwrap();
    assert!(matches!(s.faults[2], FaultConfig::Outage(_)));
    let err = parse_err(&edited("[camera]\n", &outage.replace("10.0", "0.0")));
    assert_eq!(err.key(), Some("faults[2].duration"), "{err}");
}

/// `[f64; 2]` used to take the first two numbers of a longer array: a third waypoint
/// coordinate was silently dropped.
#[test]
fn pairs_of_the_wrong_length_are_refused_naming_the_key() {
    for (old, new, key) in [
        (
            "waypoints = [[0.0, 0.0], ",
            "waypoints = [[0.0, 0.0, 1.0], ",
            "trajectory.waypoints",
        ),
        (
            "waypoints = [[0.0, 0.0], ",
            "waypoints = [[0.0], ",
            "trajectory.waypoints",
        ),
        // The world table is read as a whole (it is tagged by `kind`): named by its header.
        (
            "center = [3.0, 2.0]\n",
            "center = [3.0, 2.0, 1.0]\n",
            "world",
        ),
    ] {
        let err = parse_err(&edited(old, new));
        assert_eq!(err.key(), Some(key), "{new}: {err}");
        assert!(err.to_string().contains("expected 2"), "{err}");
    }
}

/// A lift that carries the robot through a wall (out of the room) is refused when the
/// scenario is read, naming the fault.
#[test]
fn a_lift_out_of_the_room_is_refused() {
    // At 75 s the robot is near (5.9, 0.4); the room ends at x = 8.
    let err = parse_err(&edited("dx = 0.3\n", "dx = 3.0\n"));
    assert!(matches!(err, SimError::InvalidWorld { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains("faults[1] (lift)") && text.contains("t = 75."),
        "{text}"
    );
    // Three metres the other way stays inside.
    Scenario::from_toml_str(&edited("dx = 0.3\n", "dx = -3.0\n")).unwrap();
}

/// A scenario file is read up to a limit: an endless file is an error, not an abort.
#[test]
fn endless_and_wrong_scenario_files_are_clear_errors() {
    if std::path::Path::new("/dev/zero").exists() {
        let err = Scenario::load("/dev/zero").unwrap_err();
        assert!(matches!(err, SimError::TooLarge { .. }), "{err:?}");
        assert!(err.to_string().contains("/dev/zero"), "{err}");
    }
    let err = Scenario::load(std::env::temp_dir()).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }), "{err:?}");
}

/// An outage blanks the camera over its interval (and only there), while the robot moves
/// and the odometry reports; its recovery is reported like a slip's or a lift's.
#[test]
fn an_outage_blanks_the_camera_and_is_reported() {
    let mut s = Scenario::default_scenario().cut_to(30.0);
    s.faults = vec![FaultConfig::Outage(vslam_sim::scenario::OutageConfig {
        at: 10.0,
        duration: 5.0,
    })];
    s.validate().unwrap();
    for step in Simulator::ptz(&s).unwrap() {
        let blind = step.t > 10.0 + 1e-9 && step.t <= 15.0 + 1e-9;
        assert_eq!(step.observations.is_empty(), blind, "t = {}", step.t);
        assert_eq!(step.fault.is_some(), blind, "t = {}", step.t);
        if blind {
            assert!(
                step.true_velocity.v > 0.0,
                "the robot moves on at t = {}",
                step.t
            );
        }
    }
    let r = run(&s);
    assert_eq!(r.summary.faults.len(), 1);
    let f = &r.summary.faults[0];
    assert_eq!(f.kind, "outage");
    assert_eq!((f.start_s, f.end_s), (10.0, 15.0));
    assert!(f.recovered_after_s.is_some(), "{f:?}");
}
