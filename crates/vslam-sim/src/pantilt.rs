//! The pan–tilt schedule: where the camera looks at time t. During the still phase at the
//! start it sweeps the pan once through ±`start.sweep_pan_deg` (the paper's
//! initialization); afterwards it is fixed, a sinusoidal sweep, or active: pointed at the
//! reachable landmark estimate with the largest uncertainty.

use std::f64::consts::TAU;

use nalgebra::Vector3;
use vslam_geometry::{MountOffsets, PanTilt, Pose2};

use crate::scenario::{PanTiltConfig, Scenario};

/// The schedule after the still phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PanTiltMode {
    /// A fixed setting.
    Fixed(PanTilt),
    /// pan = center + amplitude · sin(2π t / period) \[rad, s\], fixed tilt.
    Sweep {
        /// Centre of the sweep \[rad\].
        center: f64,
        /// Amplitude \[rad\].
        amplitude: f64,
        /// Period \[s\].
        period: f64,
        /// Tilt \[rad\].
        tilt: f64,
    },
    /// Point at the most uncertain reachable candidate; sweep (centre 0) when none.
    Active {
        /// Pan limit \[rad\].
        max_pan: f64,
        /// Tilt limit \[rad\].
        max_tilt: f64,
        /// Candidates farther than this from the robot are unreachable \[m\].
        max_range: f64,
        /// Fallback sweep amplitude \[rad\].
        amplitude: f64,
        /// Fallback sweep period \[s\].
        period: f64,
        /// Fallback sweep tilt \[rad\].
        tilt: f64,
    },
}

/// The pan–tilt schedule of a run: the still-phase sweep, then a [`PanTiltMode`].
///
/// ```
/// use vslam_sim::{PanTiltSchedule, Scenario};
/// use vslam_geometry::Pose2;
/// let s = Scenario::default_scenario();
/// let schedule = PanTiltSchedule::from_scenario(&s);
/// let a = schedule.open_loop(0.25 * s.start.still_seconds);
/// assert!((a.pan - s.start.sweep_pan_deg.to_radians()).abs() < 1e-9);
/// // Fixed and sweep schedules ignore the candidates.
/// assert_eq!(schedule.choose(50.0, &Pose2::identity(), &[]), schedule.open_loop(50.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanTiltSchedule {
    /// Length of the still phase \[s\].
    pub still_seconds: f64,
    /// Amplitude of the still-phase pan sweep \[rad\].
    pub still_amplitude: f64,
    /// What follows the still phase.
    pub mode: PanTiltMode,
    /// The mount, to aim the optical axis (active mode).
    pub mount: MountOffsets,
}

impl PanTiltSchedule {
    /// The schedule of a scenario (`start` and `pan_tilt` tables; the camera's mount and
    /// range for active pointing).
    pub fn from_scenario(s: &Scenario) -> Self {
        let mode = match &s.pan_tilt {
            PanTiltConfig::Fixed(f) => PanTiltMode::Fixed(PanTilt::new(
                f.pan_deg.to_radians(),
                f.tilt_deg.to_radians(),
            )),
            PanTiltConfig::Sweep(w) => PanTiltMode::Sweep {
                center: w.center_deg.to_radians(),
                amplitude: w.amplitude_deg.to_radians(),
                period: w.period,
                tilt: w.tilt_deg.to_radians(),
            },
            PanTiltConfig::Active(a) => PanTiltMode::Active {
                max_pan: a.max_pan_deg.to_radians(),
                max_tilt: a.max_tilt_deg.to_radians(),
                max_range: s.camera.max_range,
                amplitude: a.amplitude_deg.to_radians(),
                period: a.period,
                tilt: a.tilt_deg.to_radians(),
            },
        };
        Self {
            still_seconds: s.start.still_seconds,
            still_amplitude: s.start.sweep_pan_deg.to_radians(),
            mode,
            mount: s.camera.mount,
        }
    }

    /// The tilt used when nothing else decides it (the still phase, the fallback sweep).
    fn base_tilt(&self) -> f64 {
        match self.mode {
            PanTiltMode::Fixed(pt) => pt.tilt,
            PanTiltMode::Sweep { tilt, .. } | PanTiltMode::Active { tilt, .. } => tilt,
        }
    }

    /// True while the robot stands still at the start.
    pub fn in_still_phase(&self, t: f64) -> bool {
        t < self.still_seconds
    }

    /// The setting at time `t` without feedback: the still-phase sweep
    /// pan = A · sin(2π t / still_seconds), then the mode's open-loop setting
    /// (active falls back to its sweep), its time counted from the end of the still phase.
    pub fn open_loop(&self, t: f64) -> PanTilt {
        if self.in_still_phase(t) {
            let pan = self.still_amplitude * (TAU * t / self.still_seconds).sin();
            return PanTilt::new(pan, self.base_tilt());
        }
        let tr = t - self.still_seconds;
        match self.mode {
            PanTiltMode::Fixed(pt) => pt,
            PanTiltMode::Sweep {
                center,
                amplitude,
                period,
                tilt,
            } => PanTilt::new(center + amplitude * (TAU * tr / period).sin(), tilt),
            PanTiltMode::Active {
                amplitude,
                period,
                tilt,
                ..
            } => PanTilt::new(amplitude * (TAU * tr / period).sin(), tilt),
        }
    }

    /// The setting at time `t` given the robot's pose estimate and candidate landmarks
    /// `(position estimate, uncertainty)` (e.g. the trace of its covariance). Active mode
    /// (after the still phase) aims the optical axis at the candidate with the largest
    /// uncertainty among those reachable within the pan/tilt limits and range; with none
    /// reachable, and in the other modes, it is [`PanTiltSchedule::open_loop`].
    pub fn choose(
        &self,
        t: f64,
        robot_estimate: &Pose2,
        candidates: &[(Vector3<f64>, f64)],
    ) -> PanTilt {
        let PanTiltMode::Active {
            max_pan,
            max_tilt,
            max_range,
            ..
        } = self.mode
        else {
            return self.open_loop(t);
        };
        if self.in_still_phase(t) {
            return self.open_loop(t);
        }
        let mut best: Option<(f64, PanTilt)> = None;
        for (point, uncertainty) in candidates {
            if !uncertainty.is_finite() || !point.iter().all(|v| v.is_finite()) {
                continue;
            }
            let range = (point - Vector3::new(robot_estimate.x, robot_estimate.y, 0.0)).norm();
            if range > max_range {
                continue;
            }
            let Some(pt) = aim(&self.mount, robot_estimate, point) else {
                continue;
            };
            if pt.pan.abs() > max_pan || pt.tilt.abs() > max_tilt {
                continue;
            }
            if best.is_none_or(|(u, _)| *uncertainty > u) {
                best = Some((*uncertainty, pt));
            }
        }
        best.map_or_else(|| self.open_loop(t), |(_, pt)| pt)
    }
}

/// The pan and tilt that put `point` on the optical axis of a camera on `mount` at
/// `robot` (pan in (−π, π]); `None` if the point is too close to the pan axis.
///
/// A closed-form first guess from the pan and tilt joints, refined by a few fixed-point
/// iterations on the point's normalized image coordinates (camera x right, y down).
pub fn aim(mount: &MountOffsets, robot: &Pose2, point: &Vector3<f64>) -> Option<PanTilt> {
    let in_robot = robot.to_transform3().inverse().transform_point(point);
    let d = in_robot - Vector3::new(mount.x_pr, 0.0, mount.z_pr);
    let rho = d.x.hypot(d.y);
    if rho < 1e-6 {
        return None;
    }
    // Positive pan turns right (towards −y).
    let mut pan = -d.y.atan2(d.x);
    let mut tilt = (d.z - mount.z_tp - mount.z_ct).atan2(rho - mount.x_tp);
    for _ in 0..8 {
        let p = mount
            .camera_from_world(robot, PanTilt::new(pan, tilt))
            .transform_point(point);
        if !(p.z > 1e-9) {
            return None;
        }
        let (a, b) = (p.x / p.z, p.y / p.z);
        if a.abs() < 1e-12 && b.abs() < 1e-12 {
            break;
        }
        pan += a.atan();
        tilt -= b.atan();
    }
    Some(PanTilt::new(vslam_geometry::wrap_angle(pan), tilt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn aimed_points_land_on_the_principal_point(
            x in -5.0f64..5.0, y in -5.0f64..5.0, th in -3.1f64..3.1,
            r in 1.0f64..8.0, bearing in -3.1f64..3.1, z in 0.0f64..2.5,
        ) {
            let m = MountOffsets::default();
            let robot = Pose2::new(x, y, th);
            let point = Vector3::new(x + r * bearing.cos(), y + r * bearing.sin(), z);
            let pt = aim(&m, &robot, &point).unwrap();
            let p = m.camera_from_world(&robot, pt).transform_point(&point);
            prop_assert!(p.z > 0.0);
            prop_assert!((p.x / p.z).abs() < 1e-6 && (p.y / p.z).abs() < 1e-6, "{:?}", p);
        }
    }

    fn active() -> PanTiltSchedule {
        PanTiltSchedule {
            still_seconds: 2.0,
            still_amplitude: 1.0,
            mode: PanTiltMode::Active {
                max_pan: 100f64.to_radians(),
                max_tilt: 40f64.to_radians(),
                max_range: 10.0,
                amplitude: 0.5,
                period: 8.0,
                tilt: 0.1,
            },
            mount: MountOffsets::default(),
        }
    }

    #[test]
    fn aim_puts_the_point_on_the_optical_axis() {
        let m = MountOffsets::default();
        let robot = Pose2::new(1.0, -0.5, 0.7);
        for point in [
            Vector3::new(4.0, 1.0, 1.5),
            Vector3::new(-2.0, 3.0, 0.2),
            Vector3::new(1.5, -4.0, 2.4),
        ] {
            let pt = aim(&m, &robot, &point).unwrap();
            let p = m.camera_from_world(&robot, pt).transform_point(&point);
            assert!(p.z > 0.0);
            assert!(
                (p.x / p.z).abs() < 1e-9 && (p.y / p.z).abs() < 1e-9,
                "{p:?}"
            );
        }
    }

    #[test]
    fn active_points_at_the_most_uncertain_reachable_candidate() {
        let s = active();
        let robot = Pose2::identity();
        let behind = Vector3::new(-5.0, 0.1, 1.0); // needs |pan| ≈ 180°: unreachable
        let far = Vector3::new(30.0, 0.0, 1.0); // beyond max_range
        let left = Vector3::new(2.0, 2.0, 1.0);
        let ahead = Vector3::new(4.0, 0.0, 0.5);
        let candidates = [(behind, 100.0), (far, 50.0), (left, 2.0), (ahead, 1.0)];
        let pt = s.choose(10.0, &robot, &candidates);
        assert_eq!(Some(pt), aim(&s.mount, &robot, &left));
        assert!(pt.pan < 0.0, "left of the robot is a negative pan");
        // No reachable candidate: the fallback sweep.
        assert_eq!(s.choose(10.0, &robot, &candidates[..2]), s.open_loop(10.0));
        assert_eq!(s.choose(10.0, &robot, &[]), s.open_loop(10.0));
        // Still phase: the initialization sweep whatever the candidates.
        assert_eq!(s.choose(0.5, &robot, &candidates), s.open_loop(0.5));
    }

    #[test]
    fn still_phase_sweeps_both_sides_then_continues_from_the_centre() {
        let s = active();
        assert!((s.open_loop(0.5).pan - 1.0).abs() < 1e-12);
        assert!((s.open_loop(1.5).pan + 1.0).abs() < 1e-12);
        assert!(s.open_loop(2.0).pan.abs() < 1e-12);
        assert!((s.open_loop(4.0).pan - 0.5).abs() < 1e-12);
    }
}
