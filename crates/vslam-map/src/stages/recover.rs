//! Stage 3: recovery from odometry failures. When at least a fraction of the observations
//! of established landmarks in a step fail the gate, the odometry is the suspect (slip,
//! lift), not the map: the pose covariance is inflated, and the caller associates again.

use nalgebra::{Matrix3, Vector3};

use crate::config::Recovery;
use crate::stages::associate::Matches;
use crate::state::MapState;

/// Whether the step looks like an odometry failure; if so the pose covariance has been
/// inflated (`true`) and the association must be redone.
pub(crate) fn run<const R: usize>(
    state: &mut MapState<R>,
    recovery: &Recovery,
    matches: &Matches,
) -> bool {
    let Some(f) = recovery.settings() else {
        return false;
    };
    let established = |id| {
        state
            .landmarks
            .get(id)
            .is_some_and(|l| l.times_seen >= f.min_times_seen)
    };
    let gated = matches.gated.iter().filter(|g| established(&g.1)).count();
    let seen = gated
        + matches
            .matched
            .iter()
            .filter(|m| established(&m.landmark))
            .count();
    if !(seen >= f.min_observations.max(1) && gated as f64 >= f.gated_fraction * seen as f64) {
        return false;
    }
    let inflate = Matrix3::from_diagonal(&Vector3::new(
        f.sigma_xy.powi(2),
        f.sigma_xy.powi(2),
        f.sigma_theta.powi(2),
    ));
    state.inflate_pose(&inflate).is_ok()
}
