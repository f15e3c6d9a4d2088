//! Output files and figures of a short seeded run: the real PTZ pipeline driven by the
//! runner from a [`SimSource`] (every file is written, the CSV and TUM files parse and
//! agree with the run's records and map, the SVGs are valid XML with the expected series),
//! the same files for a stand-in estimate whose metrics are known exactly, and a snapshot
//! that pins the rounded summary of a stand-in run and the first steps of the simulator.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use vslam_eval::output::{MAP_CSV_HEADER, STEPS_CSV_HEADER};
use vslam_eval::{
    EstimatedLandmark, EvalError, ObservationCounts, RunOptions, RunResult, RunTotals, StepRecord,
    Summary, monte_carlo_nees, write_run_outputs,
};
use vslam_map::{Event, Slam, StepSource};
use vslam_sim::{DeadReckoning, PtzSensing, Scenario, SimSource, Simulator};

/// What `summary.json` says about the run besides its summary.
#[derive(serde::Serialize)]
struct Info {
    seed: u64,
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vslam-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn short_scenario(seed: u64) -> Scenario {
    let mut s = Scenario::default_scenario().cut_to(40.0);
    s.seed = seed;
    s
}

/// The scenario through its PTZ pipeline and the runner (as `vslam sim` wires it).
fn pipeline_run(s: &Scenario) -> RunResult {
    let mut source = SimSource::new(Simulator::ptz(s).unwrap());
    let sim = source.simulator();
    let mut slam = Slam::new(
        *sim.motion_model(),
        *sim.camera(),
        s.slam.clone(),
        source.start(),
        Matrix3::zeros(),
    )
    .unwrap();
    vslam_eval::run(&mut slam, &mut source, &RunOptions::default(), |_| {}).unwrap()
}

/// A run without an estimator: odometry dead reckoning, the fault events, and an
/// "estimate" that is the truth shifted 5 cm along x with a covariance that makes the
/// NEES 1 at every step (and a NIS of exactly its dof where there are observations).
struct StandIn {
    sim: Simulator<PtzSensing, 2>,
    records: Vec<StepRecord>,
    events: Vec<Event>,
    observations: usize,
}

fn stand_in(s: &Scenario) -> StandIn {
    let mut sim = Simulator::ptz(s).unwrap();
    let mut dr = DeadReckoning::new(sim.start_pose());
    let mut records = Vec::new();
    let mut events: Vec<Event> = Vec::new();
    let mut observations = 0;
    while let Some(step) = sim.next_step() {
        let odometry = dr.update(&step.odometry, step.dt).unwrap();
        if let Some(kind) = step.fault {
            let start = step.t - step.dt;
            match events.last_mut() {
                Some(e) if (e.end - start).abs() < 1e-6 => e.end = step.t,
                _ => events.push(Event {
                    start,
                    end: step.t,
                    label: kind.as_str().into(),
                }),
            }
        }
        observations += step.observations.len();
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
    StandIn {
        sim,
        records,
        events,
        observations,
    }
}

/// Every third true landmark, offset by (0.1, −0.05, 0.02).
fn stand_in_landmarks(sim: &Simulator<PtzSensing, 2>) -> Vec<EstimatedLandmark> {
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

/// The run result of a stand-in: its records, the given map, and the summary of both
/// with the stand-in's totals (it matched nothing: no estimator ran).
fn stand_in_result(run: &StandIn, landmarks: Vec<EstimatedLandmark>) -> RunResult {
    let world = run.sim.world().clone();
    let faults: Vec<_> = run
        .events
        .iter()
        .map(|e| vslam_eval::recovery(&run.records, e))
        .collect();
    let summary = Summary::compute(
        &run.records,
        &landmarks,
        &world,
        &RunTotals {
            steps: run.records.len() as u64,
            first_t: 0.0,
            seconds: 0.0,
            cpu_seconds: None,
            landmarks_mapped: landmarks.len(),
            landmarks_unidentified: 0,
            landmarks_at_point: Default::default(),
            observations: ObservationCounts {
                total: run.observations,
                ..ObservationCounts::default()
            },
            faults: &faults,
            fault_detections: &[],
        },
    )
    .unwrap();
    RunResult {
        records: run.records.clone(),
        landmarks,
        world,
        events: run.events.clone(),
        summary,
    }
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

/// Equal JSON values, numbers within 1e-12 relative (serde_json's default float parsing
/// is not always correctly rounded).
fn same_json(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same_json(a, b))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap()
}

const FILES: [&str; 10] = [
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
];

/// Writes `run`'s outputs into `dir` and checks what holds for any run: every file is
/// there; `summary.json` is the summary with the info flattened in; `steps.csv` has one
/// row per record, agreeing with it; `map.csv` one per landmark, its error the distance
/// to the true landmark; the TUM files one pose per record; the figures their series,
/// with every event marked. Returns the parsed `steps.csv` rows.
fn write_and_check(dir: &Path, run: &RunResult, seed: u64) -> Vec<Vec<f64>> {
    let files = write_run_outputs(dir, run, &Info { seed }).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, FILES, "the files, in order");
    for (name, path) in FILES.iter().zip(&files) {
        assert_eq!(path, &dir.join(name));
        assert!(path.is_file(), "{name} not written");
    }

    // summary.json: the typed summary, key by key, and the source's info beside it.
    let summary: serde_json::Value = serde_json::from_str(&read(dir, "summary.json")).unwrap();
    assert_eq!(summary["seed"], seed);
    let typed = serde_json::to_value(&run.summary).unwrap();
    let typed = typed.as_object().unwrap();
    assert_eq!(summary.as_object().unwrap().len(), typed.len() + 1);
    for (key, value) in typed {
        assert!(same_json(&summary[key], value), "summary.json: {key}");
    }

    // steps.csv: header, one row per record, same number of fields, numbers parse.
    let csv = read(dir, "steps.csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(STEPS_CSV_HEADER));
    let n_fields = STEPS_CSV_HEADER.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), run.records.len());
    let mut parsed = Vec::new();
    for (row, r) in rows.iter().zip(&run.records) {
        let fields: Vec<&str> = row.split(',').collect();
        assert_eq!(fields.len(), n_fields, "{row}");
        for f in fields.iter().filter(|f| !f.is_empty()) {
            f.parse::<f64>().unwrap();
        }
        let v: Vec<f64> = fields
            .iter()
            .map(|f| f.parse().unwrap_or(f64::NAN))
            .collect();
        assert_eq!(v[0], r.t);
        assert_eq!((v[1], v[2], v[3]), (r.truth.x, r.truth.y, r.truth.theta));
        assert_eq!((v[4], v[5]), (r.odometry.x, r.odometry.y));
        assert_eq!((v[7], v[8]), (r.estimate.x, r.estimate.y));
        assert_eq!(v[10], r.estimate_cov[(0, 0)].max(0.0).sqrt(), "σx");
        parsed.push(v);
    }
    // The summary's ATE is the RMS of the per-step position errors.
    let rms = |col: usize| {
        (parsed.iter().map(|v| v[col] * v[col]).sum::<f64>() / parsed.len() as f64).sqrt()
    };
    assert!((run.summary.ate_odometry_m - rms(13)).abs() < 1e-9);
    assert!((run.summary.ate_estimate_m - rms(14)).abs() < 1e-9);

    // map.csv: one row per landmark, its error the distance to the true landmark.
    let map = read(dir, "map.csv");
    assert_eq!(map.lines().next(), Some(MAP_CSV_HEADER));
    assert_eq!(map.lines().count(), run.landmarks.len() + 1);
    for (row, l) in map.lines().skip(1).zip(&run.landmarks) {
        let fields: Vec<f64> = row.split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(fields.len(), 11);
        assert_eq!(fields[0], l.feature_id as f64);
        let truth = run.world.get(l.feature_id).unwrap().position;
        assert!((fields[10] - (l.mean - truth).norm()).abs() < 1e-9, "{row}");
    }

    // TUM: 8 numbers per line, unit quaternion about z, timestamps increasing.
    for name in ["truth.tum", "odometry.tum", "estimate.tum"] {
        let text = read(dir, name);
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
        assert_eq!(n, run.records.len());
    }

    // Figures: valid SVG with the expected series.
    let map_svg = read(dir, "map.svg");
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
    assert!(count_tag(&map_svg, "polyline") >= run.landmarks.len() + 4);
    assert!(count_tag(&map_svg, "circle") >= run.landmarks.len());

    let texts = svg_texts(&read(dir, "paths.svg"));
    assert!(texts.iter().any(|t| t == "estimate path"));
    assert!(!texts.iter().any(|t| t.starts_with("landmarks")));

    let err_odo = svg_texts(&read(dir, "error_odometry.svg"));
    assert!(err_odo.iter().any(|t| t == "odometry squared error"));
    let err_est = svg_texts(&read(dir, "error_estimate.svg"));
    assert!(err_est.iter().any(|t| t == "estimate squared error"));
    assert!(err_est.iter().any(|t| t == "σx² + σy² (predicted)"));
    for e in &run.events {
        for texts in [&err_odo, &err_est] {
            assert!(texts.iter().any(|t| t == &e.label), "{} is marked", e.label);
        }
    }
    parsed
}

#[test]
fn run_outputs_are_written_and_parse() {
    let s = short_scenario(3);
    let run = pipeline_run(&s);
    assert!(!run.landmarks.is_empty());

    // The runner's truth, dead reckoning and events are the simulator's, as a hand loop
    // over it computes them: of the faults, the slip at 30 s happens in this 40 s run.
    let hand = stand_in(&s);
    assert_eq!(hand.events.len(), 1, "the slip at 30 s: {:?}", hand.events);
    assert_eq!(run.records.len(), hand.records.len());
    for (r, h) in run.records.iter().zip(&hand.records) {
        assert_eq!((r.t, r.truth, r.odometry), (h.t, h.truth, h.odometry));
    }
    // (The source also reports the lift at 75 s, after the run's end: see
    // `vslam-sim/tests/source.rs`, `events_are_the_faults_of_the_run`.)
    let happened: Vec<&Event> = run.events.iter().filter(|e| e.start < 40.0).collect();
    assert_eq!(run.summary.faults.len(), run.events.len());
    assert_eq!(happened.len(), hand.events.len());
    for (e, h) in happened.iter().zip(&hand.events) {
        assert_eq!(e.label, h.label);
        assert!((e.start - h.start).abs() < 1e-9 && (e.end - h.end).abs() < 1e-9);
    }

    let dir = temp_dir("outputs");
    let rows = write_and_check(&dir, &run, 3);
    let summary: serde_json::Value = serde_json::from_str(&read(&dir, "summary.json")).unwrap();
    assert_eq!(summary["steps"], 401);
    assert_eq!(summary["evaluated_records"], 401);
    assert_eq!(summary["landmarks_true"], 72);
    assert_eq!(summary["landmarks_mapped"], run.summary.landmarks_mapped);
    assert_eq!(summary["faults"][0]["kind"], "slip");
    let last = rows.last().unwrap();
    assert!((last[0] - 40.0).abs() < 1e-9);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A stand-in estimate (the truth shifted 5 cm, a fixed covariance, every third true
/// landmark shifted by a fixed offset) gives known metrics in the files.
#[test]
fn known_estimate_gives_known_values_in_the_files() {
    let s = short_scenario(3);
    let hand = stand_in(&s);
    assert_eq!(hand.events.len(), 1, "the slip at 30 s: {:?}", hand.events);
    let landmarks = stand_in_landmarks(&hand.sim);
    let run = stand_in_result(&hand, landmarks);
    let dir = temp_dir("known");
    let rows = write_and_check(&dir, &run, 3);

    let summary: serde_json::Value = serde_json::from_str(&read(&dir, "summary.json")).unwrap();
    assert_eq!(summary["steps"], 401);
    assert_eq!(summary["landmarks_true"], 72);
    assert_eq!(summary["landmarks_mapped"], 24);
    assert!((summary["ate_estimate_m"].as_f64().unwrap() - 0.05).abs() < 1e-9);
    // NEES = 0.05² / 0.0025 = 1 at every step.
    assert!((summary["mean_nees"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!((summary["mean_nis_per_dof"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    let e = Vector3::new(0.1f64, -0.05, 0.02).norm();
    assert!((summary["landmark_rmse_m"].as_f64().unwrap() - e).abs() < 1e-9);

    let last = rows.last().unwrap();
    assert!((last[0] - 40.0).abs() < 1e-9);
    assert!((last[10] - 0.05).abs() < 1e-12, "σx");
    for row in read(&dir, "map.csv").lines().skip(1) {
        let fields: Vec<f64> = row.split(',').map(|f| f.parse().unwrap()).collect();
        assert!((fields[10] - e).abs() < 1e-9);
    }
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
    vslam_eval::figures::nees_svg(&path, &times, &mc).unwrap();
    let texts = svg_texts(&std::fs::read_to_string(&path).unwrap());
    assert!(texts.iter().any(|t| t == "mean NEES"));
    assert!(texts.iter().any(|t| t.starts_with("band lower")));
    assert!(texts.iter().any(|t| t.starts_with("band upper")));
    assert!(
        texts.iter().any(|t| t.contains("100.0 % of steps inside")),
        "{texts:?}"
    );
    assert!(vslam_eval::figures::nees_svg(&path, &times[1..], &mc).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn write_errors_name_the_path() {
    let s = short_scenario(0).cut_to(5.0);
    let run = pipeline_run(&s);
    // A directory path that is a file.
    let file = temp_dir("blocker");
    std::fs::write(&file, "x").unwrap();
    let err = write_run_outputs(&file, &run, &Info { seed: 0 }).unwrap_err();
    assert!(matches!(err, EvalError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("vslam-eval-blocker"), "{err}");
    std::fs::remove_file(&file).unwrap();
}

fn round(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

#[test]
fn seeded_short_run_snapshot() {
    let s = short_scenario(7).cut_to(12.0);
    let hand = stand_in(&s);
    let run = stand_in_result(&hand, Vec::new());
    let mut value = serde_json::to_value(&run.summary).unwrap();
    for (_, v) in value.as_object_mut().unwrap().iter_mut() {
        if v.is_f64() {
            let f = v.as_f64().unwrap();
            *v = serde_json::json!(round(f));
        }
    }
    let mut sim = Simulator::ptz(&s).unwrap();
    let first_steps: Vec<serde_json::Value> = sim
        .by_ref()
        .skip(60)
        .take(3)
        .map(|st| {
            serde_json::json!({
                "index": st.index,
                "true_pose": [round(st.true_pose.x), round(st.true_pose.y), round(st.true_pose.theta)],
                "odometry": [round(st.odometry.v), round(st.odometry.omega)],
                "pan_tilt": [round(st.setting.pan), round(st.setting.tilt)],
                "observed": st.observations.iter().map(|o| o.feature_id.to_string()).collect::<Vec<_>>().join(" "),
                "first_pixel": st.observations.first().map(|o| [round(o.z.x), round(o.z.y)]),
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
