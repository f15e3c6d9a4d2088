//! Metrics of a run from plain per-step records (so simulated and real-data runs share
//! them): position and squared position error per step (the paper's Fig. 11–12) for
//! odometry and estimate, ATE (RMSE of position), final and heading errors, robot NEES
//! (3-dof, heading residual wrapped), NIS, landmark RMSE, time per step; and the Monte
//! Carlo mean NEES with its two-sided χ² band.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use vslam_geometry::{Pose2, angle_diff};

use crate::EvalError;
use vslam_ekf::chi2_quantile;
use vslam_map::World;

/// What a run records at each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Time \[s\].
    pub t: f64,
    /// True pose.
    pub truth: Pose2,
    /// Odometry-only dead-reckoning pose.
    pub odometry: Pose2,
    /// The estimator's pose.
    pub estimate: Pose2,
    /// The estimator's 3×3 pose covariance (x, y, θ).
    pub estimate_cov: Matrix3<f64>,
    /// Normalized innovation squared of the step's update, if there was one.
    pub nis: Option<f64>,
    /// Degrees of freedom of `nis` (2 per matched image point).
    pub nis_dof: usize,
    /// Landmarks in the state after the step.
    pub landmarks_mapped: usize,
    /// Wall-clock time of the step \[s\].
    pub step_seconds: f64,
}

/// Errors of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepErrors {
    /// Time \[s\].
    pub t: f64,
    /// ‖odometry − truth‖ in the plane \[m\].
    pub odometry_error: f64,
    /// Its square \[m²\].
    pub odometry_sq_error: f64,
    /// ‖estimate − truth‖ in the plane \[m\].
    pub estimate_error: f64,
    /// Its square \[m²\].
    pub estimate_sq_error: f64,
    /// Heading error of the odometry, wrap(θ_odo − θ_true) \[rad\].
    pub odometry_heading_error: f64,
    /// Heading error of the estimate, wrap(θ_est − θ_true) \[rad\].
    pub estimate_heading_error: f64,
    /// Robot NEES of the estimate (none where the covariance is singular).
    pub nees: Option<f64>,
}

/// Planar distance between two poses \[m\].
pub fn position_error(truth: &Pose2, other: &Pose2) -> f64 {
    (other.x - truth.x).hypot(other.y - truth.y)
}

/// Wrapped heading error wrap(θ_other − θ_truth) \[rad\].
pub fn heading_error(truth: &Pose2, other: &Pose2) -> f64 {
    angle_diff(other.theta, truth.theta)
}

/// Robot NEES eᵀ P⁻¹ e with e = (x̂ − x, ŷ − y, wrap(θ̂ − θ)); `None` when P is not
/// positive definite (e.g. the zero covariance at the start) or not finite.
///
/// ```
/// use vslam_eval::robot_nees;
/// use vslam_geometry::Pose2;
/// use nalgebra::Matrix3;
/// let p = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.25, 1.0, 0.01));
/// let n = robot_nees(&Pose2::identity(), &Pose2::new(0.5, 0.0, 0.1), &p).unwrap();
/// assert!((n - 2.0).abs() < 1e-12);
/// ```
pub fn robot_nees(truth: &Pose2, estimate: &Pose2, cov: &Matrix3<f64>) -> Option<f64> {
    let e = Vector3::new(
        estimate.x - truth.x,
        estimate.y - truth.y,
        heading_error(truth, estimate),
    );
    let sym = 0.5 * (cov + cov.transpose());
    let chol = sym.cholesky()?;
    let n = e.dot(&chol.solve(&e));
    n.is_finite().then_some(n)
}

impl StepErrors {
    /// The errors of one record.
    pub fn of(r: &StepRecord) -> Self {
        let eo = position_error(&r.truth, &r.odometry);
        let ee = position_error(&r.truth, &r.estimate);
        Self {
            t: r.t,
            odometry_error: eo,
            odometry_sq_error: eo * eo,
            estimate_error: ee,
            estimate_sq_error: ee * ee,
            odometry_heading_error: heading_error(&r.truth, &r.odometry),
            estimate_heading_error: heading_error(&r.truth, &r.estimate),
            nees: robot_nees(&r.truth, &r.estimate, &r.estimate_cov),
        }
    }
}

/// The errors of every record.
pub fn step_errors(records: &[StepRecord]) -> Vec<StepErrors> {
    records.iter().map(StepErrors::of).collect()
}

/// A landmark estimate at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatedLandmark {
    /// The feature's identity (the world landmark's id in simulation).
    pub feature_id: u64,
    /// Estimated position \[m\].
    pub mean: Vector3<f64>,
    /// Its 3×3 covariance.
    pub cov: Matrix3<f64>,
}

/// A landmark estimate compared with the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkError {
    /// The feature's identity.
    pub feature_id: u64,
    /// Estimated position \[m\].
    pub estimate: Vector3<f64>,
    /// Standard deviations along x, y, z \[m\].
    pub sigma: Vector3<f64>,
    /// True position, if the world has this id.
    pub truth: Option<Vector3<f64>>,
    /// ‖estimate − truth‖ \[m\], if known.
    pub error: Option<f64>,
}

/// Each estimated landmark against the world's truth.
pub fn landmark_errors(landmarks: &[EstimatedLandmark], world: &World) -> Vec<LandmarkError> {
    landmarks
        .iter()
        .map(|l| {
            let truth = world.get(l.feature_id).map(|w| w.position);
            LandmarkError {
                feature_id: l.feature_id,
                estimate: l.mean,
                sigma: l.cov.diagonal().map(|v| v.max(0.0).sqrt()),
                truth,
                error: truth.map(|t| norm(&(l.mean - t))),
            }
        })
        .collect()
}

/// RMSE of the landmark position errors, over those with a known truth; `None` if none.
pub fn landmark_rmse(errors: &[LandmarkError]) -> Option<f64> {
    rms(errors.iter().filter_map(|e| e.error))
}

/// Below this a plain sum of squares may have lost digits to underflow (√ of the smallest
/// normal `f64` is 1.5e-154).
const SMALLEST_PLAIN: f64 = 1e-150;

/// ‖v‖ without overflow or underflow: the plain √(Σ vᵢ²) where that is safe, else scaled
/// by the largest |vᵢ| (finite wherever the true norm is representable).
pub(crate) fn norm(v: &Vector3<f64>) -> f64 {
    let plain = v.norm();
    if plain.is_finite() && (plain >= SMALLEST_PLAIN || plain == 0.0 && v.iter().all(|x| *x == 0.0))
    {
        return plain;
    }
    let scale = v.amax();
    if !v.iter().all(|x| x.is_finite()) || scale == 0.0 {
        return plain;
    }
    scale * (v / scale).norm()
}

/// Root mean square, `None` for no value. The plain √(Σ vᵢ² / n) where that neither
/// overflows nor underflows, else scaled by the largest |vᵢ|: finite values always give
/// a finite RMS (it is at most the largest of them); NaN if any value is NaN, +∞ if any
/// is infinite.
pub(crate) fn rms(values: impl Iterator<Item = f64>) -> Option<f64> {
    let values: Vec<f64> = values.collect();
    let plain = mean(values.iter().map(|v| v * v)).map(f64::sqrt)?;
    if plain.is_finite() && (plain >= SMALLEST_PLAIN || values.iter().all(|v| *v == 0.0)) {
        return Some(plain);
    }
    if values.iter().any(|v| v.is_nan()) {
        return Some(f64::NAN);
    }
    let scale = values.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
    if !scale.is_finite() || scale == 0.0 {
        return Some(scale);
    }
    mean(values.iter().map(|v| (v / scale).powi(2))).map(|m| scale * m.sqrt())
}

/// Arithmetic mean, `None` for no value. The plain Σ vᵢ / n where the sum is finite,
/// else Σ (vᵢ / n), so that finite values always give a finite mean.
pub(crate) fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let values: Vec<f64> = values.collect();
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let sum: f64 = values.iter().fold(0.0, |s, v| s + v);
    if sum.is_finite() || !values.iter().all(|v| v.is_finite()) {
        return Some(sum / n);
    }
    Some(values.iter().fold(0.0, |s, v| s + v / n))
}

/// The two-sided band of a mean of `runs` NEES values with `dof` degrees of freedom each:
/// K·NEES̄ ~ χ²(dof·K), so the band is
/// \[χ²⁻¹((1−c)/2, dof·K) / K, χ²⁻¹((1+c)/2, dof·K) / K\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NeesBand {
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Number of runs K averaged.
    pub runs: usize,
    /// Degrees of freedom of one NEES.
    pub dof: usize,
    /// Confidence c (e.g. 0.95).
    pub confidence: f64,
}

impl NeesBand {
    /// The band for `runs` runs of `dof`-dimensional NEES at confidence `confidence`.
    ///
    /// # Errors
    /// [`EvalError::InvalidInput`] if `runs` or `dof` is 0, `runs · dof` overflows `usize`,
    /// or `confidence` is not in (0, 1).
    ///
    /// ```
    /// use vslam_eval::NeesBand;
    /// let b = NeesBand::new(20, 3, 0.95).unwrap();
    /// assert!((b.lower - 40.48175 / 20.0).abs() < 1e-5 && (b.upper - 83.29767 / 20.0).abs() < 1e-5);
    /// ```
    pub fn new(runs: usize, dof: usize, confidence: f64) -> Result<Self, EvalError> {
        if runs == 0 || dof == 0 {
            return Err(EvalError::InvalidInput {
                reason: format!("a NEES band needs runs ≥ 1 and dof ≥ 1 (got {runs}, {dof})"),
            });
        }
        if !(confidence > 0.0 && confidence < 1.0) {
            return Err(EvalError::InvalidInput {
                reason: format!("confidence {confidence} is not in (0, 1)"),
            });
        }
        let k = runs
            .checked_mul(dof)
            .ok_or_else(|| EvalError::InvalidInput {
                reason: format!("a NEES band of {runs} runs × {dof} dof overflows the χ² dof"),
            })?;
        let quantile = |p: f64| {
            chi2_quantile(k, p).map_err(|e| EvalError::InvalidInput {
                reason: format!("χ² quantile: {e}"),
            })
        };
        let tail = (1.0 - confidence) / 2.0;
        Ok(Self {
            lower: quantile(tail)? / runs as f64,
            upper: quantile(1.0 - tail)? / runs as f64,
            runs,
            dof,
            confidence,
        })
    }

    /// True if `value` lies in \[lower, upper\].
    pub fn contains(&self, value: f64) -> bool {
        value >= self.lower && value <= self.upper
    }
}

/// Mean NEES per step over K runs, the band, and the fraction of steps inside it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarloNees {
    /// Mean NEES per step; `None` at steps where some run has no NEES.
    pub mean: Vec<Option<f64>>,
    /// The 95 % (or other) band of the mean.
    pub band: NeesBand,
    /// Steps with a mean.
    pub steps_counted: usize,
    /// Fraction of those inside the band (`None` if there are none).
    pub fraction_inside: Option<f64>,
}

/// Monte Carlo NEES: `runs[k][i]` is run k's NEES at step i (all runs equally long).
///
/// ```
/// use vslam_eval::monte_carlo_nees;
/// let runs = vec![vec![None, Some(2.0), Some(3.0)], vec![None, Some(4.0), Some(30.0)]];
/// let mc = monte_carlo_nees(&runs, 3, 0.95).unwrap();
/// assert_eq!(mc.mean, vec![None, Some(3.0), Some(16.5)]);
/// assert_eq!(mc.steps_counted, 2);
/// assert_eq!(mc.fraction_inside, Some(0.5));
/// ```
pub fn monte_carlo_nees(
    runs: &[Vec<Option<f64>>],
    dof: usize,
    confidence: f64,
) -> Result<MonteCarloNees, EvalError> {
    let band = NeesBand::new(runs.len(), dof, confidence)?;
    let n = runs[0].len();
    if let Some((k, r)) = runs.iter().enumerate().find(|(_, r)| r.len() != n) {
        return Err(EvalError::InvalidInput {
            reason: format!("run {k} has {} steps, run 0 has {n}", r.len()),
        });
    }
    let mean: Vec<Option<f64>> = (0..n)
        .map(|i| {
            let mut sum = 0.0;
            for r in runs {
                sum += r[i]?;
            }
            Some(sum / runs.len() as f64)
        })
        .collect();
    let counted: Vec<f64> = mean.iter().flatten().copied().collect();
    let inside = counted.iter().filter(|&&m| band.contains(m)).count();
    Ok(MonteCarloNees {
        steps_counted: counted.len(),
        fraction_inside: (!counted.is_empty()).then(|| inside as f64 / counted.len() as f64),
        mean,
        band,
    })
}

/// The stacked NIS of a set of updates, each against the two-sided band of its own
/// χ²(dof) distribution: for a consistent filter `fraction_inside` is near the band's
/// confidence and `mean_nis_per_dof` near 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepNis {
    /// Updates counted.
    pub updates: usize,
    /// The band's confidence (0.95).
    pub confidence: f64,
    /// Fraction of the updates whose NIS lies inside its band (`None` without updates).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fraction_inside: Option<f64>,
    /// Fraction above the band (over-confidence shows here).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fraction_above: Option<f64>,
    /// Σ NIS / Σ dof (`None` without updates).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_nis_per_dof: Option<f64>,
}

/// [`StepNis`] of the updates `(nis, dof)` (a zero dof is an error).
///
/// ```
/// use vslam_eval::step_nis;
/// let s = step_nis(&[(2.0, 2), (30.0, 2), (0.001, 2)], 0.95).unwrap();
/// assert_eq!(s.updates, 3);
/// assert_eq!(s.fraction_above, Some(1.0 / 3.0));
/// assert_eq!(s.fraction_inside, Some(1.0 / 3.0)); // 0.001 is below χ²₂'s 2.5 % point
/// ```
///
/// # Errors
/// [`EvalError::InvalidInput`] for a dof of 0 or a confidence outside (0, 1).
pub fn step_nis(updates: &[(f64, usize)], confidence: f64) -> Result<StepNis, EvalError> {
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(EvalError::InvalidInput {
            reason: format!("confidence {confidence} is not in (0, 1)"),
        });
    }
    let tail = (1.0 - confidence) / 2.0;
    let (mut inside, mut above, mut nis, mut dofs) = (0usize, 0usize, 0.0, 0usize);
    let mut bands: std::collections::HashMap<usize, (f64, f64)> = Default::default();
    for &(value, dof) in updates {
        let band = match bands.get(&dof) {
            Some(b) => *b,
            None => {
                let q = |p: f64| {
                    chi2_quantile(dof, p).map_err(|e| EvalError::InvalidInput {
                        reason: format!("NIS band of {dof} dof: {e}"),
                    })
                };
                *bands.entry(dof).or_insert((q(tail)?, q(1.0 - tail)?))
            }
        };
        if value > band.1 {
            above += 1;
        } else if value >= band.0 {
            inside += 1;
        }
        nis += value;
        dofs += dof;
    }
    let n = updates.len();
    let of = |k: usize| (n > 0).then(|| k as f64 / n as f64);
    Ok(StepNis {
        updates: n,
        confidence,
        fraction_inside: of(inside),
        fraction_above: of(above),
        mean_nis_per_dof: (dofs > 0).then(|| nis / dofs as f64),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A record with a fixed covariance diag(0.01, 0.04, 0.0025) and 2 ms of step time
    /// (shared with the summary's tests).
    pub(crate) fn record(t: f64, truth: Pose2, odometry: Pose2, estimate: Pose2) -> StepRecord {
        StepRecord {
            t,
            truth,
            odometry,
            estimate,
            estimate_cov: Matrix3::from_diagonal(&Vector3::new(0.01, 0.04, 0.0025)),
            nis: None,
            nis_dof: 0,
            landmarks_mapped: 0,
            step_seconds: 0.002,
        }
    }

    /// Squaring overflowed for errors near 1e308 (the RMSE became +∞, `null` in
    /// summary.json) and underflowed to 0 for errors near 1e-200; both are representable.
    #[test]
    fn rms_mean_and_norm_are_finite_for_finite_values() {
        let huge = [1e308, 1e308, 0.0];
        let r = rms(huge.iter().copied()).unwrap();
        assert!(
            (r / (1e308 * (2.0f64 / 3.0).sqrt()) - 1.0).abs() < 1e-12,
            "{r}"
        );
        let tiny = rms([3e-200, 4e-200].into_iter()).unwrap();
        assert!(
            (tiny / (12.5f64.sqrt() * 1e-200) - 1.0).abs() < 1e-12,
            "{tiny}"
        );
        assert_eq!(rms([0.0, 0.0].into_iter()), Some(0.0));
        assert_eq!(rms(std::iter::empty()), None);
        assert!(rms([1.0, f64::NAN].into_iter()).unwrap().is_nan());
        assert_eq!(rms([1.0, f64::INFINITY].into_iter()), Some(f64::INFINITY));
        // Plain values keep the plain computation's bits.
        assert_eq!(rms([3.0, 4.0].into_iter()), Some(12.5f64.sqrt()));
        let m = mean([f64::MAX, f64::MAX].into_iter()).unwrap();
        assert_eq!(m, f64::MAX);
        assert_eq!(mean([1.0, 2.0].into_iter()), Some(1.5));
        let v = Vector3::new(1e308, 1e308, 0.0);
        assert!((norm(&v) / (1e308 * 2.0f64.sqrt()) - 1.0).abs() < 1e-12);
        assert_eq!(norm(&Vector3::new(3.0, 4.0, 0.0)), 5.0);
        assert!((norm(&Vector3::new(3e-200, 4e-200, 0.0)) / 5e-200 - 1.0).abs() < 1e-12);
        assert!(norm(&Vector3::new(f64::NAN, 0.0, 0.0)).is_nan());
    }

    #[test]
    fn step_errors_of_one_record() {
        let r = record(
            0.5,
            Pose2::new(1.0, 1.0, 3.1),
            Pose2::new(4.0, 5.0, -3.1),
            Pose2::new(1.1, 1.2, 3.0),
        );
        let e = StepErrors::of(&r);
        assert_eq!(e.t, 0.5);
        assert!((e.odometry_error - 5.0).abs() < 1e-12);
        assert!((e.odometry_sq_error - 25.0).abs() < 1e-12);
        assert!((e.estimate_sq_error - 0.05).abs() < 1e-12);
        assert!((e.estimate_error - 0.05f64.sqrt()).abs() < 1e-12);
        // −3.1 − 3.1 wraps to 2π − 6.2.
        let wrapped = 2.0 * std::f64::consts::PI - 6.2;
        assert!((e.odometry_heading_error - wrapped).abs() < 1e-12);
        assert!((e.estimate_heading_error + 0.1).abs() < 1e-12);
        // 0.1²/0.01 + 0.2²/0.04 + 0.1²/0.0025 = 1 + 1 + 4.
        assert!((e.nees.unwrap() - 6.0).abs() < 1e-9);
        assert_eq!(step_errors(&[r, r]), vec![e, e]);
    }

    #[test]
    fn nees_is_none_for_a_singular_covariance_and_wraps_heading() {
        let truth = Pose2::new(0.0, 0.0, 3.1);
        let est = Pose2::new(0.0, 0.0, -3.1);
        assert_eq!(robot_nees(&truth, &est, &Matrix3::zeros()), None);
        let p = Matrix3::identity() * 0.01;
        let e = 2.0 * std::f64::consts::PI - 6.2;
        assert!((robot_nees(&truth, &est, &p).unwrap() - e * e / 0.01).abs() < 1e-9);
    }

    #[test]
    fn monte_carlo_band_and_errors() {
        let b = NeesBand::new(20, 3, 0.95).unwrap();
        assert!((b.lower * 20.0 - 40.48175).abs() < 1e-4);
        assert!((b.upper * 20.0 - 83.29767).abs() < 1e-4);
        assert!(b.contains(3.0) && !b.contains(1.9) && !b.contains(4.2));
        let bad = vec![vec![Some(1.0)], vec![Some(1.0), Some(2.0)]];
        assert!(monte_carlo_nees(&bad, 3, 0.95).is_err());
        assert!(monte_carlo_nees(&[], 3, 0.95).is_err());
    }

    /// `runs · dof` was an unchecked multiply (a panic in debug builds, a wrong band in
    /// release); it is an error naming both now.
    #[test]
    fn nees_band_with_overflowing_dof_is_an_error() {
        let err = NeesBand::new(usize::MAX, 3, 0.95).unwrap_err();
        assert!(matches!(err, EvalError::InvalidInput { .. }), "{err:?}");
        let message = err.to_string();
        assert!(
            message.contains(&usize::MAX.to_string()) && message.contains("overflows"),
            "{message}"
        );
        assert!(NeesBand::new(usize::MAX / 2 + 1, 2, 0.95).is_err());
    }
}
