//! A worked example of extending vslam with a sensor of your own, in its own crate using
//! only the public APIs: [`RangeBearingElevation`] (in `model.rs`, 125 lines of
//! code) measures the range, bearing and elevation of 3-D point landmarks from a sensor
//! at a fixed height on a planar robot. Its Jacobians are proven by one line each in
//! `tests/jacobians.rs`; [`run`] drives it through the simulator (any observation model
//! fixed to the robot is a simulated sensor through `vslam_sim::FixedSensing`), the
//! pipeline and the runner, and writes every output the built-in runs write.
//!
//! ```no_run
//! let scenario = vslam_sim::Scenario::default_scenario();
//! let result = custom_sensor::run(&scenario, Some(std::path::Path::new("out/custom-sensor")))?;
//! assert!(result.summary.ate_estimate_m < result.summary.ate_odometry_m);
//! # Ok::<(), anyhow::Error>(())
//! ```

mod model;

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use vslam_eval::{RunOptions, RunResult, write_run_outputs};
use vslam_map::{Slam, StepSource};
use vslam_sensors::Unicycle;
use vslam_sim::{FixedSensing, Scenario, SimSource, Simulator};

pub use model::RangeBearingElevation;

/// The sensor of the example: 0.5 m above the floor, σ = 5 cm in range and 0.01 rad in
/// bearing and elevation, landmarks within 6 m.
pub fn sensor() -> RangeBearingElevation {
    RangeBearingElevation {
        height: 0.5,
        sigma: Vector3::new(0.05, 0.01, 0.01),
        max_range: 6.0,
    }
}

/// What `summary.json` says about the run besides its summary.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Info {
    /// The scenario's seed.
    pub seed: u64,
    /// The sensor's name.
    pub sensor: &'static str,
}

/// Runs the scenario's world, trajectory, odometry and faults with [`sensor`] instead of
/// its camera, the pipeline configured by its `[slam]` table, and writes every output
/// into `out` if given.
///
/// # Errors
/// The scenario's, the pipeline's and the runner's errors, and failures to write.
pub fn run(scenario: &Scenario, out: Option<&Path>) -> anyhow::Result<RunResult> {
    let sensor = sensor();
    let sensing = FixedSensing::new(sensor, sensor.max_range);
    let mut source = SimSource::new(Simulator::new(scenario, sensing)?);
    let motion: Unicycle = *source.simulator().motion_model();
    let mut slam: Slam<Unicycle, RangeBearingElevation, 3, 2, 3, 3> = Slam::new(
        motion,
        sensor,
        scenario.slam.clone(),
        source.start(),
        Matrix3::zeros(),
    )?;
    let result = vslam_eval::run(&mut slam, &mut source, &RunOptions::default(), |_| {})?;
    if let Some(dir) = out {
        let info = Info {
            seed: scenario.seed,
            sensor: "range-bearing-elevation",
        };
        write_run_outputs(dir, &result, &info)?;
    }
    Ok(result)
}
