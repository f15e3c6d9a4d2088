//! The inverse-depth bearing model: Jacobians against central differences, the model
//! against a naive reference (the Euclidean point through [`BearingOnly`]), one-view
//! initialization, points at infinity, and bad input.

use nalgebra::{SVector, Vector1, Vector2, Vector4};
use proptest::prelude::*;
use vslam_geometry::{Pose2, check_jacobian, strategies};
use vslam_sensors::testing::{check_inverse_model, check_observation_model};
use vslam_sensors::{
    BearingOnly, InverseDepthBearing, InverseModel, ObservationModel, SensorError, View,
};

const TOL: f64 = 1e-6;

fn sensor() -> InverseDepthBearing {
    InverseDepthBearing::new(0.01, 0.4, 0.4)
}

/// A robot pose and an inverse-depth landmark anchored within 10 m of it, ρ from −0.5
/// (beyond infinity) to 2 m⁻¹, kept where the direction does not nearly vanish.
fn scene() -> impl Strategy<Value = (Pose2, Vector4<f64>)> {
    (
        strategies::pose2(10.0),
        -10.0f64..10.0,
        -10.0f64..10.0,
        strategies::angle(),
        -0.5f64..2.0,
    )
        .prop_filter_map("direction must not vanish", |(robot, dx, dy, phi, rho)| {
            let m = Vector4::new(robot.x + dx, robot.y + dy, phi, rho);
            let u = rho * dx + phi.cos();
            let w = rho * dy + phi.sin();
            (u * u + w * w > 0.01).then_some((robot, m))
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn observation_jacobians((robot, m) in scene()) {
        check_observation_model(&sensor(), &(), &robot, &m, TOL)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn inverse_jacobians(robot in strategies::pose2(10.0), b in strategies::angle()) {
        let views = [View { pose: robot, setting: (), z: Vector1::new(b) }];
        check_inverse_model(&sensor(), &views, TOL)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    /// The point and its Jacobian, against central differences.
    #[test]
    fn point_jacobian((_, m) in scene(), rho in 0.1f64..2.0) {
        let m = Vector4::new(m[0], m[1], m[2], rho);
        let (_, j) = InverseDepthBearing::point(&m).unwrap();
        check_jacobian(
            "point",
            |x: &SVector<f64, 4>| InverseDepthBearing::point(x).map_or(Vector2::repeat(f64::NAN), |p| p.0),
            &m,
            &j,
            TOL,
            |a, b| a - b,
        )
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    /// For ρ > 0 the model is the Euclidean bearing of the landmark's point: the same
    /// bearing, the same ∂/∂robot, and ∂/∂m = ∂b/∂p · ∂p/∂m, through [`BearingOnly`] as
    /// the naive reference.
    #[test]
    fn agrees_with_the_euclidean_point((robot, m) in scene(), rho in 0.1f64..2.0) {
        let m = Vector4::new(m[0], m[1], m[2], rho);
        let (p, j) = InverseDepthBearing::point(&m).unwrap();
        prop_assume!(((p.x - robot.x).powi(2) + (p.y - robot.y).powi(2)).sqrt() > 0.1);
        let id = sensor().linearize(&(), &robot, &m).unwrap();
        let eu = BearingOnly::new(0.01).linearize(&(), &robot, &p).unwrap();
        let dz = vslam_geometry::angle_diff(id.z[0], eu.z[0]);
        prop_assert!(dz.abs() < 1e-9, "bearing {} vs {}", id.z[0], eu.z[0]);
        prop_assert!((id.d_robot - eu.d_robot).norm() < 1e-8 * (1.0 + eu.d_robot.norm()));
        let chain = eu.d_landmark * j;
        prop_assert!((id.d_landmark - chain).norm() < 1e-8 * (1.0 + chain.norm()),
            "{:?} vs {:?}", id.d_landmark, chain);
    }

    /// A landmark initialized from one view predicts that view's bearing whatever its
    /// depth, and its ray holds the true point.
    #[test]
    fn one_view_round_trip(robot in strategies::pose2(10.0), r in 0.5f64..20.0,
                           a in strategies::angle(), rho in 0.05f64..3.0) {
        let s = sensor();
        let l = Vector2::new(robot.x + r * a.cos(), robot.y + r * a.sin());
        let z = BearingOnly::new(0.01).observe(&(), &robot, &l).unwrap();
        let mut m = s.initialize(&[View { pose: robot, setting: (), z }]).unwrap().landmark;
        prop_assert_eq!(m[3], s.rho_prior);
        m[3] = rho;
        let back = s.linearize(&(), &robot, &m).unwrap().z;
        prop_assert!(vslam_geometry::angle_diff(back[0], z[0]).abs() < 1e-9);
        m[3] = 1.0 / r;
        let (p, _) = InverseDepthBearing::point(&m).unwrap();
        prop_assert!((p - l).norm() < 1e-9 * r.max(1.0), "{p:?} vs {l:?}");
    }
}

#[test]
fn a_point_at_infinity_has_the_same_bearing_from_everywhere() {
    let s = sensor();
    let m = Vector4::new(1.0, 2.0, 0.7, 0.0);
    for robot in [Pose2::new(0.0, 0.0, 0.1), Pose2::new(-30.0, 45.0, -2.0)] {
        let z = s.linearize(&(), &robot, &m).unwrap().z[0];
        assert!(vslam_geometry::angle_diff(z, 0.7 - robot.theta).abs() < 1e-12);
    }
    // It has no Euclidean position, and is at infinite range for the field of view.
    assert_eq!(
        InverseDepthBearing::point(&m),
        Err(SensorError::BehindFirstView { inverse_depth: 0.0 })
    );
    let mut limited = s;
    limited.fov.max_range = 10.0;
    assert!(matches!(
        limited.observe(&(), &Pose2::identity(), &m),
        Err(SensorError::InvalidParameter { name: "range", .. })
    ));
    assert!(s.observe(&(), &Pose2::identity(), &m).is_ok());
}

#[test]
fn prior_holds_only_the_depth() {
    let p = sensor().prior_covariance();
    for i in 0..4 {
        for j in 0..4 {
            let want = if (i, j) == (3, 3) { 0.16 } else { 0.0 };
            assert!(
                (p[(i, j)] - want).abs() < 1e-15,
                "({i}, {j}) = {}",
                p[(i, j)]
            );
        }
    }
    // The two-view models determine their landmark: no prior.
    assert_eq!(
        BearingOnly::new(0.01).prior_covariance(),
        nalgebra::Matrix2::zeros()
    );
}

#[test]
fn bad_input_is_refused_by_name() {
    let s = sensor();
    let robot = Pose2::new(0.0, 0.0, 0.0);
    let m = Vector4::new(1.0, 1.0, 0.3, 0.5);
    let name = |r: Result<(), SensorError>| match r {
        Err(SensorError::InvalidParameter { name, .. }) => name,
        other => panic!("expected a named parameter error, got {other:?}"),
    };
    assert_eq!(
        name(InverseDepthBearing::new(0.0, 0.4, 0.4).validate()),
        "sigma_bearing"
    );
    assert_eq!(
        name(InverseDepthBearing::new(0.01, 0.0, 0.4).validate()),
        "rho_prior"
    );
    assert_eq!(
        name(InverseDepthBearing::new(0.01, 0.4, f64::NAN).validate()),
        "sigma_rho"
    );
    assert!(s.validate().is_ok());
    assert!(matches!(
        s.linearize(&(), &Pose2::new(f64::NAN, 0.0, 0.0), &m),
        Err(SensorError::NonFinite { .. })
    ));
    assert!(matches!(
        s.linearize(&(), &robot, &Vector4::new(1.0, 1.0, f64::INFINITY, 0.5)),
        Err(SensorError::NonFinite { .. })
    ));
    // The robot at the point: the bearing is undefined; the range is reported in metres
    // (here the robot is 1e-10 m from the point at depth 0.5 m).
    let at = Vector4::new(-0.5 + 1e-10, 0.0, 0.0, 2.0);
    match s.linearize(&(), &robot, &at) {
        Err(SensorError::ZeroRange { range }) => assert!((range - 1e-10).abs() < 1e-15),
        other => panic!("{other:?}"),
    }
    // A negative inverse depth is behind the first view: no Euclidean point.
    assert_eq!(
        InverseDepthBearing::point(&Vector4::new(0.0, 0.0, 0.0, -0.2)),
        Err(SensorError::BehindFirstView {
            inverse_depth: -0.2
        })
    );
    // At least one view; with several, the last one (earlier views get zero Jacobians).
    let v = View {
        pose: robot,
        setting: (),
        z: Vector1::new(0.1),
    };
    assert!(matches!(
        s.initialize(&[]),
        Err(SensorError::NotEnoughViews { needed: 1, got: 0 })
    ));
    let later = View {
        pose: Pose2::new(1.0, 2.0, 0.3),
        ..v
    };
    let two = s.initialize(&[v, later]).unwrap();
    assert_eq!(two.landmark, s.initialize(&[later]).unwrap().landmark);
    assert_eq!(two.d_poses.len(), 2);
    assert_eq!(two.d_poses[0], nalgebra::SMatrix::<f64, 4, 3>::zeros());
    assert_eq!(
        two.d_measurements[0],
        nalgebra::SMatrix::<f64, 4, 1>::zeros()
    );
    assert!(matches!(
        s.initialize(&[View {
            z: Vector1::new(f64::NAN),
            ..v
        }]),
        Err(SensorError::NonFinite { .. })
    ));
}
