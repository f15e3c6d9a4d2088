//! The facade's error type: which crate refused what, each cause once.

/// What went wrong in a run wired by the facade.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scenario or the simulator refused something.
    #[error("simulation")]
    Sim(#[from] vslam_sim::SimError),
    /// The pipeline refused its configuration or a step.
    #[error("pipeline")]
    Map(#[from] vslam_map::MapError),
    /// The run or its outputs failed.
    #[error("run")]
    Eval(#[from] vslam_eval::EvalError),
    /// The data set could not be read or started.
    #[error("data set")]
    Dataset(#[from] vslam_datasets::DatasetError),
    /// A model refused its parameters.
    #[error("model")]
    Sensor(#[from] vslam_sensors::SensorError),
    /// An option of a run is out of range.
    #[error("invalid option {name} = {value}: {reason}")]
    InvalidOption {
        /// The option, as a dotted key (`slam.init.min_parallax_deg`).
        name: String,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// A scenario asks for what this entry point cannot do (the message says which
    /// one can).
    #[error("{0}")]
    Unsupported(&'static str),
    /// A file or folder could not be written.
    #[error("{path}")]
    Io {
        /// The file or folder.
        path: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// An options file could not be read as options.
    #[error("{path}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    OptionsFile {
        /// The file.
        path: String,
        /// The line of the problem, where known.
        line: Option<usize>,
        /// What was wrong (the key, for an unknown or missing one).
        message: String,
    },
}

impl Error {
    /// An I/O error at `path`.
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.display().to_string(),
            source,
        }
    }
}
