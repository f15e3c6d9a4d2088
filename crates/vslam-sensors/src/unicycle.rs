//! Unicycle odometry (paper eq. 3–5): the robot moves with velocities u = (v, ω).
//!
//! x' = x + v cos θ T, y' = y + v sin θ T, θ' = θ + ω T; the true velocities are the
//! measured ones plus zero-mean Gaussian noise with covariance N = diag(σ_v², σ_ω²)
//! (optionally growing with |v| and |ω|).

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2};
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
#[derive(Debug, Clone, Copy, PartialEq)]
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
/// ```
/// use vslam_sensors::{MotionModel, Odometry, Unicycle};
/// use vslam_geometry::Pose2;
/// let model = Unicycle::default();
/// let p = model.propagate(&Pose2::identity(), &Odometry::new(1.0, 0.0).to_vector(), 0.5).unwrap();
/// assert!((p.x - 0.5).abs() < 1e-12);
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

    fn check(pose: &Pose2, u: &Vector2<f64>, dt: f64) -> Result<(), SensorError> {
        finite_pose(pose)?;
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

impl MotionModel<2> for Unicycle {
    fn propagate(&self, pose: &Pose2, u: &SVector<f64, 2>, dt: f64) -> Result<Pose2, SensorError> {
        Self::check(pose, u, dt)?;
        let (s, c) = pose.theta.sin_cos();
        Ok(Pose2::new(
            pose.x + u[0] * c * dt,
            pose.y + u[0] * s * dt,
            wrap_angle(pose.theta + u[1] * dt),
        ))
    }

    fn linearize(
        &self,
        pose: &Pose2,
        u: &SVector<f64, 2>,
        dt: f64,
    ) -> Result<MotionLinearization<2>, SensorError> {
        let next = self.propagate(pose, u, dt)?;
        let (s, c) = pose.theta.sin_cos();
        let v = u[0];
        let d_pose = Matrix3::new(1.0, 0.0, -v * s * dt, 0.0, 1.0, v * c * dt, 0.0, 0.0, 1.0);
        let d_control = SMatrix::<f64, 3, 2>::new(c * dt, 0.0, s * dt, 0.0, 0.0, dt);
        Ok(MotionLinearization {
            pose: next,
            d_pose,
            d_control,
        })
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
