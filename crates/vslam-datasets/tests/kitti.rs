//! The KITTI loader, odometry, camera model, source and front-end evaluation.
//!
//! The tests on the real excerpts (`kitti-excerpt/` under `../shared/data` or
//! `$VSLAM_SHARED_DATA`) are skipped, saying so, when the data is absent
//! (`VSLAM_REQUIRE_DATA=1` makes that a failure). The others build their own small
//! sequences in a temporary folder and always run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use image::{GrayImage, Luma};
use nalgebra::{Vector2, Vector3};
use vslam_datasets::*;
use vslam_geometry::{PanTilt, Pose2, Transform3, rot_y, rot_z, wrap_angle};
use vslam_map::{FeatureId, LandmarkId, MapError, PredictedObservation, Predictor, StepSource};
use vslam_sensors::{Intrinsics, ObservationModel, Unicycle};
use vslam_vision::FrontEndOptions;

/// A sequence folder of the excerpt, or `None` (after one skip line) when it is absent.
fn excerpt(sequence: &str, what: &str) -> Option<PathBuf> {
    vslam_testdata::shared_data(&format!("kitti-excerpt/{sequence}"), what)
}

fn load(dir: &Path) -> KittiSequence {
    KittiSequence::load(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
}

const SEQUENCES: [(&str, u32, u32); 2] = [("sequence_1", 1226, 370), ("sequence_2", 1241, 376)];

#[test]
fn both_sequences_load_with_51_poses_and_their_image_sizes() {
    for (name, width, height) in SEQUENCES {
        let Some(dir) = excerpt(name, "kitti::both_sequences_load") else {
            return;
        };
        let s = load(&dir);
        assert_eq!(s.len(), 51, "{name}");
        assert_eq!(s.image_paths().len(), 51);
        assert!(s.image_paths()[50].ends_with("image_l/000050.png"));
        assert_eq!(
            (s.image_size().width, s.image_size().height),
            (width, height)
        );
        assert!(s.calibration().p1.is_some());
        let k = s.calibration().intrinsics();
        assert!(k.alpha_u > 700.0 && k.alpha_u == k.alpha_v, "{k:?}");
        // Frame 0 is the identity: the robot starts at the origin, facing +x, with the
        // camera 1.65 m above the road.
        let p0 = s.planar_truth()[0];
        assert!(p0.x.abs() < 1e-9 && p0.y.abs() < 1e-9 && p0.theta.abs() < 1e-9);
        let c0 = s.world_from_camera()[0].translation();
        assert!((c0 - Vector3::new(0.0, 0.0, KITTI_CAMERA_HEIGHT)).norm() < 1e-9);
        let path: f64 = s
            .planar_truth()
            .windows(2)
            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
            .sum();
        assert!((50.0..61.0).contains(&path), "{name}: path {path}");
    }
    // sequence_1 drives straight ahead; sequence_2 turns by 98° to the right (the camera
    // ends up looking along its start's +x: the images show the road curving right).
    let (Some(d1), Some(d2)) = (
        excerpt("sequence_1", "kitti::headings"),
        excerpt("sequence_2", "kitti::headings"),
    ) else {
        return;
    };
    let end1 = *load(&d1).planar_truth().last().unwrap();
    let end2 = *load(&d2).planar_truth().last().unwrap();
    assert!(
        end1.x > 59.0 && end1.y.abs() < 1.5 && end1.theta.abs() < 0.05,
        "{end1:?}"
    );
    assert!((end2.theta.to_degrees() + 98.0).abs() < 1.0, "{end2:?}");
    assert!(end2.y < -35.0, "{end2:?}");
}

#[test]
fn noise_free_dead_reckoning_ends_within_half_a_metre() {
    for (name, ..) in SEQUENCES {
        let Some(dir) = excerpt(name, "kitti::noise_free_dead_reckoning") else {
            return;
        };
        let s = load(&dir);
        let truth = s.planar_truth();
        let unicycle = Unicycle::default();
        for form in [KittiControlForm::Chord, KittiControlForm::Heading] {
            let controls = s.odometry(form, &KittiOdometryNoise::NONE, 7).unwrap();
            assert_eq!(controls.len(), truth.len());
            let mut pose = truth[0];
            let mut worst_heading: f64 = 0.0;
            for (k, u) in controls.iter().enumerate().skip(1) {
                pose = unicycle.propagate_pose(&pose, u, KITTI_DT).unwrap();
                worst_heading = worst_heading.max(wrap_angle(pose.theta - truth[k].theta).abs());
            }
            let end = truth.last().unwrap();
            let miss = (pose.x - end.x).hypot(pose.y - end.y);
            assert!(
                wrap_angle(pose.theta - end.theta).abs() < 1e-9,
                "{name} {form:?}"
            );
            match form {
                // The default form reproduces the positions (but not every heading).
                KittiControlForm::Chord => {
                    assert!(miss < 0.5, "{name}: ends {miss} m from the truth");
                    assert!(worst_heading.to_degrees() < 4.0, "{name}: {worst_heading}");
                }
                // The other one every heading (but drifts sideways in the turn).
                KittiControlForm::Heading => {
                    assert!(worst_heading < 1e-9, "{name}: {worst_heading}");
                    assert!(miss < 2.0, "{name}: ends {miss} m from the truth");
                }
            }
        }
        // The default noise changes the controls, the same way for the same seed.
        let noise = KittiOdometryNoise::default();
        let a = s.odometry(KittiControlForm::Chord, &noise, 7).unwrap();
        assert_eq!(a, s.odometry(KittiControlForm::Chord, &noise, 7).unwrap());
        assert_ne!(a, s.odometry(KittiControlForm::Chord, &noise, 8).unwrap());
        assert_eq!(a[0].v, 0.0);
    }
}

#[test]
fn a_point_ten_metres_ahead_at_camera_height_projects_to_the_principal_point() {
    for (name, ..) in SEQUENCES {
        let Some(dir) = excerpt(name, "kitti::projection") else {
            return;
        };
        let s = load(&dir);
        let camera = s.camera(&KittiCameraOptions::default()).unwrap();
        let k = s.calibration().intrinsics();
        assert_eq!(camera.intrinsics, k);
        assert_eq!(camera.image, s.image_size());
        assert_eq!(camera.min_depth, 1.0);
        for pose in s.planar_truth().iter().step_by(10) {
            let ahead = Vector3::new(
                pose.x + 10.0 * pose.theta.cos(),
                pose.y + 10.0 * pose.theta.sin(),
                KITTI_CAMERA_HEIGHT,
            );
            let z = camera.observe(&PanTilt::default(), pose, &ahead).unwrap();
            assert!((z - Vector2::new(k.u0, k.v0)).norm() < 1e-9, "{name}: {z}");
            // The camera centre is the robot's position, 1.65 m up.
            let c = camera
                .mount
                .world_from_camera(pose, PanTilt::default())
                .translation();
            assert!((c - Vector3::new(pose.x, pose.y, KITTI_CAMERA_HEIGHT)).norm() < 1e-12);
        }
        // A point 0.5 m ahead is nearer than the 1 m minimum depth.
        let near = Vector3::new(0.5, 0.0, KITTI_CAMERA_HEIGHT);
        assert!(
            camera
                .observe(&PanTilt::default(), &Pose2::identity(), &near)
                .is_err()
        );
    }
}

/// A predictor that predicts nothing.
struct Nothing;

impl Predictor<PanTilt, 2> for Nothing {
    fn predict(&self, _: &PanTilt) -> Result<Vec<PredictedObservation<2>>, MapError> {
        Ok(Vec::new())
    }

    fn pose(&self) -> Result<Pose2, MapError> {
        Ok(Pose2::identity())
    }
}

/// A predictor of given pixels (id, z), with S = σ² I.
struct Given(Vec<(u64, Vector2<f64>)>, f64);

impl Predictor<PanTilt, 2> for Given {
    fn pose(&self) -> Result<Pose2, MapError> {
        Ok(Pose2::identity())
    }

    fn predict(&self, _: &PanTilt) -> Result<Vec<PredictedObservation<2>>, MapError> {
        Ok(self
            .0
            .iter()
            .map(|&(id, z)| PredictedObservation {
                landmark: LandmarkId { 0: id },
                feature: Some(FeatureId(id)),
                z,
                s: nalgebra::Matrix2::identity() * self.1 * self.1,
            })
            .collect())
    }
}

#[test]
fn the_source_tracks_real_corners_and_its_matches_agree_with_the_true_geometry() {
    let Some(dir) = excerpt("sequence_1", "kitti::source_on_real_images") else {
        return;
    };
    let s = load(&dir);
    let poses = s.world_from_camera().to_vec();
    let size = s.image_size();
    let mut source = KittiSource::new(
        s,
        &KittiSourceOptions::default(),
        FrontEndOptions::default(),
    )
    .unwrap();
    assert_eq!(source.start(), source.sequence().planar_truth()[0]);
    assert!(source.start().to_vector().norm() < 1e-9);
    assert!(source.world().is_empty());
    assert!(source.wants_predictions() && !source.feature_ids_name_landmarks());
    assert_eq!(source.steps_hint(), Some(51));
    let k = source.camera().intrinsics;
    // A stand-in for the pipeline: every third frame, the tracks seen in three frames or
    // more are "mapped" at their point triangulated with the true poses, and from then
    // on predicted at its true re-projection with σ = 3 px.
    let mut mapped: Vec<(u64, Vector3<f64>)> = Vec::new();
    for frame in 0..20usize {
        let mut step = source.next_step(None).unwrap().unwrap();
        assert!((step.t - 0.1 * frame as f64).abs() < 1e-12);
        assert_eq!(step.dt, if frame == 0 { 0.0 } else { 0.1 });
        assert_eq!(step.truth, Some(source.sequence().planar_truth()[frame]));
        assert_eq!(step.control, source.controls()[frame].to_vector());
        if frame % 3 == 0 {
            let mut tracks: BTreeMap<u64, Vec<(Transform3, Vector2<f64>)>> = BTreeMap::new();
            for o in source.observations().iter().filter(|o| !o.matched) {
                tracks
                    .entry(o.feature)
                    .or_default()
                    .push((poses[o.frame], o.z));
            }
            for (id, views) in tracks.into_iter().filter(|(_, v)| v.len() >= 3) {
                if mapped.iter().all(|m| m.0 != id)
                    && let Ok(p) = triangulate(&views, &k, 80.0)
                {
                    mapped.push((id, p));
                }
            }
        }
        let inside = |z: &Vector2<f64>| {
            (0.0..f64::from(size.width)).contains(&z.x)
                && (0.0..f64::from(size.height)).contains(&z.y)
        };
        let predictions: Vec<(u64, Vector2<f64>)> = mapped
            .iter()
            .filter_map(|(id, p)| {
                reproject(&poses[frame], &k, p)
                    .filter(inside)
                    .map(|z| (*id, z))
            })
            .collect();
        let before = source.observations().len();
        source.measure(&mut step, &Given(predictions, 3.0)).unwrap();
        assert!(!step.measurements.is_empty(), "frame {frame}");
        assert!(step.measurement_truth.is_empty());
        // One measurement per observation, with its feature id, at pan = tilt = 0.
        let new = &source.observations()[before..];
        assert_eq!(new.len(), step.measurements.len());
        for (o, m) in new.iter().zip(&step.measurements) {
            assert_eq!(
                (o.frame, m.feature, m.z),
                (frame, Some(FeatureId(o.feature)), o.z)
            );
            assert_eq!(m.setting, PanTilt::default());
        }
        let record = source.frame_records().last().unwrap();
        assert_eq!(record.matches + record.tracked, new.len());
    }
    let r = source.front_end_report();
    assert_eq!(r.frames, 20);
    assert!(r.corners_min.unwrap() > 50, "{r:?}");
    assert!(r.track_length_max.unwrap() >= 6, "{r:?}");
    assert!(r.matches >= 50, "{r:?}");
    assert_eq!(r.matches, r.matches_evaluated + r.matches_not_triangulated);
    // The share depends on the front end's tuning (0.56 with its defaults when this was
    // written, 0.79 without its lost-landmark search); a wrong pose, calibration or pixel
    // convention would put it near 0.
    let share = r.matches_within_2px_fraction.unwrap();
    assert!(share > 0.3, "{r:?}");
    // The geometry on its own: the tracks seen in three frames or more fit the point
    // triangulated with the true poses to a pixel or so (median 0.6 px when written).
    let mut tracks: BTreeMap<u64, Vec<&KittiObservation>> = BTreeMap::new();
    for o in source.observations().iter().filter(|o| !o.matched) {
        tracks.entry(o.feature).or_default().push(o);
    }
    let mut worst: Vec<f64> = tracks
        .values()
        .filter(|obs| obs.len() >= 3)
        .filter_map(|obs| {
            let views: Vec<_> = obs.iter().map(|o| (poses[o.frame], o.z)).collect();
            let p = triangulate(&views, &k, 80.0).ok()?;
            let residual = |o: &&KittiObservation| {
                reproject(&poses[o.frame], &k, &p).map_or(f64::INFINITY, |z| (z - o.z).norm())
            };
            Some(obs.iter().map(residual).fold(0.0, f64::max))
        })
        .collect();
    assert!(worst.len() >= 50, "{} tracks", worst.len());
    worst.sort_by(f64::total_cmp);
    let median = worst[worst.len() / 2];
    assert!(
        median < 1.5,
        "median worst residual of a track: {median} px"
    );
    // Calling measure twice for one step is refused.
    let mut step = source.next_step(None).unwrap().unwrap();
    source.measure(&mut step, &Nothing).unwrap();
    assert!(matches!(
        source.measure(&mut step, &Nothing),
        Err(DatasetError::MeasureWithoutFrame)
    ));
}

// ---------------------------------------------------------------- without the data

/// A 3×4 [R | t] row of `poses.txt` for a rotation about the camera's y axis (a turn).
fn pose_row(yaw: f64, t: Vector3<f64>) -> String {
    let r = rot_y(yaw);
    (0..3)
        .flat_map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)], t[i]])
        .map(|v| format!("{v:e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

const CALIB: &str = "7.0e+02 0 3.0e+01 0 0 7.0e+02 2.0e+01 0 0 0 1 0\n\
                     7.0e+02 0 3.0e+01 -3.8e+02 0 7.0e+02 2.0e+01 0 0 0 1 0\n";

/// A sequence folder of `sizes.len()` frames moving 1 m forward each, with images of
/// these sizes (`None`: no image), under the temporary directory.
fn temp_sequence(name: &str, sizes: &[Option<(u32, u32)>]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vslam-kitti-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("image_l")).unwrap();
    std::fs::write(dir.join("calib.txt"), CALIB).unwrap();
    let poses: Vec<String> = (0..sizes.len())
        .map(|k| pose_row(0.0, Vector3::new(0.0, 0.0, k as f64)))
        .collect();
    std::fs::write(dir.join("poses.txt"), poses.join("\n")).unwrap();
    for (k, size) in sizes.iter().enumerate() {
        if let Some((w, h)) = *size {
            let img = GrayImage::from_fn(w, h, |x, y| Luma([((x * 7 + y * 13) % 251) as u8]));
            img.save(dir.join("image_l").join(format!("{k:06}.png")))
                .unwrap();
        }
    }
    dir
}

fn malformed(e: DatasetError) -> (usize, String) {
    match e {
        DatasetError::Malformed { line, reason, .. } => (line, reason),
        other => panic!("expected Malformed, got {other:?}"),
    }
}

#[test]
fn pose_parser_names_file_and_line_of_each_bad_row() {
    let good = pose_row(0.3, Vector3::new(1.0, 2.0, 3.0));
    let f = Path::new("poses.txt");
    let poses = parse_poses(format!("{good}\n{good}\n").as_bytes(), f).unwrap();
    assert_eq!(poses.len(), 2);
    assert!((poses[0].rotation() - rot_y(0.3)).abs().max() < 1e-12);
    assert_eq!(poses[0].translation(), Vector3::new(1.0, 2.0, 3.0));

    let short = good.rsplit_once(' ').unwrap().0.to_owned();
    let (line, reason) =
        malformed(parse_poses(format!("{good}\n{short}\n").as_bytes(), f).unwrap_err());
    assert_eq!(line, 2);
    assert!(
        reason.contains("expected 12 columns") && reason.contains("found 11"),
        "{reason}"
    );

    let word = good.replacen("1e0", "one", 1);
    let e = parse_poses(word.as_bytes(), f).unwrap_err();
    assert!(e.to_string().starts_with("poses.txt:1: "), "{e}");
    assert!(malformed(e).1.contains("'one' is not a number"));

    let nan = good.replacen("1e0", "NaN", 1);
    assert!(
        malformed(parse_poses(nan.as_bytes(), f).unwrap_err())
            .1
            .contains("not finite")
    );

    // A scaled matrix, and a reflection, are not rotations.
    let scaled = pose_row(0.0, Vector3::zeros()).replacen("1e0", "1.001e0", 1);
    let (line, reason) =
        malformed(parse_poses(format!("{good}\n{scaled}").as_bytes(), f).unwrap_err());
    assert_eq!(line, 2);
    assert!(reason.contains("not a rotation"), "{reason}");
    let reflection = "-1 0 0 0 0 1 0 0 0 0 1 0";
    let reason = malformed(parse_poses(reflection.as_bytes(), f).unwrap_err()).1;
    assert!(reason.contains("det R = -1"), "{reason}");
    // Rounded to 7 digits, as the files are, a rotation passes and is made exact.
    let rounded = "9.999995e-01 7.196824e-04 -6.870876e-04 -1.4e-02 -7.197717e-04 \
                   9.999997e-01 -1.295633e-04 -2.8e-02 6.869946e-04 1.300585e-04 \
                   9.999998e-01 1.198998e+00";
    let r = parse_poses(rounded.as_bytes(), f).unwrap()[0].rotation();
    assert!(
        (r.transpose() * r - nalgebra::Matrix3::identity())
            .abs()
            .max()
            < 1e-14
    );

    assert!(matches!(
        parse_poses(&b"\n\n"[..], f),
        Err(DatasetError::Empty { .. })
    ));
}

#[test]
fn calibration_parser_reads_p0_and_refuses_bad_matrices() {
    let f = Path::new("calib.txt");
    let c = parse_calibration(CALIB.as_bytes(), f).unwrap();
    assert_eq!(
        c.intrinsics(),
        Intrinsics {
            alpha_u: 700.0,
            alpha_v: 700.0,
            u0: 30.0,
            v0: 20.0
        }
    );
    assert_eq!(c.p1.unwrap()[(0, 3)], -380.0);
    let one = CALIB.lines().next().unwrap();
    assert!(parse_calibration(one.as_bytes(), f).unwrap().p1.is_none());
    let (line, reason) = malformed(parse_calibration("1 2 3\n".as_bytes(), f).unwrap_err());
    assert_eq!(line, 1);
    assert!(reason.contains("expected 12 columns"), "{reason}");
    let third = format!("{CALIB}{one}\n");
    assert_eq!(
        malformed(parse_calibration(third.as_bytes(), f).unwrap_err()).0,
        3
    );
    let skewed = one.replacen(" 0 ", " 5 ", 1);
    let reason = malformed(parse_calibration(skewed.as_bytes(), f).unwrap_err()).1;
    assert!(reason.contains("not a rectified projection"), "{reason}");
    let labelled = format!("P0: {one}");
    assert!(
        malformed(parse_calibration(labelled.as_bytes(), f).unwrap_err())
            .1
            .contains("13")
    );
}

#[test]
fn a_missing_image_is_named_and_a_wrong_size_is_refused_when_read() {
    let dir = temp_sequence("missing", &[Some((40, 30)), Some((40, 30)), None]);
    match KittiSequence::load(&dir).unwrap_err() {
        DatasetError::MissingFile { path } => assert!(path.ends_with("image_l/000002.png")),
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_file(dir.join("poses.txt"));
    match KittiSequence::load(&dir).unwrap_err() {
        DatasetError::MissingFile { path } => assert!(path.ends_with("poses.txt")),
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);

    let dir = temp_sequence("size", &[Some((40, 30)), Some((40, 30)), Some((41, 30))]);
    let s = KittiSequence::load(&dir).unwrap();
    assert_eq!((s.image_size().width, s.image_size().height), (40, 30));
    assert_eq!(s.planar_truth()[2], Pose2::new(2.0, 0.0, 0.0));
    let mut source = KittiSource::new(
        s,
        &KittiSourceOptions::default(),
        FrontEndOptions::default(),
    )
    .unwrap();
    for _ in 0..2 {
        let mut step = source.next_step(None).unwrap().unwrap();
        source.measure(&mut step, &Nothing).unwrap();
    }
    let e = source.next_step(None).unwrap_err();
    assert!(
        e.to_string().contains("000002.png") && e.to_string().contains("41×30"),
        "{e}"
    );
    assert!(matches!(
        e,
        DatasetError::WrongImageSize {
            found: (41, 30),
            ..
        }
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn controls_noise_and_camera_options_are_checked() {
    // A quarter circle of radius 10 m in 20 steps, the heading along the tangent.
    let truth: Vec<Pose2> = (0..=20)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::FRAC_PI_2 / 20.0;
            Pose2::new(10.0 * a.sin(), 10.0 * (1.0 - a.cos()), a)
        })
        .collect();
    let heading = truth_controls(&truth, 0.1, KittiControlForm::Heading);
    assert_eq!(heading[0], vslam_sensors::Odometry::default());
    let arc_step = std::f64::consts::FRAC_PI_2 / 20.0;
    for u in &heading[1..] {
        assert!((u.omega - arc_step / 0.1).abs() < 1e-12);
        assert!((u.v - 20.0 * (arc_step / 2.0).sin() * 10.0).abs() < 1e-9);
    }
    let unchanged = add_odometry_noise(&heading, &KittiOdometryNoise::NONE, 3).unwrap();
    assert_eq!(unchanged, heading);
    for bad in [
        KittiOdometryNoise {
            sigma_v: -0.1,
            ..KittiOdometryNoise::default()
        },
        KittiOdometryNoise {
            sigma_scale: f64::NAN,
            ..KittiOdometryNoise::default()
        },
    ] {
        assert!(matches!(
            add_odometry_noise(&heading, &bad, 3),
            Err(DatasetError::InvalidOption { .. })
        ));
    }
    let camera = KittiCameraOptions {
        max_range: 0.5,
        ..KittiCameraOptions::default()
    };
    let e = kitti_camera(Intrinsics::default(), Default::default(), &camera).unwrap_err();
    assert!(e.to_string().contains("camera.max_range"), "{e}");
}

/// `n` cameras 1.5 m apart along a gentle left curve, looking ahead (+x) at 1.6 m height.
fn cameras(n: usize) -> Vec<Transform3> {
    let w = world_from_kitti_rotation();
    (0..n)
        .map(|i| {
            let i = i as f64;
            let (x, y, yaw) = (1.5 * i, 0.1 * i * i, 0.04 * i);
            Transform3::from_parts(rot_z(yaw) * w, Vector3::new(x, y, 1.6))
        })
        .collect()
}

/// The pixel of `point` by the pinhole formula, whatever the sign of its depth.
fn pixel_any(c: &Transform3, point: &Vector3<f64>) -> Vector2<f64> {
    let p = c.inverse().transform_point(point);
    Vector2::new(K.alpha_u * p.x / p.z + K.u0, K.alpha_v * p.y / p.z + K.v0)
}

const K: Intrinsics = Intrinsics {
    alpha_u: 707.0,
    alpha_v: 707.0,
    u0: 601.9,
    v0: 183.1,
};

#[test]
fn triangulation_recovers_a_point_from_three_exact_views_and_refuses_bad_geometry() {
    let point = Vector3::new(20.0, 2.0, 1.5);
    let cams = cameras(3);
    let views: Vec<(Transform3, Vector2<f64>)> = cams
        .iter()
        .map(|c| (*c, reproject(c, &K, &point).unwrap()))
        .collect();
    let found = triangulate(&views, &K, 80.0).unwrap();
    assert!((found - point).norm() < 1e-9, "{}", (found - point).norm());
    assert_eq!(
        triangulate(&views[..1], &K, 80.0),
        Err(TriangulationRefusal::TooFewViews)
    );
    let still = [views[0], views[0]];
    assert_eq!(
        triangulate(&still, &K, 80.0),
        Err(TriangulationRefusal::TinyBaseline)
    );
    assert_eq!(
        triangulate(&views, &K, 10.0),
        Err(TriangulationRefusal::TooFar)
    );
    // Rays that meet behind the cameras.
    let behind = Vector3::new(-20.0, -2.0, 1.5);
    let views: Vec<(Transform3, Vector2<f64>)> =
        cams.iter().map(|c| (*c, pixel_any(c, &behind))).collect();
    assert_eq!(
        triangulate(&views, &K, 80.0),
        Err(TriangulationRefusal::BehindCamera)
    );
}

#[test]
fn the_two_pixel_share_is_one_for_exact_matches_and_drops_for_a_moved_one() {
    let cams = cameras(6);
    let points = [
        Vector3::new(20.0, 2.0, 1.5),
        Vector3::new(15.0, -3.0, 2.5),
        Vector3::new(30.0, 6.0, 0.5),
    ];
    // Each point tracked in frames 0 to 4, matched in frame 5; point 2 also matched in
    // frame 4, and a fourth feature seen once (not triangulable).
    let mut observations = Vec::new();
    for (id, p) in points.iter().enumerate() {
        for (frame, c) in cams.iter().enumerate() {
            observations.push(KittiObservation {
                frame,
                feature: id as u64,
                z: reproject(c, &K, p).unwrap(),
                matched: frame == 5 || (id == 2 && frame == 4),
            });
        }
    }
    observations.push(KittiObservation {
        frame: 5,
        feature: 9,
        z: Vector2::new(100.0, 100.0),
        matched: true,
    });
    let frames: Vec<KittiFrameRecord> = (0..6)
        .map(|frame| KittiFrameRecord {
            frame,
            corners: 100 + frame,
            matches: observations
                .iter()
                .filter(|o| o.frame == frame && o.matched)
                .count(),
            tracked: observations
                .iter()
                .filter(|o| o.frame == frame && !o.matched)
                .count(),
        })
        .collect();
    let r = front_end_report(&frames, &observations, &cams, &K, 80.0);
    assert_eq!(r.frames, 6);
    assert_eq!((r.corners_min, r.corners_max), (Some(100), Some(105)));
    assert_eq!(r.corners_mean, Some(102.5));
    assert_eq!(r.matches_mean, Some(5.0 / 6.0));
    assert_eq!((r.features, r.track_length_max), (4, Some(6)));
    assert_eq!(r.track_length_mean, Some(19.0 / 4.0));
    assert_eq!(
        (r.matches, r.matches_evaluated, r.matches_not_triangulated),
        (5, 4, 1)
    );
    assert_eq!(r.matches_within_2px_fraction, Some(1.0));

    // Point 0's match moved down by 3 px (across its epipolar line, so that no depth
    // explains it): the least-squares point takes up a sixth of it, the rest stays in the
    // match; one of the four matches is off.
    let mut moved = observations.clone();
    assert!(moved[5].matched && moved[5].feature == 0);
    moved[5].z += Vector2::new(0.0, 3.0);
    let r = front_end_report(&frames, &moved, &cams, &K, 80.0);
    assert_eq!(r.matches_evaluated, 4);
    assert_eq!(r.matches_within_2px_fraction, Some(0.75));

    let empty = front_end_report(&[], &[], &cams, &K, 80.0);
    assert_eq!(empty.corners_mean, None);
    assert_eq!(empty.matches_within_2px_fraction, None);
    assert_eq!(empty.track_length_max, None);
}
