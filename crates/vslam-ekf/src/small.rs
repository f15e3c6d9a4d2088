//! Small dense helpers on column-major slices (k×k innovation covariances and their
//! Cholesky factors), written out so that the update reuses its buffers.

use faer::MatRef;

/// Cholesky factor L (lower; the upper part is zeroed) of the symmetric k×k `a` into `l`
/// (resized to k²); `Err(pivot)` at the first pivot that is not positive and finite.
pub(crate) fn cholesky_into(a: MatRef<'_, f64>, l: &mut Vec<f64>) -> Result<(), usize> {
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
}
