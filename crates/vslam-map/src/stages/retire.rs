//! Stage 5: retire landmarks that keep failing the gate. A landmark observed and gated in
//! `drop_after_gated` consecutive steps is more likely mis-initialized than the robot lost
//! (that case is the recovery's): it is removed, and its feature is mapped again from
//! fresh views.

use crate::LandmarkId;
use crate::config::RetireConfig;
use crate::state::MapState;

/// Counts this step's strikes (`applied` clears a landmark's, each gated observation adds
/// one) and removes the landmarks that reached the limit; returns them.
pub(crate) fn run<const R: usize>(
    state: &mut MapState<R>,
    config: &RetireConfig,
    applied: &[(usize, LandmarkId)],
    gated: &[(usize, LandmarkId, f64)],
) -> Vec<LandmarkId> {
    let mut removed = Vec::new();
    let Some(max) = config.drop_after_gated else {
        return removed;
    };
    for (_, id) in applied {
        state.strikes.remove(id);
    }
    for &(_, id, _) in gated {
        let n = state.strikes.entry(id).or_insert(0);
        *n += 1;
        if *n >= max.get() && state.remove_landmark(id).is_ok() {
            removed.push(id);
        }
    }
    removed
}
