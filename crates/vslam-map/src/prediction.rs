//! What the map expects the sensor to see at the next step, before the step is taken: each
//! mapped landmark's predicted measurement and its innovation covariance S at the
//! predicted robot state. An active-search front end (image corners matched to landmarks
//! inside their χ² ellipses, paper §IV.A step 3) asks for it through the [`Predictor`]
//! the runner hands to [`StepSource::measure`](crate::StepSource::measure).
//!
//! The prediction does not change the pipeline: it propagates the robot block alone
//! (P_rr' = F P_rr Fᵀ + Q, P_rl' = F P_rl) and reads the landmark blocks as they are.
//! The Jacobians are the standard ones (the observability-constrained projection only
//! matters for the update's information, not for where to look).

use nalgebra::{SMatrix, SVector};
use vslam_sensors::{InverseModel, MotionModel, SensorError};

use crate::slam::Slam;
use crate::{FeatureId, LandmarkId, MapError};

/// One mapped landmark's predicted measurement at the step being made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedObservation<const Z: usize> {
    /// The landmark.
    pub landmark: LandmarkId,
    /// The feature it was initialized from (what an observation of it should carry).
    pub feature: Option<FeatureId>,
    /// The predicted measurement h(x̂⁻).
    pub z: SVector<f64, Z>,
    /// The innovation covariance S = H P⁻ Hᵀ + N (N at the predicted measurement).
    pub s: SMatrix<f64, Z, Z>,
}

/// Predicts what a sensor at a given setting will measure at the step being made.
pub trait Predictor<S, const Z: usize> {
    /// Every mapped landmark the model can predict from the predicted robot state at
    /// `setting` (a landmark behind a camera, or without a point to project — an inverse
    /// depth ≤ 0 — is left out; one outside the image is not: the caller knows its
    /// image).
    ///
    /// # Errors
    /// [`MapError`] when the step's control or time step cannot be predicted with, or
    /// the setting is refused.
    fn predict(&self, setting: &S) -> Result<Vec<PredictedObservation<Z>>, MapError>;

    /// The predicted robot pose at the step being made (the pose part of the predicted
    /// robot state), for example to say where the camera is when tracking features that
    /// are not mapped yet.
    ///
    /// # Errors
    /// As [`Predictor::predict`], when the step's control or time step cannot be
    /// predicted with.
    fn pose(&self) -> Result<vslam_geometry::Pose2, MapError>;
}

/// The predicted robot block of a step: the pipeline's [`Predictor`] for it.
#[derive(Debug)]
pub struct StepPredictor<'a, M, O, const R: usize, const U: usize, const Z: usize, const L: usize>
where
    O: InverseModel<Z, L>,
{
    slam: &'a Slam<M, O, R, U, Z, L>,
    /// The predicted robot mean, its covariance and the motion Jacobian F, or why they
    /// could not be made.
    robot: Result<PredictedRobot<R>, MapError>,
}

/// The robot block after the motion model.
#[derive(Debug, Clone, Copy)]
struct PredictedRobot<const R: usize> {
    mean: SVector<f64, R>,
    cov: SMatrix<f64, R, R>,
    d_state: SMatrix<f64, R, R>,
}

impl<'a, M, O, const R: usize, const U: usize, const Z: usize, const L: usize>
    StepPredictor<'a, M, O, R, U, Z, L>
where
    M: MotionModel<R, U>,
    O: InverseModel<Z, L>,
{
    /// The prediction of `slam` with `control` over `dt` (checked as [`Slam::step`]
    /// checks them; an error is returned by [`Predictor::predict`]).
    pub(crate) fn new(
        slam: &'a Slam<M, O, R, U, Z, L>,
        control: &SVector<f64, U>,
        dt: f64,
    ) -> Self {
        let robot = crate::stages::predict::motion(slam.motion(), &slam.robot_state(), control, dt)
            .map(|(lin, q)| {
                let p = slam.robot_covariance();
                PredictedRobot {
                    mean: lin.state,
                    cov: lin.d_state * p * lin.d_state.transpose() + q,
                    d_state: lin.d_state,
                }
            });
        Self { slam, robot }
    }
}

impl<M, O, const R: usize, const U: usize, const Z: usize, const L: usize> Predictor<O::Setting, Z>
    for StepPredictor<'_, M, O, R, U, Z, L>
where
    M: MotionModel<R, U>,
    O: InverseModel<Z, L>,
{
    fn pose(&self) -> Result<vslam_geometry::Pose2, MapError> {
        let robot = self.robot.as_ref().map_err(Clone::clone)?;
        Ok(vslam_geometry::Pose2::new(
            robot.mean[0],
            robot.mean[1],
            robot.mean[2],
        ))
    }

    fn predict(&self, setting: &O::Setting) -> Result<Vec<PredictedObservation<Z>>, MapError> {
        let robot = self.robot.as_ref().map_err(Clone::clone)?;
        let sensor = self.slam.sensor();
        sensor.validate_setting(setting)?;
        let pose = self.pose()?;
        let ekf = self.slam.ekf();
        let c = ekf.covariance();
        let mut out = Vec::new();
        // (In compressed mode, only the open area's landmarks.)
        for info in self.slam.landmark_infos().filter(|i| ekf.contains(i.id)) {
            let range = ekf.block_range(info.id)?;
            let l = SVector::<f64, L>::from_column_slice(ekf.block_mean(info.id)?);
            let lin = match sensor.linearize(setting, &pose, &l) {
                Ok(lin) => lin,
                // Behind the camera, or otherwise not predictable from here (an
                // inverse-depth landmark whose inverse depth an update took through zero
                // has no point to project).
                Err(
                    SensorError::BehindCamera { .. }
                    | SensorError::OutsideImage { .. }
                    | SensorError::ZeroRange { .. }
                    | SensorError::BehindFirstView { .. },
                ) => {
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let p_rl = SMatrix::<f64, R, L>::from_fn(|i, j| c[(i, range.start + j)]);
            let p_ll = SMatrix::<f64, L, L>::from_fn(|i, j| c[(range.start + i, range.start + j)]);
            let mut h_r = SMatrix::<f64, Z, R>::zeros();
            h_r.fixed_view_mut::<Z, 3>(0, 0).copy_from(&lin.d_robot);
            let h_l = lin.d_landmark;
            let cross = h_r * robot.d_state * p_rl * h_l.transpose();
            let s = h_r * robot.cov * h_r.transpose()
                + cross
                + cross.transpose()
                + h_l * p_ll * h_l.transpose()
                + sensor.noise_for(&lin.z);
            out.push(PredictedObservation {
                landmark: info.id,
                feature: info.feature,
                z: lin.z,
                s: (s + s.transpose()) * 0.5,
            });
        }
        Ok(out)
    }
}
