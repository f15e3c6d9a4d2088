//! Scenario files (TOML): the world, the trajectory, the noise, the fault events, the
//! camera and its pan–tilt schedule, the SLAM settings, and the seed.
//!
//! Every table denies unknown keys, and [`Scenario::validate`] rejects out-of-range values;
//! both errors name the dotted key (`camera.alpha_u`, `faults[1].duration`). The embedded
//! default ([`Scenario::default_toml`]) reproduces the reference paper's setting.

use std::path::Path;

use serde::{Deserialize, Serialize};
use vslam_geometry::{MountOffsets, Pose2};
use vslam_sensors::{
    CalibrationPrior, CalibrationWalk, ImageSize, Intrinsics, PixelNoise, PtzCamera, UnicycleNoise,
};

use crate::SimError;

mod family;
mod images;
mod strict;
mod toml_error;
mod validate;

pub use family::{FAMILIES, Family};
pub use images::ImagesConfig;

use toml_error::convert_toml_error;
pub(crate) use validate::{fault_window, validate_world_config};

const DEFAULT_TOML: &str = include_str!("../../scenarios/default.toml");

/// The most motion steps a run may have (at the default `dt` of 0.1 s, almost 28 hours
/// of robot time; the default scenario has 1 200). A run of this length takes minutes
/// from labelled pixels and hours from images: the bound exists so that a typo
/// (`duration = 1e7`) is an error, not a run that never ends.
pub const MAX_STEPS: u64 = 1_000_000;

/// The most landmarks a world may have (a room's walls together, or a random field's
/// `count`): generating and checking the visibility of more each step is a run that never
/// ends. The densest world the project measures has 10 000.
pub const MAX_WORLD_LANDMARKS: u64 = 100_000;

/// The most landmarks an unbounded map may come to hold (the world's landmarks when
/// `slam.retire.map_limit` is absent or larger): 10 000 point landmarks are a 30 003-wide
/// state whose covariance takes 7.2 GB; more would exhaust the memory of most machines
/// part-way through a run.
pub const MAX_MAPPED_LANDMARKS: u64 = 10_000;

/// The largest scenario file read \[bytes\]: the default scenario is 7 kB.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// A whole simulation scenario, as read from TOML.
///
/// Exactly one of `duration` and `steps` is given. The run has `steps` motion steps of
/// `dt` seconds (or `round(duration / dt)` of them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Seed of every random stream.
    pub seed: u64,
    /// Time step \[s\].
    pub dt: f64,
    /// Length of the run \[s\] (alternative to `steps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Number of motion steps (alternative to `duration`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// How the estimator represents a landmark (absent: a Euclidean point).
    #[serde(default, skip_serializing_if = "LandmarkModel::is_point")]
    pub landmark_model: LandmarkModel,
    /// Start pose and the still initialization phase.
    #[serde(default)]
    pub start: StartConfig,
    /// The landmarks.
    pub world: WorldConfig,
    /// The waypoint loop and the motion limits.
    pub trajectory: TrajectoryConfig,
    /// Odometry velocity noise.
    pub odometry: OdometryNoiseConfig,
    /// Fault events (slip, lift), in any order; they may not overlap.
    #[serde(default)]
    pub faults: Vec<FaultConfig>,
    /// The camera.
    pub camera: CameraConfig,
    /// The pan–tilt schedule after the still phase.
    pub pan_tilt: PanTiltConfig,
    /// The pipeline's configuration ([`vslam_map::SlamConfig`]; absent keys take its
    /// defaults). Validated with the scenario; errors name `slam.…` keys.
    #[serde(default)]
    pub slam: vslam_map::SlamConfig,
    /// Run from rendered images instead of labelled pixels (absent: labelled pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub images: Option<ImagesConfig>,
    /// Odometry self-calibration: the filter's robot state carries the odometry's scale
    /// factors and turn-rate bias ([`vslam_sensors::CalibratedUnicycle`]); absent: the
    /// pose alone, the odometry taken as exact but for its noise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationConfig>,
}

/// How the estimator represents a landmark: the top-level key `landmark_model`. The
/// simulated world is the same either way (3-D points); this chooses the filter's state.
///
/// ```
/// use vslam_sim::scenario::{LandmarkModel, Scenario};
/// let text = format!("landmark_model = \"inverse_depth\"\n{}", Scenario::default_toml());
/// let scenario = Scenario::from_toml_str(&text)?;
/// assert_eq!(scenario.landmark_model, LandmarkModel::InverseDepth);
/// assert_eq!(LandmarkModel::InverseDepth.max_mapped(), 5_000);
/// # Ok::<(), vslam_sim::SimError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkModel {
    /// A Euclidean 3-D point (`vslam_sensors::PtzCamera`), the reference paper's form: three
    /// states, initialized from two views at least `slam.init.min_parallax_deg` apart
    /// with the first-order covariance of the triangulation.
    #[default]
    Point,
    /// An inverse-depth point (`vslam_sensors::PtzInverseDepth`; Civera, Davison &
    /// Montiel, IEEE T-RO 2008): the first view's camera centre, the ray's azimuth and
    /// elevation and the inverse of the depth along it, six states. The same two-view
    /// initialization; the measurement is far closer to linear in the inverse depth than
    /// in the point when the views are a few degrees apart, which is where a point's
    /// first-order covariance is over-confident (see `docs/simulation-notes.md`).
    InverseDepth,
}

impl LandmarkModel {
    /// The states one landmark takes.
    pub const fn dim(self) -> usize {
        match self {
            Self::Point => 3,
            Self::InverseDepth => 6,
        }
    }

    /// The most landmarks an unbounded map of this model may come to hold: as many as
    /// fill the state that [`MAX_MAPPED_LANDMARKS`] points fill.
    pub const fn max_mapped(self) -> u64 {
        MAX_MAPPED_LANDMARKS * 3 / self.dim() as u64
    }

    /// Whether this is the default, [`LandmarkModel::Point`] (outputs leave it unsaid).
    pub fn is_point(&self) -> bool {
        *self == Self::Point
    }
}

/// The `[calibration]` table: the calibration states' prior and random walk (absent keys
/// take [`CalibrationPrior::default`] and [`CalibrationWalk::default`]: scales known to
/// 10 %, drifting 1e-4 /√s, no bias).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// The start: nominal values with these σ's.
    #[serde(default)]
    pub prior: CalibrationPrior,
    /// The random walk.
    #[serde(default)]
    pub walk: CalibrationWalk,
}

/// The start pose and the initialization phase: the robot stands still at the start for
/// `still_seconds` while the pan sweeps ±`sweep_pan_deg` once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartConfig {
    /// Start x \[m\].
    #[serde(default)]
    pub x: f64,
    /// Start y \[m\].
    #[serde(default)]
    pub y: f64,
    /// Start heading \[deg\].
    #[serde(default)]
    pub theta_deg: f64,
    /// Length of the still phase \[s\].
    #[serde(default = "default_still_seconds")]
    pub still_seconds: f64,
    /// Pan amplitude of the initialization sweep \[deg\].
    #[serde(default = "default_sweep_pan_deg")]
    pub sweep_pan_deg: f64,
}

fn default_still_seconds() -> f64 {
    5.0
}
fn default_sweep_pan_deg() -> f64 {
    90.0
}

impl Default for StartConfig {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            theta_deg: 0.0,
            still_seconds: default_still_seconds(),
            sweep_pan_deg: default_sweep_pan_deg(),
        }
    }
}

impl StartConfig {
    /// The start pose (θ in radians).
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.x, self.y, self.theta_deg.to_radians()).normalized()
    }
}

/// The landmark world: `kind = "room"` or `kind = "random"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum WorldConfig {
    /// Landmarks on the four walls of a rectangular room.
    Room(RoomConfig),
    /// Landmarks uniformly at random in a box.
    Random(RandomFieldConfig),
}

/// A rectangular room, axis-aligned, landmarks on its walls at random heights.
///
/// Give exactly one of `spacing` (metres between landmarks along a wall) and `per_wall`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomConfig {
    /// Extent along x \[m\].
    pub width: f64,
    /// Extent along y \[m\].
    pub depth: f64,
    /// Ceiling height \[m\].
    pub height: f64,
    /// Centre (x, y) \[m\].
    #[serde(default, deserialize_with = "strict::pair")]
    pub center: [f64; 2],
    /// Spacing of the landmarks along each wall \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
    /// Number of landmarks on each wall.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_wall: Option<u32>,
    /// Lowest landmark height \[m\].
    pub min_height: f64,
    /// Highest landmark height \[m\].
    pub max_height: f64,
    /// Random shift along the wall, as a fraction of the spacing, in \[0, 1).
    #[serde(default)]
    pub jitter: f64,
}

/// A random field of `count` landmarks, uniform in the box x × y × z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomFieldConfig {
    /// Number of landmarks.
    pub count: u32,
    /// Range of x \[m\].
    #[serde(deserialize_with = "strict::pair")]
    pub x: [f64; 2],
    /// Range of y \[m\].
    #[serde(deserialize_with = "strict::pair")]
    pub y: [f64; 2],
    /// Range of z \[m\].
    #[serde(deserialize_with = "strict::pair")]
    pub z: [f64; 2],
}

/// Waypoint following with velocity (and optionally acceleration) limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Waypoints (x, y) \[m\], visited in order and looped.
    #[serde(deserialize_with = "strict::pairs")]
    pub waypoints: Vec<[f64; 2]>,
    /// Number of laps; the robot stops after the last one.
    pub laps: u32,
    /// Maximum forward velocity \[m/s\].
    pub max_v: f64,
    /// Maximum turn rate \[deg/s\].
    pub max_omega_deg_s: f64,
    /// Maximum forward acceleration \[m/s²\] (none: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_accel: Option<f64>,
    /// Maximum angular acceleration \[deg/s²\] (none: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_angular_accel_deg_s2: Option<f64>,
    /// A waypoint is reached within this distance \[m\].
    #[serde(default = "default_arrive_radius")]
    pub arrive_radius: f64,
    /// Turn rate per radian of heading error \[1/s\].
    #[serde(default = "default_heading_gain")]
    pub heading_gain: f64,
}

fn default_arrive_radius() -> f64 {
    0.3
}
fn default_heading_gain() -> f64 {
    2.0
}

/// Odometry velocity noise (paper eq. 5; the fields of [`UnicycleNoise`]) and the
/// odometry's systematic errors: the wheels report v = v_true / `scale_v` and
/// ω = (ω_true − `bias_omega`) / `scale_omega`, before the noise, so the factors a
/// self-calibrating filter ([`vslam_sensors::CalibratedUnicycle`]) should learn are
/// exactly these. The defaults (1, 1, 0) report the true velocities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometryNoiseConfig {
    /// Constant part of σ_v \[m/s\].
    pub sigma_v: f64,
    /// Constant part of σ_ω \[rad/s\].
    pub sigma_omega: f64,
    /// Part of σ_v proportional to |v|.
    #[serde(default)]
    pub k_v: f64,
    /// Part of σ_ω proportional to |ω|.
    #[serde(default)]
    pub k_omega: f64,
    /// When set, the σ's are densities at this reference step \[s\] (variance over a step
    /// of dt is σ²·reference_dt/dt); absent: the paper's per-step noise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_dt: Option<f64>,
    /// True forward velocity over reported, in [0.5, 2].
    #[serde(default = "one")]
    pub scale_v: f64,
    /// True turn rate over reported (after the bias), in [0.5, 2].
    #[serde(default = "one")]
    pub scale_omega: f64,
    /// Turn rate the wheels do not report \[rad/s\], in [−0.5, 0.5].
    #[serde(default)]
    pub bias_omega: f64,
}

impl OdometryNoiseConfig {
    /// What the wheels report for the true velocities, before the noise (see the type).
    pub fn reported(&self, v_true: f64, omega_true: f64) -> (f64, f64) {
        (
            v_true / self.scale_v,
            (omega_true - self.bias_omega) / self.scale_omega,
        )
    }

    /// As the sensor crate's noise type.
    pub fn to_noise(&self) -> UnicycleNoise {
        UnicycleNoise {
            sigma_v: self.sigma_v,
            sigma_omega: self.sigma_omega,
            k_v: self.k_v,
            k_omega: self.k_omega,
            reference_dt: self.reference_dt,
        }
    }
}

/// A fault event: `kind = "slip"`, `kind = "lift"` or `kind = "outage"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultConfig {
    /// The wheels slip.
    Slip(SlipConfig),
    /// The robot is lifted and displaced.
    Lift(LiftConfig),
    /// The camera sees nothing.
    Outage(OutageConfig),
}

impl FaultConfig {
    /// Start time \[s\].
    pub fn at(&self) -> f64 {
        match self {
            Self::Slip(s) => s.at,
            Self::Lift(l) => l.at,
            Self::Outage(o) => o.at,
        }
    }

    /// Length \[s\] (a lift of duration 0 takes one step).
    pub fn duration(&self) -> f64 {
        match self {
            Self::Slip(s) => s.duration,
            Self::Lift(l) => l.duration,
            Self::Outage(o) => o.duration,
        }
    }
}

/// Wheel slip: for `duration` seconds from `at`, the wheels turn as commanded and the
/// odometry reports it (with its usual noise), but the robot truly moves with
/// `v_factor`·v and `omega_factor`·ω. `v_factor = 0` is motion reported that did not happen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlipConfig {
    /// Start time \[s\].
    pub at: f64,
    /// Length \[s\].
    pub duration: f64,
    /// True forward velocity over reported (wheel) velocity.
    #[serde(default)]
    pub v_factor: f64,
    /// True turn rate over reported (wheel) turn rate.
    #[serde(default = "one")]
    pub omega_factor: f64,
}

fn one() -> f64 {
    1.0
}

/// Lift (kidnap): from `at`, over `duration` seconds (one step if 0), the robot is carried
/// by (dx, dy) in the world frame and turned by `dtheta_deg`, while the wheels report no
/// motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftConfig {
    /// Start time \[s\].
    pub at: f64,
    /// Length \[s\].
    #[serde(default)]
    pub duration: f64,
    /// Displacement along world x \[m\].
    #[serde(default)]
    pub dx: f64,
    /// Displacement along world y \[m\].
    #[serde(default)]
    pub dy: f64,
    /// Rotation \[deg\].
    #[serde(default)]
    pub dtheta_deg: f64,
}

/// Camera outage: for `duration` seconds from `at` the camera sees nothing (no
/// measurement; from images, a blank frame) while the robot moves on and the odometry
/// reports as usual, so the estimate dead-reckons through it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutageConfig {
    /// Start time \[s\].
    pub at: f64,
    /// Length \[s\] (> 0).
    pub duration: f64,
}

/// The camera: intrinsics, image, pixel noise, visibility limits, mount.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Focal length along u \[px\].
    pub alpha_u: f64,
    /// Focal length along v \[px\].
    pub alpha_v: f64,
    /// Principal point column \[px\].
    pub u0: f64,
    /// Principal point row \[px\].
    pub v0: f64,
    /// Image width \[px\].
    pub width: u32,
    /// Image height \[px\].
    pub height: u32,
    /// Pixel noise σ_u \[px\].
    pub sigma_u: f64,
    /// Pixel noise σ_v \[px\].
    pub sigma_v: f64,
    /// Landmarks farther than this from the camera centre are not seen \[m\].
    pub max_range: f64,
    /// Landmarks with a smaller depth are not seen \[m\].
    pub min_depth: f64,
    /// Mount offsets (defaults: the reference rig's).
    #[serde(default)]
    pub mount: MountOffsets,
}

impl CameraConfig {
    /// The sensor crate's camera model with these parameters.
    pub fn to_camera(&self) -> PtzCamera {
        PtzCamera {
            mount: self.mount,
            intrinsics: Intrinsics {
                alpha_u: self.alpha_u,
                alpha_v: self.alpha_v,
                u0: self.u0,
                v0: self.v0,
            },
            image: ImageSize {
                width: self.width,
                height: self.height,
            },
            noise: PixelNoise {
                sigma_u: self.sigma_u,
                sigma_v: self.sigma_v,
            },
            min_depth: self.min_depth,
            ..PtzCamera::default()
        }
    }
}

/// The pan–tilt schedule after the still phase: `kind = "fixed" | "sweep" | "active"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PanTiltConfig {
    /// A fixed setting.
    Fixed(FixedPanTiltConfig),
    /// A sinusoidal pan sweep at a fixed tilt.
    Sweep(SweepConfig),
    /// Point at the most uncertain reachable landmark; sweep when there is none.
    Active(ActiveConfig),
}

/// A fixed pan–tilt setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedPanTiltConfig {
    /// Pan \[deg\], positive to the right.
    pub pan_deg: f64,
    /// Tilt \[deg\], positive up.
    pub tilt_deg: f64,
}

/// pan(t) = center + amplitude · sin(2π t / period), tilt fixed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepConfig {
    /// Centre of the sweep \[deg\].
    #[serde(default)]
    pub center_deg: f64,
    /// Amplitude \[deg\].
    pub amplitude_deg: f64,
    /// Period \[s\].
    pub period: f64,
    /// Tilt \[deg\].
    pub tilt_deg: f64,
}

/// Active pointing within the unit's limits, with a fallback sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActiveConfig {
    /// Pan limit \[deg\]: candidates needing |pan| > max_pan_deg are unreachable.
    pub max_pan_deg: f64,
    /// Tilt limit \[deg\].
    pub max_tilt_deg: f64,
    /// Tilt of the fallback sweep \[deg\].
    pub tilt_deg: f64,
    /// Amplitude of the fallback sweep \[deg\].
    pub amplitude_deg: f64,
    /// Period of the fallback sweep \[s\].
    pub period: f64,
}

impl Scenario {
    /// The embedded default scenario's TOML text (the paper's setting), for a user to
    /// copy and edit.
    pub fn default_toml() -> &'static str {
        DEFAULT_TOML
    }

    /// The default scenario, parsed and validated.
    pub fn default_scenario() -> Self {
        Self::from_toml_str(DEFAULT_TOML).expect("the embedded default scenario is valid")
    }

    /// Parses and validates a scenario. Unknown and missing keys, wrong types and
    /// out-of-range values are errors naming the dotted key.
    pub fn from_toml_str(text: &str) -> Result<Self, SimError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| convert_toml_error(e, text))?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file.
    ///
    /// # Errors
    /// [`SimError::Io`] when the file cannot be read (or is a directory),
    /// [`SimError::TooLarge`] beyond [`MAX_SCENARIO_BYTES`] (an endless file such as
    /// `/dev/zero` included: no more than the limit is read), else as
    /// [`Scenario::from_toml_str`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SimError> {
        use std::io::Read;
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(|e| SimError::io(path, e))?;
        let mut bytes = Vec::new();
        file.take(MAX_SCENARIO_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| SimError::io(path, e))?;
        if bytes.len() as u64 > MAX_SCENARIO_BYTES {
            return Err(SimError::TooLarge {
                path: path.to_path_buf(),
                limit: MAX_SCENARIO_BYTES,
            });
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            SimError::io(
                path,
                std::io::Error::new(std::io::ErrorKind::InvalidData, e.utf8_error()),
            )
        })?;
        Self::from_toml_str(&text)
    }

    /// The scenario as TOML (e.g. to record the effective scenario of a run).
    pub fn to_toml_string(&self) -> Result<String, SimError> {
        Ok(toml::to_string_pretty(self)?)
    }

    /// The scenario cut to `seconds` (its `duration`; `steps` cleared), keeping only the
    /// faults that end within the shorter run: [`Scenario::validate`] refuses a fault
    /// outside the run, which could never happen.
    ///
    /// ```
    /// use vslam_sim::Scenario;
    /// let s = Scenario::default_scenario().cut_to(40.0);
    /// assert_eq!(s.faults.len(), 1); // the slip at 30 s; the lift at 75 s is dropped
    /// s.validate().unwrap();
    /// ```
    pub fn cut_to(mut self, seconds: f64) -> Self {
        self.duration = Some(seconds);
        self.steps = None;
        let (steps, dt) = (self.step_count(), self.dt);
        self.faults.retain(|f| {
            fault_window(f.at(), f.duration(), dt).is_some_and(|(_, end)| end <= steps)
        });
        self
    }

    /// The number of motion steps: `steps`, or `round(duration / dt)`.
    pub fn step_count(&self) -> u64 {
        match (self.steps, self.duration) {
            (Some(n), _) => n,
            (None, Some(d)) => (d / self.dt).round().max(1.0) as u64,
            (None, None) => 1,
        }
    }
}
