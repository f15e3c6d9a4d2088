//! `vslam sim`, `vslam montecarlo`, `vslam scenario`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use vslam::eval::{MonteCarloSummary, figures, write_json, write_run_outputs};
use vslam::simulation::SimInfo;
use vslam_sim::Scenario;

use vslam_sim::scenario::LandmarkModel;

use super::progress::bar;
use super::table::{UNDEFINED, num, opt, opt_unit, per_step, reasons};
use super::{LandmarkModelArg, ScenarioArgs};

fn load(which: &ScenarioArgs) -> Result<Scenario> {
    let mut s = match (&which.scenario, &which.family) {
        (Some(p), _) => Scenario::load(p).with_context(|| format!("scenario {}", p.display()))?,
        (None, Some(name)) => Scenario::family(name)?,
        (None, None) => Scenario::default_scenario(),
    };
    if let Some(model) = which.landmark_model {
        s.landmark_model = match model {
            LandmarkModelArg::Point => LandmarkModel::Point,
            LandmarkModelArg::InverseDepth => LandmarkModel::InverseDepth,
        };
        // The map's size limit depends on the model.
        s.validate().context("--landmark-model")?;
    }
    Ok(s)
}

/// `vslam sim`: one run, every output file, a short table; with `images` (or the
/// scenario's `[images]` table) from rendered images, with the front end's pictures.
pub fn run_sim(scenario: &ScenarioArgs, seed: Option<u64>, images: bool, out: &Path) -> Result<()> {
    let mut s = load(scenario)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    if images && s.images.is_none() {
        s.images = Some(vslam_sim::scenario::ImagesConfig::default());
    }
    let pb = bar(s.step_count() + 1, "sim");
    let (result, front_end, calibration) = if s.images.is_some() {
        let run = vslam::simulation::run_images(&s, |done| pb.set_position(done))?;
        write_overlays(out, &run.overlays)?;
        (run.result, Some(run.stats), run.calibration)
    } else {
        let run = vslam::simulation::run_calibrated(&s, |done| pb.set_position(done))?;
        (run.result, None, run.calibration)
    };
    pb.finish_and_clear();
    write_run_outputs(
        out,
        &result,
        &SimInfo {
            seed: s.seed,
            front_end,
            calibration,
            landmark_model: s.landmark_model,
        },
    )
    .with_context(|| format!("writing the outputs to {}", out.display()))?;
    let m = &result.summary;
    let mut table = String::new();
    table += &format!(
        "vslam sim: seed {}, {} steps, outputs in {}\n",
        s.seed,
        m.steps,
        out.display()
    );
    table += "                      odometry   estimate\n";
    table += &format!(
        "  ATE [m]             {:>8}   {:>8}\n",
        num(m.ate_odometry_m, 3),
        num(m.ate_estimate_m, 3)
    );
    table += &format!(
        "  final error [m]     {:>8}   {:>8}\n",
        num(m.final_error_odometry_m, 3),
        num(m.final_error_estimate_m, 3)
    );
    table += &format!(
        "  heading RMSE [deg]  {:>8}   {:>8}\n",
        num(m.heading_rmse_odometry_deg, 2),
        num(m.heading_rmse_estimate_deg, 2)
    );
    table += &format!(
        "  landmarks {} / {} mapped, RMSE {}; mean NEES {}, mean NIS/dof {}; {}\n",
        m.landmarks_mapped,
        m.landmarks_true,
        opt_unit(m.landmark_rmse_m, 3, "m"),
        opt(m.mean_nees, 3),
        opt(m.mean_nis_per_dof, 3),
        per_step(m.ms_per_step, m.cpu_ms_per_step)
    );
    for f in &m.faults {
        table += &format!(
            "  {} at {:.1} s: peak error {}, back within 2σ {}\n",
            f.kind,
            f.start_s,
            opt_unit(Some(f.peak_error_m), 3, "m"),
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
    if let Some(c) = &calibration {
        let show = |name: &str, v: &vslam::simulation::LearnedValue| {
            format!(
                "{name} {:.4} ± {:.4} (true {})",
                v.estimate, v.sigma, v.truth
            )
        };
        table += &format!(
            "  odometry calibration learned: {}, {}, {}\n",
            show("s_v", &c.scale_v),
            show("s_ω", &c.scale_omega),
            show("b_ω [rad/s]", &c.bias_omega)
        );
    }
    table += &reasons("", &m.undefined);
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
    scenario: &ScenarioArgs,
    runs: u64,
    first_seed: Option<u64>,
    out: &Path,
) -> Result<()> {
    let s = load(scenario)?;
    let first = first_seed.unwrap_or(s.seed);
    let pb = bar(runs, "runs");
    let vslam::simulation::CalibratedMonteCarlo {
        result: mc,
        calibration,
    } = vslam::simulation::monte_carlo_calibrated(&s, first, runs, |k| pb.set_position(k as u64))?;
    pb.finish_and_clear();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    figures::nees_svg(out.join("nees.svg"), &mc.times, &mc.nees)?;
    let summary = MonteCarloSummary::of(&mc, "image point (u, v)");
    write_json(out.join("montecarlo.json"), &summary)?;
    let mut table = format!(
        "vslam montecarlo: {runs} runs from seed {first}, outputs in {}\n",
        out.display()
    );
    table += "  seed   ATE odo [m]  ATE est [m]      ratio  mean NEES  NIS/dof\n";
    for r in &summary.per_run {
        table += &format!(
            "  {:>4}   {:>10}  {:>11}  {:>9}  {:>9}  {:>7}\n",
            r.seed,
            num(r.ate_odometry_m, 3),
            num(r.ate_estimate_m, 3),
            opt(r.ratio, 3),
            opt(r.mean_nees, 2),
            opt(r.mean_nis_per_dof, 3)
        );
    }
    table += &format!(
        "  mean NEES inside its 95 % band [{:.2}, {:.2}] {}; worst ATE ratio {}; all faults recovered: {}\n",
        summary.nees_band_95[0],
        summary.nees_band_95[1],
        summary.nees_fraction_inside.map_or_else(
            || format!("{UNDEFINED} (no step counted)"),
            |f| format!(
                "on {} % of {} steps",
                num(100.0 * f, 1),
                summary.nees_steps_counted
            )
        ),
        opt(summary.worst_ate_ratio, 3),
        summary.all_faults_recovered
    );
    let nis = &summary.nis;
    table += &format!(
        "  worst run's mean NEES {} (3 dof); NIS of the {} updates ({}): {} inside its 95 % band, {} above, NIS/dof {}\n",
        opt(summary.worst_mean_nees, 2),
        nis.updates,
        summary.observation_type,
        opt_unit(nis.fraction_inside.map(|f| 100.0 * f), 1, "%"),
        opt_unit(nis.fraction_above.map(|f| 100.0 * f), 1, "%"),
        opt(nis.mean_nis_per_dof, 3)
    );
    table += &format!(
        "  faults back within 2σ within 10 s: {} of {}\n",
        summary.faults_recovered_within_10s, summary.faults
    );
    if !calibration.is_empty() {
        table += &calibration_lines(&summary, &calibration);
        let per_run: Vec<_> = mc
            .seeds
            .iter()
            .zip(&calibration)
            .map(|(seed, c)| serde_json::json!({ "seed": seed, "calibration": c }))
            .collect();
        write_json(out.join("calibration.json"), &per_run)?;
    }
    for r in &summary.per_run {
        table += &reasons(&format!("seed {}: ", r.seed), &r.undefined);
    }
    table += &reasons("", &summary.undefined);
    print!("{table}");
    Ok(())
}

/// `vslam scenario --default`.
pub fn print_scenario(default: bool, family: Option<&str>) -> Result<()> {
    match family {
        Some(name) => {
            let about = vslam_sim::scenario::Family::named(name)?.about;
            let text = Scenario::family_toml(name)?;
            print!("# vslam scenario family `{name}`: {about}.\n{text}");
        }
        None if default => print!("{}", Scenario::default_toml()),
        None => bail!("nothing to print: use `vslam scenario --default` or `--family NAME`"),
    }
    Ok(())
}

/// `vslam generate-mrclam`: the scenario as an MRCLAM-format data set.
pub fn generate_mrclam(scenario: &ScenarioArgs, seed: Option<u64>, out: &Path) -> Result<()> {
    if scenario.landmark_model.is_some() {
        bail!(
            "--landmark-model chooses the filter's landmarks for vslam sim and vslam montecarlo; \
             generate-mrclam writes data, not an estimate"
        );
    }
    let mut s = load(scenario)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    let sensor = vslam::mrclam_gen::GeneratorSensor::default();
    let made = vslam::mrclam_gen::generate(&s, &sensor, out)?;
    println!(
        "vslam generate-mrclam: {} landmarks, {:.0} m of path in {:.0} s, {} odometry rows, {} measurements, written to {}",
        made.landmarks,
        made.path_length_m,
        made.duration_s,
        made.odometry_rows,
        made.measurements,
        out.display()
    );
    Ok(())
}

/// The Monte Carlo's calibration lines: how often the learned scales end within 2σ of the
/// truth, and the median ATE ratio to the odometry.
fn calibration_lines(
    summary: &vslam::eval::MonteCarloSummary,
    calibration: &[vslam::simulation::LearnedCalibration],
) -> String {
    let n = calibration.len();
    let within =
        |f: fn(&vslam::simulation::LearnedCalibration) -> vslam::simulation::LearnedValue| {
            calibration.iter().filter(|c| f(c).within(2.0)).count()
        };
    let mut ratios: Vec<f64> = summary.per_run.iter().filter_map(|r| r.ratio).collect();
    ratios.sort_by(f64::total_cmp);
    let m = ratios.len();
    let median = (m > 0).then(|| 0.5 * (ratios[(m - 1) / 2] + ratios[m / 2]));
    format!(
        "  odometry calibration (calibration.json): s_v within 2σ of the truth in {} of {n} runs, s_ω in {} of {n}; median ATE ratio {}\n",
        within(|c| c.scale_v),
        within(|c| c.scale_omega),
        opt(median, 3)
    )
}
