//! The image front end's speed (`cargo xtask bench-vision`, or `cargo bench -p vslam
//! --bench vision`), release, one thread: rendering one 640 × 480 frame; Harris corners
//! and their patches on it and on a real KITTI image; active search of 100 predictions;
//! a whole images-in step (front end, prediction and the pipeline's step) of the
//! rendered default scenario once its map is built; and, when Python's OpenCV is
//! installed, `cv2.cornerHarris(blockSize 3, ksize 3)` on the same images in the same run.
//! Writes `target/bench/vision.json` (or `VISION_BENCH_JSON`) with the machine's load.

#![allow(clippy::print_stdout, missing_docs)]

use std::path::Path;
use std::time::Instant;

use nalgebra::{Matrix2, Matrix3, Vector2};
use rand::{RngExt, SeedableRng};
use vslam::map::{Slam, StepSource};
use vslam::sim::{ImageSource, RenderOptions, Renderer, Scenario, Simulator};
use vslam::vision::{
    Corner, HarrisOptions, MatchOptions, Prediction, describe, detect_corners, match_predictions,
};

/// Median seconds of `runs` calls of `f`.
fn median(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let c = Instant::now();
            f();
            c.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn opencv_harris(png: &Path) -> Option<f64> {
    let script = format!(
        "import cv2, time, numpy as np\nimg = cv2.imread('{}', cv2.IMREAD_GRAYSCALE).astype(np.float32)\n\
         cv2.setNumThreads(1)\nt = []\nfor _ in range(50):\n    a = time.perf_counter(); cv2.cornerHarris(img, 3, 3, 0.04); t.append(time.perf_counter() - a)\n\
         t.sort(); print(t[len(t)//2])\n",
        png.display()
    );
    let out = std::process::Command::new("python3")
        .args(["-c", &script])
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout).trim().parse().ok()
}

fn main() {
    let s = Scenario::default_scenario();
    let mut records = Vec::new();
    let mut push = |what: &str, seconds: f64, extra: serde_json::Value| {
        println!("{what:<48} {:>9.3} ms", seconds * 1e3);
        records.push(serde_json::json!({"method": what, "median_s": seconds, "detail": extra}));
    };

    // Rendering.
    let mut sim = Simulator::ptz(&s).unwrap();
    let renderer = Renderer::from_scenario(&s, RenderOptions::default()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let step = sim.next_step().unwrap();
    let mut frame = renderer.new_frame();
    let render = median(50, || {
        renderer.render_into(&mut frame, &step.true_pose, step.setting, &mut rng)
    });
    push("render 640x480", render, serde_json::json!({}));

    // Harris + patches on the rendered frame and on a real image.
    let opts = HarrisOptions::default();
    let rendered = frame.image.clone();
    let rendered_png = std::env::temp_dir().join("vslam-bench-rendered.png");
    rendered.save(&rendered_png).unwrap();
    let mut n = 0;
    let harris = median(50, || {
        let c = detect_corners(&rendered, &opts).unwrap();
        n = describe(&rendered, &c, 5).len();
    });
    push(
        "harris + patches, rendered 640x480",
        harris,
        serde_json::json!({"corners": n}),
    );
    let kitti = vslam_testdata::shared_data(
        "kitti-excerpt/sequence_1/image_l/000000.png",
        "the KITTI image of the Harris benchmark",
    );
    let real = kitti.as_ref().filter(|p| p.is_file()).map(|p| {
        let img = vslam::vision::load_gray(p).unwrap();
        let crop = image::imageops::crop_imm(&img, 0, 0, 640, 370).to_image();
        let png = std::env::temp_dir().join("vslam-bench-kitti.png");
        crop.save(&png).unwrap();
        (crop, png)
    });
    if let Some((img, _)) = &real {
        let mut n = 0;
        let t = median(50, || {
            let c = detect_corners(img, &opts).unwrap();
            n = describe(img, &c, 5).len();
        });
        push(
            "harris + patches, KITTI 640x370",
            t,
            serde_json::json!({"corners": n}),
        );
    }
    match opencv_harris(&rendered_png) {
        Some(t) => push(
            "opencv cornerHarris, rendered 640x480",
            t,
            serde_json::json!({}),
        ),
        None => println!("opencv cornerHarris: python3 with cv2 not available, not measured"),
    }
    if let Some((_, png)) = &real
        && let Some(t) = opencv_harris(png)
    {
        push(
            "opencv cornerHarris, KITTI 640x370",
            t,
            serde_json::json!({}),
        );
    }

    // Active search: 100 predictions among 500 corners.
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let corners: Vec<Corner> = (0..500)
        .map(|_| Corner {
            x: r.random_range(10.0..630.0),
            y: r.random_range(10.0..470.0),
            response: 1.0,
        })
        .collect();
    let texture = rendered.clone();
    let patches = describe(&texture, &corners, 5);
    let predictions: Vec<Prediction> = (0..100)
        .map(|k| Prediction {
            id: k,
            z: Vector2::new(corners[k as usize].x + 1.0, corners[k as usize].y - 1.0),
            s: Matrix2::new(9.0, 2.0, 2.0, 6.0),
        })
        .collect();
    let flat =
        vslam::vision::Patch::from_intensities(5, (0..121).map(|i| (i % 7) as f32).collect())
            .unwrap();
    let templates: Vec<&vslam::vision::Patch> = (0..100)
        .map(|k| patches[k].as_ref().unwrap_or(&flat))
        .collect();
    let m = median(200, || {
        match_predictions(
            &predictions,
            &templates,
            &corners,
            &patches,
            &MatchOptions::default(),
        )
        .unwrap();
    });
    push(
        "match 100 predictions / 500 corners",
        m,
        serde_json::json!({}),
    );

    // A whole images-in step once the map is built.
    let mut scenario = s.clone();
    scenario.images = Some(Default::default());
    scenario.images.as_mut().unwrap().overlay_every = 0;
    let mut source = ImageSource::new(&scenario, vslam::simulation::sim_front_end()).unwrap();
    let sim = source.simulator();
    let mut slam: vslam::PtzSlam = Slam::new(
        *sim.motion_model(),
        *sim.camera(),
        scenario.slam.clone(),
        source.start(),
        Matrix3::zeros(),
    )
    .unwrap();
    let (mut times, mut mapped) = (Vec::new(), Vec::new());
    while let Some(mut st) = source.next_step(None).unwrap() {
        let c = Instant::now();
        let (control, dt) = (st.control, st.dt);
        source
            .measure(&mut st, &slam.predictor(&control, dt))
            .unwrap();
        slam.step(&st.control, st.dt, &st.measurements).unwrap();
        let ended = source.ended_features();
        slam.forget_features(&ended);
        if slam.num_landmarks() >= 50 {
            times.push(c.elapsed().as_secs_f64());
            mapped.push(slam.num_landmarks());
        }
    }
    times.sort_by(f64::total_cmp);
    if !times.is_empty() {
        let med = times[times.len() / 2];
        push(
            "images-in step (front end + pipeline), >= 50 landmarks",
            med,
            serde_json::json!({"steps": times.len(), "landmarks_max": mapped.iter().max()}),
        );
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.trim());
    let out =
        std::env::var("VISION_BENCH_JSON").unwrap_or_else(|_| "target/bench/vision.json".into());
    if let Some(dir) = Path::new(&out).parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    std::fs::write(
        &out,
        serde_json::to_string_pretty(&serde_json::json!({"load": load.trim(), "cases": records}))
            .unwrap(),
    )
    .unwrap();
    println!("wrote {out}");
}
