//! Command-line interface (clap): argument parsing and dispatch.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};

mod images;
mod mrclam;
mod progress;
mod sim;
mod table;

/// EKF visual SLAM with a pan–tilt camera: simulation, Monte Carlo, real data.
#[derive(Debug, Parser)]
#[command(name = "vslam", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// Which scenario a simulation runs: a file, a named family, or the embedded default.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ScenarioArgs {
    /// Scenario TOML file (default: the embedded default scenario).
    #[arg(long, conflicts_with = "family")]
    scenario: Option<PathBuf>,
    /// A scenario family by name: default, fixed, active, corridor, sparse_loop, dense,
    /// dense_bounded (`vslam scenario --family NAME` prints it).
    #[arg(long, value_name = "NAME")]
    family: Option<String>,
    /// Override the scenario's `landmark_model`: how the filter represents a landmark
    /// (`sim` and `montecarlo`).
    #[arg(long, value_enum, value_name = "MODEL")]
    landmark_model: Option<LandmarkModelArg>,
}

/// The scenario's `landmark_model` on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LandmarkModelArg {
    /// A Euclidean 3-D point (the default scenario's).
    Point,
    /// An inverse-depth point (anchor, azimuth, elevation, inverse depth).
    InverseDepth,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run SLAM on a simulated scenario and write the outputs.
    Sim {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Run from rendered camera images through the image front end (as the
        /// scenario's `[images]` table does; its defaults when it has none).
        #[arg(long)]
        images: bool,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Run a scenario over K seeds and report the Monte Carlo NEES consistency.
    Montecarlo {
        /// Number of runs (seeds FIRST, FIRST+1, …), from 1 to 10000 (the library's
        /// limit, `vslam::eval::MAX_MONTE_CARLO_RUNS`; a run of the default scenario
        /// takes about a second).
        #[arg(
            long,
            default_value_t = 20,
            value_parser = clap::value_parser!(u64).range(1..=MAX_RUNS)
        )]
        runs: u64,
        /// The first seed (default: the scenario's).
        #[arg(long, value_name = "FIRST")]
        first_seed: Option<u64>,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Output directory.
        #[arg(long, default_value = "out/montecarlo")]
        out: PathBuf,
    },
    /// Print a scenario file.
    Scenario {
        /// Print the embedded default scenario (to copy and edit).
        #[arg(long, conflicts_with = "family")]
        default: bool,
        /// Print a scenario family as a complete scenario (without comments).
        #[arg(long, value_name = "NAME")]
        family: Option<String>,
    },
    /// Run SLAM on the UTIAS MRCLAM dataset (range–bearing or bearing-only).
    Mrclam(Box<mrclam::MrclamArgs>),
    /// Write a scenario's world, true path and odometry, seen by a range–bearing sensor,
    /// as an MRCLAM-format data set for robot 1 (`vslam mrclam OUT --robot 1` runs it).
    GenerateMrclam {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory.
        #[arg(long, default_value = "out/generated-mrclam")]
        out: PathBuf,
    },
    /// Run SLAM from the images of a KITTI excerpt sequence (odometry made from its ground
    /// truth plus seeded noise; camera fixed).
    Kitti {
        /// The sequence folder (calib.txt, poses.txt, image_l/).
        dir: PathBuf,
        /// Seed of the odometry noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Follow features by Lucas–Kanade (`vslam::images::kitti_lk_front_end`; measured,
        /// not the default).
        #[arg(long)]
        lk: bool,
        /// Euclidean landmarks with a 5° minimum parallax, as before 2026-12-18 (measured,
        /// not the default: inverse-depth points with 2°).
        #[arg(long)]
        euclidean: bool,
        /// Output directory.
        #[arg(long, default_value = "out/kitti")]
        out: PathBuf,
    },
    /// Run SLAM from a folder of images with pan–tilt, odometry and camera files (see the
    /// README for the layout).
    Images {
        /// The folder.
        dir: PathBuf,
        /// Skip a frame whose image is missing, truncated or of the wrong size (counted
        /// in summary.json) instead of stopping.
        #[arg(long)]
        skip_bad_frames: bool,
        /// Output directory.
        #[arg(long, default_value = "out/images")]
        out: PathBuf,
    },
}

/// The most `--runs` accepted: the library's limit.
const MAX_RUNS: u64 = vslam::eval::MAX_MONTE_CARLO_RUNS as u64;

/// Sensor model for real data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelKind {
    /// Range and bearing, single-view initialization.
    RangeBearing,
    /// Bearing only, two-view initialization into Euclidean points.
    Bearing,
    /// Bearing only over inverse-depth landmarks, one-view initialization.
    BearingInverseDepth,
    /// Bearing only, two-view initialization into inverse-depth landmarks (meets the
    /// MRCLAM bearing-only targets).
    BearingTwoViewInverseDepth,
}

/// Association for real data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AssociationKind {
    /// By barcode.
    Known,
    /// Nearest neighbour under the Mahalanobis gate (barcodes ignored for matching).
    Nearest,
}

/// Parses the command line and runs it.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => sim::run_sim(&ScenarioArgs::default(), None, false, &PathBuf::from("out")),
        Some(Command::Sim {
            scenario,
            seed,
            images,
            out,
        }) => sim::run_sim(&scenario, seed, images, &out),
        Some(Command::Montecarlo {
            runs,
            first_seed,
            scenario,
            out,
        }) => sim::run_montecarlo(&scenario, runs, first_seed, &out),
        Some(Command::Scenario { default, family }) => {
            sim::print_scenario(default, family.as_deref())
        }
        Some(Command::Mrclam(args)) => mrclam::run_cli(&args),
        Some(Command::GenerateMrclam {
            scenario,
            seed,
            out,
        }) => sim::generate_mrclam(&scenario, seed, &out),
        Some(Command::Kitti {
            dir,
            seed,
            lk,
            euclidean,
            out,
        }) => images::run_kitti(&dir, seed, lk, euclidean, &out),
        Some(Command::Images {
            dir,
            skip_bad_frames,
            out,
        }) => images::run_images(&dir, skip_bad_frames, &out),
    }
}
