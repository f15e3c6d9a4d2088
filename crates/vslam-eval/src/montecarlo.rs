//! Monte Carlo over seeds: the same run with different random streams, the mean robot NEES
//! per step against its two-sided χ² band, and the per-run figures (`montecarlo.json`).
//!
//! Every figure of `montecarlo.json` is a finite number or absent; an absent one is named
//! in the `undefined` object beside it with the reason in words (the convention of
//! [`Summary`]).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::EvalError;
use crate::metrics::{MonteCarloNees, StepNis, monte_carlo_nees, robot_nees, step_nis};
use crate::runner::{FaultOutcome, RunResult};
use crate::summary::Summary;
use crate::undefined::is_not_finite;

/// The most runs [`monte_carlo`] accepts (`vslam montecarlo --runs`). A run of the
/// default scenario takes about a second, so this is hours of work — more than any use
/// needs — while a count past it (a typo, `u64::MAX`) is refused before the first run
/// instead of running for ever or reserving memory for it.
pub const MAX_MONTE_CARLO_RUNS: usize = 10_000;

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
    /// The stacked NIS of every update of every run against its own χ² band.
    pub nis: StepNis,
}

/// Runs `run_one(seed)` for each seed and averages the robot NEES record by record (every
/// run must have the same record times). `progress(done)` is called after each run.
///
/// At most [`MAX_MONTE_CARLO_RUNS`] seeds: more is refused before any run when the
/// iterator's size hint says so (a range, a vector), else before the run past the limit.
///
/// # Errors
/// The first run's error, [`EvalError::OverLimit`] for more than
/// [`MAX_MONTE_CARLO_RUNS`] seeds, or [`EvalError::InvalidInput`] (no seed, runs of
/// different length).
pub fn monte_carlo<E: From<EvalError>>(
    seeds: impl IntoIterator<Item = u64>,
    mut run_one: impl FnMut(u64) -> Result<RunResult, E>,
    mut progress: impl FnMut(usize),
) -> Result<MonteCarloResult, E> {
    let seeds = seeds.into_iter();
    let over = |value: usize| EvalError::OverLimit {
        what: "runs",
        value: value as u128,
        limit: MAX_MONTE_CARLO_RUNS as u128,
    };
    // The lower bound of the hint is a promise of at least that many seeds.
    let (at_least, _) = seeds.size_hint();
    if at_least > MAX_MONTE_CARLO_RUNS {
        return Err(over(at_least).into());
    }
    // Checked above: at most MAX_MONTE_CARLO_RUNS reserved.
    let mut out_seeds = Vec::with_capacity(at_least);
    let mut summaries = Vec::with_capacity(at_least);
    let mut nees_runs = Vec::with_capacity(at_least);
    let mut nis_steps = Vec::new();
    let mut times = Vec::new();
    for seed in seeds {
        if out_seeds.len() == MAX_MONTE_CARLO_RUNS {
            return Err(over(MAX_MONTE_CARLO_RUNS + 1).into());
        }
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
        nis_steps.extend(r.records.iter().filter_map(|x| Some((x.nis?, x.nis_dof))));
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
    let nis = step_nis(&nis_steps, 0.95)?;
    Ok(MonteCarloResult {
        seeds: out_seeds,
        summaries,
        times,
        nees,
        nis,
    })
}

/// One run's line of `montecarlo.json`. A figure that is not a finite number is left
/// out, and `undefined` names it with the reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarloRun {
    /// Its seed.
    pub seed: u64,
    /// ATE of the baseline \[m\] (NaN when undefined).
    #[serde(skip_serializing_if = "is_not_finite")]
    pub ate_odometry_m: f64,
    /// ATE of the estimate \[m\] (NaN when undefined).
    #[serde(skip_serializing_if = "is_not_finite")]
    pub ate_estimate_m: f64,
    /// Estimate ATE / baseline ATE; `None` when the baseline's ATE is 0 (noise-free
    /// odometry) or either ATE is undefined.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    /// Final position error of the estimate \[m\] (NaN when undefined).
    #[serde(skip_serializing_if = "is_not_finite")]
    pub final_error_estimate_m: f64,
    /// Mean robot NEES.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_nees: Option<f64>,
    /// Mean NIS per degree of freedom of the run's updates (1 for a consistent filter).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_nis_per_dof: Option<f64>,
    /// Landmarks in the map at the end.
    pub landmarks_mapped: usize,
    /// Mean wall-clock time per step \[ms\].
    pub ms_per_step: f64,
    /// Mean process CPU time per step \[ms\] (`None` where the platform has no clock).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_ms_per_step: Option<f64>,
    /// Recovery from each fault.
    pub faults: Vec<FaultOutcome>,
    /// Each figure of this run left out, with why (empty when none).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub undefined: BTreeMap<String, String>,
}

/// `montecarlo.json`: the band, the fraction of records inside it, and every run. A
/// figure that is not a finite number is left out, and `undefined` names it with the
/// reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarloSummary {
    /// Number of runs.
    pub runs: usize,
    /// The two-sided 95 % band of the mean NEES.
    pub nees_band_95: [f64; 2],
    /// Fraction of the counted records whose mean NEES is inside the band.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nees_fraction_inside: Option<f64>,
    /// Records counted (those where every run's NEES is defined).
    pub nees_steps_counted: usize,
    /// The largest per-run mean robot NEES (3 dof: a consistent filter's is near 3).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_mean_nees: Option<f64>,
    /// What the runs observed (every update of these runs is of this one type), e.g.
    /// `image point (u, v)`.
    pub observation_type: String,
    /// The stacked NIS of every update of every run against its own χ² band.
    pub nis: StepNis,
    /// Fault events over all runs.
    pub faults: usize,
    /// Of those, the events after which the error came back within 2σ within 10 s of the
    /// event's end.
    pub faults_recovered_within_10s: usize,
    /// The largest estimate/baseline ATE ratio over the runs where it is defined (`None`
    /// when it is defined in none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_ate_ratio: Option<f64>,
    /// Runs whose ratio is defined (those `worst_ate_ratio` is taken over).
    pub ratio_runs: usize,
    /// Whether every fault of every run was recovered.
    pub all_faults_recovered: bool,
    /// Every run.
    pub per_run: Vec<MonteCarloRun>,
    /// Each figure of the whole left out or taken over fewer runs, with why (empty when
    /// none).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub undefined: BTreeMap<String, String>,
}

/// The keys of a [`Summary`] a [`MonteCarloRun`] carries.
const CARRIED: [&str; 6] = [
    "ate_odometry_m",
    "ate_estimate_m",
    "final_error_estimate_m",
    "mean_nees",
    "mean_nis_per_dof",
    "cpu_ms_per_step",
];

/// Estimate ATE / baseline ATE, or why it is undefined.
fn ratio(s: &Summary) -> Result<f64, String> {
    let (odo, est) = (s.ate_odometry_m, s.ate_estimate_m);
    if !odo.is_finite() || !est.is_finite() {
        return Err("an ATE of the run is undefined (see its entry)".into());
    }
    if odo == 0.0 {
        return Err(
            "the odometry's ATE is 0 (noise-free odometry leaves the estimate nothing to improve on)"
                .into(),
        );
    }
    let r = est / odo;
    if r.is_finite() {
        Ok(r)
    } else {
        Err(format!(
            "not representable: the estimate's ATE {est} m over the odometry's {odo} m exceeds the largest f64"
        ))
    }
}

impl MonteCarloRun {
    /// The line of the run with `seed` and summary `s`.
    pub fn of(seed: u64, s: &Summary) -> Self {
        let mut undefined: BTreeMap<String, String> = s
            .undefined
            .iter()
            .filter(|(k, _)| CARRIED.contains(&k.as_str()) || k.starts_with("faults["))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let ratio = ratio(s)
            .map_err(|why| undefined.insert("ratio".into(), why))
            .ok();
        Self {
            seed,
            ate_odometry_m: s.ate_odometry_m,
            ate_estimate_m: s.ate_estimate_m,
            ratio,
            final_error_estimate_m: s.final_error_estimate_m,
            mean_nees: s.mean_nees,
            mean_nis_per_dof: s.mean_nis_per_dof,
            landmarks_mapped: s.landmarks_mapped,
            ms_per_step: s.ms_per_step,
            cpu_ms_per_step: s.cpu_ms_per_step,
            faults: s.faults.clone(),
            undefined,
        }
    }
}

impl MonteCarloSummary {
    /// The summary of a Monte Carlo result whose updates are all of `observation_type`.
    pub fn of(mc: &MonteCarloResult, observation_type: &str) -> Self {
        let per_run: Vec<MonteCarloRun> = mc
            .seeds
            .iter()
            .zip(&mc.summaries)
            .map(|(&seed, s)| MonteCarloRun::of(seed, s))
            .collect();
        let ratios: Vec<f64> = per_run.iter().filter_map(|r| r.ratio).collect();
        let mut undefined = BTreeMap::new();
        let worst_ate_ratio = ratios.iter().copied().reduce(f64::max);
        let runs = per_run.len();
        if ratios.is_empty() {
            undefined.insert(
                "worst_ate_ratio".into(),
                format!("no run of the {runs} has a defined ratio (see per_run)"),
            );
        } else if ratios.len() < runs {
            undefined.insert(
                "worst_ate_ratio".into(),
                format!(
                    "over {} of the {runs} runs: the others' ratio is undefined (see per_run)",
                    ratios.len()
                ),
            );
        }
        let worst_mean_nees = per_run.iter().filter_map(|r| r.mean_nees).reduce(f64::max);
        if worst_mean_nees.is_none() {
            undefined.insert(
                "worst_mean_nees".into(),
                "no run has a mean NEES (see per_run)".into(),
            );
        }
        let faults: Vec<&FaultOutcome> = per_run.iter().flat_map(|r| &r.faults).collect();
        if mc.nees.fraction_inside.is_none() {
            undefined.insert(
                "nees_fraction_inside".into(),
                "no record has a defined NEES in every run (a pose covariance that is not positive definite)"
                    .into(),
            );
        }
        Self {
            runs,
            nees_band_95: [mc.nees.band.lower, mc.nees.band.upper],
            nees_fraction_inside: mc.nees.fraction_inside,
            nees_steps_counted: mc.nees.steps_counted,
            worst_mean_nees,
            observation_type: observation_type.to_owned(),
            nis: mc.nis.clone(),
            faults: faults.len(),
            faults_recovered_within_10s: faults
                .iter()
                .filter(|f| f.recovered_after_s.is_some_and(|s| s <= 10.0))
                .count(),
            worst_ate_ratio,
            ratio_runs: ratios.len(),
            all_faults_recovered: faults.iter().all(|f| f.recovered_after_s.is_some()),
            per_run,
            undefined,
        }
    }
}
