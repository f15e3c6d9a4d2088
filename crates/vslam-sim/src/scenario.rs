//! Scenario files (TOML): the world, the trajectory, the noise, the fault events, the
//! camera and its pan–tilt schedule, the SLAM settings, and the seed.
//!
//! Every table denies unknown keys, and [`Scenario::validate`] rejects out-of-range values;
//! both errors name the dotted key (`camera.alpha_u`, `faults[1].duration`). The embedded
//! default ([`Scenario::default_toml`]) reproduces the reference paper's setting.

use std::path::Path;

use serde::{Deserialize, Serialize};
use vslam_geometry::{MountOffsets, Pose2};
use vslam_sensors::{ImageSize, Intrinsics, PixelNoise, PtzCamera, UnicycleNoise};

use crate::SimError;

const DEFAULT_TOML: &str = include_str!("../scenarios/default.toml");

/// The most motion steps a run may have; also the latest step a fault may start at and the
/// most steps it may last (a fault beyond the longest run can never happen).
pub(crate) const MAX_STEPS: u64 = 100_000_000;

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
    /// Settings for the SLAM runner (parsed and validated here, used there).
    #[serde(default)]
    pub slam: SlamConfig,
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
    #[serde(default)]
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
    pub x: [f64; 2],
    /// Range of y \[m\].
    pub y: [f64; 2],
    /// Range of z \[m\].
    pub z: [f64; 2],
}

/// Waypoint following with velocity (and optionally acceleration) limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Waypoints (x, y) \[m\], visited in order and looped.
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

/// Odometry velocity noise (paper eq. 5); the fields of [`UnicycleNoise`].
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
}

impl OdometryNoiseConfig {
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

/// A fault event: `kind = "slip"` or `kind = "lift"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultConfig {
    /// The wheels slip.
    Slip(SlipConfig),
    /// The robot is lifted and displaced.
    Lift(LiftConfig),
}

impl FaultConfig {
    /// Start time \[s\].
    pub fn at(&self) -> f64 {
        match self {
            Self::Slip(s) => s.at,
            Self::Lift(l) => l.at,
        }
    }

    /// Length \[s\] (a lift of duration 0 takes one step).
    pub fn duration(&self) -> f64 {
        match self {
            Self::Slip(s) => s.duration,
            Self::Lift(l) => l.duration,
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

/// How the past pose of a buffered view enters a landmark's initialization.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InitForm {
    /// The paper's form: the stored pose estimate, taken as exact and uncorrelated.
    Seed,
    /// The pose cloned into the state at first sight, then marginalized.
    #[default]
    Cloned,
}

/// Settings for the SLAM runner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamConfig {
    /// Minimum parallax between two views to initialize a landmark \[deg\].
    pub parallax_deg: f64,
    /// Probability of the χ² innovation gate, in (0, 1).
    pub gate_probability: f64,
    /// How buffered views' poses are handled.
    pub init_form: InitForm,
    /// Bound on the number of landmarks in the state (none: unbounded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_landmarks: Option<usize>,
    /// One stacked update per step (true) or one per observation (false).
    pub block_update: bool,
    /// Observability-constrained Jacobians (see
    /// `vslam_map::SlamConfig::observability_constrained`).
    pub observability_constrained: bool,
    /// Later sightings kept per buffered feature and applied once its landmark is
    /// initialized (see `vslam_map::SlamConfig::replay_views`; 0: none). Needs
    /// `init_form = "cloned"`.
    pub replay_views: usize,
}

impl Default for SlamConfig {
    fn default() -> Self {
        Self {
            parallax_deg: 8.0,
            gate_probability: 0.999,
            init_form: InitForm::Cloned,
            max_landmarks: None,
            block_update: true,
            observability_constrained: false,
            replay_views: 0,
        }
    }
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
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SimError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
        Self::from_toml_str(&text)
    }

    /// The scenario as TOML (e.g. to record the effective scenario of a run).
    pub fn to_toml_string(&self) -> Result<String, SimError> {
        Ok(toml::to_string_pretty(self)?)
    }

    /// The number of motion steps: `steps`, or `round(duration / dt)`.
    pub fn step_count(&self) -> u64 {
        match (self.steps, self.duration) {
            (Some(n), _) => n,
            (None, Some(d)) => (d / self.dt).round().max(1.0) as u64,
            (None, None) => 1,
        }
    }

    /// Checks every value is in range; the error names the first offending key.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("dt", self.dt)?;
        if self.dt > 10.0 {
            return Err(SimError::out_of_range("dt", self.dt, "must be ≤ 10 s"));
        }
        match (self.duration, self.steps) {
            (Some(_), Some(n)) => {
                return Err(SimError::out_of_range(
                    "steps",
                    n as f64,
                    "give either `duration` or `steps`, not both",
                ));
            }
            (None, None) => {
                return Err(SimError::MissingKey {
                    key: "duration".into(),
                    line: None,
                });
            }
            (Some(d), None) => {
                positive("duration", d)?;
                if d < self.dt {
                    return Err(SimError::out_of_range("duration", d, "must be ≥ dt"));
                }
            }
            (None, Some(n)) => {
                if n < 1 {
                    return Err(SimError::out_of_range("steps", n as f64, "must be ≥ 1"));
                }
            }
        }
        if self.step_count() > MAX_STEPS {
            return Err(SimError::out_of_range(
                if self.steps.is_some() {
                    "steps"
                } else {
                    "duration"
                },
                self.step_count() as f64,
                format!("at most {MAX_STEPS} steps"),
            ));
        }
        self.validate_start()?;
        self.validate_world()?;
        self.validate_trajectory()?;
        let o = &self.odometry;
        non_negative("odometry.sigma_v", o.sigma_v)?;
        non_negative("odometry.sigma_omega", o.sigma_omega)?;
        non_negative("odometry.k_v", o.k_v)?;
        non_negative("odometry.k_omega", o.k_omega)?;
        if let Some(r) = o.reference_dt {
            positive("odometry.reference_dt", r)?;
        }
        self.validate_faults()?;
        self.validate_camera()?;
        self.validate_pan_tilt()?;
        let s = &self.slam;
        if !(s.parallax_deg > 0.0 && s.parallax_deg < 90.0) {
            return Err(SimError::out_of_range(
                "slam.parallax_deg",
                s.parallax_deg,
                "must be in (0, 90)",
            ));
        }
        if !(s.gate_probability > 0.0 && s.gate_probability < 1.0) {
            return Err(SimError::out_of_range(
                "slam.gate_probability",
                s.gate_probability,
                "must be in (0, 1)",
            ));
        }
        if s.replay_views > 0 && s.init_form == InitForm::Seed {
            return Err(SimError::out_of_range(
                "slam.replay_views",
                s.replay_views as f64,
                "needs init_form = \"cloned\" (a replayed view is applied against its clone)",
            ));
        }
        if s.max_landmarks == Some(0) {
            return Err(SimError::out_of_range(
                "slam.max_landmarks",
                0.0,
                "must be ≥ 1",
            ));
        }
        Ok(())
    }

    fn validate_start(&self) -> Result<(), SimError> {
        let s = &self.start;
        finite("start.x", s.x)?;
        finite("start.y", s.y)?;
        finite("start.theta_deg", s.theta_deg)?;
        non_negative("start.still_seconds", s.still_seconds)?;
        in_range("start.sweep_pan_deg", s.sweep_pan_deg, 0.0, 180.0)
    }

    fn validate_world(&self) -> Result<(), SimError> {
        validate_world_config(&self.world)?;
        if let WorldConfig::Room(r) = &self.world {
            let inside = |x: f64, y: f64| {
                (x - r.center[0]).abs() < r.width / 2.0 && (y - r.center[1]).abs() < r.depth / 2.0
            };
            if !inside(self.start.x, self.start.y) {
                return Err(SimError::InvalidWorld {
                    reason: format!(
                        "the start ({}, {}) is outside the room",
                        self.start.x, self.start.y
                    ),
                });
            }
            for (i, w) in self.trajectory.waypoints.iter().enumerate() {
                if !inside(w[0], w[1]) {
                    return Err(SimError::InvalidWorld {
                        reason: format!(
                            "trajectory.waypoints[{i}] = ({}, {}) is outside the room",
                            w[0], w[1]
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    fn validate_trajectory(&self) -> Result<(), SimError> {
        let t = &self.trajectory;
        if t.waypoints.is_empty() {
            return Err(SimError::out_of_range(
                "trajectory.waypoints",
                0.0,
                "needs at least one waypoint",
            ));
        }
        for (i, w) in t.waypoints.iter().enumerate() {
            finite(&format!("trajectory.waypoints[{i}]"), w[0])?;
            finite(&format!("trajectory.waypoints[{i}]"), w[1])?;
        }
        if t.laps < 1 {
            return Err(SimError::out_of_range(
                "trajectory.laps",
                f64::from(t.laps),
                "must be ≥ 1",
            ));
        }
        positive("trajectory.max_v", t.max_v)?;
        if t.max_v > 2.0 {
            return Err(SimError::out_of_range(
                "trajectory.max_v",
                t.max_v,
                "must be ≤ 2 m/s (a Pioneer II does about 0.5–0.7)",
            ));
        }
        positive("trajectory.max_omega_deg_s", t.max_omega_deg_s)?;
        if t.max_omega_deg_s > 360.0 {
            return Err(SimError::out_of_range(
                "trajectory.max_omega_deg_s",
                t.max_omega_deg_s,
                "must be ≤ 360 deg/s (a Pioneer II does about 100)",
            ));
        }
        if let Some(a) = t.max_accel {
            positive("trajectory.max_accel", a)?;
        }
        if let Some(a) = t.max_angular_accel_deg_s2 {
            positive("trajectory.max_angular_accel_deg_s2", a)?;
        }
        positive("trajectory.arrive_radius", t.arrive_radius)?;
        positive("trajectory.heading_gain", t.heading_gain)
    }

    fn validate_faults(&self) -> Result<(), SimError> {
        for (i, f) in self.faults.iter().enumerate() {
            let key = |k: &str| format!("faults[{i}].{k}");
            non_negative(&key("at"), f.at())?;
            non_negative(&key("duration"), f.duration())?;
            // Bounded in steps so that the window's step arithmetic cannot overflow.
            let longest = MAX_STEPS as f64 * self.dt;
            for (k, v) in [("at", f.at()), ("duration", f.duration())] {
                if !(v / self.dt <= MAX_STEPS as f64) {
                    return Err(SimError::out_of_range(
                        key(k),
                        v,
                        format!("must be ≤ {longest} s ({MAX_STEPS} steps of dt)"),
                    ));
                }
            }
            match f {
                FaultConfig::Slip(s) => {
                    in_range(&key("v_factor"), s.v_factor, -2.0, 2.0)?;
                    in_range(&key("omega_factor"), s.omega_factor, -2.0, 2.0)?;
                    if !(s.duration > 0.0) {
                        return Err(SimError::out_of_range(
                            key("duration"),
                            s.duration,
                            "a slip must last > 0 s",
                        ));
                    }
                }
                FaultConfig::Lift(l) => {
                    // Bounded like the world, so no sum of lifts can overflow the pose.
                    for (k, v) in [("dx", l.dx), ("dy", l.dy)] {
                        finite(&key(k), v)?;
                        if v.abs() > MAX_EXTENT_M {
                            return Err(SimError::out_of_range(
                                key(k),
                                v,
                                format!("must be within ±{MAX_EXTENT_M} m"),
                            ));
                        }
                    }
                    finite(&key("dtheta_deg"), l.dtheta_deg)?;
                }
            }
        }
        // No two events may overlap (in steps, as the simulator applies them).
        let windows = self
            .faults
            .iter()
            .enumerate()
            .map(|(i, f)| {
                fault_window(f.at(), f.duration(), self.dt).ok_or_else(|| {
                    SimError::out_of_range(
                        format!("faults[{i}].duration"),
                        f.duration(),
                        "the event's steps overflow",
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        for i in 0..windows.len() {
            for j in 0..i {
                let (a, b) = (windows[i], windows[j]);
                if a.0 < b.1 && b.0 < a.1 {
                    return Err(SimError::out_of_range(
                        format!("faults[{i}].at"),
                        self.faults[i].at(),
                        format!("overlaps faults[{j}]"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_camera(&self) -> Result<(), SimError> {
        let c = &self.camera;
        positive("camera.alpha_u", c.alpha_u)?;
        positive("camera.alpha_v", c.alpha_v)?;
        finite("camera.u0", c.u0)?;
        finite("camera.v0", c.v0)?;
        if c.width < 1 {
            return Err(SimError::out_of_range("camera.width", 0.0, "must be ≥ 1"));
        }
        if c.height < 1 {
            return Err(SimError::out_of_range("camera.height", 0.0, "must be ≥ 1"));
        }
        positive("camera.sigma_u", c.sigma_u)?;
        positive("camera.sigma_v", c.sigma_v)?;
        positive("camera.min_depth", c.min_depth)?;
        positive("camera.max_range", c.max_range)?;
        if !(c.max_range > c.min_depth) {
            return Err(SimError::out_of_range(
                "camera.max_range",
                c.max_range,
                "must be > camera.min_depth",
            ));
        }
        let m = &c.mount;
        for (k, v) in [
            ("x_pr", m.x_pr),
            ("z_pr", m.z_pr),
            ("x_tp", m.x_tp),
            ("z_tp", m.z_tp),
            ("x_ct", m.x_ct),
            ("y_ct", m.y_ct),
            ("z_ct", m.z_ct),
        ] {
            finite(&format!("camera.mount.{k}"), v)?;
        }
        Ok(())
    }

    fn validate_pan_tilt(&self) -> Result<(), SimError> {
        match &self.pan_tilt {
            PanTiltConfig::Fixed(f) => {
                in_range("pan_tilt.pan_deg", f.pan_deg, -180.0, 180.0)?;
                in_range("pan_tilt.tilt_deg", f.tilt_deg, -90.0, 90.0)
            }
            PanTiltConfig::Sweep(s) => {
                in_range("pan_tilt.center_deg", s.center_deg, -180.0, 180.0)?;
                in_range("pan_tilt.amplitude_deg", s.amplitude_deg, 0.0, 180.0)?;
                positive("pan_tilt.period", s.period)?;
                in_range("pan_tilt.tilt_deg", s.tilt_deg, -90.0, 90.0)
            }
            PanTiltConfig::Active(a) => {
                in_range("pan_tilt.max_pan_deg", a.max_pan_deg, 0.0, 180.0)?;
                in_range("pan_tilt.max_tilt_deg", a.max_tilt_deg, 0.0, 90.0)?;
                in_range(
                    "pan_tilt.tilt_deg",
                    a.tilt_deg,
                    -a.max_tilt_deg,
                    a.max_tilt_deg,
                )?;
                in_range(
                    "pan_tilt.amplitude_deg",
                    a.amplitude_deg,
                    0.0,
                    a.max_pan_deg,
                )?;
                positive("pan_tilt.period", a.period)
            }
        }
    }
}

/// The largest extent of a world along any axis \[m\] (a room's width, depth or height,
/// the span of a random field's box).
pub(crate) const MAX_EXTENT_M: f64 = 1e6;

/// Checks a world table on its own (what [`crate::World::from_config`] needs); the error
/// names the first offending key.
pub(crate) fn validate_world_config(world: &WorldConfig) -> Result<(), SimError> {
    match world {
        WorldConfig::Room(r) => {
            for (key, v) in [
                ("world.width", r.width),
                ("world.depth", r.depth),
                ("world.height", r.height),
            ] {
                positive(key, v)?;
                if v > MAX_EXTENT_M {
                    return Err(SimError::out_of_range(
                        key,
                        v,
                        format!("must be ≤ {MAX_EXTENT_M} m"),
                    ));
                }
            }
            finite("world.center", r.center[0])?;
            finite("world.center", r.center[1])?;
            match (r.spacing, r.per_wall) {
                (Some(_), Some(n)) => {
                    return Err(SimError::out_of_range(
                        "world.per_wall",
                        f64::from(n),
                        "give either `spacing` or `per_wall`, not both",
                    ));
                }
                (None, None) => {
                    return Err(SimError::MissingKey {
                        key: "world.spacing".into(),
                        line: None,
                    });
                }
                (Some(s), None) => {
                    positive("world.spacing", s)?;
                    let longest = r.width.max(r.depth);
                    if longest / s > 100_000.0 {
                        return Err(SimError::out_of_range(
                            "world.spacing",
                            s,
                            "gives more than 100000 landmarks per wall",
                        ));
                    }
                }
                (None, Some(n)) => {
                    if !(1..=100_000).contains(&n) {
                        return Err(SimError::out_of_range(
                            "world.per_wall",
                            f64::from(n),
                            "must be in [1, 100000]",
                        ));
                    }
                }
            }
            non_negative("world.min_height", r.min_height)?;
            if !(r.max_height >= r.min_height) {
                return Err(SimError::out_of_range(
                    "world.max_height",
                    r.max_height,
                    "must be ≥ world.min_height",
                ));
            }
            if !(r.max_height <= r.height) {
                return Err(SimError::out_of_range(
                    "world.max_height",
                    r.max_height,
                    "must be ≤ world.height",
                ));
            }
            if !(r.jitter >= 0.0 && r.jitter < 1.0) {
                return Err(SimError::out_of_range(
                    "world.jitter",
                    r.jitter,
                    "must be in [0, 1)",
                ));
            }
        }
        WorldConfig::Random(f) => {
            if !(1..=10_000_000).contains(&f.count) {
                return Err(SimError::out_of_range(
                    "world.count",
                    f64::from(f.count),
                    "must be in [1, 10000000]",
                ));
            }
            for (key, r) in [("world.x", f.x), ("world.y", f.y), ("world.z", f.z)] {
                finite(key, r[0])?;
                finite(key, r[1])?;
                if !(r[1] > r[0]) {
                    return Err(SimError::out_of_range(
                        key,
                        r[1],
                        "the upper bound must be > the lower bound",
                    ));
                }
                // Also keeps hi − lo finite, which uniform sampling needs.
                if !(r[1] - r[0] <= MAX_EXTENT_M) {
                    return Err(SimError::out_of_range(
                        key,
                        r[1] - r[0],
                        format!("the range must span ≤ {MAX_EXTENT_M} m"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The motion steps `[first, end)` a fault covers: motion step m spans
/// `[m·dt, (m+1)·dt)`; the fault starts at the first step starting at or after `at` and
/// lasts `max(1, round(duration / dt))` steps. `None` if the end overflows `u64` (the
/// float-to-integer casts saturate; [`Scenario::validate`] bounds both by [`MAX_STEPS`]).
pub(crate) fn fault_window(at: f64, duration: f64, dt: f64) -> Option<(u64, u64)> {
    let first = (at / dt - 1e-9).ceil().max(0.0) as u64;
    let n = ((duration / dt).round() as u64).max(1);
    Some((first, first.checked_add(n)?))
}

fn finite(key: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SimError::out_of_range(key, v, "must be finite"))
    }
}

fn positive(key: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SimError::out_of_range(key, v, "must be > 0"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SimError::out_of_range(key, v, "must be ≥ 0"))
    }
}

fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimError::out_of_range(
            key,
            v,
            format!("must be in [{lo}, {hi}]"),
        ))
    }
}

/// Turns a TOML/serde error into [`SimError::UnknownKey`] or [`SimError::MissingKey`]
/// with the dotted key path when it is one, else [`SimError::Toml`].
fn convert_toml_error(err: toml::de::Error, text: &str) -> SimError {
    let message = err.message().to_string();
    let quoted = |prefix: &str| -> Option<String> {
        let rest = &message[message.find(prefix)? + prefix.len()..];
        Some(rest[..rest.find('`')?].to_string())
    };
    if let Some(key) = quoted("unknown field `") {
        let expected = message
            .find("expected ")
            .map(|i| {
                message[i + "expected ".len()..]
                    .trim_start_matches("one of ")
                    .to_string()
            })
            .unwrap_or_else(|| "no other key".into());
        // The error's span points at the key; find its table from the headers above it.
        let offset = err
            .span()
            .map(|s| s.start)
            .filter(|&s| text[s..].starts_with(key.as_str()))
            .or_else(|| find_key_line(text, &key));
        return SimError::UnknownKey {
            key: offset
                .map(|o| dotted(&table_at(text, o, true), &key))
                .unwrap_or(key),
            line: offset.map(|o| line_of(text, o)),
            expected,
        };
    }
    if let Some(key) = quoted("missing field `") {
        let offset = err.span().map(|s| s.start);
        let table = offset.map(|o| table_at(text, o, false)).unwrap_or_default();
        return SimError::MissingKey {
            key: dotted(&table, &key),
            line: offset.map(|o| line_of(text, o)),
        };
    }
    SimError::Toml(err)
}

fn dotted(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Byte offset of the first line `key = …` (outside comments).
fn find_key_line(text: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return Some(offset + (line.len() - trimmed.len()));
        }
        offset += line.len();
    }
    None
}

/// The dotted table path in force at byte `offset`: the last `[table]` or `[[array]]`
/// header at or before it, an array's element index counted, e.g. `faults[1]`. When the
/// offset lies on a header line itself and `header_is_key` (an unknown table's name), the
/// result is that header's parent table.
fn table_at(text: &str, offset: usize, header_is_key: bool) -> String {
    let mut table = String::new();
    let mut counts: std::collections::HashMap<String, usize> = Default::default();
    let mut pos = 0;
    for line in text.split_inclusive('\n') {
        if pos > offset {
            break;
        }
        let on_this_line = offset < pos + line.len();
        pos += line.len();
        let l = line.trim();
        let header = if let Some(name) = l.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
            Some((name.trim().to_string(), true))
        } else {
            l.strip_prefix('[')
                .and_then(|r| r.split(']').next())
                .map(|name| (name.trim().to_string(), false))
        };
        let Some((name, is_array)) = header else {
            continue;
        };
        if on_this_line && header_is_key {
            return name
                .rsplit_once('.')
                .map(|(p, _)| p.to_string())
                .unwrap_or_default();
        }
        if is_array {
            let n = counts.entry(name.clone()).or_insert(0);
            table = format!("{name}[{n}]");
            *n += 1;
        } else {
            table = name;
        }
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_paths() {
        let text =
            "a = 1\n[camera]\nx = 1\n[[faults]]\nk = 1\n[[faults]]\nk = 2\n[camera.mount]\nz = 1\n";
        assert_eq!(table_at(text, 0, true), "");
        assert_eq!(table_at(text, text.find("x = 1").unwrap(), true), "camera");
        assert_eq!(
            table_at(text, text.find("k = 1").unwrap(), true),
            "faults[0]"
        );
        assert_eq!(
            table_at(text, text.find("k = 2").unwrap(), true),
            "faults[1]"
        );
        assert_eq!(
            table_at(text, text.find("z = 1").unwrap(), true),
            "camera.mount"
        );
        // On a header line: the header's parent (an unknown table) or the table itself.
        let mount = text.find("mount]").unwrap();
        assert_eq!(table_at(text, mount, true), "camera");
        assert_eq!(table_at(text, mount, false), "camera.mount");
        assert_eq!(line_of(text, text.find("z = 1").unwrap()), 9);
    }

    #[test]
    fn fault_windows_in_steps() {
        assert_eq!(fault_window(30.0, 2.0, 0.1), Some((300, 320)));
        assert_eq!(fault_window(75.0, 0.0, 0.1), Some((750, 751)));
        assert_eq!(fault_window(0.05, 0.0, 0.1), Some((1, 2)));
        assert_eq!(fault_window(0.0, 0.0, 0.1), Some((0, 1)));
        // Saturating casts used to overflow `first + n` (a panic in debug builds).
        assert_eq!(fault_window(1e30, 1.0, 0.1), None);
        assert_eq!(fault_window(1.0, 1e30, 0.1), None);
    }
}
