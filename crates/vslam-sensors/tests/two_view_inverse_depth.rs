//! The two-view inverse-depth bearing model: its initialization's Jacobians against
//! central differences, the initialization against a naive reference (the least-squares
//! two-ray triangulation of [`BearingOnly`], whose point and Jacobians it must reproduce
//! through the chain rule), its observation model against [`InverseDepthBearing`]'s, and
//! bad input.

use nalgebra::{Vector1, Vector2, Vector4};
use proptest::prelude::*;
use vslam_geometry::{Pose2, angle_diff, strategies};
use vslam_sensors::testing::{check_inverse_model, check_observation_model};
use vslam_sensors::{
    BearingOnly, InverseDepthBearing, InverseModel, ObservationModel, SensorError,
    TwoViewInverseDepth, View,
};

const TOL: f64 = 1e-6;

fn sensor() -> TwoViewInverseDepth {
    TwoViewInverseDepth::new(0.01)
}

/// Two robot poses and a point 1–15 m in front of both, seen with 1–170° of parallax.
fn two_views() -> impl Strategy<Value = ([View<(), 1>; 2], Vector2<f64>)> {
    (
        strategies::pose2(10.0),
        -6.0f64..6.0,
        -6.0f64..6.0,
        strategies::angle(),
        strategies::angle(),
        1.0f64..15.0,
    )
        .prop_filter_map(
            "point in front of both views with parallax",
            |(p1, dx, dy, th2, a, r)| {
                let p2 = Pose2::new(p1.x + dx, p1.y + dy, th2);
                let l = Vector2::new(p1.x + r * a.cos(), p1.y + r * a.sin());
                let eu = BearingOnly::new(0.01);
                let z1 = eu.observe(&(), &p1, &l).ok()?;
                let z2 = eu.observe(&(), &p2, &l).ok()?;
                let par = angle_diff(p1.theta + z1[0], p2.theta + z2[0]).abs();
                let r2 = (l - Vector2::new(p2.x, p2.y)).norm();
                (par > 1f64.to_radians() && par < 170f64.to_radians() && r2 > 1.0).then_some((
                    [
                        View {
                            pose: p1,
                            setting: (),
                            z: z1,
                        },
                        View {
                            pose: p2,
                            setting: (),
                            z: z2,
                        },
                    ],
                    l,
                ))
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn inverse_jacobians((views, _) in two_views()) {
        check_inverse_model(&sensor(), &views, TOL)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn observation_jacobians((views, l) in two_views(), robot in strategies::pose2(10.0)) {
        let m = sensor().initialize(&views).unwrap().landmark;
        prop_assume!((l - Vector2::new(robot.x, robot.y)).norm() > 0.1);
        check_observation_model(&sensor(), &(), &robot, &m, TOL)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    /// The naive reference: [`BearingOnly`] triangulates the same two rays by least
    /// squares. The landmark's point must be its point, and the point's Jacobians through
    /// the chain rule, ∂p/∂vᵢ = ∂p/∂m · ∂m/∂vᵢ, must be its Jacobians.
    #[test]
    fn agrees_with_the_least_squares_triangulation((views, l) in two_views()) {
        let init = sensor().initialize(&views).unwrap();
        let m = init.landmark;
        prop_assert!(m[3] > 0.0);
        let (p, j) = InverseDepthBearing::point(&m).unwrap();
        let reference = BearingOnly {
            min_parallax_rad: 0.0,
            ..BearingOnly::new(0.01)
        }
        .initialize(&views)
        .unwrap();
        let scale = l.norm().max(1.0);
        prop_assert!((p - reference.landmark).norm() < 1e-9 * scale,
            "{p:?} vs {:?}", reference.landmark);
        prop_assert!((p - l).norm() < 1e-9 * scale, "{p:?} vs the truth {l:?}");
        for i in 0..2 {
            let dp = j * init.d_poses[i];
            let dz = j * init.d_measurements[i];
            let tol = 1e-7 * (1.0 + reference.d_poses[i].norm() + reference.d_measurements[i].norm());
            prop_assert!((dp - reference.d_poses[i]).norm() < tol,
                "view {i} ∂p/∂pose {dp} vs {}", reference.d_poses[i]);
            prop_assert!((dz - reference.d_measurements[i]).norm() < tol,
                "view {i} ∂p/∂z {dz} vs {}", reference.d_measurements[i]);
        }
        // Anchored at the first view, on its ray.
        prop_assert_eq!((m[0], m[1]), (views[0].pose.x, views[0].pose.y));
        prop_assert!(angle_diff(m[2], views[0].pose.theta + views[0].z[0]).abs() < 1e-12);
    }

    /// The observation model is [`InverseDepthBearing`]'s, exactly.
    #[test]
    fn observes_like_the_one_view_model((views, _) in two_views(), robot in strategies::pose2(10.0)) {
        let m = sensor().initialize(&views).unwrap().landmark;
        let a = sensor().linearize(&(), &robot, &m);
        let b = InverseDepthBearing::new(0.01, 0.4, 0.4).linearize(&(), &robot, &m);
        prop_assert_eq!(a, b);
    }
}

#[test]
fn the_views_determine_the_landmark() {
    assert_eq!(sensor().prior_covariance(), nalgebra::Matrix4::zeros());
    assert_eq!(TwoViewInverseDepth::MIN_VIEWS, 2);
}

#[test]
fn bad_input_is_refused_by_name() {
    let s = sensor();
    let view = |x: f64, y: f64, theta: f64, b: f64| View {
        pose: Pose2::new(x, y, theta),
        setting: (),
        z: Vector1::new(b),
    };
    let name = |r: Result<(), SensorError>| match r {
        Err(SensorError::InvalidParameter { name, .. }) => name,
        other => panic!("expected a named parameter error, got {other:?}"),
    };
    assert_eq!(
        name(TwoViewInverseDepth::new(0.0).validate()),
        "sigma_bearing"
    );
    let bad_parallax = TwoViewInverseDepth {
        min_parallax_rad: -1.0,
        ..s
    };
    assert_eq!(name(bad_parallax.validate()), "min_parallax_rad");
    let bad_range = TwoViewInverseDepth {
        min_range: f64::NAN,
        ..s
    };
    assert_eq!(name(bad_range.validate()), "min_range");
    assert!(s.validate().is_ok());

    // Exactly two views.
    let a = view(0.0, 0.0, 0.0, 0.5);
    assert_eq!(
        s.initialize(&[a]).map(|_| ()),
        Err(SensorError::NotEnoughViews { needed: 2, got: 1 })
    );
    assert_eq!(
        s.initialize(&[a, a, a]).map(|_| ()),
        Err(SensorError::NotEnoughViews { needed: 2, got: 3 })
    );
    // The same ray twice: no parallax, so no depth.
    match s.initialize(&[a, view(1.0, 0.0, 0.0, 0.5)]) {
        Err(SensorError::InsufficientParallax {
            parallax_rad,
            min_rad,
        }) => {
            assert!(parallax_rad.abs() < 1e-12);
            assert_eq!(min_rad, s.min_parallax_rad);
        }
        other => panic!("{other:?}"),
    }
    // The first ray runs from (0, 0) along +x. One from (−2, 1) along −45° crosses its
    // line at (−1, 0), behind the first view.
    let first = view(0.0, 0.0, 0.0, 0.0);
    let diverging = view(-2.0, 1.0, 0.0, -std::f64::consts::FRAC_PI_4);
    match s.initialize(&[first, diverging]) {
        Err(SensorError::TriangulatedBehind { view, depth }) => {
            assert_eq!(view, 0);
            assert!(depth < 0.0, "depth {depth}");
        }
        other => panic!("{other:?}"),
    }
    // One from (2, 1) along +45° crosses it at (1, 0): in front of the first view, behind
    // the second.
    let behind_second = view(2.0, 1.0, 0.0, std::f64::consts::FRAC_PI_4);
    match s.initialize(&[first, behind_second]) {
        Err(SensorError::TriangulatedBehind { view, depth }) => {
            assert_eq!(view, 1);
            assert!(depth < 0.0, "depth {depth}");
        }
        other => panic!("{other:?}"),
    }
    // With both thresholds at zero: parallel rays are still refused, and so is a second
    // ray through the first view's position (depth 0 along the first ray, no inverse).
    let lax = TwoViewInverseDepth {
        min_parallax_rad: 0.0,
        min_range: 0.0,
        ..s
    };
    assert!(matches!(
        lax.initialize(&[first, view(1.0, 1.0, 0.0, 0.0)]),
        Err(SensorError::InsufficientParallax { parallax_rad, .. }) if parallax_rad == 0.0
    ));
    match lax.initialize(&[first, view(1.0, 1.0, 0.0, -0.75 * std::f64::consts::PI)]) {
        Err(SensorError::TriangulatedBehind { view: 0, depth }) => {
            assert!(depth.abs() < 1e-12, "depth {depth}");
        }
        other => panic!("{other:?}"),
    }
    // Non-finite input is named.
    assert!(matches!(
        s.initialize(&[first, view(1.0, f64::NAN, 0.0, 0.3)]),
        Err(SensorError::NonFinite { .. })
    ));
    assert!(matches!(
        s.initialize(&[first, view(1.0, 1.0, 0.0, f64::INFINITY)]),
        Err(SensorError::NonFinite {
            what: "bearing",
            ..
        })
    ));
    // A good pair: from (2, 1) along −45° the ray meets the first at (3, 0), depth 3.
    let toward = view(2.0, 1.0, 0.0, -std::f64::consts::FRAC_PI_4);
    let m = s.initialize(&[first, toward]).unwrap().landmark;
    assert!(
        (m - Vector4::new(0.0, 0.0, 0.0, 1.0 / 3.0)).norm() < 1e-12,
        "{m}"
    );
}
