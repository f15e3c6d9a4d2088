//! Simulated sensors: how a sensor sees the world from the true pose. [`Sensing`] is what
//! the [`Simulator`](crate::Simulator) asks at every frame; [`PtzSensing`] is the paper's
//! pan–tilt camera with its schedule and pixel noise, and [`FixedSensing`] turns any
//! observation model fixed to the robot (`Setting = ()`) into a simulated sensor.

use nalgebra::{SVector, Vector2, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::{Feedback, World};
use vslam_sensors::{ObservationModel, PtzCamera, SensorError};

use crate::SimError;
use crate::pantilt::{PanTiltMode, PanTiltSchedule};
use crate::scenario::Scenario;

/// One measurement of a landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimObservation<const Z: usize> {
    /// The landmark's identity ([`vslam_map::WorldLandmark::id`]).
    pub feature_id: u64,
    /// The noisy measurement (a pixel (u, v) for the camera).
    pub z: SVector<f64, Z>,
}

/// A simulated sensor of `Z`-dimensional measurements.
pub trait Sensing<const Z: usize> {
    /// The sensor's articulation at capture (pan/tilt, or `()`).
    type Setting: Copy + std::fmt::Debug + PartialEq;

    /// The setting at time `t` without feedback.
    fn open_loop(&self, t: f64) -> Self::Setting;

    /// The setting at time `t` given the estimate (active sensing). Default: open loop.
    fn choose(&self, t: f64, _feedback: &Feedback) -> Self::Setting {
        self.open_loop(t)
    }

    /// Whether [`Sensing::choose`] uses the estimate (the runner then provides it).
    fn is_active(&self) -> bool {
        false
    }

    /// Checks the sensor's own parameters once, when the simulator is built. Default:
    /// valid.
    ///
    /// # Errors
    /// The model's error naming the parameter.
    fn validate(&self) -> Result<(), SensorError> {
        Ok(())
    }

    /// Checks a setting given from outside (finite values).
    ///
    /// # Errors
    /// The model's error naming the value.
    fn check_setting(&self, _setting: &Self::Setting) -> Result<(), SensorError> {
        Ok(())
    }

    /// Every landmark of `world` the sensor sees from `pose` at `setting`, in world order,
    /// with noise drawn from `rng`.
    fn observe(
        &self,
        setting: &Self::Setting,
        pose: &Pose2,
        world: &World,
        rng: &mut ChaCha8Rng,
    ) -> Vec<SimObservation<Z>>;
}

/// The pan–tilt camera: its pinhole model, field of view and pixel noise (paper eq. 6–11),
/// a range limit, and the scenario's pan–tilt schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct PtzSensing {
    /// The camera model (as the estimator should use it).
    pub camera: PtzCamera,
    /// The pan–tilt schedule.
    pub schedule: PanTiltSchedule,
    /// Landmarks farther than this from the camera centre are not seen \[m\].
    pub max_range: f64,
}

impl PtzSensing {
    /// The camera and schedule of a scenario's `camera`, `start` and `pan_tilt` tables.
    ///
    /// # Errors
    /// [`SimError::Sensor`] if the camera's parameters are invalid.
    pub fn from_scenario(scenario: &Scenario) -> Result<Self, SimError> {
        let camera = scenario.camera.to_camera();
        camera.validate()?;
        Ok(Self {
            camera,
            schedule: PanTiltSchedule::from_scenario(scenario),
            max_range: scenario.camera.max_range,
        })
    }
}

impl Sensing<2> for PtzSensing {
    type Setting = PanTilt;

    fn open_loop(&self, t: f64) -> PanTilt {
        self.schedule.open_loop(t)
    }

    fn choose(&self, t: f64, feedback: &Feedback) -> PanTilt {
        self.schedule.choose(t, &feedback.pose, &feedback.landmarks)
    }

    fn is_active(&self) -> bool {
        matches!(self.schedule.mode, PanTiltMode::Active { .. })
    }

    fn check_setting(&self, pt: &PanTilt) -> Result<(), SensorError> {
        for (what, value) in [("pan", pt.pan), ("tilt", pt.tilt)] {
            if !value.is_finite() {
                return Err(SensorError::NonFinite { what, value });
            }
        }
        Ok(())
    }

    /// Every landmark within range, in front of the camera and inside the image, with
    /// pixel noise; points pushed outside the image by the noise are dropped.
    fn observe(
        &self,
        pan_tilt: &PanTilt,
        pose: &Pose2,
        world: &World,
        rng: &mut ChaCha8Rng,
    ) -> Vec<SimObservation<2>> {
        let camera_from_world = self.camera.camera_from_world(*pan_tilt, pose);
        let centre = self
            .camera
            .mount
            .world_from_camera(pose, *pan_tilt)
            .translation();
        let noise = self.camera.noise;
        let mut out = Vec::new();
        for l in &world.landmarks {
            if (l.position - centre).norm() > self.max_range {
                continue;
            }
            // Cheap rejection before the full projection.
            if camera_from_world.transform_point(&l.position).z < self.camera.min_depth {
                continue;
            }
            let Ok(pixel) = self.camera.project(*pan_tilt, pose, &l.position) else {
                continue;
            };
            let eu: f64 = rng.sample(StandardNormal);
            let ev: f64 = rng.sample(StandardNormal);
            let noisy = pixel + Vector2::new(noise.sigma_u * eu, noise.sigma_v * ev);
            if self.camera.check_in_image(&noisy).is_ok() {
                out.push(SimObservation {
                    feature_id: l.id,
                    z: noisy,
                });
            }
        }
        out
    }
}

/// Any observation model fixed to the robot as a simulated sensor: it sees every landmark
/// within `max_range` (3-D distance from the robot's position at z = 0) that the model's
/// [`ObservationModel::observe`] accepts (its field of view), with Gaussian noise of the
/// model's own covariance for that measurement ([`ObservationModel::noise_for`], drawn
/// through its Cholesky factor). `to_landmark` writes a world point in the model's
/// landmark parametrization ([`euclidean`] for points (x, y) or (x, y, z)). A planar
/// model in a world with landmark heights sees their (x, y) only, and the evaluation
/// compares its map (at z = 0) with the 3-D truth: give such a world heights of 0 (as
/// MRCLAM's is), or read the landmark errors as including the heights.
#[derive(Debug, Clone, Copy)]
pub struct FixedSensing<O, const L: usize> {
    /// The observation model.
    pub model: O,
    /// Landmarks farther than this are not seen \[m\].
    pub max_range: f64,
    /// A world point in the model's landmark parametrization.
    pub to_landmark: fn(&Vector3<f64>) -> SVector<f64, L>,
}

/// The first `L` coordinates of a world point: a planar (x, y) or a 3-D (x, y, z) point.
pub fn euclidean<const L: usize>(p: &Vector3<f64>) -> SVector<f64, L> {
    SVector::from_fn(|i, _| p[i.min(2)])
}

impl<O, const L: usize> FixedSensing<O, L> {
    /// A sensor with a range limit, for Euclidean landmarks ([`euclidean`]).
    pub fn new(model: O, max_range: f64) -> Self {
        Self {
            model,
            max_range,
            to_landmark: euclidean::<L>,
        }
    }
}

impl<O, const Z: usize, const L: usize> Sensing<Z> for FixedSensing<O, L>
where
    O: ObservationModel<Z, L, Setting = ()>,
{
    type Setting = ();

    fn open_loop(&self, _t: f64) {}

    /// The model's own parameters, and a range limit that is > 0 (possibly infinite).
    fn validate(&self) -> Result<(), SensorError> {
        self.model.validate()?;
        if !(self.max_range > 0.0) {
            return Err(SensorError::InvalidParameter {
                name: "max_range",
                value: self.max_range,
                reason: "must be > 0",
            });
        }
        Ok(())
    }

    fn observe(
        &self,
        _: &(),
        pose: &Pose2,
        world: &World,
        rng: &mut ChaCha8Rng,
    ) -> Vec<SimObservation<Z>> {
        let at = Vector3::new(pose.x, pose.y, 0.0);
        let mut out = Vec::new();
        for l in &world.landmarks {
            if (l.position - at).norm() > self.max_range {
                continue;
            }
            let Ok(z) = self
                .model
                .observe(&(), pose, &(self.to_landmark)(&l.position))
            else {
                continue;
            };
            // A noise that is not positive definite (the model's `validate` refuses
            // it for the built-in models) leaves the measurement out.
            let Some(chol) = self.model.noise_for(&z).cholesky() else {
                continue;
            };
            let e = SVector::<f64, Z>::from_fn(|_, _| rng.sample(StandardNormal));
            out.push(SimObservation {
                feature_id: l.id,
                z: z + chol.l() * e,
            });
        }
        out
    }
}
