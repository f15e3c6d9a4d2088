//! Input checks shared by every public call: sizes, finiteness, symmetry, variances.

use faer::MatRef;

use crate::error::{EkfError, Result};

/// Relative tolerance for the symmetry check of input covariances.
pub(crate) const SYMMETRY_TOL: f64 = 1e-9;

pub(crate) fn check_len(what: &str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(EkfError::DimensionMismatch {
            what: what.to_owned(),
            expected,
            got,
        })
    }
}

pub(crate) fn check_finite_slice(what: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(EkfError::NonFinite {
            what: what.to_owned(),
            index,
            value: v[index],
        }),
    }
}

/// Checks the shape and finiteness of a matrix.
pub(crate) fn check_matrix(what: &str, m: MatRef<'_, f64>, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() != rows {
        return Err(EkfError::DimensionMismatch {
            what: format!("{what} rows"),
            expected: rows,
            got: m.nrows(),
        });
    }
    if m.ncols() != cols {
        return Err(EkfError::DimensionMismatch {
            what: format!("{what} columns"),
            expected: cols,
            got: m.ncols(),
        });
    }
    for j in 0..cols {
        for i in 0..rows {
            let value = m[(i, j)];
            if !value.is_finite() {
                return Err(EkfError::NonFinite {
                    what: what.to_owned(),
                    index: j * rows + i,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Relative slack of the positive-semidefiniteness checks: a covariance built as J Σ Jᵀ
/// meets them only up to rounding.
pub(crate) const PSD_TOL: f64 = 1e-9;

/// Checks a covariance: square `dim`×`dim`, finite, symmetric to a relative 1e-9, with a
/// non-negative diagonal (and a strictly positive one when `strict`), and every
/// correlation at most 1 (|Pᵢⱼ| ≤ √(Pᵢᵢ Pⱼⱼ), a necessary condition for positive
/// semidefiniteness that costs no more than the symmetry check).
pub(crate) fn check_covariance(
    what: &str,
    m: MatRef<'_, f64>,
    dim: usize,
    strict: bool,
) -> Result<()> {
    check_matrix(what, m, dim, dim)?;
    for j in 0..dim {
        let d = m[(j, j)];
        if d < 0.0 || (strict && d <= 0.0) {
            return Err(EkfError::NegativeVariance {
                what: what.to_owned(),
                index: j,
                value: d,
            });
        }
        for i in 0..j {
            let (upper, lower) = (m[(i, j)], m[(j, i)]);
            let scale = upper.abs().max(lower.abs()).max(f64::MIN_POSITIVE);
            if (upper - lower).abs() > SYMMETRY_TOL * scale {
                return Err(EkfError::NotSymmetric {
                    what: what.to_owned(),
                    row: i,
                    col: j,
                    upper,
                    lower,
                });
            }
            // Both variances are known to be ≥ 0 here. The product of the square roots
            // does not overflow where Pᵢᵢ Pⱼⱼ would.
            let bound = m[(i, i)].sqrt() * d.sqrt();
            if upper.abs() > bound * (1.0 + PSD_TOL) {
                return Err(EkfError::CorrelationAboveOne {
                    what: what.to_owned(),
                    row: i,
                    col: j,
                    value: upper,
                    bound,
                });
            }
        }
    }
    Ok(())
}

/// Checks that a (symmetric, finite) covariance is positive semidefinite by its
/// eigenvalues: the smallest must be ≥ −1e-9 × the largest. O(dim³); for the inputs that
/// enter once (the initial covariance, a new landmark's added covariance), not the
/// per-step noise.
pub(crate) fn check_psd(what: &str, m: MatRef<'_, f64>) -> Result<()> {
    let dim = m.nrows();
    let mut scale = 0.0f64;
    for j in 0..dim {
        for i in 0..dim {
            scale = scale.max(m[(i, j)].abs());
        }
    }
    if dim <= 1 || scale == 0.0 {
        return Ok(()); // the diagonal check covers these
    }
    // Scaled to entries ≤ 1, so that the eigensolver cannot overflow.
    let a = faer::Mat::from_fn(dim, dim, |i, j| {
        0.5 * (m[(i, j)] / scale) + 0.5 * (m[(j, i)] / scale)
    });
    let bad = |eigenvalue: f64, largest: f64| {
        Err(EkfError::NotPositiveSemidefinite {
            what: what.to_owned(),
            eigenvalue,
            largest,
        })
    };
    let Ok(ev) = a.as_ref().self_adjoint_eigenvalues(faer::Side::Lower) else {
        return bad(f64::NAN, f64::NAN);
    };
    let (lo, hi) = (ev[0], ev[dim - 1]);
    if lo < -PSD_TOL * hi.max(0.0) || !(lo.is_finite() && hi.is_finite()) {
        return bad(lo * scale, hi * scale);
    }
    Ok(())
}

pub(crate) fn check_angles(what: &str, angles: &[usize], dim: usize) -> Result<()> {
    match angles.iter().find(|&&a| a >= dim) {
        None => Ok(()),
        Some(&index) => Err(EkfError::InvalidAngleIndex {
            what: what.to_owned(),
            index,
            dim,
        }),
    }
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use core::f64::consts::PI;
    if a > -PI && a <= PI {
        return a;
    }
    let two_pi = 2.0 * PI;
    let mut w = a.rem_euclid(two_pi); // [0, 2π)
    if w > PI {
        w -= two_pi;
    }
    w
}
