//! `vslam mrclam`: SLAM on the UTIAS MRCLAM dataset.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use vslam::mrclam::{MrclamOptions, PlanarModel, run};
use vslam_datasets::Mrclam;
use vslam_map::Association;
use vslam_sim::output::write_run_outputs;

use super::sim::write_json;
use super::{AssociationKind, ModelKind};

/// Arguments of `vslam mrclam`. Noise defaults are chosen from the data (see
/// `vslam::mrclam`).
#[derive(Debug, Args)]
pub struct MrclamArgs {
    /// The dataset directory (holding RobotK_Odometry.dat etc.).
    pub dir: PathBuf,
    /// Robot number 1–5.
    #[arg(long, default_value_t = 1)]
    pub robot: u8,
    /// Sensor model.
    #[arg(long, value_enum, default_value_t = ModelKind::RangeBearing)]
    pub model: ModelKind,
    /// Data association.
    #[arg(long, value_enum, default_value_t = AssociationKind::Known)]
    pub association: AssociationKind,
    /// Only the first SECONDS of the run (from the first delayed odometry stamp).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Range noise σ \[m\].
    #[arg(long, default_value_t = MrclamOptions::default().sigma_range)]
    pub sigma_range: f64,
    /// The part of the range σ that grows with range: σ_r² = σ_range² + (FRACTION·r)².
    #[arg(long, value_name = "FRACTION", default_value_t = MrclamOptions::default().range_fraction)]
    pub range_fraction: f64,
    /// Bearing noise σ \[rad\].
    #[arg(long, default_value_t = MrclamOptions::default().sigma_bearing)]
    pub sigma_bearing: f64,
    /// Odometry time-stamp delay \[s\].
    #[arg(long, default_value_t = MrclamOptions::default().odometry_delay_s)]
    pub odometry_delay: f64,
    /// χ² gate probability.
    #[arg(long, default_value_t = MrclamOptions::default().gate_probability)]
    pub gate: f64,
    /// Minimum parallax of a two-view initialization \[deg\] (default: 5 for
    /// bearing-two-view-inverse-depth, 10 for bearing).
    #[arg(long)]
    pub parallax: Option<f64>,
    /// Prior inverse depth of a new inverse-depth landmark \[1/m\].
    #[arg(long, default_value_t = MrclamOptions::default().rho_prior)]
    pub rho_prior: f64,
    /// Prior σ of the inverse depth \[1/m\].
    #[arg(long, default_value_t = MrclamOptions::default().sigma_rho)]
    pub sigma_rho: f64,
    /// Linearizations per update (1: plain EKF; more: iterated EKF; default: 3 for
    /// bearing-two-view-inverse-depth, 1 otherwise).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Observation Jacobians: observability-constrained (default) or the standard EKF's.
    #[arg(long, value_enum, default_value_t = JacobianKind::ObservabilityConstrained)]
    pub jacobians: JacobianKind,
    /// Drop a landmark after N consecutive gated observations, to map it again (0: never;
    /// default: 5 for bearing-only, never for range–bearing).
    #[arg(long, value_name = "N")]
    pub drop_after_gated: Option<u32>,
    /// Later sightings of a not-yet-mapped feature kept (each with a clone of its pose) and
    /// applied once its landmark is initialized (0: none; default: 16 for the two-view
    /// bearing-only models).
    #[arg(long, value_name = "N")]
    pub replay_views: Option<usize>,
    /// Output directory.
    #[arg(long, default_value = "out/mrclam")]
    pub out: PathBuf,
}

/// Which observation Jacobians the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum JacobianKind {
    /// Projected so that they are blind to the unobservable world translation and rotation
    /// (OC-EKF, Huang et al. 2010).
    ObservabilityConstrained,
    /// The plain EKF's, at the current estimate.
    Standard,
}

/// Runs the command.
pub fn run_cli(args: &MrclamArgs) -> Result<()> {
    let robot = Mrclam::load(&args.dir, args.robot)
        .with_context(|| format!("loading robot {} from {}", args.robot, args.dir.display()))?;
    let model = match args.model {
        ModelKind::RangeBearing => PlanarModel::RangeBearing,
        ModelKind::Bearing => PlanarModel::Bearing,
        ModelKind::BearingInverseDepth => PlanarModel::BearingInverseDepth,
        ModelKind::BearingTwoViewInverseDepth => PlanarModel::BearingTwoViewInverseDepth,
    };
    let base = MrclamOptions::for_model(model);
    let options = MrclamOptions {
        association: match args.association {
            AssociationKind::Known => Association::Known,
            AssociationKind::Nearest => Association::NearestNeighbour,
        },
        sigma_range: args.sigma_range,
        sigma_bearing: args.sigma_bearing,
        odometry_delay_s: args.odometry_delay,
        gate_probability: args.gate,
        parallax_deg: args.parallax.unwrap_or(base.parallax_deg),
        rho_prior: args.rho_prior,
        sigma_rho: args.sigma_rho,
        duration_s: args.duration,
        iterations: args.iterations.unwrap_or(base.iterations),
        range_fraction: args.range_fraction,
        drop_after_gated: match args.drop_after_gated {
            Some(0) => None,
            Some(n) => Some(n),
            None => base.drop_after_gated,
        },
        replay_views: args.replay_views.unwrap_or(base.replay_views),
        observability_constrained: args.jacobians == JacobianKind::ObservabilityConstrained,
        ..base
    };
    let result = run(&robot, &options)?;
    write_run_outputs(
        &args.out,
        &result.records,
        &result.landmarks,
        &result.world,
        &[],
    )?;
    write_json(&args.out.join("summary.json"), &result.summary)?;
    let s = &result.summary;
    let f = |k: &str| s[k].as_f64().map_or("-".to_owned(), |v| format!("{v:.3}"));
    print!(
        "vslam mrclam: robot {}, {} model, {} association, {} steps, outputs in {}\n  ATE odometry {} m, estimate {} m, aligned estimate {} m; final error {} / {} m\n  landmarks {} / {} mapped, RMSE {} m; {} ms/step\n",
        args.robot,
        s["model"].as_str().unwrap_or("?"),
        s["association"].as_str().unwrap_or("?"),
        result.steps,
        args.out.display(),
        f("ate_odometry_m"),
        f("ate_estimate_m"),
        f("ate_aligned_estimate_m"),
        f("final_error_odometry_m"),
        f("final_error_estimate_m"),
        s["landmarks_mapped"],
        s["landmarks_true"],
        f("landmark_rmse_m"),
        f("ms_per_step"),
    );
    Ok(())
}
