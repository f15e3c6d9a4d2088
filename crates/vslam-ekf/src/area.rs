//! A local area of the compressed EKF that every filter operation can step:
//! [`Ekf::open_area`] gives an ordinary [`Ekf`] over the robot and some blocks, on which
//! predict, update (plain, Joseph, iterated, held components), inflation, insertion,
//! cloning and marginalization are the usual methods, and [`Ekf::close_area`] brings the
//! full filter up to date exactly (Guivant & Nebot's global update, one pass over P).
//!
//! The accumulated Φ, ψ, η of the compressed EKF (see [`LocalArea`](crate::LocalArea))
//! live in the local filter itself, as a **tracker** block T of dimension n_a0 appended
//! at opening with P_{A0,T} = I, P_TT = 0 and mean 0. Every operation of the filter acts
//! on a component it does not observe only through that component's cross-covariances,
//! linearly, so T's columns follow the rest of the state exactly as the passive part B
//! would: after any sequence of operations P_{A,T} = Φ (the map that takes P_{A0,B}(0) to
//! P_{A,B}), −P_TT = ψ, and x_T = η, whatever the operations were. The closing then
//! applies the global update of `compressed.rs`:
//!
//! - P_{A,B} = Φ P_{A0,B}(0), P_BB −= P_{B,A0}(0) ψ P_{A0,B}(0), x_B += P_{B,A0}(0) η;
//! - the area's blocks take their means and covariance from the local filter, blocks of
//!   the area the local filter removed are removed, and blocks it added are appended.
//!
//! T's "covariance" −ψ is negative semidefinite, so the precision guard leaves T out, and
//! T must never be observed, set, inflated or removed. The local filter costs O(n_a²) a
//! step (n_a counts T), whatever the full filter's size.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

use crate::compressed::{next_revision, passive_correction, passive_terms};
use crate::error::{EkfError, Result};
use crate::filter::{Ekf, Slot, check_finite_mat};
use crate::kernel::sym_rank_update;
use crate::types::{BlockId, BlockKind};
use crate::validate::check_finite_slice;

/// The range of the tracker block in a local filter's state (empty without one).
pub(crate) fn tracker_range(
    slots: &[Slot],
    tracker: Option<(BlockId, u64)>,
) -> core::ops::Range<usize> {
    tracker
        .and_then(|(id, _)| slots.iter().find(|s| s.id == id))
        .map_or(0..0, |s| s.offset..s.offset + s.dim)
}

/// A block's mean and covariance, read from outside an area
/// ([`Area::passive_block`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockEstimate {
    /// The block's mean.
    pub mean: Vec<f64>,
    /// Its covariance (d × d).
    pub cov: Mat<f64>,
}

/// What [`Ekf::close_area`] needs to bring a full filter up to date from the local
/// filter [`Ekf::open_area`] made: the full filter's revision, the area's starting
/// components, and the tracker's id.
///
/// ```
/// use vslam_ekf::{Block, Ekf, Observations, faer::Mat};
/// let p0 = Mat::<f64>::identity(3, 3);
/// let mut ekf = Ekf::new(&[0.0, 0.0, 0.0], p0.as_ref(), &[2])?;
/// let (j, added) = (Mat::<f64>::identity(2, 3), Mat::<f64>::identity(2, 2));
/// let near = ekf.insert_landmark(&[1.0, 0.0], &[], &[(Block::Robot, j.as_ref())], added.as_ref())?;
/// let far = ekf.insert_landmark(&[9.0, 0.0], &[], &[(Block::Robot, j.as_ref())], added.as_ref())?;
/// let mut full = ekf.clone();
///
/// // A clone, an update and a removal in an area of the robot and `near`; the same on
/// // the full filter.
/// let (mut local, area) = ekf.open_area(&[near])?;
/// let (h_robot, h_near) = (Mat::<f64>::identity(2, 3), -Mat::<f64>::identity(2, 2));
/// let mut obs = Observations::new();
/// obs.push(&[0.1, -0.2], &[(Block::Robot, h_robot.as_ref()), (Block::Id(near), h_near.as_ref())],
///          Mat::<f64>::identity(2, 2).as_ref())?;
/// for f in [&mut local, &mut full] {
///     f.clone_block(Block::Robot, 0..3)?;
///     f.update(&obs)?;
///     f.marginalize(near)?;
/// }
/// ekf.close_area(&local, &area)?;
/// // `far` was never in the area, yet it moved exactly as in the full filter.
/// let (a, b) = (ekf.block_mean(far)?, full.block_mean(far)?);
/// assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
/// assert_eq!(ekf.dim(), full.dim());
/// # Ok::<(), vslam_ekf::EkfError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Area {
    /// The full filter's revision at opening.
    revision: u64,
    /// The token shared with the local filter's tracker.
    token: u64,
    tracker: BlockId,
    /// The full filter's index of each starting component (robot, then the area's blocks
    /// in id order).
    a0: Vec<usize>,
    /// The area's blocks at opening, in id order.
    blocks: Vec<BlockId>,
}

impl Area {
    /// The tracker block of the local filter (never to be observed, set or removed).
    pub fn tracker(&self) -> BlockId {
        self.tracker
    }

    /// The full filter's blocks in the area at opening, in id order.
    pub fn blocks(&self) -> &[BlockId] {
        &self.blocks
    }

    /// The exact current mean and covariance of a block outside the area, without closing
    /// it: x_b(0) + P_{b,A0}(0) η and P_bb(0) − P_{b,A0}(0) ψ P_{A0,b}(0), from the full
    /// filter `full` (unchanged since opening) and the area's `local` filter. O(n_a0²);
    /// for many blocks, [`passive_blocks`](Self::passive_blocks) reads ψ once.
    ///
    /// # Errors
    /// [`EkfError::StaleArea`] as for [`Ekf::close_area`]; [`EkfError::UnknownBlock`] for
    /// a block `full` does not have; [`EkfError::DuplicateBlock`] for a block of the area
    /// (read it from `local`).
    pub fn passive_block(&self, full: &Ekf, local: &Ekf, id: BlockId) -> Result<BlockEstimate> {
        let mut one = self.passive_blocks(full, local, &[id])?;
        Ok(one.remove(0))
    }

    /// [`passive_block`](Self::passive_block) of each of `ids`, in order: O(n_a0²) once
    /// and O(d · n_a0 · Σd) for the blocks.
    ///
    /// # Errors
    /// As [`passive_block`](Self::passive_block), for the first block that fails.
    pub fn passive_blocks(
        &self,
        full: &Ekf,
        local: &Ekf,
        ids: &[BlockId],
    ) -> Result<Vec<BlockEstimate>> {
        let t = self.check(full, local)?;
        let mut rows = Vec::new();
        let mut ranges = Vec::with_capacity(ids.len());
        for &id in ids {
            if self.blocks.binary_search(&id).is_ok() {
                return Err(EkfError::DuplicateBlock(id));
            }
            let b = full.block_range(id)?;
            ranges.push(rows.len()..rows.len() + b.len());
            rows.extend(b);
        }
        let (p, q) = (full.p.sym(), local.covariance());
        let na0 = self.a0.len();
        // M = P[rows, A0](0); P_TT = −ψ, so P_bb = P_bb(0) + (M P_TT Mᵀ)_bb.
        let m = Mat::from_fn(rows.len(), na0, |i, j| p[(rows[i], self.a0[j])]);
        let psi_neg = Mat::from_fn(na0, na0, |i, j| q[(t.start + i, t.start + j)]);
        let mut mp = Mat::<f64>::zeros(rows.len(), na0);
        matmul(
            mp.as_mut(),
            Accum::Replace,
            m.as_ref(),
            psi_neg.as_ref(),
            1.0,
            Par::Seq,
        );
        let eta = &local.x[t];
        let mut out = Vec::with_capacity(ids.len());
        for r in ranges {
            let d = r.len();
            let mean = r
                .clone()
                .map(|i| full.x[rows[i]] + (0..na0).map(|j| m[(i, j)] * eta[j]).sum::<f64>())
                .collect();
            let mut cov = Mat::from_fn(d, d, |i, j| p[(rows[r.start + i], rows[r.start + j])]);
            matmul(
                cov.as_mut(),
                Accum::Add,
                mp.as_ref().subrows(r.start, d),
                m.as_ref().subrows(r.start, d).transpose(),
                1.0,
                Par::Seq,
            );
            let cov = Mat::from_fn(d, d, |i, j| 0.5 * (cov[(i, j)] + cov[(j, i)]));
            out.push(BlockEstimate { mean, cov });
        }
        Ok(out)
    }

    /// The tracker's range in `local`, after checking that `full` and `local` are this
    /// area's filters.
    fn check(&self, full: &Ekf, local: &Ekf) -> Result<core::ops::Range<usize>> {
        let tracker_ok = local.tracker == Some((self.tracker, self.token));
        if self.revision != full.revision || !tracker_ok {
            return Err(EkfError::StaleArea);
        }
        let t = local
            .block_range(self.tracker)
            .map_err(|_| EkfError::StaleArea)?;
        if t.len() != self.a0.len() {
            return Err(EkfError::StaleArea);
        }
        Ok(t)
    }
}

impl Ekf {
    /// Opens a local area over the robot and `blocks` (landmarks or clones of this
    /// filter): returns the local filter — an ordinary [`Ekf`] with the robot, these
    /// blocks under the same ids, and a tracker block ([`Area::tracker`]) — and the
    /// [`Area`] that [`close_area`](Self::close_area) takes. Blocks the local filter
    /// adds get ids no block of this filter has. O(n_a²).
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DuplicateBlock`],
    /// [`EkfError::AllocationFailed`]; the filter is unchanged.
    pub fn open_area(&self, blocks: &[BlockId]) -> Result<(Ekf, Area)> {
        let mut local = self.local_area(blocks)?.into_filter();
        let mut ids = blocks.to_vec();
        ids.sort_unstable();
        let na0 = local.dim();
        let a0 = {
            let mut a0: Vec<usize> = (0..self.r).collect();
            for &id in &ids {
                a0.extend(self.block_range(id)?);
            }
            a0
        };
        let token = next_revision();
        let tracker = BlockId(local.next_id());
        let cross = Mat::<f64>::identity(na0, na0);
        let corner = Mat::<f64>::zeros(na0, na0);
        let mean = vec![0.0; na0];
        local.push_raw_block(
            tracker,
            BlockKind::Clone,
            &mean,
            &[],
            cross.as_ref(),
            corner.as_ref(),
        )?;
        local.tracker = Some((tracker, token));
        let area = Area {
            revision: self.revision,
            token,
            tracker,
            a0,
            blocks: ids,
        };
        Ok((local, area))
    }

    /// The global update: brings this filter up to date from `local`, the filter
    /// [`open_area`](Self::open_area) made for `area` and stepped since — the robot and
    /// the area's blocks as `local` has them, the rest of the state corrected exactly
    /// (P_AB = Φ P_AB(0), P_BB −= P_BA(0) ψ P_AB(0), x_B += P_BA(0) η), the area's blocks
    /// that `local` removed removed, the blocks it added appended in its order with their
    /// ids. One pass over P (a symmetric rank-n_a0 update on
    /// [`UpdateOptions::threads`](crate::UpdateOptions::threads)) plus O(n · n_a0 · n_a).
    /// The area is spent: open a new one to go on.
    ///
    /// # Errors
    /// [`EkfError::StaleArea`] (this filter changed since the area opened, or `local` is
    /// not the area's filter or lost its tracker), [`EkfError::NonFinite`],
    /// [`EkfError::PrecisionLoss`] (a variance of B the correction would take below what
    /// f64 resolves), [`EkfError::CapacityOverflow`], [`EkfError::AllocationFailed`]; this
    /// filter is unchanged on error.
    pub fn close_area(&mut self, local: &Ekf, area: &Area) -> Result<()> {
        let t = area.check(self, local)?;
        let (n, na0) = (self.dim(), area.a0.len());
        // The local filter's components other than T, and where each sits in this
        // filter: Some(full index) for the robot and surviving area blocks, None for
        // added ones.
        let mut loc = Vec::new();
        let mut full_of = Vec::new();
        for i in 0..local.r {
            loc.push(i);
            full_of.push(Some(i));
        }
        let mut added_slots = Vec::new();
        for s in &local.slots {
            if s.id == area.tracker {
                continue;
            }
            let here = area.blocks.binary_search(&s.id).is_ok();
            let start = if here {
                Some(self.block_range(s.id)?.start)
            } else {
                added_slots.push(s);
                None
            };
            for c in 0..s.dim {
                loc.push(s.offset + c);
                full_of.push(start.map(|f| f + c));
            }
        }
        let removed: Vec<BlockId> = area
            .blocks
            .iter()
            .copied()
            .filter(|&id| !local.contains(id))
            .collect();
        let mut in_a0 = vec![false; n];
        for &i in &area.a0 {
            in_a0[i] = true;
        }
        let q = local.covariance();
        let nl = loc.len();
        let phi = Mat::from_fn(nl, na0, |a, c| q[(loc[a], t.start + c)]);
        let psi = Mat::from_fn(na0, na0, |a, c| {
            -0.5 * (q[(t.start + a, t.start + c)] + q[(t.start + c, t.start + a)])
        });
        let eta = &local.x[t.clone()];
        check_finite_mat("area Φ", phi.as_ref())?;
        check_finite_mat("area ψ", psi.as_ref())?;
        check_finite_slice("area η", eta)?;

        // M = P[:, A0], X = M Φᵀ, M η: read before anything is written.
        let (m, x_cross, dx) = passive_terms(self, &area.a0, phi.as_ref(), eta)?;
        let (u, signs) = passive_correction(self, m.as_ref(), psi.as_ref(), &in_a0)?;
        let d_added: usize = added_slots.iter().map(|s| s.dim).sum();
        self.p.reserve(n + d_added, false)?;

        // Validation is over: mutate.
        let (data, ld, np) = self.p.raw_mut();
        let (threads, ws) = (self.options.threads, &mut self.ws.kernel);
        sym_rank_update(data, ld, np, u.as_ref(), &signs, threads, ws);
        // The local position of each full index in the area (usize::MAX: B or removed).
        let mut local_of = vec![usize::MAX; n];
        for (a, f) in full_of.iter().enumerate() {
            if let Some(f) = *f {
                local_of[f] = a;
            }
        }
        // Entry (full row i, local component a) of the new covariance.
        let value = |i: usize, a: usize| -> f64 {
            match local_of[i] {
                usize::MAX if in_a0[i] => 0.0, // a removed block: dropped below
                usize::MAX => x_cross[(i, a)],
                b => q[(loc[b], loc[a])],
            }
        };
        {
            let mut pv = self.p.view_mut();
            for (a, f) in full_of.iter().enumerate() {
                let Some(j) = *f else { continue };
                for i in 0..n {
                    if i >= j {
                        pv[(i, j)] = value(i, a);
                    } else if local_of[i] == usize::MAX {
                        pv[(j, i)] = value(i, a);
                    }
                }
            }
        }
        for (i, d) in dx.iter().enumerate() {
            if !in_a0[i] {
                self.x[i] += d;
            }
        }
        for (a, f) in full_of.iter().enumerate() {
            if let Some(f) = *f {
                self.x[f] = local.x[loc[a]];
            }
        }
        // The blocks the local filter added, appended in its order.
        let first_added = full_of.iter().position(Option::is_none).unwrap_or(nl);
        let mut pushed = 0;
        for s in added_slots {
            let nn = self.dim();
            let a_of = |c: usize| first_added + pushed + c;
            let cross = Mat::from_fn(nn, s.dim, |i, c| {
                if i >= n {
                    q[(loc[first_added + (i - n)], loc[a_of(c)])]
                } else {
                    value(i, a_of(c))
                }
            });
            let corner = q.submatrix(s.offset, s.offset, s.dim, s.dim);
            let mean = &local.x[s.offset..s.offset + s.dim];
            self.push_raw_block(
                s.id,
                s.kind,
                mean,
                &s.angles,
                cross.as_ref(),
                corner.as_ref(),
            )?;
            pushed += s.dim;
        }
        for id in removed {
            self.marginalize(id)?;
        }
        self.set_next_id(local.next_id().max(self.next_id()));
        self.wrap_angles();
        self.touch();
        Ok(())
    }
}
