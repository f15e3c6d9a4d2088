//! Planar models and odometry: round trips, singular configurations, bad input.

use nalgebra::{Vector1, Vector2};
use proptest::prelude::*;
use vslam_geometry::{Pose2, strategies};
use vslam_sensors::{
    BearingOnly, InverseModel, MotionModel, ObservationModel, RangeBearing, SensorError, Unicycle,
    UnicycleNoise, View,
};

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Noise-free bearing-only: two views with parallax triangulate back to 1e-9 relative.
    #[test]
    fn bearing_only_round_trip(p1 in strategies::pose2(10.0), p2 in strategies::pose2(10.0),
                               r in 1.0f64..15.0, a in strategies::angle()) {
        let s = BearingOnly::new(0.01);
        let l = Vector2::new(p1.x + r * a.cos(), p1.y + r * a.sin());
        prop_assume!((l - Vector2::new(p2.x, p2.y)).norm() > 0.5);
        let views = [p1, p2].map(|p| View { pose: p, setting: (), z: s.observe(&(), &p, &l).unwrap() });
        let par = s.parallax(&views).unwrap();
        prop_assume!(par > 5f64.to_radians() && par < std::f64::consts::PI - 5f64.to_radians());
        let back = s.initialize(&views).unwrap().landmark;
        prop_assert!((back - l).norm() <= 1e-9 * l.norm().max(1.0), "{back:?} vs {l:?}");
    }

    /// Range–bearing: observe then invert is the identity.
    #[test]
    fn range_bearing_round_trip(p in strategies::pose2(10.0), r in 0.5f64..15.0, a in strategies::angle()) {
        let s = RangeBearing::new(0.1, 0.01);
        let l = Vector2::new(p.x + r * a.cos(), p.y + r * a.sin());
        let z = s.observe(&(), &p, &l).unwrap();
        let back = s.initialize(&[View { pose: p, setting: (), z }]).unwrap().landmark;
        prop_assert!((back - l).norm() <= 1e-9 * l.norm().max(1.0));
    }
}

#[test]
fn bearing_wraps_and_residual_is_short_arc() {
    let s = BearingOnly::new(0.01);
    let z = s
        .observe(&(), &Pose2::new(0.0, 0.0, 0.0), &Vector2::new(-1.0, 1e-9))
        .unwrap()[0];
    assert!((z - std::f64::consts::PI).abs() < 1e-8);
    let r = s.residual(&Vector1::new(3.1), &Vector1::new(-3.1));
    assert!((r[0] - (6.2 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
}

#[test]
fn singular_and_bad_inputs() {
    let rb = RangeBearing::new(0.1, 0.01);
    let bo = BearingOnly::new(0.01);
    let p = Pose2::new(1.0, 1.0, 0.0);
    // Zero range: the bearing is undefined (a singular configuration of both models).
    assert!(matches!(
        rb.linearize(&(), &p, &Vector2::new(1.0, 1.0)),
        Err(SensorError::ZeroRange { .. })
    ));
    assert!(matches!(
        bo.linearize(&(), &p, &Vector2::new(1.0, 1.0)),
        Err(SensorError::ZeroRange { .. })
    ));
    assert!(matches!(
        rb.linearize(&(), &p, &Vector2::new(f64::NAN, 1.0)),
        Err(SensorError::NonFinite {
            what: "landmark",
            ..
        })
    ));
    assert!(matches!(
        rb.validate_measurement(&Vector2::new(-1.0, 0.0)),
        Err(SensorError::InvalidParameter { name: "range", .. })
    ));
    assert!(matches!(
        rb.initialize(&[]),
        Err(SensorError::NotEnoughViews { needed: 1, got: 0 })
    ));
    // Zero parallax for bearing-only: parallel rays.
    let v1 = View {
        pose: Pose2::new(0.0, 0.0, 0.0),
        setting: (),
        z: Vector1::new(0.0),
    };
    let v2 = View {
        pose: Pose2::new(0.0, 1.0, 0.0),
        setting: (),
        z: Vector1::new(0.0),
    };
    assert!(matches!(
        bo.initialize(&[v1, v2]),
        Err(SensorError::InsufficientParallax { .. })
    ));
    // Even when the threshold allows any parallax, parallel rays do not cross.
    let lax = BearingOnly {
        min_parallax_rad: 0.0,
        ..bo
    };
    assert!(matches!(
        lax.initialize(&[v1, v2]),
        Err(SensorError::InsufficientParallax { parallax_rad, .. }) if parallax_rad == 0.0
    ));
    // Rays diverging: intersection behind.
    let v3 = View {
        pose: Pose2::new(0.0, 1.0, 0.0),
        setting: (),
        z: Vector1::new(0.3),
    };
    assert!(matches!(
        bo.initialize(&[v1, v3]),
        Err(SensorError::TriangulatedBehind { .. })
    ));
    let nan = View {
        pose: Pose2::new(0.0, 1.0, 0.0),
        setting: (),
        z: Vector1::new(f64::NAN),
    };
    assert!(matches!(
        bo.initialize(&[v1, nan]),
        Err(SensorError::NonFinite {
            what: "bearing",
            ..
        })
    ));
}

#[test]
fn unicycle_integrates_and_rejects_bad_input() {
    let m = Unicycle::default();
    let p = m
        .propagate(
            &Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2).to_vector(),
            &Vector2::new(2.0, 0.5),
            0.5,
        )
        .unwrap();
    let p = Pose2::from_vector(&p);
    assert!(
        p.x.abs() < 1e-12
            && (p.y - 1.0).abs() < 1e-12
            && (p.theta - (std::f64::consts::FRAC_PI_2 + 0.25)).abs() < 1e-12
    );
    assert!(matches!(
        m.propagate(
            &Pose2::identity().to_vector(),
            &Vector2::new(f64::NAN, 0.0),
            0.1
        ),
        Err(SensorError::NonFinite {
            what: "odometry v",
            ..
        })
    ));
    assert!(matches!(
        m.propagate(
            &Pose2::identity().to_vector(),
            &Vector2::new(0.0, 0.0),
            -0.1
        ),
        Err(SensorError::InvalidParameter { name: "dt", .. })
    ));
    assert!(matches!(
        Unicycle::new(UnicycleNoise {
            sigma_v: -1.0,
            ..UnicycleNoise::default()
        }),
        Err(SensorError::InvalidParameter {
            name: "sigma_v",
            ..
        })
    ));
    let n = Unicycle::new(UnicycleNoise {
        sigma_v: 0.1,
        sigma_omega: 0.2,
        k_v: 0.5,
        k_omega: 0.0,
        reference_dt: None,
    })
    .unwrap()
    .control_noise(&Vector2::new(2.0, 1.0));
    assert!((n[(0, 0)] - (0.01 + 1.0)).abs() < 1e-12 && (n[(1, 1)] - 0.04).abs() < 1e-12);
}

#[test]
fn density_noise_scales_with_dt() {
    let per_step = Unicycle::new(UnicycleNoise {
        sigma_v: 0.1,
        sigma_omega: 0.2,
        k_v: 0.0,
        k_omega: 0.0,
        reference_dt: None,
    })
    .unwrap();
    let density = Unicycle::new(UnicycleNoise {
        reference_dt: Some(0.1),
        ..per_step.noise
    })
    .unwrap();
    let u = Vector2::new(0.5, 0.1);
    assert_eq!(
        per_step.control_noise_for(&u, 0.01),
        per_step.control_noise(&u)
    );
    // Ten steps of 0.01 s accumulate the same pose variance as one of 0.1 s.
    let n = density.control_noise_for(&u, 0.01);
    assert!((n[(0, 0)] - 0.01 * 10.0).abs() < 1e-12);
    assert_eq!(
        density.control_noise_for(&u, 0.0),
        nalgebra::Matrix2::zeros()
    );
    assert!(matches!(
        Unicycle::new(UnicycleNoise {
            reference_dt: Some(0.0),
            ..per_step.noise
        }),
        Err(SensorError::InvalidParameter {
            name: "reference_dt",
            ..
        })
    ));
}

/// The range σ grows with the measured range when `range_fraction` is set; the bearing
/// part and the default (`noise_for` = `noise`) are untouched.
#[test]
fn range_noise_grows_with_range() {
    let flat = RangeBearing::new(0.05, 0.01);
    let z = Vector2::new(4.0, 0.2);
    assert_eq!(flat.noise_for(&z), flat.noise());
    let growing = RangeBearing {
        range_fraction: 0.05,
        ..flat
    };
    let r = growing.noise_for(&z);
    assert!((r[(0, 0)] - (0.05f64.powi(2) + 0.2f64.powi(2))).abs() < 1e-15);
    assert_eq!(r[(1, 1)], 0.01f64.powi(2));
    assert_eq!((r[(0, 1)], r[(1, 0)]), (0.0, 0.0));
    assert!(growing.noise_for(&Vector2::new(1.0, 0.0))[(0, 0)] < r[(0, 0)]);
    let bo = BearingOnly::new(0.01);
    assert_eq!(bo.noise_for(&nalgebra::Vector1::new(0.3)), bo.noise());
}

/// `validate` names the first unusable parameter of each planar model.
#[test]
fn planar_models_validate_their_parameters() {
    let name = |r: Result<(), SensorError>| match r {
        Ok(()) => None,
        Err(SensorError::InvalidParameter { name, .. }) => Some(name),
        Err(e) => panic!("unexpected {e}"),
    };
    let rb = RangeBearing::new(0.1, 0.01);
    assert_eq!(name(rb.validate()), None);
    assert_eq!(
        name(RangeBearing::new(-0.1, 0.01).validate()),
        Some("sigma_range")
    );
    assert_eq!(
        name(RangeBearing::new(0.1, f64::NAN).validate()),
        Some("sigma_bearing")
    );
    let rf = RangeBearing {
        range_fraction: f64::INFINITY,
        ..rb
    };
    assert_eq!(name(rf.validate()), Some("range_fraction"));
    let fov = |max_bearing, min_range, max_range| RangeBearing {
        fov: vslam_sensors::PlanarFov {
            max_bearing,
            min_range,
            max_range,
        },
        ..rb
    };
    assert_eq!(name(fov(1.0, 0.0, f64::INFINITY).validate()), None);
    assert_eq!(name(fov(4.0, 0.0, 1.0).validate()), Some("fov.max_bearing"));
    assert_eq!(
        name(fov(1.0, f64::NAN, 1.0).validate()),
        Some("fov.min_range")
    );
    assert_eq!(name(fov(1.0, 1.0, 1.0).validate()), Some("fov.max_range"));
    let bo = BearingOnly::new(0.01);
    assert_eq!(name(bo.validate()), None);
    assert_eq!(
        name(BearingOnly::new(0.0).validate()),
        Some("sigma_bearing")
    );
    for (b, field) in [
        (
            BearingOnly {
                min_condition: f64::NAN,
                ..bo
            },
            "min_condition",
        ),
        (
            BearingOnly {
                min_range: -1.0,
                ..bo
            },
            "min_range",
        ),
    ] {
        assert_eq!(name(b.validate()), Some(field));
    }
}
