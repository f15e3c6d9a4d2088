//! χ² quantiles against table values, and the gate.

use vslam_ekf::{EkfError, Gate, chi2_cdf, chi2_quantile};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn chi2_quantiles_match_tables() {
    // (dof, p, quantile): the usual table values, here to 15 digits (computed independently
    // with mpmath at 30 digits: the root of the regularized incomplete gamma function).
    let table = [
        (1, 0.95, 3.84145882069412),
        (2, 0.95, 5.99146454710798),
        (3, 0.95, 7.81472790325118),
        (3, 0.99, 11.3448667301444),
        (4, 0.95, 9.48772903678115),
        (2, 0.99, 9.21034037197618),
        (1, 0.99, 6.63489660102121),
        (6, 0.999, 22.4577444848253),
        (10, 0.5, 9.34181776559197),
        (1, 0.05, 0.00393214000001952),
        (2, 0.05, 0.102586588775101),
        (40, 0.95, 55.758479278887),
        (100, 0.99, 135.806723171027),
    ];
    for (dof, p, q) in table {
        let got = chi2_quantile(dof, p).unwrap();
        assert!(rel(got, q) < 1e-11, "chi2({dof}, {p}) = {got}, table {q}");
    }
    // Closed form for two degrees of freedom: q = −2 ln(1 − p).
    for p in [1e-6f64, 0.01, 0.3, 0.9, 0.999_999] {
        let q = -2.0 * (-p).ln_1p();
        assert!(rel(chi2_quantile(2, p).unwrap(), q) < 1e-11, "p = {p}");
    }
}

#[test]
fn quantile_inverts_cdf() {
    for dof in [1, 2, 3, 5, 8, 17, 60] {
        for p in [0.001, 0.05, 0.5, 0.9, 0.95, 0.99, 0.9999] {
            let q = chi2_quantile(dof, p).unwrap();
            let back = chi2_cdf(dof, q).unwrap();
            assert!((back - p).abs() < 1e-12, "dof {dof} p {p}: cdf(q) = {back}");
        }
    }
}

#[test]
fn invalid_arguments() {
    assert_eq!(chi2_quantile(0, 0.5), Err(EkfError::ZeroDegreesOfFreedom));
    assert!(matches!(
        chi2_quantile(2, 1.0),
        Err(EkfError::InvalidProbability(_))
    ));
    assert!(matches!(
        chi2_quantile(2, 0.0),
        Err(EkfError::InvalidProbability(_))
    ));
    assert!(matches!(
        chi2_quantile(2, f64::NAN),
        Err(EkfError::InvalidProbability(_))
    ));
    assert!(Gate::new(1.5).is_err());
}

#[test]
fn gate_thresholds() {
    let g = Gate::new(0.95).unwrap();
    assert_eq!(g.probability(), 0.95);
    assert!((g.threshold(2).unwrap() - 5.991464547).abs() < 1e-8);
    assert!((g.threshold(12).unwrap() - chi2_quantile(12, 0.95).unwrap()).abs() < 1e-12);
    assert!(g.accepts(3.8, 1).unwrap());
    assert!(!g.accepts(3.9, 1).unwrap());
    assert!(!g.accepts(f64::NAN, 1).unwrap());
    assert_eq!(g.accepts(1.0, 0), Err(EkfError::ZeroDegreesOfFreedom));
}

/// +∞ is certain (F = 1, not a NaN hidden as 0), −∞ and 0 are impossible, and a NaN
/// argument is an error naming the value instead of Ok(NaN).
#[test]
fn chi2_cdf_at_infinity_and_nan() {
    for dof in [1, 2, 3, 7, 100] {
        assert_eq!(chi2_cdf(dof, f64::INFINITY), Ok(1.0), "dof {dof}");
        assert_eq!(chi2_cdf(dof, f64::NEG_INFINITY), Ok(0.0), "dof {dof}");
        assert_eq!(chi2_cdf(dof, 0.0), Ok(0.0), "dof {dof}");
        // The largest finite argument is already 1 (continuous at +∞).
        assert_eq!(chi2_cdf(dof, f64::MAX), Ok(1.0), "dof {dof}");
        match chi2_cdf(dof, f64::NAN) {
            Err(EkfError::NonFinite { what, index, value }) => {
                assert!(what.contains('q'), "{what}");
                assert_eq!(index, 0);
                assert!(value.is_nan());
            }
            other => panic!("dof {dof}: expected NonFinite, got {other:?}"),
        }
    }
    // dof = 0 is still reported first.
    assert_eq!(chi2_cdf(0, f64::NAN), Err(EkfError::ZeroDegreesOfFreedom));
}
