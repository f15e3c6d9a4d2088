//! The one summary of a run, whatever its source: accuracy (ATE, aligned ATE, final and
//! largest errors, heading), consistency (NEES, NIS), the map, what the observations did,
//! faults and time. Written as `summary.json`.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::Serialize;

use crate::EvalError;
use crate::align::{aligned_ate_rmse, ate_rmse};
use crate::metrics::{
    EstimatedLandmark, NeesBand, StepErrors, StepRecord, landmark_errors, landmark_rmse, mean,
    position_error, rms, step_errors,
};
use crate::runner::FaultOutcome;
use crate::undefined::{NO_CPU_CLOCK, Undefined, is_not_finite, max_of, nan, not_finite};
use vslam_map::World;

/// What the observations of a run did, summed over its steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
pub struct ObservationCounts {
    /// Observations given to the pipeline.
    #[serde(rename = "observations")]
    pub total: usize,
    /// Observations that updated a landmark.
    #[serde(rename = "observations_matched")]
    pub matched: usize,
    /// Matches to a landmark of another true landmark (by the source's truth, where it
    /// has one).
    pub wrong_matches: usize,
    /// Matches of a landmark with a truth by a measurement whose truth is not known (an
    /// image corner on no landmark's mark): neither right nor wrong as far as the
    /// evaluation can tell.
    pub unverified_matches: usize,
    /// Observations of a mapped landmark that failed the gate.
    #[serde(rename = "observations_gated_out")]
    pub gated_out: usize,
    /// Observations the pipeline could not use.
    #[serde(rename = "observations_rejected")]
    pub rejected: usize,
    /// Buffered later views applied after their landmark's initialization.
    #[serde(rename = "observations_replayed")]
    pub replayed: usize,
    /// Buffered later views that failed the gate when replayed.
    #[serde(rename = "observations_replay_gated")]
    pub replay_gated: usize,
    /// Landmarks created.
    pub landmarks_initialized: usize,
    /// Landmarks removed (retired or pushed out by the map limit).
    pub landmarks_removed: usize,
}

/// The summary of a run.
///
/// Every figure is a finite number or undefined, and an undefined one says why: an
/// `Option` figure is `None` (no landmark with a known truth, no NEES, no update, an
/// alignment that cannot be formed, no CPU clock) and an `f64` one is NaN (a non-finite
/// pose, an error past the largest `f64`); in `summary.json` either is left out (never
/// `null`, `NaN` or `inf`) and [`Summary::undefined`] maps its key to the reason in words.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Summary {
    /// Pipeline steps run.
    pub steps: u64,
    /// Records evaluated against the truth.
    pub evaluated_records: usize,
    /// Time from the first step to the last record \[s\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub duration_s: f64,
    /// Landmarks in the true world.
    pub landmarks_true: usize,
    /// Landmarks in the map at the end.
    pub landmarks_mapped: usize,
    /// Landmarks in the map with no Euclidean point (an inverse depth ≤ 0), left out of
    /// the map file and the landmark RMSE.
    pub landmarks_without_position: usize,
    /// Landmarks with a point but neither a truth nor a feature id to name them by, nor
    /// a true point under the measurement they were made from: not judged.
    pub landmarks_unidentified: usize,
    /// Landmarks made from a measurement of no world landmark (an image corner of the
    /// scenery, not of a landmark's mark) with the true 3-D point under it known: judged
    /// against that point (left out of the map file and the landmark RMSE, which name
    /// world landmarks).
    pub landmarks_at_point: usize,
    /// Landmarks that name the same true landmark as another one (each true landmark
    /// mapped k times adds k − 1), or, for those of [`Summary::landmarks_at_point`], that
    /// were made from the same true point (within [`SAME_POINT_M`]): one physical corner
    /// mapped more than once.
    pub landmarks_duplicate: usize,
    /// Landmarks within 0.1 m of the true point they name, or, for those of
    /// [`Summary::landmarks_at_point`], of the point under their first measurement.
    pub landmarks_within_10cm: usize,
    /// Observations of mapped landmarks the filter used (as `observations.matched`).
    pub matches_accepted: usize,
    /// Of those, the ones of a different true landmark (as
    /// `observations.wrong_matches`).
    pub matches_wrong: usize,
    /// ATE of the baseline (dead reckoning): RMSE of its position error \[m\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub ate_odometry_m: f64,
    /// ATE of the estimate \[m\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub ate_estimate_m: f64,
    /// ATE of the baseline after a best-fit SE(2) alignment (path shape only) \[m\].
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ate_aligned_odometry_m: Option<f64>,
    /// ATE of the estimate after a best-fit SE(2) alignment \[m\].
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ate_aligned_estimate_m: Option<f64>,
    /// Final position error of the baseline \[m\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub final_error_odometry_m: f64,
    /// Final position error of the estimate \[m\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub final_error_estimate_m: f64,
    /// Largest position error of the baseline \[m\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub max_error_odometry_m: f64,
    /// Largest position error of the estimate \[m\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub max_error_estimate_m: f64,
    /// RMSE of the baseline's heading error \[deg\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub heading_rmse_odometry_deg: f64,
    /// RMSE of the estimate's heading error \[deg\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub heading_rmse_estimate_deg: f64,
    /// |final heading error| of the baseline \[deg\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub final_heading_error_odometry_deg: f64,
    /// |final heading error| of the estimate \[deg\].
    #[serde(skip_serializing_if = "is_not_finite", default = "nan")]
    pub final_heading_error_estimate_deg: f64,
    /// RMSE of the mapped landmarks' position errors \[m\].
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub landmark_rmse_m: Option<f64>,
    /// Mean robot NEES over the records where it is defined (3 for a consistent filter).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_nees: Option<f64>,
    /// Records with a defined NEES.
    pub nees_steps: usize,
    /// Fraction of those records with NEES inside the two-sided 95 % χ²(3) interval.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub nees_fraction_in_95: Option<f64>,
    /// Mean NIS over the records with an update.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_nis: Option<f64>,
    /// Mean of NIS / dof over the records with an update (1 for a consistent filter).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_nis_per_dof: Option<f64>,
    /// Mean wall-clock time per pipeline step \[ms\]: a step's span holds what the
    /// pipeline does for it — an active source's choice of the sensor's setting from the
    /// estimate, a front end's measuring where the map predicts, the filter's step — but
    /// not a passive source's reading or simulating of its data (see [`crate::run`]).
    pub ms_per_step: f64,
    /// Mean process CPU time per pipeline step over the same spans \[ms\] (every thread
    /// of the process; `None` where the platform has no process CPU clock). The CPU
    /// clock's own reads are inside its span, so for steps of a few microseconds it may
    /// exceed [`Summary::ms_per_step`] a little.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub cpu_ms_per_step: Option<f64>,
    /// Total wall-clock time of the pipeline steps \[s\].
    pub total_seconds: f64,
    /// Total process CPU time of the pipeline steps \[s\] (`None` as
    /// [`Summary::cpu_ms_per_step`]).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub cpu_seconds: Option<f64>,
    /// What the observations did.
    #[serde(flatten)]
    pub observations: ObservationCounts,
    /// How the estimate recovered from each fault of the run.
    pub faults: Vec<FaultOutcome>,
    /// Times \[s\] of the steps where the pipeline suspected an odometry failure.
    pub fault_detections_s: Vec<f64>,
    /// Every figure that is undefined (left out of `summary.json`), by its key, with the
    /// reason in words (e.g. `"landmark_rmse_m": "no mapped landmark names a world
    /// landmark with a known position"`); a fault's figure is keyed `faults[i].name`.
    /// Empty, and left out, when every figure is defined.
    #[serde(skip_serializing_if = "BTreeMap::is_empty", default)]
    pub undefined: BTreeMap<String, String>,
}

/// Two true points closer than this \[m\] are one physical point: a match of a landmark
/// of no world landmark is wrong when the point under the measurement is farther from
/// the one under its first corner, and two such landmarks this close map one point twice.
pub const SAME_POINT_M: f64 = 0.05;

/// Landmarks judged against the true 3-D point under the measurement each was made from:
/// how many, how many within 0.1 m of it, and how many repeat a point another one has.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCheck {
    /// Landmarks judged.
    pub landmarks: usize,
    /// Of those, within 0.1 m of their point.
    pub within_10cm: usize,
    /// Of those, made from the same point as an earlier one (within [`SAME_POINT_M`]).
    pub duplicates: usize,
    points: Vec<Vector3<f64>>,
}

impl PointCheck {
    /// Adds a landmark `error` metres from its true point `truth` (a non-finite error
    /// counts as outside).
    pub fn add(&mut self, error: f64, truth: &Vector3<f64>) {
        self.landmarks += 1;
        if error <= 0.1 {
            self.within_10cm += 1;
        }
        if self
            .points
            .iter()
            .any(|p| (p - truth).norm() <= SAME_POINT_M)
        {
            self.duplicates += 1;
        }
        self.points.push(*truth);
    }
}

/// What [`Summary::compute`] needs besides the records.
#[derive(Debug, Clone)]
pub struct RunTotals<'a> {
    /// Pipeline steps run.
    pub steps: u64,
    /// Time of the first step \[s\].
    pub first_t: f64,
    /// Wall-clock time of all pipeline steps \[s\].
    pub seconds: f64,
    /// Process CPU time of all pipeline steps \[s\] (`None` where there is no clock).
    pub cpu_seconds: Option<f64>,
    /// Landmarks in the map at the end.
    pub landmarks_mapped: usize,
    /// Landmarks with a point but no identity (see [`Summary::landmarks_unidentified`]).
    pub landmarks_unidentified: usize,
    /// Landmarks of no world landmark judged by the true point under their first
    /// measurement (see [`Summary::landmarks_at_point`]).
    pub landmarks_at_point: PointCheck,
    /// What the observations did.
    pub observations: ObservationCounts,
    /// Fault recoveries.
    pub faults: &'a [FaultOutcome],
    /// Fault detection times \[s\].
    pub fault_detections: &'a [f64],
}

impl Summary {
    /// Summarizes a run from its records, its final map (landmarks with a point), the true
    /// world and its totals.
    ///
    /// # Errors
    /// [`EvalError::InvalidInput`] on an empty record list.
    pub fn compute(
        records: &[StepRecord],
        landmarks: &[EstimatedLandmark],
        world: &World,
        totals: &RunTotals<'_>,
    ) -> Result<Self, EvalError> {
        let Some(last) = records.last() else {
            return Err(EvalError::InvalidInput {
                reason: "no step records: nothing had a truth to evaluate against".into(),
            });
        };
        let errors = step_errors(records);
        let fin = errors.last().ok_or_else(|| EvalError::InvalidInput {
            reason: "no step records".into(),
        })?;
        let nees: Vec<f64> = errors.iter().filter_map(|e| e.nees).collect();
        let band3 = NeesBand::new(1, 3, 0.95)?;
        let nis: Vec<(f64, usize)> = records
            .iter()
            .filter_map(|r| r.nis.map(|n| (n, r.nis_dof)))
            .collect();
        let max = |f: fn(&StepErrors) -> f64| max_of(errors.iter().map(f));
        let xy = |p: &vslam_geometry::Pose2| (p.x, p.y);
        let truth: Vec<_> = records.iter().map(|r| xy(&r.truth)).collect();
        let est: Vec<_> = records.iter().map(|r| xy(&r.estimate)).collect();
        let odo: Vec<_> = records.iter().map(|r| xy(&r.odometry)).collect();
        // The RMSE of the position errors: the plain sum of squares where it is finite, else
        // from the (hypot) errors, scaled, which is finite wherever every error is.
        let ate = |path: &[(f64, f64)], of: fn(&StepRecord) -> vslam_geometry::Pose2| match ate_rmse(
            path, &truth,
        ) {
            Some(v) if v.is_finite() => v,
            _ => rms(records.iter().map(|r| position_error(&r.truth, &of(r)))).unwrap_or(f64::NAN),
        };
        let landmark_errors = landmark_errors(landmarks, world);
        let mut undefined = Undefined::default();
        let u = &mut undefined;
        let positions = |what: &'static str| {
            move |v: f64| not_finite(v, &format!("a position of the {what} or of the truth"), "m")
        };
        let headings = |what: &'static str| {
            move |v: f64| {
                not_finite(
                    v,
                    &format!("a heading of the {what} or of the truth"),
                    "deg",
                )
            }
        };
        let aligned = |u: &mut Undefined, key: &str, path: &[(f64, f64)], what: &str| {
            u.option(
                key,
                aligned_ate_rmse(path, &truth),
                &format!("a position of the {what} or of the truth is not a finite number"),
                |_| format!("not representable: the alignment of the {what} overflows f64"),
            )
        };
        let no_nees = "no record has a NEES (the pose covariance is never positive definite)";
        let no_nis = "no record has an update (no NIS)";
        let summary = Self {
            steps: totals.steps,
            evaluated_records: records.len(),
            duration_s: u.figure("duration_s", last.t - totals.first_t, |v| {
                not_finite(v, "a step's time", "s")
            }),
            landmarks_true: world.len(),
            landmarks_mapped: totals.landmarks_mapped,
            landmarks_without_position: totals.landmarks_mapped.saturating_sub(
                landmarks.len()
                    + totals.landmarks_unidentified
                    + totals.landmarks_at_point.landmarks,
            ),
            landmarks_unidentified: totals.landmarks_unidentified,
            landmarks_at_point: totals.landmarks_at_point.landmarks,
            ate_odometry_m: u.figure(
                "ate_odometry_m",
                ate(&odo, |r| r.odometry),
                positions("odometry"),
            ),
            ate_estimate_m: u.figure(
                "ate_estimate_m",
                ate(&est, |r| r.estimate),
                positions("estimate"),
            ),
            ate_aligned_odometry_m: aligned(u, "ate_aligned_odometry_m", &odo, "odometry"),
            ate_aligned_estimate_m: aligned(u, "ate_aligned_estimate_m", &est, "estimate"),
            final_error_odometry_m: u.figure(
                "final_error_odometry_m",
                fin.odometry_error,
                positions("odometry"),
            ),
            final_error_estimate_m: u.figure(
                "final_error_estimate_m",
                fin.estimate_error,
                positions("estimate"),
            ),
            max_error_odometry_m: u.figure(
                "max_error_odometry_m",
                max(|e| e.odometry_error),
                positions("odometry"),
            ),
            max_error_estimate_m: u.figure(
                "max_error_estimate_m",
                max(|e| e.estimate_error),
                positions("estimate"),
            ),
            heading_rmse_odometry_deg: u.figure(
                "heading_rmse_odometry_deg",
                rms(errors.iter().map(|e| e.odometry_heading_error))
                    .unwrap_or(0.0)
                    .to_degrees(),
                headings("odometry"),
            ),
            heading_rmse_estimate_deg: u.figure(
                "heading_rmse_estimate_deg",
                rms(errors.iter().map(|e| e.estimate_heading_error))
                    .unwrap_or(0.0)
                    .to_degrees(),
                headings("estimate"),
            ),
            final_heading_error_odometry_deg: u.figure(
                "final_heading_error_odometry_deg",
                fin.odometry_heading_error.abs().to_degrees(),
                headings("odometry"),
            ),
            final_heading_error_estimate_deg: u.figure(
                "final_heading_error_estimate_deg",
                fin.estimate_heading_error.abs().to_degrees(),
                headings("estimate"),
            ),
            landmark_rmse_m: u.option(
                "landmark_rmse_m",
                landmark_rmse(&landmark_errors),
                "no mapped landmark names a world landmark with a known position",
                |v| not_finite(v, "a landmark's estimated or true position", "m"),
            ),
            landmarks_duplicate: duplicates(landmarks) + totals.landmarks_at_point.duplicates,
            landmarks_within_10cm: landmark_errors
                .iter()
                .filter(|e| e.error.is_some_and(|d| d <= 0.1))
                .count()
                + totals.landmarks_at_point.within_10cm,
            matches_accepted: totals.observations.matched,
            matches_wrong: totals.observations.wrong_matches,
            mean_nees: u.option("mean_nees", mean(nees.iter().copied()), no_nees, |v| {
                not_finite(v, "a NEES", "")
            }),
            nees_steps: nees.len(),
            nees_fraction_in_95: u.option(
                "nees_fraction_in_95",
                (!nees.is_empty()).then(|| {
                    nees.iter().filter(|&&n| band3.contains(n)).count() as f64 / nees.len() as f64
                }),
                no_nees,
                |v| not_finite(v, "a NEES", ""),
            ),
            mean_nis: u.option("mean_nis", mean(nis.iter().map(|(n, _)| *n)), no_nis, |v| {
                not_finite(v, "a NIS", "")
            }),
            mean_nis_per_dof: u.option(
                "mean_nis_per_dof",
                mean(
                    nis.iter()
                        .filter(|(_, d)| *d > 0)
                        .map(|(n, d)| n / *d as f64),
                ),
                if nis.is_empty() {
                    no_nis
                } else {
                    "no update has a NIS with a degree of freedom"
                },
                |v| not_finite(v, "a NIS", ""),
            ),
            ms_per_step: u.figure(
                "ms_per_step",
                1e3 * totals.seconds / totals.steps.max(1) as f64,
                |v| not_finite(v, "the wall-clock time", "ms"),
            ),
            cpu_ms_per_step: u.option(
                "cpu_ms_per_step",
                totals.cpu_seconds.map(|c| 1e3 * c / totals.steps.max(1) as f64),
                NO_CPU_CLOCK,
                |v| not_finite(v, "the CPU time", "ms"),
            ),
            total_seconds: u.figure("total_seconds", totals.seconds, |v| {
                not_finite(v, "the wall-clock time", "s")
            }),
            cpu_seconds: u.option("cpu_seconds", totals.cpu_seconds, NO_CPU_CLOCK, |v| {
                not_finite(v, "the CPU time", "s")
            }),
            observations: totals.observations,
            faults: totals
                .faults
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let key = |name: &str| format!("faults[{i}].{name}");
                    if f.recovered_after_s.is_none() {
                        u.0.insert(
                            key("recovered_after_s"),
                            format!(
                                "never recovered: the {} fault's position error was not back within 2σ on both axes for 1 s before the run's end",
                                f.kind
                            ),
                        );
                    }
                    FaultOutcome {
                        peak_error_m: u.figure(&key("peak_error_m"), f.peak_error_m, positions("estimate")),
                        ..f.clone()
                    }
                })
                .collect(),
            fault_detections_s: totals.fault_detections.to_vec(),
            undefined: BTreeMap::new(),
        };
        Ok(Self {
            undefined: undefined.0,
            ..summary
        })
    }
}

/// How many landmarks name a true landmark that an earlier one already names.
fn duplicates(landmarks: &[EstimatedLandmark]) -> usize {
    let mut seen = std::collections::HashSet::new();
    landmarks
        .iter()
        .filter(|l| !seen.insert(l.feature_id))
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::tests::record;
    use nalgebra::{Matrix3, Vector3};
    use vslam_geometry::Pose2;

    #[test]
    fn hand_computed_summary() {
        let o = Pose2::identity();
        let records = [
            // Odometry errors 0, 3, 4 → ATE √(25/3); estimate errors 0, 0.1, 0.2.
            record(0.0, o, o, o),
            StepRecord {
                nis: Some(4.0),
                nis_dof: 2,
                ..record(0.1, o, Pose2::new(3.0, 0.0, 0.0), Pose2::new(0.1, 0.0, 0.0))
            },
            StepRecord {
                nis: Some(2.0),
                nis_dof: 4,
                ..record(
                    0.2,
                    Pose2::new(1.0, 1.0, 3.1),
                    Pose2::new(1.0, 5.0, -3.1),
                    Pose2::new(1.0, 1.2, 3.0),
                )
            },
        ];
        let world = World::from_positions([Vector3::new(1.0, 2.0, 3.0), Vector3::zeros()]);
        let landmarks = [
            EstimatedLandmark {
                feature_id: 0,
                mean: Vector3::new(1.0, 2.0, 3.3),
                cov: Matrix3::identity() * 0.04,
            },
            EstimatedLandmark {
                feature_id: 1,
                mean: Vector3::new(0.4, 0.0, 0.0),
                cov: Matrix3::identity(),
            },
        ];
        let totals = RunTotals {
            steps: 3,
            first_t: 0.0,
            seconds: 0.006,
            cpu_seconds: Some(0.003),
            landmarks_mapped: 2,
            landmarks_unidentified: 0,
            landmarks_at_point: Default::default(),
            observations: ObservationCounts::default(),
            faults: &[],
            fault_detections: &[],
        };
        let s = Summary::compute(&records, &landmarks, &world, &totals).unwrap();
        assert_eq!((s.steps, s.evaluated_records), (3, 3));
        assert_eq!((s.landmarks_true, s.landmarks_mapped), (2, 2));
        assert!((s.ate_odometry_m - (25.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.ate_estimate_m - (0.05f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.final_error_odometry_m - 4.0).abs() < 1e-12);
        assert!((s.final_error_estimate_m - 0.2).abs() < 1e-12);
        assert!((s.max_error_odometry_m - 4.0).abs() < 1e-12);
        // Heading errors wrap: −3.1 − 3.1 = −6.2 ≡ 2π − 6.2 ≈ 0.0832.
        let wrapped = 2.0 * std::f64::consts::PI - 6.2;
        assert!((s.final_heading_error_odometry_deg - wrapped.to_degrees()).abs() < 1e-9);
        assert!((s.final_heading_error_estimate_deg - 0.1f64.to_degrees()).abs() < 1e-9);
        // NEES: 0, 0.01/0.01 = 1, 0.04/0.04 + 0.01/0.0025 = 5.
        assert!((s.mean_nees.unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(s.nees_steps, 3);
        // 0 is outside [0.2158, 9.348]; 1 and 5 are inside.
        assert!((s.nees_fraction_in_95.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.mean_nis, Some(3.0));
        assert_eq!(s.mean_nis_per_dof, Some(1.25));
        // Landmark errors 0.3 and 0.4: RMSE √(0.125).
        assert!((s.landmark_rmse_m.unwrap() - 0.125f64.sqrt()).abs() < 1e-12);
        assert!((s.ms_per_step - 2.0).abs() < 1e-12);
        let json = serde_json::to_value(&s).unwrap();
        for key in [
            "steps",
            "landmarks_true",
            "landmarks_mapped",
            "ate_odometry_m",
            "ate_estimate_m",
            "final_error_odometry_m",
            "final_error_estimate_m",
            "landmark_rmse_m",
            "mean_nees",
            "mean_nis",
            "ms_per_step",
            "heading_rmse_estimate_deg",
        ] {
            assert!(json.get(key).is_some(), "summary.json lacks {key}");
        }
    }

    /// Landmarks of no world landmark judged by the point under their corner add to the
    /// landmarks within 10 cm and to the mapped ones accounted for, not to the RMSE.
    #[test]
    fn landmarks_judged_at_their_point_count_within_10cm() {
        let o = Pose2::identity();
        let records = [record(0.0, o, o, o)];
        let world = World::from_positions([Vector3::zeros()]);
        let landmarks = [EstimatedLandmark {
            feature_id: 0,
            mean: Vector3::new(0.05, 0.0, 0.0),
            cov: Matrix3::identity(),
        }];
        let mut at_point = PointCheck::default();
        let far = Vector3::new(5.0, 0.0, 0.0);
        for (e, x) in [(0.02, 1.0), (0.1, 2.0), (0.3, 2.04), (f64::NAN, 3.0)] {
            at_point.add(e, &Vector3::new(x, 0.0, 0.0));
        }
        at_point.add(0.0, &far);
        assert_eq!(
            (
                at_point.landmarks,
                at_point.within_10cm,
                at_point.duplicates
            ),
            (5, 3, 1),
            "2.04 repeats 2.0"
        );
        let totals = RunTotals {
            steps: 1,
            first_t: 0.0,
            seconds: 0.001,
            cpu_seconds: None,
            landmarks_mapped: 7,
            landmarks_unidentified: 1,
            landmarks_at_point: at_point,
            observations: ObservationCounts::default(),
            faults: &[],
            fault_detections: &[],
        };
        let s = Summary::compute(&records, &landmarks, &world, &totals).unwrap();
        assert_eq!(s.landmarks_within_10cm, 4);
        assert_eq!(s.landmarks_at_point, 5);
        assert_eq!(s.landmarks_duplicate, 1);
        assert_eq!(s.landmarks_without_position, 0);
        assert!((s.landmark_rmse_m.unwrap() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn an_empty_run_is_an_error() {
        let totals = RunTotals {
            steps: 0,
            first_t: 0.0,
            seconds: 0.0,
            cpu_seconds: None,
            landmarks_mapped: 0,
            landmarks_unidentified: 0,
            landmarks_at_point: Default::default(),
            observations: ObservationCounts::default(),
            faults: &[],
            fault_detections: &[],
        };
        assert!(Summary::compute(&[], &[], &World::default(), &totals).is_err());
    }
}
