//! The map crate's error type.

use vslam_ekf::EkfError;

use crate::LandmarkId;
use vslam_sensors::SensorError;

/// What went wrong in map management or the pipeline.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// The estimator refused an operation (it is unchanged).
    #[error("estimator")]
    Ekf(#[from] EkfError),
    /// A sensor or motion model refused its input.
    #[error("model")]
    Sensor(#[from] SensorError),
    /// A configuration value is out of range.
    #[error("invalid configuration {name} = {value}: {reason}")]
    InvalidConfig {
        /// The field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// No landmark with this id is in the map.
    #[error("unknown landmark {0}")]
    UnknownLandmark(LandmarkId),
    /// A model returned a result of the wrong shape (for example an inverse model with
    /// fewer Jacobians than views): a bug in that model, refused rather than indexed.
    #[error("model output {what}: {got} given, {expected} expected")]
    ModelOutput {
        /// Which output.
        what: &'static str,
        /// How many the pipeline needs.
        expected: usize,
        /// How many the model gave.
        got: usize,
    },
    /// An observation without a [`FeatureId`](crate::FeatureId) where one is needed: with
    /// known association (nothing to match it by), or for a two-view model (nothing to
    /// pair its views by). It is rejected; it never becomes a landmark of its own.
    #[error(
        "observation {index} has no feature id, which known association and two-view initialization need"
    )]
    NoFeatureId {
        /// The observation's index in the step's input.
        index: usize,
    },
}
