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
//! | [`map`] | `vslam-map` | the staged `Slam` pipeline, its configuration, the source-of-steps trait |
//! | [`sim`] | `vslam-sim` | scenarios, worlds, trajectories, noise, faults, simulated sensors |
//! | [`eval`] | `vslam-eval` | the runner loop, metrics, summary, output files, figures, Monte Carlo |
//! | [`datasets`] | `vslam-datasets` | MRCLAM, KITTI excerpt and image-folder sources, TUM trajectories |
//! | [`vision`] | `vslam-vision` | Harris corners, patches, active search, tracking, PNG input |
//!
//! It also wires the two built-in runs: [`simulation`] (a scenario with its pan–tilt
//! camera, from labelled pixels or rendered images), [`mrclam`] (a MRCLAM robot with a
//! planar model) and [`images`] (a KITTI excerpt, a user's image folder).
//!
//! ```
//! use vslam::geometry::{PanTilt, Pose2};
//! use vslam::sensors::{ObservationModel, PtzCamera};
//! use nalgebra::Vector3;
//! let z = PtzCamera::default().observe(&PanTilt::default(), &Pose2::identity(), &Vector3::new(5.15, 0.0, 0.37)).unwrap();
//! assert!((z[0] - 320.0).abs() < 1e-9);
//! ```

mod error;
pub mod images;
pub mod mrclam;
pub mod mrclam_gen;
pub mod simulation;

pub use error::Error;
pub use vslam_datasets as datasets;
pub use vslam_ekf as ekf;
pub use vslam_eval as eval;
pub use vslam_geometry as geometry;
pub use vslam_map as map;
pub use vslam_sensors as sensors;
pub use vslam_sim as sim;
pub use vslam_vision as vision;

/// The PTZ-camera pipeline the simulation runs: a unicycle robot (x, y, θ), pixel
/// measurements, 3-D point landmarks.
pub type PtzSlam = map::Slam<sensors::Unicycle, sensors::PtzCamera, 3, 2, 2, 3>;
