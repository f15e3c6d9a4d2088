//! Simulation for vslam (the reference paper's Section V): worlds of 3-D point landmarks,
//! waypoint trajectories within a Pioneer II's limits, true motion, odometry with Gaussian
//! velocity noise (eq. 5) and slip/lift fault events, a PTZ camera with its field of view,
//! image bounds and pixel noise, pan–tilt schedules, TOML scenarios, metrics (ATE, NEES,
//! NIS, landmark RMSE, Monte Carlo χ² bands), output files and SVG figures.
//!
//! Runs are deterministic for a seed (portable ChaCha8 streams). The crate knows no
//! estimator: its metrics, files and figures take plain per-step records, so a SLAM runner
//! (or a real-data run) fills [`StepRecord`]s and hands them over.
//!
//! # Example: the default scenario, dead reckoning, metrics
//! ```
//! use vslam_sim::{DeadReckoning, Scenario, Simulator, StepRecord, Summary};
//! use nalgebra::Matrix3;
//!
//! let mut scenario = Scenario::default_scenario();
//! scenario.duration = Some(20.0); // a short run
//! let mut sim = Simulator::new(&scenario).unwrap();
//! let mut dead_reckoning = DeadReckoning::new(sim.start_pose());
//! let mut records = Vec::new();
//! while let Some(step) = sim.next_step() {
//!     // Every observation is a landmark id and a pixel inside the image.
//!     for obs in &step.observations {
//!         assert!(sim.world().get(obs.feature_id).is_some());
//!         assert!((0.0..=640.0).contains(&obs.pixel.x) && (0.0..=480.0).contains(&obs.pixel.y));
//!     }
//!     let odometry = dead_reckoning.update(&step.odometry, step.dt).unwrap();
//!     records.push(StepRecord {
//!         t: step.t,
//!         truth: step.true_pose,
//!         odometry,
//!         estimate: odometry, // a SLAM runner puts its estimate here
//!         estimate_cov: Matrix3::identity(),
//!         nis: None,
//!         nis_dof: 0,
//!         landmarks_mapped: 0,
//!         step_seconds: 0.0,
//!     });
//! }
//! assert_eq!(records.len(), 201);
//! let summary = Summary::compute(&records, &[], sim.world()).unwrap();
//! assert_eq!(summary.landmarks_true, 72);
//! assert!(summary.ate_odometry_m > 0.0);
//! ```

mod error;
pub mod figures;
pub mod metrics;
pub mod output;
mod pantilt;
mod rng;
pub mod runner;
pub mod scenario;
mod simulator;

mod trajectory;
mod world;

pub use error::SimError;
pub use figures::TimeSpan;
pub use metrics::{
    EstimatedLandmark, LandmarkError, MonteCarloNees, NeesBand, StepErrors, StepRecord, Summary,
    heading_error, landmark_errors, landmark_rmse, monte_carlo_nees, position_error, robot_nees,
    step_errors,
};
pub use output::{RunOutputs, Track, tum, write_run_outputs};
pub use pantilt::{PanTiltMode, PanTiltSchedule, aim};
pub use runner::{FaultOutcome, MonteCarloResult, PtzSlam, RunResult, monte_carlo, run};
pub use scenario::{InitForm, Scenario, SlamConfig};
pub use simulator::{DeadReckoning, FaultEvent, FaultKind, SimObservation, SimStep, Simulator};

pub use trajectory::{MotionLimits, WaypointController};
pub use world::{World, WorldLandmark};
