//! vslam: EKF visual SLAM for a differential-drive robot with wheel odometry and a camera
//! on a motorized pan–tilt unit (after Benmessaoud et al., "Single-Camera EKF-vSLAM").
//!
//! This facade re-exports the workspace's crates; each can also be used alone:
//!
//! | module | crate | job |
//! |---|---|---|
//! | [`geometry`] | `vslam-geometry` | SE(2)/SE(3), the PTZ frame chain, Jacobian checker |
//! | [`sensors`] | `vslam-sensors` | unicycle, PTZ camera, range–bearing, bearing-only |
//! | [`ekf`] | `vslam-ekf` | the dense-covariance EKF with block updates |
//! | [`map`] | `vslam-map` | buffer, association, initialization, the `Slam` pipeline |
//! | [`sim`] | `vslam-sim` | scenarios, simulation, metrics, figures |
//! | [`datasets`] | `vslam-datasets` | MRCLAM loader, TUM trajectories |
//!
//! ```
//! use vslam::geometry::{PanTilt, Pose2};
//! use vslam::sensors::{ObservationModel, PtzCamera};
//! use nalgebra::Vector3;
//! let z = PtzCamera::default().observe(&PanTilt::default(), &Pose2::identity(), &Vector3::new(5.15, 0.0, 0.37)).unwrap();
//! assert!((z[0] - 320.0).abs() < 1e-9);
//! ```

pub mod mrclam;

pub use vslam_datasets as datasets;
pub use vslam_ekf as ekf;
pub use vslam_geometry as geometry;
pub use vslam_map as map;
pub use vslam_sensors as sensors;
pub use vslam_sim as sim;
