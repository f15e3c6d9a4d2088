//! `cargo xtask bench-ekf`: runs `benches/ekf.rs` and writes `target/bench/ekf.json`.

use anyhow::{Result, bail};

/// Runs the estimator benchmark (not yet written).
pub(crate) fn run(_args: &[String]) -> Result<()> {
    bail!("bench-ekf: the estimator benchmark is not written yet")
}
