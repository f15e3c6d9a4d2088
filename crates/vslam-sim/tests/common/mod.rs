//! Helpers shared by the scenario tests: the default scenario edited as text, the error of
//! a rejected one, and a scenario's run through the PTZ pipeline it configures.

#![allow(dead_code)] // each test file uses a part

use nalgebra::Matrix3;
use vslam_eval::RunOptions;
use vslam_map::{Slam, StepSource};
use vslam_sim::{Scenario, SimError, SimSource, Simulator};

/// The default scenario with `old` replaced by `new` (which must occur exactly once).
pub fn edited(old: &str, new: &str) -> String {
    let text = Scenario::default_toml();
    assert_eq!(
        text.matches(old).count(),
        1,
        "`{old}` is not unique in the default"
    );
    text.replacen(old, new, 1)
}

/// The error of a scenario text that must be rejected.
pub fn parse_err(text: &str) -> SimError {
    Scenario::from_toml_str(text).expect_err("the scenario should be rejected")
}

/// The scenario's run through the PTZ pipeline it configures (as the `vslam sim` command
/// wires it).
pub fn run(s: &Scenario) -> vslam_eval::RunResult {
    let mut source = SimSource::new(Simulator::ptz(s).unwrap());
    let sim = source.simulator();
    let mut slam = Slam::new(
        *sim.motion_model(),
        *sim.camera(),
        s.slam.clone(),
        source.start(),
        Matrix3::zeros(),
    )
    .unwrap();
    vslam_eval::run(&mut slam, &mut source, &RunOptions::default(), |_| {}).unwrap()
}
