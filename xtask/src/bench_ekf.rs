//! `cargo xtask bench-ekf`: runs the estimator's benchmark, `crates/vslam-ekf/benches/ekf/main.rs`
//! (`cargo bench -p vslam-ekf --bench ekf`), and writes `target/bench/ekf.json`.
//!
//! The bench itself writes the JSON (to the path given in `EKF_BENCH_JSON`): an object with
//! `machine` (measured triad bandwidth and matmul throughput) and `cases`, one record per
//! case with `n_landmarks`, `m_obs`, `method`, `median_s`, `bound_s` (and `ratio`,
//! `samples`; the N = 1000, m = 20 block record also carries `allocations` and
//! `allocations_including_batch_refill`, heap allocations per update in the steady state;
//! the N = 10,000 block record its memory figures).
//!
//! Arguments after `bench-ekf` are passed to the bench (criterion), for example a filter:
//! `cargo xtask bench-ekf 'N=1000/'`. `EKF_BENCH_N` and `EKF_BENCH_BIG` are passed through.

use std::process::Command;

use anyhow::{Context, Result, bail};

/// Runs the estimator benchmark and checks that it wrote its JSON.
pub(crate) fn run(args: &[String]) -> Result<()> {
    let root = crate::workspace_root();
    let out = root.join("target").join("bench").join("ekf.json");
    std::fs::create_dir_all(out.parent().context("output directory")?)
        .with_context(|| format!("creating {}", out.display()))?;
    if out.exists() {
        std::fs::remove_file(&out).with_context(|| format!("removing stale {}", out.display()))?;
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["bench", "--package", "vslam-ekf", "--bench", "ekf"]);
    if !args.is_empty() {
        cmd.arg("--").args(args);
    }
    cmd.current_dir(&root).env("EKF_BENCH_JSON", &out);
    eprintln!(
        "xtask: cargo bench --package vslam-ekf --bench ekf (EKF_BENCH_JSON={})",
        out.display()
    );
    let status = cmd.status().context("running cargo bench")?;
    if !status.success() {
        bail!("cargo bench --package vslam-ekf --bench ekf failed ({status})");
    }
    if !out.exists() {
        bail!("the benchmark did not write {}", out.display());
    }
    eprintln!("xtask: wrote {}", out.display());
    Ok(())
}
