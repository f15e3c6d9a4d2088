//! The merged timeline of a robot: odometry and measurements in time order, one step per
//! distinct time stamp, each integrating the control in effect over its own interval.

use crate::{Control, MeasurementRow, MrclamRobot};

/// One filter step: predict with `control` over `dt`, then update with `measurements`.
///
/// The step covers the interval (t − dt, t]. `control` is the latest odometry row at or
/// before the interval's start, so each odometry row is integrated over exactly its own
/// interval (up to the next odometry row), split at measurement times.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The step's time \[s\]: the end of its interval, the time of its measurements.
    pub t: f64,
    /// Interval length \[s\] since the previous step (0 for the first step).
    pub dt: f64,
    /// The control u = (v, ω) in effect during the interval.
    pub control: Control,
    /// The landmark sightings stamped `t` (possibly none).
    pub measurements: Vec<MeasurementRow>,
}

impl MrclamRobot {
    /// The whole run as steps: one per distinct time stamp among the odometry rows and
    /// the kept measurements, from the first odometry row on.
    ///
    /// The first step is at the first odometry time with dt = 0 (it applies any
    /// measurements stamped then). Σ dt = last time − first odometry time. Odometry rows
    /// that share a time stamp last one wins (see [`DropCounts::superseded_odometry`]).
    /// Measurements after the last odometry row integrate that row's control.
    ///
    /// [`DropCounts::superseded_odometry`]: crate::DropCounts::superseded_odometry
    pub fn steps(&self) -> Vec<Step> {
        self.steps_until(f64::INFINITY)
    }

    /// The steps with t ≤ `t_end` (an absolute time stamp, s).
    pub fn steps_until(&self, t_end: f64) -> Vec<Step> {
        StepIter::new(self, t_end).collect()
    }

    /// The steps of the first `duration_s` seconds after the first odometry row
    /// (t ≤ t₀ + `duration_s`), e.g. "the first 120 s of a robot".
    pub fn steps_for(&self, duration_s: f64) -> Vec<Step> {
        match self.first_odometry_time() {
            Some(t0) => self.steps_until(t0 + duration_s),
            None => Vec::new(),
        }
    }

    /// The steps as a lazy iterator (same sequence as [`MrclamRobot::steps`]), for runs
    /// that should not hold every step in memory.
    pub fn iter_steps(&self) -> impl Iterator<Item = Step> + '_ {
        StepIter::new(self, f64::INFINITY)
    }
}

/// Merges the sorted odometry and measurement streams.
struct StepIter<'a> {
    robot: &'a MrclamRobot,
    t_end: f64,
    /// Next odometry row not yet in effect.
    i: usize,
    /// Next measurement not yet applied.
    j: usize,
    /// The control in effect from the previous step's time on.
    control: Control,
    /// The previous step's time (None before the first step).
    t_prev: Option<f64>,
}

impl<'a> StepIter<'a> {
    fn new(robot: &'a MrclamRobot, t_end: f64) -> Self {
        let t0 = robot.first_odometry_time();
        // Measurements before the first odometry row have no pose to attach to: the
        // loader drops them; skip any a hand-built robot still has.
        let j = match t0 {
            Some(t0) => robot.measurements.partition_point(|m| m.t < t0),
            None => robot.measurements.len(),
        };
        Self {
            robot,
            t_end,
            i: 0,
            j,
            control: robot
                .odometry
                .first()
                .map(|o| o.control())
                .unwrap_or_default(),
            t_prev: None,
        }
    }
}

impl Iterator for StepIter<'_> {
    type Item = Step;

    fn next(&mut self) -> Option<Step> {
        let odometry = &self.robot.odometry;
        let measurements = &self.robot.measurements;
        let next_odo = odometry.get(self.i).map(|o| o.t);
        let next_meas = measurements.get(self.j).map(|m| m.t);
        let t = match (next_odo, next_meas) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) => a,
            (None, Some(b)) if self.t_prev.is_some() => b,
            _ => return None,
        };
        // `!(t <= t_end)` also stops on a NaN time stamp in a hand-built robot.
        if !(t <= self.t_end) {
            return None;
        }
        let dt = self.t_prev.map_or(0.0, |p| t - p);
        let control = self.control;
        let mut step_measurements = Vec::new();
        while let Some(m) = measurements.get(self.j).filter(|m| m.t <= t) {
            step_measurements.push(*m);
            self.j += 1;
        }
        while let Some(o) = odometry.get(self.i).filter(|o| o.t <= t) {
            self.control = o.control();
            self.i += 1;
        }
        self.t_prev = Some(t);
        Some(Step {
            t,
            dt,
            control,
            measurements: step_measurements,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GroundTruth, MeasurementRow, OdometryRow};

    fn robot(odo: &[(f64, f64, f64)], meas: &[f64]) -> MrclamRobot {
        MrclamRobot {
            robot: 1,
            odometry: odo
                .iter()
                .map(|&(t, v, omega)| OdometryRow { t, v, omega })
                .collect(),
            measurements: meas
                .iter()
                .enumerate()
                .map(|(k, &t)| MeasurementRow {
                    t,
                    barcode: 63,
                    subject: 6,
                    range: k as f64,
                    bearing: 0.0,
                })
                .collect(),
            groundtruth: GroundTruth::new(vec![]),
            landmarks: vec![],
            dropped: Default::default(),
        }
    }

    fn c(v: f64) -> Control {
        Control { v, omega: 0.0 }
    }

    #[test]
    fn each_odometry_row_is_integrated_over_its_own_interval_split_at_measurements() {
        // Odometry at 1, 2, 4; measurements at 1.5 (two rows), 2, 5.
        let r = robot(
            &[(1.0, 0.1, 0.0), (2.0, 0.2, 0.0), (4.0, 0.4, 0.0)],
            &[1.5, 1.5, 2.0, 5.0],
        );
        let steps = r.steps();
        let got: Vec<(f64, f64, Control, usize)> = steps
            .iter()
            .map(|s| (s.t, s.dt, s.control, s.measurements.len()))
            .collect();
        assert_eq!(
            got,
            vec![
                (1.0, 0.0, c(0.1), 0),
                (1.5, 0.5, c(0.1), 2),
                (2.0, 0.5, c(0.1), 1),
                (4.0, 2.0, c(0.2), 0),
                (5.0, 1.0, c(0.4), 1),
            ]
        );
        // Distance integrated per row: 0.1·1 + 0.2·2 + 0.4·1.
        let d: f64 = steps.iter().map(|s| s.control.v * s.dt).sum();
        assert!((d - 0.9).abs() < 1e-12);
    }

    #[test]
    fn measurements_at_the_first_odometry_time_are_in_the_first_step() {
        let r = robot(&[(1.0, 0.1, 0.0), (2.0, 0.2, 0.0)], &[1.0]);
        let s = r.steps();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].dt, s[0].measurements.len()), (0.0, 1));
    }

    #[test]
    fn duplicate_odometry_stamps_last_one_wins() {
        let r = robot(
            &[
                (1.0, 0.1, 0.0),
                (2.0, 0.2, 0.0),
                (2.0, 0.3, 0.0),
                (3.0, 0.0, 0.0),
            ],
            &[],
        );
        let s = r.steps();
        assert_eq!(s.len(), 3);
        assert_eq!(s[2].control, c(0.3));
    }

    #[test]
    fn early_measurements_are_skipped_and_no_odometry_means_no_steps() {
        let r = robot(&[(1.0, 0.1, 0.0)], &[0.5, 1.0]);
        let s = r.steps();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].measurements.len(), 1);
        assert!(robot(&[], &[0.5, 1.0]).steps().is_empty());
    }

    #[test]
    fn nan_or_unsorted_times_in_a_hand_built_robot_terminate() {
        let r = robot(
            &[(1.0, 0.1, 0.0), (f64::NAN, 0.2, 0.0), (0.5, 0.3, 0.0)],
            &[f64::NAN, 2.0, 1.5],
        );
        let steps = r.steps();
        assert!(steps.len() <= 6, "{steps:?}");
    }

    #[test]
    fn slices_end_at_the_given_time() {
        let r = robot(
            &[(1.0, 0.1, 0.0), (2.0, 0.2, 0.0), (4.0, 0.4, 0.0)],
            &[1.5, 5.0],
        );
        assert_eq!(r.steps_until(2.0).len(), 3);
        assert_eq!(r.steps_for(1.0).len(), 3);
        assert_eq!(r.steps_for(100.0), r.steps());
        assert_eq!(r.iter_steps().collect::<Vec<_>>(), r.steps());
        assert!(r.steps_until(0.5).is_empty());
        assert!(r.steps_until(f64::NAN).is_empty());
    }
}
