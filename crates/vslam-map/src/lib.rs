//! Map management and the SLAM pipeline for vslam (paper §IV.A steps 1, 3, 4):
//!
//! - a bounded [`FeatureBuffer`] of unmatched observations with the pose (estimate or
//!   state clone) at which each was seen;
//! - data association by identity, by nearest neighbour under the Mahalanobis gate, or by
//!   joint compatibility ([`association`]);
//! - delayed two-view initialization through any [`InverseModel`](vslam_sensors::InverseModel),
//!   in the paper's form or the consistent cloned-pose form ([`InitForm`]);
//! - an optional bound on the number of landmarks ([`MapLimit`]);
//! - [`Slam`], generic over the motion and observation models, whose
//!   [`Slam::step`] runs predict → associate → update → manage and returns a [`StepReport`].
//!
//! # Example: range–bearing SLAM on a tiny noise-free world
//! ```
//! use nalgebra::{Matrix3, Vector2};
//! use vslam_geometry::Pose2;
//! use vslam_map::{FeatureId, Measurement, Slam, SlamConfig};
//! use vslam_sensors::{ObservationModel, RangeBearing, Unicycle};
//!
//! let sensor = RangeBearing::new(0.05, 0.01);
//! let mut slam = Slam::new(Unicycle::default(), sensor, SlamConfig::default(), Pose2::identity(), Matrix3::zeros()).unwrap();
//! let world = [Vector2::new(3.0, 1.0), Vector2::new(2.0, -2.0)];
//! let mut truth = Pose2::identity();
//! for _ in 0..20 {
//!     truth = Pose2::new(truth.x + 0.1, truth.y, 0.0);
//!     let obs: Vec<_> = world.iter().enumerate().map(|(k, l)| Measurement {
//!         feature: Some(FeatureId(k as u64)), setting: (), z: sensor.observe(&(), &truth, l).unwrap() }).collect();
//!     let report = slam.step(&Vector2::new(1.0, 0.0), 0.1, &obs).unwrap();
//!     assert!(report.rejected.is_empty());
//! }
//! assert_eq!(slam.num_landmarks(), 2);
//! assert!((slam.pose().x - truth.x).abs() < 1e-9);
//! ```

pub mod association;
mod buffer;
mod convert;
mod error;
mod slam;

pub use buffer::{BufferConfig, BufferedObservation, FeatureBuffer, LaterView};
pub use error::MapError;
pub use slam::{
    Association, FaultRecovery, FeatureId, InitForm, LandmarkInfo, MapLimit, MappedLandmark,
    Measurement, Rejection, RemovalRule, Slam, SlamConfig, StepReport, UpdateMode,
};

/// Re-export of the estimator's landmark handle.
pub use vslam_ekf::LandmarkId;
