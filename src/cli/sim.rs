//! `vslam sim`, `vslam montecarlo`, `vslam scenario`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use vslam_sim::{Scenario, figures, monte_carlo, output::write_run_outputs, run};

use super::progress::bar;

fn load(scenario: Option<&Path>) -> Result<Scenario> {
    match scenario {
        None => Ok(Scenario::default_scenario()),
        Some(p) => Scenario::load(p).with_context(|| format!("scenario {}", p.display())),
    }
}

/// Writes `value` as pretty JSON.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

/// `vslam sim`: one run, every output file, a short table.
pub fn run_sim(scenario: Option<&Path>, seed: Option<u64>, out: &Path) -> Result<()> {
    let mut s = load(scenario)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    let pb = bar(s.step_count() + 1, "sim");
    let result = run(&s, |done, _| pb.set_position(done))?;
    pb.finish_and_clear();
    let outputs = write_run_outputs(
        out,
        &result.records,
        &result.landmarks,
        &result.world,
        &result.events,
    )?;
    // summary.json also records how the estimate recovered from each fault.
    let mut summary = serde_json::to_value(&outputs.summary)?;
    summary["seed"] = s.seed.into();
    summary["faults"] = serde_json::to_value(&result.recoveries)?;
    summary["fault_detections_s"] = serde_json::to_value(&result.fault_detections)?;
    write_json(&out.join("summary.json"), &summary)?;
    let m = &outputs.summary;
    let opt = |x: Option<f64>| x.map_or("-".to_owned(), |v| format!("{v:.3}"));
    let mut table = String::new();
    table += &format!(
        "vslam sim: seed {}, {} steps, outputs in {}\n",
        s.seed,
        m.steps,
        out.display()
    );
    table += "                      odometry   estimate\n";
    table += &format!(
        "  ATE [m]             {:>8.3}   {:>8.3}\n",
        m.ate_odometry_m, m.ate_estimate_m
    );
    table += &format!(
        "  final error [m]     {:>8.3}   {:>8.3}\n",
        m.final_error_odometry_m, m.final_error_estimate_m
    );
    table += &format!(
        "  heading RMSE [deg]  {:>8.2}   {:>8.2}\n",
        m.heading_rmse_odometry_deg, m.heading_rmse_estimate_deg
    );
    table += &format!(
        "  landmarks {} / {} mapped, RMSE {} m; mean NEES {}, mean NIS/dof {}; {:.3} ms/step\n",
        m.landmarks_mapped,
        m.landmarks_true,
        opt(m.landmark_rmse_m),
        opt(m.mean_nees),
        opt(m.mean_nis_per_dof),
        m.ms_per_step
    );
    for f in &result.recoveries {
        table += &format!(
            "  {} at {:.1} s: peak error {:.3} m, back within 2σ {}\n",
            f.kind,
            f.start_s,
            f.peak_error_m,
            f.recovered_after_s
                .map_or("never".to_owned(), |s| format!("{s:.1} s after"))
        );
    }
    print!("{table}");
    Ok(())
}

/// `vslam montecarlo`: K runs, NEES consistency figure and table.
pub fn run_montecarlo(scenario: Option<&Path>, runs: usize, out: &Path) -> Result<()> {
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let s = load(scenario)?;
    let pb = bar(runs as u64, "runs");
    let mc = monte_carlo(&s, runs, |k, _| pb.set_position(k as u64))?;
    pb.finish_and_clear();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    figures::nees_svg(out.join("nees.svg"), &mc.times, &mc.nees)?;
    let per_run: Vec<serde_json::Value> = mc
        .seeds
        .iter()
        .zip(&mc.summaries)
        .zip(&mc.recoveries)
        .map(|((seed, sm), rec)| {
            serde_json::json!({
                "seed": seed,
                "ate_odometry_m": sm.ate_odometry_m,
                "ate_estimate_m": sm.ate_estimate_m,
                "ratio": sm.ate_estimate_m / sm.ate_odometry_m,
                "final_error_estimate_m": sm.final_error_estimate_m,
                "mean_nees": sm.mean_nees,
                "landmarks_mapped": sm.landmarks_mapped,
                "ms_per_step": sm.ms_per_step,
                "faults": rec,
            })
        })
        .collect();
    let worst_ratio = mc
        .summaries
        .iter()
        .map(|m| m.ate_estimate_m / m.ate_odometry_m)
        .fold(0.0, f64::max);
    let all_recovered = mc
        .recoveries
        .iter()
        .flatten()
        .all(|r| r.recovered_after_s.is_some());
    let summary = serde_json::json!({
        "runs": runs,
        "nees_band_95": [mc.nees.band.lower, mc.nees.band.upper],
        "nees_fraction_inside": mc.nees.fraction_inside,
        "nees_steps_counted": mc.nees.steps_counted,
        "worst_ate_ratio": worst_ratio,
        "all_faults_recovered": all_recovered,
        "per_run": per_run,
    });
    write_json(&out.join("montecarlo.json"), &summary)?;
    let mut table = format!(
        "vslam montecarlo: {runs} runs from seed {}, outputs in {}\n",
        s.seed,
        out.display()
    );
    table += "  seed   ATE odo [m]  ATE est [m]  ratio  mean NEES\n";
    for (seed, m) in mc.seeds.iter().zip(&mc.summaries) {
        table += &format!(
            "  {:>4}   {:>10.3}  {:>11.3}  {:>5.3}  {:>9}\n",
            seed,
            m.ate_odometry_m,
            m.ate_estimate_m,
            m.ate_estimate_m / m.ate_odometry_m,
            m.mean_nees.map_or("-".into(), |v| format!("{v:.2}"))
        );
    }
    table += &format!(
        "  mean NEES inside its 95 % band [{:.2}, {:.2}] on {} of {} steps; worst ATE ratio {:.3}; all faults recovered: {}\n",
        mc.nees.band.lower,
        mc.nees.band.upper,
        mc.nees
            .fraction_inside
            .map_or("-".into(), |f| format!("{:.1} %", 100.0 * f)),
        mc.nees.steps_counted,
        worst_ratio,
        all_recovered
    );
    print!("{table}");
    Ok(())
}

/// `vslam scenario --default`.
pub fn print_scenario(default: bool) -> Result<()> {
    if !default {
        bail!("nothing to print: use `vslam scenario --default`");
    }
    print!("{}", Scenario::default_toml());
    Ok(())
}
