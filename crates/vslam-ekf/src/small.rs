//! Small dense helpers on column-major slices (k×k innovation covariances and their
//! Cholesky factors), written out so that the update reuses its buffers, and the pivoted
//! Cholesky factor of a positive semidefinite matrix that the compressed EKF's global
//! update needs.

use core::mem::MaybeUninit;

use faer::{Mat, MatMut, MatRef, Par};

/// From this dimension on, [`cholesky_into`] uses faer's blocked factorization
/// (measured 2026-12-18 on this machine: 0.17 → 0.04 ms at k = 96, 104 → 6.8 ms at
/// k = 770, where the loop below reads the factor with a stride of k). Below it the
/// loop is kept: a few microseconds either way, and the figures recorded with it (every
/// update of the default room stacks at most 48 rows) stay bit for bit.
pub(crate) const BLOCKED_CHOLESKY_MIN_DIM: usize = 64;

/// Cholesky factor L (lower; the upper part is zeroed) of the symmetric k×k `a` into `l`
/// (resized to k²); `Err(pivot)` at the first pivot that is not positive and finite.
/// Only the lower triangle of `a` is read. From [`BLOCKED_CHOLESKY_MIN_DIM`] on, faer's
/// blocked left-looking factorization (the same arithmetic reordered into matrix
/// products: equal up to rounding, tested against the loop).
pub(crate) fn cholesky_into(a: MatRef<'_, f64>, l: &mut Vec<f64>) -> Result<(), usize> {
    cholesky_reusing(a, l, &mut Vec::new())
}

/// [`cholesky_into`] with the blocked path's workspace in `scratch`, which the caller
/// keeps (the update's workspace: a warmed-up update allocates nothing at any k).
pub(crate) fn cholesky_reusing(
    a: MatRef<'_, f64>,
    l: &mut Vec<f64>,
    scratch: &mut Vec<MaybeUninit<u8>>,
) -> Result<(), usize> {
    let k = a.nrows();
    if k >= BLOCKED_CHOLESKY_MIN_DIM {
        return blocked_cholesky_into(a, l, scratch);
    }
    scalar_cholesky_into(a, l)
}

/// The plain loop (the reference the blocked path is tested against).
pub(crate) fn scalar_cholesky_into(a: MatRef<'_, f64>, l: &mut Vec<f64>) -> Result<(), usize> {
    let k = a.nrows();
    l.clear();
    l.resize(k * k, 0.0);
    for j in 0..k {
        let mut d = a[(j, j)];
        for q in 0..j {
            d -= l[q * k + j] * l[q * k + j];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let ljj = d.sqrt();
        l[j * k + j] = ljj;
        for i in j + 1..k {
            let mut s = a[(i, j)];
            for q in 0..j {
                s -= l[q * k + i] * l[q * k + j];
            }
            l[j * k + i] = s / ljj;
        }
    }
    Ok(())
}

/// faer's blocked factorization of the lower triangle of `a`, into `l` (its workspace in
/// `scratch`, grown when too small).
fn blocked_cholesky_into(
    a: MatRef<'_, f64>,
    l: &mut Vec<f64>,
    scratch: &mut Vec<MaybeUninit<u8>>,
) -> Result<(), usize> {
    use faer::dyn_stack::MemStack;
    use faer::linalg::cholesky::llt::factor::{
        LltError, LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
    };
    let k = a.nrows();
    l.clear();
    l.resize(k * k, 0.0);
    for j in 0..k {
        for i in j..k {
            l[j * k + i] = a[(i, j)];
        }
    }
    let mut m = MatMut::from_column_major_slice_mut(l, k, k);
    let req = cholesky_in_place_scratch::<f64>(k, Par::Seq, Default::default());
    scratch.resize(req.unaligned_bytes_required(), MaybeUninit::uninit());
    let stack = MemStack::new(scratch);
    let regularization = LltRegularization::default();
    // faer refuses a pivot that is not positive or not finite (its index in `a`), as the
    // loop does; it uses the upper triangle as scratch, zeroed after.
    match cholesky_in_place(
        m.as_mut(),
        regularization,
        Par::Seq,
        stack,
        Default::default(),
    ) {
        Ok(_) => {}
        Err(LltError::NonPositivePivot { index }) => return Err(index),
    }
    for j in 1..k {
        l[j * k..j * k + j].fill(0.0);
    }
    Ok(())
}

/// v ← L⁻¹ y by forward substitution (`l` k×k column-major, lower).
pub(crate) fn forward_solve_into(l: &[f64], k: usize, y: &[f64], v: &mut Vec<f64>) {
    v.clear();
    v.extend_from_slice(y);
    for i in 0..k {
        let mut s = v[i];
        for q in 0..i {
            s -= l[q * k + i] * v[q];
        }
        v[i] = s / l[i * k + i];
    }
}

/// w ← L⁻ᵀ v by back substitution, in place.
pub(crate) fn backward_solve_in_place(l: &[f64], k: usize, w: &mut [f64]) {
    for i in (0..k).rev() {
        let mut s = w[i];
        for q in i + 1..k {
            s -= l[i * k + q] * w[q];
        }
        w[i] = s / l[i * k + i];
    }
}

/// yᵀ A⁻¹ y for a small symmetric positive definite A; `None` if A is not.
pub(crate) fn quadratic_form_inverse(a: MatRef<'_, f64>, y: &[f64]) -> Option<f64> {
    let mut l = Vec::new();
    cholesky_into(a, &mut l).ok()?;
    let mut v = Vec::new();
    forward_solve_into(&l, a.nrows(), y, &mut v);
    Some(v.iter().map(|x| x * x).sum())
}

/// A factor F (n × r, r the numerical rank) with F Fᵀ = A for a symmetric positive
/// semidefinite A, by Cholesky with diagonal pivoting (LAPACK's `pstrf`, right-looking)
/// on the diagonally scaled matrix, so that the result does not depend on the
/// components' units: each step eliminates the remaining diagonal that is largest
/// relative to A's own diagonal there, until every one is at most `tol` of it; the
/// remainder (positive semidefinite up to rounding, each entry (i, j) at most
/// `tol` √(Aᵢᵢ Aⱼⱼ)) is dropped, negative rounding included. O(n² r). Unlike an
/// eigendecomposition it cannot fail to converge.
pub(crate) fn pivoted_cholesky(a: MatRef<'_, f64>, tol: f64) -> Mat<f64> {
    let n = a.nrows();
    // W: the symmetric working matrix, column-major, rows and columns permuted as the
    // pivots are taken (`perm[i]`: A's index of W's row i).
    let mut w: Vec<f64> = (0..n * n)
        .map(|e| {
            let (i, j) = (e % n, e / n);
            0.5 * (a[(i, j)] + a[(j, i)])
        })
        .collect();
    let mut perm: Vec<usize> = (0..n).collect();
    let diag: Vec<f64> = (0..n).map(|i| w[i * n + i]).collect();
    let relative = |w: &[f64], perm: &[usize], i: usize| {
        let d = diag[perm[i]];
        if d > 0.0 { w[i * n + i] / d } else { 0.0 }
    };
    let mut cols: Vec<Vec<f64>> = Vec::new();
    for k in 0..n {
        let Some(p) =
            (k..n).max_by(|&x, &y| relative(&w, &perm, x).total_cmp(&relative(&w, &perm, y)))
        else {
            break;
        };
        if !(relative(&w, &perm, p) > tol && w[p * n + p] > 0.0) {
            break;
        }
        if p != k {
            // Symmetric swap of rows and columns k and p.
            for c in 0..n {
                w.swap(c * n + k, c * n + p);
            }
            for r in 0..n {
                w.swap(k * n + r, p * n + r);
            }
            perm.swap(k, p);
            for l in &mut cols {
                l.swap(k, p);
            }
        }
        let s = w[k * n + k].sqrt();
        let mut l = vec![0.0; n];
        l[k] = s;
        for i in k + 1..n {
            l[i] = w[k * n + i] / s;
        }
        for j in k + 1..n {
            let lj = l[j];
            let col = &mut w[j * n + k + 1..j * n + n];
            for (v, li) in col.iter_mut().zip(&l[k + 1..]) {
                *v -= li * lj;
            }
        }
        cols.push(l);
    }
    let mut f = Mat::<f64>::zeros(n, cols.len());
    for (c, l) in cols.iter().enumerate() {
        for (i, &v) in l.iter().enumerate() {
            f[(perm[i], c)] = v;
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::mat;

    #[test]
    fn solves_match_the_definitions() {
        let a = mat![[4.0, 2.0, 0.4], [2.0, 3.0, 0.5], [0.4, 0.5, 2.0]];
        let mut l = Vec::new();
        cholesky_into(a.as_ref(), &mut l).unwrap();
        let lm = MatRef::from_column_major_slice(&l, 3, 3);
        let back = lm * lm.transpose();
        for i in 0..3 {
            for j in 0..3 {
                assert!((back[(i, j)] - a[(i, j)]).abs() < 1e-14);
                if j > i {
                    assert_eq!(lm[(i, j)], 0.0);
                }
            }
        }
        let y = [1.0, -2.0, 0.5];
        let mut v = Vec::new();
        forward_solve_into(&l, 3, &y, &mut v);
        let mut w = v.clone();
        backward_solve_in_place(&l, 3, &mut w);
        // A w = y.
        for i in 0..3 {
            let aw: f64 = (0..3).map(|j| a[(i, j)] * w[j]).sum();
            assert!((aw - y[i]).abs() < 1e-13);
        }
        let q = quadratic_form_inverse(a.as_ref(), &y).unwrap();
        let want: f64 = y.iter().zip(&w).map(|(a, b)| a * b).sum();
        assert!((q - want).abs() < 1e-13);
        assert_eq!(
            cholesky_into(mat![[1.0, 2.0], [2.0, 1.0]].as_ref(), &mut l),
            Err(1)
        );
    }

    /// The blocked path against the loop: the same factor up to rounding (relative to the
    /// diagonal), the upper triangle zero, the same failing pivot; the dispatch by size.
    #[test]
    fn blocked_cholesky_equals_the_loop() {
        let mut next = crate::test_rng::lcg(11);
        for k in [BLOCKED_CHOLESKY_MIN_DIM, 97, 300] {
            let a = crate::test_rng::scaled_spd(k, 0.1, &mut next);
            let (mut fast, mut slow) = (Vec::new(), Vec::new());
            cholesky_into(a.as_ref(), &mut fast).unwrap();
            scalar_cholesky_into(a.as_ref(), &mut slow).unwrap();
            for j in 0..k {
                for i in 0..k {
                    let (f, s) = (fast[j * k + i], slow[j * k + i]);
                    if i < j {
                        assert_eq!(f, 0.0, "k = {k}: upper ({i},{j})");
                    } else {
                        let tol = 1e-10 * (a[(i, i)] * a[(j, j)]).sqrt() / slow[j * k + j];
                        assert!((f - s).abs() <= tol, "k = {k} ({i},{j}): {f} vs {s}");
                    }
                }
            }
            // A failure at row 40 (or k/2): the same pivot from both, a clear error.
            let bad = 40.min(k / 2);
            let mut c = a.clone();
            c[(bad, bad)] = -1.0;
            assert_eq!(cholesky_into(c.as_ref(), &mut fast), Err(bad), "k = {k}");
            assert_eq!(scalar_cholesky_into(c.as_ref(), &mut slow), Err(bad));
            c[(bad, bad)] = f64::NAN;
            assert_eq!(
                cholesky_into(c.as_ref(), &mut fast),
                Err(bad),
                "k = {k}: NaN"
            );
        }
        // Below the threshold the loop itself (bit for bit).
        let k = BLOCKED_CHOLESKY_MIN_DIM - 1;
        let a = Mat::from_fn(k, k, |i, j| {
            if i == j {
                2.0
            } else {
                1.0 / (1 + i + j) as f64
            }
        });
        let (mut x, mut y) = (Vec::new(), Vec::new());
        cholesky_into(a.as_ref(), &mut x).unwrap();
        scalar_cholesky_into(a.as_ref(), &mut y).unwrap();
        assert_eq!(x, y);
    }

    /// F Fᵀ against A itself for positive semidefinite matrices of every rank, with
    /// column scales over 12 orders of magnitude; the rank is found; zero gives nothing.
    #[test]
    fn pivoted_cholesky_reproduces_positive_semidefinite_matrices() {
        let mut next = crate::test_rng::lcg(7);
        for (n, rank) in [(1, 1), (6, 6), (12, 5), (30, 1), (30, 29)] {
            let g = Mat::from_fn(n, rank, |_, _| next());
            let scale: Vec<f64> = (0..n)
                .map(|i| 10f64.powf(-6.0 + 12.0 * i as f64 / n as f64))
                .collect();
            let a = Mat::from_fn(n, n, |i, j| {
                scale[i] * scale[j] * (0..rank).map(|c| g[(i, c)] * g[(j, c)]).sum::<f64>()
            });
            let f = pivoted_cholesky(a.as_ref(), n as f64 * f64::EPSILON);
            assert_eq!(f.ncols(), rank, "n = {n}");
            let back = &f * f.transpose();
            for i in 0..n {
                for j in 0..n {
                    let s = (a[(i, i)] * a[(j, j)]).sqrt();
                    assert!(
                        (back[(i, j)] - a[(i, j)]).abs() <= 1e-10 * s,
                        "n = {n} ({i},{j})"
                    );
                }
            }
        }
        assert_eq!(
            pivoted_cholesky(Mat::<f64>::zeros(4, 4).as_ref(), 1e-15).ncols(),
            0
        );
    }
}
