//! The evaluation crate's error type: which file, which step, which input.

use std::path::PathBuf;

use vslam_map::MapError;
use vslam_sensors::SensorError;

/// Everything that can go wrong running, measuring or writing out a run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Reading or writing a file failed.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Drawing a figure failed.
    #[error("{}: drawing failed: {message}", path.display())]
    Plot {
        /// The figure file.
        path: PathBuf,
        /// The plotting library's message.
        message: String,
    },
    /// Serializing to JSON failed.
    #[error("{}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: serde_json::Error,
    },
    /// Input data for metrics or figures is inconsistent (e.g. runs of different length).
    #[error("invalid input: {reason}")]
    InvalidInput {
        /// What was wrong.
        reason: String,
    },
    /// A count given from outside is over the limit the crate accepts (e.g. more Monte
    /// Carlo runs than [`crate::MAX_MONTE_CARLO_RUNS`]); refused before any work.
    #[error("{what} = {value} is over the limit of {limit}")]
    OverLimit {
        /// What was counted (`runs`).
        what: &'static str,
        /// The count given (for an iterator that did not tell its length, the first
        /// count past the limit).
        value: u128,
        /// The largest count accepted.
        limit: u128,
    },
    /// The pipeline refused a step's control or time step.
    #[error("step {step} (t = {t} s)")]
    Step {
        /// The step's number (0-based) in the run.
        step: u64,
        /// Its time \[s\].
        t: f64,
        /// What the pipeline said.
        #[source]
        source: MapError,
    },
    /// The source could not give its next step.
    #[error("source, after step {step}")]
    Source {
        /// Steps given before.
        step: u64,
        /// The source's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A model refused its input.
    #[error("model")]
    Sensor(#[from] SensorError),
}

impl EvalError {
    /// An [`EvalError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
