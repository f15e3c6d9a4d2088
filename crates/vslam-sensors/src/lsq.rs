//! Linear least squares E·L ≈ b by QR, with the exact derivative of the solution with
//! respect to parameters that E and b depend on. Shared by the two-view inverse models.

use nalgebra::{DMatrix, DVector};

use crate::SensorError;

/// The solution of min ‖E L − b‖² and ∂L/∂p for each parameter p.
pub(crate) struct LsqSolution {
    /// The least-squares solution L.
    pub x: DVector<f64>,
    /// Column k is ∂L/∂p_k.
    pub dx: DMatrix<f64>,
}

/// Solves min ‖E L − b‖² by QR (never forming (EᵀE)⁻¹ for the solve) and differentiates
/// it: with J = EᵀE and r = b − E L, ∂L/∂p = J⁻¹ (∂Eᵀ/∂p · r + Eᵀ (∂b/∂p − ∂E/∂p · L)).
///
/// `de[k]`, `db[k]` are ∂E/∂p_k, ∂b/∂p_k. Rejects σ_min/σ_max below `min_ratio`.
pub(crate) fn solve(
    e: &DMatrix<f64>,
    b: &DVector<f64>,
    de: &[DMatrix<f64>],
    db: &[DVector<f64>],
    min_ratio: f64,
) -> Result<LsqSolution, SensorError> {
    let n = e.ncols();
    // Conditioning from the singular values (accuracy of the ratio is not critical here).
    let sigma = e.singular_values();
    let smax = sigma.max();
    let smin = sigma.min();
    let ratio = if smax > 0.0 { smin / smax } else { 0.0 };
    if !(ratio >= min_ratio) {
        return Err(SensorError::IllConditioned {
            ratio,
            min: min_ratio,
        });
    }
    // The solve itself by Householder QR, a direct method accurate to round-off:
    // E = Q R, L = R⁻¹ Qᵀ b, and J⁻¹ = (EᵀE)⁻¹ = R⁻¹ R⁻ᵀ.
    let qr = e.clone().qr();
    let (q, r_upper) = (qr.q(), qr.r());
    let qtb = q.transpose() * b;
    let ill = || SensorError::IllConditioned {
        ratio: 0.0,
        min: min_ratio,
    };
    let x = r_upper.solve_upper_triangular(&qtb).ok_or_else(ill)?;
    let r_inv = r_upper
        .solve_upper_triangular(&DMatrix::identity(n, n))
        .ok_or_else(ill)?;
    let j_inv = &r_inv * r_inv.transpose();
    let r = b - e * &x;
    let mut dx = DMatrix::zeros(n, de.len());
    for (k, (dek, dbk)) in de.iter().zip(db).enumerate() {
        let rhs = dek.transpose() * &r + e.transpose() * (dbk - dek * &x);
        dx.set_column(k, &(&j_inv * rhs));
    }
    Ok(LsqSolution { x, dx })
}
