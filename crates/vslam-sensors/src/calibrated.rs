//! Unicycle odometry that calibrates itself: the robot state carries the odometry's scale
//! factors and turn-rate bias, estimated by the filter like the pose.
//!
//! State x = (x, y, θ, s_v, s_ω, b_ω). For readings u = (v, ω) well above the
//! odometry's noise floor the true velocities are v_true = s_v·v and
//! ω_true = s_ω·ω + b_ω. A reading within a few σ₀ of zero (σ₀: the floor, the constant
//! parts `sigma_v`, `sigma_omega` of [`Unicycle`]'s noise over the step) is noise and
//! says nothing about a scale, so the scale acts on the reading's signal part
//! g(u) = u·L(u), L a smooth step from 0 to 1 around |u| = 3σ₀ (width 0.5σ₀):
//!
//! v_true = v + (s_v − 1)·g(v),  ω_true = ω + (s_ω − 1)·g(ω) + b_ω,
//!
//! and the pose moves as [`Unicycle`]'s does with these velocities. With no floor (noise
//! proportional to the motion) g(u) = u and the model is the plain one. The calibration
//! states follow a random walk (variance `walk²·T` per step); the readings carry
//! [`Unicycle`]'s noise (paper eq. 5). A calibration state whose prior variance and walk
//! are both zero stays at its start value: with the bias's at zero the model is the
//! scale-only one, with all three it is [`Unicycle`] itself.
//!
//! **Why the gate.** The readings are the model's inputs, so their noise sits in the
//! scales' regressor (errors in variables). When the robot stands still or drives
//! straight, a reading above a constant floor is pure noise, and the filter regresses the
//! camera's "no turn" on it, driving s_ω towards 0: the default room (floor 0.03 rad/s,
//! true s_ω 1.03, the slip and the lift) ended at s_ω 0.24 ± 0.015 with the plain model
//! and at 1.021 ± 0.006 with this gate (a hard cut at 2, 3 or 5 σ₀ gave 1.017–1.024);
//! without the faults, the softer step u³ / (u² + σ₀²) ended at −0.07.
//!
//! ```
//! use nalgebra::Vector2;
//! use vslam_geometry::Pose2;
//! use vslam_sensors::{CalibratedUnicycle, CalibrationPrior, MotionModel, testing};
//!
//! let model = CalibratedUnicycle::default();
//! let (x, p) = CalibrationPrior::default().start(&Pose2::identity())?;
//! assert_eq!((x[3], x[4], x[5]), (1.0, 1.0, 0.0));
//! assert!(p[(3, 3)] > 0.0 && p[(0, 0)] == 0.0);
//! // Both Jacobians against numeric differences, at a state with 5 % scale error:
//! let x = nalgebra::SVector::from([1.0, 2.0, 0.3, 1.05, 0.97, 0.01]);
//! let err = testing::check_motion_model(&model, &x, &Vector2::new(0.4, 0.2), 0.1, 1e-6)?;
//! assert!(err < 1e-6);
//! # Ok::<(), vslam_sensors::SensorError>(())
//! ```

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use vslam_geometry::{Pose2, wrap_angle};

use crate::error::{finite, finite_pose, non_negative};
use crate::{MotionLinearization, MotionModel, SensorError, Unicycle};

/// The size of [`CalibratedUnicycle`]'s robot state: (x, y, θ, s_v, s_ω, b_ω).
pub const CALIBRATED_STATE: usize = 6;

/// Index of s_v, the forward-velocity scale, in the robot state.
pub const SCALE_V: usize = 3;
/// Index of s_ω, the turn-rate scale, in the robot state.
pub const SCALE_OMEGA: usize = 4;
/// Index of b_ω, the turn-rate bias \[rad/s\], in the robot state.
pub const BIAS_OMEGA: usize = 5;

/// The random walk of the calibration states, as densities: over a step of T seconds a
/// state's variance grows by `walk² · T`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationWalk {
    /// Of s_v \[1/√s\].
    pub scale_v: f64,
    /// Of s_ω \[1/√s\].
    pub scale_omega: f64,
    /// Of b_ω \[rad/s/√s\].
    pub bias_omega: f64,
}

impl Default for CalibrationWalk {
    /// Slow drifts (1e-4 /√s: 0.1 % over 100 s) and no bias.
    fn default() -> Self {
        Self {
            scale_v: 1e-4,
            scale_omega: 1e-4,
            bias_omega: 0.0,
        }
    }
}

/// Where the calibration states start: at their nominal values (scales 1, bias 0) with
/// these standard deviations.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationPrior {
    /// σ of s_v at the start (dimensionless).
    pub sigma_scale_v: f64,
    /// σ of s_ω at the start (dimensionless).
    pub sigma_scale_omega: f64,
    /// σ of b_ω at the start \[rad/s\]; 0 (with a zero walk) leaves the bias out.
    pub sigma_bias_omega: f64,
}

impl Default for CalibrationPrior {
    /// Scales known to 10 % (1σ), no bias.
    fn default() -> Self {
        Self {
            sigma_scale_v: 0.1,
            sigma_scale_omega: 0.1,
            sigma_bias_omega: 0.0,
        }
    }
}

impl CalibrationPrior {
    /// Checks the σ's (finite, ≥ 0); the error names the first bad one and its value.
    pub fn validate(&self) -> Result<(), SensorError> {
        non_negative("sigma_scale_v", self.sigma_scale_v)?;
        non_negative("sigma_scale_omega", self.sigma_scale_omega)?;
        non_negative("sigma_bias_omega", self.sigma_bias_omega)
    }

    /// The robot state at `pose` with nominal calibration, and its covariance: the pose
    /// known exactly (as the paper starts), the calibration states with these σ's.
    ///
    /// # Errors
    /// A non-finite pose; a σ that is negative or not finite (naming it).
    pub fn start(
        &self,
        pose: &Pose2,
    ) -> Result<(SVector<f64, CALIBRATED_STATE>, SMatrix<f64, 6, 6>), SensorError> {
        finite_pose(pose)?;
        self.validate()?;
        let x = SVector::from([pose.x, pose.y, pose.theta, 1.0, 1.0, 0.0]);
        let mut p = SMatrix::zeros();
        p[(SCALE_V, SCALE_V)] = self.sigma_scale_v.powi(2);
        p[(SCALE_OMEGA, SCALE_OMEGA)] = self.sigma_scale_omega.powi(2);
        p[(BIAS_OMEGA, BIAS_OMEGA)] = self.sigma_bias_omega.powi(2);
        Ok((x, p))
    }
}

/// The unicycle with odometry scale factors and a turn-rate bias in its state (see the
/// module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CalibratedUnicycle {
    /// The reported velocities' noise (paper eq. 5), as for [`Unicycle`].
    pub odometry: Unicycle,
    /// The calibration states' random walk.
    pub walk: CalibrationWalk,
}

impl CalibratedUnicycle {
    /// A model from its parts; errors name a negative or non-finite parameter.
    pub fn new(odometry: Unicycle, walk: CalibrationWalk) -> Result<Self, SensorError> {
        let m = Self { odometry, walk };
        m.validate()?;
        Ok(m)
    }

    fn check(x: &SVector<f64, 6>, u: &Vector2<f64>, dt: f64) -> Result<(), SensorError> {
        Unicycle::check(&x.fixed_rows::<3>(0).into_owned(), u, dt)?;
        finite("scale_v", x[SCALE_V])?;
        finite("scale_omega", x[SCALE_OMEGA])?;
        finite("bias_omega", x[BIAS_OMEGA])?;
        Ok(())
    }

    /// The true velocities the state implies for the readings u over a step of `dt`:
    /// (v + (s_v − 1)·g(v), ω + (s_ω − 1)·g(ω) + b_ω), see the module documentation.
    pub fn true_velocities(&self, x: &SVector<f64, 6>, u: &Vector2<f64>, dt: f64) -> (f64, f64) {
        Self::velocities(x, u, &self.signals(u, dt))
    }

    fn velocities(x: &SVector<f64, 6>, u: &Vector2<f64>, g: &Signals) -> (f64, f64) {
        (
            u[0] + (x[SCALE_V] - 1.0) * g[0].0,
            u[1] + (x[SCALE_OMEGA] - 1.0) * g[1].0 + x[BIAS_OMEGA],
        )
    }

    /// The readings' signal parts (g(v), g(ω)) with their derivatives. The noise floor is
    /// the control noise at rest as the noise model states it: per step for a per-step
    /// model, and over its `reference_dt` for a density — not over the step `dt`, whose
    /// σ grows as 1/√dt: at MRCLAM's ~70 Hz odometry that floor (3σ₀ ≈ 0.12 m/s) took most
    /// of the robots' driving for noise, so that s_v, acting on the faster part alone,
    /// ended at 0.42–0.89 where the offline fit says 0.93.
    fn signals(&self, u: &Vector2<f64>, _dt: f64) -> Signals {
        let floor = self.odometry.control_noise(&Vector2::zeros());
        [
            signal(u[0], floor[(0, 0)].sqrt()),
            signal(u[1], floor[(1, 1)].sqrt()),
        ]
    }

    /// The checked step: the propagated state, the true forward velocity, the signals.
    fn step(
        &self,
        x: &SVector<f64, 6>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> Result<(SVector<f64, 6>, f64, Signals), SensorError> {
        Self::check(x, u, dt)?;
        let g = self.signals(u, dt);
        let (v, w) = Self::velocities(x, u, &g);
        let (s, c) = x[2].sin_cos();
        let next = SVector::from([
            x[0] + v * c * dt,
            x[1] + v * s * dt,
            wrap_angle(x[2] + w * dt),
            x[SCALE_V],
            x[SCALE_OMEGA],
            x[BIAS_OMEGA],
        ]);
        Ok((next, v, g))
    }
}

/// The signal parts (g, g′) of the two readings (v, ω).
type Signals = [(f64, f64); 2];

/// Readings within this many σ of the noise floor are taken as noise by the scales.
pub const SIGNAL_GATE_SIGMAS: f64 = 3.0;
/// The width of the gate's smooth step, in σ of the floor.
const SIGNAL_GATE_WIDTH: f64 = 0.5;

/// The part g(u) = u·L(u) of a reading the scale acts on, and g′(u), with the logistic
/// step L = 1 / (1 + exp(−(|u| − 3σ₀) / (0.5σ₀))); (u, 1) with no floor (σ₀ = 0).
fn signal(u: f64, floor_sigma: f64) -> (f64, f64) {
    if floor_sigma <= 0.0 {
        return (u, 1.0);
    }
    let w = SIGNAL_GATE_WIDTH * floor_sigma;
    let z = (u.abs() - SIGNAL_GATE_SIGMAS * floor_sigma) / w;
    let l = 1.0 / (1.0 + (-z).exp());
    (u * l, l + u.abs() * l * (1.0 - l) / w)
}

impl MotionModel<6, 2> for CalibratedUnicycle {
    fn propagate(
        &self,
        x: &SVector<f64, 6>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> Result<SVector<f64, 6>, SensorError> {
        Ok(self.step(x, u, dt)?.0)
    }

    fn linearize(
        &self,
        x: &SVector<f64, 6>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> Result<MotionLinearization<6, 2>, SensorError> {
        let (next, v, [(gv, dgv), (gw, dgw)]) = self.step(x, u, dt)?;
        let (s, c) = x[2].sin_cos();
        let mut d_state = SMatrix::<f64, 6, 6>::identity();
        d_state[(0, 2)] = -v * s * dt;
        d_state[(1, 2)] = v * c * dt;
        d_state[(0, SCALE_V)] = gv * c * dt;
        d_state[(1, SCALE_V)] = gv * s * dt;
        d_state[(2, SCALE_OMEGA)] = gw * dt;
        d_state[(2, BIAS_OMEGA)] = dt;
        let dv = 1.0 + (x[SCALE_V] - 1.0) * dgv;
        let dw = 1.0 + (x[SCALE_OMEGA] - 1.0) * dgw;
        let mut d_control = SMatrix::<f64, 6, 2>::zeros();
        d_control[(0, 0)] = dv * c * dt;
        d_control[(1, 0)] = dv * s * dt;
        d_control[(2, 1)] = dw * dt;
        Ok(MotionLinearization {
            state: next,
            d_state,
            d_control,
        })
    }

    fn control_noise(&self, u: &Vector2<f64>) -> Matrix2<f64> {
        self.odometry.control_noise(u)
    }

    fn control_noise_for(&self, u: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        self.odometry.control_noise_for(u, dt)
    }

    fn state_noise(&self, _x: &SVector<f64, 6>, dt: f64) -> SMatrix<f64, 6, 6> {
        let mut q = SMatrix::zeros();
        let dt = dt.max(0.0);
        q[(SCALE_V, SCALE_V)] = self.walk.scale_v.powi(2) * dt;
        q[(SCALE_OMEGA, SCALE_OMEGA)] = self.walk.scale_omega.powi(2) * dt;
        q[(BIAS_OMEGA, BIAS_OMEGA)] = self.walk.bias_omega.powi(2) * dt;
        q
    }

    fn odometry_parameters(&self) -> &[usize] {
        &[SCALE_V, SCALE_OMEGA, BIAS_OMEGA]
    }

    fn validate(&self) -> Result<(), SensorError> {
        self.odometry.validate()?;
        non_negative("walk.scale_v", self.walk.scale_v)?;
        non_negative("walk.scale_omega", self.walk.scale_omega)?;
        non_negative("walk.bias_omega", self.walk.bias_omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_calibration_moves_like_the_unicycle() {
        let m = CalibratedUnicycle::default();
        let (x, _) = CalibrationPrior::default()
            .start(&Pose2::new(1.0, -2.0, 0.4))
            .unwrap();
        let u = Vector2::new(0.7, -0.3);
        let a = m.propagate(&x, &u, 0.1).unwrap();
        let b = Unicycle::default()
            .propagate(&x.fixed_rows::<3>(0).into_owned(), &u, 0.1)
            .unwrap();
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-15, "{i}: {} vs {}", a[i], b[i]);
        }
    }

    /// Noise proportional to the velocities only: no floor.
    fn proportional() -> CalibratedUnicycle {
        let noise = crate::UnicycleNoise {
            sigma_v: 0.0,
            sigma_omega: 0.0,
            k_v: 0.05,
            k_omega: 0.05,
            reference_dt: None,
        };
        CalibratedUnicycle::new(Unicycle::new(noise).unwrap(), CalibrationWalk::default()).unwrap()
    }

    #[test]
    fn scales_and_bias_act_on_the_true_velocities() {
        let x = SVector::from([0.0, 0.0, 0.0, 1.05, 0.97, 0.02]);
        let n = proportional()
            .propagate(&x, &Vector2::new(1.0, 0.5), 2.0)
            .unwrap();
        assert!((n[0] - 2.1).abs() < 1e-12, "{}", n[0]);
        assert!((n[2] - (0.97 * 0.5 + 0.02) * 2.0).abs() < 1e-12, "{}", n[2]);
    }

    #[test]
    fn a_reading_within_the_noise_floor_carries_no_scale() {
        // The default floor is σ₀ = 0.02: a reading of 0.02 (1σ₀) is noise, the scale acts
        // on under 2 % of it; one of 0.5 is signal.
        let m = CalibratedUnicycle::default();
        let x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.5, 0.0]);
        let (_, w) = m.true_velocities(&x, &Vector2::new(0.0, 0.02), 0.1);
        assert!((w - 0.02).abs() < 0.5 * 0.02 * 0.02, "{w}");
        let lin = m.linearize(&x, &Vector2::new(0.0, 0.02), 0.1).unwrap();
        assert!(lin.d_state[(2, SCALE_OMEGA)].abs() < 0.02 * 0.02 * 0.1);
        let (_, w) = m.true_velocities(&x, &Vector2::new(0.0, 0.5), 0.1);
        assert!((w - 0.25).abs() < 1e-9, "{w}");
    }

    #[test]
    fn bad_values_are_named() {
        let m = CalibratedUnicycle::default();
        let x = SVector::from([0.0, 0.0, 0.0, f64::NAN, 1.0, 0.0]);
        let e = m.propagate(&x, &Vector2::zeros(), 0.1).unwrap_err();
        assert!(e.to_string().contains("scale_v"), "{e}");
        let bad = CalibrationWalk {
            bias_omega: -1.0,
            ..CalibrationWalk::default()
        };
        let e = CalibratedUnicycle::new(Unicycle::default(), bad).unwrap_err();
        assert!(e.to_string().contains("walk.bias_omega"), "{e}");
        let prior = CalibrationPrior {
            sigma_scale_omega: f64::INFINITY,
            ..CalibrationPrior::default()
        };
        let e = prior.start(&Pose2::identity()).unwrap_err();
        assert!(e.to_string().contains("sigma_scale_omega"), "{e}");
    }
}
