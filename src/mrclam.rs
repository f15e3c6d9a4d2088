//! SLAM on the UTIAS MRCLAM dataset (Leung et al., IJRR 2011) with the planar
//! range–bearing or bearing-only models (two-view triangulation into Euclidean or
//! inverse-depth landmarks, or one-view inverse depth): the loader of `vslam-datasets`,
//! the pipeline of `vslam-map`, and the metrics, files and figures of `vslam-sim`.
//!
//! The run starts from the ground-truth pose at the first odometry time of the delayed
//! odometry (so no alignment is needed) and is evaluated, every `record_every_s`,
//! wherever ground truth exists.
//!
//! Default noise parameters, chosen from the data (the data README's measured properties,
//! and residuals of the odometry and the measurements against the motion-capture truth,
//! pooled over the five robots; the derivation is in docs/mrclam-notes.md):
//! - bearing σ 0.02 rad (robust σ 0.006–0.018 rad plus a small per-robot bias);
//! - range σ 0.15 m (robust σ 0.05 m at 1–2 m growing to ≈ 0.2 m beyond 4 m; the
//!   optional `range_fraction` models that growth, and is off by default because it did
//!   not help here);
//! - odometry as a noise density at 1 s: σ_v = 0.005 m/s + 10 % of |v| and
//!   σ_ω = 0.015 rad/s + 10 % of |ω| (the 1 s heading residual has an RMS of 0.012 rad
//!   while driving straight and 0.03–0.04 rad while turning at 0.2–0.4 rad/s); its time
//!   stamps delayed by 0.2 s (its turn rates lead the truth by 0.20–0.25 s) and scaled by
//!   0.93 (v) and 0.94 (ω), the middle of the measured true/reported ratios;
//! - a χ² gate at 0.99999: with barcodes the gate only guards against outliers, and the
//!   bearing tails (up to 0.09 rad, 4.5 σ) are real measurements, not misreads;
//! - observability-constrained Jacobians (`vslam_map::SlamConfig::observability_constrained`).
//!   Without them the filter gains heading information that no relative measurement holds
//!   while the robot sees only landmarks it has just mapped after a blind stretch. It then
//!   holds a heading tens of degrees off with a σ of a few degrees and rejects or
//!   under-weights the loop closure that would correct it (robots 4 and 5 lose most);
//! - bearing-only only ([`MrclamOptions::for_model`]): a landmark whose observations fail
//!   the gate 5 times in a row is dropped and mapped again
//!   (`vslam_map::SlamConfig::drop_after_gated`). Landmarks triangulated from a poor pair
//!   of views otherwise stay wrong and are gated thousands of times. Range–bearing
//!   landmarks do not need it (it changes nothing there with known association), and with
//!   nearest-neighbour association it drops good landmarks;
//! - both two-view bearing-only models: up to 16 later sightings of a feature waiting for
//!   parallax are kept, each with a clone of its pose, and applied once the landmark is
//!   initialized (`vslam_map::SlamConfig::replay_views`). Without that, the sightings
//!   taken while the parallax grows (often tens of them) are thrown away.
//! - the one-view inverse-depth model ([`PlanarModel::BearingInverseDepth`]): a new landmark's
//!   inverse depth starts at ρ₀ = 0.4 ± 0.4 m⁻¹. Its 95 % region, −0.4 to 1.2 m⁻¹, holds
//!   every depth from 0.83 m to infinity; the nearest landmark sighting in the data is at
//!   0.94 m (0.5th percentile 1.14 m, median 3.6 m). This is the recipe of Civera et al.
//!   (a prior that holds infinity and the nearest depth), not a fit:
//!   docs/mrclam-notes.md gives what other priors do. Landmarks are dropped after 5 gated
//!   observations, as for the two-view models.
//! - the two-view inverse-depth model ([`PlanarModel::BearingTwoViewInverseDepth`]):
//!   initialization at 5° of parallax and 3 iterations per update, with the replay and
//!   dropping of the Euclidean two-view model. The inverse depth of a pair of views is
//!   nearly linear in its bearings, so it needs far less parallax than a Euclidean point;
//!   iterating deals with bearings taken while the position σ is as large as the range.
//!   Both were chosen on the five robots; docs/mrclam-notes.md gives the grid around them.
//!
//! The odometry baseline (`ate_odometry_m`) is dead reckoning of the *raw* odometry, as in
//! the data README.

use std::time::Instant;

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector1, Vector2, Vector3};
use vslam_datasets::{MeasurementRow, MrclamRobot, aligned_ate_rmse, ate_rmse};
use vslam_geometry::Pose2;
use vslam_map::{Association, BufferConfig, FeatureId, Measurement, Slam, SlamConfig};
use vslam_sensors::{
    BearingOnly, InverseDepthBearing, InverseModel, PlanarFov, RangeBearing, TwoViewInverseDepth,
    Unicycle, UnicycleNoise,
};
use vslam_sim::{DeadReckoning, EstimatedLandmark, StepRecord, World, WorldLandmark};

/// Which planar sensor model to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanarModel {
    /// Range and bearing; a landmark is initialized from its first sighting.
    RangeBearing,
    /// Bearing only; a landmark is triangulated from two sightings with enough parallax.
    Bearing,
    /// Bearing only over inverse-depth landmarks (x₀, y₀, φ, ρ): a landmark enters the
    /// map at its first sighting with its inverse depth from a prior, and every later
    /// sighting refines it (`vslam_sensors::InverseDepthBearing`).
    BearingInverseDepth,
    /// Bearing only over inverse-depth landmarks anchored at the first of two views with
    /// enough parallax, the depth from where the second view's ray crosses the first
    /// (`vslam_sensors::TwoViewInverseDepth`): delayed two-view initialization, with a
    /// parametrization that stays near-linear at small parallax.
    BearingTwoViewInverseDepth,
}

/// Options of a MRCLAM run.
#[derive(Debug, Clone, PartialEq)]
pub struct MrclamOptions {
    /// Sensor model.
    pub model: PlanarModel,
    /// Association: known (barcode) or nearest neighbour.
    pub association: Association,
    /// Range σ \[m\].
    pub sigma_range: f64,
    /// The part of the range σ that grows with range (σ_r² = σ_range² + (fraction·r)²).
    pub range_fraction: f64,
    /// Bearing σ \[rad\].
    pub sigma_bearing: f64,
    /// Odometry noise (a density at `reference_dt`).
    pub odometry: UnicycleNoise,
    /// Odometry time-stamp delay \[s\] added to every odometry row.
    pub odometry_delay_s: f64,
    /// Scale applied to the reported forward velocity (true / reported).
    pub scale_v: f64,
    /// Scale applied to the reported turn rate (true / reported).
    pub scale_omega: f64,
    /// χ² gate probability.
    pub gate_probability: f64,
    /// Minimum parallax of a bearing-only initialization \[deg\].
    pub parallax_deg: f64,
    /// Prior inverse depth of a new inverse-depth landmark \[1/m\].
    pub rho_prior: f64,
    /// Prior σ of the inverse depth \[1/m\].
    pub sigma_rho: f64,
    /// Only the first `duration_s` seconds, counted from the estimate's start at the first
    /// delayed odometry stamp (None: the whole run).
    pub duration_s: Option<f64>,
    /// Interval between evaluated records \[s\].
    pub record_every_s: f64,
    /// Odometry-failure recovery of the pipeline (see `vslam_map::FaultRecovery`).
    pub fault_recovery: Option<vslam_map::FaultRecovery>,
    /// Iterations of each update (1: plain EKF; more: iterated EKF).
    pub iterations: usize,
    /// Observability-constrained Jacobians (see
    /// `vslam_map::SlamConfig::observability_constrained`).
    pub observability_constrained: bool,
    /// Remove a landmark after this many consecutive gated observations (see
    /// `vslam_map::SlamConfig::drop_after_gated`).
    pub drop_after_gated: Option<u32>,
    /// Later buffered sightings kept per feature and applied once its landmark is
    /// initialized (see `vslam_map::SlamConfig::replay_views`; 0: none).
    pub replay_views: usize,
}

impl Default for MrclamOptions {
    fn default() -> Self {
        Self {
            model: PlanarModel::RangeBearing,
            association: Association::Known,
            sigma_range: 0.15,
            range_fraction: 0.0,
            sigma_bearing: 0.02,
            odometry: UnicycleNoise {
                sigma_v: 0.005,
                sigma_omega: 0.015,
                k_v: 0.1,
                k_omega: 0.1,
                reference_dt: Some(1.0),
            },
            odometry_delay_s: 0.2,
            scale_v: 0.93,
            scale_omega: 0.94,
            gate_probability: 0.99999,
            parallax_deg: 10.0,
            rho_prior: 0.4,
            sigma_rho: 0.4,
            duration_s: None,
            record_every_s: 0.1,
            fault_recovery: None,
            iterations: 1,
            observability_constrained: true,
            drop_after_gated: None,
            replay_views: 0,
        }
    }
}

impl MrclamOptions {
    /// Checks the options this module uses itself (the models and the pipeline check
    /// theirs when they are built): a finite odometry delay, finite scales > 0, a finite
    /// evaluation interval ≥ 0, a finite duration > 0 and a finite parallax ≥ 0. The error
    /// names the option. The inverse-depth prior (finite, > 0) is checked for every model,
    /// like the parallax, so that a bad value never reaches `summary.json` unnoticed.
    pub fn validate(&self) -> Result<(), MrclamError> {
        let bad = |name, value, reason| {
            Err(MrclamError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        if !self.odometry_delay_s.is_finite() {
            return bad("odometry_delay_s", self.odometry_delay_s, "must be finite");
        }
        for (name, v) in [("scale_v", self.scale_v), ("scale_omega", self.scale_omega)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be finite and > 0");
            }
        }
        if !(self.record_every_s.is_finite() && self.record_every_s >= 0.0) {
            return bad(
                "record_every_s",
                self.record_every_s,
                "must be finite and ≥ 0",
            );
        }
        if let Some(d) = self.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return bad("duration_s", d, "must be finite and > 0");
        }
        if !(self.parallax_deg.is_finite() && self.parallax_deg >= 0.0) {
            return bad("parallax_deg", self.parallax_deg, "must be finite and ≥ 0");
        }
        for (name, v) in [("rho_prior", self.rho_prior), ("sigma_rho", self.sigma_rho)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be finite and > 0");
            }
        }
        Ok(())
    }

    /// The defaults for one model: [`MrclamOptions::default`] with `model` set, for every
    /// bearing-only model `drop_after_gated = Some(5)`, for the two two-view ones
    /// `replay_views = 16` (the one-view inverse-depth model has no views waiting), and
    /// for the two-view inverse-depth one `parallax_deg = 5` and `iterations = 3`.
    pub fn for_model(model: PlanarModel) -> Self {
        let bearing = matches!(
            model,
            PlanarModel::Bearing | PlanarModel::BearingTwoViewInverseDepth
        );
        let bearing_only = bearing || model == PlanarModel::BearingInverseDepth;
        Self {
            model,
            drop_after_gated: bearing_only.then_some(5),
            replay_views: if bearing { 16 } else { 0 },
            ..if model == PlanarModel::BearingTwoViewInverseDepth {
                Self {
                    parallax_deg: 5.0,
                    iterations: 3,
                    ..Self::default()
                }
            } else {
                Self::default()
            }
        }
    }
}

/// What a MRCLAM run produced.
#[derive(Debug, Clone)]
pub struct MrclamRun {
    /// Evaluated records (where ground truth exists).
    pub records: Vec<StepRecord>,
    /// The final map (z = 0).
    pub landmarks: Vec<EstimatedLandmark>,
    /// The landmark truth as a world (ids = subjects).
    pub world: World,
    /// Steps run.
    pub steps: usize,
    /// Observations used in updates, gated out, and rejected.
    pub matched: usize,
    /// Observations that failed the gate.
    pub gated_out: usize,
    /// Observations rejected as unusable.
    pub rejected: usize,
    /// Summary values (the keys of `summary.json`).
    pub summary: serde_json::Value,
}

/// Errors of a MRCLAM run.
#[derive(Debug, thiserror::Error)]
pub enum MrclamError {
    /// The pipeline refused something.
    #[error("SLAM: {0}")]
    Map(#[from] vslam_map::MapError),
    /// The model refused its parameters.
    #[error("model: {0}")]
    Sensor(#[from] vslam_sensors::SensorError),
    /// Ground truth does not cover the first odometry time (raw, or shifted by the delay).
    #[error(
        "no ground truth at the first odometry time (raw or delayed): cannot start from the true pose"
    )]
    NoStartPose,
    /// Nothing to evaluate.
    #[error("no step has ground truth to evaluate against")]
    NothingEvaluated,
    /// An option of the run is out of range (see [`MrclamOptions::validate`]).
    #[error("invalid option {name} = {value}: {reason}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
}

fn map_config(o: &MrclamOptions) -> SlamConfig {
    SlamConfig {
        association: o.association,
        gate_probability: o.gate_probability,
        min_parallax_rad: o.parallax_deg.to_radians(),
        buffer: BufferConfig {
            max_age_s: 120.0,
            max_entries: 64,
        },
        fault_recovery: o.fault_recovery,
        iterations: o.iterations,
        observability_constrained: o.observability_constrained,
        drop_after_gated: o.drop_after_gated,
        replay_views: o.replay_views,
        ..SlamConfig::default()
    }
}

/// Runs SLAM on one robot's data.
///
/// # Errors
/// [`MrclamError::InvalidOption`] for options out of range, [`MrclamError::Sensor`] and
/// [`MrclamError::Map`] when a model or the pipeline refuses its parameters,
/// [`MrclamError::NoStartPose`] without ground truth at the first odometry time (raw, or
/// shifted by the delay), and
/// [`MrclamError::NothingEvaluated`] when no step has ground truth.
pub fn run(robot: &MrclamRobot, options: &MrclamOptions) -> Result<MrclamRun, MrclamError> {
    options.validate()?;
    let mut shifted = robot.clone();
    for r in &mut shifted.odometry {
        r.t += options.odometry_delay_s;
        r.v *= options.scale_v;
        r.omega *= options.scale_omega;
    }
    // The estimate starts from the true pose at the first odometry time of the odometry it
    // runs on, the delayed one: a row stamped t describes the motion from t + delay, so
    // the true pose at the stamp would leave out the motion of the first `delay` seconds,
    // which no row covers (0.06 rad of heading on robot 2, which starts turning). The
    // raw dead-reckoning baseline starts at its own first stamp.
    let start = shifted.start_pose().ok_or(MrclamError::NoStartPose)?;
    // `duration_s` counts from there too.
    let t0 = shifted
        .first_odometry_time()
        .ok_or(MrclamError::NoStartPose)?;
    let steps = match options.duration_s {
        Some(d) => shifted.steps_until(t0 + d),
        None => shifted.steps(),
    };
    let fov = PlanarFov::default();
    match options.model {
        PlanarModel::RangeBearing => {
            let sensor = RangeBearing {
                sigma_range: options.sigma_range,
                range_fraction: options.range_fraction,
                sigma_bearing: options.sigma_bearing,
                fov,
            };
            drive(
                robot,
                &steps,
                sensor,
                start,
                options,
                |m| Vector2::new(m.range, m.bearing),
                euclidean,
            )
        }
        PlanarModel::Bearing => {
            let sensor = BearingOnly {
                sigma_bearing: options.sigma_bearing,
                fov,
                ..BearingOnly::new(options.sigma_bearing)
            };
            drive(robot, &steps, sensor, start, options, bearing_of, euclidean)
        }
        PlanarModel::BearingTwoViewInverseDepth => {
            let sensor = TwoViewInverseDepth {
                fov,
                ..TwoViewInverseDepth::new(options.sigma_bearing)
            };
            drive(
                robot,
                &steps,
                sensor,
                start,
                options,
                bearing_of,
                inverse_depth_position,
            )
        }
        PlanarModel::BearingInverseDepth => {
            let sensor = InverseDepthBearing {
                fov,
                ..InverseDepthBearing::new(
                    options.sigma_bearing,
                    options.rho_prior,
                    options.sigma_rho,
                )
            };
            drive(
                robot,
                &steps,
                sensor,
                start,
                options,
                bearing_of,
                inverse_depth_position,
            )
        }
    }
}

/// The position and covariance of a Euclidean planar landmark: itself.
fn euclidean(m: &Vector2<f64>, c: &Matrix2<f64>) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    Some((*m, *c))
}

/// The position and covariance of an inverse-depth landmark; none when ρ ≤ 0.
fn inverse_depth_position(
    m: &SVector<f64, 4>,
    c: &SMatrix<f64, 4, 4>,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let (p, j) = InverseDepthBearing::point(m).ok()?;
    Some((p, j * c * j.transpose()))
}

/// The bearing of a measurement row, for the bearing-only models.
fn bearing_of(m: &MeasurementRow) -> Vector1<f64> {
    Vector1::new(m.bearing)
}

/// Runs the pipeline with `sensor` from `start` over `steps`, and evaluates it.
fn drive<O, const Z: usize, const L: usize>(
    robot: &MrclamRobot,
    steps: &[vslam_datasets::Step],
    sensor: O,
    start: Pose2,
    options: &MrclamOptions,
    z_of: impl Fn(&MeasurementRow) -> SVector<f64, Z>,
    position: impl Fn(&SVector<f64, L>, &SMatrix<f64, L, L>) -> Option<(Vector2<f64>, Matrix2<f64>)>,
) -> Result<MrclamRun, MrclamError>
where
    O: InverseModel<Z, L, Setting = ()>,
{
    let motion = Unicycle::new(options.odometry)?;
    let mut slam = Slam::new(motion, sensor, map_config(options), start, Matrix3::zeros())?;
    // The baseline: dead reckoning of the raw (unshifted, unscaled) odometry from the true
    // pose at its first stamp, sampled at the record times.
    let raw_start = robot.start_pose().ok_or(MrclamError::NoStartPose)?;
    let raw: Vec<(f64, Pose2)> = {
        let mut dr = DeadReckoning::new(raw_start);
        let t_end = steps.last().map_or(f64::NEG_INFINITY, |s| s.t);
        robot
            .steps()
            .iter()
            .take_while(|s| s.t <= t_end + 1.0)
            .map(|s| {
                let odometry = vslam_sensors::Odometry::new(s.control.v, s.control.omega);
                Ok((s.t, dr.update(&odometry, s.dt)?))
            })
            .collect::<Result<_, MrclamError>>()?
    };
    // (With no raw step up to the end, dead reckoning stays at the start pose.)
    let raw_at = |t: f64| {
        let i = raw.partition_point(|(rt, _)| *rt <= t);
        raw.get(i.saturating_sub(1)).map_or(raw_start, |r| r.1)
    };
    let mut records = Vec::new();
    let (mut matched, mut gated_out, mut rejected, mut wrong_matches) = (0, 0, 0, 0);
    let (mut replayed, mut replay_gated) = (0, 0);
    let mut last_record = f64::NEG_INFINITY;
    let mut step_seconds = 0.0;
    let mut steps_since_record = 0usize;
    let mut total_seconds = 0.0;
    for step in steps {
        let u = Vector2::new(step.control.v, step.control.omega);
        let obs: Vec<Measurement<(), Z>> = step
            .measurements
            .iter()
            .map(|m| Measurement {
                feature: Some(FeatureId(u64::from(m.subject))),
                setting: (),
                z: z_of(m),
            })
            .collect();
        let clock = Instant::now();
        let report = slam.step(&u, step.dt, &obs)?;
        let seconds = clock.elapsed().as_secs_f64();
        step_seconds += seconds;
        total_seconds += seconds;
        steps_since_record += 1;
        matched += report.matched.len();
        // A match is wrong when the landmark was mapped from another barcode's sightings
        // (only possible when barcodes are not used for matching; the landmarks stand in
        // pairs and triples 0.18–0.25 m apart, closer than the measurement noise).
        wrong_matches += report
            .matched
            .iter()
            .filter(|(i, id)| {
                let subject = step.measurements[*i].subject;
                slam.landmark_info(*id)
                    .and_then(|l| l.feature)
                    .is_some_and(|f| f.0 != u64::from(subject))
            })
            .count();
        gated_out += report.gated_out.len();
        replayed += report.replayed;
        replay_gated += report.replay_gated;
        rejected += report.rejected.len();
        if step.t - last_record >= options.record_every_s
            && let Some(truth) = robot.groundtruth.interpolate(step.t)
        {
            records.push(StepRecord {
                t: step.t,
                truth,
                odometry: raw_at(step.t),
                estimate: slam.pose(),
                estimate_cov: slam.pose_covariance(),
                nis: report.step_nis.map(|n| n.0),
                nis_dof: report.step_nis.map_or(0, |n| n.1),
                landmarks_mapped: slam.num_landmarks(),
                step_seconds: step_seconds / steps_since_record as f64,
            });
            last_record = step.t;
            step_seconds = 0.0;
            steps_since_record = 0;
        }
    }
    if records.is_empty() {
        return Err(MrclamError::NothingEvaluated);
    }
    let world = World {
        landmarks: robot
            .landmarks
            .iter()
            .map(|l| WorldLandmark {
                id: u64::from(l.subject),
                position: Vector3::new(l.x, l.y, 0.0),
            })
            .collect(),
        room: None,
    };
    let landmarks: Vec<EstimatedLandmark> = slam
        .landmarks()
        .into_iter()
        .filter_map(|l| {
            let (p, c) = position(&l.mean, &l.cov)?;
            let mut cov = Matrix3::zeros();
            cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&c);
            Some(EstimatedLandmark {
                feature_id: l.info.feature?.0,
                mean: Vector3::new(p.x, p.y, 0.0),
                cov,
            })
        })
        .collect();
    let xy = |p: &Pose2| (p.x, p.y);
    let truth: Vec<_> = records.iter().map(|r| xy(&r.truth)).collect();
    let est: Vec<_> = records.iter().map(|r| xy(&r.estimate)).collect();
    let odo: Vec<_> = records.iter().map(|r| xy(&r.odometry)).collect();
    let dist = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    let last = records.len() - 1;
    let lm_errors: Vec<f64> = landmarks
        .iter()
        .filter_map(|l| {
            let t = world.landmarks.iter().find(|w| w.id == l.feature_id)?;
            Some(dist((l.mean.x, l.mean.y), (t.position.x, t.position.y)))
        })
        .collect();
    let landmark_rmse = (!lm_errors.is_empty())
        .then(|| (lm_errors.iter().map(|e| e * e).sum::<f64>() / lm_errors.len() as f64).sqrt());
    let d = &robot.dropped;
    let mut summary = serde_json::json!({
        "robot": robot.robot,
        "model": options_model_name(options),
        "association": match options.association { Association::Known => "known", Association::NearestNeighbour => "nearest", Association::Jcbb => "jcbb" },
        "steps": steps.len(),
        "evaluated_records": records.len(),
        "duration_s": records[last].t - steps.first().map_or(records[0].t, |s| s.t),
        "landmarks_true": world.landmarks.len(),
        "landmarks_mapped": slam.num_landmarks(),
        "ate_odometry_m": ate_rmse(&odo, &truth),
        "ate_estimate_m": ate_rmse(&est, &truth),
        "ate_aligned_estimate_m": aligned_ate_rmse(&est, &truth),
        "ate_aligned_odometry_m": aligned_ate_rmse(&odo, &truth),
        "final_error_odometry_m": dist(odo[last], truth[last]),
        "final_error_estimate_m": dist(est[last], truth[last]),
        "landmark_rmse_m": landmark_rmse,
        "ms_per_step": 1e3 * total_seconds / steps.len().max(1) as f64,
        "total_seconds": total_seconds,
        "observations_matched": matched,
        "wrong_matches": wrong_matches,
        "observations_gated_out": gated_out,
        "observations_rejected": rejected,
        "dropped": {
            "robot_sightings": d.robot_sightings,
            "unknown_barcodes": d.unknown_barcodes,
            "before_first_odometry": d.before_first_odometry,
            "superseded_odometry_rows": d.superseded_odometry,
            "why": "robot_sightings: barcodes of the other robots (subjects 1–5), not landmarks; unknown_barcodes: misread barcodes that are in no row of Barcodes.dat; before_first_odometry: sightings with no pose yet; superseded_odometry_rows: odometry rows followed by one with the same time stamp (0 s interval)",
        },
        "options": {
            "sigma_range_m": options.sigma_range,
            "sigma_bearing_rad": options.sigma_bearing,
            "odometry_sigma_v": options.odometry.sigma_v,
            "odometry_sigma_omega": options.odometry.sigma_omega,
            "odometry_k_v": options.odometry.k_v,
            "odometry_k_omega": options.odometry.k_omega,
            "odometry_reference_dt_s": options.odometry.reference_dt,
            "odometry_delay_s": options.odometry_delay_s,
            "odometry_scale_v": options.scale_v,
            "odometry_scale_omega": options.scale_omega,
            "gate_probability": options.gate_probability,
            "parallax_deg": options.parallax_deg,
            "iterations": options.iterations,
            "range_fraction": options.range_fraction,
            "observability_constrained": options.observability_constrained,
            "drop_after_gated": options.drop_after_gated,
            "replay_views": options.replay_views,
        },
    });
    // Added after the literal, which is at serde_json's macro recursion limit.
    summary["observations_replayed"] = replayed.into();
    summary["observations_replay_gated"] = replay_gated.into();
    // Landmarks in the map with no Euclidean point (an inverse depth ≤ 0): left out of
    // map.csv and of landmark_rmse_m, counted here.
    summary["landmarks_without_position"] = (slam.num_landmarks() - landmarks.len()).into();
    summary["options"]["rho_prior_per_m"] = options.rho_prior.into();
    summary["options"]["sigma_rho_per_m"] = options.sigma_rho.into();
    Ok(MrclamRun {
        records,
        landmarks,
        world,
        steps: steps.len(),
        matched,
        gated_out,
        rejected,
        summary,
    })
}

fn options_model_name(o: &MrclamOptions) -> &'static str {
    match o.model {
        PlanarModel::RangeBearing => "range-bearing",
        PlanarModel::Bearing => "bearing",
        PlanarModel::BearingInverseDepth => "bearing-inverse-depth",
        PlanarModel::BearingTwoViewInverseDepth => "bearing-two-view-inverse-depth",
    }
}
