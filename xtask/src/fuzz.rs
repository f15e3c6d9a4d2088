//! `cargo xtask fuzz [--time SECONDS] [--runs N] [TARGET...]`: runs the fuzz targets of
//! `fuzz/` (cargo-fuzz, libFuzzer) one after the other, each for `SECONDS` (default 60)
//! or until `N` executions, whichever comes first, and reports per target the number of
//! executions libFuzzer made. Fails if any target crashed, hung or broke an invariant
//! (the input that did it is in `fuzz/artifacts/TARGET/`), naming the targets.
//!
//! Needs a nightly toolchain (`rustup toolchain install nightly`) and cargo-fuzz
//! (`cargo install cargo-fuzz`); it says so clearly when either is missing. The targets
//! are built once, with debug assertions and overflow checks, then run with one job each
//! on their corpus `fuzz/corpus/TARGET/` (the committed seeds and what earlier runs
//! found). libFuzzer's output goes to `fuzz/target/fuzz-logs/TARGET.log`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::workspace_root;

/// Seconds per target when `--time` is not given.
const DEFAULT_SECONDS: u64 = 60;
/// libFuzzer's per-input time limit \[s\]: an input slower than this is a hang (a failure).
const INPUT_TIMEOUT_S: u64 = 10;

/// What one target's run gave.
struct Outcome {
    target: String,
    executions: Option<u64>,
    seconds: f64,
    ok: bool,
}

/// The entry point of `cargo xtask fuzz`.
pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut seconds = DEFAULT_SECONDS;
    let mut runs: Option<u64> = None;
    let mut targets = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--time" => {
                let v = it.next().context("--time needs a number of seconds")?;
                seconds = v
                    .parse()
                    .with_context(|| format!("--time {v}: not a whole number of seconds"))?;
            }
            "--runs" => {
                let v = it.next().context("--runs needs a number of executions")?;
                runs = Some(
                    v.parse()
                        .with_context(|| format!("--runs {v}: not a whole number"))?,
                );
            }
            "-h" | "--help" => {
                eprintln!("usage: cargo xtask fuzz [--time SECONDS] [--runs N] [TARGET...]");
                return Ok(());
            }
            t if t.starts_with('-') => bail!(
                "unknown option {t} (usage: cargo xtask fuzz [--time SECONDS] [--runs N] [TARGET...])"
            ),
            t => targets.push(t.to_owned()),
        }
    }
    if seconds == 0 {
        bail!("--time must be at least 1 second");
    }
    let root = workspace_root();
    check_tools(&root)?;
    let known = list_targets(&root)?;
    if targets.is_empty() {
        targets = known.clone();
    }
    for t in &targets {
        if !known.contains(t) {
            bail!(
                "unknown fuzz target {t} (the targets: {})",
                known.join(", ")
            );
        }
    }

    eprintln!("xtask: cargo +nightly fuzz build --debug-assertions");
    let status = nightly(&root)
        .args(["fuzz", "build", "--debug-assertions"])
        .status()
        .context("running cargo +nightly fuzz build")?;
    if !status.success() {
        bail!("building the fuzz targets failed ({status})");
    }

    let logs = root.join("fuzz/target/fuzz-logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let mut outcomes = Vec::new();
    for t in &targets {
        outcomes.push(run_target(&root, &logs, t, seconds, runs)?);
    }

    eprintln!();
    eprintln!(
        "{:<14} {:>14} {:>9} {:>10}  result",
        "target", "executions", "seconds", "exec/s"
    );
    for o in &outcomes {
        let execs = o.executions.map_or("?".to_owned(), |n| n.to_string());
        let rate = o.executions.map_or("?".to_owned(), |n| {
            format!("{:.0}", n as f64 / o.seconds.max(1e-9))
        });
        let result = if o.ok { "ok" } else { "FAILED" };
        eprintln!(
            "{:<14} {:>14} {:>9.1} {:>10}  {result}",
            o.target, execs, o.seconds, rate
        );
    }
    let failed: Vec<&str> = outcomes
        .iter()
        .filter(|o| !o.ok)
        .map(|o| o.target.as_str())
        .collect();
    if !failed.is_empty() {
        bail!(
            "fuzz target(s) failed: {} (inputs in fuzz/artifacts/<target>/, logs in {})",
            failed.join(", "),
            logs.display()
        );
    }
    Ok(())
}

/// `cargo +nightly` in the workspace root, without the variables of the (stable) cargo
/// running xtask, so that the rustup proxy picks the nightly toolchain.
fn nightly(root: &Path) -> Command {
    let mut c = Command::new("cargo");
    c.arg("+nightly").current_dir(root);
    for var in [
        "CARGO",
        "RUSTC",
        "RUSTDOC",
        "RUSTUP_TOOLCHAIN",
        "RUSTC_WRAPPER",
    ] {
        c.env_remove(var);
    }
    c
}

/// Fails with what to install when the nightly toolchain or cargo-fuzz is missing.
fn check_tools(root: &Path) -> Result<()> {
    let quiet = |c: &mut Command| {
        c.stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if !quiet(nightly(root).arg("--version")) {
        bail!(
            "fuzzing needs a nightly toolchain: `cargo +nightly --version` failed \
             (install it with `rustup toolchain install nightly`)"
        );
    }
    if !quiet(nightly(root).args(["fuzz", "--version"])) {
        bail!(
            "fuzzing needs cargo-fuzz: `cargo +nightly fuzz --version` failed \
             (install it with `cargo install cargo-fuzz`)"
        );
    }
    Ok(())
}

/// The targets `cargo fuzz list` knows.
fn list_targets(root: &Path) -> Result<Vec<String>> {
    let out = nightly(root)
        .args(["fuzz", "list"])
        .output()
        .context("running cargo +nightly fuzz list")?;
    if !out.status.success() {
        bail!(
            "cargo +nightly fuzz list failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(str::to_owned)
        .collect())
}

/// Runs one target, its libFuzzer output into `logs/TARGET.log`.
fn run_target(
    root: &Path,
    logs: &Path,
    target: &str,
    seconds: u64,
    runs: Option<u64>,
) -> Result<Outcome> {
    let log_path = logs.join(format!("{target}.log"));
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    let mut args = vec![
        "fuzz".to_owned(),
        "run".into(),
        "--debug-assertions".into(),
        target.into(),
        "--".into(),
        format!("-max_total_time={seconds}"),
        format!("-timeout={INPUT_TIMEOUT_S}"),
        "-print_final_stats=1".into(),
    ];
    if let Some(n) = runs {
        args.push(format!("-runs={n}"));
    }
    eprintln!(
        "xtask: cargo +nightly {} (log: {})",
        args.join(" "),
        log_path.display()
    );
    let start = Instant::now();
    let status = nightly(root)
        .args(&args)
        .stdout(log.try_clone()?)
        .stderr(log)
        .status()
        .with_context(|| format!("running the fuzz target {target}"))?;
    let elapsed = start.elapsed().as_secs_f64();
    let text = std::fs::read_to_string(&log_path).unwrap_or_default();
    let executions = executions(&text);
    let ok = status.success();
    if ok {
        eprintln!(
            "xtask: {target}: {} executions in {elapsed:.0} s, no crash",
            executions.map_or("?".to_owned(), |n| n.to_string())
        );
    } else {
        eprintln!("xtask: {target} FAILED ({status}); the end of its log:");
        let lines: Vec<&str> = text.lines().collect();
        for l in &lines[lines.len().saturating_sub(60)..] {
            eprintln!("    {l}");
        }
    }
    Ok(Outcome {
        target: target.to_owned(),
        executions,
        seconds: elapsed,
        ok,
    })
}

/// The executions libFuzzer reports at the end of a run: `stat::number_of_executed_units`
/// (with `-print_final_stats=1`), else the last `#N` status line.
fn executions(log: &str) -> Option<u64> {
    let stat = log.lines().rev().find_map(|l| {
        l.strip_prefix("stat::number_of_executed_units:")
            .and_then(|v| v.trim().parse().ok())
    });
    stat.or_else(|| {
        log.lines().rev().find_map(|l| {
            let n = l.strip_prefix('#')?.split_whitespace().next()?;
            n.parse().ok()
        })
    })
}

#[cfg(test)]
mod tests {
    use super::executions;

    #[test]
    fn reads_libfuzzer_counts() {
        let log = "#2\tINITED cov: 10\n#1024\tpulse  cov: 12\n#1000000\tDONE   cov: 99 ft: 1\n\
                   Done 1000000 runs in 40 second(s)\nstat::number_of_executed_units: 1000001\n";
        assert_eq!(executions(log), Some(1_000_001));
        assert_eq!(
            executions("#77\tNEW cov: 3\n==1== ERROR: libFuzzer: deadly signal\n"),
            Some(77)
        );
        assert_eq!(executions("error: no such target\n"), None);
    }
}
