//! The CLI's limits and figures (issue 17): `--runs` past its limit fails at once with a
//! message naming the flag and the limit; with noise-free odometry `montecarlo.json` and
//! the printed table say in words that the ATE ratio is undefined (no `null`, `NaN` or
//! `-`); `summary.json` has the process CPU time per step beside the wall-clock one.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vslam"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vslam-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default scenario shortened to `seconds`, without faults, with its odometry
/// noise as given (`None`: the default's).
fn scenario(dir: &Path, seconds: f64, noise_free: bool) -> PathBuf {
    let mut text = vslam::sim::Scenario::default_toml()
        .replace("duration = 120.0", &format!("duration = {seconds:.1}"));
    let (from, to) = (
        text.find("[[faults]]").unwrap(),
        text.find("# The camera:").unwrap(),
    );
    text.replace_range(from..to, "");
    if noise_free {
        text = text
            .replace("sigma_v = 0.03", "sigma_v = 0.0")
            .replace("sigma_omega = 0.03", "sigma_omega = 0.0")
            .replace("k_v = 0.05", "k_v = 0.0")
            .replace("k_omega = 0.05", "k_omega = 0.0");
    }
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// `--runs 18446744073709551615` panicked (capacity overflow) and `--runs 1000000000`
/// aborted (a 216 GB allocation); now every count past 10 000 (and 0) fails before any
/// run with one message naming `--runs` and the range, which the help states too.
#[test]
fn runs_past_the_limit_fail_at_once_naming_the_flag_and_the_limit() {
    let dir = temp_dir("runs-limit");
    for runs in ["18446744073709551615", "1000000000", "10001", "0"] {
        let started = std::time::Instant::now();
        let o = bin()
            .args(["montecarlo", "--runs", runs, "--out"])
            .arg(dir.join("mc"))
            .output()
            .unwrap();
        assert!(!o.status.success(), "--runs {runs} succeeded");
        let err = String::from_utf8(o.stderr).unwrap();
        assert!(
            err.contains("--runs") && err.contains(runs) && err.contains("1..=10000"),
            "--runs {runs}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            started.elapsed().as_secs() < 10,
            "--runs {runs} did work first"
        );
        assert!(!dir.join("mc").exists(), "--runs {runs} wrote outputs");
    }
    let o = bin().args(["montecarlo", "--help"]).output().unwrap();
    let help = String::from_utf8(o.stdout).unwrap();
    assert!(help.contains("from 1 to 10000"), "{help}");
    assert_eq!(
        vslam::eval::MAX_MONTE_CARLO_RUNS,
        10_000,
        "the help's number"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The library entry refuses too, with a typed error, before any run.
#[test]
fn the_librarys_monte_carlo_refuses_u64_max_runs_before_any_run() {
    let s = vslam::sim::Scenario::default_scenario();
    let started = std::time::Instant::now();
    let err = vslam::simulation::monte_carlo(&s, 0, u64::MAX, |_| {}).unwrap_err();
    assert!(started.elapsed().as_secs() < 5, "it ran first");
    match &err {
        vslam::Error::Eval(vslam::eval::EvalError::OverLimit { what, value, limit }) => {
            assert_eq!(
                (*what, *value, *limit),
                ("runs", u128::from(u64::MAX), 10_000)
            );
        }
        other => panic!("{other:?}"),
    }
}

/// Noise-free odometry has ATE 0, so the estimate/odometry ratio is undefined: it was
/// `ratio: null` in `montecarlo.json` and `NaN` in the table. Now it is absent, its
/// reason is in words in the file and under the table, and nothing is `null`.
#[test]
fn noise_free_odometry_leaves_the_ratio_out_and_says_why() {
    let dir = temp_dir("mc-noise-free");
    let scenario = scenario(&dir, 10.0, true);
    let out = dir.join("mc");
    let o = bin()
        .args(["montecarlo", "--runs", "2", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    let text = std::fs::read_to_string(out.join("montecarlo.json")).unwrap();
    assert!(!text.contains("null") && !text.contains("NaN"), "{text}");
    let mc: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (k, run) in mc["per_run"].as_array().unwrap().iter().enumerate() {
        assert_eq!(run["ate_odometry_m"].as_f64(), Some(0.0), "run {k}: {run}");
        assert!(run.get("ratio").is_none(), "run {k}: {run}");
        let why = run["undefined"]["ratio"].as_str().unwrap();
        assert!(why.contains("the odometry's ATE is 0"), "{why}");
        assert!(run["cpu_ms_per_step"].as_f64().is_some() || !cfg!(target_os = "linux"));
    }
    assert!(mc.get("worst_ate_ratio").is_none());
    assert!(
        mc["undefined"]["worst_ate_ratio"]
            .as_str()
            .unwrap()
            .contains("no run")
    );
    assert_eq!(mc["ratio_runs"].as_u64(), Some(0));
    // The table: the word, never NaN or a dash for a value, and the reason below it.
    assert!(!table.contains("NaN") && !table.contains(" - "), "{table}");
    assert!(table.contains("undefined"), "{table}");
    assert!(
        table.contains("ratio undefined: the odometry's ATE is 0"),
        "{table}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `summary.json` has the wall-clock and the process CPU time per step; the table prints
/// both.
#[test]
fn sim_reports_cpu_time_beside_wall_clock_time() {
    let dir = temp_dir("sim-cpu");
    let scenario = scenario(&dir, 5.0, false);
    let out = dir.join("out");
    let o = bin()
        .args(["sim", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(!text.contains("null"), "{text}");
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    let wall = s["ms_per_step"].as_f64().unwrap();
    assert!(wall > 0.0);
    if cfg!(target_os = "linux") {
        let cpu = s["cpu_ms_per_step"].as_f64().expect("CPU time on Linux");
        let total = s["cpu_seconds"].as_f64().unwrap();
        assert!(cpu > 0.0 && total > 0.0, "{cpu} {total}");
        let steps = s["steps"].as_f64().unwrap();
        assert!((total * 1e3 / steps - cpu).abs() < 1e-9 * cpu.max(1.0));
        assert!(table.contains("ms CPU"), "{table}");
    } else {
        assert!(s["undefined"]["cpu_ms_per_step"].is_string());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
