//! End-to-end tests of the `vslam` binary: the whole CLI path on a short scenario (every
//! file written, TUM files parse, figures are valid SVG, a snapshot of the rounded
//! summary), bad input, and the committed slice of the real MRCLAM data (testdata/), with
//! its options file and flags.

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

/// The default scenario shortened to 40 s, its faults moved inside.
fn short_scenario(dir: &Path) -> PathBuf {
    let text = vslam::sim::Scenario::default_toml()
        .replace("duration = 120.0", "duration = 40.0")
        .replace("at = 30.0", "at = 15.0")
        .replace("at = 75.0", "at = 28.0");
    let p = dir.join("short.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn round(v: &serde_json::Value, digits: i32) -> serde_json::Value {
    match v {
        serde_json::Value::Number(n) => {
            let f = n.as_f64().unwrap();
            let s = 10f64.powi(digits);
            serde_json::json!((f * s).round() / s)
        }
        serde_json::Value::Array(a) => {
            serde_json::Value::Array(a.iter().map(|x| round(x, digits)).collect())
        }
        serde_json::Value::Object(o) => serde_json::Value::Object(
            o.iter()
                .map(|(k, x)| (k.clone(), round(x, digits)))
                .collect(),
        ),
        other => other.clone(),
    }
}

#[test]
fn sim_writes_every_file_and_a_stable_summary() {
    let dir = temp_dir("sim");
    let scenario = short_scenario(&dir);
    let out = dir.join("out");
    let o = bin()
        .args(["sim", "--scenario"])
        .arg(&scenario)
        .args(["--seed", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(
        table.contains("ATE [m]") && table.contains("slip") && table.contains("lift"),
        "{table}"
    );
    for f in [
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
        let p = out.join(f);
        assert!(
            p.is_file() && std::fs::metadata(&p).unwrap().len() > 0,
            "{f} missing or empty"
        );
    }
    // TUM files parse, with one pose per step.
    let steps = std::fs::read_to_string(out.join("steps.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    for f in ["truth.tum", "odometry.tum", "estimate.tum"] {
        let poses = vslam::datasets::read_tum_file(&out.join(f)).unwrap();
        assert_eq!(poses.len(), steps, "{f}");
        for p in &poses {
            let q = p.quaternion;
            assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9);
        }
    }
    // Figures are well-formed SVG documents.
    for f in [
        "map.svg",
        "paths.svg",
        "error_odometry.svg",
        "error_estimate.svg",
    ] {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg", "{f}");
    }
    // The summary has the documented keys; a rounded snapshot pins it (timings excluded).
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in [
        "steps",
        "landmarks_true",
        "landmarks_mapped",
        "ate_odometry_m",
        "ate_estimate_m",
        "final_error_odometry_m",
        "final_error_estimate_m",
        "landmark_rmse_m",
        "mean_nees",
        "mean_nis",
        "ms_per_step",
    ] {
        assert!(summary.get(k).is_some(), "summary.json lacks {k}");
    }
    let mut pinned = round(&summary, 3);
    let obj = pinned.as_object_mut().unwrap();
    for timing in [
        "ms_per_step",
        "total_seconds",
        "cpu_ms_per_step",
        "cpu_seconds",
    ] {
        // The CPU times are there where the platform has a process CPU clock.
        let present = obj.remove(timing).is_some();
        assert!(
            present || !cfg!(target_os = "linux"),
            "summary.json lacks {timing}"
        );
    }
    insta::assert_json_snapshot!("short_run_summary", pinned);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn montecarlo_writes_the_consistency_figure() {
    let dir = temp_dir("mc");
    let scenario = short_scenario(&dir);
    let out = dir.join("mc");
    let o = bin()
        .args(["montecarlo", "--runs", "3", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("nees.svg")).unwrap();
    roxmltree::Document::parse(&text).unwrap();
    let mc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("montecarlo.json")).unwrap())
            .unwrap();
    assert_eq!(mc["per_run"].as_array().unwrap().len(), 3);
    let band = mc["nees_band_95"].as_array().unwrap();
    assert!(band[0].as_f64().unwrap() < 3.0 && band[1].as_f64().unwrap() > 3.0);
    // The NIS of every update against its band, and the per-run NIS.
    let nis = &mc["nis"];
    assert!(nis["updates"].as_u64().unwrap() > 100, "{nis}");
    let inside = nis["fraction_inside"].as_f64().unwrap();
    assert!(inside > 0.5 && inside <= 1.0, "{nis}");
    assert!(mc["per_run"][0]["mean_nis_per_dof"].as_f64().is_some());
    assert!(mc["worst_mean_nees"].as_f64().is_some());
    // Without `[calibration]` there is nothing learned to report.
    assert!(!out.join("calibration.json").exists());
    assert!(!String::from_utf8_lossy(&o.stdout).contains("odometry calibration"));
    // With it, each run's learned scales against the truth, and how often within 2σ.
    let calibrated = dir.join("calibrated.toml");
    let text = std::fs::read_to_string(&scenario)
        .unwrap()
        .replace("scale_v = 1.0", "scale_v = 1.05");
    std::fs::write(&calibrated, format!("{text}\n[calibration]\n")).unwrap();
    let o = bin()
        .args(["montecarlo", "--runs", "2", "--scenario"])
        .arg(&calibrated)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("s_v within 2σ of the truth in "),
        "{stdout}"
    );
    assert!(stdout.contains(" of 2 runs"), "{stdout}");
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap())
            .unwrap();
    let runs = c.as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[1]["seed"], 1);
    assert_eq!(runs[0]["calibration"]["scale_v"]["truth"], 1.05);
    assert!(runs[0]["calibration"]["scale_v"]["sigma"].as_f64().unwrap() < 0.1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn default_scenario_prints_and_parses_back() {
    let o = bin().args(["scenario", "--default"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text, vslam::sim::Scenario::default_toml());
    assert!(vslam::sim::Scenario::from_toml_str(&text).is_ok());
}

#[test]
fn a_scenario_family_prints_runs_and_an_unknown_one_is_named() {
    let o = bin()
        .args(["scenario", "--family", "corridor"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.starts_with("# vslam scenario family `corridor`"),
        "{text}"
    );
    let printed = vslam::sim::Scenario::from_toml_str(&text).unwrap();
    assert_eq!(printed, vslam::sim::Scenario::family("corridor").unwrap());
    let o = bin()
        .args(["montecarlo", "--runs", "2", "--family", "cave"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("cave") && err.contains("dense_bounded"),
        "{err}"
    );
    // A file and a family at once is refused, not one silently preferred.
    let o = bin()
        .args(["sim", "--scenario", "x.toml", "--family", "fixed"])
        .output()
        .unwrap();
    assert!(!o.status.success());
}

#[test]
fn landmark_model_flag_overrides_the_scenario() {
    let dir = temp_dir("landmark-model");
    let scenario = short_scenario(&dir);
    let run = |model: &str| {
        let out = dir.join(model);
        let o = bin()
            .args(["sim", "--scenario"])
            .arg(&scenario)
            .args(["--landmark-model", model, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        (
            std::fs::read_to_string(out.join("steps.csv")).unwrap(),
            summary,
        )
    };
    // The flag reaches the filter: the two models' estimates differ, and the summary
    // names the model that is not the default.
    let (point, point_summary) = run("point");
    let (inverse, inverse_summary) = run("inverse-depth");
    assert_ne!(point, inverse);
    assert!(!point_summary.contains("landmark_model"), "{point_summary}");
    assert!(
        inverse_summary.contains("\"landmark_model\": \"inverse_depth\""),
        "{inverse_summary}"
    );
    let o = bin()
        .args(["montecarlo", "--runs", "2", "--landmark-model", "plucker"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        err.contains("plucker") && err.contains("inverse-depth"),
        "{err}"
    );
}

#[test]
fn bad_input_fails_with_one_line_naming_the_problem() {
    let dir = temp_dir("bad");
    // Runs `vslam sim` on the default scenario with one text replacement.
    let run_edited = |from: &str, to: &str| {
        let p = dir.join("bad.toml");
        std::fs::write(&p, vslam::sim::Scenario::default_toml().replace(from, to)).unwrap();
        bin()
            .args(["sim", "--scenario"])
            .arg(&p)
            .arg("--out")
            .arg(dir.join("o"))
            .output()
            .unwrap()
    };
    let o = run_edited("alpha_u = 500.0", "alpah_u = 500.0");
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("alpah_u"), "{err}");
    let o = run_edited("sigma_v = 0.03", "sigma_v = -1.0");
    assert!(!o.status.success());
    assert!(String::from_utf8(o.stderr).unwrap().contains("sigma_v"));
    let o = bin()
        .args(["sim", "--scenario", "/nonexistent/x.toml"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    // Each cause once (it used to read `…: No such file or directory (os error 2): No
    // such file or directory (os error 2)`), on one line, naming the file.
    let err = String::from_utf8(o.stderr).unwrap();
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("/nonexistent/x.toml"), "{err}");
    // A value of the wrong length, a fault after the run's end, a lift through a wall,
    // a run that would never end: one line each, naming the key.
    for (from, to, key) in [
        ("center = [3.0, 2.0]", "center = [3.0, 2.0, 1.0]", "`world`"),
        ("at = 75.0", "at = 130.0", "faults[1].at"),
        ("dx = 0.3", "dx = 3.0", "faults[1] (lift)"),
        ("duration = 120.0", "duration = 1e7", "duration"),
    ] {
        let o = run_edited(from, to);
        assert!(!o.status.success(), "{to}");
        let err = String::from_utf8(o.stderr).unwrap();
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(key), "{to}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mrclam_slice_runs_end_to_end_and_beats_odometry() {
    // Robot 1's first 125 s, committed (testdata/README.md): every run below uses robot 1
    // for at most 120 s after the 0.2 s odometry delay, and gives the same summary.json
    // as on the full Dataset 6 (apart from timings and the whole-file drop counts).
    let data = vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s");
    let data = data.to_str().expect("a UTF-8 path");
    let dir = temp_dir("mrclam");
    for model in [
        "range-bearing",
        "bearing",
        "bearing-inverse-depth",
        "bearing-two-view-inverse-depth",
    ] {
        let out = dir.join(model);
        let o = bin()
            .args([
                "mrclam",
                data,
                "--robot",
                "1",
                "--model",
                model,
                "--duration",
                "120",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let (odo, est) = (
            s["ate_odometry_m"].as_f64().unwrap(),
            s["ate_estimate_m"].as_f64().unwrap(),
        );
        // Range–bearing beats odometry on this slice (0.15 m against 0.38 m). The two-view
        // bearing-only models do not (0.45 m), and the one-view inverse-depth model only
        // just does (0.37 m), so for those only the end-to-end path is checked.
        if model == "range-bearing" {
            assert!(est < odo, "{model}: estimate ATE {est} vs odometry {odo}");
        }
        // The model's own defaults reach the run when no option overrides them.
        let slam = &s["options"]["slam"];
        if model == "bearing-two-view-inverse-depth" {
            assert_eq!(slam["init"]["min_parallax_deg"], 5.0);
            assert_eq!(slam["update"]["iterations"], 3);
        } else {
            assert_eq!(slam["init"]["min_parallax_deg"], 10.0);
            assert_eq!(slam["update"]["iterations"], 1);
        }
        assert!(est.is_finite() && odo > 0.0);
        assert!(s["landmarks_mapped"].as_u64().unwrap() > 0);
        for f in [
            "truth.tum",
            "odometry.tum",
            "estimate.tum",
            "map.csv",
            "map.svg",
            "steps.csv",
        ] {
            assert!(out.join(f).is_file(), "{model}: {f}");
        }
    }
    // The standard-EKF switch reaches the filter and is recorded in the summary.
    let out = dir.join("standard");
    let o = bin()
        .args(["mrclam", data, "--robot", "1", "--duration", "30"])
        .args(["--jacobians", "standard", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["options"]["slam"]["jacobians"], "standard");
    // Bearing-only replays 16 later views by default; the flag overrides it.
    for (flag, expected) in [(None, 16), (Some("0"), 0)] {
        let out = dir.join(format!("replay_{expected}"));
        let mut cmd = bin();
        cmd.args(["mrclam", data, "--robot", "1", "--model", "bearing"])
            .args(["--duration", "120", "--out"])
            .arg(&out);
        if let Some(n) = flag {
            cmd.args(["--replay-views", n]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(
            s["options"]["slam"]["init"]["past_pose"]["replay_views"],
            expected
        );
        let replayed = s["observations_replayed"].as_u64().unwrap();
        assert_eq!(replayed > 0, expected > 0, "{replayed} replayed");
    }
    let o = bin()
        .args(["mrclam", data, "--jacobians", "fancy"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("fancy"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mrclam_options_file_and_flags_reach_the_summary() {
    // An options file sets the odometry corrections and a noise level; the flags given
    // override it field by field, and what is not overridden stays the file's.
    let data = vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s");
    let data = data.to_str().expect("a UTF-8 path");
    let dir = temp_dir("mrclam-options");
    let file = dir.join("options.toml");
    std::fs::write(
        &file,
        "sigma_bearing = 0.025\n[odometry]\ndelay_s = 0.1\nscale_v = 0.95\nscale_omega = 0.96\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = bin()
        .args([
            "mrclam",
            data,
            "--robot",
            "1",
            "--duration",
            "10",
            "--options",
        ])
        .arg(&file)
        .args(["--scale-v", "0.9", "--scale-omega", "0.97", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let options = &s["options"];
    assert_eq!(options["sigma_bearing"], 0.025);
    assert_eq!(options["odometry"]["delay_s"], 0.1);
    assert_eq!(options["odometry"]["scale_v"], 0.9);
    assert_eq!(options["odometry"]["scale_omega"], 0.97);
    assert_eq!(options["duration_s"], 10.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_mrclam_options_file_fails_with_one_line_naming_the_key() {
    // As for a scenario file (`bad_input_fails_with_one_line_naming_the_problem`).
    let data = vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s");
    let data = data.to_str().expect("a UTF-8 path");
    let dir = temp_dir("mrclam-bad-options");
    let file = dir.join("options.toml");
    std::fs::write(&file, "sigma_bering = 0.025\n").unwrap();
    let o = bin()
        .args(["mrclam", data, "--robot", "1", "--options"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(err.contains("sigma_bering"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // An endless options file is read up to its limit, then refused.
    if std::path::Path::new("/dev/zero").exists() {
        let o = bin()
            .args([
                "mrclam",
                data,
                "--robot",
                "1",
                "--options",
                "/dev/zero",
                "--out",
            ])
            .arg(dir.join("zero"))
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8(o.stderr).unwrap();
        assert!(err.contains("/dev/zero") && err.contains("limit"), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vslam generate-mrclam` writes the five files of robot 1 that `vslam mrclam` reads, and
/// an output path it cannot write is one error line naming it.
#[test]
fn generate_mrclam_writes_a_data_set_that_mrclam_runs() {
    let dir = temp_dir("generate-mrclam");
    let scenario = short_scenario(&dir);
    let data = dir.join("data");
    let out = bin()
        .args(["generate-mrclam", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = bin()
        .args(["mrclam"])
        .arg(&data)
        .args([
            "--robot",
            "1",
            "--odometry-delay",
            "0",
            "--scale-v",
            "1",
            "--scale-omega",
            "1",
        ])
        .arg("--out")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/summary.json")).unwrap())
            .unwrap();
    let (est, odo) = (
        summary["ate_estimate_m"].as_f64().unwrap(),
        summary["ate_odometry_m"].as_f64().unwrap(),
    );
    assert!(est < odo, "estimate {est} m against odometry {odo} m");
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let bad = bin()
        .args(["generate-mrclam", "--out"])
        .arg(file.join("sub"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("a-file"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
