//! The simulator: true motion, odometry with Gaussian velocity noise (paper eq. 5) and
//! fault events, and the noisy measurements of a simulated sensor ([`Sensing`]: the PTZ
//! camera, or any observation model fixed to the robot), step by step.
//!
//! Step 0 is the initial frame at t = 0 (dt = 0, zero odometry, the start pose). Step k ≥ 1
//! covers the motion from t = (k−1)·dt to k·dt and the image taken at k·dt:
//!
//! - the true pose integrates the **true velocities** with [`Unicycle::propagate_pose`];
//! - the odometry reports the **wheel velocities** through its systematic errors
//!   (v / `scale_v`, (ω − `bias_omega`) / `scale_omega`; by default exact) plus zero-mean
//!   Gaussian noise with σ_v² = sigma_v² + (k_v v)², σ_ω² = sigma_omega² + (k_ω ω)²
//!   (eq. 5). Normally the true velocities are the wheel velocities (the commanded ones),
//!   so without systematic errors the filter's model "true = reported + noise" holds
//!   exactly, and with them the self-calibrating model's does;
//! - faults break this on purpose: in a **slip** the true velocities are
//!   (v_factor·v, omega_factor·ω) of the wheel velocities; in a **lift** the robot is
//!   carried by (dx, dy, dθ) (spread evenly over the event's steps) while the wheels are
//!   still, so the odometry reports only its noise around zero; in an **outage** the
//!   frames of the event's steps are empty while motion and odometry go on as usual.

use nalgebra::{Vector2, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use vslam_geometry::{Pose2, wrap_angle};
use vslam_map::World;
use vslam_sensors::{MotionModel, Odometry, SensorError, Unicycle};

use crate::SimError;
use crate::rng::{ODOMETRY_STREAM, PIXEL_STREAM, stream};
use crate::scenario::{FaultConfig, Scenario, fault_window};
use crate::sensing::{PtzSensing, Sensing, SimObservation};
use crate::trajectory::WaypointController;

/// The kind of a fault event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Wheel slip: the truth moves less (or otherwise) than the wheels report.
    Slip,
    /// Lift: the truth is displaced while the wheels report nothing.
    Lift,
    /// Outage: the camera sees nothing; motion and odometry are as usual.
    Outage,
}

impl FaultKind {
    /// `"slip"`, `"lift"` or `"outage"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Slip => "slip",
            Self::Lift => "lift",
            Self::Outage => "outage",
        }
    }
}

/// A fault event as the simulator applies it: motion steps `[first_step, end_step)`
/// (motion step m moves from t = m·dt to (m+1)·dt and is [`SimStep::index`] m + 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultEvent {
    /// Index of the event in the scenario's `faults` list.
    pub index: usize,
    /// Its kind.
    pub kind: FaultKind,
    /// First motion step affected.
    pub first_step: u64,
    /// One past the last motion step affected.
    pub end_step: u64,
    /// Slip: (v_factor, omega_factor); lift and outage: unused (1, 1).
    pub factors: (f64, f64),
    /// Lift: (dx, dy, dθ) of the whole event \[m, m, rad\]; slip and outage: zero.
    pub displacement: Vector3<f64>,
}

impl FaultEvent {
    fn from_config(index: usize, f: &FaultConfig, dt: f64) -> Result<Self, SimError> {
        let (first_step, end_step) = fault_window(f.at(), f.duration(), dt).ok_or_else(|| {
            SimError::out_of_range(
                format!("faults[{index}].duration"),
                f.duration(),
                "the event's steps overflow",
            )
        })?;
        Ok(match f {
            FaultConfig::Slip(s) => Self {
                index,
                kind: FaultKind::Slip,
                first_step,
                end_step,
                factors: (s.v_factor, s.omega_factor),
                displacement: Vector3::zeros(),
            },
            FaultConfig::Lift(l) => Self {
                index,
                kind: FaultKind::Lift,
                first_step,
                end_step,
                factors: (1.0, 1.0),
                displacement: Vector3::new(l.dx, l.dy, l.dtheta_deg.to_radians()),
            },
            FaultConfig::Outage(_) => Self {
                index,
                kind: FaultKind::Outage,
                first_step,
                end_step,
                factors: (1.0, 1.0),
                displacement: Vector3::zeros(),
            },
        })
    }

    /// True if motion step `m` is affected.
    pub fn covers(&self, m: u64) -> bool {
        (self.first_step..self.end_step).contains(&m)
    }

    /// Number of motion steps affected.
    pub fn steps(&self) -> u64 {
        self.end_step - self.first_step
    }
}

/// One simulation step: what happened (truth) and what the sensors reported.
#[derive(Debug, Clone, PartialEq)]
pub struct SimStep<S, const Z: usize> {
    /// Step index: 0 is the initial frame.
    pub index: u64,
    /// Time of the image and of the true pose \[s\].
    pub t: f64,
    /// Length of the motion since the previous step \[s\] (0 for step 0).
    pub dt: f64,
    /// The true pose at `t`.
    pub true_pose: Pose2,
    /// The true velocities over the step (truth; not for the estimator). During a lift
    /// they are zero and the displacement is in [`SimStep::true_pose`] alone.
    pub true_velocity: Odometry,
    /// What the wheels reported over the step (noisy; faults applied).
    pub odometry: Odometry,
    /// The sensor's setting at this step's frame (pan–tilt for the camera).
    pub setting: S,
    /// Every landmark the sensor saw in this step's frame.
    pub observations: Vec<SimObservation<Z>>,
    /// The fault active over this step's motion, if any.
    pub fault: Option<FaultKind>,
}

/// The simulator of a scenario with a simulated sensor; iterate it (or call
/// [`Simulator::next_step`]) for `scenario.step_count() + 1` steps.
///
/// ```
/// use vslam_sim::{Scenario, Simulator};
/// let s = Scenario::default_scenario();
/// let mut sim = Simulator::ptz(&s).unwrap();
/// let first = sim.next_step().unwrap();
/// assert_eq!((first.index, first.t, first.dt), (0, 0.0, 0.0));
/// assert!(!first.observations.is_empty());
/// assert_eq!(sim.count(), s.step_count() as usize);
/// ```
#[derive(Debug, Clone)]
pub struct Simulator<S, const Z: usize> {
    scenario: Scenario,
    world: World,
    sensing: S,
    model: Unicycle,
    motion: TrueMotion,
    odometry_rng: ChaCha8Rng,
    sensor_rng: ChaCha8Rng,
    total_steps: u64,
    index: u64,
}

/// The true motion of a scenario: the waypoint controller acting on the true pose, and
/// the faults. It draws no noise, so the true path does not depend on the seed (the
/// scenario reader walks it to check that the robot stays in its world).
#[derive(Debug, Clone)]
pub(crate) struct TrueMotion {
    controller: WaypointController,
    faults: Vec<FaultEvent>,
    model: Unicycle,
    still_seconds: f64,
    /// The true pose.
    pub(crate) pose: Pose2,
}

/// One motion step of the truth.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TrueStep {
    /// What the wheels turned (before the odometry's noise).
    pub(crate) wheels: Odometry,
    /// The true velocities (zero in a lift).
    pub(crate) velocity: Odometry,
    /// The fault active over the step, if any.
    pub(crate) fault: Option<FaultEvent>,
}

impl TrueMotion {
    /// The motion of a scenario whose values are in range (not re-checked here).
    pub(crate) fn new(scenario: &Scenario) -> Result<Self, SimError> {
        let start = scenario.start.pose();
        Ok(Self {
            controller: WaypointController::from_config(&scenario.trajectory, &start)?,
            faults: scenario
                .faults
                .iter()
                .enumerate()
                .map(|(i, f)| FaultEvent::from_config(i, f, scenario.dt))
                .collect::<Result<_, _>>()?,
            model: Unicycle::default(),
            still_seconds: scenario.start.still_seconds,
            pose: start,
        })
    }

    /// Motion step m: from t = m·dt to (m+1)·dt; moves the true pose.
    pub(crate) fn advance(&mut self, m: u64, dt: f64) -> TrueStep {
        let t0 = m as f64 * dt;
        let fault = self.faults.iter().find(|f| f.covers(m)).copied();
        if let Some(f) = fault.filter(|f| f.kind == FaultKind::Lift) {
            self.controller.hold();
            let d = f.displacement / f.steps() as f64;
            self.pose = Pose2::new(
                self.pose.x + d.x,
                self.pose.y + d.y,
                wrap_angle(self.pose.theta + d.z),
            );
            return TrueStep {
                wheels: Odometry::default(),
                velocity: Odometry::default(),
                fault,
            };
        }
        // The robot stands still during the start's still phase. The controller only
        // refuses a non-finite pose (dt is validated), which a validated scenario cannot
        // produce (bounded speeds, steps and lifts); should it happen, the wheels stay
        // still rather than the run panicking.
        let wheels = if t0 < self.still_seconds {
            Odometry::default()
        } else {
            self.controller.command(&self.pose, dt).unwrap_or_default()
        };
        let velocity = match fault {
            Some(f) => Odometry::new(f.factors.0 * wheels.v, f.factors.1 * wheels.omega),
            None => wheels,
        };
        // Fails only for a non-finite pose (unreachable, see above), which then stays.
        if let Ok(pose) = self.model.propagate_pose(&self.pose, &velocity, dt) {
            self.pose = pose;
        }
        TrueStep {
            wheels,
            velocity,
            fault,
        }
    }
}

impl Simulator<PtzSensing, 2> {
    /// The scenario's simulation with its pan–tilt camera ([`PtzSensing::from_scenario`]).
    ///
    /// # Errors
    /// As [`Simulator::new`], and the camera's parameter errors.
    pub fn ptz(scenario: &Scenario) -> Result<Self, SimError> {
        Self::new(scenario, PtzSensing::from_scenario(scenario)?)
    }

    /// The camera model (as the estimator should use it).
    pub fn camera(&self) -> &vslam_sensors::PtzCamera {
        &self.sensing.camera
    }

    /// The pan–tilt schedule.
    pub fn schedule(&self) -> &crate::PanTiltSchedule {
        &self.sensing.schedule
    }
}

impl<S: Sensing<Z>, const Z: usize> Simulator<S, Z> {
    /// A simulator for a scenario (validated here) and a simulated sensor: builds the
    /// world, the controller and the random streams from the seed.
    ///
    /// # Errors
    /// The scenario's validation errors naming the key, [`SimError::InvalidWorld`], and
    /// the sensor's ([`Sensing::validate`], [`SimError::Sensor`]).
    pub fn new(scenario: &Scenario, sensing: S) -> Result<Self, SimError> {
        scenario.validate()?;
        sensing.validate()?;
        let model = Unicycle::new(scenario.odometry.to_noise())?;
        Ok(Self {
            world: crate::world::from_config(&scenario.world, scenario.seed)?,
            sensing,
            model,
            motion: TrueMotion::new(scenario)?,
            odometry_rng: stream(scenario.seed, ODOMETRY_STREAM),
            sensor_rng: stream(scenario.seed, PIXEL_STREAM),
            total_steps: scenario.step_count(),
            index: 0,
            scenario: scenario.clone(),
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The true world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The simulated sensor.
    pub fn sensing(&self) -> &S {
        &self.sensing
    }

    /// The odometry model (noise as the estimator should use it).
    pub fn motion_model(&self) -> &Unicycle {
        &self.model
    }

    /// The fault events as applied, in scenario order.
    pub fn faults(&self) -> &[FaultEvent] {
        &self.motion.faults
    }

    /// The start pose (the pose of step 0).
    pub fn start_pose(&self) -> Pose2 {
        self.scenario.start.pose()
    }

    /// The time step \[s\].
    pub fn dt(&self) -> f64 {
        self.scenario.dt
    }

    /// Total number of steps of the run including the initial frame
    /// (`scenario.step_count() + 1`); [`ExactSizeIterator::len`] gives those left.
    pub fn total_steps(&self) -> u64 {
        self.total_steps + 1
    }

    /// The index of the next step.
    pub fn next_index(&self) -> u64 {
        self.index
    }

    /// The time of the next step's frame \[s\].
    pub fn next_time(&self) -> f64 {
        self.index as f64 * self.scenario.dt
    }

    /// The next step with the sensor's open-loop setting; `None` after the last.
    pub fn next_step(&mut self) -> Option<SimStep<S::Setting, Z>> {
        self.take_step(None)
    }

    /// The next step, its frame taken at `setting` if given (e.g. from
    /// [`Sensing::choose`] with the estimate) or else at the open-loop setting; `Ok(None)`
    /// after the last step.
    ///
    /// # Errors
    /// [`SimError::Sensor`] naming the value when `setting` is refused
    /// ([`Sensing::check_setting`], e.g. a NaN pan); the simulator is unchanged (the step
    /// is not taken).
    pub fn step_with(
        &mut self,
        setting: Option<S::Setting>,
    ) -> Result<Option<SimStep<S::Setting, Z>>, SimError> {
        if let Some(s) = &setting {
            self.sensing.check_setting(s)?;
        }
        Ok(self.take_step(setting))
    }

    /// The next step at a (checked) setting, or the open-loop one.
    fn take_step(&mut self, setting: Option<S::Setting>) -> Option<SimStep<S::Setting, Z>> {
        if self.index > self.total_steps {
            return None;
        }
        let k = self.index;
        let dt = self.scenario.dt;
        let t = k as f64 * dt;
        let (step_dt, true_velocity, odometry, fault) = if k == 0 {
            (0.0, Odometry::default(), Odometry::default(), None)
        } else {
            let (tv, odo, fault) = self.advance(k - 1, dt);
            (dt, tv, odo, fault)
        };
        let setting = setting.unwrap_or_else(|| self.sensing.open_loop(t));
        // An outage blanks the frames that end its motion steps (no pixel noise is drawn
        // for a blank frame).
        let observations = if fault == Some(FaultKind::Outage) {
            Vec::new()
        } else {
            self.sensing.observe(
                &setting,
                &self.motion.pose,
                &self.world,
                &mut self.sensor_rng,
            )
        };
        self.index += 1;
        Some(SimStep {
            index: k,
            t,
            dt: step_dt,
            true_pose: self.motion.pose,
            true_velocity,
            odometry,
            setting,
            observations,
            fault,
        })
    }

    /// Motion step m: from t = m·dt to (m+1)·dt. Returns (true velocity, reported
    /// odometry, active fault) and moves the true pose.
    fn advance(&mut self, m: u64, dt: f64) -> (Odometry, Odometry, Option<FaultKind>) {
        let step = self.motion.advance(m, dt);
        let odometry = self.noisy(step.wheels, dt);
        (step.velocity, odometry, step.fault.map(|f| f.kind))
    }

    /// Wheel velocities through the odometry's scale and bias errors (exact with the
    /// defaults), plus the eq. 5 noise (as the model gives it for a step of `dt`).
    fn noisy(&mut self, wheels: Odometry, dt: f64) -> Odometry {
        let (v, omega) = self.scenario.odometry.reported(wheels.v, wheels.omega);
        let n = self.model.control_noise_for(&Vector2::new(v, omega), dt);
        let ev: f64 = self.odometry_rng.sample(StandardNormal);
        let ew: f64 = self.odometry_rng.sample(StandardNormal);
        Odometry::new(v + n[(0, 0)].sqrt() * ev, omega + n[(1, 1)].sqrt() * ew)
    }
}

impl<S: Sensing<Z>, const Z: usize> Iterator for Simulator<S, Z> {
    type Item = SimStep<S::Setting, Z>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_step()
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = (self.total_steps + 1).saturating_sub(self.index) as usize;
        (left, Some(left))
    }
}

impl<S: Sensing<Z>, const Z: usize> ExactSizeIterator for Simulator<S, Z> {}

/// Odometry-only dead reckoning: integrates reported odometry with the unicycle model
/// from a start pose, as a filter's prediction alone would.
///
/// ```
/// use vslam_sim::DeadReckoning;
/// use vslam_geometry::Pose2;
/// use vslam_sensors::Odometry;
/// let mut dr = DeadReckoning::new(Pose2::identity());
/// let p = dr.update(&Odometry::new(1.0, 0.0), 0.5).unwrap();
/// assert!((p.x - 0.5).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadReckoning {
    pose: Pose2,
    model: Unicycle,
}

impl DeadReckoning {
    /// Dead reckoning from `start`.
    pub fn new(start: Pose2) -> Self {
        Self {
            pose: start,
            model: Unicycle::default(),
        }
    }

    /// The current pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Integrates one odometry reading over `dt` and returns the new pose (`dt = 0`: the
    /// pose unchanged).
    ///
    /// # Errors
    /// The unicycle model's error, naming the value, when `odometry.v` or `odometry.omega`
    /// is NaN or infinite, or `dt` is NaN, infinite or negative; the pose is then
    /// unchanged.
    pub fn update(&mut self, odometry: &Odometry, dt: f64) -> Result<Pose2, SensorError> {
        self.pose = self.model.propagate_pose(&self.pose, odometry, dt)?;
        Ok(self.pose)
    }
}
