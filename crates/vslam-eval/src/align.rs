//! Trajectory metrics: absolute trajectory error (ATE) and the best-fit SE(2) alignment
//! that trajectory-evaluation tools apply before it ("aligned ATE", path shape only).

use vslam_geometry::Pose2;

/// The rigid planar transform T = (t, R(θ)) minimizing Σᵢ |T·eᵢ − gᵢ|² over paired
/// positions (2-D Kabsch/Umeyama without scale), as the pose `truth_from_estimate`.
///
/// With centroids ē, ḡ and centred points e′, g′:
/// θ = atan2(Σ (e′ₓ g′ᵧ − e′ᵧ g′ₓ), Σ (e′ₓ g′ₓ + e′ᵧ g′ᵧ)), t = ḡ − R(θ) ē.
/// When every rotation fits equally (one point, or all points coincident) θ = 0.
///
/// `None` when the slices are empty, differ in length, or hold a non-finite value.
///
/// ```
/// use vslam_eval::best_fit_se2;
/// use vslam_geometry::Pose2;
/// let estimate = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)];
/// let truth_from_estimate = Pose2::new(2.0, -1.0, 0.5);
/// let truth: Vec<(f64, f64)> = estimate
///     .iter()
///     .map(|&(x, y)| {
///         let p = truth_from_estimate.transform_point(&vslam_geometry::nalgebra::Vector2::new(x, y));
///         (p.x, p.y)
///     })
///     .collect();
/// let t = best_fit_se2(&estimate, &truth).unwrap();
/// assert!((t.x - 2.0).abs() < 1e-12 && (t.y + 1.0).abs() < 1e-12 && (t.theta - 0.5).abs() < 1e-12);
/// ```
pub fn best_fit_se2(estimate: &[(f64, f64)], truth: &[(f64, f64)]) -> Option<Pose2> {
    if estimate.is_empty() || estimate.len() != truth.len() {
        return None;
    }
    let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    if !estimate.iter().all(finite) || !truth.iter().all(finite) {
        return None;
    }
    let n = estimate.len() as f64;
    let mean = |ps: &[(f64, f64)]| {
        let (sx, sy) = ps
            .iter()
            .fold((0.0, 0.0), |(ax, ay), p| (ax + p.0, ay + p.1));
        (sx / n, sy / n)
    };
    let (ex, ey) = mean(estimate);
    let (gx, gy) = mean(truth);
    let (mut dot, mut cross) = (0.0, 0.0);
    for (e, g) in estimate.iter().zip(truth) {
        let (ecx, ecy) = (e.0 - ex, e.1 - ey);
        let (gcx, gcy) = (g.0 - gx, g.1 - gy);
        dot += ecx * gcx + ecy * gcy;
        cross += ecx * gcy - ecy * gcx;
    }
    let theta = cross.atan2(dot);
    let (s, c) = theta.sin_cos();
    Some(Pose2::new(
        gx - (c * ex - s * ey),
        gy - (s * ex + c * ey),
        theta,
    ))
}

/// Root-mean-square position error √(Σᵢ |eᵢ − gᵢ|² / N) of paired positions, without
/// alignment (the ATE of a run that starts from the true pose).
///
/// `None` when the slices are empty, differ in length, or hold a non-finite value (as
/// [`best_fit_se2`]). Finite positions so far apart that the squared error overflows give
/// `Some(f64::INFINITY)`.
pub fn ate_rmse(estimate: &[(f64, f64)], truth: &[(f64, f64)]) -> Option<f64> {
    if estimate.is_empty() || estimate.len() != truth.len() {
        return None;
    }
    let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    if !estimate.iter().all(finite) || !truth.iter().all(finite) {
        return None;
    }
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, g)| (e.0 - g.0).powi(2) + (e.1 - g.1).powi(2))
        .sum();
    Some((sum / estimate.len() as f64).sqrt())
}

/// The ATE after the best-fit SE(2) alignment of the estimate onto the truth
/// ([`best_fit_se2`]); never larger than [`ate_rmse`] of the same pairs.
///
/// `None` in the same cases as [`best_fit_se2`] (empty or unequal slices, a non-finite value).
pub fn aligned_ate_rmse(estimate: &[(f64, f64)], truth: &[(f64, f64)]) -> Option<f64> {
    let t = best_fit_se2(estimate, truth)?;
    let (s, c) = t.theta.sin_cos();
    let aligned: Vec<(f64, f64)> = estimate
        .iter()
        .map(|&(x, y)| (t.x + c * x - s * y, t.y + s * x + c * y))
        .collect();
    ate_rmse(&aligned, truth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn apply(t: &Pose2, ps: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let (s, c) = t.theta.sin_cos();
        ps.iter()
            .map(|&(x, y)| (t.x + c * x - s * y, t.y + s * x + c * y))
            .collect()
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(best_fit_se2(&[], &[]), None);
        assert_eq!(best_fit_se2(&[(0.0, 0.0)], &[]), None);
        assert_eq!(best_fit_se2(&[(f64::NAN, 0.0)], &[(0.0, 0.0)]), None);
        assert_eq!(
            best_fit_se2(&[(1.0, 2.0)], &[(3.0, 5.0)]),
            Some(Pose2::new(2.0, 3.0, 0.0))
        );
        assert_eq!(ate_rmse(&[], &[]), None);
        assert_eq!(
            ate_rmse(&[(0.0, 0.0), (0.0, 0.0)], &[(3.0, 4.0), (0.0, 0.0)]),
            Some(12.5f64.sqrt())
        );
        assert_eq!(aligned_ate_rmse(&[(0.0, 0.0)], &[(1.0, 1.0)]), Some(0.0));
    }

    /// A NaN or infinite coordinate, in either slice and either component, gives `None`
    /// (as `best_fit_se2`), not `Some(NaN)` or `Some(inf)`.
    #[test]
    fn ate_rmse_rejects_non_finite_input() {
        let good = [(0.0, 0.0), (1.0, 2.0)];
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for (i, xy) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let mut e = good;
                if xy == 0 {
                    e[i].0 = bad;
                } else {
                    e[i].1 = bad;
                }
                assert_eq!(ate_rmse(&e, &good), None, "estimate {e:?}");
                assert_eq!(ate_rmse(&good, &e), None, "truth {e:?}");
                assert_eq!(best_fit_se2(&e, &good), None);
                assert_eq!(aligned_ate_rmse(&e, &good), None);
            }
        }
        // Finite input is unaffected.
        assert_eq!(ate_rmse(&good, &good), Some(0.0));
    }

    #[test]
    fn a_half_turn_is_recovered() {
        let e = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.5)];
        let t = Pose2::new(-3.0, 4.0, std::f64::consts::PI);
        let g = apply(&t, &e);
        let fit = best_fit_se2(&e, &g).unwrap();
        assert!((fit.x + 3.0).abs() < 1e-12 && (fit.y - 4.0).abs() < 1e-12);
        assert!((fit.theta.abs() - std::f64::consts::PI).abs() < 1e-12);
        assert!(aligned_ate_rmse(&e, &g).unwrap() < 1e-12);
    }

    fn points() -> impl Strategy<Value = Vec<(f64, f64)>> {
        prop::collection::vec((-20.0f64..20.0, -20.0f64..20.0), 3..40)
    }

    proptest! {
        #[test]
        fn a_known_rigid_transform_is_recovered(
            e in points(), x in -50.0f64..50.0, y in -50.0f64..50.0, th in -3.1f64..3.1
        ) {
            // Needs a spread of points for the rotation to be defined.
            let spread: f64 = e.iter().map(|p| (p.0 - e[0].0).abs() + (p.1 - e[0].1).abs()).sum();
            prop_assume!(spread > 1.0);
            let t = Pose2::new(x, y, th);
            let g = apply(&t, &e);
            let fit = best_fit_se2(&e, &g).unwrap();
            prop_assert!((fit.x - x).abs() < 1e-9, "{fit:?}");
            prop_assert!((fit.y - y).abs() < 1e-9, "{fit:?}");
            prop_assert!(vslam_geometry::angle_diff(fit.theta, th).abs() < 1e-9, "{fit:?}");
            prop_assert!(aligned_ate_rmse(&e, &g).unwrap() < 1e-9);
        }

        #[test]
        fn aligned_error_is_at_most_unaligned(
            pairs in prop::collection::vec(((-20.0f64..20.0, -20.0f64..20.0), (-20.0f64..20.0, -20.0f64..20.0)), 1..40)
        ) {
            let (e, g): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
            let aligned = aligned_ate_rmse(&e, &g).unwrap();
            let plain = ate_rmse(&e, &g).unwrap();
            prop_assert!(aligned <= plain + 1e-9, "{aligned} > {plain}");
        }

        #[test]
        fn the_fit_is_a_minimum(
            pairs in prop::collection::vec(((-20.0f64..20.0, -20.0f64..20.0), (-20.0f64..20.0, -20.0f64..20.0)), 2..30),
            dx in -0.1f64..0.1, dy in -0.1f64..0.1, dth in -0.1f64..0.1
        ) {
            let (e, g): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
            let fit = best_fit_se2(&e, &g).unwrap();
            let cost = |t: &Pose2| ate_rmse(&apply(t, &e), &g).unwrap();
            let perturbed = Pose2::new(fit.x + dx, fit.y + dy, fit.theta + dth);
            prop_assert!(cost(&fit) <= cost(&perturbed) + 1e-9);
        }
    }
}
