//! Monte Carlo over seeds: the same run with different random streams, the mean robot NEES
//! per step against its two-sided χ² band, and the per-run figures (`montecarlo.json`).

use serde::Serialize;

use crate::EvalError;
use crate::metrics::{MonteCarloNees, monte_carlo_nees, robot_nees};
use crate::runner::{FaultOutcome, RunResult};
use crate::summary::Summary;

/// The result of a Monte Carlo run over seeds.
#[derive(Debug, Clone)]
pub struct MonteCarloResult {
    /// Seeds run.
    pub seeds: Vec<u64>,
    /// Each run's summary.
    pub summaries: Vec<Summary>,
    /// Record times (identical across runs).
    pub times: Vec<f64>,
    /// Mean robot NEES per record and its band.
    pub nees: MonteCarloNees,
}

/// Runs `run_one(seed)` for each seed and averages the robot NEES record by record (every
/// run must have the same record times). `progress(done)` is called after each run.
///
/// # Errors
/// The first run's error, or [`EvalError::InvalidInput`] (no seed, runs of different
/// length).
pub fn monte_carlo<E: From<EvalError>>(
    seeds: impl IntoIterator<Item = u64>,
    mut run_one: impl FnMut(u64) -> Result<RunResult, E>,
    mut progress: impl FnMut(usize),
) -> Result<MonteCarloResult, E> {
    let mut out_seeds = Vec::new();
    let mut summaries = Vec::new();
    let mut nees_runs = Vec::new();
    let mut times = Vec::new();
    for seed in seeds {
        let r = run_one(seed)?;
        if times.is_empty() {
            times = r.records.iter().map(|x| x.t).collect();
        }
        nees_runs.push(
            r.records
                .iter()
                .map(|x| robot_nees(&x.truth, &x.estimate, &x.estimate_cov))
                .collect(),
        );
        out_seeds.push(seed);
        summaries.push(r.summary);
        progress(out_seeds.len());
    }
    if out_seeds.is_empty() {
        return Err(EvalError::InvalidInput {
            reason: "montecarlo needs at least one run".into(),
        }
        .into());
    }
    let nees = monte_carlo_nees(&nees_runs, 3, 0.95)?;
    Ok(MonteCarloResult {
        seeds: out_seeds,
        summaries,
        times,
        nees,
    })
}

/// One run's line of `montecarlo.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarloRun {
    /// Its seed.
    pub seed: u64,
    /// ATE of the baseline \[m\].
    pub ate_odometry_m: f64,
    /// ATE of the estimate \[m\].
    pub ate_estimate_m: f64,
    /// Estimate ATE / baseline ATE.
    pub ratio: f64,
    /// Final position error of the estimate \[m\].
    pub final_error_estimate_m: f64,
    /// Mean robot NEES.
    pub mean_nees: Option<f64>,
    /// Landmarks in the map at the end.
    pub landmarks_mapped: usize,
    /// Mean time per step \[ms\].
    pub ms_per_step: f64,
    /// Recovery from each fault.
    pub faults: Vec<FaultOutcome>,
}

/// `montecarlo.json`: the band, the fraction of records inside it, and every run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarloSummary {
    /// Number of runs.
    pub runs: usize,
    /// The two-sided 95 % band of the mean NEES.
    pub nees_band_95: [f64; 2],
    /// Fraction of the counted records whose mean NEES is inside the band.
    pub nees_fraction_inside: Option<f64>,
    /// Records counted (those where every run's NEES is defined).
    pub nees_steps_counted: usize,
    /// The largest estimate/baseline ATE ratio of the runs.
    pub worst_ate_ratio: f64,
    /// Whether every fault of every run was recovered.
    pub all_faults_recovered: bool,
    /// Every run.
    pub per_run: Vec<MonteCarloRun>,
}

impl MonteCarloSummary {
    /// The summary of a Monte Carlo result.
    pub fn of(mc: &MonteCarloResult) -> Self {
        let per_run: Vec<MonteCarloRun> = mc
            .seeds
            .iter()
            .zip(&mc.summaries)
            .map(|(&seed, s)| MonteCarloRun {
                seed,
                ate_odometry_m: s.ate_odometry_m,
                ate_estimate_m: s.ate_estimate_m,
                ratio: s.ate_estimate_m / s.ate_odometry_m,
                final_error_estimate_m: s.final_error_estimate_m,
                mean_nees: s.mean_nees,
                landmarks_mapped: s.landmarks_mapped,
                ms_per_step: s.ms_per_step,
                faults: s.faults.clone(),
            })
            .collect();
        Self {
            runs: mc.seeds.len(),
            nees_band_95: [mc.nees.band.lower, mc.nees.band.upper],
            nees_fraction_inside: mc.nees.fraction_inside,
            nees_steps_counted: mc.nees.steps_counted,
            worst_ate_ratio: per_run.iter().map(|r| r.ratio).fold(0.0, f64::max),
            all_faults_recovered: per_run
                .iter()
                .flat_map(|r| &r.faults)
                .all(|f| f.recovered_after_s.is_some()),
            per_run,
        }
    }
}
