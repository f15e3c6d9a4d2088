//! Geometry for vslam: planar robot poses (SE(2)), 4×4 homogeneous rigid transforms (SE(3)),
//! the named frame chain of a robot-mounted pan–tilt camera, angle wrapping, and a
//! numeric-Jacobian toolkit that checks any analytic Jacobian against central differences.
//!
//! Transforms are named `a_from_b`: `point_in_a = a_from_b * point_in_b`.
//!
//! # Example
//! ```
//! use vslam_geometry::{Pose2, MountOffsets, PanTilt, wrap_angle};
//! use nalgebra::Vector3;
//!
//! // A robot at (1, 2) facing +y.
//! let robot = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
//! let world_from_robot = robot.to_transform3();
//! let p = world_from_robot.transform_point(&Vector3::new(1.0, 0.0, 0.0));
//! assert!((p - Vector3::new(1.0, 3.0, 0.0)).norm() < 1e-12);
//!
//! // The camera chain world ← robot ← pan ← tilt ← camera.
//! let mount = MountOffsets::default();
//! let world_from_camera = mount.world_from_camera(&robot, PanTilt::new(0.0, 0.0));
//! assert!((world_from_camera.rotation().determinant() - 1.0).abs() < 1e-12);
//!
//! assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
//! ```

mod angle;
mod chain;
mod error;
mod jacobian;
mod pose2;
mod transform3;

#[cfg(feature = "proptest")]
pub mod strategies;

pub use angle::{angle_diff, wrap_angle};
pub use chain::{MountOffsets, PanTilt, tilt_from_camera_rotation};
pub use error::GeometryError;
pub use jacobian::{DEFAULT_STEP, check_jacobian, max_relative_error, numeric_jacobian};
pub use pose2::Pose2;
pub use transform3::{Transform3, rot_y, rot_z};

/// Re-export of the nalgebra version this crate's public types use.
pub use nalgebra;
