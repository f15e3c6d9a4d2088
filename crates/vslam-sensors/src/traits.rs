//! The model traits every sensor implements: motion, observation, and inverse
//! (initialization) models. The estimator only ever sees their linearizations.

use nalgebra::{SMatrix, SVector};
use vslam_geometry::Pose2;

use crate::SensorError;

/// A motion model of the planar robot pose driven by a `U`-dimensional control.
///
/// pose' = f(pose, u, dt), with ∂f/∂pose (3×3) and ∂f/∂u (3×U), and the covariance of the
/// control noise (U×U).
pub trait MotionModel<const U: usize> {
    /// Propagates the pose by the control over `dt` seconds.
    fn propagate(
        &self,
        pose: &Pose2,
        control: &SVector<f64, U>,
        dt: f64,
    ) -> Result<Pose2, SensorError>;

    /// The propagated pose with ∂f/∂pose and ∂f/∂u at (pose, control, dt).
    fn linearize(
        &self,
        pose: &Pose2,
        control: &SVector<f64, U>,
        dt: f64,
    ) -> Result<MotionLinearization<U>, SensorError>;

    /// Covariance of the control noise for this control (paper eq. 5).
    fn control_noise(&self, control: &SVector<f64, U>) -> SMatrix<f64, U, U>;

    /// Covariance of the control noise over a step of `dt` seconds, what the filter uses.
    /// Defaults to [`MotionModel::control_noise`] (the paper's per-step velocity noise);
    /// a model whose noise is a density (variance ∝ 1/dt, so the pose variance grows with
    /// time and not with the number of steps) overrides it.
    fn control_noise_for(&self, control: &SVector<f64, U>, _dt: f64) -> SMatrix<f64, U, U> {
        self.control_noise(control)
    }
}

/// The result of [`MotionModel::linearize`].
#[derive(Debug, Clone, PartialEq)]
pub struct MotionLinearization<const U: usize> {
    /// The propagated pose (θ wrapped).
    pub pose: Pose2,
    /// ∂f/∂pose.
    pub d_pose: SMatrix<f64, 3, 3>,
    /// ∂f/∂u.
    pub d_control: SMatrix<f64, 3, U>,
}

/// An observation model z = h(robot, landmark) of a `Z`-dimensional measurement of an
/// `L`-dimensional landmark.
///
/// `Setting` is the sensor's articulation at capture time: [`PanTilt`](vslam_geometry::PanTilt)
/// for the pan–tilt camera, `()` for sensors fixed to the robot.
pub trait ObservationModel<const Z: usize, const L: usize> {
    /// The sensor's articulation when the measurement was taken.
    type Setting: Copy + std::fmt::Debug + PartialEq;

    /// The predicted measurement with ∂h/∂robot (Z×3) and ∂h/∂landmark (Z×L).
    ///
    /// Errors where the model is undefined (e.g. behind the camera, zero range) or on
    /// non-finite input; it does not reject predictions outside the sensor's field of view
    /// (see [`ObservationModel::observe`]).
    fn linearize(
        &self,
        setting: &Self::Setting,
        robot: &Pose2,
        landmark: &SVector<f64, L>,
    ) -> Result<ObservationLinearization<Z, L>, SensorError>;

    /// What the sensor would report: the prediction, with the field of view enforced
    /// (e.g. [`SensorError::OutsideImage`]).
    fn observe(
        &self,
        setting: &Self::Setting,
        robot: &Pose2,
        landmark: &SVector<f64, L>,
    ) -> Result<SVector<f64, Z>, SensorError>;

    /// Measurement noise covariance R (Z×Z).
    fn noise(&self) -> SMatrix<f64, Z, Z>;

    /// The noise covariance of one particular measurement `z`, for sensors whose noise
    /// grows with what they measure (e.g. a range that is less precise far away). The
    /// pipeline uses this for every update and initialization. Default: [`Self::noise`].
    fn noise_for(&self, _z: &SVector<f64, Z>) -> SMatrix<f64, Z, Z> {
        self.noise()
    }

    /// The residual `a ⊖ b` of two measurements (angles wrapped). Default: `a − b`.
    fn residual(&self, a: &SVector<f64, Z>, b: &SVector<f64, Z>) -> SVector<f64, Z> {
        a - b
    }

    /// Checks the model's own parameters (finite, positive noise and so on); the error
    /// names the parameter. The SLAM pipeline calls it once, when it is built. Default:
    /// always valid.
    fn validate(&self) -> Result<(), SensorError> {
        Ok(())
    }

    /// Checks a sensor setting is usable (e.g. finite pan and tilt). Default: always usable.
    fn validate_setting(&self, _setting: &Self::Setting) -> Result<(), SensorError> {
        Ok(())
    }

    /// Checks a measurement is usable (finite, in range); the error names the value.
    fn validate_measurement(&self, z: &SVector<f64, Z>) -> Result<(), SensorError> {
        crate::error::finite_slice("measurement", z.as_slice())
    }
}

/// The result of [`ObservationModel::linearize`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationLinearization<const Z: usize, const L: usize> {
    /// Predicted measurement h(robot, landmark).
    pub z: SVector<f64, Z>,
    /// ∂h/∂robot.
    pub d_robot: SMatrix<f64, Z, 3>,
    /// ∂h/∂landmark.
    pub d_landmark: SMatrix<f64, Z, L>,
}

/// One view of a feature: where the robot was, how the sensor was set, what it measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View<S, const Z: usize> {
    /// Robot pose at capture.
    pub pose: Pose2,
    /// Sensor articulation at capture.
    pub setting: S,
    /// The measurement.
    pub z: SVector<f64, Z>,
}

/// An inverse (initialization) model: landmark = g(views), with the Jacobians of g w.r.t.
/// every view's pose and measurement (paper eq. 12–15 for the camera).
pub trait InverseModel<const Z: usize, const L: usize>: ObservationModel<Z, L> {
    /// How many views the model needs (1 for range–bearing, 2 for bearing-only and the camera).
    const MIN_VIEWS: usize;

    /// The angle \[rad\] between the views' viewing rays, computed from the measurements
    /// alone (no landmark needed); `None` for a single-view model. The map manager uses it
    /// to decide when a pair of views has enough parallax.
    fn parallax(&self, views: &[View<Self::Setting, Z>]) -> Option<f64>;

    /// The landmark and its Jacobians. Errors below the parallax / conditioning threshold,
    /// when the point lies behind a view, or on non-finite input.
    fn initialize(
        &self,
        views: &[View<Self::Setting, Z>],
    ) -> Result<Initialization<Z, L>, SensorError>;

    /// Covariance of what the views do not determine, added to the new landmark's
    /// covariance on top of what the views' poses and noise give (e.g. the inverse depth
    /// of a landmark seen once). Default: zero (the views determine the landmark).
    fn prior_covariance(&self) -> SMatrix<f64, L, L> {
        SMatrix::<f64, L, L>::zeros()
    }
}

/// The result of [`InverseModel::initialize`].
#[derive(Debug, Clone, PartialEq)]
pub struct Initialization<const Z: usize, const L: usize> {
    /// The landmark.
    pub landmark: SVector<f64, L>,
    /// ∂g/∂pose_i for each view i.
    pub d_poses: Vec<SMatrix<f64, L, 3>>,
    /// ∂g/∂z_i for each view i.
    pub d_measurements: Vec<SMatrix<f64, L, Z>>,
}
