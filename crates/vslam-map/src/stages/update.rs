//! Stage 4: apply the matched observations — one stacked update (optionally iterated,
//! relinearizing through the same linearization as the association) or one at a time,
//! relinearizing and re-gating between them.

use vslam_ekf::Observations;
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
}

/// Applies `matched`, whose linearizations at the prior are `lin` (in the same order).
pub(crate) fn run<O, const R: usize, const Z: usize, const L: usize>(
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
            match result {
                Ok(r) => {
                    out.step_nis = Some((r.step_nis, Z * matched.len()));
                    for m in matched {
                        out.applied.push((m.index, m.landmark));
                        out.nis.push(m.nis);
                    }
                }
                Err(e) => out.error = Some(e.into()),
            }
        }
        UpdateConfig::Sequential { .. } => {
            let mut total = 0.0;
            let mut one = Observations::new();
            for (k, m) in matched.iter().enumerate() {
                one.clear();
                // Relinearize at the current estimate (the first uses the association's).
                if k == 0 {
                    one.push_from(lin, 0);
                } else {
                    let o = &observations[m.index];
                    if let Err(error) = push_observation::<O, R, Z, L>(
                        sensor,
                        state.gauge.as_ref(),
                        &state.ekf,
                        &o.setting,
                        &o.z,
                        m.landmark,
                        Viewpoint::Robot,
                        &mut one,
                    ) {
                        out.rejected.push(Rejection {
                            index: m.index,
                            error,
                        });
                        continue;
                    }
                }
                match state.ekf.nis(&one, 0) {
                    Ok(nis) if nis <= gate => {}
                    Ok(nis) => {
                        out.gated.push((m.index, m.landmark, nis));
                        continue;
                    }
                    Err(e) => {
                        out.rejected.push(Rejection {
                            index: m.index,
                            error: e.into(),
                        });
                        continue;
                    }
                }
                match state.ekf.update(&one) {
                    Ok(r) => {
                        total += r.step_nis;
                        out.nis.push(r.step_nis);
                        out.applied.push((m.index, m.landmark));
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
