//! The simulator: true motion, odometry with Gaussian velocity noise (paper eq. 5) and
//! fault events, and noisy PTZ camera observations of the world's landmarks, step by step.
//!
//! Step 0 is the initial frame at t = 0 (dt = 0, zero odometry, the start pose). Step k ≥ 1
//! covers the motion from t = (k−1)·dt to k·dt and the image taken at k·dt:
//!
//! - the true pose integrates the **true velocities** with [`Unicycle::propagate`];
//! - the odometry reports the **wheel velocities** plus zero-mean Gaussian noise with
//!   σ_v² = sigma_v² + (k_v v)², σ_ω² = sigma_omega² + (k_ω ω)² (eq. 5). Normally the true
//!   velocities are the wheel velocities (the commanded ones), so the filter's model
//!   "true = reported + noise" holds exactly;
//! - faults break this on purpose: in a **slip** the true velocities are
//!   (v_factor·v, omega_factor·ω) of the wheel velocities; in a **lift** the robot is
//!   carried by (dx, dy, dθ) (spread evenly over the event's steps) while the wheels are
//!   still, so the odometry reports only its noise around zero.

use nalgebra::{Vector2, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use vslam_geometry::{PanTilt, Pose2, wrap_angle};
use vslam_sensors::{MotionModel, Odometry, PtzCamera, SensorError, Unicycle};

use crate::SimError;
use crate::pantilt::PanTiltSchedule;
use crate::rng::{ODOMETRY_STREAM, PIXEL_STREAM, stream};
use crate::scenario::{FaultConfig, Scenario, fault_window};
use crate::trajectory::WaypointController;
use crate::world::World;

/// The kind of a fault event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Wheel slip: the truth moves less (or otherwise) than the wheels report.
    Slip,
    /// Lift: the truth is displaced while the wheels report nothing.
    Lift,
}

impl FaultKind {
    /// `"slip"` or `"lift"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Slip => "slip",
            Self::Lift => "lift",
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
    /// Slip: (v_factor, omega_factor); lift: unused (1, 1).
    pub factors: (f64, f64),
    /// Lift: (dx, dy, dθ) of the whole event \[m, m, rad\]; slip: zero.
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

/// One image point of a landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimObservation {
    /// The landmark's identity ([`crate::WorldLandmark::id`]).
    pub feature_id: u64,
    /// The noisy pixel (u, v), inside the image.
    pub pixel: Vector2<f64>,
}

/// One simulation step: what happened (truth) and what the sensors reported.
#[derive(Debug, Clone, PartialEq)]
pub struct SimStep {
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
    /// The pan–tilt setting at which this step's image was taken.
    pub pan_tilt: PanTilt,
    /// Every landmark seen in this step's image.
    pub observations: Vec<SimObservation>,
    /// The fault active over this step's motion, if any.
    pub fault: Option<FaultKind>,
}

/// The simulator of a scenario; iterate it (or call [`Simulator::next_step`]) for
/// `scenario.step_count() + 1` steps.
///
/// ```
/// use vslam_sim::{Scenario, Simulator};
/// let s = Scenario::default_scenario();
/// let mut sim = Simulator::new(&s).unwrap();
/// let first = sim.next_step().unwrap();
/// assert_eq!((first.index, first.t, first.dt), (0, 0.0, 0.0));
/// assert!(!first.observations.is_empty());
/// assert_eq!(sim.count(), s.step_count() as usize);
/// ```
#[derive(Debug, Clone)]
pub struct Simulator {
    scenario: Scenario,
    world: World,
    camera: PtzCamera,
    model: Unicycle,
    controller: WaypointController,
    schedule: PanTiltSchedule,
    faults: Vec<FaultEvent>,
    odometry_rng: ChaCha8Rng,
    pixel_rng: ChaCha8Rng,
    max_range: f64,
    total_steps: u64,
    index: u64,
    pose: Pose2,
}

impl Simulator {
    /// A simulator for a (validated) scenario: builds the world, the camera, the
    /// controller, the schedule and the random streams from the seed.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        scenario.validate()?;
        let camera = scenario.camera.to_camera();
        camera.validate()?;
        let model = Unicycle::new(scenario.odometry.to_noise())?;
        let start = scenario.start.pose();
        Ok(Self {
            world: World::from_config(&scenario.world, scenario.seed)?,
            camera,
            model,
            controller: WaypointController::from_config(&scenario.trajectory, &start)?,
            schedule: PanTiltSchedule::from_scenario(scenario),
            faults: scenario
                .faults
                .iter()
                .enumerate()
                .map(|(i, f)| FaultEvent::from_config(i, f, scenario.dt))
                .collect::<Result<_, _>>()?,
            odometry_rng: stream(scenario.seed, ODOMETRY_STREAM),
            pixel_rng: stream(scenario.seed, PIXEL_STREAM),
            max_range: scenario.camera.max_range,
            total_steps: scenario.step_count(),
            index: 0,
            pose: start,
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

    /// The camera model (as the estimator should use it).
    pub fn camera(&self) -> &PtzCamera {
        &self.camera
    }

    /// The odometry model (noise as the estimator should use it).
    pub fn motion_model(&self) -> &Unicycle {
        &self.model
    }

    /// The pan–tilt schedule (for an active runner to call [`PanTiltSchedule::choose`]).
    pub fn schedule(&self) -> &PanTiltSchedule {
        &self.schedule
    }

    /// The fault events as applied, in scenario order.
    pub fn faults(&self) -> &[FaultEvent] {
        &self.faults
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

    /// The time of the next step's image \[s\].
    pub fn next_time(&self) -> f64 {
        self.index as f64 * self.scenario.dt
    }

    /// The next step with the schedule's open-loop pan–tilt setting; `None` after the last.
    pub fn next_step(&mut self) -> Option<SimStep> {
        self.take_step(None)
    }

    /// The next step, its image taken at `pan_tilt` if given (e.g. from
    /// [`PanTiltSchedule::choose`] with the estimator's state) or else at the schedule's
    /// open-loop setting; `Ok(None)` after the last step.
    ///
    /// # Errors
    /// [`SimError::Sensor`] naming `pan` or `tilt` when `pan_tilt` is NaN or infinite; the
    /// simulator is unchanged (the step is not taken).
    pub fn step_with(&mut self, pan_tilt: Option<PanTilt>) -> Result<Option<SimStep>, SimError> {
        if let Some(pt) = pan_tilt {
            for (what, value) in [("pan", pt.pan), ("tilt", pt.tilt)] {
                if !value.is_finite() {
                    return Err(SensorError::NonFinite { what, value }.into());
                }
            }
        }
        Ok(self.take_step(pan_tilt))
    }

    /// The next step at a (finite) setting, or the open-loop one.
    fn take_step(&mut self, pan_tilt: Option<PanTilt>) -> Option<SimStep> {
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
        let pan_tilt = pan_tilt.unwrap_or_else(|| self.schedule.open_loop(t));
        let observations = self.observe(&pan_tilt);
        self.index += 1;
        Some(SimStep {
            index: k,
            t,
            dt: step_dt,
            true_pose: self.pose,
            true_velocity,
            odometry,
            pan_tilt,
            observations,
            fault,
        })
    }

    /// Motion step m: from t = m·dt to (m+1)·dt. Returns (true velocity, reported
    /// odometry, active fault) and moves the true pose.
    fn advance(&mut self, m: u64, dt: f64) -> (Odometry, Odometry, Option<FaultKind>) {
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
            let odometry = self.noisy(Odometry::default(), dt);
            return (Odometry::default(), odometry, Some(FaultKind::Lift));
        }
        // The controller only refuses a non-finite pose (dt is validated), which a validated
        // scenario cannot produce (bounded speeds, steps and lifts); should it happen, the
        // wheels stay still rather than the run panicking.
        let wheels = if self.schedule.in_still_phase(t0) {
            Odometry::default()
        } else {
            self.controller.command(&self.pose, dt).unwrap_or_default()
        };
        let odometry = self.noisy(wheels, dt);
        let true_velocity = match fault {
            Some(f) => Odometry::new(f.factors.0 * wheels.v, f.factors.1 * wheels.omega),
            None => wheels,
        };
        // Fails only for a non-finite pose (unreachable, see above), which then stays.
        if let Ok(pose) = self
            .model
            .propagate(&self.pose, &true_velocity.to_vector(), dt)
        {
            self.pose = pose;
        }
        (true_velocity, odometry, fault.map(|f| f.kind))
    }

    /// Wheel velocities plus the eq. 5 noise (as the model gives it for a step of `dt`).
    fn noisy(&mut self, wheels: Odometry, dt: f64) -> Odometry {
        let n = self.model.control_noise_for(&wheels.to_vector(), dt);
        let ev: f64 = self.odometry_rng.sample(StandardNormal);
        let ew: f64 = self.odometry_rng.sample(StandardNormal);
        Odometry::new(
            wheels.v + n[(0, 0)].sqrt() * ev,
            wheels.omega + n[(1, 1)].sqrt() * ew,
        )
    }

    /// Every landmark within range, in front of the camera and inside the image, with
    /// pixel noise; points pushed outside the image by the noise are dropped.
    fn observe(&mut self, pan_tilt: &PanTilt) -> Vec<SimObservation> {
        let camera_from_world = self.camera.camera_from_world(*pan_tilt, &self.pose);
        let centre = self
            .camera
            .mount
            .world_from_camera(&self.pose, *pan_tilt)
            .translation();
        let noise = self.camera.noise;
        let mut out = Vec::new();
        for l in &self.world.landmarks {
            if (l.position - centre).norm() > self.max_range {
                continue;
            }
            // Cheap rejection before the full projection.
            if camera_from_world.transform_point(&l.position).z < self.camera.min_depth {
                continue;
            }
            let Ok(pixel) = self.camera.project(*pan_tilt, &self.pose, &l.position) else {
                continue;
            };
            let eu: f64 = self.pixel_rng.sample(StandardNormal);
            let ev: f64 = self.pixel_rng.sample(StandardNormal);
            let noisy = pixel + Vector2::new(noise.sigma_u * eu, noise.sigma_v * ev);
            if self.camera.check_in_image(&noisy).is_ok() {
                out.push(SimObservation {
                    feature_id: l.id,
                    pixel: noisy,
                });
            }
        }
        out
    }
}

impl Iterator for Simulator {
    type Item = SimStep;

    fn next(&mut self) -> Option<SimStep> {
        self.next_step()
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = (self.total_steps + 1).saturating_sub(self.index) as usize;
        (left, Some(left))
    }
}

impl ExactSizeIterator for Simulator {}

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
        self.pose = self
            .model
            .propagate(&self.pose, &odometry.to_vector(), dt)?;
        Ok(self.pose)
    }
}
