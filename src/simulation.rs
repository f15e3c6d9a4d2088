//! The simulation runs: a scenario's simulator with its pan–tilt camera as the source,
//! the PTZ pipeline configured by the scenario's `[slam]` table, the runner, and Monte
//! Carlo over seeds.

use nalgebra::{Matrix3, SMatrix, SVector};
use serde::Serialize;
use vslam_eval::{MonteCarloResult, RunOptions, RunResult};
use vslam_geometry::PanTilt;
use vslam_map::{Slam, StepSource};
use vslam_sensors::{CalibratedUnicycle, InverseModel, PtzCamera, PtzInverseDepth, Unicycle};
use vslam_sim::scenario::{LandmarkModel, OdometryNoiseConfig};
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
    /// What the filter learned of the odometry, for a run with `[calibration]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<LearnedCalibration>,
    /// The filter's landmark model (written only when it is not the default point).
    #[serde(skip_serializing_if = "LandmarkModel::is_point")]
    pub landmark_model: LandmarkModel,
}

/// One calibration state at the end of a run: the estimate, its σ, and the simulated
/// truth (the scenario's `[odometry]` error).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LearnedValue {
    /// The final estimate.
    pub estimate: f64,
    /// Its standard deviation.
    pub sigma: f64,
    /// The simulated truth.
    pub truth: f64,
}

/// The odometry calibration the filter ended with ([`vslam_sensors::CalibratedUnicycle`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LearnedCalibration {
    /// s_v: true forward velocity over reported.
    pub scale_v: LearnedValue,
    /// s_ω: true turn rate over reported.
    pub scale_omega: LearnedValue,
    /// b_ω \[rad/s\].
    pub bias_omega: LearnedValue,
}

impl LearnedCalibration {
    fn of(x: &SVector<f64, 6>, p: &SMatrix<f64, 6, 6>, odometry: &OdometryNoiseConfig) -> Self {
        let learned = crate::mrclam::LearnedOdometry::of(x, p);
        let value = |e: crate::mrclam::Estimate, truth: f64| LearnedValue {
            estimate: e.estimate,
            sigma: e.sigma,
            truth,
        };
        Self {
            scale_v: value(learned.scale_v, odometry.scale_v),
            scale_omega: value(learned.scale_omega, odometry.scale_omega),
            bias_omega: value(learned.bias_omega, odometry.bias_omega),
        }
    }
}

/// A simulation run: its result and, with `[calibration]`, what the filter learned.
#[derive(Debug, Clone)]
pub struct SimRun {
    /// The run and its evaluation.
    pub result: RunResult,
    /// The learned odometry calibration (runs with `[calibration]`).
    pub calibration: Option<LearnedCalibration>,
}

/// Runs the PTZ pipeline over `source` with the scenario's `[slam]` configuration, the
/// simulator's odometry model and camera, from the exactly known start; with
/// `[calibration]` the robot state carries the odometry's scales and bias, and
/// `landmark_model` chooses the landmarks' form.
fn run_source<S>(
    scenario: &Scenario,
    motion: Unicycle,
    camera: PtzCamera,
    source: &mut S,
    progress: impl FnMut(u64),
) -> Result<SimRun, Error>
where
    S: StepSource<PanTilt, 2, 2>,
{
    match scenario.landmark_model {
        LandmarkModel::Point => run_sensor(scenario, motion, camera, source, progress),
        LandmarkModel::InverseDepth => {
            let sensor = PtzInverseDepth::new(camera);
            run_sensor(scenario, motion, sensor, source, progress)
        }
    }
}

/// [`run_source`] with the observation model `sensor` (its landmark of `L` states).
fn run_sensor<O, S, const L: usize>(
    scenario: &Scenario,
    motion: Unicycle,
    sensor: O,
    source: &mut S,
    progress: impl FnMut(u64),
) -> Result<SimRun, Error>
where
    O: InverseModel<2, L, Setting = PanTilt>,
    S: StepSource<PanTilt, 2, 2>,
{
    let start = source.start();
    let options = RunOptions::default();
    match &scenario.calibration {
        None => {
            let config = scenario.slam.clone();
            let mut slam = Slam::new(motion, sensor, config, start, Matrix3::zeros())?;
            let result = vslam_eval::run(&mut slam, source, &options, progress)?;
            Ok(SimRun {
                result,
                calibration: None,
            })
        }
        Some(c) => {
            let model = CalibratedUnicycle::new(motion, c.walk)?;
            let (x0, p0) = c.prior.start(&start)?;
            let mut slam = Slam::new(model, sensor, scenario.slam.clone(), x0, p0)?;
            let result = vslam_eval::run(&mut slam, source, &options, progress)?;
            let calibration = Some(LearnedCalibration::of(
                &slam.robot_state(),
                &slam.robot_covariance(),
                &scenario.odometry,
            ));
            Ok(SimRun {
                result,
                calibration,
            })
        }
    }
}

/// A run from rendered images: the run, what the front end did, and its pictures.
#[derive(Debug, Clone)]
pub struct ImagesRun {
    /// The run and its evaluation.
    pub result: RunResult,
    /// The learned odometry calibration (runs with `[calibration]`).
    pub calibration: Option<LearnedCalibration>,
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
    let (motion, camera) = (*sim.motion_model(), *sim.camera());
    let run = run_source(scenario, motion, camera, &mut source, progress)?;
    Ok(ImagesRun {
        result: run.result,
        calibration: run.calibration,
        stats: source.stats(),
        overlays: source.take_overlays(),
    })
}

/// The pipeline and the source of a scenario: the simulator's camera and odometry model
/// (as the estimator should use them), the scenario's `[slam]` configuration, and the
/// estimate starting at the true start pose, known exactly. The pipeline's robot state
/// is the pose alone.
///
/// # Errors
/// The scenario's and the pipeline's validation errors; [`Error::Unsupported`] for a
/// scenario with a `[calibration]` table (its robot state is larger) or inverse-depth
/// landmarks (`landmark_model`): [`run_calibrated`] runs those.
pub fn setup(scenario: &Scenario) -> Result<(PtzSlam, SimSource<vslam_sim::PtzSensing, 2>), Error> {
    if scenario.calibration.is_some() {
        return Err(Error::Unsupported(
            "simulation::setup builds the pose-only pipeline; a scenario with [calibration] \
             runs through simulation::run or run_calibrated",
        ));
    }
    if scenario.landmark_model != LandmarkModel::Point {
        return Err(Error::Unsupported(
            "simulation::setup builds the pipeline over Euclidean points; a scenario with \
             landmark_model = \"inverse_depth\" runs through simulation::run or run_calibrated",
        ));
    }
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
    Ok(run_calibrated(scenario, progress)?.result)
}

/// Runs a scenario as [`run`] does, and returns with the run what the filter learned of
/// the odometry when the scenario has a `[calibration]` table.
///
/// ```
/// use vslam::sim::Scenario;
/// let text = Scenario::default_toml()
///     .replace("duration = 120.0", "duration = 30.0")
///     .replace("at = 30.0", "at = 12.0")
///     .replace("at = 75.0", "at = 20.0")
///     .replace("scale_v = 1.0", "scale_v = 1.05")
///     + "[calibration]\n";
/// let run = vslam::simulation::run_calibrated(&Scenario::from_toml_str(&text)?, |_| {})?;
/// let s_v = run.calibration.unwrap().scale_v;
/// assert_eq!(s_v.truth, 1.05);
/// assert!(s_v.sigma < 0.1, "the prior's 10 % shrinks: σ {}", s_v.sigma);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// As [`run`].
pub fn run_calibrated(scenario: &Scenario, progress: impl FnMut(u64)) -> Result<SimRun, Error> {
    let mut source = SimSource::new(Simulator::ptz(scenario)?);
    let sim = source.simulator();
    let (motion, camera) = (*sim.motion_model(), *sim.camera());
    run_source(scenario, motion, camera, &mut source, progress)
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
    Ok(monte_carlo_calibrated(scenario, first_seed, runs, progress)?.result)
}

/// A Monte Carlo run and, for a scenario with `[calibration]`, what each run learned of
/// the odometry (in seed order; empty otherwise).
#[derive(Debug, Clone)]
pub struct CalibratedMonteCarlo {
    /// The runs and their NEES.
    pub result: MonteCarloResult,
    /// Each run's learned calibration.
    pub calibration: Vec<LearnedCalibration>,
}

/// [`monte_carlo`], keeping what each run learned of the odometry.
///
/// # Errors
/// As [`monte_carlo`].
pub fn monte_carlo_calibrated(
    scenario: &Scenario,
    first_seed: u64,
    runs: u64,
    progress: impl FnMut(usize),
) -> Result<CalibratedMonteCarlo, Error> {
    let seeds = (0..runs).map(|k| first_seed.wrapping_add(k));
    let mut calibration = Vec::new();
    let result = vslam_eval::monte_carlo(
        seeds,
        |seed| {
            let mut s = scenario.clone();
            s.seed = seed;
            let run = run_calibrated(&s, |_| {})?;
            calibration.extend(run.calibration);
            Ok::<_, Error>(run.result)
        },
        progress,
    )?;
    Ok(CalibratedMonteCarlo {
        result,
        calibration,
    })
}

impl LearnedValue {
    /// Whether the truth lies within `k` σ of the estimate.
    pub fn within(&self, k: f64) -> bool {
        (self.estimate - self.truth).abs() <= k * self.sigma
    }
}
