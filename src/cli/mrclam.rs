//! `vslam mrclam`: SLAM on the UTIAS MRCLAM dataset.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use vslam::eval::write_run_outputs;
use vslam::mrclam::{MrclamOptions, PlanarModel, run};
use vslam_datasets::Mrclam;
use vslam_map::{Association, Jacobians, PastPose, UpdateConfig};

use super::table::{opt_unit, per_step, reasons};
use super::{AssociationKind, ModelKind};

/// Arguments of `vslam mrclam`. Noise defaults are chosen from the data (see
/// `vslam::mrclam`).
#[derive(Debug, Args)]
pub struct MrclamArgs {
    /// The dataset directory (holding RobotK_Odometry.dat etc.).
    pub dir: PathBuf,
    /// Every option as a TOML file (the fields of `vslam::mrclam::MrclamOptions`, its
    /// `[slam]` table the pipeline's configuration); the flags below override it.
    /// Default: the defaults of `--model`.
    #[arg(long, value_name = "FILE")]
    pub options: Option<PathBuf>,
    /// Robot number 1–5.
    #[arg(long, default_value_t = 1)]
    pub robot: u8,
    /// Sensor model (default: range-bearing, or the options file's).
    #[arg(long, value_enum)]
    pub model: Option<ModelKind>,
    /// Data association (default: known, by barcode).
    #[arg(long, value_enum)]
    pub association: Option<AssociationKind>,
    /// Only the first SECONDS of the run (from the first delayed odometry stamp).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Range noise σ \[m\] (default 0.15).
    #[arg(long)]
    pub sigma_range: Option<f64>,
    /// The part of the range σ that grows with range: σ_r² = σ_range² + (FRACTION·r)²
    /// (default 0).
    #[arg(long, value_name = "FRACTION")]
    pub range_fraction: Option<f64>,
    /// Bearing noise σ \[rad\] (default 0.02).
    #[arg(long)]
    pub sigma_bearing: Option<f64>,
    /// Odometry time-stamp delay \[s\] (default 0.2, measured on Dataset 6; 0 for data
    /// without that delay).
    #[arg(long)]
    pub odometry_delay: Option<f64>,
    /// Scale of the reported forward velocity, true / reported (default 0.93, measured on
    /// Dataset 6; 1 for data without that error).
    #[arg(long)]
    pub scale_v: Option<f64>,
    /// Scale of the reported turn rate, true / reported (default 0.94, measured on
    /// Dataset 6; 1 for data without that error).
    #[arg(long)]
    pub scale_omega: Option<f64>,
    /// χ² gate probability (default 0.99999).
    #[arg(long)]
    pub gate: Option<f64>,
    /// Minimum parallax of a two-view initialization \[deg\] (default: 5 for
    /// bearing-two-view-inverse-depth, 10 for bearing).
    #[arg(long)]
    pub parallax: Option<f64>,
    /// Prior inverse depth of a new inverse-depth landmark \[1/m\] (default 0.4).
    #[arg(long)]
    pub rho_prior: Option<f64>,
    /// Prior σ of the inverse depth \[1/m\] (default 0.4).
    #[arg(long)]
    pub sigma_rho: Option<f64>,
    /// Linearizations per update (1: plain EKF; more: iterated EKF; default: 3 for
    /// bearing-two-view-inverse-depth, 1 otherwise).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Observation Jacobians (default: observability-constrained).
    #[arg(long, value_enum)]
    pub jacobians: Option<JacobianKind>,
    /// Drop a landmark after N consecutive gated observations, to map it again (0: never;
    /// default: 5 for bearing-only, never for range–bearing).
    #[arg(long, value_name = "N")]
    pub drop_after_gated: Option<u32>,
    /// Later sightings of a not-yet-mapped feature kept (each with a clone of its pose) and
    /// applied once its landmark is initialized (0: none; default: 16 for the two-view
    /// bearing-only models).
    #[arg(long, value_name = "N")]
    pub replay_views: Option<usize>,
    /// Learn the odometry's scales and turn-rate bias in the filter (the robot state
    /// carries s_v, s_ω, b_ω with the default prior and random walk, unless the options
    /// file has a `[calibration]` table); pair it with `--scale-v 1 --scale-omega 1` so
    /// that no fitted scale is applied.
    #[arg(long)]
    pub calibrate: bool,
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

/// The options of a run: the options file's (or the model's defaults), then every flag
/// given.
pub fn options(args: &MrclamArgs) -> Result<MrclamOptions> {
    let model = args.model.map(|m| match m {
        ModelKind::RangeBearing => PlanarModel::RangeBearing,
        ModelKind::Bearing => PlanarModel::Bearing,
        ModelKind::BearingInverseDepth => PlanarModel::BearingInverseDepth,
        ModelKind::BearingTwoViewInverseDepth => PlanarModel::BearingTwoViewInverseDepth,
    });
    let mut o = match &args.options {
        Some(path) => {
            // An options file is a few lines of TOML: read at most the scenario files'
            // limit (an endless file such as /dev/zero is an error, not an abort).
            use std::io::Read;
            let limit = vslam::sim::scenario::MAX_SCENARIO_BYTES;
            let mut bytes = Vec::new();
            std::fs::File::open(path)
                .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
                .with_context(|| format!("reading {}", path.display()))?;
            if bytes.len() as u64 > limit {
                anyhow::bail!(
                    "reading {}: larger than the limit of {limit} bytes",
                    path.display()
                );
            }
            let text =
                String::from_utf8(bytes).with_context(|| format!("reading {}", path.display()))?;
            MrclamOptions::from_toml_str(&text, &path.display().to_string(), model)?
        }
        None => MrclamOptions::for_model(model.unwrap_or_default()),
    };
    let set = |slot: &mut f64, v: Option<f64>| {
        if let Some(v) = v {
            *slot = v;
        }
    };
    set(&mut o.sigma_range, args.sigma_range);
    set(&mut o.range_fraction, args.range_fraction);
    set(&mut o.sigma_bearing, args.sigma_bearing);
    set(&mut o.rho_prior, args.rho_prior);
    set(&mut o.sigma_rho, args.sigma_rho);
    set(&mut o.odometry.delay_s, args.odometry_delay);
    set(&mut o.odometry.scale_v, args.scale_v);
    set(&mut o.odometry.scale_omega, args.scale_omega);
    set(&mut o.slam.gate_probability, args.gate);
    set(&mut o.slam.init.min_parallax_deg, args.parallax);
    if args.duration.is_some() {
        o.duration_s = args.duration;
    }
    if args.calibrate && o.calibration.is_none() {
        o.calibration = Some(Default::default());
    }
    if let Some(a) = args.association {
        o.slam.association = match a {
            AssociationKind::Known => Association::Known,
            AssociationKind::Nearest => Association::NearestNeighbour,
        };
    }
    if let Some(k) = args.iterations {
        o.slam.update = match o.slam.update {
            UpdateConfig::Block { joseph, .. } => UpdateConfig::Block {
                iterations: std::num::NonZeroUsize::new(k)
                    .context("--iterations must be at least 1")?,
                joseph,
            },
            UpdateConfig::Sequential { .. } => {
                anyhow::bail!(
                    "--iterations needs the block update (the options file asks for the sequential one)"
                )
            }
        };
    }
    if let Some(j) = args.jacobians {
        o.slam.jacobians = match j {
            JacobianKind::ObservabilityConstrained => Jacobians::ObservabilityConstrained,
            JacobianKind::Standard => Jacobians::Standard,
        };
    }
    if let Some(n) = args.drop_after_gated {
        o.slam.retire.drop_after_gated = std::num::NonZeroU32::new(n);
    }
    if let Some(k) = args.replay_views {
        o.slam.init.past_pose = match o.slam.init.past_pose {
            PastPose::Cloned { .. } => PastPose::Cloned { replay_views: k },
            PastPose::Seed if k == 0 => PastPose::Seed,
            PastPose::Seed => anyhow::bail!(
                "--replay-views needs cloned past poses (the options file asks for the seed form)"
            ),
        };
    }
    Ok(o)
}

/// Runs the command.
pub fn run_cli(args: &MrclamArgs) -> Result<()> {
    let options = options(args)?;
    let robot = Mrclam::load(&args.dir, args.robot)
        .with_context(|| format!("loading robot {} from {}", args.robot, args.dir.display()))?;
    let run = run(&robot, &options)?;
    write_run_outputs(&args.out, &run.result, &run.info)
        .with_context(|| format!("writing the outputs to {}", args.out.display()))?;
    let s = &run.result.summary;
    let f = |v: Option<f64>| opt_unit(v, 3, "m");
    print!(
        "vslam mrclam: robot {}, {} model, {} association, {} steps, outputs in {}\n  ATE odometry {}, estimate {}, aligned estimate {}; final error {} / {}\n  landmarks {} / {} mapped, RMSE {}; {}\n{}",
        args.robot,
        run.info.model,
        run.info.association,
        s.steps,
        args.out.display(),
        f(Some(s.ate_odometry_m)),
        f(Some(s.ate_estimate_m)),
        f(s.ate_aligned_estimate_m),
        f(Some(s.final_error_odometry_m)),
        f(Some(s.final_error_estimate_m)),
        s.landmarks_mapped,
        s.landmarks_true,
        f(s.landmark_rmse_m),
        per_step(s.ms_per_step, s.cpu_ms_per_step),
        reasons("", &s.undefined),
    );
    if let Some(c) = &run.info.calibration {
        let show = |name: &str, v: &vslam::mrclam::Estimate| {
            format!("{name} {:.4} ± {:.4}", v.estimate, v.sigma)
        };
        println!(
            "  odometry calibration learned (of the corrected odometry): {}, {}, {}",
            show("s_v", &c.scale_v),
            show("s_ω", &c.scale_omega),
            show("b_ω [rad/s]", &c.bias_omega)
        );
    }
    Ok(())
}
