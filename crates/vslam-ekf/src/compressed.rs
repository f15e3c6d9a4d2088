//! The compressed EKF (Guivant & Nebot, IEEE T-RA 17(3), 2001): while every step touches
//! only a local area A of the state (the robot and the landmarks near it), a step costs
//! O(n_a²) in the area's size instead of O(n²), and the rest of the state B is brought up
//! to date exactly, in one pass over P, when the area is applied.
//!
//! With the state split x = (A, B) at the area's start (time 0), every local operation
//! acts on A only, so the exact posterior after any number of them is
//!
//! - P_AB = Φ P_AB(0), with Φ ← F Φ at a prediction (F on the robot rows), Φ ← (I − K H) Φ
//!   at an update, and new rows J Φ for a landmark inserted from area blocks;
//! - P_BB = P_BB(0) − P_BA(0) ψ P_AB(0), with ψ ← ψ + (HΦ)ᵀ S⁻¹ (HΦ) at an update;
//! - x_B = x_B(0) + P_BA(0) η, with η ← η + (HΦ)ᵀ S⁻¹ y at an update
//!
//! (Φ, ψ, η before the update on the right). P_AA and x_A are those of an ordinary filter
//! over A, which the area keeps ([`LocalArea::filter`]). [`Ekf::apply_local`] writes
//! x_A, P_AA and the three formulas into the full filter (the global update) and restarts
//! the area from there: ψ = V Λ Vᵀ turns P_BB's correction into one symmetric rank-n_a
//! update of the whole P by the update's own kernel (its A rows zero), so the global update
//! is one pass over P plus O(n · n_a²).
//!
//! The full filter must not change while an area is open: the area remembers the
//! filter's revision, and applying it to a filter changed since (or to another filter) is
//! [`EkfError::StaleArea`].

use core::sync::atomic::{AtomicU64, Ordering};

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

use crate::error::{EkfError, Result};
use crate::filter::{Ekf, Slot, check_finite_mat};
use crate::kernel::sym_rank_update;
use crate::observations::Observations;
use crate::precision::{check_bound, gamma};
use crate::small::{cholesky_into, pivoted_cholesky};
use crate::types::{Block, BlockId, BlockKind, UpdateReport};
use crate::validate::check_finite_slice;

/// Source of filter revisions: every change of a filter takes a fresh number, unique
/// across filters and their clones.
static NEXT_REVISION: AtomicU64 = AtomicU64::new(1);

/// A fresh revision number.
pub(crate) fn next_revision() -> u64 {
    NEXT_REVISION.fetch_add(1, Ordering::Relaxed)
}

/// A local area of a filter in compressed mode: the robot and a set of its blocks, with
/// the accumulated Φ, ψ, η that bring the rest of the state up to date.
///
/// Made by [`Ekf::local_area`], stepped by [`predict`](Self::predict),
/// [`update`](Self::update) and [`insert_landmark`](Self::insert_landmark) (each O(n_a²)
/// or less, whatever the full state's size), applied by [`Ekf::apply_local`]. Dropping an
/// area without applying it discards what was done in it.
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
/// // The same update, in an area holding the robot and `near`, and on the full filter.
/// let mut area = ekf.local_area(&[near])?;
/// let (h_robot, h_near) = (Mat::<f64>::identity(2, 3), -Mat::<f64>::identity(2, 2));
/// let mut obs = Observations::new();
/// obs.push(&[0.1, -0.2], &[(Block::Robot, h_robot.as_ref()), (Block::Id(near), h_near.as_ref())],
///          Mat::<f64>::identity(2, 2).as_ref())?;
/// area.update(&obs)?;
/// full.update(&obs)?;
/// ekf.apply_local(&mut area)?;
/// // `far` was never in the area, yet it moved exactly as in the full filter.
/// let (a, b) = (ekf.block_mean(far)?, full.block_mean(far)?);
/// assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
/// # Ok::<(), vslam_ekf::EkfError>(())
/// ```
#[derive(Debug, Clone)]
pub struct LocalArea {
    /// The area's own filter: the robot, the area's blocks (the full filter's ids, in id
    /// order), then the landmarks inserted in the area.
    inner: Ekf,
    /// The full filter's revision when the area (re)started.
    revision: u64,
    /// The full filter's state index of each of the area's starting components.
    a0: Vec<usize>,
    /// n_a(t) × n_a0.
    phi: Mat<f64>,
    /// n_a0 × n_a0, symmetric.
    psi: Mat<f64>,
    /// n_a0.
    eta: Vec<f64>,
}

impl LocalArea {
    /// The area's own filter (robot, the area's blocks and those inserted in it): its
    /// means, covariance, NIS and gates are exactly the full filter's for those blocks.
    pub fn filter(&self) -> &Ekf {
        &self.inner
    }

    /// The area's own filter, given up (the area is spent).
    pub(crate) fn into_filter(self) -> Ekf {
        self.inner
    }

    /// The area's dimension now (robot, its blocks, those inserted in it).
    pub fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// As [`Ekf::predict`], on the area (the robot block is always in it). O(n_a · r).
    ///
    /// # Errors
    /// Those of [`Ekf::predict`]; the area is unchanged on error.
    pub fn predict(
        &mut self,
        new_robot_mean: &[f64],
        jacobian: MatRef<'_, f64>,
        noise: MatRef<'_, f64>,
    ) -> Result<()> {
        self.inner.predict(new_robot_mean, jacobian, noise)?;
        let r = self.inner.robot_dim();
        let rows = self.phi.as_ref().subrows(0, r).to_owned();
        let mut dst = self.phi.as_mut().subrows_mut(0, r);
        matmul(
            dst.as_mut(),
            Accum::Replace,
            jacobian,
            rows.as_ref(),
            1.0,
            Par::Seq,
        );
        Ok(())
    }

    /// As [`Ekf::update`], on the area: every observation's blocks must be in it.
    /// O(n_a² · k).
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`] for a block outside the area, and those of
    /// [`Ekf::update`]; the area is unchanged on error.
    pub fn update(&mut self, obs: &Observations) -> Result<UpdateReport> {
        if obs.is_empty() {
            return Ok(UpdateReport::default());
        }
        let (na, na0, k) = (self.inner.dim(), self.a0.len(), obs.dim());
        // HΦ (k × n_a0) and C = P_AA Hᵀ (n_a × k), from each observation's blocks.
        let mut hphi = Mat::<f64>::zeros(k, na0);
        let mut c = Mat::<f64>::zeros(na, k);
        for i in 0..obs.len() {
            for (block, _) in obs.jacobians(i) {
                let range = self.inner.block_range(block)?;
                self.inner.p.sync_columns(range.start, range.len());
            }
        }
        let p = self.inner.p.lower();
        for i in 0..obs.len() {
            let rows = obs.rows(i);
            for (block, h) in obs.jacobians(i) {
                let range = self.inner.block_range(block)?;
                matmul(
                    hphi.as_mut().subrows_mut(rows.start, rows.len()),
                    Accum::Add,
                    h,
                    self.phi.as_ref().subrows(range.start, range.len()),
                    1.0,
                    Par::Seq,
                );
                matmul(
                    c.as_mut().subcols_mut(rows.start, rows.len()),
                    Accum::Add,
                    p.subcols(range.start, range.len()),
                    h.transpose(),
                    1.0,
                    Par::Seq,
                );
            }
        }
        // S = H C + R (the update's own S, recomputed here at O(n_a k)), L Lᵀ = S.
        let mut s = Mat::<f64>::zeros(k, k);
        for i in 0..obs.len() {
            let rows = obs.rows(i);
            for (block, h) in obs.jacobians(i) {
                let range = self.inner.block_range(block)?;
                matmul(
                    s.as_mut().subrows_mut(rows.start, rows.len()),
                    Accum::Add,
                    h,
                    c.as_ref().subrows(range.start, range.len()),
                    1.0,
                    Par::Seq,
                );
            }
            let r = obs.noise(i);
            for b in 0..rows.len() {
                for a in 0..rows.len() {
                    s[(rows.start + a, rows.start + b)] += r[(a, b)];
                }
            }
        }
        let s = Mat::from_fn(k, k, |i, j| 0.5 * (s[(i, j)] + s[(j, i)]));
        let mut l = Vec::new();
        cholesky_into(s.as_ref(), &mut l).map_err(|pivot| EkfError::NotPositiveDefinite {
            what: "innovation covariance S (local area)".into(),
            pivot,
        })?;
        let l = MatRef::from_column_major_slice(&l, k, k);
        // G = L⁻¹ HΦ, v = L⁻¹ y: ψ += Gᵀ G, η += Gᵀ v; K HΦ = C L⁻ᵀ G.
        let mut g = hphi.clone();
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, g.as_mut(), Par::Seq);
        let mut v = Mat::from_fn(k, 1, |i, _| obs.stacked_innovation()[i]);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, v.as_mut(), Par::Seq);
        let mut w = c.transpose().to_owned(); // Wᵀ = L⁻¹ Cᵀ, W = C L⁻ᵀ
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, w.as_mut(), Par::Seq);
        let mut phi = self.phi.clone();
        matmul(
            phi.as_mut(),
            Accum::Add,
            w.transpose(),
            g.as_ref(),
            -1.0,
            Par::Seq,
        );
        let mut psi = self.psi.clone();
        matmul(
            psi.as_mut(),
            Accum::Add,
            g.transpose(),
            g.as_ref(),
            1.0,
            Par::Seq,
        );
        let mut eta = Mat::from_fn(na0, 1, |i, _| self.eta[i]);
        matmul(
            eta.as_mut(),
            Accum::Add,
            g.transpose(),
            v.as_ref(),
            1.0,
            Par::Seq,
        );
        check_finite_mat("local area Φ", phi.as_ref())?;
        check_finite_mat("local area ψ", psi.as_ref())?;
        check_finite_mat("local area η", eta.as_ref())?;
        let report = self.inner.update(obs)?;
        self.phi = phi;
        self.psi = Mat::from_fn(na0, na0, |i, j| 0.5 * (psi[(i, j)] + psi[(j, i)]));
        for (i, e) in self.eta.iter_mut().enumerate() {
            *e = eta[(i, 0)];
        }
        Ok(report)
    }

    /// As [`Ekf::insert_landmark`], on the area: the sources must be area blocks; the new
    /// landmark joins the area (and the full filter when the area is applied). O(n_a · d).
    ///
    /// # Errors
    /// Those of [`Ekf::insert_landmark`]; the area is unchanged on error.
    pub fn insert_landmark(
        &mut self,
        mean: &[f64],
        angles: &[usize],
        sources: &[(Block, MatRef<'_, f64>)],
        added_cov: MatRef<'_, f64>,
    ) -> Result<BlockId> {
        let d = mean.len();
        let na0 = self.a0.len();
        let mut rows = Mat::<f64>::zeros(d, na0);
        for (block, jac) in sources {
            let range = self.inner.block_range(*block)?;
            if jac.nrows() == d && jac.ncols() == range.len() {
                matmul(
                    rows.as_mut(),
                    Accum::Add,
                    *jac,
                    self.phi.as_ref().subrows(range.start, range.len()),
                    1.0,
                    Par::Seq,
                );
            }
        }
        let id = self
            .inner
            .insert_landmark(mean, angles, sources, added_cov)?;
        let old = self.phi.nrows();
        let phi = &self.phi;
        self.phi = Mat::from_fn(old + d, na0, |i, j| {
            if i < old {
                phi[(i, j)]
            } else {
                rows[(i - old, j)]
            }
        });
        Ok(id)
    }
}

impl Ekf {
    /// Opens a local area over the robot and `blocks` (landmarks or clones of this
    /// filter): steps in it cost O(n_a²) whatever this filter's size, and
    /// [`apply_local`](Self::apply_local) brings this filter up to date exactly. O(n_a²).
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DuplicateBlock`]; the filter is unchanged.
    pub fn local_area(&self, blocks: &[BlockId]) -> Result<LocalArea> {
        let mut ids = blocks.to_vec();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(EkfError::DuplicateBlock(w[0]));
        }
        let slots: Vec<&Slot> = ids
            .iter()
            .map(|&id| self.slot_index(id).map(|i| &self.slots[i]))
            .collect::<Result<_>>()?;
        let r = self.r;
        let mut a0: Vec<usize> = (0..r).collect();
        for s in &slots {
            a0.extend(s.offset..s.offset + s.dim);
        }
        let na0 = a0.len();
        let p = self.p.sym();
        let prr = p.submatrix(0, 0, r, r);
        let mut inner = Ekf::with_capacity(&self.x[..r], prr.as_ref(), &self.robot_angles, na0)?;
        inner.copy_settings_from(self);
        for s in &slots {
            let n = inner.dim();
            let cross = Mat::from_fn(n, s.dim, |i, j| p[(a0[i], s.offset + j)]);
            let corner = p.submatrix(s.offset, s.offset, s.dim, s.dim);
            inner.push_raw_block(
                s.id,
                s.kind,
                &self.x[s.offset..s.offset + s.dim],
                &s.angles,
                cross.as_ref(),
                corner.as_ref(),
            )?;
        }
        inner.set_next_id(self.next_id());
        Ok(LocalArea {
            inner,
            revision: self.revision,
            a0,
            phi: Mat::identity(na0, na0),
            psi: Mat::zeros(na0, na0),
            eta: vec![0.0; na0],
        })
    }

    /// The global update: writes the area's state into this filter — x_A and P_AA as the
    /// area has them, P_AB = Φ P_AB(0), P_BB −= P_BA(0) ψ P_AB(0), x_B += P_BA(0) η, and
    /// the landmarks inserted in the area appended with their covariances — and restarts
    /// the area from the result (Φ = I, ψ = 0, η = 0), so that it can go on. One pass
    /// over P (a symmetric rank-n_a update on [`UpdateOptions::threads`]) plus O(n · n_a²).
    ///
    /// # Errors
    /// [`EkfError::StaleArea`] (this filter changed since the area (re)started, or the
    /// area is another filter's), [`EkfError::NonFinite`], [`EkfError::PrecisionLoss`]
    /// (a variance of B that the correction would take below what f64 resolves),
    /// [`EkfError::CapacityOverflow`], [`EkfError::AllocationFailed`]; the filter and
    /// the area are unchanged on error.
    ///
    /// [`UpdateOptions::threads`]: crate::UpdateOptions::threads
    pub fn apply_local(&mut self, area: &mut LocalArea) -> Result<()> {
        if area.revision != self.revision {
            return Err(EkfError::StaleArea);
        }
        let n = self.dim();
        let a0 = &area.a0;
        let na0 = a0.len();
        let na = area.inner.dim();
        let mut in_area = vec![false; n];
        for &i in a0 {
            in_area[i] = true;
        }

        // M = P[:, A0], X = M Φᵀ, M η: read before anything is written.
        let (m, x_cross, dx) = passive_terms(self, a0, area.phi.as_ref(), &area.eta)?;
        let (u, signs) = passive_correction(self, m.as_ref(), area.psi.as_ref(), &in_area)?;
        let added: usize = na - na0;
        self.p.reserve(n + added, false)?;
        // Validation is over: mutate.
        let (data, ld, np) = self.p.raw_mut();
        let (threads, ws) = (self.options.threads, &mut self.ws.kernel);
        sym_rank_update(data, ld, np, u.as_ref(), &signs, threads, ws);
        let q = area.inner.covariance();
        // The area's index of each full index (usize::MAX: outside the area).
        let mut area_index = vec![usize::MAX; n];
        for (ia, &i) in a0.iter().enumerate() {
            area_index[i] = ia;
        }
        let value = |i: usize, ja: usize| match area_index[i] {
            usize::MAX => x_cross[(i, ja)],
            ia => q[(ia, ja)],
        };
        {
            let mut pv = self.p.view_mut();
            // The area's rows and columns, in the lower triangle only (entry (i, j) with
            // i ≥ j; nothing above the diagonal is written).
            for (ja, &j) in a0.iter().enumerate() {
                for i in 0..n {
                    if i >= j {
                        pv[(i, j)] = value(i, ja);
                    } else {
                        pv[(j, i)] = value(i, ja);
                    }
                }
            }
        }
        for (i, d) in dx.iter().enumerate() {
            if !in_area[i] {
                self.x[i] += d;
            }
        }
        for (ia, &i) in a0.iter().enumerate() {
            self.x[i] = area.inner.x[ia];
        }
        // The landmarks inserted in the area, appended in their order.
        for s in area.inner.slots.iter().filter(|s| s.offset >= na0) {
            let nn = self.dim();
            let cross = Mat::from_fn(nn, s.dim, |i, j| {
                let col = s.offset + j;
                if i >= n {
                    q[(na0 + (i - n), col)]
                } else {
                    value(i, col)
                }
            });
            let corner = q.submatrix(s.offset, s.offset, s.dim, s.dim);
            let mean = &area.inner.x[s.offset..s.offset + s.dim];
            self.push_raw_block(
                s.id,
                s.kind,
                mean,
                &s.angles,
                cross.as_ref(),
                corner.as_ref(),
            )?;
        }
        self.set_next_id(area.inner.next_id());
        self.wrap_angles();
        self.touch();
        // Restart the area from the updated filter.
        let mut a0 = area.a0.clone();
        a0.extend(n..n + added);
        area.a0 = a0;
        area.phi = Mat::identity(na, na);
        area.psi = Mat::zeros(na, na);
        area.eta = vec![0.0; na];
        area.revision = self.revision;
        Ok(())
    }
}

/// The global update's reads of the full filter, before anything is written:
/// M = P[:, A0] (n × n_a0), X = M Φᵀ (rows B: P_{B,A}(t) for every row of Φ) and the
/// correction M η of the means.
pub(crate) fn passive_terms(
    ekf: &Ekf,
    a0: &[usize],
    phi: MatRef<'_, f64>,
    eta: &[f64],
) -> Result<(Mat<f64>, Mat<f64>, Vec<f64>)> {
    let (p, n) = (ekf.p.sym(), ekf.dim());
    let m = Mat::from_fn(n, a0.len(), |i, j| p[(i, a0[j])]);
    let mut x_cross = Mat::<f64>::zeros(n, phi.nrows());
    matmul(
        x_cross.as_mut(),
        Accum::Replace,
        m.as_ref(),
        phi.transpose(),
        1.0,
        Par::Seq,
    );
    check_finite_mat("global update P_BA", x_cross.as_ref())?;
    let mut dx = vec![0.0; n];
    for (j, &e) in eta.iter().enumerate() {
        for (i, d) in dx.iter_mut().enumerate() {
            *d += m[(i, j)] * e;
        }
    }
    check_finite_slice("global update correction", &dx)?;
    Ok((m, x_cross, dx))
}

/// The global update's correction of P_BB, P ← P − U Uᵀ, from M = P[:, A0] and ψ:
/// ψ = F Fᵀ by pivoted Cholesky (rank-revealing, so U has ψ's numerical rank r of
/// columns, and it cannot fail to converge as the eigendecomposition did; rounding below
/// n_a0·ε of each diagonal dropped), U = M F with its A rows (`in_area`) zero, so that
/// only P_BB changes. Returns U and its signs (all +1) after checking the variances of B
/// it leaves: the rank-r kernel's rounding, γ_{r+2} (Pᵢᵢ + ‖Uᵢ‖²) with a factor 4, at most
/// the filter's variance accuracy of the result (the rounding accumulated in Φ, ψ, η is
/// the area's own, O(n_a) operations per step, and not in this bound). O(n_a0² r + n n_a0 r).
pub(crate) fn passive_correction(
    ekf: &Ekf,
    m: MatRef<'_, f64>,
    psi: MatRef<'_, f64>,
    in_area: &[bool],
) -> Result<(Mat<f64>, Vec<f64>)> {
    let (n, na0) = (m.nrows(), m.ncols());
    let f = pivoted_cholesky(psi, na0 as f64 * f64::EPSILON);
    let r = f.ncols();
    let mut u = Mat::<f64>::zeros(n, r);
    matmul(u.as_mut(), Accum::Replace, m, f.as_ref(), 1.0, Par::Seq);
    for (i, inside) in in_area.iter().enumerate() {
        if *inside {
            for c in 0..r {
                u[(i, c)] = 0.0;
            }
        }
    }
    check_finite_mat("global update factor", u.as_ref())?;
    // ‖Uᵢ‖², column by column (U is column-major).
    let mut drop = vec![0.0; n];
    for c in 0..r {
        for (d, x) in drop.iter_mut().zip(u.col(c).iter()) {
            *d += x * x;
        }
    }
    let p = ekf.p.sym();
    let (tol, gm) = (ekf.variance_accuracy, 4.0 * gamma(r + 2));
    for i in (0..n).filter(|&i| !in_area[i]) {
        let before = p[(i, i)];
        check_bound(
            "global update",
            i,
            before - drop[i],
            gm * (before + drop[i]),
            tol,
        )?;
    }
    Ok((u, vec![1.0; r]))
}

/// The layout operations a local area needs from its filters.
impl Ekf {
    /// The id the next added block gets.
    pub(crate) fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Sets the id the next added block gets (a local area continues its filter's ids).
    pub(crate) fn set_next_id(&mut self, next: u64) {
        self.next_id = next;
    }

    /// The options and the precision tolerance of `other`.
    pub(crate) fn copy_settings_from(&mut self, other: &Ekf) {
        self.options = other.options;
        self.variance_accuracy = other.variance_accuracy;
    }

    /// Appends a block with a given id, mean, covariance (`corner`) and cross-covariances
    /// with every present component (`cross`, dim × d), as a local area moves blocks
    /// between filters; `id` must be above every present id (the slots stay sorted).
    pub(crate) fn push_raw_block(
        &mut self,
        id: BlockId,
        kind: BlockKind,
        mean: &[f64],
        angles: &[usize],
        cross: MatRef<'_, f64>,
        corner: MatRef<'_, f64>,
    ) -> Result<()> {
        debug_assert!(self.slots.last().is_none_or(|s| s.id < id));
        let (n, d) = (self.dim(), mean.len());
        self.p.reserve(n + d, false)?;
        self.p.push_block(cross, corner);
        self.x.extend_from_slice(mean);
        self.angle_idx.extend(angles.iter().map(|a| n + a));
        self.slots.push(Slot {
            id,
            kind,
            offset: n,
            dim: d,
            angles: angles.to_vec(),
        });
        self.next_id = self.next_id.max(id.0 + 1);
        self.wrap_angles();
        self.touch();
        Ok(())
    }
}
