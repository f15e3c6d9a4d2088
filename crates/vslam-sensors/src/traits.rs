//! The model traits every sensor implements: motion, observation, and inverse
//! (initialization) models. The estimator only ever sees their linearizations.

use nalgebra::{SMatrix, SVector};
use vslam_geometry::Pose2;

use crate::SensorError;

/// The pose (x, y, θ) of a robot state: its first three components. Every robot state
/// of the project starts with the pose, so every observation model, which sees only the
/// pose, works with any robot state.
///
/// ```
/// use nalgebra::SVector;
/// use vslam_sensors::pose_of;
/// // (x, y, θ, s_v, s_ω): a pose with two odometry scale factors.
/// let state = SVector::<f64, 5>::from([1.0, 2.0, 0.5, 0.98, 1.01]);
/// assert_eq!(pose_of(&state), vslam_geometry::Pose2::new(1.0, 2.0, 0.5));
/// ```
pub fn pose_of<const R: usize>(state: &SVector<f64, R>) -> Pose2 {
    const { assert!(R >= 3, "a robot state starts with the pose (x, y, θ)") };
    Pose2::new(state[0], state[1], state[2])
}

/// A motion model: an `R`-dimensional robot state driven by a `U`-dimensional control.
///
/// state' = f(state, u, dt), with ∂f/∂state (R×R) and ∂f/∂u (R×U), and the covariance of
/// the control noise (U×U). The state starts with the planar pose (x, y, θ) (see
/// [`pose_of`]); the components after it are the model's own (odometry scale factors, a
/// gyro bias, body-frame velocities), which no observation model sees. They must not
/// change when the whole world is moved rigidly: the observability-constrained Jacobians
/// take them as invariant under a world translation and rotation (a world-frame velocity
/// would rotate with the world, and is not supported there).
///
/// # Implementing a motion model
///
/// A unicycle whose reported turn rate has an unknown scale s_ω, estimated in the state
/// (x, y, θ, s_ω):
///
/// ```
/// use nalgebra::{SMatrix, SVector, Vector2};
/// use vslam_sensors::{MotionLinearization, MotionModel, SensorError, testing};
///
/// struct ScaledTurnRate { sigma_v: f64, sigma_omega: f64, scale_walk: f64 }
///
/// impl MotionModel<4, 2> for ScaledTurnRate {
///     fn propagate(&self, x: &SVector<f64, 4>, u: &Vector2<f64>, dt: f64)
///         -> Result<SVector<f64, 4>, SensorError> {
///         let (s, c) = x[2].sin_cos();
///         Ok(SVector::from([x[0] + u[0] * c * dt, x[1] + u[0] * s * dt,
///                           vslam_geometry::wrap_angle(x[2] + x[3] * u[1] * dt), x[3]]))
///     }
///     fn linearize(&self, x: &SVector<f64, 4>, u: &Vector2<f64>, dt: f64)
///         -> Result<MotionLinearization<4, 2>, SensorError> {
///         let (s, c) = x[2].sin_cos();
///         let mut d_state = SMatrix::<f64, 4, 4>::identity();
///         d_state[(0, 2)] = -u[0] * s * dt;
///         d_state[(1, 2)] = u[0] * c * dt;
///         d_state[(2, 3)] = u[1] * dt;
///         let mut d_control = SMatrix::<f64, 4, 2>::zeros();
///         d_control[(0, 0)] = c * dt;
///         d_control[(1, 0)] = s * dt;
///         d_control[(2, 1)] = x[3] * dt;
///         Ok(MotionLinearization { state: self.propagate(x, u, dt)?, d_state, d_control })
///     }
///     fn control_noise(&self, _u: &Vector2<f64>) -> SMatrix<f64, 2, 2> {
///         SMatrix::from_diagonal(&Vector2::new(self.sigma_v.powi(2), self.sigma_omega.powi(2)))
///     }
///     // The scale is a slow random walk.
///     fn state_noise(&self, _x: &SVector<f64, 4>, dt: f64) -> SMatrix<f64, 4, 4> {
///         let mut q = SMatrix::zeros();
///         q[(3, 3)] = self.scale_walk.powi(2) * dt;
///         q
///     }
/// }
///
/// let model = ScaledTurnRate { sigma_v: 0.02, sigma_omega: 0.02, scale_walk: 1e-3 };
/// let x = SVector::from([1.0, 2.0, 0.3, 0.95]);
/// // One line proves both Jacobians against numeric differences:
/// let err = testing::check_motion_model(&model, &x, &Vector2::new(0.4, 0.2), 0.1, 1e-6).unwrap();
/// assert!(err < 1e-6);
/// ```
pub trait MotionModel<const R: usize, const U: usize> {
    /// Propagates the robot state by the control over `dt` seconds (angles wrapped).
    fn propagate(
        &self,
        state: &SVector<f64, R>,
        control: &SVector<f64, U>,
        dt: f64,
    ) -> Result<SVector<f64, R>, SensorError>;

    /// The propagated state with ∂f/∂state and ∂f/∂u at (state, control, dt).
    fn linearize(
        &self,
        state: &SVector<f64, R>,
        control: &SVector<f64, U>,
        dt: f64,
    ) -> Result<MotionLinearization<R, U>, SensorError>;

    /// Covariance of the control noise for this control (paper eq. 5).
    fn control_noise(&self, control: &SVector<f64, U>) -> SMatrix<f64, U, U>;

    /// Covariance of the control noise over a step of `dt` seconds, what the filter uses.
    /// Defaults to [`MotionModel::control_noise`] (the paper's per-step velocity noise);
    /// a model whose noise is a density (variance ∝ 1/dt, so the pose variance grows with
    /// time and not with the number of steps) overrides it.
    fn control_noise_for(&self, control: &SVector<f64, U>, _dt: f64) -> SMatrix<f64, U, U> {
        self.control_noise(control)
    }

    /// Process noise of the state itself over `dt` (R×R), added to G_u N G_uᵀ: the random
    /// walk of states that no control drives (scale factors, biases). Default: zero.
    fn state_noise(&self, _state: &SVector<f64, R>, _dt: f64) -> SMatrix<f64, R, R> {
        SMatrix::zeros()
    }

    /// The indices of the state's angle components (kept wrapped, differences wrapped).
    /// Default: the heading, index 2.
    fn angles(&self) -> &[usize] {
        &[2]
    }

    /// The indices of the state's odometry parameters (scale factors, biases: components
    /// after the pose that only the odometry's readings inform). While an odometry fault
    /// is suspected the pipeline holds them: the prediction does not couple them to the
    /// pose and the updates leave them unchanged (see `vslam_map::FaultRecovery`).
    /// Default: none.
    fn odometry_parameters(&self) -> &[usize] {
        &[]
    }

    /// Checks the model's own parameters; the error names the parameter. Default: valid.
    fn validate(&self) -> Result<(), SensorError> {
        Ok(())
    }
}

/// The result of [`MotionModel::linearize`].
#[derive(Debug, Clone, PartialEq)]
pub struct MotionLinearization<const R: usize, const U: usize> {
    /// The propagated state (angles wrapped).
    pub state: SVector<f64, R>,
    /// ∂f/∂state.
    pub d_state: SMatrix<f64, R, R>,
    /// ∂f/∂u.
    pub d_control: SMatrix<f64, R, U>,
}

/// An observation model z = h(robot, landmark) of a `Z`-dimensional measurement of an
/// `L`-dimensional landmark.
///
/// `Setting` is the sensor's articulation at capture time: [`PanTilt`](vslam_geometry::PanTilt)
/// for the pan–tilt camera, `()` for sensors fixed to the robot. The robot is seen through
/// its pose only (the first three components of any robot state, see [`pose_of`]).
///
/// # Implementing a sensor
///
/// A sensor that measures a planar landmark's position in the robot frame,
/// z = R(θ)ᵀ (l − p) — four required methods, the Jacobians proven by one line:
///
/// ```
/// use nalgebra::{Matrix2, SMatrix, Vector2};
/// use vslam_geometry::Pose2;
/// use vslam_sensors::{ObservationLinearization, ObservationModel, SensorError, testing};
///
/// struct RelativePosition { sigma: f64 }
///
/// impl ObservationModel<2, 2> for RelativePosition {
///     type Setting = ();
///     fn linearize(&self, _: &(), p: &Pose2, l: &Vector2<f64>)
///         -> Result<ObservationLinearization<2, 2>, SensorError> {
///         let (s, c) = p.theta.sin_cos();
///         let (dx, dy) = (l.x - p.x, l.y - p.y);
///         let rt = Matrix2::new(c, s, -s, c); // R(θ)ᵀ
///         let z = rt * Vector2::new(dx, dy);
///         let d_robot = SMatrix::<f64, 2, 3>::new(-c, -s, z.y, s, -c, -z.x);
///         Ok(ObservationLinearization { z, d_robot, d_landmark: rt })
///     }
///     fn observe(&self, s: &(), p: &Pose2, l: &Vector2<f64>) -> Result<Vector2<f64>, SensorError> {
///         Ok(self.linearize(s, p, l)?.z) // no field-of-view limit
///     }
///     fn noise(&self) -> Matrix2<f64> {
///         Matrix2::identity() * self.sigma.powi(2)
///     }
/// }
///
/// let sensor = RelativePosition { sigma: 0.1 };
/// let err = testing::check_observation_model(
///     &sensor, &(), &Pose2::new(1.0, 2.0, 0.7), &Vector2::new(3.0, -1.0), 1e-6).unwrap();
/// assert!(err < 1e-6);
/// ```
///
/// To initialize landmarks from it, implement [`InverseModel`] too (see there); the
/// pipeline (`vslam_map::Slam`) then takes it like any built-in model.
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

    /// The indices of the landmark parametrization's angle components (for example the
    /// ray direction φ of an inverse-depth landmark). The filter keeps them wrapped to
    /// (−π, π] and wraps their differences, and the Jacobian checker compares them
    /// wrapped. Default: none (a Euclidean point).
    fn landmark_angles(&self) -> &[usize] {
        &[]
    }

    /// The landmark's Euclidean point in the world (z = 0 for planar landmarks) and its
    /// Jacobian ∂p/∂landmark (3×L), for maps, metrics and figures; `None` when the
    /// parametrization has no point there (an inverse depth ≤ 0), or none at all (the
    /// default: such landmarks are counted, not drawn).
    fn landmark_point(
        &self,
        _landmark: &SVector<f64, L>,
    ) -> Option<(nalgebra::Vector3<f64>, SMatrix<f64, 3, L>)> {
        None
    }

    /// The landmark's point and that point's covariance J C Jᵀ, carried from the
    /// landmark's covariance `cov` through [`landmark_point`](Self::landmark_point)'s
    /// Jacobian: what ranks or draws landmarks of any parametrization in metres (an
    /// inverse-depth landmark's own covariance mixes metres, radians and inverse metres).
    /// `None` where there is no point.
    ///
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// use vslam_sensors::{ObservationModel, PtzCamera};
    /// let camera = PtzCamera::default();
    /// let cov = Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.3));
    /// let (p, c) = camera.landmark_point_covariance(&Vector3::new(1.0, 2.0, 3.0), &cov).unwrap();
    /// assert_eq!((p, c), (Vector3::new(1.0, 2.0, 3.0), cov)); // a point: J = I
    /// ```
    fn landmark_point_covariance(
        &self,
        landmark: &SVector<f64, L>,
        cov: &SMatrix<f64, L, L>,
    ) -> Option<(nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>)> {
        let (p, j) = self.landmark_point(landmark)?;
        Some((p, j * cov * j.transpose()))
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
///
/// # Implementing one
///
/// The relative-position sensor of [`ObservationModel`]'s example initializes a landmark
/// from one view: l = p + R(θ) z.
///
/// ```
/// use nalgebra::{Matrix2, SMatrix, Vector2};
/// use vslam_geometry::Pose2;
/// use vslam_sensors::{Initialization, InverseModel, ObservationLinearization,
///                     ObservationModel, SensorError, View, testing};
///
/// struct RelativePosition;
/// # impl ObservationModel<2, 2> for RelativePosition {
/// #     type Setting = ();
/// #     fn linearize(&self, _: &(), p: &Pose2, l: &Vector2<f64>)
/// #         -> Result<ObservationLinearization<2, 2>, SensorError> {
/// #         let (s, c) = p.theta.sin_cos();
/// #         let rt = Matrix2::new(c, s, -s, c);
/// #         let z = rt * Vector2::new(l.x - p.x, l.y - p.y);
/// #         let d_robot = SMatrix::<f64, 2, 3>::new(-c, -s, z.y, s, -c, -z.x);
/// #         Ok(ObservationLinearization { z, d_robot, d_landmark: rt })
/// #     }
/// #     fn observe(&self, s: &(), p: &Pose2, l: &Vector2<f64>) -> Result<Vector2<f64>, SensorError> {
/// #         Ok(self.linearize(s, p, l)?.z)
/// #     }
/// #     fn noise(&self) -> Matrix2<f64> { Matrix2::identity() * 0.01 }
/// # }
///
/// impl InverseModel<2, 2> for RelativePosition {
///     const MIN_VIEWS: usize = 1;
///     fn parallax(&self, _: &[View<(), 2>]) -> Option<f64> { None }
///     fn initialize(&self, views: &[View<(), 2>]) -> Result<Initialization<2, 2>, SensorError> {
///         let v = views.last().ok_or(SensorError::NotEnoughViews { needed: 1, got: 0 })?;
///         let (s, c) = v.pose.theta.sin_cos();
///         let r = Matrix2::new(c, -s, s, c);
///         let rz = r * v.z;
///         let landmark = Vector2::new(v.pose.x, v.pose.y) + rz;
///         let d_pose = SMatrix::<f64, 2, 3>::new(1.0, 0.0, -rz.y, 0.0, 1.0, rz.x);
///         Ok(Initialization { landmark, d_poses: vec![d_pose], d_measurements: vec![r] })
///     }
/// }
///
/// let view = View { pose: Pose2::new(1.0, 2.0, 0.7), setting: (), z: Vector2::new(2.0, -1.0) };
/// assert!(testing::check_inverse_model(&RelativePosition, &[view], 1e-6).unwrap() < 1e-6);
/// ```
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
