//! Map management and the SLAM pipeline for vslam (paper §IV.A steps 1, 3, 4):
//!
//! - [`Slam`], generic over the motion model (any robot state whose first three
//!   components are the pose) and the observation/inverse model, whose [`Slam::step`]
//!   runs the stages predict → associate → recover → consensus (off by default) → update
//!   → retire → initialize and returns a [`StepReport`];
//! - one configuration, [`SlamConfig`], with one small serde type per stage;
//! - a bounded [`FeatureBuffer`] of unmatched observations with the pose (estimate or
//!   state clone) at which each was seen;
//! - data association by identity, by nearest neighbour under the Mahalanobis gate, or by
//!   joint compatibility ([`association`]);
//! - delayed initialization through any [`InverseModel`](vslam_sensors::InverseModel), in
//!   the paper's form or the consistent cloned-pose form ([`PastPose`]), an optional bound
//!   on the number of landmarks ([`MapLimit`]), odometry-failure recovery
//!   ([`FaultRecovery`]), observability-constrained Jacobians ([`Jacobians`]), and the
//!   compressed EKF's local areas ([`CompressedConfig`]).
//!
//! The stages live in `src/stages/`; the filter, the unobservable directions and the
//! landmark bookkeeping are changed only by the state's own operations (`src/state.rs`),
//! so they cannot drift apart. See [`Slam`] for an example.

mod area;
pub mod association;
mod buffer;
mod config;
mod consensus;
mod error;
mod gauge;
mod linearize;
pub mod prediction;
mod report;
mod slam;
pub mod source;
mod stages;
mod state;

pub use area::CompressedConfig;
pub use buffer::{BufferConfig, BufferedObservation, FeatureBuffer, LaterView};
pub use config::{
    Association, FaultRecovery, InitConfig, Jacobians, MAX_THREADS, MapLimit, NisAlarm, PastPose,
    Recovery, RemovalRule, RetireConfig, SlamConfig, UpdateConfig,
};
pub use consensus::ConsensusConfig;
pub use error::MapError;
pub use prediction::{PredictedObservation, Predictor, StepPredictor};
pub use report::{FeatureId, LandmarkInfo, MappedLandmark, Measurement, Rejection, StepReport};
pub use slam::Slam;
pub use source::{Event, Feedback, SourceStep, StepSource, World, WorldLandmark};

/// A landmark's handle: the id of its block in the estimator.
pub type LandmarkId = vslam_ekf::BlockId;
