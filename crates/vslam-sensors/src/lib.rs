//! Sensor models for vslam, each paired with its analytic Jacobians:
//!
//! - [`Unicycle`] odometry u = (v, ω) (paper eq. 3–5), a [`MotionModel`];
//! - [`PtzCamera`], a pinhole camera on a pan–tilt unit (eq. 6–11), an
//!   [`ObservationModel`] with the two-view least-squares [`InverseModel`] (eq. 12–15),
//!   and the same camera over inverse-depth points ([`PtzInverseDepth`]);
//! - [`RangeBearing`] and [`BearingOnly`], planar models that plug in through the same traits,
//!   and bearing-only over inverse-depth landmarks, initialized from two views
//!   ([`TwoViewInverseDepth`]) or from one with a depth prior ([`InverseDepthBearing`]).
//!
//! Every Jacobian is checked against central differences by [`testing`]'s one-line entry
//! points, which a new model can call too.
//!
//! # Example: project, then triangulate back
//! ```
//! use vslam_sensors::{InverseModel, ObservationModel, PtzCamera, View};
//! use vslam_geometry::{PanTilt, Pose2};
//! use nalgebra::Vector3;
//!
//! let cam = PtzCamera::default();
//! let landmark = Vector3::new(5.0, 1.0, 1.0);
//! let poses = [(Pose2::new(0.0, 0.0, 0.0), PanTilt::new(0.0, 0.0)),
//!              (Pose2::new(1.0, -0.5, 0.2), PanTilt::new(0.1, 0.05))];
//! let views: Vec<_> = poses.iter().map(|(p, pt)| View {
//!     pose: *p, setting: *pt, z: cam.observe(pt, p, &landmark).unwrap() }).collect();
//! let init = cam.initialize(&views).unwrap();
//! assert!((init.landmark - landmark).norm() < 1e-9);
//! ```

mod calibrated;
mod epipolar;
mod error;
mod inverse_depth;
mod lsq;
mod planar;
mod ptz;
mod ptz_inverse_depth;
pub mod testing;
mod traits;
mod unicycle;

pub use calibrated::{
    BIAS_OMEGA, CALIBRATED_STATE, CalibratedUnicycle, CalibrationPrior, CalibrationWalk,
    SCALE_OMEGA, SCALE_V,
};
pub use epipolar::{DepthRange, ImageSegment, ViewTrail};
pub use error::SensorError;
pub use inverse_depth::{InverseDepthBearing, InverseDepthLandmark, TwoViewInverseDepth};
pub use planar::{BearingOnly, PlanarFov, RangeBearing};
pub use ptz::{
    ImageSize, Intrinsics, Matrix2x3, PixelNoise, Projection, PtzCamera, TriangulationConfig,
};
pub use ptz_inverse_depth::{PtzInverseDepth, PtzInverseDepthLandmark};
pub use traits::{
    Initialization, InverseModel, MotionLinearization, MotionModel, ObservationLinearization,
    ObservationModel, View, pose_of,
};
pub use unicycle::{Odometry, Unicycle, UnicycleNoise};

/// Re-export of the geometry crate these models build on.
pub use vslam_geometry;
