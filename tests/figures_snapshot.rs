//! The figures the README reports, pinned: a change that moves one of them fails here.
//!
//! The expected values are in `tests/snapshots/figures.json`, one section per test:
//! - `simulation_default`: every field of the default scenario's summary but the timings
//!   (`vslam::simulation::run` of `Scenario::default_scenario()`);
//! - `mrclam_dataset6`: every MRCLAM row of the README (robots 1–5 × the four planar
//!   models, default options, the full Dataset 6; skipped, with a visible line, when the
//!   data is absent): odometry ATE, estimate ATE, aligned estimate ATE, landmark RMSE,
//!   landmarks mapped and the observation counters;
//! - `mrclam_slice_robot1_120s`: the same figures on the committed slice (robot 1, the
//!   first 120 s, the four models), so that something is pinned on every machine.
//!
//! Floats are compared to 1e-12 relative, integers, strings and nulls exactly.
//!
//! After a deliberate change, rewrite the file instead of comparing:
//!
//! ```text
//! VSLAM_UPDATE_FIGURES=1 cargo test --release -p vslam --test figures_snapshot
//! ```
//!
//! then review its diff (`git diff tests/snapshots/figures.json`) and re-measure the
//! README's tables. Without the full data the `mrclam_dataset6` section is left as it was.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde_json::{Map, Value, json};
use vslam::eval::Summary;
use vslam::mrclam::{MrclamOptions, PlanarModel, run};
use vslam::sim::Scenario;
use vslam_datasets::{Mrclam, MrclamRobot};

/// Set to anything but `""` or `"0"`: rewrite the figures file instead of comparing.
const UPDATE_VAR: &str = "VSLAM_UPDATE_FIGURES";

/// Relative tolerance of a float figure.
const REL_TOL: f64 = 1e-12;

/// The models of the README's MRCLAM table, in its order.
const MODELS: [PlanarModel; 4] = [
    PlanarModel::RangeBearing,
    PlanarModel::BearingTwoViewInverseDepth,
    PlanarModel::Bearing,
    PlanarModel::BearingInverseDepth,
];

/// The tests of this file run in parallel threads: the rewrite of one section must not
/// race another's.
static FIGURES_FILE: Mutex<()> = Mutex::new(());

fn figures_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/figures.json")
}

fn updating() -> bool {
    std::env::var_os(UPDATE_VAR).is_some_and(|v| !v.is_empty() && v != "0")
}

/// One line on the real standard error (libtest captures `eprintln!` of passing tests).
fn say(line: &str) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Every field of a summary but the wall-clock timings.
fn without_timings(s: &Summary) -> Value {
    let mut v = serde_json::to_value(s).unwrap();
    let o = v.as_object_mut().unwrap();
    for timing in ["ms_per_step", "total_seconds"] {
        assert!(o.remove(timing).is_some(), "the summary lost {timing}");
    }
    // Process CPU time, where the platform has a clock for it.
    for timing in ["cpu_ms_per_step", "cpu_seconds"] {
        let present = o.remove(timing).is_some();
        assert!(
            present || !cfg!(target_os = "linux"),
            "the summary lost {timing}"
        );
    }
    v
}

/// The README's figures of a MRCLAM run and the observation counters (every counter of
/// the summary, under its `summary.json` name).
fn mrclam_figures(s: &Summary) -> Value {
    let mut v = json!({
        "ate_odometry_m": s.ate_odometry_m,
        "ate_estimate_m": s.ate_estimate_m,
        "ate_aligned_estimate_m": s.ate_aligned_estimate_m,
        "landmark_rmse_m": s.landmark_rmse_m,
        "landmarks_mapped": s.landmarks_mapped,
    });
    let Value::Object(counters) = serde_json::to_value(s.observations).unwrap() else {
        panic!("the observation counters are not a JSON object");
    };
    v.as_object_mut().unwrap().extend(counters);
    v
}

/// The figures of the four models on one robot.
fn four_models(robot: &MrclamRobot, duration_s: Option<f64>) -> Map<String, Value> {
    MODELS
        .iter()
        .map(|&model| {
            let options = MrclamOptions {
                duration_s,
                ..MrclamOptions::for_model(model)
            };
            let r = run(robot, &options)
                .unwrap_or_else(|e| panic!("robot {}, {}: {e:#}", robot.robot, model.name()));
            (model.name().to_owned(), mrclam_figures(&r.result.summary))
        })
        .collect()
}

/// Where `got` differs from `expected`, one line each, under `path`.
fn differences(path: &str, expected: &Value, got: &Value, out: &mut Vec<String>) {
    match (expected, got) {
        (Value::Object(e), Value::Object(g)) => {
            for (k, ev) in e {
                match g.get(k) {
                    Some(gv) => differences(&format!("{path}.{k}"), ev, gv, out),
                    None => out.push(format!("{path}.{k}: gone (expected {ev})")),
                }
            }
            for (k, gv) in g {
                if !e.contains_key(k) {
                    out.push(format!("{path}.{k}: new (got {gv})"));
                }
            }
        }
        (Value::Array(e), Value::Array(g)) if e.len() == g.len() => {
            for (i, (ev, gv)) in e.iter().zip(g).enumerate() {
                differences(&format!("{path}[{i}]"), ev, gv, out);
            }
        }
        (Value::Number(e), Value::Number(g)) => {
            let same = if e.is_f64() || g.is_f64() {
                match (e.as_f64(), g.as_f64()) {
                    (Some(a), Some(b)) if e.is_f64() && g.is_f64() => {
                        a == b || (a - b).abs() <= REL_TOL * a.abs().max(b.abs())
                    }
                    _ => false,
                }
            } else {
                e == g
            };
            if !same {
                let rel = match (e.as_f64(), g.as_f64()) {
                    (Some(a), Some(b)) if a != 0.0 || b != 0.0 => {
                        format!(" (relative {:.1e})", (a - b).abs() / a.abs().max(b.abs()))
                    }
                    _ => String::new(),
                };
                out.push(format!("{path}: expected {e}, got {g}{rel}"));
            }
        }
        _ if expected == got => {}
        _ => out.push(format!("{path}: expected {expected}, got {got}")),
    }
}

/// Compares `got` with the section `name` of the figures file, or (with
/// `VSLAM_UPDATE_FIGURES` set) writes it there.
fn check_section(name: &str, got: Value) {
    let _lock = FIGURES_FILE.lock().unwrap_or_else(|e| e.into_inner());
    let path = figures_path();
    let read = |path: &Path| -> Option<Map<String, Value>> {
        let text = std::fs::read_to_string(path).ok()?;
        let value: Value = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()));
        match value {
            Value::Object(m) => Some(m),
            _ => panic!("{} is not a JSON object", path.display()),
        }
    };
    if updating() {
        let mut all = read(&path).unwrap_or_default();
        all.insert(name.to_owned(), got);
        let text = serde_json::to_string_pretty(&Value::Object(all)).unwrap();
        std::fs::write(&path, text + "\n").unwrap();
        say(&format!(
            "figures_snapshot: {UPDATE_VAR} is set: wrote section {name} of {}",
            path.display()
        ));
        return;
    }
    let hint = format!(
        "after a deliberate change, run with {UPDATE_VAR}=1, review the diff of \
         tests/snapshots/figures.json and update the README"
    );
    let all = read(&path).unwrap_or_else(|| panic!("{} is missing; {hint}", path.display()));
    let expected = all
        .get(name)
        .unwrap_or_else(|| panic!("{} has no section {name}; {hint}", path.display()));
    let mut diffs = Vec::new();
    differences(name, expected, &got, &mut diffs);
    assert!(
        diffs.is_empty(),
        "{} figure(s) moved (floats to {REL_TOL:e} relative, integers exactly):\n  {}\n{hint}",
        diffs.len(),
        diffs.join("\n  ")
    );
}

#[test]
fn default_scenario_summary() {
    let r = vslam::simulation::run(&Scenario::default_scenario(), |_| {}).unwrap();
    check_section("simulation_default", without_timings(&r.summary));
}

#[test]
fn mrclam_dataset6_readme_rows() {
    let Some(dir) = vslam_testdata::shared_data(
        "mrclam/MRCLAM_Dataset6",
        "figures_snapshot::mrclam_dataset6_readme_rows",
    ) else {
        return;
    };
    let mut rows = Map::new();
    for k in 1..=5u8 {
        let robot = Mrclam::load(&dir, k).unwrap();
        for (model, figures) in four_models(&robot, None) {
            let by_robot = rows
                .entry(model)
                .or_insert_with(|| Value::Object(Map::new()));
            by_robot
                .as_object_mut()
                .unwrap()
                .insert(format!("robot{k}"), figures);
        }
    }
    check_section("mrclam_dataset6", Value::Object(rows));
}

#[test]
fn mrclam_committed_slice() {
    let dir = vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s");
    let robot = Mrclam::load(&dir, 1).unwrap();
    check_section(
        "mrclam_slice_robot1_120s",
        Value::Object(four_models(&robot, Some(120.0))),
    );
}

/// The comparison itself: a float within the tolerance passes, one beyond it, an integer
/// off by one, an integer turned float, a null turned number and a new key each fail.
#[test]
fn the_comparison_catches_a_moved_figure() {
    let expected = json!({"a": 0.5, "n": 15, "o": null, "list": [1.0, 2.0]});
    let mut diffs = Vec::new();
    let close = json!({"a": 0.5 * (1.0 + 1e-13), "n": 15, "o": null, "list": [1.0, 2.0]});
    differences("s", &expected, &close, &mut diffs);
    assert!(diffs.is_empty(), "{diffs:?}");
    for moved in [
        json!({"a": 0.5 * (1.0 + 1e-11), "n": 15, "o": null, "list": [1.0, 2.0]}),
        json!({"a": 0.5, "n": 14, "o": null, "list": [1.0, 2.0]}),
        json!({"a": 0.5, "n": 15.0, "o": null, "list": [1.0, 2.0]}),
        json!({"a": 0.5, "n": 15, "o": 0.1, "list": [1.0, 2.0]}),
        json!({"a": 0.5, "n": 15, "o": null, "list": [1.0]}),
        json!({"a": 0.5, "n": 15, "o": null, "list": [1.0, 2.0], "b": 1}),
        json!({"n": 15, "o": null, "list": [1.0, 2.0]}),
    ] {
        let mut diffs = Vec::new();
        differences("s", &expected, &moved, &mut diffs);
        assert_eq!(diffs.len(), 1, "{moved}: {diffs:?}");
    }
}
