//! Output files and figures of a short seeded run (odometry standing in for an estimate):
//! every file is written, the CSV and TUM files parse, the SVGs are valid XML with the
//! expected series, and a snapshot pins the rounded summary and the first steps.

use std::path::PathBuf;

use nalgebra::{Matrix3, Vector3};
use vslam_sim::output::{MAP_CSV_HEADER, STEPS_CSV_HEADER};
use vslam_sim::{
    DeadReckoning, EstimatedLandmark, Scenario, Simulator, StepRecord, TimeSpan, monte_carlo_nees,
    write_run_outputs,
};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vslam-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn short_scenario(seed: u64) -> Scenario {
    let mut s = Scenario::default_scenario();
    s.seed = seed;
    s.duration = Some(40.0);
    s
}

/// Records of a run whose "estimate" is the truth perturbed by a fixed offset, with a
/// covariance that makes the NEES known.
fn records(s: &Scenario) -> (Simulator, Vec<StepRecord>, Vec<TimeSpan>) {
    let mut sim = Simulator::new(s).unwrap();
    let mut dr = DeadReckoning::new(sim.start_pose());
    let mut records = Vec::new();
    let mut events: Vec<TimeSpan> = Vec::new();
    while let Some(step) = sim.next_step() {
        let odometry = dr.update(&step.odometry, step.dt).unwrap();
        if let Some(kind) = step.fault {
            let start = step.t - step.dt;
            match events.last_mut() {
                Some(e) if (e.end - start).abs() < 1e-6 => e.end = step.t,
                _ => events.push(TimeSpan {
                    start,
                    end: step.t,
                    label: kind.as_str().into(),
                }),
            }
        }
        let mut estimate = step.true_pose;
        estimate.x += 0.05;
        records.push(StepRecord {
            t: step.t,
            truth: step.true_pose,
            odometry,
            estimate,
            estimate_cov: Matrix3::from_diagonal(&Vector3::new(0.0025, 0.01, 0.001)),
            nis: (!step.observations.is_empty()).then_some(2.0 * step.observations.len() as f64),
            nis_dof: 2 * step.observations.len(),
            landmarks_mapped: step.index as usize / 10,
            step_seconds: 0.0,
        });
    }
    (sim, records, events)
}

fn estimated_landmarks(sim: &Simulator) -> Vec<EstimatedLandmark> {
    sim.world()
        .landmarks
        .iter()
        .step_by(3)
        .map(|l| EstimatedLandmark {
            feature_id: l.id,
            mean: l.position + Vector3::new(0.1, -0.05, 0.02),
            cov: Matrix3::new(0.01, 0.004, 0.0, 0.004, 0.02, 0.0, 0.0, 0.0, 0.03),
        })
        .collect()
}

fn svg_texts(text: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(text).expect("valid XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .map(|t| t.trim().to_string())
        .collect()
}

fn count_tag(text: &str, tag: &str) -> usize {
    roxmltree::Document::parse(text)
        .unwrap()
        .descendants()
        .filter(|n| n.has_tag_name(tag))
        .count()
}

#[test]
fn run_outputs_are_written_and_parse() {
    let s = short_scenario(3);
    let (sim, records, events) = records(&s);
    assert_eq!(events.len(), 1, "the slip at 30 s: {events:?}");
    let landmarks = estimated_landmarks(&sim);
    let dir = temp_dir("outputs");
    let out = write_run_outputs(&dir, &records, &landmarks, sim.world(), &events).unwrap();
    let names: Vec<String> = out
        .files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "summary.json",
        "steps.csv",
        "map.csv",
        "truth.tum",
        "odometry.tum",
        "estimate.tum",
        "map.svg",
        "paths.svg",
        "error_odometry.svg",
        "error_estimate.svg",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not written");
        assert!(dir.join(want).is_file());
    }

    // summary.json
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 401);
    assert_eq!(summary["landmarks_true"], 72);
    assert_eq!(summary["landmarks_mapped"], 24);
    assert!((summary["ate_estimate_m"].as_f64().unwrap() - 0.05).abs() < 1e-9);
    // NEES = 0.05² / 0.0025 = 1 at every step.
    assert!((summary["mean_nees"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!((summary["mean_nis_per_dof"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    let e = Vector3::new(0.1f64, -0.05, 0.02).norm();
    assert!((summary["landmark_rmse_m"].as_f64().unwrap() - e).abs() < 1e-9);

    // steps.csv: header, one row per record, same number of fields, numbers parse.
    let csv = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(STEPS_CSV_HEADER));
    let n_fields = STEPS_CSV_HEADER.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), records.len());
    for row in &rows {
        let fields: Vec<&str> = row.split(',').collect();
        assert_eq!(fields.len(), n_fields, "{row}");
        for f in fields.iter().filter(|f| !f.is_empty()) {
            f.parse::<f64>().unwrap();
        }
    }
    let last: Vec<f64> = rows
        .last()
        .unwrap()
        .split(',')
        .map(|f| f.parse().unwrap_or(f64::NAN))
        .collect();
    assert!((last[0] - 40.0).abs() < 1e-9);
    assert!((last[10] - 0.05).abs() < 1e-12, "σx");

    // map.csv
    let map = std::fs::read_to_string(dir.join("map.csv")).unwrap();
    assert_eq!(map.lines().next(), Some(MAP_CSV_HEADER));
    assert_eq!(map.lines().count(), landmarks.len() + 1);
    for row in map.lines().skip(1) {
        let fields: Vec<f64> = row.split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(fields.len(), 11);
        assert!((fields[10] - e).abs() < 1e-9);
    }

    // TUM: 8 numbers per line, unit quaternion about z, timestamps increasing.
    for name in ["truth.tum", "odometry.tum", "estimate.tum"] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let mut prev = f64::NEG_INFINITY;
        let mut n = 0;
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let v: Vec<f64> = line.split(' ').map(|f| f.parse().unwrap()).collect();
            assert_eq!(v.len(), 8, "{name}: {line}");
            assert!(v[0] > prev);
            prev = v[0];
            assert_eq!((v[3], v[4], v[5]), (0.0, 0.0, 0.0));
            assert!((v[6] * v[6] + v[7] * v[7] - 1.0).abs() < 1e-12);
            n += 1;
        }
        assert_eq!(n, records.len());
    }

    // Figures: valid SVG with the expected series.
    let map_svg = std::fs::read_to_string(dir.join("map.svg")).unwrap();
    let texts = svg_texts(&map_svg);
    for label in [
        "truth path",
        "odometry path",
        "estimate path",
        "landmarks (true)",
        "landmarks (estimated, 3σ)",
        "x [m]",
    ] {
        assert!(
            texts.iter().any(|t| t == label),
            "map.svg lacks {label}: {texts:?}"
        );
    }
    // One ellipse (a polyline) per estimated landmark, plus paths, room and legend lines.
    assert!(count_tag(&map_svg, "polyline") >= landmarks.len() + 4);
    assert!(count_tag(&map_svg, "circle") >= landmarks.len());

    let paths = std::fs::read_to_string(dir.join("paths.svg")).unwrap();
    let texts = svg_texts(&paths);
    assert!(texts.iter().any(|t| t == "estimate path"));
    assert!(!texts.iter().any(|t| t.starts_with("landmarks")));

    let err_odo = svg_texts(&std::fs::read_to_string(dir.join("error_odometry.svg")).unwrap());
    assert!(err_odo.iter().any(|t| t == "odometry squared error"));
    assert!(err_odo.iter().any(|t| t == "slip"), "the slip is marked");
    let err_est = svg_texts(&std::fs::read_to_string(dir.join("error_estimate.svg")).unwrap());
    assert!(err_est.iter().any(|t| t == "estimate squared error"));
    assert!(err_est.iter().any(|t| t == "σx² + σy² (predicted)"));

    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn monte_carlo_nees_figure() {
    let runs: Vec<Vec<Option<f64>>> = (0..20)
        .map(|k| {
            (0..50)
                .map(|i| (i > 0).then(|| 3.0 + ((i * 7 + k * 13) % 11) as f64 / 10.0 - 0.5))
                .collect()
        })
        .collect();
    let mc = monte_carlo_nees(&runs, 3, 0.95).unwrap();
    assert_eq!(mc.steps_counted, 49);
    assert_eq!(mc.fraction_inside, Some(1.0));
    let times: Vec<f64> = (0..50).map(|i| i as f64 * 0.1).collect();
    let dir = temp_dir("nees");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("nees.svg");
    vslam_sim::figures::nees_svg(&path, &times, &mc).unwrap();
    let texts = svg_texts(&std::fs::read_to_string(&path).unwrap());
    assert!(texts.iter().any(|t| t == "mean NEES"));
    assert!(texts.iter().any(|t| t.starts_with("band lower")));
    assert!(texts.iter().any(|t| t.starts_with("band upper")));
    assert!(
        texts.iter().any(|t| t.contains("100.0 % of steps inside")),
        "{texts:?}"
    );
    assert!(vslam_sim::figures::nees_svg(&path, &times[1..], &mc).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn write_errors_name_the_path() {
    let s = short_scenario(0);
    let (sim, records, _) = records(&s);
    // A directory path that is a file.
    let file = temp_dir("blocker");
    std::fs::write(&file, "x").unwrap();
    let err = write_run_outputs(&file, &records, &[], sim.world(), &[]).unwrap_err();
    assert!(err.to_string().contains("vslam-sim-blocker"), "{err}");
    std::fs::remove_file(&file).unwrap();
}

fn round(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

#[test]
fn seeded_short_run_snapshot() {
    let mut s = short_scenario(7);
    s.duration = Some(12.0);
    let (sim, records, _) = records(&s);
    let summary = vslam_sim::Summary::compute(&records, &[], sim.world()).unwrap();
    let mut value = serde_json::to_value(&summary).unwrap();
    for (_, v) in value.as_object_mut().unwrap().iter_mut() {
        if v.is_f64() {
            let f = v.as_f64().unwrap();
            *v = serde_json::json!(round(f));
        }
    }
    let mut sim = Simulator::new(&s).unwrap();
    let first_steps: Vec<serde_json::Value> = sim
        .by_ref()
        .skip(60)
        .take(3)
        .map(|st| {
            serde_json::json!({
                "index": st.index,
                "true_pose": [round(st.true_pose.x), round(st.true_pose.y), round(st.true_pose.theta)],
                "odometry": [round(st.odometry.v), round(st.odometry.omega)],
                "pan_tilt": [round(st.pan_tilt.pan), round(st.pan_tilt.tilt)],
                "observed": st.observations.iter().map(|o| o.feature_id.to_string()).collect::<Vec<_>>().join(" "),
                "first_pixel": st.observations.first().map(|o| [round(o.pixel.x), round(o.pixel.y)]),
            })
        })
        .collect();
    let landmarks: Vec<[f64; 3]> = sim
        .world()
        .landmarks
        .iter()
        .take(3)
        .map(|l| {
            [
                round(l.position.x),
                round(l.position.y),
                round(l.position.z),
            ]
        })
        .collect();
    insta::assert_json_snapshot!(
        "seeded_short_run",
        serde_json::json!({ "summary": value, "steps_60_to_62": first_steps, "landmarks": landmarks })
    );
}
