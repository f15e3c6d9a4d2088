//! Angle wrapping to (−π, π].

use std::f64::consts::PI;

/// Wraps an angle to the half-open interval (−π, π].
///
/// Non-finite input is returned unchanged (NaN stays NaN), so callers that validate
/// their inputs see the bad value instead of a silently wrapped one.
///
/// ```
/// use vslam_geometry::wrap_angle;
/// assert!((wrap_angle(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-15);
/// assert!((wrap_angle(7.0) - (7.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-15);
/// ```
pub fn wrap_angle(angle: f64) -> f64 {
    if !angle.is_finite() {
        return angle;
    }
    if angle > -PI && angle <= PI {
        return angle;
    }
    let two_pi = 2.0 * PI;
    let mut a = angle.rem_euclid(two_pi); // [0, 2π)
    if a > PI {
        a -= two_pi;
    }
    a
}

/// The wrapped difference `a − b` in (−π, π]: the residual of two headings or bearings.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    wrap_angle(a - b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn wrapped_is_in_range_and_congruent(a in -1e4f64..1e4) {
            let w = wrap_angle(a);
            prop_assert!(w > -PI && w <= PI);
            let k = (a - w) / (2.0 * PI);
            prop_assert!((k - k.round()).abs() < 1e-9);
        }
    }

    #[test]
    fn nan_passes_through() {
        assert!(wrap_angle(f64::NAN).is_nan());
        assert_eq!(wrap_angle(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn boundaries() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert_eq!(wrap_angle(0.0), 0.0);
        assert!((angle_diff(PI - 0.1, -PI + 0.1) + 0.2).abs() < 1e-12);
    }
}
