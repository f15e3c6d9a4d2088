//! The pipeline's input and output types: measurements, landmark bookkeeping, and the
//! report of a step.

use nalgebra::{SMatrix, SVector};
use vslam_sensors::SensorError;

use crate::{LandmarkId, MapError};

/// What identifies a feature across observations: a simulated feature id, a barcode, a
/// descriptor's track. It pairs buffered observations for initialization and, with
/// [`Association::Known`](crate::Association::Known), matches observations to landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FeatureId(pub u64);

impl std::fmt::Display for FeatureId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "feature {}", self.0)
    }
}

/// One extracted observation of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement<S, const Z: usize> {
    /// What identifies the feature, if the sensor tells.
    pub feature: Option<FeatureId>,
    /// The sensor's articulation at capture (pan/tilt for the PTZ camera, `()` for a
    /// sensor fixed to the robot).
    pub setting: S,
    /// The measurement.
    pub z: SVector<f64, Z>,
}

/// What the map knows about one landmark besides its estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkInfo {
    /// Its block in the filter.
    pub id: LandmarkId,
    /// The feature it was initialized from.
    pub feature: Option<FeatureId>,
    /// Step at which it entered the map.
    pub created_step: u64,
    /// Last step at which an observation updated it.
    pub last_seen_step: u64,
    /// How many observations updated it.
    pub times_seen: u64,
}

/// A mapped landmark with its estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedLandmark<const L: usize> {
    /// Bookkeeping.
    pub info: LandmarkInfo,
    /// Mean.
    pub mean: SVector<f64, L>,
    /// Marginal covariance.
    pub cov: SMatrix<f64, L, L>,
}

/// Why an observation was not used.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// Index of the observation in the step's input.
    pub index: usize,
    /// The reason.
    pub error: MapError,
}

/// What one step did, assembled from the results of its stages.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepReport {
    /// Step number (1-based after the first call).
    pub step: u64,
    /// Time after the step \[s\].
    pub time: f64,
    /// Buffered views that expired this step (their clones were marginalized).
    pub expired: usize,
    /// Observations that updated a landmark: (index, landmark).
    pub matched: Vec<(usize, LandmarkId)>,
    /// NIS of each matched observation, as it was gated (same order as `matched`): at
    /// the prior for the block update (also when it is iterated), at the estimate after
    /// the earlier observations for the sequential one.
    pub nis: Vec<f64>,
    /// NIS of the step's stacked innovation and its degrees of freedom (for an iterated
    /// update, that of the kept iterate's linearization).
    pub step_nis: Option<(f64, usize)>,
    /// Observations of a mapped landmark that failed the gate: (index, landmark, NIS).
    pub gated_out: Vec<(usize, LandmarkId, f64)>,
    /// Observations put into (or kept waiting in) the buffer.
    pub buffered: Vec<usize>,
    /// Unmatched observations of new features refused because the buffer was full.
    pub buffer_full: Vec<usize>,
    /// Landmarks created: (index of the observation that completed them, landmark).
    pub initialized: Vec<(usize, LandmarkId)>,
    /// Landmarks removed (by `retire.drop_after_gated`, then by the map limit).
    pub removed: Vec<LandmarkId>,
    /// Observations that could not be used at all (NaN, behind the camera, no feature id
    /// under known association, …).
    pub rejected: Vec<Rejection>,
    /// Initializations that failed (other than for too little parallax).
    pub init_failures: Vec<(usize, SensorError)>,
    /// Buffered later views applied to the landmarks initialized in this step (see
    /// [`PastPose::Cloned`](crate::PastPose::Cloned)).
    pub replayed: usize,
    /// Buffered later views that failed the gate when replayed (not applied).
    pub replay_gated: usize,
    /// Relinearizations of the iterated update that lowered its cost and were kept (at
    /// most the configured iterations − 1).
    pub iterations: usize,
    /// The iterated update's MAP cost after its first, plain EKF step and after the last
    /// kept iterate; `None` without iterations or when the cost could not be formed.
    pub iterated_cost: Option<(f64, f64)>,
    /// An update the filter refused (state unchanged by it), or the release of the held
    /// odometry parameters after it (the plain update then stands).
    pub update_error: Option<MapError>,
    /// Filter updates the step's matched observations were applied in: 1 for one stacked
    /// update, one per observation for the sequential update, and more than 1 for a block
    /// the estimator's precision guard refused whole, applied in halves (see
    /// [`UpdateConfig`](crate::UpdateConfig)); 0 without an update.
    pub update_parts: usize,
    /// The step looked like an odometry failure and the pose covariance was inflated.
    pub fault_suspected: bool,
    /// A suspected fault is still open after the step (see
    /// [`Recovery`](crate::Recovery)): the step initialized no landmark and buffered no
    /// view, so its unmatched observations were not used.
    pub fault_open: bool,
    /// The motion model's odometry parameters were held through the step's update, after a
    /// suspected fault (see
    /// [`FaultRecovery::calibration_hold_s`](crate::FaultRecovery::calibration_hold_s)).
    pub parameters_held: bool,
    /// Hypotheses the consensus test tried (0: it did not run; see
    /// [`ConsensusConfig`](crate::ConsensusConfig)).
    pub consensus_hypotheses: usize,
    /// Matched observations it held out of the step's first update.
    pub consensus_held_out: usize,
    /// Of those, the ones that passed the gate after that update and were applied (they
    /// are in [`matched`](Self::matched); the others are in
    /// [`gated_out`](Self::gated_out)).
    pub consensus_rescued: usize,
    /// Observations (indices) of mapped landmarks outside the open local area (compressed
    /// mode, [`CompressedConfig`](crate::CompressedConfig)): not used, not buffered.
    pub outside_area: Vec<usize>,
    /// Observations (indices) of mapped landmarks that passed the gate but were left out
    /// by the step's budget ([`SlamConfig::max_updates`](crate::SlamConfig::max_updates)):
    /// not used, not buffered.
    pub over_budget: Vec<usize>,
    /// Whether the step began with a global update (compressed mode: the robot had left
    /// its area).
    pub global_update: bool,
}
