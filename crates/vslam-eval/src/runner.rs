//! The one runner: drives any [`Slam`] from any [`StepSource`], step by step, and keeps
//! what the metrics, files and figures need — the same loop for the simulation, MRCLAM and
//! any sensor a user adds.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use serde::Serialize;
use vslam_geometry::Pose2;
use vslam_map::{Event, Feedback, LandmarkId, Slam, StepSource, World};
use vslam_sensors::{InverseModel, MotionModel};

use crate::EvalError;
use crate::metrics::{EstimatedLandmark, StepRecord, position_error};
use crate::summary::{ObservationCounts, RunTotals, Summary};

/// Options of a run's evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Shortest interval between evaluated records \[s\]: a step is recorded when it has a
    /// truth and at least this long has passed since the last record (0: every step with a
    /// truth). Its time per step is the mean since the last record.
    pub record_every_s: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            record_every_s: 0.0,
        }
    }
}

/// How the estimate recovered from one fault event.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct FaultOutcome {
    /// The event's label (`slip`, `lift`, …).
    pub kind: String,
    /// Start of the event \[s\].
    pub start_s: f64,
    /// End of the event \[s\].
    pub end_s: f64,
    /// Largest position error of the estimate from the event's start until it recovered
    /// \[m\] (left out of the files when not finite, with the reason in the summary's
    /// `undefined`).
    #[serde(
        skip_serializing_if = "crate::undefined::is_not_finite",
        default = "crate::undefined::nan"
    )]
    pub peak_error_m: f64,
    /// Seconds after the event's end until the position error is within 2σ of the
    /// estimate's own covariance on both axes and stays so for 1 s; `None` if never (left
    /// out of the files, and named in the summary's `undefined`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub recovered_after_s: Option<f64>,
}

/// Everything one run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// One record per evaluated step.
    pub records: Vec<StepRecord>,
    /// The final map: every landmark with a Euclidean point, identified by the true
    /// landmark it was initialized from (or, where the source knows no truth, by its
    /// feature id, which the evaluation then compares with the world's ids).
    pub landmarks: Vec<EstimatedLandmark>,
    /// The true world, as the source knows it.
    pub world: World,
    /// The source's labelled intervals (faults).
    pub events: Vec<Event>,
    /// The summary (with the fault recoveries and detections).
    pub summary: Summary,
}

/// The estimate the source may steer by: the pose and every landmark's point with the
/// trace of that point's covariance
/// ([`landmark_point_covariance`](vslam_sensors::ObservationModel::landmark_point_covariance):
/// for a point its own; an inverse-depth landmark's own covariance mixes metres, radians
/// and inverse metres, and its trace would rank them by their units).
fn feedback<M, O, const R: usize, const U: usize, const Z: usize, const L: usize>(
    slam: &Slam<M, O, R, U, Z, L>,
) -> Feedback
where
    M: MotionModel<R, U>,
    O: InverseModel<Z, L>,
{
    Feedback {
        pose: slam.pose(),
        landmarks: slam
            .landmarks()
            .iter()
            .filter_map(|l| {
                let (p, c) = slam.sensor().landmark_point_covariance(&l.mean, &l.cov)?;
                Some((p, c.trace()))
            })
            .collect(),
    }
}

/// Runs `slam` over every step of `source` and evaluates it. `progress(steps_done)` is
/// called after every step. The baseline of a record is the source's where it has one,
/// else dead reckoning of the controls with the pipeline's own motion model from the
/// start state (prediction without updates).
///
/// Each step is timed, by the wall clock and (on Linux) the process CPU clock, over what
/// the pipeline costs: for an active source ([`StepSource::wants_feedback`]) from the
/// feedback's computation through `next_step`, in which the source chooses its sensor's
/// setting from it — the interface does not separate that choice from the rest of the
/// source's step (the simulator's measurement, a renderer's frame), so that is counted
/// too — and for a passive source from after `next_step` (its reading or simulating is
/// not the pipeline's); then the front end's measuring where the map predicts, the
/// filter's step and the forgetting of ended features.
///
/// # Errors
/// [`EvalError::Source`] when the source fails, [`EvalError::Step`] when the pipeline
/// refuses a step's control or time step, [`EvalError::Sensor`] when dead reckoning
/// cannot propagate, [`EvalError::InvalidInput`] when no step had a truth to evaluate.
pub fn run<M, O, S, const R: usize, const U: usize, const Z: usize, const L: usize>(
    slam: &mut Slam<M, O, R, U, Z, L>,
    source: &mut S,
    options: &RunOptions,
    mut progress: impl FnMut(u64),
) -> Result<RunResult, EvalError>
where
    M: MotionModel<R, U>,
    O: InverseModel<Z, L>,
    S: StepSource<O::Setting, U, Z>,
{
    let mut records = Vec::with_capacity(record_capacity(source.steps_hint()));
    let mut counts = ObservationCounts::default();
    let mut fault_detections = Vec::new();
    let mut truth_of: HashMap<LandmarkId, u64> = HashMap::new();
    // The true 3-D point under the measurement each landmark was made from.
    let mut point_of: HashMap<LandmarkId, nalgebra::Vector3<f64>> = HashMap::new();
    let named_by_feature = source.feature_ids_name_landmarks();
    let mut dead_reckoning = slam.robot_state();
    let (mut steps, mut first_t) = (0u64, None);
    let (mut last_record, mut since_record, mut seconds_since) = (f64::NEG_INFINITY, 0u64, 0.0);
    let mut total_seconds = 0.0;
    let mut total_cpu = Some(Duration::ZERO);
    loop {
        // An active source chooses its sensor's setting from the estimate inside
        // `next_step`: that choice, and the feedback it is made from, are part of the
        // step's time (with the source's own step, which the interface does not separate
        // from it). A passive source's reading or simulating is not.
        let active = source.wants_feedback();
        let mut span = Span::start();
        let fb = active.then(|| feedback(slam));
        let mut step = match source.next_step(fb.as_ref()) {
            Ok(Some(step)) => step,
            Ok(None) => break,
            Err(e) => {
                return Err(EvalError::Source {
                    step: steps,
                    source: Box::new(e),
                });
            }
        };
        if !active {
            span = Span::start();
        }
        // A front end that searches where the map predicts is part of the step's time.
        if source.wants_predictions() {
            let predictor = slam.predictor(&step.control, step.dt);
            source
                .measure(&mut step, &predictor)
                .map_err(|e| EvalError::Source {
                    step: steps,
                    source: Box::new(e),
                })?;
        }
        let report = slam
            .step(&step.control, step.dt, &step.measurements)
            .map_err(|source| EvalError::Step {
                step: steps,
                t: step.t,
                source,
            })?;
        let ended = source.ended_features();
        if !ended.is_empty() {
            slam.forget_features(&ended);
        }
        let (seconds, cpu) = span.stop();
        total_cpu = total_cpu.zip(cpu).map(|(a, b)| a + b);
        first_t.get_or_insert(step.t);
        steps += 1;
        total_seconds += seconds;
        seconds_since += seconds;
        since_record += 1;
        if report.fault_suspected {
            fault_detections.push(step.t);
        }
        let truth_at = |i: usize| step.measurement_truth.get(i).copied().flatten();
        counts.total += step.measurements.len();
        counts.matched += report.matched.len();
        // Wrong: the measurement is of another true landmark than the one the map's
        // landmark was made from; unverified: of a landmark with a truth, but what the
        // measurement is of is not known.
        for (i, id) in &report.matched {
            match (truth_at(*i), truth_of.get(id)) {
                (Some(a), Some(b)) if a != *b => counts.wrong_matches += 1,
                (None, Some(_)) => counts.unverified_matches += 1,
                // A landmark of no world landmark: wrong when the point under the
                // measurement is not the one under its first corner.
                (_, None) => {
                    let under = step.measurement_points.get(*i).copied().flatten();
                    if let (Some(a), Some(b)) = (under, point_of.get(id))
                        && (a - b).norm() > crate::summary::SAME_POINT_M
                    {
                        counts.wrong_matches += 1;
                    }
                }
                _ => {}
            }
        }
        counts.gated_out += report.gated_out.len();
        counts.rejected += report.rejected.len();
        counts.replayed += report.replayed;
        counts.replay_gated += report.replay_gated;
        counts.landmarks_initialized += report.initialized.len();
        counts.landmarks_removed += report.removed.len();
        for &(i, id) in &report.initialized {
            if let Some(t) = truth_at(i) {
                truth_of.insert(id, t);
            }
            if let Some(p) = step.measurement_points.get(i).copied().flatten() {
                point_of.insert(id, p);
            }
        }
        // Dead reckoning advances on every step, so that it is whole where the source
        // gives no baseline of its own.
        dead_reckoning = slam
            .motion()
            .propagate(&dead_reckoning, &step.control, step.dt)?;
        let baseline = step
            .baseline
            .unwrap_or_else(|| Pose2::new(dead_reckoning[0], dead_reckoning[1], dead_reckoning[2]));
        if step.t - last_record >= options.record_every_s
            && let Some(truth) = step.truth
        {
            records.push(StepRecord {
                t: step.t,
                truth,
                odometry: baseline,
                estimate: slam.pose(),
                estimate_cov: slam.pose_covariance(),
                nis: report.step_nis.map(|n| n.0),
                nis_dof: report.step_nis.map_or(0, |n| n.1),
                landmarks_mapped: slam.num_landmarks(),
                step_seconds: seconds_since / since_record as f64,
            });
            last_record = step.t;
            seconds_since = 0.0;
            since_record = 0;
        }
        progress(steps);
    }
    // In compressed mode, the full filter brought up to date (the map is read exactly
    // either way; this leaves `slam.ekf()` the full filter).
    slam.synchronize().map_err(|source| EvalError::Step {
        step: steps,
        t: slam.time(),
        source,
    })?;
    let mut unidentified = 0;
    let mut at_point = crate::summary::PointCheck::default();
    let landmarks: Vec<EstimatedLandmark> = slam
        .landmarks()
        .into_iter()
        .filter_map(|l| {
            let (p, cov) = slam.sensor().landmark_point_covariance(&l.mean, &l.cov)?;
            let by_feature = l.info.feature.filter(|_| named_by_feature);
            let Some(id) = truth_of
                .get(&l.info.id)
                .copied()
                .or(by_feature.map(|f| f.0))
            else {
                // Of no world landmark: judged by the point under its first corner.
                match point_of.get(&l.info.id) {
                    Some(truth) => at_point.add((p - truth).norm(), truth),
                    None => unidentified += 1,
                }
                return None;
            };
            Some(EstimatedLandmark {
                feature_id: id,
                mean: p,
                cov,
            })
        })
        .collect();
    let world = source.world();
    let events = source.events();
    let faults: Vec<FaultOutcome> = events.iter().map(|e| recovery(&records, e)).collect();
    let summary = Summary::compute(
        &records,
        &landmarks,
        &world,
        &RunTotals {
            steps,
            first_t: first_t.unwrap_or(0.0),
            seconds: total_seconds,
            cpu_seconds: total_cpu.map(|d| d.as_secs_f64()),
            landmarks_mapped: slam.num_landmarks(),
            landmarks_unidentified: unidentified,
            landmarks_at_point: at_point,
            observations: counts,
            faults: &faults,
            fault_detections: &fault_detections,
        },
    )?;
    Ok(RunResult {
        records,
        landmarks,
        world,
        events,
        summary,
    })
}

/// The process's CPU time so far (every thread), where the platform has a clock for it.
fn process_cpu_time() -> Option<Duration> {
    #[cfg(target_os = "linux")]
    {
        let t = rustix::time::clock_gettime(rustix::time::ClockId::ProcessCPUTime);
        let secs = u64::try_from(t.tv_sec).ok()?;
        let nanos = u32::try_from(t.tv_nsec).ok()?;
        (nanos < 1_000_000_000).then(|| Duration::new(secs, nanos))
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// The timed span of one step: wall-clock and process CPU time.
struct Span {
    wall: Instant,
    cpu: Option<Duration>,
}

impl Span {
    fn start() -> Self {
        Self {
            cpu: process_cpu_time(),
            wall: Instant::now(),
        }
    }

    /// Wall-clock seconds and CPU time since the start (no CPU time without a clock).
    fn stop(&self) -> (f64, Option<Duration>) {
        let wall = self.wall.elapsed().as_secs_f64();
        let cpu = self
            .cpu
            .zip(process_cpu_time())
            .map(|(a, b)| b.saturating_sub(a));
        (wall, cpu)
    }
}

/// Most records reserved up front: a long run (up to 10⁸ steps) grows its vector as it
/// goes instead of claiming gigabytes before the first step.
const MAX_RESERVED_RECORDS: u64 = 1 << 16;

/// The capacity to reserve for a run whose source announces `hint` steps.
fn record_capacity(hint: Option<u64>) -> usize {
    // ≤ 2¹⁶, so the cast is lossless on every target.
    hint.unwrap_or(0).min(MAX_RESERVED_RECORDS) as usize
}

/// Within 2σ on both position axes.
fn within_two_sigma(r: &StepRecord) -> bool {
    let (ex, ey) = (r.estimate.x - r.truth.x, r.estimate.y - r.truth.y);
    ex.abs() <= 2.0 * r.estimate_cov[(0, 0)].max(0.0).sqrt()
        && ey.abs() <= 2.0 * r.estimate_cov[(1, 1)].max(0.0).sqrt()
}

/// How the estimate recovered from one event.
pub fn recovery(records: &[StepRecord], event: &Event) -> FaultOutcome {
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
        .map(|r| position_error(&r.truth, &r.estimate))
        .fold(0.0, f64::max);
    FaultOutcome {
        kind: event.label.clone(),
        start_s: event.start,
        end_s: event.end,
        peak_error_m,
        recovered_after_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A source may announce up to 10⁸ steps: reserving all records up front was ~19 GB
    /// before the first step.
    #[test]
    fn records_are_not_reserved_for_the_whole_of_a_long_run() {
        assert_eq!(record_capacity(None), 0);
        assert_eq!(record_capacity(Some(1201)), 1201);
        assert_eq!(record_capacity(Some(1 << 16)), 1 << 16);
        assert_eq!(record_capacity(Some(100_000_001)), 1 << 16);
        assert_eq!(record_capacity(Some(u64::MAX)), 1 << 16);
    }
}
