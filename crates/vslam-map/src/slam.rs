//! The SLAM pipeline: one [`Slam`] type, generic over the motion and observation models,
//! whose [`Slam::step`] runs the stages (paper §IV.A) and reports what happened.

use nalgebra::{Matrix3, SMatrix, SVector};
use vslam_ekf::{Ekf, Observations, UpdateOptions};
use vslam_geometry::Pose2;
use vslam_sensors::{InverseModel, MotionModel};

use crate::buffer::FeatureBuffer;
use crate::config::{Jacobians, SlamConfig};
use crate::prediction::StepPredictor;
use crate::report::{LandmarkInfo, MappedLandmark, Measurement, StepReport};
use crate::stages::initialize::Initialized;
use crate::stages::{Context, associate, initialize, predict, recover, retire, select, update};
use crate::state::MapState;
use crate::{FeatureId, LandmarkId, MapError};

/// EKF-SLAM over a robot state of dimension `R` (its first three components the planar
/// pose) and landmarks of dimension `L`, generic over the motion model (control dimension
/// `U`) and the observation/inverse model (measurement dimension `Z`).
///
/// # Example: range–bearing SLAM on a tiny noise-free world
/// ```
/// use nalgebra::{Matrix3, Vector2};
/// use vslam_geometry::Pose2;
/// use vslam_map::{FeatureId, Measurement, Slam, SlamConfig};
/// use vslam_sensors::{ObservationModel, RangeBearing, Unicycle};
///
/// let sensor = RangeBearing::new(0.05, 0.01);
/// // Start at the origin, known exactly (the paper's start).
/// let mut slam = Slam::new(Unicycle::default(), sensor, SlamConfig::default(),
///                          Pose2::identity(), Matrix3::zeros())?;
/// let world = [Vector2::new(3.0, 1.0), Vector2::new(2.0, -2.0)];
/// let mut truth = Pose2::identity();
/// for _ in 0..20 {
///     truth = Pose2::new(truth.x + 0.1, truth.y, 0.0);
///     let obs: Vec<_> = world.iter().enumerate().map(|(k, l)| Measurement {
///         feature: Some(FeatureId(k as u64)), setting: (), z: sensor.observe(&(), &truth, l).unwrap() }).collect();
///     // Odometry says 1 m/s for 0.1 s.
///     let report = slam.step(&Vector2::new(1.0, 0.0), 0.1, &obs)?;
///     assert!(report.rejected.is_empty());
/// }
/// assert_eq!(slam.num_landmarks(), 2);
/// assert!((slam.pose().x - truth.x).abs() < 1e-9);
/// # Ok::<(), vslam_map::MapError>(())
/// ```
#[derive(Debug)]
pub struct Slam<M, O, const R: usize, const U: usize, const Z: usize, const L: usize>
where
    O: InverseModel<Z, L>,
{
    motion: M,
    sensor: O,
    config: SlamConfig,
    /// The χ² gate threshold for Z degrees of freedom.
    gate: f64,
    state: MapState<R>,
    buffer: FeatureBuffer<O::Setting, Z>,
    /// The matched observations' linearizations (reused from step to step).
    lin: Observations,
}

impl<M, O, const R: usize, const U: usize, const Z: usize, const L: usize> Slam<M, O, R, U, Z, L>
where
    M: MotionModel<R, U>,
    O: InverseModel<Z, L>,
{
    /// A pipeline at robot state `start` (a [`Pose2`] for a pose-only robot) with
    /// covariance `start_cov` (the paper starts at the origin with zero covariance), and
    /// no landmarks. The configuration and both models' parameters are checked once here.
    ///
    /// # Errors
    /// [`MapError::InvalidConfig`] (naming the key), [`MapError::Sensor`] (a model's
    /// parameter), [`MapError::Ekf`] (a start that is not finite, a covariance that is
    /// not positive semidefinite).
    pub fn new(
        motion: M,
        sensor: O,
        config: SlamConfig,
        start: impl Into<SVector<f64, R>>,
        start_cov: SMatrix<f64, R, R>,
    ) -> Result<Self, MapError> {
        const { assert!(R >= 3, "a robot state starts with the pose (x, y, θ)") };
        config.validate()?;
        motion.validate()?;
        sensor.validate()?;
        let state = MapState::new(
            &start.into(),
            &start_cov,
            motion.angles(),
            sensor.landmark_angles(),
            motion.odometry_parameters(),
            config.jacobians == Jacobians::ObservabilityConstrained,
            UpdateOptions {
                joseph: config.update.joseph(),
                threads: config.threads,
            },
        )?;
        Ok(Self {
            gate: vslam_ekf::chi2_quantile(Z, config.gate_probability)?,
            buffer: FeatureBuffer::new(config.init.buffer)?,
            motion,
            sensor,
            config,
            state,
            lin: Observations::new(),
        })
    }

    /// Runs one step: predict with `control` over `dt`, associate `observations` with the
    /// map, recover from a suspected odometry failure, update, retire landmarks that keep
    /// failing the gate, then buffer the unmatched observations and initialize the
    /// landmarks they complete.
    ///
    /// ```
    /// use nalgebra::{Matrix3, Vector2};
    /// use vslam_geometry::Pose2;
    /// use vslam_map::{FeatureId, Measurement, Slam, SlamConfig};
    /// use vslam_sensors::{RangeBearing, Unicycle};
    ///
    /// let mut slam = Slam::new(Unicycle::default(), RangeBearing::new(0.05, 0.01),
    ///                          SlamConfig::default(), Pose2::identity(), Matrix3::zeros())?;
    /// let seen = |range: f64| [Measurement { feature: Some(FeatureId(3)), setting: (),
    ///                                        z: Vector2::new(range, 0.0) }];
    /// // First sighting: a range–bearing landmark is initialized from one view.
    /// let report = slam.step(&Vector2::zeros(), 0.0, &seen(2.0))?;
    /// assert_eq!(report.initialized.len(), 1);
    /// // Drive 0.5 m towards it and see it again: the observation updates the filter.
    /// let report = slam.step(&Vector2::new(0.5, 0.0), 1.0, &seen(1.48))?;
    /// assert_eq!(report.matched.len(), 1);
    /// let (nis, dof) = report.step_nis.unwrap();
    /// assert_eq!(dof, 2);
    /// assert!(nis < vslam_ekf::chi2_quantile(2, 0.999)?);
    /// // A NaN reading is rejected with its reason; nothing else changes.
    /// let report = slam.step(&Vector2::zeros(), 0.1, &seen(f64::NAN))?;
    /// assert_eq!(report.rejected.len(), 1);
    /// // A negative time step is an error, and the pipeline is unchanged.
    /// assert!(slam.step(&Vector2::zeros(), -1.0, &[]).is_err());
    /// # Ok::<(), vslam_map::MapError>(())
    /// ```
    ///
    /// # Errors
    /// Only when the prediction cannot be made — `control` or `dt` unusable, the motion
    /// model refusing to linearize, a predicted covariance that is not finite — or, in
    /// compressed mode, when the estimator refuses the global update that leaving an area
    /// makes; the estimate is then unchanged (an area closed before a refused prediction
    /// stays closed). Problems with single observations are reported in
    /// [`StepReport::rejected`] and leave everything else untouched.
    pub fn step(
        &mut self,
        control: &SVector<f64, U>,
        dt: f64,
        observations: &[Measurement<O::Setting, Z>],
    ) -> Result<StepReport, MapError> {
        self.sync_area()?;
        let ctx = Context::new(&self.sensor, &self.config, self.gate);
        let (state, buffer, lin) = (&mut self.state, &mut self.buffer, &mut self.lin);
        predict::run(state, &self.motion, control, dt)?;
        let expired = predict::expire(state, buffer);
        let (usable, invalid) = associate::validate(ctx.sensor, observations);
        let mut matches = associate::run(ctx, state, observations, &usable, lin, None);
        let recovered = recover::run(ctx, state, observations, &matches, lin);
        if let Some(r) = &recovered {
            matches = associate::run(ctx, state, observations, &usable, lin, r.at.as_ref());
            matches.exclude(lin, &r.outliers);
        }
        let fault_suspected = recovered.is_some();
        let held_out = select::run(ctx.config, &state.ekf, &mut matches, lin, fault_suspected);
        let updated = update::run(ctx, state, observations, &matches.matched, lin, &held_out);
        let gated = [matches.gated.as_slice(), &updated.gated].concat();
        let retired = retire::run(state, &ctx.config.retire, &updated.applied, &gated);
        let unmatched = matches.unmatched(&usable, observations.len());
        let initialized = initialize::run(ctx, state, buffer, observations, &unmatched);
        Ok(StepReport::assemble(
            state,
            Stages {
                expired,
                invalid,
                matches,
                updated,
                gated,
                retired,
                initialized,
                fault_suspected,
            },
        ))
    }

    /// In compressed mode, closes the area the robot has left (noting the step it closed
    /// at) and opens one where it is (see `area.rs`).
    fn sync_area(&mut self) -> Result<(), MapError> {
        let (sensor, config) = (&self.sensor, self.config.compressed.as_ref());
        if self
            .state
            .sync_area(config, |l| plane_point::<O, Z, L>(sensor, l))?
        {
            self.state.area_closed_at = Some(self.state.step + 1);
        }
        Ok(())
    }

    /// What the map expects the sensor to see at the step `control` over `dt` would make,
    /// without making it: a [`Predictor`](crate::Predictor) of each mapped landmark's
    /// measurement and innovation covariance at the predicted robot state (for active
    /// search in an image). Errors in `control` or `dt` come back from its `predict`.
    pub fn predictor(
        &self,
        control: &SVector<f64, U>,
        dt: f64,
    ) -> StepPredictor<'_, M, O, R, U, Z, L> {
        StepPredictor::new(self, control, dt)
    }

    /// The configuration.
    pub fn config(&self) -> &SlamConfig {
        &self.config
    }

    /// The motion model.
    pub fn motion(&self) -> &M {
        &self.motion
    }

    /// The observation model.
    pub fn sensor(&self) -> &O {
        &self.sensor
    }

    /// The filter (mean, covariance, layout). In compressed mode
    /// ([`SlamConfig::compressed`]) while an area is open, it is the area's local filter
    /// (the robot, the pose clones, the area's landmarks and the area's tracker block);
    /// [`synchronize`](Self::synchronize) first for the full one.
    pub fn ekf(&self) -> &Ekf {
        &self.state.ekf
    }

    /// In compressed mode, closes the open area (the global update, one pass over the
    /// full covariance): afterwards [`ekf`](Self::ekf) is the full filter, up to date,
    /// until the next step opens a new area. Returns whether an area was open; without
    /// compressed mode it does nothing.
    ///
    /// # Errors
    /// The estimator's refusal of the global update; nothing changes then.
    pub fn synchronize(&mut self) -> Result<bool, MapError> {
        self.state.close_area()
    }

    /// The buffer of unmatched observations.
    pub fn buffer(&self) -> &FeatureBuffer<O::Setting, Z> {
        &self.buffer
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.state.step
    }

    /// Time \[s\] (sum of the steps' dt).
    pub fn time(&self) -> f64 {
        self.state.time
    }

    /// The robot state estimate (R).
    pub fn robot_state(&self) -> SVector<f64, R> {
        self.state.robot()
    }

    /// The robot state's covariance (R×R).
    pub fn robot_covariance(&self) -> SMatrix<f64, R, R> {
        let c = self.state.ekf.covariance();
        SMatrix::from_fn(|i, j| c[(i, j)])
    }

    /// The robot pose estimate (the first three components of the robot state).
    pub fn pose(&self) -> Pose2 {
        self.state.pose()
    }

    /// The robot pose covariance.
    pub fn pose_covariance(&self) -> Matrix3<f64> {
        self.state.pose_covariance()
    }

    /// Number of landmarks in the map (pose clones excluded).
    pub fn num_landmarks(&self) -> usize {
        self.state.landmarks.len()
    }

    /// Bookkeeping of every landmark, in id order.
    pub fn landmark_infos(&self) -> impl Iterator<Item = &LandmarkInfo> {
        self.state.landmarks.values()
    }

    /// One landmark's bookkeeping, if it is in the map.
    pub fn landmark_info(&self, id: LandmarkId) -> Option<&LandmarkInfo> {
        self.state.landmarks.get(&id)
    }

    /// The landmark of a feature, if mapped.
    pub fn landmark_of(&self, feature: FeatureId) -> Option<LandmarkId> {
        self.state.landmark_of(Some(feature))
    }

    /// One landmark's estimate.
    ///
    /// # Errors
    /// [`MapError::UnknownLandmark`] if it is not in the map.
    pub fn landmark(&self, id: LandmarkId) -> Result<MappedLandmark<L>, MapError> {
        let info = *self
            .state
            .landmarks
            .get(&id)
            .ok_or(MapError::UnknownLandmark(id))?;
        // Exact outside an open area too (compressed mode): see `area.rs`.
        Ok(mapped(info, &self.state.landmark_estimate(id)?))
    }

    /// Every landmark's estimate, in id order.
    pub fn landmarks(&self) -> Vec<MappedLandmark<L>> {
        // Those outside an open area (compressed mode) are read together (ψ once).
        let state = &self.state;
        let outside: Vec<LandmarkId> = (state.landmarks.keys().copied())
            .filter(|&id| !state.ekf.contains(id))
            .collect();
        let mut read: std::collections::HashMap<_, _> = state
            .passive_estimates(&outside)
            .map(|v| outside.iter().copied().zip(v).collect())
            .unwrap_or_default();
        (state.landmarks.iter())
            .filter_map(|(&id, &info)| {
                let e = match read.remove(&id) {
                    Some(e) => e,
                    None => state.landmark_estimate(id).ok()?,
                };
                Some(mapped(info, &e))
            })
            .collect()
    }

    /// Forgets the buffered views of features that will not be seen again (a tracker's
    /// ended tracks), with the pose clones only they used; returns how many were
    /// buffered. Features not in the buffer are ignored.
    pub fn forget_features(&mut self, features: &[FeatureId]) -> usize {
        let mut gone = Vec::new();
        for &f in features {
            gone.extend(self.buffer.take(f));
        }
        initialize::release_clones(&mut self.state, &self.buffer, &gone);
        gone.len()
    }

    /// Removes a landmark (exact marginalization).
    ///
    /// # Errors
    /// [`MapError::UnknownLandmark`] if it is not mapped.
    pub fn remove_landmark(&mut self, id: LandmarkId) -> Result<(), MapError> {
        self.state.remove_landmark(id)
    }
}

/// The results of a step's stages, from which its report is assembled.
struct Stages {
    expired: usize,
    invalid: Vec<crate::Rejection>,
    matches: associate::Matches,
    updated: update::Updated,
    gated: Vec<(usize, LandmarkId, f64)>,
    retired: Vec<LandmarkId>,
    initialized: Initialized,
    fault_suspected: bool,
}

impl StepReport {
    /// The report of a step from its stages' results.
    fn assemble<const R: usize>(state: &MapState<R>, s: Stages) -> Self {
        let (updated, init) = (s.updated, s.initialized);
        let mut rejected = s.invalid;
        rejected.extend(s.matches.rejected);
        rejected.extend(updated.rejected);
        rejected.extend(init.rejected);
        let mut removed = s.retired;
        removed.extend(init.removed);
        StepReport {
            step: state.step,
            time: state.time,
            expired: s.expired,
            matched: updated.applied,
            nis: updated.nis,
            step_nis: updated.step_nis,
            gated_out: s.gated,
            buffered: init.buffered,
            buffer_full: init.buffer_full,
            initialized: init.initialized,
            removed,
            rejected,
            init_failures: init.init_failures,
            replayed: init.replayed,
            replay_gated: init.replay_gated,
            iterations: updated.iterations,
            iterated_cost: updated.iterated_cost,
            update_error: updated.error,
            update_parts: updated.parts,
            fault_suspected: s.fault_suspected,
            fault_open: state.fault_inflated_at.is_some(),
            parameters_held: updated.parameters_held,
            consensus_hypotheses: s.matches.hypotheses,
            consensus_held_out: s.matches.held_out.len(),
            outside_area: s.matches.outside_area,
            over_budget: s.matches.over_budget,
            global_update: state.area_closed_at == Some(state.step),
            consensus_rescued: updated.rescued,
        }
    }
}

/// A landmark's point in the plane, for choosing a local area (`None`: no point).
fn plane_point<O: InverseModel<Z, L>, const Z: usize, const L: usize>(
    sensor: &O,
    mean: &[f64],
) -> Option<[f64; 2]> {
    (mean.len() == L)
        .then(|| SVector::<f64, L>::from_column_slice(mean))
        .and_then(|l| sensor.landmark_point(&l))
        .map(|(p, _)| [p[0], p[1]])
}

/// A landmark's estimate as the pipeline reports it (`e` has the landmark's dimension L).
fn mapped<const L: usize>(info: LandmarkInfo, e: &vslam_ekf::BlockEstimate) -> MappedLandmark<L> {
    MappedLandmark {
        info,
        mean: SVector::<f64, L>::from_column_slice(&e.mean),
        cov: SMatrix::<f64, L, L>::from_fn(|i, j| e.cov[(i, j)]),
    }
}
