//! χ² distribution functions written out by hand: ln Γ (Lanczos), the regularized lower
//! incomplete gamma function P(a, x) (series and continued fraction), the χ² CDF, and its
//! quantile (safeguarded Newton on the CDF). Used for NEES/NIS bands and innovation gates.

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, 9 terms; relative error ≈ 1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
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
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularized lower incomplete gamma function P(a, x) = γ(a, x) / Γ(a), for a > 0,
/// x ≥ 0 (NaN otherwise): the series for x < a + 1, the continued fraction for Q = 1 − P
/// (modified Lentz) beyond.
pub fn regularized_gamma_p(a: f64, x: f64) -> f64 {
    if !(a > 0.0) || !(x >= 0.0) || !a.is_finite() {
        return f64::NAN;
    }
    if x == 0.0 {
        return 0.0;
    }
    if x.is_infinite() {
        return 1.0;
    }
    let log_prefix = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut n = a;
        for _ in 0..10_000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum * log_prefix.exp()).min(1.0)
    } else {
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - log_prefix.exp() * h).max(0.0)
    }
}

/// The χ² CDF with `dof` degrees of freedom: P(dof/2, x/2).
pub fn chi2_cdf(x: f64, dof: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    regularized_gamma_p(dof / 2.0, x / 2.0)
}

/// The χ² quantile χ²⁻¹(p, dof): the x with `chi2_cdf(x, dof) = p`, for 0 < p < 1 and
/// dof > 0 (NaN otherwise). Newton's method on the CDF, kept inside a bisection bracket;
/// relative accuracy ≈ 1e-12.
///
/// ```
/// use vslam_sim::chi2_quantile;
/// assert!((chi2_quantile(0.95, 2.0) - 5.991465).abs() < 1e-6);
/// ```
pub fn chi2_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0 && dof.is_finite()) {
        return f64::NAN;
    }
    let a = dof / 2.0;
    let ln_ga = ln_gamma(a);
    // Work on y = x / 2 ~ Gamma(a, 1).
    let cdf = |y: f64| regularized_gamma_p(a, y);
    let pdf = |y: f64| ((a - 1.0) * y.ln() - y - ln_ga).exp();
    let (mut lo, mut hi) = (0.0, a.max(1.0));
    while cdf(hi) < p {
        lo = hi;
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    let mut y = 0.5 * (lo + hi);
    for _ in 0..200 {
        let f = cdf(y) - p;
        if f < 0.0 {
            lo = y;
        } else {
            hi = y;
        }
        let d = pdf(y);
        let newton = y - f / d;
        let next = if d > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - y).abs() <= 1e-14 * y.max(1e-300) || hi - lo <= 1e-15 * hi {
            y = next;
            break;
        }
        y = next;
    }
    2.0 * y
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn quantile_inverts_the_cdf(p in 0.001f64..0.999, dof in 0.5f64..400.0) {
            let x = chi2_quantile(p, dof);
            prop_assert!(x > 0.0 && x.is_finite());
            prop_assert!((chi2_cdf(x, dof) - p).abs() < 1e-9, "cdf({x}) vs {p}");
        }

        #[test]
        fn cdf_is_monotone(dof in 0.5f64..100.0, a in 0.0f64..200.0, d in 0.001f64..10.0) {
            prop_assert!(chi2_cdf(a + d, dof) >= chi2_cdf(a, dof));
        }
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut f = 1.0f64;
        for n in 1..20 {
            assert!(
                close(ln_gamma(n as f64), f.ln().max(0.0), 1e-13) || n <= 2,
                "{n}"
            );
            f *= n as f64;
        }
        assert!(ln_gamma(1.0).abs() < 1e-14 && ln_gamma(2.0).abs() < 1e-14);
        // Γ(1/2) = √π.
        assert!(close(
            ln_gamma(0.5),
            std::f64::consts::PI.sqrt().ln(),
            1e-14
        ));
        assert!(close(ln_gamma(0.25), 3.625_609_908_221_908_f64.ln(), 1e-13));
    }

    #[test]
    fn gamma_p_closed_forms() {
        // a = 1: P = 1 − e^{−x}. χ²(2) CDF = 1 − e^{−x/2}.
        for x in [0.01, 0.5, 1.0, 2.0, 5.0, 30.0] {
            assert!(close(regularized_gamma_p(1.0, x), 1.0 - (-x).exp(), 1e-13));
            assert!(close(chi2_cdf(x, 2.0), 1.0 - (-x / 2.0f64).exp(), 1e-13));
        }
        assert_eq!(regularized_gamma_p(2.0, 0.0), 0.0);
        assert!(regularized_gamma_p(-1.0, 1.0).is_nan());
    }

    #[test]
    fn quantiles_match_tables() {
        // (p, dof, value) from standard χ² tables.
        let table = [
            (0.975, 60.0, 83.29767),
            (0.025, 60.0, 40.48175),
            (0.95, 1.0, 3.841459),
            (0.5, 2.0, 1.386294),
            (0.99, 3.0, 11.34487),
            (0.025, 3.0, 0.2157953),
            (0.975, 3.0, 9.348404),
            (0.999, 2.0, 13.81551),
            (0.05, 10.0, 3.940299),
            (0.995, 100.0, 140.1695),
        ];
        for (p, k, want) in table {
            let got = chi2_quantile(p, k);
            assert!(
                close(got, want, 2e-6),
                "χ²⁻¹({p}, {k}) = {got}, want {want}"
            );
            assert!(close(chi2_cdf(got, k), p, 1e-10));
        }
        assert!(chi2_quantile(0.0, 3.0).is_nan() && chi2_quantile(0.5, 0.0).is_nan());
    }
}
