//! Range checks of a scenario: every value, with errors naming the dotted key
//! (`camera.alpha_u`, `faults[1].at`, `slam.init.min_parallax_deg`).

use crate::SimError;

use super::{FaultConfig, MAX_STEPS, MAX_WORLD_LANDMARKS, PanTiltConfig, Scenario, WorldConfig};

impl Scenario {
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
        if let Some(images) = &self.images {
            images.validate()?;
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
        in_range("odometry.scale_v", o.scale_v, 0.5, 2.0)?;
        in_range("odometry.scale_omega", o.scale_omega, 0.5, 2.0)?;
        in_range("odometry.bias_omega", o.bias_omega, -0.5, 0.5)?;
        if let Some(c) = &self.calibration {
            non_negative("calibration.prior.sigma_scale_v", c.prior.sigma_scale_v)?;
            non_negative(
                "calibration.prior.sigma_scale_omega",
                c.prior.sigma_scale_omega,
            )?;
            non_negative(
                "calibration.prior.sigma_bias_omega",
                c.prior.sigma_bias_omega,
            )?;
            non_negative("calibration.walk.scale_v", c.walk.scale_v)?;
            non_negative("calibration.walk.scale_omega", c.walk.scale_omega)?;
            non_negative("calibration.walk.bias_omega", c.walk.bias_omega)?;
        }
        self.validate_faults()?;
        self.validate_camera()?;
        self.validate_pan_tilt()?;
        self.validate_map_size()?;
        self.slam.validate().map_err(|e| match e {
            vslam_map::MapError::InvalidConfig {
                name,
                value,
                reason,
            } => SimError::out_of_range(format!("slam.{name}"), value, reason),
            other => SimError::InvalidInput {
                reason: format!("slam: {other}"),
            },
        })?;
        self.validate_path()
    }

    /// The map cannot come to hold more than its landmark model's
    /// [`LandmarkModel::max_mapped`](super::LandmarkModel::max_mapped)
    /// ([`MAX_MAPPED_LANDMARKS`](super::MAX_MAPPED_LANDMARKS) points).
    fn validate_map_size(&self) -> Result<(), SimError> {
        let world = world_landmarks(&self.world);
        let limit = self.slam.retire.map_limit.map(|l| l.max_landmarks.get());
        let mapped = limit.map_or(world, |l| world.min(l as f64));
        let most = self.landmark_model.max_mapped();
        let model = match self.landmark_model {
            super::LandmarkModel::Point => "",
            super::LandmarkModel::InverseDepth => " inverse-depth",
        };
        if mapped > most as f64 {
            return Err(match limit {
                Some(l) => SimError::out_of_range(
                    "slam.retire.map_limit.max_landmarks",
                    l as f64,
                    format!(
                        "the world has {world:.0} landmarks and at most {most}{model} landmarks may be mapped (7.2 GB of covariance)"
                    ),
                ),
                None => SimError::out_of_range(
                    "slam.retire.map_limit",
                    world,
                    format!(
                        "the world has {world:.0} landmarks and the map is unbounded: at most {most}{model} landmarks may be mapped (7.2 GB of covariance); set slam.retire.map_limit = {{ max_landmarks = N }} with N ≤ {most}"
                    ),
                ),
            });
        }
        Ok(())
    }

    /// The robot's true path (seed-independent: the controller acts on the truth) stays in
    /// the world at every step: inside a room's walls, or within the camera's range of a
    /// random field's box. A lift that carries it through a wall is refused here.
    fn validate_path(&self) -> Result<(), SimError> {
        let (x_range, y_range, what) = match &self.world {
            WorldConfig::Room(r) => (
                [r.center[0] - r.width / 2.0, r.center[0] + r.width / 2.0],
                [r.center[1] - r.depth / 2.0, r.center[1] + r.depth / 2.0],
                "inside the room",
            ),
            WorldConfig::Random(f) => {
                let m = self.camera.max_range;
                (
                    [f.x[0] - m, f.x[1] + m],
                    [f.y[0] - m, f.y[1] + m],
                    "within camera.max_range of the landmarks' box",
                )
            }
        };
        let inside =
            |x: f64, y: f64| x > x_range[0] && x < x_range[1] && y > y_range[0] && y < y_range[1];
        let mut motion = crate::simulator::TrueMotion::new(self)?;
        for m in 0..self.step_count() {
            let step = motion.advance(m, self.dt);
            let p = motion.pose;
            if !inside(p.x, p.y) {
                let during = step
                    .fault
                    .map(|f| format!(" during faults[{}] ({})", f.index, f.kind.as_str()))
                    .unwrap_or_default();
                return Err(SimError::InvalidWorld {
                    reason: format!(
                        "at t = {:.1} s{during} the robot's true position ({:.2}, {:.2}) leaves the world: it must stay {what}, x in ({}, {}), y in ({}, {})",
                        (m + 1) as f64 * self.dt,
                        p.x,
                        p.y,
                        x_range[0],
                        x_range[1],
                        y_range[0],
                        y_range[1]
                    ),
                });
            }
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
                FaultConfig::Outage(o) => {
                    if !(o.duration > 0.0) {
                        return Err(SimError::out_of_range(
                            key("duration"),
                            o.duration,
                            "an outage must last > 0 s",
                        ));
                    }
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
        // Every event happens within the run: one that starts or ends after its last
        // motion step could never be recovered from (and was reported as never recovered).
        let steps = self.step_count();
        let end_s = steps as f64 * self.dt;
        for (i, (first, end)) in windows.iter().enumerate() {
            let f = &self.faults[i];
            if *first >= steps {
                return Err(SimError::out_of_range(
                    format!("faults[{i}].at"),
                    f.at(),
                    format!("starts after the run's end at {end_s} s"),
                ));
            }
            if *end > steps {
                return Err(SimError::out_of_range(
                    format!("faults[{i}].duration"),
                    f.duration(),
                    format!(
                        "the event from {} s ends at {} s, after the run's end at {end_s} s",
                        f.at(),
                        *end as f64 * self.dt
                    ),
                ));
            }
        }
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
                    if !(room_landmarks(r) <= MAX_WORLD_LANDMARKS as f64) {
                        return Err(SimError::out_of_range(
                            "world.spacing",
                            s,
                            format!(
                                "gives {:.0} landmarks on the walls, more than the limit of {MAX_WORLD_LANDMARKS}",
                                room_landmarks(r)
                            ),
                        ));
                    }
                }
                (None, Some(n)) => {
                    let most = MAX_WORLD_LANDMARKS / 4;
                    if !(1..=most).contains(&u64::from(n)) {
                        return Err(SimError::out_of_range(
                            "world.per_wall",
                            f64::from(n),
                            format!(
                                "must be in [1, {most}] (four walls: at most {MAX_WORLD_LANDMARKS} landmarks)"
                            ),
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
            if !(1..=MAX_WORLD_LANDMARKS).contains(&u64::from(f.count)) {
                return Err(SimError::out_of_range(
                    "world.count",
                    f64::from(f.count),
                    format!("must be in [1, {MAX_WORLD_LANDMARKS}]"),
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

/// The number of landmarks a room's walls carry (as [`crate::world_from_config`] places
/// them: `per_wall` on each wall, or ⌊length / spacing⌋ and at least one), as a float so
/// that a tiny spacing cannot overflow.
fn room_landmarks(r: &super::RoomConfig) -> f64 {
    match (r.per_wall, r.spacing) {
        (Some(n), _) => 4.0 * f64::from(n),
        (None, Some(s)) => 2.0 * ((r.width / s).floor().max(1.0) + (r.depth / s).floor().max(1.0)),
        (None, None) => 4.0,
    }
}

/// The number of landmarks of a (valid) world table.
pub(crate) fn world_landmarks(world: &WorldConfig) -> f64 {
    match world {
        WorldConfig::Room(r) => room_landmarks(r),
        WorldConfig::Random(f) => f64::from(f.count),
    }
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

#[cfg(test)]
mod tests {
    use super::*;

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
