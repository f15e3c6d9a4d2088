//! The simulation runs: a scenario's simulator with its pan–tilt camera as the source,
//! the PTZ pipeline configured by the scenario's `[slam]` table, the runner, and Monte
//! Carlo over seeds.

use nalgebra::Matrix3;
use serde::Serialize;
use vslam_eval::{MonteCarloResult, RunOptions, RunResult};
use vslam_map::{Slam, StepSource};
use vslam_sim::{Scenario, SimSource, Simulator};

use crate::{Error, PtzSlam};

/// What `summary.json` says about a simulation run besides its summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct SimInfo {
    /// The scenario's seed.
    pub seed: u64,
}

/// The pipeline and the source of a scenario: the simulator's camera and odometry model
/// (as the estimator should use them), the scenario's `[slam]` configuration, and the
/// estimate starting at the true start pose, known exactly.
///
/// # Errors
/// The scenario's and the pipeline's validation errors.
pub fn setup(scenario: &Scenario) -> Result<(PtzSlam, SimSource<vslam_sim::PtzSensing, 2>), Error> {
    let source = SimSource::new(Simulator::ptz(scenario)?);
    let sim = source.simulator();
    let slam = Slam::new(
        *sim.motion_model(),
        *sim.camera(),
        scenario.slam.clone(),
        source.start(),
        Matrix3::zeros(),
    )?;
    Ok((slam, source))
}

/// Runs a scenario; `progress(steps_done)` after every step.
///
/// # Errors
/// As [`setup`], and the runner's errors.
pub fn run(scenario: &Scenario, progress: impl FnMut(u64)) -> Result<RunResult, Error> {
    let (mut slam, mut source) = setup(scenario)?;
    Ok(vslam_eval::run(
        &mut slam,
        &mut source,
        &RunOptions::default(),
        progress,
    )?)
}

/// Runs a scenario with the seeds `first_seed, first_seed + 1, …` (`runs` of them) and
/// averages the robot NEES; `progress(runs_done)` after every run.
///
/// # Errors
/// As [`run`], and [`vslam_eval::EvalError::InvalidInput`] for no run.
pub fn monte_carlo(
    scenario: &Scenario,
    first_seed: u64,
    runs: u64,
    progress: impl FnMut(usize),
) -> Result<MonteCarloResult, Error> {
    let seeds = (0..runs).map(|k| first_seed.wrapping_add(k));
    vslam_eval::monte_carlo(
        seeds,
        |seed| {
            let mut s = scenario.clone();
            s.seed = seed;
            run(&s, |_| {})
        },
        progress,
    )
}
