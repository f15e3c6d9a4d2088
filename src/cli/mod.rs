//! Command-line interface (clap): argument parsing and dispatch.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};

mod mrclam;
mod progress;
mod sim;

/// EKF visual SLAM with a pan–tilt camera: simulation, Monte Carlo, real data.
#[derive(Debug, Parser)]
#[command(name = "vslam", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run SLAM on a simulated scenario and write the outputs.
    Sim {
        /// Scenario TOML file (default: the embedded default scenario).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Run a scenario over K seeds and report the Monte Carlo NEES consistency.
    Montecarlo {
        /// Number of runs (seeds FIRST, FIRST+1, …).
        #[arg(long, default_value_t = 20)]
        runs: u64,
        /// The first seed (default: the scenario's).
        #[arg(long, value_name = "FIRST")]
        first_seed: Option<u64>,
        /// Scenario TOML file (default: the embedded default scenario).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/montecarlo")]
        out: PathBuf,
    },
    /// Print a scenario file.
    Scenario {
        /// Print the embedded default scenario (to copy and edit).
        #[arg(long)]
        default: bool,
    },
    /// Run SLAM on the UTIAS MRCLAM dataset (range–bearing or bearing-only).
    Mrclam(Box<mrclam::MrclamArgs>),
}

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
        None => sim::run_sim(None, None, &PathBuf::from("out")),
        Some(Command::Sim {
            scenario,
            seed,
            out,
        }) => sim::run_sim(scenario.as_deref(), seed, &out),
        Some(Command::Montecarlo {
            runs,
            first_seed,
            scenario,
            out,
        }) => sim::run_montecarlo(scenario.as_deref(), runs, first_seed, &out),
        Some(Command::Scenario { default }) => sim::print_scenario(default),
        Some(Command::Mrclam(args)) => mrclam::run_cli(&args),
    }
}
