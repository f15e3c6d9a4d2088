//! Simulation for vslam (the reference paper's Section V): worlds of 3-D point landmarks,
//! waypoint trajectories within a Pioneer II's limits, true motion, odometry with Gaussian
//! velocity noise (eq. 5) and slip/lift/outage fault events, simulated sensors (the PTZ camera
//! with its field of view, image bounds, pixel noise and pan–tilt schedules, or any
//! observation model fixed to the robot), and TOML scenarios.
//!
//! Runs are deterministic for a seed (portable ChaCha8 streams). The crate knows no
//! estimator and no metric: [`SimSource`] hands its steps to any pipeline through
//! [`vslam_map::StepSource`], and `vslam-eval` measures the result.
//!
//! # Example: the default scenario, dead reckoning
//! ```
//! use vslam_sim::{DeadReckoning, Scenario, Simulator};
//!
//! let scenario = Scenario::default_scenario().cut_to(20.0); // a short run
//! let mut sim = Simulator::ptz(&scenario).unwrap();
//! let mut dead_reckoning = DeadReckoning::new(sim.start_pose());
//! let mut steps = 0;
//! let mut worst = 0.0f64;
//! while let Some(step) = sim.next_step() {
//!     // Every observation is a landmark id and a pixel inside the image.
//!     for obs in &step.observations {
//!         assert!(sim.world().get(obs.feature_id).is_some());
//!         assert!((0.0..=640.0).contains(&obs.z.x) && (0.0..=480.0).contains(&obs.z.y));
//!     }
//!     let odometry = dead_reckoning.update(&step.odometry, step.dt).unwrap();
//!     worst = worst.max((odometry.x - step.true_pose.x).hypot(odometry.y - step.true_pose.y));
//!     steps += 1;
//! }
//! assert_eq!(steps, 201);
//! assert_eq!(sim.world().len(), 72);
//! assert!(worst > 0.0, "odometry drifts");
//! ```

mod error;
mod images;
mod pantilt;
pub mod render;
mod render_marks;
mod render_room;
mod rng;
pub mod scenario;
mod sensing;
mod simulator;
mod source;
mod trajectory;
mod world;

pub use error::SimError;
pub use images::{FrontEndStats, ImageSource, Overlay};
pub use pantilt::{PanTiltMode, PanTiltSchedule, aim};
pub use render::{Frame, RenderOptions, Renderer, SurfacePoint};
pub use scenario::Scenario;
pub use sensing::{FixedSensing, PtzSensing, Sensing, SimObservation, euclidean};
pub use simulator::{DeadReckoning, FaultEvent, FaultKind, SimStep, Simulator};
pub use source::SimSource;
pub use trajectory::{MotionLimits, WaypointController};
pub use world::{World, WorldLandmark, from_config as world_from_config};
