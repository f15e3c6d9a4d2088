//! `cargo xtask consistency [--runs N] [--first-seed S] [FAMILY...]`: the Monte Carlo
//! consistency of every scenario family (`vslam_sim::scenario::FAMILIES`; all of them by
//! default, 20 runs each from seed 0). Each family's `vslam montecarlo` output goes to
//! `target/consistency/FAMILY/` (`montecarlo.json`, `nees.svg`) with its table in
//! `target/consistency/FAMILY.txt`; the families' summary lines are collected in
//! `target/consistency/summary.txt`. The dense family took 41 minutes of CPU (93–120 ms
//! a step: ~350 observations a step over ~1 000 landmarks; measured 2026-12-18); the
//! others seconds to a few minutes.

use std::process::Command;

use anyhow::{Context, Result, bail};

/// The families, in the order of `vslam_sim::scenario::FAMILIES`.
const FAMILIES: [&str; 7] = [
    "default",
    "fixed",
    "active",
    "corridor",
    "sparse_loop",
    "dense",
    "dense_bounded",
];

pub fn run(args: &[String]) -> Result<()> {
    let (mut runs, mut first, mut chosen) = ("20".to_owned(), "0".to_owned(), Vec::new());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--runs" => runs = it.next().context("--runs needs a count")?.clone(),
            "--first-seed" => first = it.next().context("--first-seed needs a seed")?.clone(),
            f if FAMILIES.contains(&f) => chosen.push(f.to_owned()),
            other => bail!(
                "unknown argument `{other}`: expected --runs N, --first-seed S or a family ({})",
                FAMILIES.join(", ")
            ),
        }
    }
    if chosen.is_empty() {
        chosen = FAMILIES.iter().map(|f| (*f).to_owned()).collect();
    }
    super::cargo(&["build", "--release", "--package", "vslam", "--bin", "vslam"])?;
    let root = super::workspace_root();
    let bin = root.join("target/release/vslam");
    let out = root.join("target/consistency");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut summary = String::new();
    for family in &chosen {
        eprintln!("xtask consistency: {family}, {runs} runs from seed {first}");
        let dir = out.join(family);
        let o = Command::new(&bin)
            .args([
                "montecarlo",
                "--family",
                family,
                "--runs",
                &runs,
                "--first-seed",
                &first,
            ])
            .arg("--out")
            .arg(&dir)
            .output()
            .with_context(|| format!("running {}", bin.display()))?;
        if !o.status.success() {
            bail!(
                "vslam montecarlo --family {family} failed: {}",
                String::from_utf8_lossy(&o.stderr).trim_end()
            );
        }
        let table = String::from_utf8_lossy(&o.stdout).into_owned();
        let file = out.join(format!("{family}.txt"));
        std::fs::write(&file, &table).with_context(|| format!("writing {}", file.display()))?;
        summary += &format!("{family}:\n");
        for line in table.lines().filter(|l| {
            l.contains("inside its 95 % band [")
                || l.contains("worst run")
                || l.contains("within 10 s")
        }) {
            summary += line;
            summary += "\n";
        }
    }
    let file = out.join("summary.txt");
    std::fs::write(&file, &summary).with_context(|| format!("writing {}", file.display()))?;
    print!("{summary}");
    Ok(())
}
