//! Stage 4: apply the matched observations — one stacked update (optionally iterated,
//! relinearizing through the same linearization as the association) or one at a time,
//! relinearizing and re-gating between them.
//!
//! When the estimator refuses the stacked update because f64 cannot carry it at once
//! ([`EkfError::PrecisionLoss`]: hundreds of observations bringing an inflated pose
//! variance down by 10⁵ in one step, as after a fault in a dense world), the block is
//! applied in parts instead: halves, recursively, down to single observations. The first
//! half keeps the linearization it had; each later half is relinearized at the estimate
//! the earlier ones left and re-gated observation by observation, as the sequential update
//! does. Without it such a step, and every step after it while the pose stays inflated,
//! would update nothing.

use vslam_ekf::{EkfError, Observations};
use vslam_sensors::InverseModel;

use crate::config::UpdateConfig;
use crate::linearize::{Viewpoint, push_observation};
use crate::report::{Measurement, Rejection};
use crate::stages::Context;
use crate::stages::associate::Matched;
use crate::state::MapState;
use crate::{LandmarkId, MapError};

/// What the update did.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Updated {
    /// Observations applied: (index, landmark).
    pub(crate) applied: Vec<(usize, LandmarkId)>,
    /// Their NIS.
    pub(crate) nis: Vec<f64>,
    /// The step's stacked NIS and its degrees of freedom.
    pub(crate) step_nis: Option<(f64, usize)>,
    /// Observations the sequential update's re-gating refused.
    pub(crate) gated: Vec<(usize, LandmarkId, f64)>,
    /// Observations the sequential update could not relinearize.
    pub(crate) rejected: Vec<Rejection>,
    /// Kept relinearizations of the iterated update.
    pub(crate) iterations: usize,
    /// The iterated update's cost after the plain step and after the last kept iterate.
    pub(crate) iterated_cost: Option<(f64, f64)>,
    /// An update the filter refused.
    pub(crate) error: Option<MapError>,
    /// Updates the block was applied in (1 for one stacked update; more when the precision
    /// guard refused it whole).
    pub(crate) parts: usize,
    /// Whether the odometry's parameters were held through the update.
    pub(crate) parameters_held: bool,
    /// Observations the consensus test held out that passed the gate after the update
    /// and were applied then.
    pub(crate) rescued: usize,
}

/// Applies `matched`, whose linearizations at the prior are `lin` (in the same order),
/// then gives the observations the consensus test held out (`held_out`) their second
/// chance: linearized at the updated estimate and gated there, those that pass are
/// applied as one more update. While the odometry's parameters are held after a
/// suspected fault, the update is the
/// Schmidt–Kalman one: they (and their covariance) are released unchanged afterwards. A
/// hold or release the estimator refuses (neither can happen: the indices are checked
/// when the pipeline is made, and updates alone never make a release fail) keeps the
/// plain update and is reported as the step's update error.
pub(crate) fn run<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &mut MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    matched: &[Matched],
    lin: &Observations,
    held_out: &[Matched],
) -> Updated
where
    O: InverseModel<Z, L>,
{
    let held = match state.held_parameters() {
        [] => Ok(None),
        held => state.ekf.hold(vslam_ekf::Block::Robot, held).map(Some),
    };
    let mut out = apply(ctx, state, observations, matched, lin);
    if !held_out.is_empty() && out.error.is_none() {
        rescue(ctx, state, observations, held_out, &mut out);
    }
    let released = match held {
        Ok(None) => Ok(false),
        Ok(Some(held)) => state.ekf.release(held).map(|()| true),
        Err(e) => Err(e),
    };
    match released {
        Ok(held) => out.parameters_held = held,
        Err(e) => {
            out.error.get_or_insert(e.into());
        }
    }
    out
}

fn apply<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &mut MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    matched: &[Matched],
    lin: &Observations,
) -> Updated
where
    O: InverseModel<Z, L>,
{
    let Context {
        sensor,
        config,
        gate,
    } = ctx;
    let mut out = Updated::default();
    if matched.is_empty() {
        return out;
    }
    match config.update {
        UpdateConfig::Block { iterations, .. } => {
            let result = if iterations.get() > 1 {
                let gauge = state.gauge.as_ref();
                // Relinearize every matched observation at the iterate.
                let relinearize = |at: &vslam_ekf::Ekf, batch: &mut Observations| {
                    matched.iter().all(|m| {
                        let o = &observations[m.index];
                        push_observation::<O, R, Z, L>(
                            sensor,
                            gauge,
                            at,
                            &o.setting,
                            &o.z,
                            m.landmark,
                            Viewpoint::Robot,
                            batch,
                        )
                        .is_ok()
                    })
                };
                state
                    .ekf
                    .update_iterated(lin, iterations.get(), relinearize)
                    .map(|r| {
                        out.iterations = r.kept;
                        out.iterated_cost = r.cost;
                        r.last
                    })
            } else {
                state.ekf.update(lin)
            };
            let result = result.map(|r| r.step_nis);
            let total = settle(ctx, state, observations, matched, lin, result, &mut out);
            if !out.applied.is_empty() {
                out.step_nis = Some((total, Z * out.applied.len()));
            }
        }
        UpdateConfig::Sequential { .. } => {
            let mut total = 0.0;
            let mut one = Observations::new();
            for (k, m) in matched.iter().enumerate() {
                one.clear();
                // Relinearize at the current estimate (the first uses the association's).
                let kept = if k == 0 {
                    one.push_from(lin, 0);
                    gate_last(state, &mut one, m, gate, &mut out)
                } else {
                    push_gated(ctx, state, observations, m, &mut one, &mut out)
                };
                if kept.is_none() {
                    continue;
                }
                match state.ekf.update(&one) {
                    Ok(r) => {
                        total += r.step_nis;
                        out.nis.push(r.step_nis);
                        out.applied.push((m.index, m.landmark));
                        out.parts += 1;
                    }
                    Err(e) => out.error = Some(e.into()),
                }
            }
            if !out.applied.is_empty() {
                out.step_nis = Some((total, Z * out.applied.len()));
            }
        }
    }
    state.mark_seen(out.applied.iter().map(|a| a.1));
    out
}

/// The second chance of the observations the consensus test held out (see [`run`]).
fn rescue<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &mut MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    held_out: &[Matched],
    out: &mut Updated,
) where
    O: InverseModel<Z, L>,
{
    let (kept, batch) = relinearize(ctx, state, observations, held_out, out);
    if kept.is_empty() {
        return;
    }
    let before = out.applied.len();
    let r = state.ekf.update(&batch).map(|r| r.step_nis);
    let nis = settle(ctx, state, observations, &kept, &batch, r, out);
    let rescued = out.applied.len() - before;
    out.rescued = rescued;
    state.mark_seen(out.applied[before..].iter().map(|a| a.1));
    let (total, dof) = out.step_nis.unwrap_or((0.0, 0));
    out.step_nis = Some((total + nis, dof + Z * rescued));
}

/// Settles the update of `matched`, linearized at the estimate before it as `batch` (same
/// order), whose result (its stacked NIS) is `result`: an applied update is recorded in
/// `out` (the observations, their NIS, one part); one the precision guard refused is
/// applied as two halves, recursively (see the module's documentation); any other error
/// is recorded. Returns the stacked NIS of the parts applied.
fn settle<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &mut MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    matched: &[Matched],
    batch: &Observations,
    result: Result<f64, EkfError>,
    out: &mut Updated,
) -> f64
where
    O: InverseModel<Z, L>,
{
    match result {
        Ok(nis) => {
            out.parts += 1;
            for m in matched {
                out.applied.push((m.index, m.landmark));
                out.nis.push(m.nis);
            }
            nis
        }
        Err(EkfError::PrecisionLoss { .. }) if matched.len() > 1 => {
            let mid = matched.len() / 2;
            let mut first = Observations::new();
            for i in 0..mid {
                first.push_from(batch, i);
            }
            let r = state.ekf.update(&first).map(|r| r.step_nis);
            let mut total = settle(ctx, state, observations, &matched[..mid], &first, r, out);
            let (rest, second) = relinearize(ctx, state, observations, &matched[mid..], out);
            if !rest.is_empty() {
                let r = state.ekf.update(&second).map(|r| r.step_nis);
                total += settle(ctx, state, observations, &rest, &second, r, out);
            }
            total
        }
        Err(e) => {
            out.error = Some(e.into());
            0.0
        }
    }
}

/// Linearizes `matched` at the current estimate and gates each observation there; returns
/// those that pass (with their NIS there) and their batch. The others are added to `out`
/// as gated or rejected.
fn relinearize<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    matched: &[Matched],
    out: &mut Updated,
) -> (Vec<Matched>, Observations)
where
    O: InverseModel<Z, L>,
{
    let mut kept = Vec::with_capacity(matched.len());
    let mut batch = Observations::new();
    for m in matched {
        if let Some(nis) = push_gated(ctx, state, observations, m, &mut batch, out) {
            kept.push(Matched { nis, ..*m });
        }
    }
    (kept, batch)
}

/// Pushes `m` linearized at the current estimate onto `batch` and gates it there (see
/// [`gate_last`]); a linearization that fails is added to `out` as rejected.
fn push_gated<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    m: &Matched,
    batch: &mut Observations,
    out: &mut Updated,
) -> Option<f64>
where
    O: InverseModel<Z, L>,
{
    let o = &observations[m.index];
    let pushed = push_observation::<O, R, Z, L>(
        ctx.sensor,
        state.gauge.as_ref(),
        &state.ekf,
        &o.setting,
        &o.z,
        m.landmark,
        Viewpoint::Robot,
        batch,
    );
    match pushed {
        Ok(()) => gate_last(state, batch, m, ctx.gate, out),
        Err(error) => {
            out.rejected.push(Rejection {
                index: m.index,
                error,
            });
            None
        }
    }
}

/// The NIS of `batch`'s last observation (`m`'s) at the current estimate if it passes
/// `gate`; otherwise it is taken off `batch` and added to `out` as gated (or rejected when
/// its NIS cannot be formed).
fn gate_last<const R: usize>(
    state: &MapState<R>,
    batch: &mut Observations,
    m: &Matched,
    gate: f64,
    out: &mut Updated,
) -> Option<f64> {
    let last = batch.len() - 1;
    match state.ekf.nis(batch, last) {
        Ok(nis) if nis <= gate => return Some(nis),
        Ok(nis) => out.gated.push((m.index, m.landmark, nis)),
        Err(e) => out.rejected.push(Rejection {
            index: m.index,
            error: e.into(),
        }),
    }
    batch.truncate(last);
    None
}
