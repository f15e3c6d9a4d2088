//! Images in, end to end: the rendered default scenario through the image front end (its
//! accuracy and matches judged by geometry; the CLI's outputs and pictures on the scenario
//! shortened to 40 s), and a user's image
//! folder: a run on rendered frames, and each kind of bad input refused with one error
//! line naming the file.

use std::path::{Path, PathBuf};
use std::process::Command;

use rand::SeedableRng;
use vslam::sim::{RenderOptions, Renderer, Scenario, Simulator};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vslam"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vslam-images-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default scenario shortened to 40 s, its faults moved inside, from images.
fn short_images_scenario() -> Scenario {
    let text = Scenario::default_toml()
        .replace("duration = 120.0", "duration = 40.0")
        .replace("at = 30.0", "at = 15.0")
        .replace("at = 75.0", "at = 28.0");
    let mut s = Scenario::from_toml_str(&text).unwrap();
    s.images = Some(vslam::sim::scenario::ImagesConfig {
        overlay_every: 100,
        ..Default::default()
    });
    s
}

#[test]
fn the_rendered_default_scenario_runs_from_images_and_beats_its_odometry() {
    let mut s = Scenario::default_scenario();
    s.images = Some(vslam::sim::scenario::ImagesConfig {
        overlay_every: 100,
        ..Default::default()
    });
    let run = vslam::simulation::run_images(&s, |_| {}).unwrap();
    let m = &run.result.summary;
    // The measurements are the front end's: no simulated id reaches the pipeline.
    assert!(
        run.stats.corners > 0 && run.stats.matched > 0,
        "{:?}",
        run.stats
    );
    assert!(m.matches_accepted > 3000, "{}", m.matches_accepted);
    assert!(m.landmarks_mapped >= 40, "{}", m.landmarks_mapped);
    // Judged by geometry: what lies under each matched corner is its landmark's mark.
    assert!(
        (m.matches_wrong as f64) <= 0.02 * m.matches_accepted as f64,
        "{} wrong of {}",
        m.matches_wrong,
        m.matches_accepted
    );
    assert!(m.landmarks_duplicate as f64 <= 0.05 * m.landmarks_mapped as f64);
    // Anchored to the exactly known start: the tracks of the start's pan sweep live on
    // to their second view (63 % within 0.1 m when a returning track ended at its first
    // miss).
    assert!(
        m.landmarks_within_10cm as f64 >= 0.9 * m.landmarks_mapped as f64,
        "{} of {} within 0.1 m",
        m.landmarks_within_10cm,
        m.landmarks_mapped
    );
    assert!(
        m.ate_estimate_m <= 0.25 * m.ate_odometry_m,
        "ATE {} vs odometry {}",
        m.ate_estimate_m,
        m.ate_odometry_m
    );
    // A picture every 100 frames: frames 0, 100, …, 1200.
    let frames: Vec<u64> = run.overlays.iter().map(|o| o.index).collect();
    assert_eq!(frames, (0..=12).map(|k| 100 * k).collect::<Vec<u64>>());
}

/// Seed 2 of the rendered default scenario meets the landmark target (≥ 90 % within
/// 0.1 m of the true point under their corner; seeds 0–9 do: README), and every mapped
/// landmark is accounted for: judged as a world landmark, judged at the point under its
/// corner (a corner of the scenery), or said to be neither.
#[test]
fn seed_2_maps_its_landmarks_within_10_cm() {
    let mut s = Scenario::default_scenario();
    s.seed = 2;
    s.images = Some(vslam::sim::scenario::ImagesConfig {
        overlay_every: 0,
        ..Default::default()
    });
    let run = vslam::simulation::run_images(&s, |_| {}).unwrap();
    let m = &run.result.summary;
    let mapped = m.landmarks_mapped;
    assert_eq!(
        run.result.landmarks.len()
            + m.landmarks_at_point
            + m.landmarks_unidentified
            + m.landmarks_without_position,
        mapped
    );
    assert!(
        m.landmarks_at_point > 0,
        "no corner of the scenery was mapped"
    );
    assert!(
        m.landmarks_within_10cm as f64 >= 0.9 * mapped as f64,
        "{} of {mapped} within 0.1 m",
        m.landmarks_within_10cm
    );
    assert_eq!(m.matches_wrong, 0);
}

#[test]
fn sim_images_writes_every_output_and_the_pictures() {
    let dir = temp_dir("sim");
    let scenario = dir.join("s.toml");
    let mut s = short_images_scenario();
    s.images = None;
    std::fs::write(&scenario, s.to_toml_string().unwrap()).unwrap();
    let out = dir.join("out");
    let o = bin()
        .args(["sim", "--images", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "matches_accepted",
        "matches_wrong",
        "landmarks_duplicate",
        "landmarks_within_10cm",
    ] {
        assert!(summary[key].is_u64(), "{key}: {}", summary[key]);
    }
    assert!(summary["front_end"]["corners"].as_u64().unwrap() > 0);
    for f in ["steps.csv", "map.csv", "map.svg", "frames/frame_000000.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let png = image::open(out.join("frames/frame_000100.png")).unwrap();
    assert_eq!((png.width(), png.height()), (640, 480));
}

/// A folder of `n` frames rendered from the default scenario's first steps (camera 640 ×
/// 480), with its odometry and truth.
fn folder(dir: &Path, n: usize) -> PathBuf {
    let s = Scenario::default_scenario();
    let mut sim = Simulator::ptz(&s).unwrap();
    let renderer = Renderer::from_scenario(&s, RenderOptions::default()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let cam = s.camera.to_camera();
    let m = cam.mount;
    std::fs::write(
        dir.join("camera.toml"),
        format!(
            "alpha_u = {}\nalpha_v = {}\nu0 = {}\nv0 = {}\nwidth = 640\nheight = 480\nsigma_px = 1.0\n\
             [mount]\nx_pr = {}\nz_pr = {}\nx_tp = {}\nz_tp = {}\nx_ct = {}\ny_ct = {}\nz_ct = {}\n",
            cam.intrinsics.alpha_u, cam.intrinsics.alpha_v, cam.intrinsics.u0, cam.intrinsics.v0,
            m.x_pr, m.z_pr, m.x_tp, m.z_tp, m.x_ct, m.y_ct, m.z_ct
        ),
    )
    .unwrap();
    let (mut frames, mut odometry, mut truth) = (String::new(), String::new(), String::new());
    for k in 0..n {
        let st = sim.next_step().unwrap();
        let name = format!("{k:04}.png");
        renderer
            .render(&st.true_pose, st.setting, &mut rng)
            .image
            .save(dir.join(&name))
            .unwrap();
        frames += &format!(
            "{} {name} {} {}\n",
            st.t,
            st.setting.pan.to_degrees(),
            st.setting.tilt.to_degrees()
        );
        // The odometry of step k covers (t_{k-1}, t_k]: it starts at t_{k-1}.
        if k > 0 {
            odometry += &format!("{} {} {}\n", st.t - st.dt, st.odometry.v, st.odometry.omega);
        }
        let p = st.true_pose;
        truth += &format!(
            "{} {} {} 0 0 0 {} {}\n",
            st.t,
            p.x,
            p.y,
            (p.theta / 2.0).sin(),
            (p.theta / 2.0).cos()
        );
    }
    std::fs::write(dir.join("frames.txt"), frames).unwrap();
    std::fs::write(dir.join("odometry.txt"), odometry).unwrap();
    std::fs::write(dir.join("truth.tum"), truth).unwrap();
    dir.to_path_buf()
}

fn run_folder(dir: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .arg("images")
        .arg(dir)
        .args(extra)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap()
}

#[test]
fn an_image_folder_runs_and_writes_the_outputs() {
    let dir = folder(&temp_dir("folder"), 40);
    let o = run_folder(&dir, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["steps"], 40);
    assert_eq!(summary["frames_skipped"], 0);
    assert!(summary["corners"].as_u64().unwrap() > 100);
}

/// Runs the folder after `spoil` and returns stderr, asserting failure and one line
/// naming `names`.
fn refused(name: &str, spoil: impl FnOnce(&Path), names: &str) -> String {
    let dir = folder(&temp_dir(name), 4);
    spoil(&dir);
    let o = run_folder(&dir, &[]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{name}: accepted");
    assert!(err.contains(names), "{name}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
    assert!(
        !dir.join("out/summary.json").exists(),
        "{name}: wrote a summary"
    );
    err
}

#[test]
fn bad_images_and_files_are_one_error_line_naming_the_file() {
    refused(
        "missing",
        |d| std::fs::remove_file(d.join("0002.png")).unwrap(),
        "0002.png",
    );
    refused(
        "truncated",
        |d| {
            let bytes = std::fs::read(d.join("0001.png")).unwrap();
            std::fs::write(d.join("0001.png"), &bytes[..bytes.len() / 2]).unwrap();
        },
        "0001.png",
    );
    refused(
        "wrong-size",
        |d| {
            image::GrayImage::new(320, 240)
                .save(d.join("0003.png"))
                .unwrap()
        },
        "0003.png",
    );
    refused(
        "colour",
        |d| {
            image::RgbImage::new(640, 480)
                .save(d.join("0001.png"))
                .unwrap()
        },
        "0001.png",
    );
    refused(
        "sixteen-bit",
        |d| {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(640, 480)
                .save(d.join("0001.png"))
                .unwrap()
        },
        "0001.png",
    );
    let err = refused(
        "backwards",
        |d| {
            let text = std::fs::read_to_string(d.join("frames.txt")).unwrap();
            let mut lines: Vec<&str> = text.lines().collect();
            lines.swap(1, 2);
            std::fs::write(d.join("frames.txt"), lines.join("\n")).unwrap();
        },
        "frames.txt",
    );
    assert!(err.contains(":3"), "{err}");
}

#[test]
fn a_bad_frame_can_be_skipped_and_is_counted() {
    let dir = folder(&temp_dir("skip"), 10);
    std::fs::write(dir.join("0004.png"), b"not a png").unwrap();
    let o = run_folder(&dir, &["--skip-bad-frames"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["frames_skipped"], 1);
    assert_eq!(summary["skipped"][0][0], 4);
    assert!(
        summary["skipped"][0][1]
            .as_str()
            .unwrap()
            .contains("0004.png")
    );
}
