//! Unicycle odometry (paper eq. 3–5): the robot moves with velocities u = (v, ω).
//!
//! x' = x + v cos θ T, y' = y + v sin θ T, θ' = θ + ω T; the true velocities are the
//! measured ones plus zero-mean Gaussian noise with covariance N = diag(σ_v², σ_ω²)
//! (optionally growing with |v| and |ω|).

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use vslam_geometry::{Pose2, wrap_angle};

use crate::error::{finite, finite_pose, non_negative, positive};
use crate::{MotionLinearization, MotionModel, SensorError};

/// Odometry control u = (v, ω): forward velocity \[m/s\] and turn rate \[rad/s\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Odometry {
    /// Forward velocity v \[m/s\].
    pub v: f64,
    /// Angular velocity ω \[rad/s\].
    pub omega: f64,
}

impl Odometry {
    /// A control from its parts.
    pub const fn new(v: f64, omega: f64) -> Self {
        Self { v, omega }
    }

    /// As the vector (v, ω) the motion-model trait takes.
    pub fn to_vector(self) -> Vector2<f64> {
        Vector2::new(self.v, self.omega)
    }
}

/// Standard deviations of the odometry velocity noise (paper eq. 5):
/// σ_v² = sigma_v² + (k_v v)², σ_ω² = sigma_omega² + (k_omega ω)².
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnicycleNoise {
    /// Constant part of σ_v \[m/s\].
    pub sigma_v: f64,
    /// Constant part of σ_ω \[rad/s\].
    pub sigma_omega: f64,
    /// Part of σ_v proportional to |v| (dimensionless).
    pub k_v: f64,
    /// Part of σ_ω proportional to |ω| (dimensionless).
    pub k_omega: f64,
    /// When set, the σ's are densities at this reference step \[s\]: over a step of dt the
    /// velocity variance is σ² · dt_ref / dt, so the pose uncertainty grows with elapsed
    /// time whatever the odometry rate (needed for high-rate, uneven real odometry).
    /// `None` (the default) is the paper's per-step noise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_dt: Option<f64>,
}

impl Default for UnicycleNoise {
    fn default() -> Self {
        Self {
            sigma_v: 0.02,
            sigma_omega: 0.02,
            k_v: 0.0,
            k_omega: 0.0,
            reference_dt: None,
        }
    }
}

/// The unicycle motion model with its velocity noise.
///
/// Its robot state is the pose (x, y, θ) alone; [`Unicycle::propagate_pose`] takes and
/// returns a [`Pose2`].
///
/// ```
/// use vslam_sensors::{MotionModel, Odometry, Unicycle};
/// use vslam_geometry::Pose2;
/// let model = Unicycle::default();
/// let p = model.propagate_pose(&Pose2::identity(), &Odometry::new(1.0, 0.0), 0.5).unwrap();
/// assert!((p.x - 0.5).abs() < 1e-12);
/// let s = model.propagate(&p.to_vector(), &Odometry::new(0.0, 1.0).to_vector(), 0.5).unwrap();
/// assert!((s[2] - 0.5).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Unicycle {
    /// Velocity noise.
    pub noise: UnicycleNoise,
}

impl Unicycle {
    /// A model with the given noise; errors on negative or non-finite deviations.
    pub fn new(noise: UnicycleNoise) -> Result<Self, SensorError> {
        for (name, v) in [
            ("sigma_v", noise.sigma_v),
            ("sigma_omega", noise.sigma_omega),
            ("k_v", noise.k_v),
            ("k_omega", noise.k_omega),
        ] {
            non_negative(name, v)?;
        }
        if let Some(r) = noise.reference_dt {
            positive("reference_dt", r)?;
        }
        Ok(Self { noise })
    }

    /// [`MotionModel::propagate`] on a [`Pose2`] and an [`Odometry`].
    ///
    /// # Errors
    /// As [`MotionModel::propagate`]: a non-finite pose or control, or a bad `dt`.
    pub fn propagate_pose(
        &self,
        pose: &Pose2,
        odometry: &Odometry,
        dt: f64,
    ) -> Result<Pose2, SensorError> {
        let s = self.propagate(&pose.to_vector(), &odometry.to_vector(), dt)?;
        Ok(Pose2::new(s[0], s[1], s[2]))
    }

    /// Checks a pose, a control and a step (finite; `dt` ≥ 0), naming the bad value.
    pub(crate) fn check(
        state: &Vector3<f64>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> Result<(), SensorError> {
        finite_pose(&Pose2::new(state[0], state[1], state[2]))?;
        finite("odometry v", u[0])?;
        finite("odometry omega", u[1])?;
        finite("dt", dt)?;
        if dt < 0.0 {
            return Err(SensorError::InvalidParameter {
                name: "dt",
                value: dt,
                reason: "must be ≥ 0",
            });
        }
        Ok(())
    }
}

impl MotionModel<3, 2> for Unicycle {
    fn propagate(
        &self,
        pose: &Vector3<f64>,
        u: &SVector<f64, 2>,
        dt: f64,
    ) -> Result<Vector3<f64>, SensorError> {
        Self::check(pose, u, dt)?;
        let (s, c) = pose[2].sin_cos();
        Ok(Vector3::new(
            pose[0] + u[0] * c * dt,
            pose[1] + u[0] * s * dt,
            wrap_angle(pose[2] + u[1] * dt),
        ))
    }

    fn linearize(
        &self,
        pose: &Vector3<f64>,
        u: &SVector<f64, 2>,
        dt: f64,
    ) -> Result<MotionLinearization<3, 2>, SensorError> {
        let next = self.propagate(pose, u, dt)?;
        let (s, c) = pose[2].sin_cos();
        let v = u[0];
        let d_state = Matrix3::new(1.0, 0.0, -v * s * dt, 0.0, 1.0, v * c * dt, 0.0, 0.0, 1.0);
        let d_control = SMatrix::<f64, 3, 2>::new(c * dt, 0.0, s * dt, 0.0, 0.0, dt);
        Ok(MotionLinearization {
            state: next,
            d_state,
            d_control,
        })
    }

    fn validate(&self) -> Result<(), SensorError> {
        Self::new(self.noise).map(|_| ())
    }

    fn control_noise(&self, u: &SVector<f64, 2>) -> Matrix2<f64> {
        let n = &self.noise;
        let sv2 = n.sigma_v.powi(2) + (n.k_v * u[0]).powi(2);
        let sw2 = n.sigma_omega.powi(2) + (n.k_omega * u[1]).powi(2);
        Matrix2::new(sv2, 0.0, 0.0, sw2)
    }

    fn control_noise_for(&self, u: &SVector<f64, 2>, dt: f64) -> Matrix2<f64> {
        let n = self.control_noise(u);
        match self.noise.reference_dt {
            // Over dt = 0 nothing moves; G_u is zero too, so any finite value does.
            Some(r) if dt > 0.0 => n * (r / dt),
            Some(_) => Matrix2::zeros(),
            None => n,
        }
    }
}
