//! `vslam sim`, `vslam montecarlo`, `vslam scenario`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use vslam::eval::{MonteCarloSummary, figures, write_json, write_run_outputs};
use vslam::simulation::SimInfo;
use vslam_sim::Scenario;

use super::progress::bar;

fn load(scenario: Option<&Path>) -> Result<Scenario> {
    match scenario {
        None => Ok(Scenario::default_scenario()),
        Some(p) => Scenario::load(p).with_context(|| format!("scenario {}", p.display())),
    }
}

/// `vslam sim`: one run, every output file, a short table; with `images` (or the
/// scenario's `[images]` table) from rendered images, with the front end's pictures.
pub fn run_sim(scenario: Option<&Path>, seed: Option<u64>, images: bool, out: &Path) -> Result<()> {
    let mut s = load(scenario)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    if images && s.images.is_none() {
        s.images = Some(vslam_sim::scenario::ImagesConfig::default());
    }
    let pb = bar(s.step_count() + 1, "sim");
    let (result, front_end) = if s.images.is_some() {
        let run = vslam::simulation::run_images(&s, |done| pb.set_position(done))?;
        write_overlays(out, &run.overlays)?;
        (run.result, Some(run.stats))
    } else {
        (
            vslam::simulation::run(&s, |done| pb.set_position(done))?,
            None,
        )
    };
    pb.finish_and_clear();
    write_run_outputs(
        out,
        &result,
        &SimInfo {
            seed: s.seed,
            front_end,
        },
    )
    .with_context(|| format!("writing the outputs to {}", out.display()))?;
    let m = &result.summary;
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
    for f in &m.faults {
        table += &format!(
            "  {} at {:.1} s: peak error {:.3} m, back within 2σ {}\n",
            f.kind,
            f.start_s,
            f.peak_error_m,
            f.recovered_after_s
                .map_or("never".to_owned(), |s| format!("{s:.1} s after"))
        );
    }
    if let Some(f) = &front_end {
        table += &format!(
            "  images: {:.1} corners and {:.1} matches per frame, {} matches accepted by the filter, {} wrong and {} unverified by geometry; {} landmarks within 10 cm, {} duplicates\n",
            f.corners as f64 / f.frames.max(1) as f64,
            f.matched as f64 / f.frames.max(1) as f64,
            m.matches_accepted,
            m.matches_wrong,
            m.observations.unverified_matches,
            m.landmarks_within_10cm,
            m.landmarks_duplicate,
        );
    }
    print!("{table}");
    Ok(())
}

/// Writes the front end's pictures as `frames/frame_NNNNNN.png` under `out`.
fn write_overlays(out: &Path, overlays: &[vslam_sim::Overlay]) -> Result<()> {
    if overlays.is_empty() {
        return Ok(());
    }
    let dir = out.join("frames");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for o in overlays {
        let path = dir.join(format!("frame_{:06}.png", o.index));
        o.image
            .save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// `vslam montecarlo`: K runs, NEES consistency figure and table.
pub fn run_montecarlo(
    scenario: Option<&Path>,
    runs: u64,
    first_seed: Option<u64>,
    out: &Path,
) -> Result<()> {
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let s = load(scenario)?;
    let first = first_seed.unwrap_or(s.seed);
    let pb = bar(runs, "runs");
    let mc = vslam::simulation::monte_carlo(&s, first, runs, |k| pb.set_position(k as u64))?;
    pb.finish_and_clear();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    figures::nees_svg(out.join("nees.svg"), &mc.times, &mc.nees)?;
    let summary = MonteCarloSummary::of(&mc);
    write_json(out.join("montecarlo.json"), &summary)?;
    let mut table = format!(
        "vslam montecarlo: {runs} runs from seed {first}, outputs in {}\n",
        out.display()
    );
    table += "  seed   ATE odo [m]  ATE est [m]  ratio  mean NEES\n";
    for r in &summary.per_run {
        table += &format!(
            "  {:>4}   {:>10.3}  {:>11.3}  {:>5.3}  {:>9}\n",
            r.seed,
            r.ate_odometry_m,
            r.ate_estimate_m,
            r.ratio,
            r.mean_nees.map_or("-".into(), |v| format!("{v:.2}"))
        );
    }
    table += &format!(
        "  mean NEES inside its 95 % band [{:.2}, {:.2}] on {} of {} steps; worst ATE ratio {:.3}; all faults recovered: {}\n",
        summary.nees_band_95[0],
        summary.nees_band_95[1],
        summary
            .nees_fraction_inside
            .map_or("-".into(), |f| format!("{:.1} %", 100.0 * f)),
        summary.nees_steps_counted,
        summary.worst_ate_ratio,
        summary.all_faults_recovered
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
