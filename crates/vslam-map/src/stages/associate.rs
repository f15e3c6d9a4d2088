//! Stage 2: validate the step's observations and match them to mapped landmarks (paper
//! §IV.A step 3) — by feature id, by nearest neighbour, or by joint compatibility — each
//! match gated by its NIS. The matched observations' linearizations are left, in match
//! order, in the batch the update will use.

use std::collections::HashMap;

use nalgebra::SVector;
use vslam_ekf::Observations;
use vslam_sensors::InverseModel;

use crate::association::{Candidate, jcbb, nearest_neighbour};
use crate::config::Association;
use crate::linearize::{Viewpoint, push_observation, push_observation_about};
use crate::report::{Measurement, Rejection};
use crate::stages::Context;
use crate::state::MapState;
use crate::{LandmarkId, MapError};

/// One observation matched to a landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Matched {
    /// Its index in the step's input.
    pub(crate) index: usize,
    /// The landmark.
    pub(crate) landmark: LandmarkId,
    /// Its NIS at the prior.
    pub(crate) nis: f64,
}

/// The association's result.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Matches {
    /// Matched observations; the i-th is observation i of the linearized batch.
    pub(crate) matched: Vec<Matched>,
    /// Observations of a mapped landmark that failed the gate: (index, landmark, NIS).
    pub(crate) gated: Vec<(usize, LandmarkId, f64)>,
    /// Observations that could not be linearized or gated.
    pub(crate) rejected: Vec<Rejection>,
    /// Matched observations the consensus test left out of the batch (indices): neither
    /// matched nor gated here, and no new landmark's (the update stage judges them).
    pub(crate) held_out: Vec<usize>,
    /// Hypotheses the consensus test tried (0: it did not run).
    pub(crate) hypotheses: usize,
    /// Observations of mapped landmarks outside the open area (compressed mode): not
    /// used, and not buffered either.
    pub(crate) outside_area: Vec<usize>,
    /// Matched observations left out by the step's budget
    /// ([`SlamConfig::max_updates`](crate::SlamConfig::max_updates)): not used, not
    /// buffered.
    pub(crate) over_budget: Vec<usize>,
}

impl Matches {
    /// Moves the matched observations named in `outliers` (index, NIS) to `gated`, and
    /// their linearizations out of `lin` (the batch of `matched`, same order).
    pub(crate) fn exclude(&mut self, lin: &mut Observations, outliers: &[(usize, f64)]) {
        let nis_of = |i: usize| outliers.iter().find(|o| o.0 == i).map(|o| o.1);
        let keep: Vec<bool> = self
            .matched
            .iter()
            .map(|m| nis_of(m.index).is_none())
            .collect();
        for m in self.retain(lin, &keep) {
            if let Some(nis) = nis_of(m.index) {
                self.gated.push((m.index, m.landmark, nis));
            }
        }
    }

    /// Keeps in the batch only the matched observations marked in `keep` (one flag per
    /// matched observation, in order); the others are held out (see
    /// [`held_out`](Self::held_out)) and returned.
    pub(crate) fn hold_out(&mut self, lin: &mut Observations, keep: &[bool]) -> Vec<Matched> {
        let out = self.retain(lin, keep);
        self.held_out.extend(out.iter().map(|m| m.index));
        out
    }

    /// Keeps in the batch only the matched observations marked in `keep`; the others are
    /// left out by the step's budget (see [`over_budget`](Self::over_budget)).
    pub(crate) fn leave_over_budget(&mut self, lin: &mut Observations, keep: &[bool]) {
        let out = self.retain(lin, keep);
        self.over_budget.extend(out.iter().map(|m| m.index));
    }

    /// Keeps the matched observations marked in `keep` (and their rows of `lin`, the batch
    /// of `matched` in the same order); returns the others. Nothing is copied when all
    /// are kept.
    fn retain(&mut self, lin: &mut Observations, keep: &[bool]) -> Vec<Matched> {
        if keep.iter().all(|k| *k) {
            return Vec::new();
        }
        let mut kept_lin = Observations::new();
        let mut kept = Vec::with_capacity(self.matched.len());
        let mut out = Vec::new();
        for (k, (m, &keep)) in self.matched.iter().zip(keep).enumerate() {
            if keep {
                kept_lin.push_from(lin, k);
                kept.push(*m);
            } else {
                out.push(*m);
            }
        }
        self.matched = kept;
        *lin = kept_lin;
        out
    }

    /// The usable observations (indices below `n`) that were not matched, gated or
    /// rejected here: what the initialization gets.
    pub(crate) fn unmatched(&self, usable: &[usize], n: usize) -> Vec<usize> {
        let mut taken = vec![false; n];
        let indices = self.matched.iter().map(|m| m.index);
        let indices = indices.chain(self.gated.iter().map(|g| g.0));
        let indices = indices.chain(self.held_out.iter().copied());
        let indices = indices.chain(self.outside_area.iter().copied());
        let indices = indices.chain(self.over_budget.iter().copied());
        for i in indices.chain(self.rejected.iter().map(|r| r.index)) {
            if let Some(t) = taken.get_mut(i) {
                *t = true;
            }
        }
        usable.iter().copied().filter(|&i| !taken[i]).collect()
    }
}

/// The indices of the usable observations, and the rejections of the others (a
/// measurement or setting the model refuses).
pub(crate) fn validate<O, const Z: usize, const L: usize>(
    sensor: &O,
    observations: &[Measurement<O::Setting, Z>],
) -> (Vec<usize>, Vec<Rejection>)
where
    O: InverseModel<Z, L>,
{
    let mut usable = Vec::with_capacity(observations.len());
    let mut rejected = Vec::new();
    for (i, m) in observations.iter().enumerate() {
        match sensor
            .validate_measurement(&m.z)
            .and_then(|_| sensor.validate_setting(&m.setting))
        {
            Ok(()) => usable.push(i),
            Err(e) => rejected.push(Rejection {
                index: i,
                error: e.into(),
            }),
        }
    }
    (usable, rejected)
}

/// Matches the usable observations (`usable`, indices into `observations`) to the map,
/// gating each at `gate` (the χ² threshold for Z degrees of freedom). `lin` is cleared
/// and receives the matched observations' linearizations: at the state's estimate, or —
/// after a recovery that relocalized the robot — at the robot state `at`, with the
/// iterated EKF's innovations about the estimate (see
/// [`push_observation_about`]), so that the gate and the update see the observations
/// through a linearization near the robot rather than metres away.
pub(crate) fn run<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    usable: &[usize],
    lin: &mut Observations,
    at: Option<&SVector<f64, R>>,
) -> Matches
where
    O: InverseModel<Z, L>,
{
    let Context {
        sensor,
        config,
        gate,
    } = ctx;
    lin.clear();
    let mut out = Matches::default();
    let gauge = state.gauge.as_ref();
    let linearize = |m: &Measurement<O::Setting, Z>, id, batch: &mut Observations| match at {
        None => push_observation::<O, R, Z, L>(
            sensor,
            gauge,
            &state.ekf,
            &m.setting,
            &m.z,
            id,
            Viewpoint::Robot,
            batch,
        ),
        Some(at) => push_observation_about::<O, R, Z, L>(
            sensor, gauge, &state.ekf, at, &m.setting, &m.z, id, batch,
        ),
    };
    if config.association == Association::Known {
        for &i in usable {
            let m = &observations[i];
            if m.feature.is_none() {
                out.rejected.push(Rejection {
                    index: i,
                    error: MapError::NoFeatureId { index: i },
                });
                continue;
            }
            let Some(id) = state.landmark_of(m.feature) else {
                continue;
            };
            if !state.ekf.contains(id) {
                out.outside_area.push(i);
                continue;
            }
            if let Err(error) = linearize(m, id, lin) {
                out.rejected.push(Rejection { index: i, error });
                continue;
            }
            let j = lin.len() - 1;
            match state.ekf.nis(lin, j) {
                Ok(nis) if nis <= gate => out.matched.push(Matched {
                    index: i,
                    landmark: id,
                    nis,
                }),
                Ok(nis) => {
                    out.gated.push((i, id, nis));
                    lin.truncate(j);
                }
                Err(e) => {
                    out.rejected.push(Rejection {
                        index: i,
                        error: e.into(),
                    });
                    lin.truncate(j);
                }
            }
        }
        return out;
    }
    // Without identities: every (observation, landmark) pair inside the gate is a
    // candidate, kept linearized in `cands`.
    let ids: Vec<LandmarkId> = state.landmarks.keys().copied().collect();
    let mut cands = Observations::new();
    let mut at: HashMap<(usize, usize), (usize, f64)> = HashMap::new();
    let mut candidates = Vec::with_capacity(usable.len());
    for &i in usable {
        let mut cs = Vec::new();
        for (k, &id) in ids.iter().enumerate() {
            if linearize(&observations[i], id, &mut cands).is_err() {
                continue;
            }
            let j = cands.len() - 1;
            match state.ekf.nis(&cands, j) {
                Ok(nis) if nis <= gate => {
                    cs.push(Candidate { landmark: k, nis });
                    at.insert((i, k), (j, nis));
                }
                _ => cands.truncate(j),
            }
        }
        candidates.push(cs);
    }
    let chosen = match config.association {
        Association::Jcbb { max_nodes } => {
            let p = config.gate_probability;
            let limits = crate::association::JcbbConfig {
                max_nodes: max_nodes.get(),
            };
            let mut joint = Observations::new();
            jcbb(&candidates, &limits, |hyp| {
                joint.clear();
                for &(j, k) in hyp {
                    joint.push_from(&cands, at.get(&(usable[j], k))?.0);
                }
                let nis = state.ekf.joint_nis(&joint).ok()?;
                let threshold = vslam_ekf::chi2_quantile(Z * hyp.len(), p).ok()?;
                (nis <= threshold).then_some(nis)
            })
        }
        _ => nearest_neighbour(&candidates),
    };
    for (j, choice) in chosen.into_iter().enumerate() {
        let i = usable[j];
        if let Some(k) = choice
            && let Some(&(c, nis)) = at.get(&(i, k))
        {
            lin.push_from(&cands, c);
            out.matched.push(Matched {
                index: i,
                landmark: ids[k],
                nis,
            });
        } else if let Some(id) = state.landmark_of(observations[i].feature) {
            // Its feature is mapped but no landmark took it: do not buffer it (that
            // would duplicate the landmark); report it as gated out, or as outside the
            // open area.
            if state.ekf.contains(id) {
                out.gated.push((i, id, f64::INFINITY));
            } else {
                out.outside_area.push(i);
            }
        }
    }
    out
}
