//! The one place where a measurement becomes a linearized observation for the filter:
//! the model's prediction and Jacobians at a state, the residual, the noise for that
//! measurement, and — with observability-constrained Jacobians — the projection that
//! makes them blind to the unobservable directions.

use nalgebra::{SMatrix, SVector};
use vslam_ekf::{Block, BlockId, Ekf, Observations};
use vslam_sensors::ObservationModel;

use crate::gauge::Gauge;
use crate::state::view;
use crate::{LandmarkId, MapError};

/// Where the sensor was when the measurement was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Viewpoint {
    /// The robot's current pose (the first three components of the robot block).
    Robot,
    /// A clone of a past pose (a buffered view replayed later).
    Clone(BlockId),
}

/// Pushes onto `out` the observation `z` (taken at `setting` from `from`) of `landmark`,
/// linearized at the state of `at`; its innovation is the residual z ⊖ h(at).
#[allow(clippy::too_many_arguments)]
pub(crate) fn push_observation<O, const R: usize, const Z: usize, const L: usize>(
    sensor: &O,
    gauge: Option<&Gauge<R>>,
    at: &Ekf,
    setting: &O::Setting,
    z: &SVector<f64, Z>,
    landmark: LandmarkId,
    from: Viewpoint,
    out: &mut Observations,
) -> Result<(), MapError>
where
    O: ObservationModel<Z, L>,
{
    let l = SVector::<f64, L>::from_column_slice(at.block_mean(landmark)?);
    let noise = sensor.noise_for(z);
    match from {
        Viewpoint::Robot => {
            let (y, h_r, h_l) =
                from_robot::<O, R, Z, L>(sensor, gauge, at.robot_mean(), &l, setting, z, landmark)?;
            out.push(
                y.as_slice(),
                &[
                    (Block::Robot, view(&h_r)),
                    (Block::Id(landmark), view(&h_l)),
                ],
                view(&noise),
            )?;
        }
        Viewpoint::Clone(clone) => {
            let c = at.block_mean(clone)?;
            let pose = vslam_geometry::Pose2::new(c[0], c[1], c[2]);
            let lin = sensor.linearize(setting, &pose, &l)?;
            let y = sensor.residual(z, &lin.z);
            let (mut h_c, mut h_l) = (lin.d_robot, lin.d_landmark);
            if let Some(g) = gauge {
                (h_c, h_l) = g.constrain(Block::Id(clone), landmark, &h_c, &h_l);
            }
            out.push(
                y.as_slice(),
                &[
                    (Block::Id(clone), view(&h_c)),
                    (Block::Id(landmark), view(&h_l)),
                ],
                view(&noise),
            )?;
        }
    }
    Ok(())
}

/// Pushes onto `out` the observation `z` of `landmark` taken from the robot, linearized at
/// the robot state `robot_at` (landmarks at `prior`'s means) but expressed about `prior`:
/// its innovation is z ⊖ h(robot_at) − H_r (x_prior − robot_at), the iterated EKF's, so
/// that an update of `prior` with it is one Gauss–Newton step on the step's MAP cost from
/// `robot_at` (the recovery's relocalized pose, when the prior is metres off).
#[allow(clippy::too_many_arguments)]
pub(crate) fn push_observation_about<O, const R: usize, const Z: usize, const L: usize>(
    sensor: &O,
    gauge: Option<&Gauge<R>>,
    prior: &Ekf,
    robot_at: &SVector<f64, R>,
    setting: &O::Setting,
    z: &SVector<f64, Z>,
    landmark: LandmarkId,
    out: &mut Observations,
) -> Result<(), MapError>
where
    O: ObservationModel<Z, L>,
{
    let l = SVector::<f64, L>::from_column_slice(prior.block_mean(landmark)?);
    let noise = sensor.noise_for(z);
    let (e, h_r, h_l) =
        from_robot::<O, R, Z, L>(sensor, gauge, robot_at.as_slice(), &l, setting, z, landmark)?;
    let r = prior.robot_mean();
    let d = SVector::<f64, R>::from_fn(|i, _| {
        let diff = r[i] - robot_at[i];
        if prior.is_angle(i) {
            vslam_geometry::wrap_angle(diff)
        } else {
            diff
        }
    });
    let y = e - h_r * d;
    out.push(
        y.as_slice(),
        &[
            (Block::Robot, view(&h_r)),
            (Block::Id(landmark), view(&h_l)),
        ],
        view(&noise),
    )?;
    Ok(())
}

/// The residual z ⊖ h and the Jacobians (robot block, landmark) of an observation taken
/// from the robot at state `robot` (its pose the first three components), OC-projected
/// when a gauge is given.
#[allow(clippy::type_complexity)]
fn from_robot<O, const R: usize, const Z: usize, const L: usize>(
    sensor: &O,
    gauge: Option<&Gauge<R>>,
    robot: &[f64],
    l: &SVector<f64, L>,
    setting: &O::Setting,
    z: &SVector<f64, Z>,
    landmark: LandmarkId,
) -> Result<(SVector<f64, Z>, SMatrix<f64, Z, R>, SMatrix<f64, Z, L>), MapError>
where
    O: ObservationModel<Z, L>,
{
    let pose = vslam_geometry::Pose2::new(robot[0], robot[1], robot[2]);
    let lin = sensor.linearize(setting, &pose, l)?;
    let y = sensor.residual(z, &lin.z);
    let mut h_r = SMatrix::<f64, Z, R>::zeros();
    h_r.fixed_view_mut::<Z, 3>(0, 0).copy_from(&lin.d_robot);
    let mut h_l = lin.d_landmark;
    if let Some(g) = gauge {
        (h_r, h_l) = g.constrain(Block::Robot, landmark, &h_r, &h_l);
    }
    Ok((y, h_r, h_l))
}
