//! The simulation crate's error type: what was wrong with which scenario key, world or
//! file.

use std::path::PathBuf;

use vslam_sensors::SensorError;

/// Everything that can go wrong building, running or writing out a simulation.
///
/// Scenario errors name the dotted key (`camera.alpha_u`, `faults[1].at`) they are about.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario has a key that no table of the format knows.
    #[error("unknown key `{key}`{}: expected one of {expected}", line_suffix(*.line))]
    UnknownKey {
        /// Dotted path of the unknown key, e.g. `camera.alpah_u`.
        key: String,
        /// 1-based line of the key in the scenario text, when known.
        line: Option<usize>,
        /// The keys the table accepts, as the TOML parser lists them.
        expected: String,
    },
    /// A required key is missing.
    #[error("missing key `{key}`{}", line_suffix(*.line))]
    MissingKey {
        /// Dotted path of the missing key (its table, then the key).
        key: String,
        /// 1-based line of the table that lacks it, when known.
        line: Option<usize>,
    },
    /// A key has a value outside its valid range.
    #[error("`{key}` = {value}: {reason}")]
    OutOfRange {
        /// Dotted path of the key.
        key: String,
        /// The offending value.
        value: f64,
        /// What the valid range is, e.g. `must be > 0`.
        reason: String,
    },
    /// The scenario is not valid TOML, or a value has the wrong type or length.
    #[error("{}{}: {message}", key.as_ref().map(|k| format!("`{k}`")).unwrap_or_else(|| "syntax".into()), line_suffix(*.line))]
    Syntax {
        /// Dotted path of the key whose value is wrong, when the error is about one.
        key: Option<String>,
        /// 1-based line, when known.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// The scenario could not be written back as TOML.
    #[error("scenario cannot be written as TOML")]
    TomlWrite(#[from] toml::ser::Error),
    /// The world the scenario describes cannot be built (e.g. the start outside the room).
    #[error("invalid world: {reason}")]
    InvalidWorld {
        /// Why.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file is larger than the reader accepts.
    #[error("{}: larger than the limit of {limit} bytes", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The limit \[bytes\].
        limit: u64,
    },
    /// An input the simulation cannot use (the reason says which).
    #[error("invalid input: {reason}")]
    InvalidInput {
        /// What was wrong.
        reason: String,
    },
    /// A sensor model rejected its parameters or input.
    #[error(transparent)]
    Sensor(#[from] SensorError),
    /// The pipeline could not predict what the camera should see (active search).
    #[error("prediction for the image front end")]
    Prediction(#[from] vslam_map::MapError),
    /// The image front end refused an image or an option.
    #[error("image front end")]
    Vision(#[from] vslam_vision::VisionError),
}

fn line_suffix(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

impl SimError {
    /// An [`SimError::OutOfRange`] from its parts.
    pub fn out_of_range(key: impl Into<String>, value: f64, reason: impl Into<String>) -> Self {
        Self::OutOfRange {
            key: key.into(),
            value,
            reason: reason.into(),
        }
    }

    /// An [`SimError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// The dotted scenario key this error is about, if it is about one.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::UnknownKey { key, .. }
            | Self::MissingKey { key, .. }
            | Self::OutOfRange { key, .. } => Some(key),
            Self::Syntax { key, .. } => key.as_deref(),
            _ => None,
        }
    }
}
