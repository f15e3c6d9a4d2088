//! Numeric Jacobians by central differences and a checker for analytic Jacobians.
//!
//! Every model in vslam proves its Jacobians with [`check_jacobian`]; a new model does the
//! same in one line (see `vslam_sensors::testing` for the model-level entry points).

use nalgebra::{SMatrix, SVector};

use crate::GeometryError;

/// Default initial relative step of the numeric Jacobian: h_i = step · max(1, |x_i|),
/// shrunk from there by Ridders' method (see [`numeric_jacobian`]).
pub const DEFAULT_STEP: f64 = 1e-3;

/// Ridders' method: shrink factor per tableau column and tableau size.
const RIDDERS_SHRINK: f64 = 1.4;
const RIDDERS_STEPS: usize = 10;

/// The numeric Jacobian ∂f/∂x at `x`, with `residual(a, b)` as the difference of two
/// outputs (use plain subtraction, or a wrapped angle difference for bearings).
///
/// Each column comes from Ridders' method (Numerical Recipes §5.7): central differences
/// D(h) = (f(x + h e_i) ⊖ f(x − h e_i)) / (2h) at steps h = step · max(1, |x_i|) / 1.4ᵏ,
/// extrapolated to h → 0 in a Richardson tableau. The entry with the smallest error
/// estimate is returned. The method adapts to both failure modes of a single fixed
/// step: truncation, for ill-conditioned models such as a far point triangulated from a
/// short baseline, and round-off, for tiny derivatives of large outputs. Steps whose
/// differences are not finite (a step that crosses a singularity) are skipped.
///
/// ```
/// use vslam_geometry::{numeric_jacobian, DEFAULT_STEP};
/// use nalgebra::{SVector, Vector2};
/// let f = |x: &SVector<f64, 2>| SVector::<f64, 1>::new(x[0] * x[0] * x[1]);
/// let j = numeric_jacobian(f, &Vector2::new(2.0, 3.0), DEFAULT_STEP, |a, b| a - b);
/// assert!((j[(0, 0)] - 12.0).abs() < 1e-10 && (j[(0, 1)] - 4.0).abs() < 1e-10);
/// ```
pub fn numeric_jacobian<const N: usize, const M: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
    step: f64,
    residual: impl Fn(&SVector<f64, M>, &SVector<f64, M>) -> SVector<f64, M>,
) -> SMatrix<f64, M, N> {
    let central = |i: usize, h: f64| {
        let mut xp = *x;
        let mut xm = *x;
        xp[i] += h;
        xm[i] -= h;
        // The actual step after rounding of x ± h.
        let dx = xp[i] - xm[i];
        residual(&f(&xp), &f(&xm)) / dx
    };
    let finite = |v: &SVector<f64, M>| v.iter().all(|e| e.is_finite());
    let gap = |a: &SVector<f64, M>, b: &SVector<f64, M>| (a - b).amax();
    let mut j = SMatrix::<f64, M, N>::zeros();
    for i in 0..N {
        let mut h = step * x[i].abs().max(1.0);
        // tableau[k]: the previous row of extrapolations (k = order).
        let mut prev: Vec<SVector<f64, M>> = Vec::new();
        let mut best: Option<SVector<f64, M>> = None;
        let mut best_err = f64::INFINITY;
        for _ in 0..RIDDERS_STEPS {
            let d = central(i, h);
            h /= RIDDERS_SHRINK;
            if !finite(&d) {
                prev.clear();
                continue;
            }
            let mut row = vec![d];
            let mut fac = RIDDERS_SHRINK * RIDDERS_SHRINK;
            for k in 1..=prev.len() {
                let next = (row[k - 1] * fac - prev[k - 1]) / (fac - 1.0);
                fac *= RIDDERS_SHRINK * RIDDERS_SHRINK;
                let err = gap(&next, &row[k - 1]).max(gap(&next, &prev[k - 1]));
                if err <= best_err {
                    best_err = err;
                    best = Some(next);
                }
                row.push(next);
            }
            if best.is_none() {
                best = Some(d);
            }
            // Stop once the highest order got worse by a good margin.
            let diverging = !prev.is_empty()
                && gap(&row[row.len() - 1], &prev[prev.len() - 1]) >= 2.0 * best_err;
            prev = row;
            if diverging {
                break;
            }
        }
        let col = best.unwrap_or_else(|| SVector::<f64, M>::from_element(f64::NAN));
        j.set_column(i, &col);
    }
    j
}

/// The relative error of an analytic Jacobian against a numeric one:
/// max |A − N| / max(max |N|, 1e-8), with the (row, col) of the worst entry.
///
/// The normalization is by the whole matrix, so structurally-zero entries are compared to
/// the matrix's scale rather than to zero.
pub fn max_relative_error<const M: usize, const N: usize>(
    analytic: &SMatrix<f64, M, N>,
    numeric: &SMatrix<f64, M, N>,
) -> (f64, usize, usize) {
    let scale = numeric.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-8);
    let mut worst = (0.0, 0, 0);
    for r in 0..M {
        for c in 0..N {
            let a = analytic[(r, c)];
            let n = numeric[(r, c)];
            let e = if a.is_finite() && n.is_finite() {
                (a - n).abs() / scale
            } else {
                f64::INFINITY
            };
            if e > worst.0 || (e.is_infinite() && worst.0.is_finite()) {
                worst = (e, r, c);
            }
        }
    }
    worst
}

/// Checks an analytic Jacobian against the central-difference Jacobian of `f` at `x`.
///
/// Returns the relative error (see [`max_relative_error`]) when it is at most `rel_tol`,
/// else [`GeometryError::JacobianMismatch`] naming the worst entry. Non-finite entries
/// always fail.
///
/// ```
/// use vslam_geometry::check_jacobian;
/// use nalgebra::{SMatrix, SVector, Vector2};
/// let f = |x: &SVector<f64, 2>| SVector::<f64, 1>::new(x[0].sin() * x[1]);
/// let x = Vector2::new(0.3f64, 2.0);
/// let good = SMatrix::<f64, 1, 2>::new(x[0].cos() * x[1], x[0].sin());
/// assert!(check_jacobian("d sin(x0) x1", f, &x, &good, 1e-6, |a, b| a - b).is_ok());
/// let bad = SMatrix::<f64, 1, 2>::new(x[0].cos(), x[0].sin());
/// assert!(check_jacobian("d sin(x0) x1", f, &x, &bad, 1e-6, |a, b| a - b).is_err());
/// ```
pub fn check_jacobian<const N: usize, const M: usize>(
    name: &str,
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
    analytic: &SMatrix<f64, M, N>,
    rel_tol: f64,
    residual: impl Fn(&SVector<f64, M>, &SVector<f64, M>) -> SVector<f64, M>,
) -> Result<f64, GeometryError> {
    let numeric = numeric_jacobian(f, x, DEFAULT_STEP, residual);
    let (err, row, col) = max_relative_error(analytic, &numeric);
    if err <= rel_tol {
        Ok(err)
    } else {
        Err(GeometryError::JacobianMismatch {
            name: name.to_owned(),
            row,
            col,
            analytic: analytic[(row, col)],
            numeric: numeric[(row, col)],
            relative_error: err,
            tolerance: rel_tol,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn exact_on_quadratics_and_detects_errors() {
        let f = |x: &SVector<f64, 3>| SVector::<f64, 2>::new(x[0] * x[1], x[2] * x[2] - x[0]);
        let x = Vector3::new(1.5, -2.0, 0.5);
        let a = SMatrix::<f64, 2, 3>::new(-2.0, 1.5, 0.0, -1.0, 0.0, 1.0);
        let e = check_jacobian("q", f, &x, &a, 1e-9, |a, b| a - b).unwrap();
        assert!(e < 1e-9);
        let mut wrong = a;
        wrong[(1, 2)] = 1.001;
        match check_jacobian("q", f, &x, &wrong, 1e-6, |a, b| a - b) {
            Err(GeometryError::JacobianMismatch { row: 1, col: 2, .. }) => {}
            other => panic!("expected a mismatch at (1, 2), got {other:?}"),
        }
    }

    #[test]
    fn nan_analytic_fails() {
        let f = |x: &SVector<f64, 1>| *x;
        let a = SMatrix::<f64, 1, 1>::new(f64::NAN);
        assert!(
            check_jacobian("id", f, &SVector::<f64, 1>::new(1.0), &a, 1.0, |a, b| a - b).is_err()
        );
    }
}
