//! `vslam mrclam`: SLAM on the UTIAS MRCLAM dataset (written in the real-data issue).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use super::{AssociationKind, ModelKind};

/// Arguments of `vslam mrclam`.
#[derive(Debug, Args)]
pub struct MrclamArgs {
    /// The dataset directory (holding RobotK_*.dat).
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
    /// Output directory.
    #[arg(long, default_value = "out/mrclam")]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(_args: &MrclamArgs) -> Result<()> {
    bail!("mrclam: not implemented yet")
}
