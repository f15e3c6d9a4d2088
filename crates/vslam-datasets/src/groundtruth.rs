//! Ground-truth trajectories: time-sorted true poses, interpolated (angle-aware) to the
//! estimate's times, and only where the truth exists.

use vslam_geometry::{Pose2, angle_diff, wrap_angle};

use crate::GroundTruthRow;

/// A true trajectory: poses sorted by time, interpolated between samples.
///
/// ```
/// use vslam_datasets::{GroundTruth, GroundTruthRow};
/// use vslam_geometry::Pose2;
/// let truth = GroundTruth::new(vec![
///     GroundTruthRow { t: 0.0, pose: Pose2::new(0.0, 0.0, 3.0) },
///     GroundTruthRow { t: 0.1, pose: Pose2::new(1.0, 0.0, -3.0) },
/// ]);
/// let mid = truth.interpolate(0.05).unwrap();
/// assert!((mid.x - 0.5).abs() < 1e-12);
/// // Across ±π the heading goes the short way round (through π), not through 0.
/// assert!((mid.theta.abs() - std::f64::consts::PI).abs() < 1e-12);
/// assert_eq!(truth.interpolate(0.2), None);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    rows: Vec<GroundTruthRow>,
    max_gap: f64,
}

impl GroundTruth {
    /// Largest spacing \[s\] of two samples that [`GroundTruth::interpolate`] bridges by
    /// default: 0.5 s.
    ///
    /// Chosen from MRCLAM Dataset 6: the Vicon samples come every 0.016 s (median; 99.9 %
    /// within 0.06 s); all five robots share short dropouts of up to 0.334 s, which
    /// linear interpolation bridges well (the robots drive at most 0.086 m/s and turn at
    /// most 0.57 rad/s, so such a gap spans under 3 cm of path and the chord is within
    /// about a millimetre of the arc); Robot 4's two real gaps (0.555 s and 2.03 s) are
    /// longer, and no pose is made up inside them.
    pub const DEFAULT_MAX_GAP: f64 = 0.5;

    /// A trajectory from rows, sorted stably by time, with the default maximum gap.
    pub fn new(mut rows: Vec<GroundTruthRow>) -> Self {
        rows.sort_by(|a, b| a.t.total_cmp(&b.t));
        Self {
            rows,
            max_gap: Self::DEFAULT_MAX_GAP,
        }
    }

    /// The same trajectory bridging gaps up to `max_gap` seconds (a negative or NaN
    /// value bridges none: only exact sample times are answered).
    pub fn with_max_gap(mut self, max_gap: f64) -> Self {
        self.max_gap = max_gap;
        self
    }

    /// The largest sample spacing \[s\] that is interpolated across.
    pub fn max_gap(&self) -> f64 {
        self.max_gap
    }

    /// The samples, in time order.
    pub fn rows(&self) -> &[GroundTruthRow] {
        &self.rows
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The first and last sample times, or `None` when empty.
    pub fn time_range(&self) -> Option<(f64, f64)> {
        Some((self.rows.first()?.t, self.rows.last()?.t))
    }

    /// The true pose at time `t`.
    ///
    /// At a sample time, that sample exactly. Between samples a and b with s = (t − tₐ) /
    /// (t_b − tₐ): x and y linear, θ = wrap(θₐ + s · wrap(θ_b − θₐ)) (the shorter arc).
    /// `None` before the first sample, after the last, when the two samples around `t`
    /// are more than [`GroundTruth::max_gap`] apart, or for a non-finite `t`.
    pub fn interpolate(&self, t: f64) -> Option<Pose2> {
        if !t.is_finite() {
            return None;
        }
        let idx = self.rows.partition_point(|r| r.t < t);
        let b = self.rows.get(idx)?;
        if b.t == t {
            return Some(b.pose);
        }
        let a = self.rows.get(idx.checked_sub(1)?)?;
        let gap = b.t - a.t;
        // `!(gap <= max_gap)` also refuses a NaN max_gap.
        if !(gap <= self.max_gap) || gap <= 0.0 {
            return None;
        }
        let s = (t - a.t) / gap;
        let (pa, pb) = (a.pose, b.pose);
        Some(Pose2::new(
            pa.x + s * (pb.x - pa.x),
            pa.y + s * (pb.y - pa.y),
            wrap_angle(pa.theta + s * angle_diff(pb.theta, pa.theta)),
        ))
    }

    /// Pairs each estimated pose with the true pose at its time, keeping only the times
    /// where the truth exists (see [`GroundTruth::interpolate`]): the input of ATE metrics.
    pub fn associate<'a>(
        &'a self,
        estimate: impl IntoIterator<Item = (f64, Pose2)> + 'a,
    ) -> impl Iterator<Item = Associated> + 'a {
        estimate.into_iter().filter_map(|(t, estimate)| {
            self.interpolate(t)
                .map(|truth| Associated { t, estimate, truth })
        })
    }
}

/// An estimated pose and the true pose at the same time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Associated {
    /// Time \[s\].
    pub t: f64,
    /// The estimate.
    pub estimate: Pose2,
    /// The interpolated truth.
    pub truth: Pose2,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn gt(samples: &[(f64, f64, f64, f64)]) -> GroundTruth {
        GroundTruth::new(
            samples
                .iter()
                .map(|&(t, x, y, th)| GroundTruthRow {
                    t,
                    pose: Pose2::new(x, y, th),
                })
                .collect(),
        )
    }

    #[test]
    fn exact_at_samples_linear_between() {
        let g = gt(&[
            (0.0, 0.0, 0.0, 0.0),
            (0.1, 1.0, 2.0, 0.2),
            (0.2, 1.0, 2.0, 0.2),
        ]);
        assert_eq!(g.interpolate(0.1), Some(Pose2::new(1.0, 2.0, 0.2)));
        assert_eq!(g.interpolate(0.0), Some(Pose2::new(0.0, 0.0, 0.0)));
        assert_eq!(g.interpolate(0.2), Some(Pose2::new(1.0, 2.0, 0.2)));
        let p = g.interpolate(0.025).unwrap();
        assert!((p.x - 0.25).abs() < 1e-12 && (p.y - 0.5).abs() < 1e-12);
        assert!((p.theta - 0.05).abs() < 1e-12);
    }

    #[test]
    fn heading_takes_the_short_way_across_pi() {
        let g = gt(&[(0.0, 0.0, 0.0, PI - 0.1), (0.1, 0.0, 0.0, -PI + 0.1)]);
        let quarter = g.interpolate(0.025).unwrap();
        assert!((quarter.theta - (PI - 0.05)).abs() < 1e-12, "{quarter:?}");
        let three_quarters = g.interpolate(0.075).unwrap();
        assert!(
            (three_quarters.theta - (-PI + 0.05)).abs() < 1e-12,
            "{three_quarters:?}"
        );
        // And the other way round.
        let g = gt(&[(0.0, 0.0, 0.0, -PI + 0.1), (0.1, 0.0, 0.0, PI - 0.1)]);
        assert!((g.interpolate(0.025).unwrap().theta - (-PI + 0.05)).abs() < 1e-12);
    }

    #[test]
    fn none_outside_the_range_and_across_long_gaps() {
        let g = gt(&[
            (0.0, 0.0, 0.0, 0.0),
            (0.1, 1.0, 0.0, 0.0),
            (2.1, 2.0, 0.0, 0.0),
        ]);
        assert_eq!(g.time_range(), Some((0.0, 2.1)));
        assert_eq!(g.interpolate(-0.01), None);
        assert_eq!(g.interpolate(2.2), None);
        assert_eq!(g.interpolate(1.0), None, "2 s gap is not bridged");
        assert_eq!(
            g.interpolate(2.1),
            Some(Pose2::new(2.0, 0.0, 0.0)),
            "samples still exact"
        );
        assert!(g.clone().with_max_gap(3.0).interpolate(1.0).is_some());
        assert_eq!(g.clone().with_max_gap(f64::NAN).interpolate(0.05), None);
        assert_eq!(g.interpolate(f64::NAN), None);
        assert_eq!(gt(&[]).interpolate(0.0), None);
        assert_eq!(gt(&[]).time_range(), None);
    }

    #[test]
    fn associate_keeps_only_times_with_truth() {
        let g = gt(&[(0.0, 0.0, 0.0, 0.0), (0.1, 1.0, 0.0, 0.0)]);
        let est = [
            (-1.0, Pose2::identity()),
            (0.05, Pose2::identity()),
            (0.5, Pose2::identity()),
        ];
        let pairs: Vec<Associated> = g.associate(est).collect();
        assert_eq!(pairs.len(), 1);
        assert_eq!(pairs[0].t, 0.05);
        assert!((pairs[0].truth.x - 0.5).abs() < 1e-12);
    }
}
