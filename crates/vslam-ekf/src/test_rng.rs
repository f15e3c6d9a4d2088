//! Test-only inputs shared by the crate's unit tests: a seeded LCG and the scaled
//! positive definite matrices (innovation covariances of mixed units) built from it.

use faer::Mat;

/// Uniform numbers in [−0.5, 0.5) from a 64-bit LCG (Knuth's MMIX constants), seeded.
pub(crate) fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// A k×k symmetric positive definite matrix D (B Bᵀ + ridge I) D with B drawn from `next`
/// and D's scales 10⁻³ … 10³ (cycling every 7 rows), as a stacked S of pixels and metres.
pub(crate) fn scaled_spd(k: usize, ridge: f64, next: &mut impl FnMut() -> f64) -> Mat<f64> {
    let b = Mat::from_fn(k, k, |_, _| next());
    let sc: Vec<f64> = (0..k).map(|i| 10f64.powi((i % 7) as i32 - 3)).collect();
    Mat::from_fn(k, k, |i, j| {
        let g: f64 = (0..k).map(|q| b[(i, q)] * b[(j, q)]).sum();
        sc[i] * sc[j] * (g + if i == j { ridge } else { 0.0 })
    })
}
