//! One-line Jacobian checks for any model implementing the traits: each analytic Jacobian
//! is compared with central differences through [`vslam_geometry::check_jacobian`].
//!
//! A new sensor model proves itself with, e.g.,
//! `check_observation_model(&model, &setting, &robot, &landmark, 1e-6)?` inside a proptest;
//! [`check_landmark_point`] proves a parametrization's Euclidean point.
//!
//! ```
//! use vslam_sensors::{RangeBearing, testing::check_observation_model};
//! use vslam_geometry::Pose2;
//! use nalgebra::Vector2;
//! let err = check_observation_model(&RangeBearing::new(0.1, 0.01), &(), &Pose2::new(0.0, 0.0, 0.3),
//!     &Vector2::new(2.0, 1.0), 1e-6).unwrap();
//! assert!(err < 1e-6);
//! ```

use nalgebra::{SVector, Vector3};
use vslam_geometry::{Pose2, check_jacobian};

use crate::{InverseModel, MotionModel, ObservationModel, SensorError, View};

fn pose_of(v: &Vector3<f64>) -> Pose2 {
    Pose2::new(v[0], v[1], v[2])
}

/// `a − b` with the components in `angles` wrapped.
fn diff_wrapped<const N: usize>(
    a: &SVector<f64, N>,
    b: &SVector<f64, N>,
    angles: &[usize],
) -> SVector<f64, N> {
    let mut d = a - b;
    for &i in angles.iter().filter(|&&i| i < N) {
        d[i] = vslam_geometry::angle_diff(a[i], b[i]);
    }
    d
}

/// Checks ∂f/∂state and ∂f/∂u of a motion model at (state, u, dt); returns the worst
/// relative error. Differences of the model's angle components
/// ([`MotionModel::angles`]) are wrapped.
pub fn check_motion_model<const R: usize, const U: usize, M: MotionModel<R, U>>(
    model: &M,
    state: &SVector<f64, R>,
    u: &SVector<f64, U>,
    dt: f64,
    rel_tol: f64,
) -> Result<f64, SensorError> {
    let lin = model.linearize(state, u, dt)?;
    let angles = model.angles();
    let diff = |a: &SVector<f64, R>, b: &SVector<f64, R>| diff_wrapped(a, b, angles);
    let eval = |x: &SVector<f64, R>, u: &SVector<f64, U>| {
        model
            .propagate(x, u, dt)
            .unwrap_or(SVector::<f64, R>::repeat(f64::NAN))
    };
    let e1 = check_jacobian(
        "motion d/dstate",
        |x| eval(x, u),
        state,
        &lin.d_state,
        rel_tol,
        diff,
    )?;
    let e2 = check_jacobian(
        "motion d/dcontrol",
        |x| eval(state, x),
        u,
        &lin.d_control,
        rel_tol,
        diff,
    )?;
    Ok(e1.max(e2))
}

/// Checks ∂h/∂robot and ∂h/∂landmark of an observation model; returns the worst relative
/// error. Differences use the model's [`ObservationModel::residual`].
pub fn check_observation_model<const Z: usize, const L: usize, M: ObservationModel<Z, L>>(
    model: &M,
    setting: &M::Setting,
    robot: &Pose2,
    landmark: &SVector<f64, L>,
    rel_tol: f64,
) -> Result<f64, SensorError> {
    let lin = model.linearize(setting, robot, landmark)?;
    let h = |r: &Pose2, l: &SVector<f64, L>| {
        model
            .linearize(setting, r, l)
            .map(|x| x.z)
            .unwrap_or(SVector::<f64, Z>::repeat(f64::NAN))
    };
    let res = |a: &SVector<f64, Z>, b: &SVector<f64, Z>| model.residual(a, b);
    let e1 = check_jacobian(
        "observation d/drobot",
        |x| h(&pose_of(x), landmark),
        &robot.to_vector(),
        &lin.d_robot,
        rel_tol,
        res,
    )?;
    let e2 = check_jacobian(
        "observation d/dlandmark",
        |x| h(robot, x),
        landmark,
        &lin.d_landmark,
        rel_tol,
        res,
    )?;
    Ok(e1.max(e2))
}

/// Checks ∂g/∂pose_i and ∂g/∂z_i of an inverse model for every view; returns the worst
/// relative error. Differences of the landmark's angle components
/// ([`ObservationModel::landmark_angles`]) are wrapped.
pub fn check_inverse_model<const Z: usize, const L: usize, M: InverseModel<Z, L>>(
    model: &M,
    views: &[View<M::Setting, Z>],
    rel_tol: f64,
) -> Result<f64, SensorError> {
    let init = model.initialize(views)?;
    let g = |vs: &[View<M::Setting, Z>]| {
        model
            .initialize(vs)
            .map(|i| i.landmark)
            .unwrap_or(SVector::<f64, L>::repeat(f64::NAN))
    };
    let angles = model.landmark_angles();
    let sub = |a: &SVector<f64, L>, b: &SVector<f64, L>| diff_wrapped(a, b, angles);
    let mut worst = 0.0f64;
    for i in 0..views.len() {
        let with_pose = |x: &Vector3<f64>| {
            let mut vs = views.to_vec();
            vs[i].pose = pose_of(x);
            g(&vs)
        };
        worst = worst.max(check_jacobian(
            "inverse d/dpose",
            with_pose,
            &views[i].pose.to_vector(),
            &init.d_poses[i],
            rel_tol,
            sub,
        )?);
        let with_z = |z: &SVector<f64, Z>| {
            let mut vs = views.to_vec();
            vs[i].z = *z;
            g(&vs)
        };
        worst = worst.max(check_jacobian(
            "inverse d/dz",
            with_z,
            &views[i].z,
            &init.d_measurements[i],
            rel_tol,
            sub,
        )?);
    }
    Ok(worst)
}

/// Checks the Jacobian of [`ObservationModel::landmark_point`] at `landmark`; returns the
/// relative error, or `Ok(0.0)` when the model has no point there.
pub fn check_landmark_point<const Z: usize, const L: usize, M: ObservationModel<Z, L>>(
    model: &M,
    landmark: &SVector<f64, L>,
    rel_tol: f64,
) -> Result<f64, SensorError> {
    let Some((_, jac)) = model.landmark_point(landmark) else {
        return Ok(0.0);
    };
    let eval = |l: &SVector<f64, L>| {
        model
            .landmark_point(l)
            .map_or(Vector3::repeat(f64::NAN), |p| p.0)
    };
    Ok(check_jacobian(
        "landmark point d/dlandmark",
        eval,
        landmark,
        &jac,
        rel_tol,
        |a: &Vector3<f64>, b: &Vector3<f64>| a - b,
    )?)
}
