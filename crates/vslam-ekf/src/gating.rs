//! χ² quantiles and Mahalanobis gating of innovations.
//!
//! The χ² CDF with ν degrees of freedom is the regularized lower incomplete gamma function
//! F(q; ν) = P(ν/2, q/2). It is evaluated by its power series below the mode and by
//! Lentz's continued fraction for the upper tail Q = 1 − P above it (Numerical Recipes
//! §6.2), with ln Γ from a Lanczos approximation; the quantile is found by safeguarded
//! Newton iterations (bisection whenever Newton leaves the bracket), solving on the upper
//! tail Q when the probability is above ½ so that p close to 1 loses no digits. Relative
//! accuracy is about 1e-12 over the range used for gating.

use crate::error::{EkfError, Result};

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error ≈ 1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        let pi = core::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = COEF[0];
    let t = x + G + 0.5;
    for (i, c) in COEF.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * core::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// ln of the prefactor x^a e^{−x} / Γ(a).
fn ln_prefactor(a: f64, x: f64) -> f64 {
    a * x.ln() - x - ln_gamma(a)
}

/// Regularized incomplete gamma functions (P, Q) = (P(a, x), 1 − P(a, x)), a > 0, x ≥ 0.
fn gamma_pq(a: f64, x: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    if x < a + 1.0 {
        // Series: P = e^{−x} x^a / Γ(a+1) Σ x^n / ((a+1)…(a+n)).
        let mut ap = a;
        let mut term = 1.0 / a;
        let mut sum = term;
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-17 {
                break;
            }
        }
        let p = (sum.ln() + ln_prefactor(a, x)).exp().min(1.0);
        (p, 1.0 - p)
    } else {
        // Continued fraction for Q (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-17 {
                break;
            }
        }
        let q = (h.ln() + ln_prefactor(a, x)).exp().min(1.0);
        (1.0 - q, q)
    }
}

/// The χ² cumulative distribution function F(q; dof).
///
/// F is 0 for q ≤ 0 (including −∞) and 1 for q = +∞.
///
/// # Errors
/// [`EkfError::ZeroDegreesOfFreedom`] for `dof == 0`, [`EkfError::NonFinite`] (naming `q`)
/// for a NaN `q`.
///
/// # Example
/// ```
/// use vslam_ekf::chi2_cdf;
/// assert!((chi2_cdf(2, 5.991464547107979).unwrap() - 0.95).abs() < 1e-12);
/// assert_eq!(chi2_cdf(2, f64::INFINITY).unwrap(), 1.0);
/// assert!(chi2_cdf(2, f64::NAN).is_err());
/// ```
pub fn chi2_cdf(dof: usize, q: f64) -> Result<f64> {
    if dof == 0 {
        return Err(EkfError::ZeroDegreesOfFreedom);
    }
    if q.is_nan() {
        return Err(EkfError::NonFinite {
            what: "chi-square cdf argument q".into(),
            index: 0,
            value: q,
        });
    }
    if q == f64::INFINITY {
        return Ok(1.0);
    }
    Ok(gamma_pq(dof as f64 / 2.0, (q / 2.0).max(0.0)).0)
}

/// Standard normal quantile (Acklam's rational approximation, ≈ 1e-9): a starting point.
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The χ² inverse CDF: the q with F(q; dof) = probability.
///
/// χ²(2, 0.95) = 5.991464547…, χ²(3, 0.99) = 11.34486673…
///
/// # Errors
/// [`EkfError::ZeroDegreesOfFreedom`] for `dof == 0`, [`EkfError::InvalidProbability`]
/// unless 0 < probability < 1.
///
/// # Example
/// ```
/// let q = vslam_ekf::chi2_quantile(2, 0.95).unwrap();
/// assert!((q - 5.991464547107979).abs() < 1e-9);
/// ```
pub fn chi2_quantile(dof: usize, probability: f64) -> Result<f64> {
    if dof == 0 {
        return Err(EkfError::ZeroDegreesOfFreedom);
    }
    if !(probability > 0.0 && probability < 1.0) {
        return Err(EkfError::InvalidProbability(probability));
    }
    let a = dof as f64 / 2.0;
    let upper = probability > 0.5;
    let target = if upper {
        1.0 - probability
    } else {
        probability
    };
    // g(x) = (P or Q)(a, x) − target, in the half-argument x = q / 2.
    let g = |x: f64| {
        let (p, q) = gamma_pq(a, x);
        if upper { target - q } else { p - target }
    };
    // Starting point: Wilson–Hilferty, or the small-x expansion P ≈ x^a / Γ(a + 1).
    let nu = dof as f64;
    let z = normal_quantile(probability);
    let wh = nu * (1.0 - 2.0 / (9.0 * nu) + z * (2.0 / (9.0 * nu)).sqrt()).powi(3) / 2.0;
    let small = ((probability.ln() + ln_gamma(a + 1.0)) / a).exp();
    let mut x = if wh > 0.0 && (probability > 0.05 || nu > 10.0) {
        wh
    } else {
        small.min(a.max(1.0))
    };
    if !(x.is_finite() && x > 0.0) {
        x = a;
    }
    // Bracket [lo, hi] with g(lo) < 0 < g(hi) (g increases with x).
    let (mut lo, mut hi) = (0.0_f64, x);
    while g(hi) < 0.0 {
        lo = hi;
        hi *= 2.0;
        if hi > 1e300 {
            break;
        }
    }
    for _ in 0..200 {
        let gx = g(x);
        if gx == 0.0 {
            break;
        }
        if gx < 0.0 {
            lo = lo.max(x);
        } else {
            hi = hi.min(x);
        }
        let pdf = ((a - 1.0) * x.ln() - x - ln_gamma(a)).exp();
        let mut next = x - gx / pdf;
        if !(next.is_finite() && next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        let done = (next - x).abs() <= 1e-15 * x.abs();
        x = next;
        if done || hi - lo <= 1e-15 * hi {
            break;
        }
    }
    Ok(2.0 * x)
}

/// A Mahalanobis gate: an innovation passes when its NIS yᵀS⁻¹y is at most the χ²
/// quantile of `probability` for the innovation's dimension.
///
/// # Example
/// ```
/// use vslam_ekf::Gate;
/// let gate = Gate::new(0.95).unwrap();
/// assert!(gate.accepts(5.9, 2).unwrap());
/// assert!(!gate.accepts(6.0, 2).unwrap());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Gate {
    probability: f64,
    /// Thresholds for dof = 1..=CACHED.
    cached: [f64; Gate::CACHED],
}

impl Gate {
    const CACHED: usize = 8;

    /// A gate that keeps an innovation with the given probability (for example 0.95 or 0.99).
    ///
    /// # Errors
    /// [`EkfError::InvalidProbability`] unless 0 < probability < 1.
    pub fn new(probability: f64) -> Result<Self> {
        let mut cached = [0.0; Self::CACHED];
        for (i, c) in cached.iter_mut().enumerate() {
            *c = chi2_quantile(i + 1, probability)?;
        }
        Ok(Self {
            probability,
            cached,
        })
    }

    /// The gate's probability.
    pub fn probability(&self) -> f64 {
        self.probability
    }

    /// The NIS threshold χ²(dof, probability).
    ///
    /// # Errors
    /// [`EkfError::ZeroDegreesOfFreedom`] for `dof == 0`.
    pub fn threshold(&self, dof: usize) -> Result<f64> {
        match dof {
            0 => Err(EkfError::ZeroDegreesOfFreedom),
            d if d <= Self::CACHED => Ok(self.cached[d - 1]),
            d => chi2_quantile(d, self.probability),
        }
    }

    /// Whether an innovation with this NIS and dimension passes the gate (NaN never passes).
    ///
    /// # Errors
    /// [`EkfError::ZeroDegreesOfFreedom`] for `dof == 0`.
    pub fn accepts(&self, nis: f64, dof: usize) -> Result<bool> {
        Ok(nis <= self.threshold(dof)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut f = 1.0f64;
        for n in 1..30 {
            assert!(
                (ln_gamma(n as f64) - f.ln()).abs() < 1e-13 * f.ln().abs().max(1.0),
                "n={n}"
            );
            f *= n as f64;
        }
        assert!((ln_gamma(0.5) - core::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
    }
}
