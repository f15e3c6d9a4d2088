//! Waypoint following: a heading controller that produces the robot's true commanded
//! velocities (v, ω) each step within velocity, turn-rate and (optionally) acceleration
//! limits, looping over the waypoints for a number of laps and then stopping.

use nalgebra::Vector2;
use vslam_geometry::{Pose2, angle_diff};
use vslam_sensors::Odometry;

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

    /// Clamps a desired control to the limits, given the previous control and the step.
    pub fn clamp(&self, desired: Odometry, previous: Odometry, dt: f64) -> Odometry {
        let dv = self.max_accel * dt;
        let dw = self.max_angular_accel * dt;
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

/// Follows a closed loop of waypoints: turn towards the current target at a rate
/// proportional to the heading error, drive forward at `max_v · max(0, cos e)²`, switch
/// to the next waypoint within `arrive_radius`, count a lap on each return to the first
/// waypoint, and stop after the last lap.
///
/// ```
/// use vslam_sim::{Scenario, WaypointController};
/// use vslam_geometry::Pose2;
/// let s = Scenario::default_scenario();
/// let mut c = WaypointController::from_config(&s.trajectory, &s.start.pose());
/// let u = c.command(&s.start.pose(), s.dt);
/// assert!(u.v >= 0.0 && u.v <= s.trajectory.max_v);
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
    pub fn new(
        waypoints: Vec<Vector2<f64>>,
        limits: MotionLimits,
        arrive_radius: f64,
        heading_gain: f64,
        laps: u32,
        start: &Pose2,
    ) -> Self {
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
        c
    }

    /// The controller of a scenario's trajectory table.
    pub fn from_config(c: &TrajectoryConfig, start: &Pose2) -> Self {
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

    /// The command for the next `dt` seconds from the robot's (true) pose.
    pub fn command(&mut self, pose: &Pose2, dt: f64) -> Odometry {
        let desired = self.desired(pose);
        let u = self.limits.clamp(desired, self.last, dt);
        self.last = u;
        u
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
    use vslam_sensors::{MotionModel, Unicycle};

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
            let u = c.command(&pose, dt);
            assert!(u.v.abs() <= 0.5 + 1e-12 && u.omega.abs() <= 1.0 + 1e-12);
            assert!((u.v - last.v).abs() <= 0.5 * dt + 1e-12);
            assert!((u.omega - last.omega).abs() <= 2.0 * dt + 1e-12);
            last = u;
            pose = model.propagate(&pose, &u.to_vector(), dt).unwrap();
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
        assert_eq!(c.command(&pose, dt), Odometry::default());
    }
}
