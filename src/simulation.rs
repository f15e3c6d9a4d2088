//! The simulation runs: a scenario's simulator with its pan–tilt camera as the source,
//! the PTZ pipeline configured by the scenario's `[slam]` table, the runner, and Monte
//! Carlo over seeds.

use nalgebra::Matrix3;
use serde::Serialize;
use vslam_eval::{MonteCarloResult, RunOptions, RunResult};
use vslam_map::{Slam, StepSource};
use vslam_sim::{FrontEndStats, ImageSource, Overlay, Scenario, SimSource, Simulator};
use vslam_vision::FrontEndOptions;

use crate::{Error, PtzSlam};

/// What `summary.json` says about a simulation run besides its summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimInfo {
    /// The scenario's seed.
    pub seed: u64,
    /// What the image front end did, for a run from rendered images.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub front_end: Option<FrontEndStats>,
}

/// A run from rendered images: the run, what the front end did, and its pictures.
#[derive(Debug, Clone)]
pub struct ImagesRun {
    /// The run and its evaluation.
    pub result: RunResult,
    /// The front end's counts.
    pub stats: FrontEndStats,
    /// The pictures of the front end's work (every `images.overlay_every` frames).
    pub overlays: Vec<Overlay>,
}

/// The front end on rendered images: the defaults, except that an active-search match
/// needs an NCC of 0.6 instead of 0.8. A landmark's χ² ellipse there is a few pixels wide
/// and holds one corner or none, so the appearance only has to rule out a different
/// structure, while the X-junction's look changes with the angle and distance it is seen
/// from: with 0.8, 45 % of the landmarks searched for were not found (the best candidate
/// in the ellipse scored 0.5–0.8), with 0.6 found twice as many of those, with no wrong
/// match by geometry. Chosen on seeds 0–4 of the default scenario (on the KITTI
/// excerpts 0.6 lowered the share of matches within 2 px, so it is not the default).
pub fn sim_front_end() -> FrontEndOptions {
    let d = FrontEndOptions::default();
    FrontEndOptions {
        matching: vslam_vision::MatchOptions {
            min_score: 0.6,
            ..d.matching
        },
        ..d
    }
}

/// Runs a scenario from rendered images (its `[images]` table, or the defaults), with
/// [`sim_front_end`]'s options; `progress(steps_done)` after every step.
///
/// # Errors
/// As [`setup`], the renderer's and the front end's option errors, and the runner's.
pub fn run_images(scenario: &Scenario, progress: impl FnMut(u64)) -> Result<ImagesRun, Error> {
    let mut source = ImageSource::new(scenario, sim_front_end())?;
    let sim = source.simulator();
    let mut slam = Slam::new(
        *sim.motion_model(),
        *sim.camera(),
        scenario.slam.clone(),
        source.start(),
        Matrix3::zeros(),
    )?;
    let result = vslam_eval::run(&mut slam, &mut source, &RunOptions::default(), progress)?;
    Ok(ImagesRun {
        result,
        stats: source.stats(),
        overlays: source.take_overlays(),
    })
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
