//! The SLAM pipeline: one [`Slam`] type, generic over the motion and observation models,
//! whose [`Slam::step`] runs predict → associate → update → manage (paper §IV.A) and
//! reports what happened.

use std::collections::{BTreeMap, HashMap};

use faer::Mat;
use nalgebra::{Matrix3, SMatrix, SVector};
use vslam_ekf::{Block, Ekf, LandmarkId, Observation, UpdateOptions};
use vslam_geometry::Pose2;
use vslam_sensors::{InverseModel, MotionModel, SensorError, View};

use crate::MapError;
use crate::association::{Candidate, JcbbConfig, jcbb, nearest_neighbour};
use crate::buffer::{BufferConfig, BufferedObservation, FeatureBuffer, LaterView};
use crate::convert::mat_from;

/// What identifies a feature across observations: a simulated feature id, a barcode, a
/// descriptor's cluster. It pairs buffered observations for initialization and, with
/// [`Association::Known`], matches observations to landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FeatureId(pub u64);

impl std::fmt::Display for FeatureId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "feature {}", self.0)
    }
}

/// One extracted observation of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement<S, const Z: usize> {
    /// What identifies the feature, if the sensor tells.
    pub feature: Option<FeatureId>,
    /// The sensor's articulation at capture (pan/tilt for the PTZ camera).
    pub setting: S,
    /// The measurement.
    pub z: SVector<f64, Z>,
}

/// How observations are matched to mapped landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Association {
    /// By [`FeatureId`], then gated.
    #[default]
    Known,
    /// Greedy nearest neighbour under the Mahalanobis gate, identities ignored.
    NearestNeighbour,
    /// Joint compatibility branch and bound, identities ignored.
    Jcbb,
}

/// Where the past pose of a two-view initialization comes from (DESIGN.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InitForm {
    /// The paper's: the pose *estimate* stored with the buffered observation, treated as
    /// uncorrelated with the present state (its covariance is added as noise).
    Seed,
    /// Consistent: the pose is cloned into the state at first sighting, the landmark is
    /// triangulated from clone + current pose, then the clone is marginalized.
    #[default]
    Cloned,
}

/// How the matched observations of a step update the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpdateMode {
    /// All in one stacked update.
    #[default]
    Block,
    /// One at a time, relinearizing (and re-gating) between them.
    Sequential,
}

/// Which landmark leaves a full map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RemovalRule {
    /// The one seen longest ago.
    #[default]
    LeastRecentlySeen,
    /// The one with the largest covariance trace (the least information lost).
    LeastInformative,
}

/// An upper bound on the number of landmarks in the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapLimit {
    /// Maximum number of landmarks (≥ 1).
    pub max_landmarks: usize,
    /// Which one to remove when a new one enters a full map.
    pub rule: RemovalRule,
}

/// Configuration of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlamConfig {
    /// Association method.
    pub association: Association,
    /// Probability of the χ² gate on the NIS (per observation; JCBB also jointly).
    pub gate_probability: f64,
    /// Block or sequential update.
    pub update: UpdateMode,
    /// Joseph-form covariance update.
    pub joseph: bool,
    /// Past-pose form of two-view initialization.
    pub init_form: InitForm,
    /// Minimum parallax between a buffered and a new view to triangulate \[rad\].
    pub min_parallax_rad: f64,
    /// Buffer limits.
    pub buffer: BufferConfig,
    /// Optional bound on the map size.
    pub map_limit: Option<MapLimit>,
    /// JCBB search limits.
    pub jcbb: JcbbConfig,
    /// Odometry-failure recovery (slip, lift): `None` disables it.
    pub fault_recovery: Option<FaultRecovery>,
    /// Linearizations of the block update: 1 is the plain EKF; more relinearize at the
    /// updated estimate (iterated EKF), which helps when the prior is far off (a long
    /// stretch without observations).
    ///
    /// The iterated EKF is Gauss–Newton on the MAP cost
    /// J(x) = ‖x − x₀‖²_P⁻¹ + Σ ‖z ⊖ h(x)‖²_R⁻¹ (x₀, P: the prior). Each iterate after
    /// the plain EKF step is kept only if it lowers J; the first that does not ends the
    /// iterations. Without that check Gauss–Newton can overshoot far: on MRCLAM a bearing
    /// seen while the position σ was about the range to the landmark turned the heading
    /// 1.7 rad, ending at an NIS of 1106. [`StepReport::iterations`] and
    /// [`StepReport::iterated_cost`] tell what happened. Each relinearization costs a copy
    /// of the filter and one update (O(n²)), kept or not, plus small solves for the cost
    /// (its prior term is wᵀ (S − R) w, in measurement space, so P⁻¹ is never formed).
    pub iterations: usize,
    /// Observability-constrained Jacobians (the OC-EKF of Huang, Mourikis & Roumeliotis,
    /// IJRR 2010). Relative measurements cannot tell where the whole map sits: a planar
    /// translation or rotation of the world (robot and landmarks together) leaves every
    /// measurement unchanged. A standard EKF loses that: its Jacobians are evaluated at
    /// estimates that move between steps, and it gains information about the global
    /// heading that no measurement holds, becomes overconfident and then refuses the
    /// loop closures that would correct it. With this on, the pipeline carries the three
    /// unobservable directions through every prediction and initialization and projects
    /// each observation Jacobian so that it is blind to them.
    pub observability_constrained: bool,
    /// Remove a landmark after this many consecutive steps in which it was observed and
    /// failed the gate, so that its feature is mapped again from fresh views (`None`:
    /// keep every landmark). Bearing-only landmarks triangulated from a poor pair of
    /// views otherwise stay wrong for good. Removals are listed in
    /// [`StepReport::removed`].
    pub drop_after_gated: Option<u32>,
    /// Keep up to this many of a buffered feature's later observations, each with a clone
    /// of the pose it was taken from, and apply them as updates (gated) once the feature's
    /// landmark is initialized from its two views: the sightings taken while the parallax
    /// grew then inform the map and, through the clones' correlations, the robot, instead
    /// of being discarded. When more arrive, the oldest kept one is dropped. `0` keeps only
    /// the first view (the paper's delayed initialization). Needs [`InitForm::Cloned`].
    ///
    /// Cost: every kept view holds a 3-dim pose clone in the state (shared by the features
    /// seen in the same step), so the state can grow by up to
    /// 3 · `replay_views` · `buffer.max_entries` entries, and every update is O(n²) in it.
    pub replay_views: usize,
}

/// Recovery from odometry failures: when most observations of mapped landmarks in a step
/// fail the gate, the odometry (not the map) is the likely culprit — the wheels slipped or
/// the robot was lifted. The robot block's covariance is then inflated by
/// diag(σ_xy², σ_xy², σ_θ²), which lets the camera pull the pose back, and the step's
/// association is redone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultRecovery {
    /// At least this many observations of mapped landmarks must be in the step.
    pub min_observations: usize,
    /// Only landmarks that have updated the filter at least this often count: young
    /// landmarks may be the wrong ones, and inflating the pose against them would let a
    /// few bad initializations drag the robot.
    pub min_times_seen: u64,
    /// Fraction of them failing the gate that triggers the recovery.
    pub gated_fraction: f64,
    /// Position inflation σ \[m\].
    pub sigma_xy: f64,
    /// Heading inflation σ \[rad\].
    pub sigma_theta: f64,
}

impl Default for FaultRecovery {
    fn default() -> Self {
        Self {
            min_observations: 3,
            min_times_seen: 10,
            gated_fraction: 0.5,
            sigma_xy: 0.5,
            sigma_theta: 0.3,
        }
    }
}

impl Default for SlamConfig {
    fn default() -> Self {
        Self {
            association: Association::Known,
            gate_probability: 0.999,
            update: UpdateMode::Block,
            joseph: false,
            init_form: InitForm::Cloned,
            min_parallax_rad: 5f64.to_radians(),
            buffer: BufferConfig::default(),
            map_limit: None,
            jcbb: JcbbConfig::default(),
            fault_recovery: Some(FaultRecovery::default()),
            iterations: 1,
            observability_constrained: false,
            drop_after_gated: None,
            replay_views: 0,
        }
    }
}

impl SlamConfig {
    /// Checks every field; errors name it.
    pub fn validate(&self) -> Result<(), MapError> {
        if self.iterations == 0 {
            return Err(MapError::InvalidConfig {
                name: "iterations",
                value: 0.0,
                reason: "must be ≥ 1",
            });
        }
        if self.replay_views > 0 && self.init_form == InitForm::Seed {
            return Err(MapError::InvalidConfig {
                name: "replay_views",
                value: self.replay_views as f64,
                reason: "needs init_form Cloned (a replayed view is applied against its clone)",
            });
        }
        if self.drop_after_gated == Some(0) {
            return Err(MapError::InvalidConfig {
                name: "drop_after_gated",
                value: 0.0,
                reason: "must be ≥ 1 (or None)",
            });
        }
        if let Some(f) = self.fault_recovery {
            if !(f.gated_fraction > 0.0 && f.gated_fraction <= 1.0) {
                return Err(MapError::InvalidConfig {
                    name: "fault_recovery.gated_fraction",
                    value: f.gated_fraction,
                    reason: "must be in (0, 1]",
                });
            }
            for (name, v) in [
                ("fault_recovery.sigma_xy", f.sigma_xy),
                ("fault_recovery.sigma_theta", f.sigma_theta),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(MapError::InvalidConfig {
                        name,
                        value: v,
                        reason: "must be finite and ≥ 0",
                    });
                }
            }
        }
        if !(self.gate_probability > 0.0 && self.gate_probability < 1.0) {
            return Err(MapError::InvalidConfig {
                name: "gate_probability",
                value: self.gate_probability,
                reason: "must be in (0, 1)",
            });
        }
        if !(self.min_parallax_rad >= 0.0 && self.min_parallax_rad < std::f64::consts::PI) {
            return Err(MapError::InvalidConfig {
                name: "min_parallax_rad",
                value: self.min_parallax_rad,
                reason: "must be in [0, π)",
            });
        }
        if let Some(l) = self.map_limit
            && l.max_landmarks == 0
        {
            return Err(MapError::InvalidConfig {
                name: "map_limit.max_landmarks",
                value: 0.0,
                reason: "must be ≥ 1",
            });
        }
        self.buffer.validate()
    }
}

/// What the map knows about one landmark besides its estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkInfo {
    /// Its block in the filter.
    pub id: LandmarkId,
    /// The feature it was initialized from.
    pub feature: Option<FeatureId>,
    /// Step at which it entered the map.
    pub created_step: u64,
    /// Last step at which an observation updated it.
    pub last_seen_step: u64,
    /// How many observations updated it.
    pub times_seen: u64,
}

/// A mapped landmark with its estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedLandmark<const L: usize> {
    /// Bookkeeping.
    pub info: LandmarkInfo,
    /// Mean.
    pub mean: SVector<f64, L>,
    /// Marginal covariance.
    pub cov: SMatrix<f64, L, L>,
}

/// Why an observation was not used.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// Index of the observation in the step's input.
    pub index: usize,
    /// The reason.
    pub error: MapError,
}

/// What one step did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepReport {
    /// Step number (1-based after the first call).
    pub step: u64,
    /// Time after the step \[s\].
    pub time: f64,
    /// Observations that updated a landmark: (index, landmark).
    pub matched: Vec<(usize, LandmarkId)>,
    /// NIS of each matched observation (same order as `matched`).
    pub nis: Vec<f64>,
    /// NIS of the step's stacked innovation and its degrees of freedom.
    pub step_nis: Option<(f64, usize)>,
    /// Observations of a mapped landmark that failed the gate: (index, landmark, NIS).
    pub gated_out: Vec<(usize, LandmarkId, f64)>,
    /// Observations put into (or kept waiting in) the buffer.
    pub buffered: Vec<usize>,
    /// Unmatched observations of new features refused because the buffer was full.
    pub buffer_full: Vec<usize>,
    /// Landmarks created: (index of the observation that completed them, landmark).
    pub initialized: Vec<(usize, LandmarkId)>,
    /// Landmarks removed by the map limit.
    pub removed: Vec<LandmarkId>,
    /// Observations that could not be used at all (NaN, behind the camera, …).
    pub rejected: Vec<Rejection>,
    /// Two-view initializations that failed (other than for too little parallax).
    pub init_failures: Vec<(usize, SensorError)>,
    /// Buffered later views applied to the landmarks initialized in this step (see
    /// [`SlamConfig::replay_views`]).
    pub replayed: usize,
    /// Relinearizations of the iterated update that lowered its cost and were kept (at
    /// most [`SlamConfig::iterations`] − 1; see there).
    pub iterations: usize,
    /// The iterated update's cost (prior term plus measurement residuals, see
    /// [`SlamConfig::iterations`]) after its first, plain EKF step and after the last kept
    /// iterate; `None` without iterations or when the cost could not be formed.
    pub iterated_cost: Option<(f64, f64)>,
    /// Buffered later views that failed the gate when replayed (not applied).
    pub replay_gated: usize,
    /// An update the filter refused (state unchanged by it).
    pub update_error: Option<MapError>,
    /// The step looked like an odometry failure and the pose covariance was inflated.
    pub fault_suspected: bool,
}

/// EKF-SLAM over a planar robot pose and point landmarks, generic over the motion model
/// (control dimension `U`) and the observation/inverse model (measurement dimension `Z`,
/// landmark dimension `L`).
#[derive(Debug)]
pub struct Slam<M, O, const U: usize, const Z: usize, const L: usize>
where
    O: InverseModel<Z, L>,
{
    motion: M,
    sensor: O,
    config: SlamConfig,
    ekf: Ekf,
    landmarks: BTreeMap<LandmarkId, LandmarkInfo>,
    by_feature: HashMap<FeatureId, LandmarkId>,
    buffer: FeatureBuffer<O::Setting, Z>,
    step: u64,
    time: f64,
    /// The unobservable directions (columns: world x, world y, world rotation) of the
    /// robot block and of every landmark and clone block (rows = the block's dimension);
    /// maintained only with `observability_constrained`.
    gauge: Gauge,
    /// Consecutive steps in which each landmark's observations failed the gate.
    strikes: HashMap<LandmarkId, u32>,
    gate_threshold: f64,
}

/// χ² gate threshold for `dof` at probability `p`.
/// Checks an inverse model gave one pose and one measurement Jacobian per view.
fn check_init_shape<const Z: usize, const L: usize>(
    init: &vslam_sensors::Initialization<Z, L>,
    views: usize,
) -> Result<(), MapError> {
    for (what, got) in [
        ("d_poses", init.d_poses.len()),
        ("d_measurements", init.d_measurements.len()),
    ] {
        if got != views {
            return Err(MapError::ModelOutput {
                what,
                expected: views,
                got,
            });
        }
    }
    Ok(())
}

fn gate(dof: usize, p: f64) -> Result<f64, MapError> {
    Ok(vslam_ekf::chi2_quantile(dof, p)?)
}

impl<M, O, const U: usize, const Z: usize, const L: usize> Slam<M, O, U, Z, L>
where
    M: MotionModel<U>,
    O: InverseModel<Z, L>,
{
    /// A filter at `initial_pose` with covariance `initial_cov` (the paper starts at the
    /// origin with zero covariance) and no landmarks.
    pub fn new(
        motion: M,
        sensor: O,
        config: SlamConfig,
        initial_pose: Pose2,
        initial_cov: Matrix3<f64>,
    ) -> Result<Self, MapError> {
        config.validate()?;
        sensor.validate()?;
        initial_pose
            .validate()
            .map_err(|e| MapError::Sensor(SensorError::Geometry(e)))?;
        let mut ekf = Ekf::new(
            initial_pose.to_vector().as_slice(),
            mat_from(&initial_cov).as_ref(),
            &[2],
        )?;
        ekf.set_options(UpdateOptions {
            joseph: config.joseph,
        });
        let gate_threshold = gate(Z, config.gate_probability)?;
        Ok(Self {
            gate_threshold,
            motion,
            sensor,
            config,
            ekf,
            landmarks: BTreeMap::new(),
            by_feature: HashMap::new(),
            buffer: FeatureBuffer::new(config.buffer)?,
            step: 0,
            time: 0.0,
            gauge: Gauge::new(&initial_pose),
            strikes: HashMap::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SlamConfig {
        &self.config
    }

    /// The observation model.
    pub fn sensor(&self) -> &O {
        &self.sensor
    }

    /// The filter (mean, covariance, layout).
    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    /// The buffer of unmatched observations.
    pub fn buffer(&self) -> &FeatureBuffer<O::Setting, Z> {
        &self.buffer
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Time \[s\] (sum of the steps' dt).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The robot pose estimate.
    pub fn pose(&self) -> Pose2 {
        let r = self.ekf.robot_mean();
        Pose2::new(r[0], r[1], r[2])
    }

    /// The robot pose covariance.
    pub fn pose_covariance(&self) -> Matrix3<f64> {
        let c = self.ekf.covariance();
        Matrix3::from_fn(|i, j| c[(i, j)])
    }

    /// Number of landmarks in the map (pose clones excluded).
    pub fn num_landmarks(&self) -> usize {
        self.landmarks.len()
    }

    /// Bookkeeping of every landmark, in id order.
    pub fn landmark_infos(&self) -> impl Iterator<Item = &LandmarkInfo> {
        self.landmarks.values()
    }

    /// One landmark's bookkeeping, if it is in the map.
    pub fn landmark_info(&self, id: LandmarkId) -> Option<&LandmarkInfo> {
        self.landmarks.get(&id)
    }

    /// The landmark of a feature, if mapped.
    pub fn landmark_of(&self, feature: FeatureId) -> Option<LandmarkId> {
        self.by_feature.get(&feature).copied()
    }

    /// One landmark's estimate; `UnknownLandmark` if it is not in the map.
    pub fn landmark(&self, id: LandmarkId) -> Result<MappedLandmark<L>, MapError> {
        let info = *self
            .landmarks
            .get(&id)
            .ok_or(MapError::UnknownLandmark(id))?;
        let mean = SVector::<f64, L>::from_column_slice(self.ekf.landmark_mean(id)?);
        let range = self.ekf.block_range(Block::Landmark(id))?;
        let c = self.ekf.covariance();
        let cov = SMatrix::<f64, L, L>::from_fn(|i, j| c[(range.start + i, range.start + j)]);
        Ok(MappedLandmark { info, mean, cov })
    }

    /// Every landmark's estimate, in id order.
    pub fn landmarks(&self) -> Vec<MappedLandmark<L>> {
        self.landmarks
            .keys()
            .filter_map(|&id| self.landmark(id).ok())
            .collect()
    }

    /// Removes a landmark (exact marginalization); `UnknownLandmark` if it is not mapped.
    pub fn remove_landmark(&mut self, id: LandmarkId) -> Result<(), MapError> {
        let info = *self
            .landmarks
            .get(&id)
            .ok_or(MapError::UnknownLandmark(id))?;
        self.ekf.remove_landmark(id)?;
        self.landmarks.remove(&id);
        self.gauge.blocks.remove(&id);
        self.strikes.remove(&id);
        if let Some(f) = info.feature {
            self.by_feature.remove(&f);
        }
        Ok(())
    }

    /// Runs one step: predict with `control` over `dt`, associate `observations` with the
    /// map, update, then buffer the unmatched ones and initialize landmarks that have a
    /// second view with enough parallax.
    ///
    /// Errors only when the control or `dt` is unusable (the filter is then unchanged);
    /// problems with single observations are reported in [`StepReport::rejected`] and
    /// leave everything else untouched.
    pub fn step(
        &mut self,
        control: &SVector<f64, U>,
        dt: f64,
        observations: &[Measurement<O::Setting, Z>],
    ) -> Result<StepReport, MapError> {
        // 1. Predict (nothing changes on error). The step's own inputs are checked here
        // too, so a motion model that does not check them cannot corrupt the clock.
        if !dt.is_finite() {
            return Err(SensorError::NonFinite {
                what: "dt",
                value: dt,
            }
            .into());
        }
        if dt < 0.0 {
            return Err(SensorError::InvalidParameter {
                name: "dt",
                value: dt,
                reason: "must be ≥ 0",
            }
            .into());
        }
        if let Some(&value) = control.iter().find(|c| !c.is_finite()) {
            return Err(SensorError::NonFinite {
                what: "control",
                value,
            }
            .into());
        }
        let lin = self.motion.linearize(&self.pose(), control, dt)?;
        let q =
            lin.d_control * self.motion.control_noise_for(control, dt) * lin.d_control.transpose();
        self.ekf.predict(
            lin.pose.to_vector().as_slice(),
            mat_from(&lin.d_pose).as_ref(),
            mat_from(&q).as_ref(),
        )?;
        if self.config.observability_constrained {
            self.gauge.robot = lin.d_pose * self.gauge.robot;
        }
        self.step += 1;
        self.time += dt;
        let mut report = StepReport {
            step: self.step,
            time: self.time,
            ..StepReport::default()
        };

        // Expired buffer entries leave, with their clones.
        let expired = self.buffer.expire(self.time);
        self.release_clones(&expired);

        // 2. Validate each observation.
        let mut usable = Vec::with_capacity(observations.len());
        for (i, m) in observations.iter().enumerate() {
            match self
                .sensor
                .validate_measurement(&m.z)
                .and_then(|_| self.sensor.validate_setting(&m.setting))
            {
                Ok(()) => usable.push(i),
                Err(e) => report.rejected.push(Rejection {
                    index: i,
                    error: e.into(),
                }),
            }
        }

        // 3. Associate.
        let rejected_before = report.rejected.len();
        let mut pairs = self.associate(observations, &usable, &mut report);
        if let Some(f) = self.config.fault_recovery {
            let established = |id: &LandmarkId| {
                self.landmarks
                    .get(id)
                    .is_some_and(|l| l.times_seen >= f.min_times_seen)
            };
            let gated = report
                .gated_out
                .iter()
                .filter(|g| established(&g.1))
                .count();
            let seen = gated + pairs.iter().filter(|p| established(&p.1.landmark)).count();
            if seen >= f.min_observations.max(1) && gated as f64 >= f.gated_fraction * seen as f64 {
                let inflate = Matrix3::from_diagonal(&nalgebra::Vector3::new(
                    f.sigma_xy.powi(2),
                    f.sigma_xy.powi(2),
                    f.sigma_theta.powi(2),
                ));
                let mean = self.ekf.robot_mean().to_vec();
                if self
                    .ekf
                    .predict(
                        &mean,
                        mat_from(&Matrix3::identity()).as_ref(),
                        mat_from(&inflate).as_ref(),
                    )
                    .is_ok()
                {
                    report.fault_suspected = true;
                    report.gated_out.clear();
                    report.rejected.truncate(rejected_before);
                    pairs = self.associate(observations, &usable, &mut report);
                }
            }
        }

        // 4. Update.
        self.update(observations, &pairs, &mut report);

        // A landmark that keeps failing the gate is more likely mis-initialized than
        // the robot lost (that case is the fault recovery's): drop it, and let its
        // feature be mapped again from fresh views.
        if let Some(max) = self.config.drop_after_gated {
            for (_, id) in &report.matched {
                self.strikes.remove(id);
            }
            let gated: Vec<LandmarkId> = report.gated_out.iter().map(|g| g.1).collect();
            for id in gated {
                let n = self.strikes.entry(id).or_insert(0);
                *n += 1;
                if *n >= max && self.remove_landmark(id).is_ok() {
                    report.removed.push(id);
                }
            }
        }
        // 5. Manage the map.
        let paired: std::collections::HashSet<usize> = pairs.iter().map(|p| p.0).collect();
        let gated: std::collections::HashSet<usize> =
            report.gated_out.iter().map(|g| g.0).collect();
        let rejected: std::collections::HashSet<usize> =
            report.rejected.iter().map(|r| r.index).collect();
        for &i in &usable {
            if paired.contains(&i) || gated.contains(&i) || rejected.contains(&i) {
                continue;
            }
            if let Err(error) = self.manage(i, &observations[i], &mut report) {
                report.rejected.push(Rejection { index: i, error });
            }
        }
        Ok(report)
    }

    /// Linearization of the model for one observation against one landmark, as an
    /// [`Observation`] block for the filter.
    fn observation_block(
        &self,
        m: &Measurement<O::Setting, Z>,
        id: LandmarkId,
    ) -> Result<Observation, MapError> {
        self.observation_block_at(&self.ekf, m, id, None)
    }

    /// The observation block linearized at the state of `at`. With `prior` (the mean the
    /// update starts from), the innovation is the iterated EKF's
    /// z − h(xᵢ) − Hᵢ (x₀ − xᵢ), so that an update from x₀ lands on the next iterate.
    fn observation_block_at(
        &self,
        at: &Ekf,
        m: &Measurement<O::Setting, Z>,
        id: LandmarkId,
        prior: Option<&Ekf>,
    ) -> Result<Observation, MapError> {
        let l = SVector::<f64, L>::from_column_slice(at.landmark_mean(id)?);
        let r = at.robot_mean();
        let pose = Pose2::new(r[0], r[1], r[2]);
        let mut lin = self.sensor.linearize(&m.setting, &pose, &l)?;
        let mut y = self.sensor.residual(&m.z, &lin.z);
        if self.config.observability_constrained {
            (lin.d_robot, lin.d_landmark) = self.gauge.constrain(id, &lin.d_robot, &lin.d_landmark);
        }
        if let Some(x0) = prior {
            let r0 = x0.robot_mean();
            let dr = nalgebra::Vector3::new(
                r0[0] - r[0],
                r0[1] - r[1],
                vslam_geometry::angle_diff(r0[2], r[2]),
            );
            let dl = SVector::<f64, L>::from_column_slice(x0.landmark_mean(id)?) - l;
            y -= lin.d_robot * dr + lin.d_landmark * dl;
        }
        Ok(Observation::new(
            id,
            y.as_slice().to_vec(),
            mat_from(&lin.d_robot),
            mat_from(&lin.d_landmark),
            mat_from(&self.sensor.noise_for(&m.z)),
        )?)
    }

    /// The matched observations linearized at the iterate in `at`, with the iterated
    /// EKF's innovation against the prior (the current filter): an update of the prior
    /// with them lands on the next Gauss–Newton iterate.
    fn relinearize(
        &self,
        at: &Ekf,
        observations: &[Measurement<O::Setting, Z>],
        pairs: &[(usize, Observation)],
    ) -> Result<Vec<Observation>, MapError> {
        pairs
            .iter()
            .map(|(i, b)| {
                self.observation_block_at(at, &observations[*i], b.landmark, Some(&self.ekf))
            })
            .collect()
    }

    /// Individual NIS from the small blocks of P (O(1) per pair, no pass over P).
    fn individual_nis(&self, obs: &Observation) -> Option<f64> {
        let c = self.ekf.covariance();
        let rr = self.ekf.block_range(Block::Robot).ok()?;
        let lr = self.ekf.block_range(Block::Landmark(obs.landmark)).ok()?;
        let idx: Vec<usize> = rr.chain(lr).collect();
        let n = idx.len();
        let p = nalgebra::DMatrix::from_fn(n, n, |i, j| c[(idx[i], idx[j])]);
        let m = obs.innovation.len();
        let h = nalgebra::DMatrix::from_fn(m, n, |i, j| {
            if j < 3 {
                obs.h_robot[(i, j)]
            } else {
                obs.h_landmark[(i, j - 3)]
            }
        });
        let r = nalgebra::DMatrix::from_fn(m, m, |i, j| obs.noise[(i, j)]);
        let s = &h * p * h.transpose() + r;
        let y = nalgebra::DVector::from_column_slice(&obs.innovation);
        let chol = s.cholesky()?;
        Some(y.dot(&chol.solve(&y)))
    }

    /// Joint NIS of several observation blocks (robot + the landmarks involved).
    fn joint_nis(&self, blocks: &[&Observation]) -> Option<f64> {
        let (s, _, y) = self.joint_terms(blocks)?;
        let chol = s.cholesky()?;
        Some(y.dot(&chol.solve(&y)))
    }

    /// The stacked innovation covariance S = H P Hᵀ + R, noise R and innovation y of
    /// several observation blocks, from the covariance blocks of the robot and the
    /// landmarks involved (no pass over P).
    fn joint_terms(
        &self,
        blocks: &[&Observation],
    ) -> Option<(
        nalgebra::DMatrix<f64>,
        nalgebra::DMatrix<f64>,
        nalgebra::DVector<f64>,
    )> {
        let c = self.ekf.covariance();
        let mut idx: Vec<usize> = self.ekf.block_range(Block::Robot).ok()?.collect();
        let mut offset = HashMap::new();
        for b in blocks {
            if let std::collections::hash_map::Entry::Vacant(e) = offset.entry(b.landmark) {
                e.insert(idx.len());
                idx.extend(self.ekf.block_range(Block::Landmark(b.landmark)).ok()?);
            }
        }
        let n = idx.len();
        let m: usize = blocks.iter().map(|b| b.innovation.len()).sum();
        let p = nalgebra::DMatrix::from_fn(n, n, |i, j| c[(idx[i], idx[j])]);
        let mut h = nalgebra::DMatrix::zeros(m, n);
        let mut r = nalgebra::DMatrix::zeros(m, m);
        let mut y = nalgebra::DVector::zeros(m);
        let mut row = 0;
        for b in blocks {
            let k = b.innovation.len();
            let off = offset[&b.landmark];
            for i in 0..k {
                y[row + i] = b.innovation[i];
                for j in 0..3 {
                    h[(row + i, j)] = b.h_robot[(i, j)];
                }
                for j in 0..b.h_landmark.ncols() {
                    h[(row + i, off + j)] = b.h_landmark[(i, j)];
                }
                for j in 0..k {
                    r[(row + i, row + j)] = b.noise[(i, j)];
                }
            }
            row += k;
        }
        let s = &h * p * h.transpose() + &r;
        Some((s, r, y))
    }

    /// The iterated EKF's cost at the estimate that `blocks` (linearized at some iterate)
    /// lead to from the prior, x⁺ = x₀ + P Hᵀ w with w = S⁻¹ y:
    ///
    /// J(x⁺) = ‖x⁺ − x₀‖²_P⁻¹ + Σ ‖z ⊖ h(x⁺)‖²_R⁻¹,
    ///
    /// the MAP cost the iterations minimize (Gauss–Newton). The prior term is wᵀ H P Hᵀ w
    /// = wᵀ (S − R) w, in measurement space; `at` holds x⁺. `None` when a term cannot be
    /// formed (a singular S or R, or a measurement undefined at x⁺).
    fn iterated_cost(
        &self,
        at: &Ekf,
        observations: &[Measurement<O::Setting, Z>],
        pairs: &[(usize, Observation)],
        blocks: &[Observation],
    ) -> Option<f64> {
        let refs: Vec<&Observation> = blocks.iter().collect();
        let (s, r, y) = self.joint_terms(&refs)?;
        let w = s.clone().cholesky()?.solve(&y);
        let prior = w.dot(&((&s - &r) * &w));
        let mut measurements = 0.0;
        for (i, b) in pairs {
            let o = self
                .observation_block_at(at, &observations[*i], b.landmark, None)
                .ok()?;
            let k = o.innovation.len();
            let r = nalgebra::DMatrix::from_fn(k, k, |a, c| o.noise[(a, c)]);
            let e = nalgebra::DVector::from_column_slice(&o.innovation);
            measurements += e.dot(&r.cholesky()?.solve(&e));
        }
        Some(prior + measurements)
    }

    /// Matches usable observations to landmarks; returns (observation index, block).
    fn associate(
        &self,
        observations: &[Measurement<O::Setting, Z>],
        usable: &[usize],
        report: &mut StepReport,
    ) -> Vec<(usize, Observation)> {
        let g = self.gate_threshold;
        let mut pairs = Vec::new();
        match self.config.association {
            Association::Known => {
                for &i in usable {
                    let m = &observations[i];
                    let Some(id) = m.feature.and_then(|f| self.by_feature.get(&f).copied()) else {
                        continue;
                    };
                    match self.observation_block(m, id) {
                        Ok(block) => match self.individual_nis(&block) {
                            Some(nis) if nis <= g => pairs.push((i, block)),
                            Some(nis) => report.gated_out.push((i, id, nis)),
                            None => report.rejected.push(Rejection {
                                index: i,
                                error: MapError::NotPositiveDefinite,
                            }),
                        },
                        Err(e) => report.rejected.push(Rejection { index: i, error: e }),
                    }
                }
            }
            Association::NearestNeighbour | Association::Jcbb => {
                let ids: Vec<LandmarkId> = self.landmarks.keys().copied().collect();
                let mut blocks: HashMap<(usize, usize), Observation> = HashMap::new();
                let mut candidates = Vec::with_capacity(usable.len());
                for &i in usable {
                    let mut cs = Vec::new();
                    for (k, &id) in ids.iter().enumerate() {
                        let Ok(block) = self.observation_block(&observations[i], id) else {
                            continue;
                        };
                        if let Some(nis) = self.individual_nis(&block)
                            && nis <= g
                        {
                            cs.push(Candidate { landmark: k, nis });
                            blocks.insert((i, k), block);
                        }
                    }
                    candidates.push(cs);
                }
                let chosen = if self.config.association == Association::NearestNeighbour {
                    nearest_neighbour(&candidates)
                } else {
                    let p = self.config.gate_probability;
                    jcbb(&candidates, &self.config.jcbb, |hyp| {
                        let bs: Vec<&Observation> =
                            hyp.iter().map(|&(j, k)| &blocks[&(usable[j], k)]).collect();
                        let nis = self.joint_nis(&bs)?;
                        let threshold = vslam_ekf::chi2_quantile(Z * hyp.len(), p).ok()?;
                        (nis <= threshold).then_some(nis)
                    })
                };
                for (j, choice) in chosen.into_iter().enumerate() {
                    let i = usable[j];
                    if let Some(k) = choice
                        && let Some(block) = blocks.remove(&(i, k))
                    {
                        pairs.push((i, block));
                    } else if let Some(id) = observations[i]
                        .feature
                        .and_then(|f| self.by_feature.get(&f).copied())
                    {
                        // Its feature is mapped but no landmark took it: do not buffer it
                        // (that would duplicate the landmark); report it as gated out.
                        report.gated_out.push((i, id, f64::INFINITY));
                    }
                }
            }
        }
        pairs
    }

    /// Applies the matched observations (block or sequential).
    fn update(
        &mut self,
        observations: &[Measurement<O::Setting, Z>],
        pairs: &[(usize, Observation)],
        report: &mut StepReport,
    ) {
        if pairs.is_empty() {
            return;
        }
        let mut seen = Vec::new();
        match self.config.update {
            UpdateMode::Block => {
                let mut blocks: Vec<Observation> = pairs.iter().map(|p| p.1.clone()).collect();
                // Iterated EKF (Gauss–Newton on the MAP cost): relinearize at the updated
                // estimate and redo the update from the prior, up to `iterations − 1`
                // times. An iterate is kept only if it lowers the cost; Gauss–Newton
                // without that check can overshoot far (a bearing seen while the position
                // σ is as large as the range), and the plain EKF step is the fallback.
                // The kept iterate's filter becomes the state (no update is redone).
                let mut done = None;
                if self.config.iterations > 1 {
                    let mut trial = self.ekf.clone();
                    if let Ok(first) = trial.update_block(&blocks) {
                        let mut kept = first;
                        let mut cost = self.iterated_cost(&trial, observations, pairs, &blocks);
                        let plain = cost;
                        for _ in 1..self.config.iterations {
                            let Some(current) = cost else { break };
                            let Ok(next) = self.relinearize(&trial, observations, pairs) else {
                                break;
                            };
                            let mut candidate = self.ekf.clone();
                            let Ok(r) = candidate.update_block(&next) else {
                                break;
                            };
                            match self.iterated_cost(&candidate, observations, pairs, &next) {
                                Some(c) if c < current => {
                                    blocks = next;
                                    trial = candidate;
                                    kept = r;
                                    cost = Some(c);
                                    report.iterations += 1;
                                }
                                _ => break,
                            }
                        }
                        report.iterated_cost = plain.zip(cost);
                        done = Some((trial, kept));
                    }
                }
                let result = match done {
                    Some((filter, r)) => {
                        self.ekf = filter;
                        Ok(r)
                    }
                    None => self.ekf.update_block(&blocks),
                };
                match result {
                    Ok(r) => {
                        report.step_nis = Some((r.step_nis, Z * blocks.len()));
                        report.nis = r.nis;
                        for (i, b) in pairs {
                            report.matched.push((*i, b.landmark));
                            seen.push(b.landmark);
                        }
                    }
                    Err(e) => report.update_error = Some(e.into()),
                }
            }
            UpdateMode::Sequential => {
                let g = self.gate_threshold;
                let mut total = 0.0;
                for (k, (i, first)) in pairs.iter().enumerate() {
                    // Relinearize at the current estimate (the first uses the block as is).
                    let block = if k == 0 {
                        Ok(first.clone())
                    } else {
                        self.observation_block(&observations[*i], first.landmark)
                    };
                    let block = match block {
                        Ok(b) => b,
                        Err(e) => {
                            report.rejected.push(Rejection {
                                index: *i,
                                error: e,
                            });
                            continue;
                        }
                    };
                    match self.individual_nis(&block) {
                        Some(nis) if nis <= g => {}
                        Some(nis) => {
                            report.gated_out.push((*i, block.landmark, nis));
                            continue;
                        }
                        None => continue,
                    }
                    match self.ekf.update(&block) {
                        Ok(r) => {
                            total += r.step_nis;
                            report.nis.extend(r.nis);
                            report.matched.push((*i, block.landmark));
                            seen.push(block.landmark);
                        }
                        Err(e) => report.update_error = Some(e.into()),
                    }
                }
                if !report.matched.is_empty() {
                    report.step_nis = Some((total, Z * report.matched.len()));
                }
            }
        }
        for id in seen {
            if let Some(info) = self.landmarks.get_mut(&id) {
                info.last_seen_step = self.step;
                info.times_seen += 1;
            }
        }
    }

    /// Buffer or initialize one unmatched, usable observation.
    fn manage(
        &mut self,
        i: usize,
        m: &Measurement<O::Setting, Z>,
        report: &mut StepReport,
    ) -> Result<(), MapError> {
        let pose = self.pose();
        let current = View {
            pose,
            setting: m.setting,
            z: m.z,
        };
        if O::MIN_VIEWS <= 1 {
            let init = match self.sensor.initialize(&[current]) {
                Ok(init) => init,
                Err(e) => {
                    report.init_failures.push((i, e));
                    return Ok(());
                }
            };
            check_init_shape(&init, 1)?;
            let added = init.d_measurements[0]
                * self.sensor.noise_for(&m.z)
                * init.d_measurements[0].transpose()
                + self.sensor.prior_covariance();
            let sources = [(Block::Robot, mat_from(&init.d_poses[0]))];
            self.insert(i, m.feature, &init.landmark, &sources, &added, report)?;
            return Ok(());
        }
        let Some(feature) = m.feature else {
            // Without an identity there is nothing to pair a second view with.
            return Ok(());
        };
        let Some(entry) = self.buffer.get(feature).cloned() else {
            self.push_to_buffer(feature, current, report, i)?;
            return Ok(());
        };
        // The past view: from the clone's current estimate (cloned form) or as stored.
        let mut past = entry.view;
        if let Some(c) = entry.clone {
            let p = self.ekf.landmark_mean(c)?;
            past.pose = Pose2::new(p[0], p[1], p[2]);
        }
        let views = [past, current];
        let parallax = self.sensor.parallax(&views).unwrap_or(0.0);
        if parallax < self.config.min_parallax_rad {
            self.keep_later(feature, current)?;
            report.buffered.push(i);
            return Ok(());
        }
        let init = match self.sensor.initialize(&views) {
            Ok(init) => init,
            Err(SensorError::InsufficientParallax { .. }) => {
                self.keep_later(feature, current)?;
                report.buffered.push(i);
                return Ok(());
            }
            Err(e) => {
                // The buffered view does not pair with this one (an outlier, or a bad
                // geometry): start over from the new view.
                report.init_failures.push((i, e));
                let old = self.buffer.take(feature);
                self.release_clones(old.as_slice());
                self.push_to_buffer(feature, current, report, i)?;
                return Ok(());
            }
        };
        check_init_shape(&init, 2)?;
        let (r0, r1) = (self.sensor.noise_for(&past.z), self.sensor.noise_for(&m.z));
        let mut added = init.d_measurements[0] * r0 * init.d_measurements[0].transpose()
            + init.d_measurements[1] * r1 * init.d_measurements[1].transpose()
            + self.sensor.prior_covariance();
        let mut sources = vec![(Block::Robot, mat_from(&init.d_poses[1]))];
        let mut past_gauge = None;
        match entry.clone {
            Some(c) => sources.push((Block::Landmark(c), mat_from(&init.d_poses[0]))),
            None => {
                added += init.d_poses[0] * entry.pose_cov * init.d_poses[0].transpose();
                // Seed form: the past pose is not in the state; its unobservable directions
                // are taken at its stored estimate.
                let n_past = Gauge::new(&past.pose).robot;
                let extra = init.d_poses[0] * n_past;
                past_gauge = Some(nalgebra::DMatrix::from_fn(L, 3, |r, c| extra[(r, c)]));
            }
        }
        let id = self.insert(i, Some(feature), &init.landmark, &sources, &added, report)?;
        if let (Some(extra), Some(n)) =
            (past_gauge, id.and_then(|id| self.gauge.blocks.get_mut(&id)))
        {
            *n += extra;
        }
        if let Some(id) = id {
            self.replay(id, &entry.later, report);
        }
        let used = self.buffer.take(feature);
        self.release_clones(used.as_slice());
        Ok(())
    }

    fn push_to_buffer(
        &mut self,
        feature: FeatureId,
        view: View<O::Setting, Z>,
        report: &mut StepReport,
        i: usize,
    ) -> Result<(), MapError> {
        if self.buffer.is_full() && !self.buffer.contains(feature) {
            report.buffer_full.push(i);
            return Ok(());
        }
        let clone = match self.config.init_form {
            InitForm::Seed => None,
            InitForm::Cloned => Some(self.clone_for_this_step()?),
        };
        let entry = BufferedObservation {
            feature,
            step: self.step,
            time: self.time,
            view,
            pose_cov: self.pose_covariance(),
            clone,
            later: Vec::new(),
        };
        let gone = self.buffer.push(entry);
        self.release_clones(&gone);
        report.buffered.push(i);
        Ok(())
    }

    /// The pose clone of the current step (one per step, shared by the features first
    /// buffered in it): a 3-dim block equal to the robot pose, fully correlated with it.
    fn clone_for_this_step(&mut self) -> Result<LandmarkId, MapError> {
        // The clone is shared only within one step: the robot changes between steps.
        let step = self.step;
        if let Some(c) = self.buffer.iter().rev().find_map(|e| {
            (e.step == step)
                .then_some(e.clone)
                .flatten()
                .or_else(|| e.later.iter().find(|v| v.step == step).map(|v| v.clone))
        }) {
            return Ok(c);
        }
        let mean = self.ekf.robot_mean().to_vec();
        let id = self.ekf.insert_landmark(
            &mean,
            &[2],
            &[(Block::Robot, Mat::<f64>::identity(3, 3).as_ref())],
            Mat::<f64>::zeros(3, 3).as_ref(),
        )?;
        if self.config.observability_constrained {
            self.gauge
                .insert(id, &[(Block::Robot, Mat::<f64>::identity(3, 3))]);
        }
        Ok(id)
    }

    /// Marginalizes the clones of entries that left the buffer, once no entry uses them.
    fn release_clones(&mut self, gone: &[BufferedObservation<O::Setting, Z>]) {
        for e in gone {
            for c in e.clones() {
                self.release_clone(c);
            }
        }
    }

    /// Marginalizes one clone unless a buffer entry still uses it.
    fn release_clone(&mut self, c: LandmarkId) {
        if !self.buffer.uses_clone(c) && self.ekf.contains(c) {
            // A clone is never referenced elsewhere; removal cannot fail for a known id.
            let _ = self.ekf.remove_landmark(c);
            self.gauge.blocks.remove(&c);
        }
    }

    /// Keeps a later view of a buffered feature for replay (with its own pose clone),
    /// dropping the oldest kept one beyond [`SlamConfig::replay_views`].
    fn keep_later(
        &mut self,
        feature: FeatureId,
        view: View<O::Setting, Z>,
    ) -> Result<(), MapError> {
        // (The configuration check refuses replay with the seed's form.)
        let max = self.config.replay_views;
        if max == 0 {
            return Ok(());
        }
        let clone = self.clone_for_this_step()?;
        let later = LaterView {
            step: self.step,
            view,
            clone,
        };
        if let Some(gone) = self.buffer.add_later(feature, later, max) {
            self.release_clone(gone.clone);
        }
        Ok(())
    }

    /// Applies the later views of a feature to its new landmark, each against the clone
    /// of the pose it was taken from, one at a time (each relinearized at the current
    /// estimate and gated).
    fn replay(
        &mut self,
        id: LandmarkId,
        later: &[LaterView<O::Setting, Z>],
        report: &mut StepReport,
    ) {
        for v in later {
            let Ok(obs) = self.replay_block(id, v) else {
                continue;
            };
            match self.ekf.nis(&obs) {
                Ok(nis) if nis <= self.gate_threshold => {
                    if self.ekf.update(&obs).is_ok() {
                        report.replayed += 1;
                        if let Some(info) = self.landmarks.get_mut(&id) {
                            info.times_seen += 1;
                        }
                    }
                }
                Ok(_) => report.replay_gated += 1,
                Err(_) => {}
            }
        }
    }

    /// The observation block of a later view: taken from its clone's pose.
    fn replay_block(
        &self,
        id: LandmarkId,
        v: &LaterView<O::Setting, Z>,
    ) -> Result<Observation, MapError> {
        let c = self.ekf.landmark_mean(v.clone)?;
        let pose = Pose2::new(c[0], c[1], c[2]);
        let l = SVector::<f64, L>::from_column_slice(self.ekf.landmark_mean(id)?);
        let mut lin = self.sensor.linearize(&v.view.setting, &pose, &l)?;
        let y = self.sensor.residual(&v.view.z, &lin.z);
        let from = Block::Landmark(v.clone);
        if self.config.observability_constrained {
            (lin.d_robot, lin.d_landmark) =
                self.gauge
                    .constrain_from(from, id, &lin.d_robot, &lin.d_landmark);
        }
        Ok(Observation::new(
            id,
            y.as_slice().to_vec(),
            mat_from(&lin.d_robot),
            mat_from(&lin.d_landmark),
            mat_from(&self.sensor.noise_for(&v.view.z)),
        )?
        .from_pose_block(from))
    }

    /// Inserts a landmark, first making room under the map limit; its id, or `None` when
    /// the feature is already mapped.
    fn insert(
        &mut self,
        i: usize,
        feature: Option<FeatureId>,
        landmark: &SVector<f64, L>,
        sources: &[(Block, Mat<f64>)],
        added: &SMatrix<f64, L, L>,
        report: &mut StepReport,
    ) -> Result<Option<LandmarkId>, MapError> {
        if let Some(f) = feature
            && self.by_feature.contains_key(&f)
        {
            return Ok(None); // never two landmarks for one feature
        }
        if let Some(limit) = self.config.map_limit
            && self.landmarks.len() >= limit.max_landmarks
            && let Some(victim) = self.removal_candidate(limit.rule)
        {
            self.remove_landmark(victim)?;
            report.removed.push(victim);
        }
        let src: Vec<(Block, faer::MatRef<'_, f64>)> =
            sources.iter().map(|(b, m)| (*b, m.as_ref())).collect();
        let id =
            self.ekf
                .insert_landmark(landmark.as_slice(), &[], &src, mat_from(added).as_ref())?;
        if self.config.observability_constrained {
            self.gauge.insert(id, sources);
        }
        self.landmarks.insert(
            id,
            LandmarkInfo {
                id,
                feature,
                created_step: self.step,
                last_seen_step: self.step,
                times_seen: 0,
            },
        );
        if let Some(f) = feature {
            self.by_feature.insert(f, id);
        }
        report.initialized.push((i, id));
        Ok(Some(id))
    }

    fn removal_candidate(&self, rule: RemovalRule) -> Option<LandmarkId> {
        match rule {
            RemovalRule::LeastRecentlySeen => self
                .landmarks
                .values()
                .min_by_key(|l| (l.last_seen_step, l.id))
                .map(|l| l.id),
            RemovalRule::LeastInformative => {
                let c = self.ekf.covariance();
                self.landmarks
                    .keys()
                    .filter_map(|&id| {
                        let r = self.ekf.block_range(Block::Landmark(id)).ok()?;
                        Some((r.map(|k| c[(k, k)]).sum::<f64>(), id))
                    })
                    .max_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|x| x.1)
            }
        }
    }
}

/// The unobservable directions of the state (see
/// [`SlamConfig::observability_constrained`]): for every block, how it moves under a
/// world translation along x, along y, and a world rotation about the origin. They start
/// at the robot's first pose, follow the motion model's Jacobian through every
/// prediction and each new block's initialization Jacobians, and are never re-evaluated
/// at later estimates — that is what keeps them the filter's own unobservable
/// directions.
#[derive(Debug, Clone, PartialEq)]
struct Gauge {
    /// Robot block (3×3).
    robot: Matrix3<f64>,
    /// Landmark and clone blocks (dim×3).
    blocks: HashMap<LandmarkId, nalgebra::DMatrix<f64>>,
}

impl Gauge {
    fn new(pose: &Pose2) -> Self {
        Self {
            robot: Matrix3::new(1.0, 0.0, -pose.y, 0.0, 1.0, pose.x, 0.0, 0.0, 1.0),
            blocks: HashMap::new(),
        }
    }

    /// A new block that is `Σ J_s · source_s` to first order.
    fn insert(&mut self, id: LandmarkId, sources: &[(Block, Mat<f64>)]) {
        let Some(rows) = sources.first().map(|(_, j)| j.nrows()) else {
            return;
        };
        let mut n = nalgebra::DMatrix::zeros(rows, 3);
        for (block, j) in sources {
            let j = nalgebra::DMatrix::from_fn(j.nrows(), j.ncols(), |r, c| j[(r, c)]);
            match block {
                Block::Robot => n += &j * self.robot,
                Block::Landmark(src) => {
                    if let Some(s) = self.blocks.get(src) {
                        n += &j * s;
                    }
                }
            }
        }
        self.blocks.insert(id, n);
    }

    /// The Jacobian closest (Frobenius) to `[h_r h_l]` that is blind to the unobservable
    /// directions of the robot and landmark `id`: H − H N (NᵀN)⁻¹ Nᵀ. Unchanged when the
    /// landmark's directions are unknown.
    fn constrain<const Z: usize, const L: usize>(
        &self,
        id: LandmarkId,
        h_r: &SMatrix<f64, Z, 3>,
        h_l: &SMatrix<f64, Z, L>,
    ) -> (SMatrix<f64, Z, 3>, SMatrix<f64, Z, L>) {
        self.constrain_from(Block::Robot, id, h_r, h_l)
    }

    /// As [`Gauge::constrain`], for an observation taken from the pose in `pose` (the
    /// robot or a clone of it).
    fn constrain_from<const Z: usize, const L: usize>(
        &self,
        pose: Block,
        id: LandmarkId,
        h_r: &SMatrix<f64, Z, 3>,
        h_l: &SMatrix<f64, Z, L>,
    ) -> (SMatrix<f64, Z, 3>, SMatrix<f64, Z, L>) {
        let n_pose = match pose {
            Block::Robot => self.robot,
            Block::Landmark(c) => match self.blocks.get(&c).filter(|n| n.nrows() == 3) {
                Some(n) => n.fixed_view::<3, 3>(0, 0).into_owned(),
                None => return (*h_r, *h_l),
            },
        };
        let Some(nl) = self.blocks.get(&id).filter(|n| n.nrows() == L) else {
            return (*h_r, *h_l);
        };
        // With N = [N_r; N_l] and H = [H_r H_l], fixed-size throughout (no allocation on
        // this per-observation path): H N = H_r N_r + H_l N_l, NᵀN = N_rᵀN_r + N_lᵀN_l.
        let nl: SMatrix<f64, L, 3> = nl.fixed_view::<L, 3>(0, 0).into_owned();
        let hn = h_r * n_pose + h_l * nl;
        let Some(ntn_inv) = (n_pose.transpose() * n_pose + nl.transpose() * nl).try_inverse()
        else {
            return (*h_r, *h_l);
        };
        let m = hn * ntn_inv;
        (h_r - m * n_pose.transpose(), h_l - m * nl.transpose())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use vslam_sensors::{ObservationModel, RangeBearing};

    /// The projected Jacobian is blind to the three unobservable directions, leaves a
    /// Jacobian that already is blind unchanged, and is a projection (applying it twice
    /// changes nothing).
    #[test]
    fn constrained_jacobian_annihilates_the_gauge() {
        let start = Pose2::new(0.7, -1.2, 0.4);
        let mut g = Gauge::new(&start);
        // The robot's directions after a drive with a turn, propagated like the filter does.
        let motion = vslam_sensors::Unicycle::default();
        let mut pose = start;
        for _ in 0..30 {
            let lin = motion
                .linearize(&pose, &Vector2::new(0.4, 0.3), 0.1)
                .unwrap();
            g.robot = lin.d_pose * g.robot;
            pose = lin.pose;
        }
        // A landmark initialized from the robot, one from a clone, through the sources.
        let rb = RangeBearing::new(0.1, 0.01);
        let z = Vector2::new(2.5, 0.3);
        let init = rb
            .initialize(&[View {
                pose,
                setting: (),
                z,
            }])
            .unwrap();
        let (lm, clone) = (LandmarkId(1), LandmarkId(0));
        g.insert(clone, &[(Block::Robot, Mat::<f64>::identity(3, 3))]);
        g.insert(lm, &[(Block::Landmark(clone), mat_from(&init.d_poses[0]))]);
        // Drift the estimate away from where the directions were evaluated, as updates do.
        let est = Pose2::new(pose.x + 0.3, pose.y - 0.2, pose.theta + 0.25);
        let lin = rb
            .linearize(&(), &est, &(init.landmark + Vector2::new(0.2, 0.1)))
            .unwrap();
        let (hr, hl) = g.constrain(lm, &lin.d_robot, &lin.d_landmark);
        let n = nalgebra::DMatrix::from_fn(5, 3, |r, c| {
            if r < 3 {
                g.robot[(r, c)]
            } else {
                g.blocks[&lm][(r - 3, c)]
            }
        });
        let hs = nalgebra::DMatrix::from_fn(
            2,
            5,
            |r, c| if c < 3 { hr[(r, c)] } else { hl[(r, c - 3)] },
        );
        let h0 = nalgebra::DMatrix::from_fn(2, 5, |r, c| {
            if c < 3 {
                lin.d_robot[(r, c)]
            } else {
                lin.d_landmark[(r, c - 3)]
            }
        });
        assert!((&hs * &n).amax() < 1e-12, "H* N = {}", &hs * &n);
        assert!(
            (&h0 * &n).amax() > 1e-3,
            "the drifted Jacobian should see the gauge"
        );
        assert!(
            (&hs - &h0).amax() < 0.5,
            "the projection is a small correction"
        );
        let (hr2, hl2) = g.constrain(lm, &hr, &hl);
        assert!((hr2 - hr).amax() < 1e-12 && (hl2 - hl).amax() < 1e-12);
        // Unknown landmark: unchanged.
        let (hr3, hl3) = g.constrain(LandmarkId(9), &lin.d_robot, &lin.d_landmark);
        assert_eq!((hr3, hl3), (lin.d_robot, lin.d_landmark));
        // Taken from the clone instead (a replayed view): blind to [N_clone; N_l].
        let (hr4, hl4) =
            g.constrain_from(Block::Landmark(clone), lm, &lin.d_robot, &lin.d_landmark);
        let nc = &g.blocks[&clone];
        let hn = hr4 * nc.fixed_view::<3, 3>(0, 0) + hl4 * g.blocks[&lm].fixed_view::<2, 3>(0, 0);
        assert!(hn.amax() < 1e-12, "H* N from the clone = {hn}");
        // Unknown clone: unchanged.
        let (hr5, hl5) = g.constrain_from(
            Block::Landmark(LandmarkId(9)),
            lm,
            &lin.d_robot,
            &lin.d_landmark,
        );
        assert_eq!((hr5, hl5), (lin.d_robot, lin.d_landmark));
    }

    /// The unobservable directions follow the filter's blocks exactly: one entry per
    /// landmark and live clone, none left behind when clones are marginalized.
    #[test]
    fn inverse_depth_landmarks_get_their_true_unobservable_directions() {
        // A one-view inverse-depth landmark's gauge block is J·N_robot; the model is blind
        // to it exactly (H_r N_r + H_l N_l = 0 at the insertion point, from anywhere),
        // so the OC-EKF needs nothing model-specific for it.
        use vslam_sensors::{InverseDepthBearing, InverseModel, View};
        let s = InverseDepthBearing::new(0.01, 0.4, 0.4);
        for (pose, b, rho, from) in [
            (
                Pose2::new(1.0, -2.0, 0.3),
                0.4,
                0.4,
                Pose2::new(3.0, 1.0, -1.0),
            ),
            (
                Pose2::new(-4.0, 5.0, 2.9),
                -1.2,
                0.05,
                Pose2::new(-4.5, 4.0, 0.5),
            ),
            (
                Pose2::new(0.0, 0.0, 0.0),
                2.0,
                1.5,
                Pose2::new(0.2, -0.1, 3.0),
            ),
        ] {
            let mut gauge = Gauge::new(&pose);
            let view = View {
                pose,
                setting: (),
                z: nalgebra::Vector1::new(b),
            };
            let init = s.initialize(&[view]).unwrap();
            let id = LandmarkId(7);
            gauge.insert(id, &[(Block::Robot, mat_from(&init.d_poses[0]))]);
            let mut m = init.landmark;
            m[3] = rho;
            // A second pose, moved with the world like the first one.
            let mut g2 = Gauge::new(&from);
            g2.blocks = gauge.blocks.clone();
            let lin = s.linearize(&(), &from, &m).unwrap();
            let nl = gauge.blocks[&id].fixed_view::<4, 3>(0, 0).into_owned();
            let hn = lin.d_robot * g2.robot + lin.d_landmark * nl;
            assert!(hn.norm() < 1e-12, "H N = {hn}");
            // And the projection leaves such a Jacobian unchanged.
            let (hr, hl) = g2.constrain(id, &lin.d_robot, &lin.d_landmark);
            assert!((hr - lin.d_robot).norm() < 1e-12 && (hl - lin.d_landmark).norm() < 1e-12);
        }
    }

    #[test]
    fn gauge_tracks_every_block_through_a_bearing_only_run() {
        use vslam_sensors::{BearingOnly, Unicycle, UnicycleNoise};
        let config = SlamConfig {
            observability_constrained: true,
            ..SlamConfig::default()
        };
        let sensor = BearingOnly::new(0.005);
        let mut slam: Slam<Unicycle, BearingOnly, 2, 1, 2> = Slam::new(
            Unicycle::new(UnicycleNoise::default()).unwrap(),
            sensor,
            config,
            Pose2::identity(),
            Matrix3::zeros(),
        )
        .unwrap();
        let world: Vec<Vector2<f64>> = (0..12)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 12.0;
                Vector2::new(4.0 * a.cos(), 2.0 + 4.0 * a.sin())
            })
            .collect();
        let motion = Unicycle::default();
        let mut truth = Pose2::identity();
        let u = Vector2::new(0.5, 0.25);
        for _ in 0..300 {
            truth = motion.propagate(&truth, &u, 0.1).unwrap();
            let obs: Vec<Measurement<(), 1>> = world
                .iter()
                .enumerate()
                .filter_map(|(k, l)| {
                    let z = sensor.observe(&(), &truth, l).ok()?;
                    Some(Measurement {
                        feature: Some(FeatureId(k as u64)),
                        setting: (),
                        z,
                    })
                })
                .collect();
            slam.step(&u, 0.1, &obs).unwrap();
            assert_eq!(slam.gauge.blocks.len(), slam.ekf.num_landmarks());
        }
        assert_eq!(slam.num_landmarks(), 12);
    }

    /// The naive reference of the iterated update's cost and its gradient, with P of
    /// `prior` inverted densely: J(x) = (x − x₀)ᵀ P⁻¹ (x − x₀) + Σ eᵀ R⁻¹ e and
    /// ∇J / 2 = P⁻¹ (x − x₀) − Σ Hᵀ R⁻¹ e, at the state of `at`, with the sensor's own
    /// (unconstrained) Jacobians.
    fn dense_map_cost<O, const Z: usize, const L: usize>(
        sensor: &O,
        prior: &Ekf,
        at: &Ekf,
        observations: &[Measurement<O::Setting, Z>],
        pairs: &[(usize, Observation)],
    ) -> (f64, nalgebra::DVector<f64>)
    where
        O: ObservationModel<Z, L>,
    {
        let n = prior.dim();
        let c = prior.covariance();
        let p_inv = nalgebra::DMatrix::from_fn(n, n, |i, j| c[(i, j)])
            .try_inverse()
            .unwrap();
        let mut dx = nalgebra::DVector::from_fn(n, |i, _| at.mean()[i] - prior.mean()[i]);
        dx[2] = vslam_geometry::angle_diff(at.mean()[2], prior.mean()[2]);
        let mut grad = &p_inv * &dx;
        let mut cost = dx.dot(&grad);
        let r = at.robot_mean();
        let pose = Pose2::new(r[0], r[1], r[2]);
        for (i, b) in pairs {
            let m = &observations[*i];
            let l = SVector::<f64, L>::from_column_slice(at.landmark_mean(b.landmark).unwrap());
            let lin = sensor.linearize(&m.setting, &pose, &l).unwrap();
            let e = sensor.residual(&m.z, &lin.z);
            let r_inv = sensor.noise_for(&m.z).try_inverse().unwrap();
            cost += e.dot(&(r_inv * e));
            let (gr, gl) = (
                lin.d_robot.transpose() * r_inv * e,
                lin.d_landmark.transpose() * r_inv * e,
            );
            for k in 0..3 {
                grad[k] -= gr[k];
            }
            let range = at.block_range(Block::Landmark(b.landmark)).unwrap();
            for (k, idx) in range.enumerate() {
                grad[idx] -= gl[k];
            }
        }
        (cost, grad)
    }

    /// The iterated update's cost, computed in measurement space, against a naive
    /// reference: the prior term wᵀ (S − R) w equals (x⁺ − x₀)ᵀ P⁻¹ (x⁺ − x₀) with P
    /// inverted densely, and the measurement term is Σ eᵀ R⁻¹ e of the residuals at x⁺.
    /// For the standard and the constrained Jacobians, at the plain step and at a
    /// relinearized one.
    #[test]
    fn iterated_cost_matches_the_dense_map_cost() {
        use vslam_sensors::Unicycle;
        let rb = RangeBearing::new(0.1, 0.02);
        let world = [
            Vector2::new(3.0, 1.0),
            Vector2::new(2.0, -2.0),
            Vector2::new(-1.0, 2.5),
        ];
        let obs_at = |pose: &Pose2| -> Vec<Measurement<(), 2>> {
            world
                .iter()
                .enumerate()
                .map(|(k, l)| Measurement {
                    feature: Some(FeatureId(k as u64)),
                    setting: (),
                    z: rb.observe(&(), pose, l).unwrap(),
                })
                .collect()
        };
        for oc in [false, true] {
            let config = SlamConfig {
                observability_constrained: oc,
                fault_recovery: None,
                gate_probability: 0.999999,
                ..SlamConfig::default()
            };
            let start = Pose2::new(0.2, -0.1, 0.3);
            let p0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.03, 0.01));
            let mut slam = Slam::new(Unicycle::default(), rb, config, start, p0).unwrap();
            slam.step(&Vector2::zeros(), 0.0, &obs_at(&start)).unwrap();
            assert_eq!(slam.num_landmarks(), 3);
            // Odometry says 0.5 m and 0.2 rad; the robot went elsewhere.
            slam.step(&Vector2::new(0.5, 0.2), 1.0, &[]).unwrap();
            let obs = obs_at(&Pose2::new(0.8, 0.05, 0.55));
            let mut report = StepReport::default();
            let pairs = slam.associate(&obs, &[0, 1, 2], &mut report);
            assert_eq!(pairs.len(), 3, "{:?}", report.gated_out);
            let prior = slam.ekf.clone();
            let mut blocks: Vec<Observation> = pairs.iter().map(|p| p.1.clone()).collect();
            for iterate in 0..2 {
                let mut at = prior.clone();
                at.update_block(&blocks).unwrap();
                let cost = slam.iterated_cost(&at, &obs, &pairs, &blocks).unwrap();
                let (want, _) = dense_map_cost(&rb, &prior, &at, &obs, &pairs);
                assert!(
                    (cost - want).abs() <= 1e-9 * (1.0 + want),
                    "oc {oc}, iterate {iterate}: {cost} vs dense {want}"
                );
                assert!(want > 1e-3, "the step must have something to fit");
                // The next linearization, at x⁺, from the prior.
                blocks = slam.relinearize(&at, &obs, &pairs).unwrap();
            }
        }
    }

    /// The iterated update converges to the MAP estimate of its step: with a camera
    /// (3-D landmarks, pixels), the gradient of the dense MAP cost,
    /// P⁻¹ (x − x₀) − Σ Hᵀ R⁻¹ (z − h(x)), computed with P inverted, shrinks towards 0
    /// over the iterates, the cost falls at every iterate, and the measurement-space cost
    /// agrees with the dense one.
    #[test]
    fn iterated_update_converges_to_the_map_estimate() {
        use vslam_geometry::PanTilt;
        use vslam_sensors::{PtzCamera, Unicycle};
        let cam = PtzCamera::default();
        let setting = PanTilt {
            pan: std::f64::consts::FRAC_PI_2,
            tilt: 0.1,
        };
        let config = SlamConfig {
            fault_recovery: None,
            min_parallax_rad: 3f64.to_radians(),
            ..SlamConfig::default()
        };
        let p0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(4e-4, 4e-4, 1e-4));
        let mut slam = Slam::new(Unicycle::default(), cam, config, Pose2::identity(), p0).unwrap();
        let world: Vec<nalgebra::Vector3<f64>> = (0..6)
            .map(|k| nalgebra::Vector3::new(-1.0 + 0.7 * k as f64, -3.0, 0.8 + 0.1 * k as f64))
            .collect();
        let obs_at = |pose: &Pose2| -> Vec<Measurement<PanTilt, 2>> {
            world
                .iter()
                .enumerate()
                .filter_map(|(k, l)| {
                    Some(Measurement {
                        feature: Some(FeatureId(k as u64)),
                        setting,
                        z: cam.observe(&setting, pose, l).ok()?,
                    })
                })
                .collect()
        };
        // Drive 1.2 m along x (odometry says 0.3 m/s, truth moves 0.03 m per step).
        let mut pose = Pose2::identity();
        for _ in 0..40 {
            pose = Pose2::new(pose.x + 0.03, pose.y, pose.theta);
            slam.step(&Vector2::new(0.3, 0.0), 0.1, &obs_at(&pose))
                .unwrap();
        }
        assert_eq!(slam.num_landmarks(), 6);
        slam.step(&Vector2::new(0.3, 0.0), 0.1, &[]).unwrap();
        // The robot slipped a little more than odometry says.
        let obs = obs_at(&Pose2::new(
            pose.x + 0.04,
            pose.y + 0.005,
            pose.theta + 0.004,
        ));
        let mut report = StepReport::default();
        let usable: Vec<usize> = (0..obs.len()).collect();
        let pairs = slam.associate(&obs, &usable, &mut report);
        assert!(pairs.len() >= 4, "{} pairs", pairs.len());
        let prior = slam.ekf.clone();
        let mut blocks: Vec<Observation> = pairs.iter().map(|p| p.1.clone()).collect();
        let (mut first_grad, mut last_grad, mut last_cost) = (None, 0.0, f64::INFINITY);
        for iterate in 0..8 {
            let mut at = prior.clone();
            at.update_block(&blocks).unwrap();
            let (cost, grad) = dense_map_cost(&cam, &prior, &at, &obs, &pairs);
            let fast = slam.iterated_cost(&at, &obs, &pairs, &blocks).unwrap();
            assert!(
                (fast - cost).abs() <= 1e-9 * (1.0 + cost),
                "iterate {iterate}: {fast} vs {cost}"
            );
            assert!(
                cost < last_cost,
                "iterate {iterate}: cost {cost} after {last_cost}"
            );
            last_cost = cost;
            last_grad = grad.norm();
            first_grad.get_or_insert(last_grad);
            blocks = slam.relinearize(&at, &obs, &pairs).unwrap();
        }
        let first_grad = first_grad.unwrap();
        assert!(
            last_grad < 1e-3 * first_grad,
            "gradient {last_grad:.3e} after 8 iterates, {first_grad:.3e} after the plain step"
        );
    }

    /// An iterate that would raise the cost is not kept. Two-view inverse-depth
    /// landmarks are mapped over a 0.5 m drive; then odometry reports 1.54 m and a 0.3 rad
    /// turn with σ ≈ 0.3 m, about the range to the landmarks, while the robot went
    /// elsewhere. The first relinearization raises the cost, so the step ends on the plain
    /// EKF update: the same state as with `iterations = 1`.
    #[test]
    fn an_iterate_that_raises_the_cost_is_not_kept() {
        use vslam_sensors::{BearingOnly, TwoViewInverseDepth, Unicycle, UnicycleNoise};
        let bo = BearingOnly::new(0.005);
        let world = [
            Vector2::new(1.71, 1.08),
            Vector2::new(-0.16, -1.93),
            Vector2::new(2.47, 0.04),
        ];
        let obs_at = |pose: &Pose2| -> Vec<Measurement<(), 1>> {
            world
                .iter()
                .enumerate()
                .filter_map(|(i, l)| {
                    Some(Measurement {
                        feature: Some(FeatureId(i as u64)),
                        setting: (),
                        z: bo.observe(&(), pose, l).ok()?,
                    })
                })
                .collect()
        };
        let run = |iterations: usize| {
            let config = SlamConfig {
                iterations,
                fault_recovery: None,
                gate_probability: 0.9999999,
                min_parallax_rad: 5f64.to_radians(),
                ..SlamConfig::default()
            };
            let noise = UnicycleNoise {
                sigma_v: 0.0,
                sigma_omega: 0.001,
                k_v: 0.21,
                k_omega: 0.077,
                reference_dt: None,
            };
            let motion = Unicycle::new(noise).unwrap();
            let sensor = TwoViewInverseDepth::new(0.005);
            let mut slam =
                Slam::new(motion, sensor, config, Pose2::identity(), Matrix3::zeros()).unwrap();
            let mut pose = Pose2::identity();
            slam.step(&Vector2::zeros(), 0.0, &obs_at(&pose)).unwrap();
            for _ in 0..10 {
                pose = Pose2::new(pose.x + 0.05, 0.0, 0.0);
                slam.step(&Vector2::new(0.05, 0.0), 1.0, &obs_at(&pose))
                    .unwrap();
            }
            assert!(slam.num_landmarks() >= 2);
            let truth = Pose2::new(1.72, -0.65, 0.41);
            let report = slam
                .step(&Vector2::new(1.54, 0.3), 1.0, &obs_at(&truth))
                .unwrap();
            (slam, report)
        };
        let (iterated, report) = run(3);
        assert!(report.matched.len() >= 2, "{report:?}");
        assert_eq!(report.iterations, 0, "{report:?}");
        let (plain, last) = report.iterated_cost.unwrap();
        assert_eq!(plain, last);
        // (The earlier steps iterate too, so the two runs agree to rounding only.)
        let (reference, r1) = run(1);
        assert_eq!(r1.iterated_cost, None);
        for (a, b) in iterated.ekf.mean().iter().zip(reference.ekf.mean()) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        let (a, b) = (iterated.ekf.covariance(), reference.ekf.covariance());
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                assert!((a[(i, j)] - b[(i, j)]).abs() < 1e-9, "P[{i}, {j}]");
            }
        }
    }
}
