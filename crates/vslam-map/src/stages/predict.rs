//! Stage 1: predict the robot through the motion model, advance the clock, and let the
//! buffered views that are now too old leave (with their pose clones). While the
//! odometry's parameters are held after a suspected fault, the prediction does not couple
//! them to the rest of the robot state: the readings are suspect, and their Jacobian in
//! the parameters would correlate the pose with the scales by a motion that did not
//! happen.

use nalgebra::{SMatrix, SVector};
use vslam_sensors::{MotionLinearization, MotionModel, SensorError};

use crate::MapError;
use crate::buffer::FeatureBuffer;
use crate::stages::initialize::release_clones;
use crate::state::MapState;

/// Predicts with `control` over `dt`. The step's own inputs are checked here, so a motion
/// model that does not check them cannot corrupt the clock; nothing changes on error.
pub(crate) fn run<M, const R: usize, const U: usize>(
    state: &mut MapState<R>,
    motion_model: &M,
    control: &SVector<f64, U>,
    dt: f64,
) -> Result<(), MapError>
where
    M: MotionModel<R, U>,
{
    let (mut lin, q) = motion(motion_model, &state.robot(), control, dt)?;
    let held = state.held_parameters();
    for &j in held {
        for i in (0..R).filter(|i| !held.contains(i)) {
            lin.d_state[(i, j)] = 0.0;
        }
    }
    state.predict(&lin, &q, dt)
}

/// The motion linearization at `robot` with `control` over `dt` and the process noise Q
/// it adds, after checking the step's own inputs (a finite, non-negative `dt`, a finite
/// control).
pub(crate) fn motion<M, const R: usize, const U: usize>(
    motion: &M,
    robot: &SVector<f64, R>,
    control: &SVector<f64, U>,
    dt: f64,
) -> Result<(MotionLinearization<R, U>, SMatrix<f64, R, R>), MapError>
where
    M: MotionModel<R, U>,
{
    if !dt.is_finite() {
        return Err(SensorError::NonFinite {
            what: "dt",
            value: dt,
        }
        .into());
    }
    if dt < 0.0 {
        return Err(SensorError::InvalidParameter {
            name: "dt",
            value: dt,
            reason: "must be ≥ 0",
        }
        .into());
    }
    if let Some(&value) = control.iter().find(|c| !c.is_finite()) {
        return Err(SensorError::NonFinite {
            what: "control",
            value,
        }
        .into());
    }
    let lin = motion.linearize(robot, control, dt)?;
    let q = lin.d_control * motion.control_noise_for(control, dt) * lin.d_control.transpose()
        + motion.state_noise(robot, dt);
    Ok((lin, q))
}

/// Drops the buffered views older than the buffer's age limit and marginalizes the pose
/// clones no remaining view uses; returns how many left.
pub(crate) fn expire<S: Clone, const R: usize, const Z: usize>(
    state: &mut MapState<R>,
    buffer: &mut FeatureBuffer<S, Z>,
) -> usize {
    let expired = buffer.expire(state.time);
    release_clones(state, buffer, &expired);
    expired.len()
}
