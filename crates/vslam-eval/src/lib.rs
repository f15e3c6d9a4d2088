//! Evaluation for vslam: one runner loop ([`run`]) that drives any pipeline
//! ([`vslam_map::Slam`]) from any source of steps ([`vslam_map::StepSource`]) — the
//! simulation, MRCLAM, a user's own sensor — and what it produces: per-step records,
//! metrics (ATE, aligned ATE, NEES, NIS, landmark RMSE, fault recovery), one typed
//! [`Summary`], the output files (`summary.json`, `steps.csv`, `map.csv`, TUM
//! trajectories), SVG figures, and Monte Carlo over seeds.
//!
//! The crate knows no particular source or sensor: metrics, files and figures take plain
//! records, so anything that fills [`StepRecord`]s can use them.
//!
//! # Example: dead reckoning, evaluated
//! ```
//! use nalgebra::Matrix3;
//! use vslam_eval::{StepRecord, metrics::position_error};
//! use vslam_geometry::Pose2;
//! let r = StepRecord {
//!     t: 1.0, truth: Pose2::identity(), odometry: Pose2::new(0.3, 0.4, 0.0),
//!     estimate: Pose2::new(0.0, 0.1, 0.0), estimate_cov: Matrix3::identity(),
//!     nis: None, nis_dof: 0, landmarks_mapped: 0, step_seconds: 0.0,
//! };
//! assert!((position_error(&r.truth, &r.odometry) - 0.5).abs() < 1e-12);
//! ```

mod align;
mod error;
pub mod figures;
pub mod metrics;
mod montecarlo;
pub mod output;
mod runner;
mod summary;
mod undefined;

pub use align::{aligned_ate_rmse, ate_rmse, best_fit_se2};
pub use error::EvalError;
pub use metrics::{
    EstimatedLandmark, LandmarkError, MonteCarloNees, NeesBand, StepErrors, StepNis, StepRecord,
    heading_error, landmark_errors, landmark_rmse, monte_carlo_nees, position_error, robot_nees,
    step_errors, step_nis,
};
pub use montecarlo::{
    MAX_MONTE_CARLO_RUNS, MonteCarloResult, MonteCarloRun, MonteCarloSummary, monte_carlo,
};
pub use output::{SummaryFile, Track, tum, write_json, write_run_outputs};
pub use runner::{FaultOutcome, RunOptions, RunResult, recovery, run};
pub use summary::{ObservationCounts, RunTotals, Summary};
