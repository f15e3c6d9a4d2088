//! Waypoint following: a heading controller that produces the robot's true commanded
//! velocities (v, ω) each step within velocity, turn-rate and (optionally) acceleration
//! limits, looping over the waypoints for a number of laps and then stopping.
//!
//! Bad parameters or inputs (non-finite values, negative limits or steps) are a
//! [`SimError::OutOfRange`] naming the value; nothing here panics.

use nalgebra::Vector2;
use vslam_geometry::{Pose2, angle_diff};
use vslam_sensors::Odometry;

use crate::SimError;
use crate::scenario::TrajectoryConfig;

/// Velocity and acceleration limits of the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Maximum |v| \[m/s\].
    pub max_v: f64,
    /// Maximum |ω| \[rad/s\].
    pub max_omega: f64,
    /// Maximum |dv/dt| \[m/s²\] (infinite: unlimited).
    pub max_accel: f64,
    /// Maximum |dω/dt| \[rad/s²\] (infinite: unlimited).
    pub max_angular_accel: f64,
}

impl MotionLimits {
    /// The limits of a scenario's trajectory table.
    pub fn from_config(c: &TrajectoryConfig) -> Self {
        Self {
            max_v: c.max_v,
            max_omega: c.max_omega_deg_s.to_radians(),
            max_accel: c.max_accel.unwrap_or(f64::INFINITY),
            max_angular_accel: c
                .max_angular_accel_deg_s2
                .map_or(f64::INFINITY, f64::to_radians),
        }
    }

    /// Checks the limits: `max_v` and `max_omega` finite and ≥ 0, `max_accel` and
    /// `max_angular_accel` ≥ 0 (+∞: unlimited). The error names the first bad field.
    pub fn validate(&self) -> Result<(), SimError> {
        for (key, value) in [
            ("limits.max_v", self.max_v),
            ("limits.max_omega", self.max_omega),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SimError::out_of_range(key, value, "must be finite and ≥ 0"));
            }
        }
        for (key, value) in [
            ("limits.max_accel", self.max_accel),
            ("limits.max_angular_accel", self.max_angular_accel),
        ] {
            // NaN fails the comparison; +∞ (unlimited) passes.
            if !(value >= 0.0) {
                return Err(SimError::out_of_range(
                    key,
                    value,
                    "must be ≥ 0 (infinite: unlimited)",
                ));
            }
        }
        Ok(())
    }

    /// Clamps a desired control to the limits, given the previous control and the step
    /// `dt` \[s\]: the change from `previous` is at most the acceleration limits times `dt`
    /// (so `dt = 0` keeps `previous`, within the velocity limits), and the result is
    /// within the velocity limits.
    ///
    /// # Errors
    /// [`SimError::OutOfRange`] naming the value if the limits are invalid (see
    /// [`MotionLimits::validate`]), `dt` is not finite or negative, or a velocity of
    /// `desired` or `previous` is not finite.
    pub fn clamp(
        &self,
        desired: Odometry,
        previous: Odometry,
        dt: f64,
    ) -> Result<Odometry, SimError> {
        self.validate()?;
        check_dt(dt)?;
        for (key, value) in [
            ("desired.v", desired.v),
            ("desired.omega", desired.omega),
            ("previous.v", previous.v),
            ("previous.omega", previous.omega),
        ] {
            if !value.is_finite() {
                return Err(SimError::out_of_range(key, value, "must be finite"));
            }
        }
        Ok(self.clamp_checked(desired, previous, dt))
    }

    /// [`MotionLimits::clamp`] for inputs already known to be valid (valid limits, finite
    /// velocities, finite `dt` ≥ 0), where it cannot fail.
    fn clamp_checked(&self, desired: Odometry, previous: Odometry, dt: f64) -> Odometry {
        // With dt = 0 nothing may change, even when a limit is infinite (∞·0 is NaN).
        let (dv, dw) = if dt == 0.0 {
            (0.0, 0.0)
        } else {
            (self.max_accel * dt, self.max_angular_accel * dt)
        };
        let v = desired
            .v
            .clamp(previous.v - dv, previous.v + dv)
            .clamp(-self.max_v, self.max_v);
        let omega = desired
            .omega
            .clamp(previous.omega - dw, previous.omega + dw)
            .clamp(-self.max_omega, self.max_omega);
        Odometry::new(v, omega)
    }
}

/// A pose must be finite; the error names `what.x`, `what.y` or `what.theta`.
fn check_pose(what: &str, pose: &Pose2) -> Result<(), SimError> {
    for (axis, value) in [("x", pose.x), ("y", pose.y), ("theta", pose.theta)] {
        if !value.is_finite() {
            return Err(SimError::out_of_range(
                format!("{what}.{axis}"),
                value,
                "must be finite",
            ));
        }
    }
    Ok(())
}

/// A step length must be finite and ≥ 0.
fn check_dt(dt: f64) -> Result<(), SimError> {
    if dt.is_finite() && dt >= 0.0 {
        Ok(())
    } else {
        Err(SimError::out_of_range("dt", dt, "must be finite and ≥ 0"))
    }
}

/// Follows a closed loop of waypoints: turn towards the current target at a rate
/// proportional to the heading error, drive forward at `max_v · max(0, cos e)²`, switch
/// to the next waypoint within `arrive_radius`, count a lap on each return to the first
/// waypoint, and stop after the last lap.
///
/// ```
/// use vslam_sim::{Scenario, WaypointController};
/// use vslam_geometry::Pose2;
/// let s = Scenario::default_scenario();
/// let mut c = WaypointController::from_config(&s.trajectory, &s.start.pose()).unwrap();
/// let u = c.command(&s.start.pose(), s.dt).unwrap();
/// assert!(u.v >= 0.0 && u.v <= s.trajectory.max_v);
/// // A bad step is an error, not a panic, and changes nothing.
/// assert!(c.command(&s.start.pose(), f64::NAN).is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointController {
    waypoints: Vec<Vector2<f64>>,
    limits: MotionLimits,
    arrive_radius: f64,
    heading_gain: f64,
    laps: u32,
    target: usize,
    laps_done: u32,
    last: Odometry,
}

impl WaypointController {
    /// A controller for these waypoints and limits, starting from `start` (a first
    /// waypoint already within reach counts as visited).
    ///
    /// # Errors
    /// [`SimError::OutOfRange`] naming the value if a waypoint or the start is not finite,
    /// the limits are invalid ([`MotionLimits::validate`]), `arrive_radius` is not finite
    /// and ≥ 0, or `heading_gain` is not finite.
    pub fn new(
        waypoints: Vec<Vector2<f64>>,
        limits: MotionLimits,
        arrive_radius: f64,
        heading_gain: f64,
        laps: u32,
        start: &Pose2,
    ) -> Result<Self, SimError> {
        for (i, w) in waypoints.iter().enumerate() {
            for value in [w.x, w.y] {
                if !value.is_finite() {
                    return Err(SimError::out_of_range(
                        format!("waypoints[{i}]"),
                        value,
                        "must be finite",
                    ));
                }
            }
        }
        limits.validate()?;
        if !(arrive_radius.is_finite() && arrive_radius >= 0.0) {
            return Err(SimError::out_of_range(
                "arrive_radius",
                arrive_radius,
                "must be finite and ≥ 0",
            ));
        }
        if !heading_gain.is_finite() {
            return Err(SimError::out_of_range(
                "heading_gain",
                heading_gain,
                "must be finite",
            ));
        }
        check_pose("start", start)?;
        let mut c = Self {
            waypoints,
            limits,
            arrive_radius,
            heading_gain,
            laps,
            target: 0,
            laps_done: 0,
            last: Odometry::default(),
        };
        if let Some(w) = c.waypoints.first()
            && (Vector2::new(start.x, start.y) - w).norm() < arrive_radius
        {
            c.target = 1 % c.waypoints.len();
        }
        Ok(c)
    }

    /// The controller of a scenario's trajectory table.
    ///
    /// # Errors
    /// As [`WaypointController::new`] (never for a validated scenario).
    pub fn from_config(c: &TrajectoryConfig, start: &Pose2) -> Result<Self, SimError> {
        Self::new(
            c.waypoints
                .iter()
                .map(|w| Vector2::new(w[0], w[1]))
                .collect(),
            MotionLimits::from_config(c),
            c.arrive_radius,
            c.heading_gain,
            c.laps,
            start,
        )
    }

    /// The limits this controller respects.
    pub fn limits(&self) -> &MotionLimits {
        &self.limits
    }

    /// Laps completed so far.
    pub fn laps_done(&self) -> u32 {
        self.laps_done
    }

    /// True once the last lap is done (the robot then decelerates to a stop).
    pub fn finished(&self) -> bool {
        self.laps_done >= self.laps
    }

    /// Index of the waypoint currently steered to.
    pub fn target(&self) -> usize {
        self.target
    }

    /// The command for the next `dt` seconds from the robot's (true) pose, within the
    /// limits of the previous command ([`MotionLimits::clamp`]; `dt = 0` repeats it).
    ///
    /// # Errors
    /// [`SimError::OutOfRange`] naming the value if the pose is not finite or `dt` is not
    /// finite or negative; the controller is then left unchanged.
    pub fn command(&mut self, pose: &Pose2, dt: f64) -> Result<Odometry, SimError> {
        check_pose("pose", pose)?;
        check_dt(dt)?;
        // The limits were validated by `new`, and the desired and last commands are finite
        // for a finite pose (finite waypoints and gain), so the clamp cannot fail.
        let desired = self.desired(pose);
        self.last = self.limits.clamp_checked(desired, self.last, dt);
        Ok(self.last)
    }

    /// Holds the robot (e.g. while it is lifted): the command is zero, immediately.
    pub fn hold(&mut self) -> Odometry {
        self.last = Odometry::default();
        self.last
    }

    fn desired(&mut self, pose: &Pose2) -> Odometry {
        if self.finished() || self.waypoints.is_empty() {
            return Odometry::default();
        }
        let p = Vector2::new(pose.x, pose.y);
        // Advance past every waypoint already within reach (at most one loop's worth).
        for _ in 0..self.waypoints.len() {
            if (self.waypoints[self.target] - p).norm() >= self.arrive_radius {
                break;
            }
            if self.target == 0 {
                self.laps_done += 1;
                if self.finished() {
                    return Odometry::default();
                }
            }
            self.target = (self.target + 1) % self.waypoints.len();
        }
        let d = self.waypoints[self.target] - p;
        if d.norm() < self.arrive_radius {
            return Odometry::default();
        }
        let e = angle_diff(d.y.atan2(d.x), pose.theta);
        let c = e.cos().max(0.0);
        Odometry::new(self.limits.max_v * c * c, self.heading_gain * e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vslam_sensors::Unicycle;

    fn square() -> WaypointController {
        WaypointController::new(
            vec![
                Vector2::new(0.0, 0.0),
                Vector2::new(4.0, 0.0),
                Vector2::new(4.0, 4.0),
                Vector2::new(0.0, 4.0),
            ],
            MotionLimits {
                max_v: 0.5,
                max_omega: 1.0,
                max_accel: 0.5,
                max_angular_accel: 2.0,
            },
            0.3,
            2.0,
            2,
            &Pose2::identity(),
        )
        .unwrap()
    }

    #[test]
    fn follows_the_loop_within_limits_and_stops() {
        let mut c = square();
        let model = Unicycle::default();
        let dt = 0.1;
        let mut pose = Pose2::identity();
        let mut last = Odometry::default();
        let mut visited_far_corner = false;
        for _ in 0..3000 {
            let u = c.command(&pose, dt).unwrap();
            assert!(u.v.abs() <= 0.5 + 1e-12 && u.omega.abs() <= 1.0 + 1e-12);
            assert!((u.v - last.v).abs() <= 0.5 * dt + 1e-12);
            assert!((u.omega - last.omega).abs() <= 2.0 * dt + 1e-12);
            last = u;
            pose = model.propagate_pose(&pose, &u, dt).unwrap();
            visited_far_corner |= (pose.x - 4.0).hypot(pose.y - 4.0) < 0.5;
            // The path stays near the square.
            assert!(pose.x > -1.0 && pose.x < 5.0 && pose.y > -1.0 && pose.y < 5.0);
        }
        assert!(visited_far_corner);
        assert!(c.finished());
        assert_eq!(c.laps_done(), 2);
        assert!(
            pose.x.hypot(pose.y) < 1.0,
            "stopped near the start: {pose:?}"
        );
        assert_eq!(c.command(&pose, dt).unwrap(), Odometry::default());
    }

    fn unlimited() -> MotionLimits {
        MotionLimits {
            max_v: 0.5,
            max_omega: 1.0,
            max_accel: f64::INFINITY,
            max_angular_accel: f64::INFINITY,
        }
    }

    /// dt = 0 with unlimited acceleration was ∞·0 = NaN bounds and a `clamp` panic; now
    /// it repeats the previous command.
    #[test]
    fn zero_dt_without_acceleration_limits_repeats_the_last_command() {
        let waypoints = vec![Vector2::new(4.0, 0.0), Vector2::new(4.0, 4.0)];
        let mut c =
            WaypointController::new(waypoints, unlimited(), 0.3, 2.0, 1, &Pose2::identity())
                .unwrap();
        assert_eq!(
            c.command(&Pose2::identity(), 0.0).unwrap(),
            Odometry::default()
        );
        let moving = c.command(&Pose2::identity(), 0.1).unwrap();
        assert_eq!(moving, Odometry::new(0.5, 0.0));
        assert_eq!(c.command(&Pose2::identity(), 0.0).unwrap(), moving);
        // With finite limits dt = 0 also allows no change.
        let mut c = square();
        let _ = c.command(&Pose2::new(0.0, 0.0, 0.0), 0.1).unwrap();
        let last = c.command(&Pose2::new(0.0, 0.0, 0.0), 0.1).unwrap();
        assert_eq!(c.command(&Pose2::new(0.0, 0.0, 0.0), 0.0).unwrap(), last);
    }

    /// Negative or non-finite steps and poses are errors naming the value, and leave the
    /// controller as it was.
    #[test]
    fn bad_step_or_pose_is_an_error_and_changes_nothing() {
        let mut c = square();
        let _ = c.command(&Pose2::identity(), 0.1).unwrap();
        let before = c.clone();
        for dt in [-0.1, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let err = c.command(&Pose2::identity(), dt).unwrap_err();
            assert_eq!(err.key(), Some("dt"), "{err}");
            assert_eq!(c, before);
        }
        let err = c.command(&Pose2::new(f64::NAN, 0.0, 0.0), 0.1).unwrap_err();
        assert_eq!(err.key(), Some("pose.x"), "{err}");
        let err = c
            .command(&Pose2::new(0.0, 0.0, f64::INFINITY), 0.1)
            .unwrap_err();
        assert_eq!(err.key(), Some("pose.theta"), "{err}");
        assert_eq!(c, before);
    }

    /// Negative or NaN public limits used to make `f64::clamp` panic (min > max or NaN).
    #[test]
    fn bad_limits_are_errors_naming_the_field() {
        let u = Odometry::new(0.2, 0.1);
        let cases = [
            (
                MotionLimits {
                    max_v: -1.0,
                    ..unlimited()
                },
                "limits.max_v",
            ),
            (
                MotionLimits {
                    max_v: f64::NAN,
                    ..unlimited()
                },
                "limits.max_v",
            ),
            (
                MotionLimits {
                    max_omega: -0.5,
                    ..unlimited()
                },
                "limits.max_omega",
            ),
            (
                MotionLimits {
                    max_accel: -1.0,
                    ..unlimited()
                },
                "limits.max_accel",
            ),
            (
                MotionLimits {
                    max_accel: f64::NAN,
                    ..unlimited()
                },
                "limits.max_accel",
            ),
            (
                MotionLimits {
                    max_angular_accel: f64::NAN,
                    ..unlimited()
                },
                "limits.max_angular_accel",
            ),
        ];
        for (limits, key) in cases {
            let err = limits.clamp(u, u, 0.1).unwrap_err();
            assert_eq!(err.key(), Some(key), "{err}");
            let err = WaypointController::new(
                vec![Vector2::new(1.0, 0.0)],
                limits,
                0.3,
                2.0,
                1,
                &Pose2::identity(),
            )
            .unwrap_err();
            assert_eq!(err.key(), Some(key), "{err}");
        }
        let err = unlimited()
            .clamp(Odometry::new(f64::NAN, 0.0), u, 0.1)
            .unwrap_err();
        assert_eq!(err.key(), Some("desired.v"), "{err}");
        let err = unlimited()
            .clamp(u, Odometry::new(0.0, f64::NAN), 0.1)
            .unwrap_err();
        assert_eq!(err.key(), Some("previous.omega"), "{err}");
        let err = unlimited().clamp(u, u, -1.0).unwrap_err();
        assert_eq!(err.key(), Some("dt"), "{err}");
        // Zero limits are valid: nothing may move.
        let still = MotionLimits {
            max_v: 0.0,
            max_omega: 0.0,
            max_accel: 0.0,
            max_angular_accel: 0.0,
        };
        assert_eq!(
            still.clamp(u, Odometry::default(), 0.1).unwrap(),
            Odometry::default()
        );
    }

    #[test]
    fn bad_controller_parameters_are_errors() {
        let new = |w: Vector2<f64>, radius: f64, gain: f64, start: Pose2| {
            WaypointController::new(vec![w], unlimited(), radius, gain, 1, &start)
        };
        let ok = Vector2::new(1.0, 0.0);
        let id = Pose2::identity();
        let err = new(Vector2::new(f64::NAN, 0.0), 0.3, 2.0, id).unwrap_err();
        assert_eq!(err.key(), Some("waypoints[0]"), "{err}");
        let err = new(ok, f64::NAN, 2.0, id).unwrap_err();
        assert_eq!(err.key(), Some("arrive_radius"), "{err}");
        let err = new(ok, -1.0, 2.0, id).unwrap_err();
        assert_eq!(err.key(), Some("arrive_radius"), "{err}");
        let err = new(ok, 0.3, f64::INFINITY, id).unwrap_err();
        assert_eq!(err.key(), Some("heading_gain"), "{err}");
        let err = new(ok, 0.3, 2.0, Pose2::new(0.0, f64::NAN, 0.0)).unwrap_err();
        assert_eq!(err.key(), Some("start.y"), "{err}");
    }
}
