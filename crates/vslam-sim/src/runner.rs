//! The SLAM runner: drives a [`Slam`] over a simulated scenario, step by step, and keeps
//! what the metrics, files and figures need. Also the Monte Carlo loop over seeds.

use std::time::Instant;

use nalgebra::{Matrix3, Vector2};
use vslam_map::{
    FeatureId, InitForm as MapInitForm, MapLimit, Measurement, RemovalRule, Slam,
    SlamConfig as MapConfig, UpdateMode,
};
use vslam_sensors::{PtzCamera, Unicycle};

use crate::SimError;
use crate::figures::TimeSpan;
use crate::metrics::{
    EstimatedLandmark, MonteCarloNees, StepRecord, Summary, monte_carlo_nees, robot_nees,
};
use crate::pantilt::PanTiltMode;
use crate::scenario::{InitForm, Scenario};
use crate::simulator::{DeadReckoning, FaultKind, Simulator};
use crate::world::World;

/// The PTZ-camera SLAM the simulation runs.
pub type PtzSlam = Slam<Unicycle, PtzCamera, 2, 2, 3>;

/// How the estimate recovered from one fault event.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FaultOutcome {
    /// `slip` or `lift`.
    pub kind: String,
    /// Start and end of the event \[s\].
    pub start_s: f64,
    /// End of the event \[s\].
    pub end_s: f64,
    /// Largest position error of the estimate from the event's start until it recovered \[m\].
    pub peak_error_m: f64,
    /// Seconds after the event's end until the position error is within 2σ of the
    /// estimate's own covariance on both axes and stays so for 1 s; `None` if never.
    pub recovered_after_s: Option<f64>,
}

/// Everything one run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// One record per step.
    pub records: Vec<StepRecord>,
    /// The final map.
    pub landmarks: Vec<EstimatedLandmark>,
    /// The simulated world.
    pub world: World,
    /// Fault intervals, for the figures.
    pub events: Vec<TimeSpan>,
    /// Recovery from each fault.
    pub recoveries: Vec<FaultOutcome>,
    /// Times \[s\] of the steps where the filter suspected an odometry failure and inflated
    /// its pose covariance.
    pub fault_detections: Vec<f64>,
    /// The summary.
    pub summary: Summary,
}

/// The map manager's configuration from a scenario's `[slam]` table.
pub fn map_config(scenario: &Scenario) -> MapConfig {
    let s = &scenario.slam;
    MapConfig {
        gate_probability: s.gate_probability,
        min_parallax_rad: s.parallax_deg.to_radians(),
        init_form: match s.init_form {
            InitForm::Seed => MapInitForm::Seed,
            InitForm::Cloned => MapInitForm::Cloned,
        },
        update: if s.block_update {
            UpdateMode::Block
        } else {
            UpdateMode::Sequential
        },
        map_limit: s.max_landmarks.map(|max_landmarks| MapLimit {
            max_landmarks,
            rule: RemovalRule::LeastRecentlySeen,
        }),
        observability_constrained: s.observability_constrained,
        replay_views: s.replay_views,
        ..MapConfig::default()
    }
}

/// Runs SLAM over a scenario. `progress(done, total)` is called after every step.
pub fn run(scenario: &Scenario, mut progress: impl FnMut(u64, u64)) -> Result<RunResult, SimError> {
    let mut sim = Simulator::new(scenario)?;
    let camera = *sim.camera();
    let motion = *sim.motion_model();
    let start = sim.start_pose();
    let mut slam: PtzSlam = Slam::new(
        motion,
        camera,
        map_config(scenario),
        start,
        Matrix3::zeros(),
    )
    .map_err(|e| SimError::InvalidInput {
        reason: format!("SLAM setup: {e}"),
    })?;
    let mut dead_reckoning = DeadReckoning::new(start);
    let total = sim.total_steps() + 1;
    let active = matches!(sim.schedule().mode, PanTiltMode::Active { .. });
    let mut records = Vec::with_capacity(record_capacity(total));
    let mut done = 0;
    let mut fault_detections = Vec::new();
    loop {
        let choice = if active {
            let t = done as f64 * scenario.dt;
            let candidates: Vec<_> = slam
                .landmarks()
                .iter()
                .map(|l| (l.mean, l.cov.trace()))
                .collect();
            Some(sim.schedule().choose(t, &slam.pose(), &candidates))
        } else {
            None
        };
        let Some(step) = sim.step_with(choice)? else {
            break;
        };
        let measurements: Vec<Measurement<_, 2>> = step
            .observations
            .iter()
            .map(|o| Measurement {
                feature: Some(FeatureId(o.feature_id)),
                setting: step.pan_tilt,
                z: o.pixel,
            })
            .collect();
        let u = Vector2::new(step.odometry.v, step.odometry.omega);
        let clock = Instant::now();
        let report = slam
            .step(&u, step.dt, &measurements)
            .map_err(|e| SimError::InvalidInput {
                reason: format!("step {}: {e}", step.index),
            })?;
        let seconds = clock.elapsed().as_secs_f64();
        if report.fault_suspected {
            fault_detections.push(step.t);
        }
        let odometry = dead_reckoning.update(&step.odometry, step.dt)?;
        records.push(StepRecord {
            t: step.t,
            truth: step.true_pose,
            odometry,
            estimate: slam.pose(),
            estimate_cov: slam.pose_covariance(),
            nis: report.step_nis.map(|n| n.0),
            nis_dof: report.step_nis.map_or(0, |n| n.1),
            landmarks_mapped: slam.num_landmarks(),
            step_seconds: seconds,
        });
        done += 1;
        progress(done, total);
    }
    let landmarks = estimated_landmarks(&slam);
    let world = sim.world().clone();
    let events: Vec<TimeSpan> = sim
        .faults()
        .iter()
        .map(|f| TimeSpan {
            // Motion step m runs from m·dt to (m + 1)·dt, so steps [first, end) span
            // [first·dt, end·dt]: the records they move are those at (first + 1)·dt to
            // end·dt.
            start: f.first_step as f64 * scenario.dt,
            end: f.end_step as f64 * scenario.dt,
            label: match f.kind {
                FaultKind::Slip => "slip".into(),
                FaultKind::Lift => "lift".into(),
            },
        })
        .collect();
    let recoveries = events.iter().map(|e| recovery(&records, e)).collect();
    let summary = Summary::compute(&records, &landmarks, &world)?;
    Ok(RunResult {
        records,
        landmarks,
        world,
        events,
        recoveries,
        fault_detections,
        summary,
    })
}

/// Most records reserved up front: a long run (up to 10⁸ steps) grows its vector as it
/// goes instead of claiming gigabytes before the first step.
const MAX_RESERVED_RECORDS: u64 = 1 << 16;

/// The capacity to reserve for a run of `total` records.
fn record_capacity(total: u64) -> usize {
    // ≤ 2¹⁶, so the cast is lossless on every target.
    total.min(MAX_RESERVED_RECORDS) as usize
}

/// The map as the metrics want it.
pub fn estimated_landmarks(slam: &PtzSlam) -> Vec<EstimatedLandmark> {
    slam.landmarks()
        .into_iter()
        .filter_map(|l| {
            Some(EstimatedLandmark {
                feature_id: l.info.feature?.0,
                mean: l.mean,
                cov: l.cov,
            })
        })
        .collect()
}

/// Within 2σ on both position axes.
fn within_two_sigma(r: &StepRecord) -> bool {
    let (ex, ey) = (r.estimate.x - r.truth.x, r.estimate.y - r.truth.y);
    ex.abs() <= 2.0 * r.estimate_cov[(0, 0)].max(0.0).sqrt()
        && ey.abs() <= 2.0 * r.estimate_cov[(1, 1)].max(0.0).sqrt()
}

fn recovery(records: &[StepRecord], event: &TimeSpan) -> FaultOutcome {
    let after: Vec<&StepRecord> = records.iter().filter(|r| r.t >= event.end).collect();
    let dt = records.get(1).map_or(0.1, |r| r.t - records[0].t).max(1e-9);
    let hold = (1.0 / dt).round() as usize;
    let mut recovered_after_s = None;
    for (i, r) in after.iter().enumerate() {
        if after[i..]
            .iter()
            .take(hold.max(1))
            .all(|x| within_two_sigma(x))
        {
            recovered_after_s = Some(r.t - event.end);
            break;
        }
    }
    let until = recovered_after_s.map_or(f64::INFINITY, |s| event.end + s);
    let peak_error_m = records
        .iter()
        .filter(|r| r.t >= event.start && r.t <= until)
        .map(|r| crate::metrics::position_error(&r.truth, &r.estimate))
        .fold(0.0, f64::max);
    FaultOutcome {
        kind: event.label.clone(),
        start_s: event.start,
        end_s: event.end,
        peak_error_m,
        recovered_after_s,
    }
}

/// The result of a Monte Carlo run over seeds.
#[derive(Debug, Clone)]
pub struct MonteCarloResult {
    /// Seeds run.
    pub seeds: Vec<u64>,
    /// Each run's summary.
    pub summaries: Vec<Summary>,
    /// Each run's fault recoveries.
    pub recoveries: Vec<Vec<FaultOutcome>>,
    /// Step times (identical across runs).
    pub times: Vec<f64>,
    /// Mean robot NEES per step and its band.
    pub nees: MonteCarloNees,
}

/// Runs the scenario with seeds `seed, seed + 1, …` (K runs) and averages the robot NEES.
pub fn monte_carlo(
    scenario: &Scenario,
    runs: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<MonteCarloResult, SimError> {
    if runs == 0 {
        return Err(SimError::InvalidInput {
            reason: "montecarlo needs at least one run".into(),
        });
    }
    let mut seeds = Vec::with_capacity(runs);
    let mut summaries = Vec::with_capacity(runs);
    let mut recoveries = Vec::with_capacity(runs);
    let mut nees_runs = Vec::with_capacity(runs);
    let mut times = Vec::new();
    for k in 0..runs {
        let mut s = scenario.clone();
        s.seed = scenario.seed.wrapping_add(k as u64);
        let r = run(&s, |_, _| {})?;
        if times.is_empty() {
            times = r.records.iter().map(|x| x.t).collect();
        }
        nees_runs.push(
            r.records
                .iter()
                .map(|x| robot_nees(&x.truth, &x.estimate, &x.estimate_cov))
                .collect(),
        );
        seeds.push(s.seed);
        summaries.push(r.summary);
        recoveries.push(r.recoveries);
        progress(k + 1, runs);
    }
    let nees = monte_carlo_nees(&nees_runs, 3, 0.95)?;
    Ok(MonteCarloResult {
        seeds,
        summaries,
        recoveries,
        times,
        nees,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `steps` may be up to 10⁸: reserving all records up front was ~19 GB before the
    /// first step.
    #[test]
    fn records_are_not_reserved_for_the_whole_of_a_long_run() {
        assert_eq!(record_capacity(0), 0);
        assert_eq!(record_capacity(1201), 1201);
        assert_eq!(record_capacity(1 << 16), 1 << 16);
        assert_eq!(record_capacity(100_000_001), 1 << 16);
        assert_eq!(record_capacity(u64::MAX), 1 << 16);
    }
}
