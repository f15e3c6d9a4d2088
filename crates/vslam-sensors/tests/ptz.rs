//! PTZ camera: the independent golden vectors, the corrected tilt→camera rotation,
//! round trips through the two-view inverse model, bad input, and a snapshot.

use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use serde_json::Value;
use vslam_geometry::{MountOffsets, PanTilt, Pose2, strategies};
use vslam_sensors::{
    ImageSize, Intrinsics, InverseModel, ObservationModel, PixelNoise, PtzCamera, SensorError,
    TriangulationConfig, View,
};

/// The golden vectors, committed at `testdata/ptz_golden.json` (see testdata/README.md).
fn golden() -> Value {
    let path = vslam_testdata::fixture("ptz_golden.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).expect("golden file parses")
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn vec3(v: &Value) -> Vector3<f64> {
    Vector3::new(f(&v[0]), f(&v[1]), f(&v[2]))
}

fn pose(v: &Value) -> Pose2 {
    Pose2::new(f(&v[0]), f(&v[1]), f(&v[2]))
}

fn camera_from(g: &Value) -> PtzCamera {
    let m = &g["mount"];
    let i = &g["intrinsics"];
    PtzCamera {
        mount: MountOffsets {
            x_pr: f(&m["x_pr"]),
            z_pr: f(&m["z_pr"]),
            x_tp: f(&m["x_tp"]),
            z_tp: f(&m["z_tp"]),
            x_ct: f(&m["x_ct"]),
            y_ct: f(&m["y_ct"]),
            z_ct: f(&m["z_ct"]),
        },
        intrinsics: Intrinsics {
            alpha_u: f(&i["alpha_u"]),
            alpha_v: f(&i["alpha_v"]),
            u0: f(&i["u0"]),
            v0: f(&i["v0"]),
        },
        image: ImageSize {
            width: i["width"].as_u64().unwrap() as u32,
            height: i["height"].as_u64().unwrap() as u32,
        },
        ..PtzCamera::default()
    }
}

/// |a − b| ≤ tol · max(|b|, 1) entrywise.
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

#[test]
fn reproduces_every_golden_vector() {
    let g = golden();
    let cam = camera_from(&g);
    let cases = g["projection"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let robot = pose(&case["robot"]);
        let pt = PanTilt::new(f(&case["pan"]), f(&case["tilt"]));
        let l = vec3(&case["landmark"]);
        let proj = cam.project_with_jacobians(pt, &robot, &l).unwrap();
        let pixel = &case["pixel"];
        assert!(
            close(proj.pixel.x, f(&pixel[0]), 1e-9) && close(proj.pixel.y, f(&pixel[1]), 1e-9),
            "{name}: pixel {:?}",
            proj.pixel
        );
        let pc = vec3(&case["point_in_camera"]);
        for k in 0..3 {
            assert!(
                close(proj.point_in_camera[k], pc[k], 1e-9),
                "{name}: point_in_camera {:?} vs {pc:?}",
                proj.point_in_camera
            );
        }
        if let Some(m) = case.get("camera_from_world") {
            let ours = cam.camera_from_world(pt, &robot);
            for r in 0..4 {
                for c in 0..4 {
                    assert!(
                        close(ours.matrix()[(r, c)], f(&m[r][c]), 1e-9),
                        "{name}: M[{r}][{c}]"
                    );
                }
            }
        }
        assert!(
            cam.project(pt, &robot, &l).is_ok(),
            "{name} is inside the image"
        );
    }
    let tri = &g["triangulation"];
    let views: Vec<View<PanTilt, 2>> = tri["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| View {
            pose: pose(&v["robot"]),
            setting: PanTilt::new(f(&v["pan"]), f(&v["tilt"])),
            z: Vector2::new(f(&v["pixel"][0]), f(&v["pixel"][1])),
        })
        .collect();
    let l = cam.initialize(&views).unwrap().landmark;
    let expect = vec3(&tri["triangulated"]);
    let truth = vec3(&tri["landmark"]);
    for k in 0..3 {
        assert!(
            close(l[k], expect[k], 1e-9),
            "triangulated {l:?} vs {expect:?}"
        );
        assert!(close(l[k], truth[k], 1e-9));
    }
}

#[test]
fn tilt_to_camera_is_a_rotation_and_the_axis_projects_to_the_principal_point() {
    let cam = PtzCamera::default();
    let r = vslam_geometry::tilt_from_camera_rotation();
    assert!(
        (r.determinant() - 1.0).abs() < 1e-15,
        "det {}",
        r.determinant()
    );
    // The seed's printed tilt→camera matrix is a reflection (DESIGN.md §3); ours is a
    // proper rotation, and so is every other link of the chain.
    for pt in [
        PanTilt::new(0.0, 0.0),
        PanTilt::new(0.4, -0.2),
        PanTilt::new(-1.5, 0.6),
    ] {
        for t in [
            cam.mount.robot_from_pan(pt.pan),
            cam.mount.pan_from_tilt(pt.tilt),
            cam.mount.tilt_from_camera(),
        ] {
            assert!((t.rotation().determinant() - 1.0).abs() < 1e-12);
        }
        let m = cam.camera_from_world(pt, &Pose2::new(2.0, -1.0, 0.7));
        assert!((m.rotation().determinant() - 1.0).abs() < 1e-12);
    }
    let robot = Pose2::identity();
    let centre = cam
        .mount
        .world_from_camera(&robot, PanTilt::default())
        .translation();
    let proj = cam
        .project_with_jacobians(
            PanTilt::default(),
            &robot,
            &(centre + Vector3::new(3.0, 0.0, 0.0)),
        )
        .unwrap();
    assert!(proj.point_in_camera.z > 0.0);
    assert!((proj.pixel - Vector2::new(cam.intrinsics.u0, cam.intrinsics.v0)).norm() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Noise-free: project from two poses with parallax, triangulate back to 1e-9 relative.
    #[test]
    fn project_then_triangulate(robot in strategies::pose2(10.0), pt in strategies::pan_tilt(1.0, 0.3),
                                p_cam in strategies::point_in_front(2.0, 12.0, 0.5),
                                fwd in 1.0f64..3.0, side in -1.0f64..1.0) {
        let cam = PtzCamera::default();
        let l = cam.mount.world_from_camera(&robot, pt).transform_point(&p_cam);
        let robot2 = robot.compose(&Pose2::new(fwd, side, 0.0));
        let (Ok(z1), Ok(z2)) = (cam.linearize(&pt, &robot, &l), cam.linearize(&pt, &robot2, &l)) else {
            return Ok(());
        };
        let views = [View { pose: robot, setting: pt, z: z1.z }, View { pose: robot2, setting: pt, z: z2.z }];
        prop_assume!(cam.parallax(&views).unwrap() > 2f64.to_radians());
        let back = cam.initialize(&views).unwrap().landmark;
        prop_assert!((back - l).norm() <= 1e-9 * l.norm().max(1.0), "{back:?} vs {l:?}");
    }
}

#[test]
fn bad_input_gives_typed_errors() {
    let cam = PtzCamera::default();
    let pt = PanTilt::default();
    let robot = Pose2::identity();
    let ahead = Vector3::new(5.0, 0.0, 0.37);
    assert!(matches!(
        cam.project(pt, &robot, &Vector3::new(f64::NAN, 0.0, 0.0)),
        Err(SensorError::NonFinite {
            what: "landmark",
            ..
        })
    ));
    assert!(matches!(
        cam.project(pt, &Pose2::new(0.0, f64::INFINITY, 0.0), &ahead),
        Err(SensorError::NonFinite {
            what: "robot y",
            ..
        })
    ));
    assert!(matches!(
        cam.project(PanTilt::new(f64::NAN, 0.0), &robot, &ahead),
        Err(SensorError::NonFinite { what: "pan", .. })
    ));
    match cam.project(pt, &robot, &Vector3::new(-5.0, 0.0, 0.37)) {
        Err(SensorError::BehindCamera { depth, .. }) => assert!(depth < 0.0),
        other => panic!("expected BehindCamera, got {other:?}"),
    }
    // The camera centre itself: depth 0.
    let centre = cam.mount.world_from_camera(&robot, pt).translation();
    assert!(matches!(
        cam.project(pt, &robot, &centre),
        Err(SensorError::BehindCamera { .. })
    ));
    assert!(matches!(
        cam.project(pt, &robot, &Vector3::new(5.0, 20.0, 0.37)),
        Err(SensorError::OutsideImage { .. })
    ));
    // A camera built without `validate` and a minimum depth ≤ 0 still refuses points
    // behind it (they would project to a mirrored pixel).
    let careless = PtzCamera {
        min_depth: -1.0,
        ..cam
    };
    assert!(careless.validate().is_err());
    match careless.project_with_jacobians(pt, &robot, &Vector3::new(-5.0, 0.0, 0.37)) {
        Err(SensorError::BehindCamera { depth, .. }) => assert!(depth < 0.0),
        other => panic!("expected BehindCamera, got {other:?}"),
    }
    assert!(matches!(
        careless.project_with_jacobians(pt, &robot, &centre),
        Err(SensorError::BehindCamera { .. })
    ));

    // Zero parallax: the same view twice; and the same ray from two poses along it.
    let z = cam.observe(&pt, &robot, &ahead).unwrap();
    let v = View {
        pose: robot,
        setting: pt,
        z,
    };
    assert!(matches!(
        cam.initialize(&[v, v]),
        Err(SensorError::InsufficientParallax { .. })
    ));
    let along = View {
        pose: Pose2::new(1.0, 0.0, 0.0),
        setting: pt,
        z,
    };
    assert!(matches!(
        cam.initialize(&[v, along]),
        Err(SensorError::InsufficientParallax { .. })
    ));
    assert!(matches!(
        cam.initialize(&[v]),
        Err(SensorError::NotEnoughViews { needed: 2, got: 1 })
    ));
    let mut nan = v;
    nan.z[0] = f64::NAN;
    assert!(matches!(
        cam.initialize(&[v, nan]),
        Err(SensorError::NonFinite { what: "pixel", .. })
    ));

    // Rays that cross behind the cameras: triangulated point behind a view.
    let left = View {
        pose: Pose2::new(0.0, 1.0, 0.0),
        setting: pt,
        z: Vector2::new(200.0, 240.0),
    };
    let right = View {
        pose: Pose2::new(0.0, -1.0, 0.0),
        setting: pt,
        z: Vector2::new(440.0, 240.0),
    };
    assert!(matches!(
        cam.initialize(&[left, right]),
        Err(SensorError::TriangulatedBehind { .. })
    ));

    // Ill-conditioned with a strict threshold.
    let strict = PtzCamera {
        triangulation: TriangulationConfig {
            min_parallax_rad: 0.0,
            min_condition: 0.9,
        },
        ..cam
    };
    let v2 = View {
        pose: Pose2::new(1.0, -0.5, 0.2),
        setting: pt,
        z: cam
            .observe(&pt, &Pose2::new(1.0, -0.5, 0.2), &ahead)
            .unwrap(),
    };
    assert!(matches!(
        strict.initialize(&[v, v2]),
        Err(SensorError::IllConditioned { .. })
    ));

    // Invalid parameters.
    let bad = PtzCamera {
        intrinsics: Intrinsics {
            alpha_u: -1.0,
            ..Intrinsics::default()
        },
        ..cam
    };
    assert!(matches!(
        bad.validate(),
        Err(SensorError::InvalidParameter {
            name: "alpha_u",
            ..
        })
    ));
    let bad = PtzCamera {
        noise: PixelNoise {
            sigma_u: f64::NAN,
            sigma_v: 1.0,
        },
        ..cam
    };
    assert!(matches!(
        bad.validate(),
        Err(SensorError::InvalidParameter {
            name: "sigma_u",
            ..
        })
    ));
    // Zero noise would give the filter a singular measurement covariance.
    let noiseless = PtzCamera {
        noise: PixelNoise {
            sigma_u: 1.0,
            sigma_v: 0.0,
        },
        ..cam
    };
    assert!(matches!(
        ObservationModel::validate(&noiseless),
        Err(SensorError::InvalidParameter {
            name: "sigma_v",
            ..
        })
    ));
    assert!(cam.validate().is_ok());
}

#[test]
fn snapshot_of_one_configuration() {
    let cam = PtzCamera::default();
    let p = cam
        .project_with_jacobians(
            PanTilt::new(0.2, -0.1),
            &Pose2::new(1.0, 2.0, 0.3),
            &Vector3::new(4.0, 3.0, 1.2),
        )
        .unwrap();
    let round = |x: f64| (x * 1e9).round() / 1e9;
    let m = |rows: usize, cols: usize, get: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
        (0..rows)
            .map(|r| (0..cols).map(|c| round(get(r, c))).collect())
            .collect()
    };
    let snap = serde_json::json!({
        "pixel": [round(p.pixel.x), round(p.pixel.y)],
        "point_in_camera": [round(p.point_in_camera.x), round(p.point_in_camera.y), round(p.point_in_camera.z)],
        "d_robot": m(2, 3, &|r, c| p.d_robot[(r, c)]),
        "d_landmark": m(2, 3, &|r, c| p.d_landmark[(r, c)]),
        "d_pan_tilt": m(2, 2, &|r, c| p.d_pan_tilt[(r, c)]),
    });
    insta::assert_json_snapshot!("ptz_projection_general_pose", snap);
}
