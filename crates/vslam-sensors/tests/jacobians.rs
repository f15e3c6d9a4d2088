//! Property tests: every analytic Jacobian of every model against central differences
//! (256+ random cases each, relative error ≤ 1e-6), through the one-line entry points of
//! `vslam_sensors::testing`.

use nalgebra::{SVector, Vector2, Vector3};
use proptest::prelude::*;
use vslam_geometry::{PanTilt, Pose2, check_jacobian, strategies};
use vslam_sensors::testing::{
    check_inverse_model, check_landmark_point, check_motion_model, check_observation_model,
};
use vslam_sensors::{
    BearingOnly, CalibratedUnicycle, CalibrationWalk, InverseModel, ObservationModel, PtzCamera,
    PtzInverseDepth, RangeBearing, Unicycle, UnicycleNoise, View,
};

const TOL: f64 = 1e-6;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 256,
        ..ProptestConfig::default()
    }
}

/// A robot pose, a pan/tilt, and a landmark in front of the camera at 1–15 m inside a
/// ±40° cone (well away from Z = 0).
fn ptz_scene() -> impl Strategy<Value = (Pose2, PanTilt, Vector3<f64>)> {
    (
        strategies::pose2(20.0),
        strategies::pan_tilt(2.5, 0.8),
        strategies::point_in_front(1.0, 15.0, 0.8),
    )
        .prop_map(|(robot, pt, p_cam)| {
            let cam = PtzCamera::default();
            let l = cam
                .mount
                .world_from_camera(&robot, pt)
                .transform_point(&p_cam);
            (robot, pt, l)
        })
}

/// Two views of one landmark with at least 3° of parallax, the point in front of both.
fn ptz_two_views() -> impl Strategy<Value = (Vec<View<PanTilt, 2>>, Vector3<f64>)> {
    (
        ptz_scene(),
        0.5f64..3.0,
        -2.0f64..2.0,
        -0.4f64..0.4,
        strategies::pan_tilt(0.3, 0.2),
    )
        .prop_filter_map(
            "second view must see the point with parallax",
            |((p1, pt1, l), fwd, side, dth, dpt)| {
                let cam = PtzCamera::default();
                let p2 = p1.compose(&Pose2::new(fwd, side, dth));
                let pt2 = PanTilt::new(pt1.pan + dpt.pan, pt1.tilt + dpt.tilt);
                let z1 = cam.linearize(&pt1, &p1, &l).ok()?.z;
                let z2 = cam.linearize(&pt2, &p2, &l).ok()?.z;
                let views = vec![
                    View {
                        pose: p1,
                        setting: pt1,
                        z: z1,
                    },
                    View {
                        pose: p2,
                        setting: pt2,
                        z: z2,
                    },
                ];
                (cam.parallax(&views)? > 3f64.to_radians()).then_some((views, l))
            },
        )
}

/// A robot pose and a planar landmark 0.5–20 m away.
fn planar_scene() -> impl Strategy<Value = (Pose2, Vector2<f64>)> {
    (strategies::pose2(20.0), 0.5f64..20.0, strategies::angle())
        .prop_map(|(p, r, a)| (p, Vector2::new(p.x + r * a.cos(), p.y + r * a.sin())))
}

/// Two planar views of a landmark with at least 3° parallax, the landmark ahead on each ray.
fn bearing_two_views() -> impl Strategy<Value = (Vec<View<(), 1>>, Vector2<f64>)> {
    (planar_scene(), strategies::pose2(20.0)).prop_filter_map("parallax", |((p1, l), p2)| {
        let s = BearingOnly::new(0.01);
        let z1 = s.linearize(&(), &p1, &l).ok()?.z;
        let z2 = s.linearize(&(), &p2, &l).ok()?.z;
        if (l - Vector2::new(p2.x, p2.y)).norm() < 0.5 {
            return None;
        }
        let views = vec![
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
        ];
        let par = s.parallax(&views)?;
        (par > 3f64.to_radians() && par < std::f64::consts::PI - 3f64.to_radians())
            .then_some((views, l))
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn unicycle_jacobians(pose in strategies::pose2(50.0), v in -2.0f64..2.0, w in -3.0f64..3.0, dt in 0.0f64..1.0) {
        check_motion_model(&Unicycle::default(), &pose.to_vector(), &Vector2::new(v, w), dt, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn calibrated_unicycle_jacobians(
        pose in strategies::pose2(50.0),
        scales in (0.5f64..2.0, 0.5f64..2.0, -0.2f64..0.2),
        v in -2.0f64..2.0,
        w in -3.0f64..3.0,
        dt in 0.0f64..1.0,
    ) {
        let model = CalibratedUnicycle::new(
            // No floor: the plain model (the gate is checked below).
            Unicycle::new(UnicycleNoise { sigma_v: 0.0, sigma_omega: 0.0, k_v: 0.05, k_omega: 0.05, reference_dt: None }).unwrap(),
            CalibrationWalk { bias_omega: 1e-3, ..CalibrationWalk::default() },
        ).unwrap();
        let x = nalgebra::SVector::from([pose.x, pose.y, pose.theta, scales.0, scales.1, scales.2]);
        check_motion_model(&model, &x, &Vector2::new(v, w), dt, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    /// Readings around the noise floor's gate, where the scale's share of a reading rises
    /// steeply (from 0 to 1 over ±1σ₀ around 3σ₀). The floor is 0.2 here so that the
    /// step keeps ~100 of the numeric differences' first steps (1e-3): with the default
    /// 0.02 the checker's own truncation error reaches 3e-6, while the analytic
    /// derivative matches a 50-digit one to 1e-31 (checked with mpmath).
    #[test]
    fn calibrated_unicycle_jacobians_near_the_noise_floor(
        pose in strategies::pose2(50.0),
        scales in (0.5f64..2.0, 0.5f64..2.0),
        v in -1.5f64..1.5,
        w in -1.5f64..1.5,
        dt in 0.01f64..1.0,
    ) {
        let noise = UnicycleNoise { sigma_v: 0.2, sigma_omega: 0.2, ..UnicycleNoise::default() };
        let model = CalibratedUnicycle::new(Unicycle::new(noise).unwrap(), CalibrationWalk::default()).unwrap();
        let x = nalgebra::SVector::from([pose.x, pose.y, pose.theta, scales.0, scales.1, 0.0]);
        check_motion_model(&model, &x, &Vector2::new(v, w), dt, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn ptz_observation_jacobians((robot, pt, l) in ptz_scene()) {
        check_observation_model(&PtzCamera::default(), &pt, &robot, &l, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn ptz_pan_tilt_jacobian((robot, pt, l) in ptz_scene()) {
        let cam = PtzCamera::default();
        let proj = cam.project_with_jacobians(pt, &robot, &l).unwrap();
        let f = |x: &SVector<f64, 2>| cam.project_with_jacobians(PanTilt::new(x[0], x[1]), &robot, &l).map(|p| p.pixel).unwrap_or(Vector2::repeat(f64::NAN));
        check_jacobian("ptz d/dpantilt", f, &Vector2::new(pt.pan, pt.tilt), &proj.d_pan_tilt, TOL, |a, b| a - b)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn ptz_inverse_jacobians((views, _l) in ptz_two_views()) {
        check_inverse_model(&PtzCamera::default(), &views, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn ptz_inverse_jacobians_with_noisy_pixels((mut views, _l) in ptz_two_views(), du in -3.0f64..3.0, dv in -3.0f64..3.0) {
        // Off the noise-free manifold the LS residual is non-zero: its term must be right too.
        views[1].z += Vector2::new(du, dv);
        if PtzCamera::default().initialize(&views).is_ok() {
            check_inverse_model(&PtzCamera::default(), &views, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
        }
    }

    #[test]
    fn ptz_inverse_depth_jacobians((views, l) in ptz_two_views(), du in -3.0f64..3.0, dv in -3.0f64..3.0) {
        // The landmark of the two views (noisy pixels too), observed from both and from
        // a third pose; its Euclidean point.
        let model = PtzInverseDepth::new(PtzCamera::default());
        let mut noisy = views.clone();
        noisy[1].z += Vector2::new(du, dv);
        for vs in [&views, &noisy] {
            let Ok(init) = model.initialize(vs) else { continue };
            check_inverse_model(&model, vs, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
            for v in vs.iter() {
                check_observation_model(&model, &v.setting, &v.pose, &init.landmark, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
            }
            check_landmark_point(&model, &init.landmark, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
        }
        // Noise-free views give the Euclidean camera's point back, and the same pixels.
        let init = model.initialize(&views).unwrap();
        let (p, _) = model.landmark_point(&init.landmark).unwrap();
        prop_assert!((p - l).norm() <= 1e-6 * (1.0 + l.norm()), "{p} vs {l}");
        for v in &views {
            let z = model.linearize(&v.setting, &v.pose, &init.landmark).unwrap().z;
            prop_assert!((z - v.z).norm() <= 1e-6, "{z} vs {}", v.z);
        }
    }

    #[test]
    fn range_bearing_jacobians((robot, l) in planar_scene()) {
        let s = RangeBearing::new(0.1, 0.01);
        check_observation_model(&s, &(), &robot, &l, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let z = s.linearize(&(), &robot, &l).unwrap().z;
        check_inverse_model(&s, &[View { pose: robot, setting: (), z }], TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn bearing_only_jacobians((robot, l) in planar_scene()) {
        check_observation_model(&BearingOnly::new(0.01), &(), &robot, &l, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    #[test]
    fn bearing_only_inverse_jacobians((views, _l) in bearing_two_views()) {
        check_inverse_model(&BearingOnly::new(0.01), &views, TOL).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }
}

#[test]
fn checker_catches_a_wrong_model() {
    // A deliberately wrong Jacobian must fail the same entry point.
    struct Wrong(RangeBearing);
    impl ObservationModel<2, 2> for Wrong {
        type Setting = ();
        fn linearize(
            &self,
            s: &(),
            r: &Pose2,
            l: &Vector2<f64>,
        ) -> Result<vslam_sensors::ObservationLinearization<2, 2>, vslam_sensors::SensorError>
        {
            let mut lin = self.0.linearize(s, r, l)?;
            lin.d_robot[(1, 2)] = -0.999; // should be −1
            Ok(lin)
        }
        fn observe(
            &self,
            s: &(),
            r: &Pose2,
            l: &Vector2<f64>,
        ) -> Result<Vector2<f64>, vslam_sensors::SensorError> {
            self.0.observe(s, r, l)
        }
        fn noise(&self) -> nalgebra::Matrix2<f64> {
            self.0.noise()
        }
    }
    let r = check_observation_model(
        &Wrong(RangeBearing::new(0.1, 0.01)),
        &(),
        &Pose2::new(0.0, 0.0, 0.1),
        &Vector2::new(3.0, 1.0),
        TOL,
    );
    assert!(r.is_err(), "{r:?}");
}
