//! Every figure of every output is a finite number or says why it is not: degenerate runs
//! (a landmark near 1e308, noise-free odometry, a NaN estimate, no covariance, no update,
//! a fault never recovered) give no `null`, `NaN` or `inf` in `summary.json`,
//! `montecarlo.json` or `steps.csv`, and each undefined figure's reason is in words.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use serde_json::Value;
use vslam_eval::output::steps_csv;
use vslam_eval::{
    EstimatedLandmark, EvalError, FaultOutcome, MAX_MONTE_CARLO_RUNS, MonteCarloNees,
    MonteCarloResult, MonteCarloSummary, NeesBand, ObservationCounts, RunTotals, StepRecord,
    Summary, monte_carlo,
};
use vslam_geometry::Pose2;
use vslam_map::World;

fn record(t: f64, truth: Pose2, odometry: Pose2, estimate: Pose2, cov: Matrix3<f64>) -> StepRecord {
    StepRecord {
        t,
        truth,
        odometry,
        estimate,
        estimate_cov: cov,
        nis: None,
        nis_dof: 0,
        landmarks_mapped: 1,
        step_seconds: 0.001,
    }
}

fn totals(faults: &[FaultOutcome]) -> RunTotals<'_> {
    RunTotals {
        steps: 2,
        first_t: 0.0,
        seconds: 0.002,
        cpu_seconds: None,
        landmarks_mapped: 1,
        landmarks_unidentified: 0,
        landmarks_at_point: Default::default(),
        observations: ObservationCounts::default(),
        faults,
        fault_detections: &[],
    }
}

/// Every place in `v` that is `null` (serde_json writes NaN and ±∞ as `null`).
fn nulls(v: &Value, at: &str, out: &mut Vec<String>) {
    match v {
        Value::Null => out.push(at.to_owned()),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                nulls(x, &format!("{at}[{i}]"), out);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                nulls(x, &format!("{at}.{k}"), out);
            }
        }
        _ => {}
    }
}

/// The JSON text of `value`, asserted free of `null`, `NaN` and `inf`.
fn clean_json(value: &impl serde::Serialize) -> Value {
    let text = serde_json::to_string_pretty(value).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    let mut found = Vec::new();
    nulls(&v, "", &mut found);
    assert!(found.is_empty(), "null at {found:?} in {text}");
    for word in ["NaN", "inf"] {
        assert!(!text.contains(word), "{word} in {text}");
    }
    v
}

fn reasons(v: &Value) -> BTreeMap<String, String> {
    serde_json::from_value(v["undefined"].clone()).unwrap()
}

/// A landmark estimated at 1e308 m of a true one at the origin: squaring its error
/// overflowed, and `landmark_rmse_m` was `null`. The RMSE (1e308 m) is representable and
/// written; an error of 2e308 m is not, and says so.
#[test]
fn a_landmark_near_1e308_has_a_finite_rmse_or_says_it_is_not_representable() {
    let o = Pose2::identity();
    let cov = Matrix3::identity() * 0.01;
    let records = [
        record(0.0, o, o, o, cov),
        record(0.1, o, Pose2::new(0.1, 0.0, 0.0), o, cov),
    ];
    let world = World::from_positions([Vector3::zeros(), Vector3::new(-1e308, 0.0, 0.0)]);
    let far = |id, x| EstimatedLandmark {
        feature_id: id,
        mean: Vector3::new(x, 0.0, 0.0),
        cov: Matrix3::identity(),
    };
    let s = Summary::compute(&records, &[far(0, 1e308)], &world, &totals(&[])).unwrap();
    let rmse = s.landmark_rmse_m.expect("1e308 m is representable");
    assert!((rmse / 1e308 - 1.0).abs() < 1e-12, "{rmse}");
    let v = clean_json(&s);
    assert_eq!(v["landmark_rmse_m"].as_f64(), Some(rmse));
    assert!(!reasons(&v).contains_key("landmark_rmse_m"));

    // 1e308 − (−1e308) = 2e308 > f64::MAX.
    let s = Summary::compute(&records, &[far(1, 1e308)], &world, &totals(&[])).unwrap();
    assert_eq!(s.landmark_rmse_m, None);
    let v = clean_json(&s);
    assert!(v.get("landmark_rmse_m").is_none());
    let why = &reasons(&v)["landmark_rmse_m"];
    assert!(why.contains("not representable"), "{why}");
}

/// Noise-free odometry (ATE 0), a NaN estimate, a covariance that is never positive
/// definite, no update and a fault never recovered: each figure left out is named with
/// its reason, and nothing is `null`.
#[test]
fn degenerate_runs_write_no_null_and_say_why() {
    let o = Pose2::identity();
    let nan = Pose2::new(f64::NAN, 0.0, 0.0);
    let records = [
        record(0.0, o, o, o, Matrix3::zeros()),
        record(0.1, o, o, nan, Matrix3::zeros()),
    ];
    let faults = [FaultOutcome {
        kind: "slip".into(),
        start_s: 0.0,
        end_s: 0.1,
        peak_error_m: f64::NAN,
        recovered_after_s: None,
    }];
    let s = Summary::compute(&records, &[], &World::default(), &totals(&faults)).unwrap();
    assert_eq!(s.ate_odometry_m, 0.0);
    assert!(s.ate_estimate_m.is_nan() && s.max_error_estimate_m.is_nan());
    let v = clean_json(&s);
    let why = reasons(&v);
    for (key, words) in [
        ("ate_estimate_m", "position of the estimate"),
        ("ate_aligned_estimate_m", "not a finite number"),
        ("final_error_estimate_m", "not a finite number"),
        ("max_error_estimate_m", "not a finite number"),
        ("landmark_rmse_m", "no mapped landmark"),
        ("mean_nees", "never positive definite"),
        ("nees_fraction_in_95", "never positive definite"),
        ("mean_nis", "has an update"),
        ("mean_nis_per_dof", "has an update"),
        ("cpu_ms_per_step", "no process CPU time"),
        ("cpu_seconds", "no process CPU time"),
        ("faults[0].recovered_after_s", "never recovered"),
        ("faults[0].peak_error_m", "not a finite number"),
    ] {
        assert!(
            v.get(key).is_none() || key.starts_with("faults"),
            "{key} written"
        );
        assert!(
            why.get(key).is_some_and(|w| w.contains(words)),
            "{key}: {:?}",
            why.get(key)
        );
    }
    assert!(v["faults"][0].get("recovered_after_s").is_none());
    assert!(v["faults"][0].get("peak_error_m").is_none());
    // The odometry's figures are defined (0 m) and written.
    assert_eq!(v["ate_odometry_m"].as_f64(), Some(0.0));
    assert!(!why.contains_key("ate_odometry_m"));
    // Every key the reasons name is absent.
    for key in why.keys().filter(|k| !k.starts_with("faults")) {
        assert!(v.get(key).is_none(), "{key} is both written and undefined");
    }

    // steps.csv: an empty cell where the value is undefined, never NaN or inf.
    let csv = steps_csv(&records);
    assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
    let row: Vec<&str> = csv.lines().nth(2).unwrap().split(',').collect();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let cell = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!((cell("estimate_x"), cell("error_estimate_m")), ("", ""));
    assert_eq!((cell("nees"), cell("nis"), cell("nis_dof")), ("", "", "0"));
    assert_eq!(cell("error_odometry_m"), "0");

    // The summary reads back from its file: absent figures are undefined again.
    let back: Summary = serde_json::from_value(v).unwrap();
    assert!(back.ate_estimate_m.is_nan() && back.mean_nees.is_none());
    assert_eq!(back.undefined, s.undefined);
}

/// With noise-free odometry (ATE 0) the ratio of ATEs is undefined: `montecarlo.json`
/// had `ratio: null`; now it is absent, the run's `undefined` says why, and the worst
/// ratio is taken over the runs where it is defined.
#[test]
fn a_zero_odometry_ate_leaves_the_ratio_out_with_its_reason() {
    let o = Pose2::identity();
    let cov = Matrix3::identity() * 0.01;
    let summary = |odometry: Pose2| {
        let records = [
            record(0.0, o, o, o, cov),
            record(0.1, o, odometry, Pose2::new(0.1, 0.0, 0.0), cov),
        ];
        Summary::compute(&records, &[], &World::default(), &totals(&[])).unwrap()
    };
    let band = NeesBand::new(2, 3, 0.95).unwrap();
    let mc = MonteCarloResult {
        seeds: vec![7, 8],
        summaries: vec![summary(o), summary(Pose2::new(0.2, 0.0, 0.0))],
        times: vec![0.0, 0.1],
        nees: MonteCarloNees {
            mean: vec![None, None],
            band,
            steps_counted: 0,
            fraction_inside: None,
        },
        nis: vslam_eval::step_nis(&[], 0.95).unwrap(),
    };
    let m = MonteCarloSummary::of(&mc, "image point (u, v)");
    assert_eq!(m.per_run[0].ratio, None);
    let ratio = m.per_run[1].ratio.unwrap();
    assert!((ratio - 0.5).abs() < 1e-12, "{ratio}");
    assert_eq!(m.worst_ate_ratio, Some(ratio));
    assert_eq!(m.ratio_runs, 1);
    let v = clean_json(&m);
    let run0 = &v["per_run"][0];
    assert!(run0.get("ratio").is_none());
    assert!(
        reasons(run0)["ratio"].contains("the odometry's ATE is 0"),
        "{run0}"
    );
    assert!(v["per_run"][1].get("ratio").is_some());
    assert!(reasons(&v)["worst_ate_ratio"].contains("over 1 of the 2 runs"));
    assert!(reasons(&v)["nees_fraction_inside"].contains("every run"));
}

/// More runs than the limit is a typed error naming the count and the limit, given
/// before the first run (so `u64::MAX` neither reserves memory nor runs for ever).
#[test]
fn more_runs_than_the_limit_are_refused_before_any_run() {
    for n in [u64::MAX, 1_000_000_000, MAX_MONTE_CARLO_RUNS as u64 + 1] {
        let mut called = 0;
        let err = monte_carlo::<EvalError>(
            0..n,
            |_| {
                called += 1;
                Err(EvalError::InvalidInput {
                    reason: "never run".into(),
                })
            },
            |_| {},
        )
        .unwrap_err();
        assert_eq!(called, 0, "{n} runs");
        match &err {
            EvalError::OverLimit { what, value, limit } => {
                assert_eq!((*what, *value, *limit), ("runs", u128::from(n), 10_000));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            err.to_string(),
            format!("runs = {n} is over the limit of 10000")
        );
    }
    // At the limit, the runs are made (the first one's error ends them here).
    let err = monte_carlo::<EvalError>(
        0..MAX_MONTE_CARLO_RUNS as u64,
        |_| {
            Err(EvalError::InvalidInput {
                reason: "first run".into(),
            })
        },
        |_| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("first run"), "{err}");
}
