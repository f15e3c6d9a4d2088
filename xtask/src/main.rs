//! Project automation, run as `cargo xtask <command>` (alias in `.cargo/config.toml`).
//!
//! - `cargo xtask ci`: format check, clippy with `-D warnings`, the workspace tests
//!   (which include the doc tests).
//! - `cargo xtask bench-ekf`: runs the estimator benchmark and writes `target/bench/ekf.json`.
//! - `cargo xtask bench-vision`: runs the image front end's benchmark (`benches/vision.rs`)
//!   and writes `target/bench/vision.json`.
//! - `cargo xtask bench-scaling`: the whole pipeline's step time as the map grows
//!   (`benches/scaling.rs`); writes `target/bench/scaling.json` and `scaling.svg`.
//! - `cargo xtask consistency [--runs N] [--first-seed S] [FAMILY...]`: the Monte Carlo
//!   consistency of the scenario families; writes `target/consistency/` (see
//!   `consistency.rs`).
//! - `cargo xtask fuzz [--time SECONDS] [--runs N] [TARGET...]`: runs the fuzz targets of
//!   `fuzz/` (nightly and cargo-fuzz) and reports their execution counts (see `fuzz.rs`).

use std::process::Command;

use anyhow::{Context, Result, bail};

mod bench_ekf;
mod consistency;
mod fuzz;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("ci") => ci(),
        Some("bench-ekf") => bench_ekf::run(&args[1..]),
        Some("bench-vision") => cargo(&["bench", "--package", "vslam", "--bench", "vision"]),
        Some("bench-scaling") => cargo(&["bench", "--package", "vslam", "--bench", "scaling"]),
        Some("consistency") => consistency::run(&args[1..]),
        Some("fuzz") => fuzz::run(&args[1..]),
        _ => bail!("usage: cargo xtask <ci|bench-ekf|bench-vision|bench-scaling|consistency|fuzz>"),
    }
}

/// Runs `cargo` with `args` in the workspace root, failing with the command line on error.
pub(crate) fn cargo(args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let root = workspace_root();
    eprintln!("xtask: cargo {}", args.join(" "));
    let status = Command::new(cargo)
        .args(args)
        .current_dir(&root)
        .status()
        .with_context(|| format!("running cargo {}", args.join(" ")))?;
    if !status.success() {
        bail!("cargo {} failed ({status})", args.join(" "));
    }
    Ok(())
}

/// The workspace root (the parent of this crate's directory).
pub(crate) fn workspace_root() -> std::path::PathBuf {
    let here = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().unwrap_or(here).to_path_buf()
}

fn ci() -> Result<()> {
    cargo(&["fmt", "--all", "--", "--check"])?;
    cargo(&[
        "clippy",
        "--workspace",
        "--all-targets",
        "--all-features",
        "--",
        "-D",
        "warnings",
    ])?;
    cargo(&["test", "--workspace", "--all-features"])?;
    Ok(())
}
