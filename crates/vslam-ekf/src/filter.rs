//! The filter: state mean, dense symmetric covariance and block layout, and the
//! operations that change the layout or the robot block: predict, inflate, insert a
//! landmark, clone a block, marginalize a block. The updates are in `update.rs`.

use core::ops::Range;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use crate::error::{EkfError, Result};
use crate::kernel::KernelWorkspace;
use crate::storage::SymStorage;
use crate::types::{Block, BlockId, BlockKind, UpdateOptions};
use crate::validate::{
    check_angles, check_covariance, check_finite_slice, check_len, check_matrix, check_psd,
    wrap_angle,
};

/// One added block's place in the state.
#[derive(Debug, Clone)]
pub(crate) struct Slot {
    pub(crate) id: BlockId,
    pub(crate) kind: BlockKind,
    pub(crate) offset: usize,
    pub(crate) dim: usize,
    pub(crate) angles: Vec<usize>,
}

/// Reusable buffers, so that the update allocates nothing once it has seen its largest
/// problem (n×k and n×2k panels, the k×k innovation covariance and its factor, vectors).
#[derive(Debug, Clone, Default)]
pub(crate) struct Workspace {
    pub(crate) c: Vec<f64>,
    pub(crate) w: Vec<f64>,
    pub(crate) k: Vec<f64>,
    pub(crate) u: Vec<f64>,
    pub(crate) s: Vec<f64>,
    pub(crate) l: Vec<f64>,
    pub(crate) ks: Vec<f64>,
    pub(crate) a: Vec<f64>,
    pub(crate) v: Vec<f64>,
    pub(crate) dx: Vec<f64>,
    pub(crate) signs: Vec<f64>,
    /// The prediction's G P_RR and P_RR' (r×r, leading dimension rounded up to 8).
    pub(crate) gp: Vec<f64>,
    pub(crate) prr: Vec<f64>,
    /// Per Jacobian entry of the batch being applied: (first state index, length).
    pub(crate) ranges: Vec<(usize, usize)>,
    pub(crate) kernel: KernelWorkspace,
    /// The update's L⁻¹ (k×k) and |L⁻¹| f (k), for the precision guard's bound.
    pub(crate) l_inv: Vec<f64>,
    pub(crate) z: Vec<f64>,
    /// faer's workspace for the blocked Cholesky of S (k ≥ 64).
    pub(crate) chol: Vec<core::mem::MaybeUninit<u8>>,
}

/// An n×k zeroed panel over `buf` with leading dimension `ld` ≥ n.
fn padded_panel(buf: &mut Vec<f64>, n: usize, k: usize, ld: usize) -> MatMut<'_, f64> {
    buf.clear();
    buf.resize(ld * k, 0.0);
    MatMut::from_column_major_slice_with_stride_mut(buf, n, k, ld)
}

/// An n×k zeroed panel over `buf` (which keeps its capacity between calls).
pub(crate) fn panel(buf: &mut Vec<f64>, n: usize, k: usize) -> MatMut<'_, f64> {
    buf.clear();
    buf.resize(n * k, 0.0);
    MatMut::from_column_major_slice_mut(buf, n, k)
}

/// An extended Kalman filter over a robot block and any number of added blocks
/// (landmarks and clones), with one dense symmetric covariance.
///
/// The state is y = (R, B₁, …, B_N) with the robot block first and the added blocks in
/// insertion order. The filter knows no sensor: it takes linearized observations
/// ([`Observations`](crate::Observations)) over any list of blocks from the caller's
/// models. See the crate documentation for examples.
///
/// Costs, for state dimension n: [`predict`](Self::predict) O(n);
/// [`update`](Self::update) O(n · Σ dim) for the gathering plus one O(n²) pass of a
/// rank-k update (k = stacked measurement dimension); [`nis`](Self::nis),
/// [`joint_nis`](Self::joint_nis) and [`marginal_covariance`](Self::marginal_covariance)
/// O(1) in n; [`insert_landmark`](Self::insert_landmark) and
/// [`clone_block`](Self::clone_block) O(n) amortized (geometric capacity growth);
/// [`marginalize`](Self::marginalize) O(n²) at worst (moving the later blocks), without
/// reallocation.
#[derive(Clone)]
pub struct Ekf {
    pub(crate) x: Vec<f64>,
    pub(crate) p: SymStorage,
    pub(crate) r: usize,
    pub(crate) robot_angles: Vec<usize>,
    pub(crate) slots: Vec<Slot>,
    /// Absolute indices of every angle component of the state (robot and added blocks).
    pub(crate) angle_idx: Vec<usize>,
    pub(crate) next_id: u64,
    pub(crate) options: UpdateOptions,
    /// The precision guard's tolerance (`precision.rs`).
    pub(crate) variance_accuracy: f64,
    pub(crate) ws: Workspace,
    /// A number unique to this filter's current contents (see `compressed.rs`): every
    /// change takes a fresh one.
    pub(crate) revision: u64,
    /// The block that carries an open area's Φ, ψ, η in an area's local filter (see
    /// `area.rs`): the precision guard does not apply to it, its "covariance" being
    /// −ψ. With the token that ties it to its [`Area`](crate::Area).
    pub(crate) tracker: Option<(BlockId, u64)>,
}

impl core::fmt::Debug for Ekf {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Ekf")
            .field("robot_dim", &self.r)
            .field("dim", &self.dim())
            .field("num_landmarks", &self.num_landmarks())
            .field("num_clones", &self.num_clones())
            .field("capacity", &self.p.capacity())
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl Ekf {
    /// A filter with only the robot block: mean, covariance (r×r, symmetric, finite,
    /// positive semidefinite) and the indices within the robot block that are angles (their
    /// mean is kept wrapped to (−π, π], and differences of them are wrapped).
    ///
    /// # Errors
    /// [`EkfError::EmptyBlock`] for r = 0, and the validation errors of the inputs (an
    /// indefinite covariance: [`EkfError::CorrelationAboveOne`] or
    /// [`EkfError::NotPositiveSemidefinite`]).
    pub fn new(
        robot_mean: &[f64],
        robot_cov: MatRef<'_, f64>,
        robot_angles: &[usize],
    ) -> Result<Self> {
        Self::with_capacity(robot_mean, robot_cov, robot_angles, 0)
    }

    /// Like [`new`](Self::new), with covariance storage reserved for a state dimension of
    /// `state_capacity` (robot plus added components), so that no reallocation happens
    /// until the state grows past it.
    ///
    /// # Errors
    /// As [`new`](Self::new), and [`EkfError::CapacityOverflow`] when the storage for
    /// `state_capacity` overflows the address space, [`EkfError::AllocationFailed`] when
    /// the system refuses it.
    pub fn with_capacity(
        robot_mean: &[f64],
        robot_cov: MatRef<'_, f64>,
        robot_angles: &[usize],
        state_capacity: usize,
    ) -> Result<Self> {
        let r = robot_mean.len();
        if r == 0 {
            return Err(EkfError::EmptyBlock("robot mean".into()));
        }
        check_finite_slice("robot mean", robot_mean)?;
        check_covariance("robot covariance", robot_cov, r, false)?;
        check_psd("robot covariance", robot_cov)?;
        check_angles("robot angles", robot_angles, r)?;
        let mut p = SymStorage::zeros(r, state_capacity.max(r))?;
        {
            let mut v = p.view_mut();
            for j in 0..r {
                for i in 0..r {
                    v[(i, j)] = symmetric_mean(robot_cov[(i, j)], robot_cov[(j, i)]);
                }
            }
        }
        let angles = sorted(robot_angles);
        let mut ekf = Self {
            x: robot_mean.to_vec(),
            p,
            r,
            robot_angles: angles.clone(),
            slots: Vec::new(),
            angle_idx: angles,
            next_id: 0,
            options: UpdateOptions::default(),
            variance_accuracy: crate::precision::DEFAULT_VARIANCE_ACCURACY,
            ws: Workspace::default(),
            revision: crate::compressed::next_revision(),
            tracker: None,
        };
        ekf.wrap_angles();
        Ok(ekf)
    }

    /// The same filter with these update options.
    #[must_use]
    pub fn with_options(mut self, options: UpdateOptions) -> Self {
        self.options = options;
        self
    }

    /// Sets the update options.
    pub fn set_options(&mut self, options: UpdateOptions) {
        self.options = options;
    }

    /// The update options.
    pub fn options(&self) -> UpdateOptions {
        self.options
    }

    /// The robot block's dimension r.
    pub fn robot_dim(&self) -> usize {
        self.r
    }

    /// The state dimension n = r + Σ added block dimensions.
    pub fn dim(&self) -> usize {
        self.x.len()
    }

    /// The number of added blocks (landmarks and clones).
    pub fn num_blocks(&self) -> usize {
        self.slots.len()
    }

    /// The number of landmark blocks.
    pub fn num_landmarks(&self) -> usize {
        self.slots
            .iter()
            .filter(|s| s.kind == BlockKind::Landmark)
            .count()
    }

    /// The number of clone blocks.
    pub fn num_clones(&self) -> usize {
        self.slots.len() - self.num_landmarks()
    }

    /// The added blocks' ids and kinds in state order (which is also increasing id order).
    pub fn blocks(&self) -> impl ExactSizeIterator<Item = (BlockId, BlockKind)> + '_ {
        self.slots.iter().map(|s| (s.id, s.kind))
    }

    /// The landmark blocks' ids in state order.
    pub fn landmark_ids(&self) -> impl Iterator<Item = BlockId> + '_ {
        self.blocks()
            .filter(|b| b.1 == BlockKind::Landmark)
            .map(|b| b.0)
    }

    /// Whether the block is in the state.
    pub fn contains(&self, id: BlockId) -> bool {
        self.slot_index(id).is_ok()
    }

    /// An added block's kind.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn kind(&self, id: BlockId) -> Result<BlockKind> {
        Ok(self.slots[self.slot_index(id)?].kind)
    }

    /// The state dimension the covariance storage has room for without reallocating.
    pub fn capacity(&self) -> usize {
        self.p.capacity()
    }

    /// Bytes allocated for the covariance storage (capacity² × 8; the resident part is
    /// about the active n² × 8, since untouched pages are not mapped).
    pub fn allocated_bytes(&self) -> usize {
        self.p.allocated_bytes()
    }

    /// Reserves covariance storage for `additional` more state components (exactly).
    ///
    /// # Errors
    /// [`EkfError::CapacityOverflow`] when the storage would overflow the address space,
    /// [`EkfError::AllocationFailed`] when the system refuses it; the filter is unchanged
    /// on error.
    pub fn reserve(&mut self, additional: usize) -> Result<()> {
        let needed = self
            .dim()
            .checked_add(additional)
            .ok_or(EkfError::CapacityOverflow {
                requested: usize::MAX,
            })?;
        self.p.reserve(needed, true)
    }

    /// Releases spare covariance capacity.
    ///
    /// # Errors
    /// [`EkfError::AllocationFailed`] if the system refuses the (smaller) new buffer; the
    /// filter is unchanged on error.
    pub fn shrink_to_fit(&mut self) -> Result<()> {
        self.p.shrink_to_fit()
    }

    /// The whole state mean (n).
    pub fn mean(&self) -> &[f64] {
        &self.x
    }

    /// The robot block of the mean (r).
    pub fn robot_mean(&self) -> &[f64] {
        &self.x[..self.r]
    }

    /// One block's mean.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn block_mean(&self, block: impl Into<Block>) -> Result<&[f64]> {
        Ok(&self.x[self.block_range(block)?])
    }

    /// One block's dimension.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn block_dim(&self, block: impl Into<Block>) -> Result<usize> {
        Ok(self.block_range(block)?.len())
    }

    /// The indices of a block in the state vector.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn block_range(&self, block: impl Into<Block>) -> Result<Range<usize>> {
        match block.into() {
            Block::Robot => Ok(0..self.r),
            Block::Id(id) => {
                let s = &self.slots[self.slot_index(id)?];
                Ok(s.offset..s.offset + s.dim)
            }
        }
    }

    /// The indices within a block that are angles.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn block_angles(&self, block: impl Into<Block>) -> Result<&[usize]> {
        match block.into() {
            Block::Robot => Ok(&self.robot_angles),
            Block::Id(id) => Ok(&self.slots[self.slot_index(id)?].angles),
        }
    }

    /// Whether state component `index` is an angle.
    pub fn is_angle(&self, index: usize) -> bool {
        self.angle_idx.contains(&index)
    }

    /// Replaces the robot mean (for example after an external reset); angles are wrapped.
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`].
    pub fn set_robot_mean(&mut self, mean: &[f64]) -> Result<()> {
        self.set_block_mean(Block::Robot, mean)
    }

    /// Replaces one block's mean (for example to re-wrap or re-anchor it); angles are wrapped.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`].
    pub fn set_block_mean(&mut self, block: impl Into<Block>, mean: &[f64]) -> Result<()> {
        let range = self.block_range(block)?;
        check_len("block mean", range.len(), mean.len())?;
        check_finite_slice("block mean", mean)?;
        self.x[range].copy_from_slice(mean);
        self.wrap_angles();
        self.touch();
        Ok(())
    }

    pub(crate) fn slot_index(&self, id: BlockId) -> Result<usize> {
        self.slots
            .binary_search_by_key(&id, |s| s.id)
            .map_err(|_| EkfError::UnknownBlock(id))
    }

    pub(crate) fn wrap_angles(&mut self) {
        for &i in &self.angle_idx {
            self.x[i] = wrap_angle(self.x[i]);
        }
    }

    fn rebuild_angles(&mut self) {
        self.angle_idx.clear();
        self.angle_idx.extend_from_slice(&self.robot_angles);
        for s in &self.slots {
            self.angle_idx.extend(s.angles.iter().map(|a| s.offset + a));
        }
    }

    /// Prediction through a motion model: the robot mean becomes `new_robot_mean` = f(R, u)
    /// and, with G = ∂f/∂R (`jacobian`, r×r) and Q = G_u N G_uᵀ (`noise`, r×r),
    /// P_RR ← G P_RR Gᵀ + Q and P_RB ← G P_RB (and its mirror). Only the robot rows and
    /// columns change: O(n). (Seed eq. 3–5 for the unicycle model.)
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`], [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`], [`EkfError::CorrelationAboveOne`] (Q),
    /// [`EkfError::PrecisionLoss`] (a predicted variance f64 cannot resolve); unchanged then.
    pub fn predict(
        &mut self,
        new_robot_mean: &[f64],
        jacobian: MatRef<'_, f64>,
        noise: MatRef<'_, f64>,
    ) -> Result<()> {
        let r = self.r;
        let n = self.dim();
        check_len("predicted robot mean", r, new_robot_mean.len())?;
        check_finite_slice("predicted robot mean", new_robot_mean)?;
        check_matrix("motion jacobian", jacobian, r, r)?;
        check_covariance("motion noise", noise, r, false)?;
        // The robot's columns whole (P unchanged), then read as stored.
        self.p.sync_columns(0, r);
        let p = self.p.lower();
        // P_RR' = G P_RR Gᵀ + Q, in the workspace (r×r buffers laid out as faer's own
        // matrices, leading dimension rounded up to 8, so the products take the same
        // kernels and give the same bits as owned matrices did).
        let ld = r.next_multiple_of(8);
        let Workspace { gp, prr, .. } = &mut self.ws;
        let mut gpm = padded_panel(gp, r, r, ld);
        matmul(
            gpm.as_mut(),
            Accum::Replace,
            jacobian,
            p.submatrix(0, 0, r, r),
            1.0,
            Par::Seq,
        );
        let gpm = MatRef::from_column_major_slice_with_stride(gp, r, r, ld);
        let mut pm = padded_panel(prr, r, r, ld);
        matmul(
            pm.as_mut(),
            Accum::Replace,
            gpm,
            jacobian.transpose(),
            1.0,
            Par::Seq,
        );
        for j in 0..r {
            for i in 0..r {
                pm[(i, j)] += noise[(i, j)];
            }
        }
        for j in 0..r {
            for i in 0..=j {
                let m = 0.5 * (pm[(i, j)] + pm[(j, i)]);
                pm[(i, j)] = m;
                pm[(j, i)] = m;
            }
        }
        let prr = MatRef::from_column_major_slice_with_stride(&self.ws.prr, r, r, ld);
        // P_BR' = P_BR Gᵀ ((n−r)×r), from the contiguous columns 0..r.
        let mut t = panel(&mut self.ws.c, n - r, r);
        matmul(
            t.as_mut(),
            Accum::Replace,
            p.submatrix(r, 0, n - r, r),
            jacobian.transpose(),
            1.0,
            Par::Seq,
        );
        check_finite_mat("predicted covariance", prr)?;
        check_finite_mat("predicted cross-covariance", t.as_ref())?;
        let t = MatRef::from_column_major_slice(&self.ws.c, n - r, r);
        self.guard_predict(prr, jacobian, noise)?;
        // The robot's columns (P_RR and, below it, P_BR: the lower triangle); the robot's
        // rows to the right are the upper triangle, not kept.
        let mut v = self.p.view_mut();
        v.as_mut().submatrix_mut(0, 0, r, r).copy_from(prr);
        v.as_mut().submatrix_mut(r, 0, n - r, r).copy_from(t);
        self.x[..r].copy_from_slice(new_robot_mean);
        self.wrap_angles();
        self.touch();
        Ok(())
    }

    /// Inflates one block's covariance: P_bb ← P_bb + `added` (the block's dim square,
    /// symmetric, positive semidefinite), the mean and every cross-covariance unchanged —
    /// for example the robot block after a suspected odometry failure. O(dim²).
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], and `added`'s validation errors
    /// ([`EkfError::DimensionMismatch`], [`EkfError::NonFinite`], [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`], [`EkfError::CorrelationAboveOne`],
    /// [`EkfError::NotPositiveSemidefinite`]); the filter is unchanged on error.
    pub fn inflate(&mut self, block: impl Into<Block>, added: MatRef<'_, f64>) -> Result<()> {
        let range = self.block_range(block)?;
        let d = range.len();
        check_covariance("inflation", added, d, false)?;
        check_psd("inflation", added)?;
        // The block read from the lower triangle (nothing above the diagonal is written).
        let p = self.p.lower();
        let sub = |i: usize, j: usize| p[(range.start + i.max(j), range.start + i.min(j))];
        let new = Mat::from_fn(d, d, |i, j| {
            symmetric_mean(sub(i, j) + added[(i, j)], sub(j, i) + added[(j, i)])
        });
        check_finite_mat("inflated covariance", new.as_ref())?;
        self.p
            .view_mut()
            .submatrix_mut(range.start, range.start, d, d)
            .copy_from(&new);
        self.touch();
        Ok(())
    }

    /// Inserts a landmark L = g(sources…, z) with mean `mean` (d) and returns its new id.
    ///
    /// `sources` are blocks already in the state with J_i = ∂g/∂block_i (d × dim_i); then
    /// P_LL = Σ_i Σ_j J_i P_ij J_jᵀ + `added_cov` and P_L,x = Σ_i J_i P_i,x for every x,
    /// where `added_cov` (d×d) is G_z R G_zᵀ plus anything the caller adds (a prior on
    /// what the views leave open). `angles` are the indices within the new block that are
    /// angles. O(n) amortized: the covariance capacity grows geometrically.
    ///
    /// # Errors
    /// [`EkfError::EmptyBlock`], [`EkfError::UnknownBlock`] (a source),
    /// [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`], [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`], [`EkfError::CorrelationAboveOne`] and
    /// [`EkfError::NotPositiveSemidefinite`] (`added_cov`), [`EkfError::InvalidAngleIndex`],
    /// [`EkfError::PrecisionLoss`] (a new variance f64 cannot resolve), [`EkfError::CapacityOverflow`],
    /// [`EkfError::AllocationFailed`] (growing the storage); the filter is unchanged on error.
    pub fn insert_landmark(
        &mut self,
        mean: &[f64],
        angles: &[usize],
        sources: &[(Block, MatRef<'_, f64>)],
        added_cov: MatRef<'_, f64>,
    ) -> Result<BlockId> {
        let d = mean.len();
        if d == 0 {
            return Err(EkfError::EmptyBlock("landmark mean".into()));
        }
        check_finite_slice("landmark mean", mean)?;
        check_angles("landmark angles", angles, d)?;
        check_covariance("added landmark covariance", added_cov, d, false)?;
        check_psd("added landmark covariance", added_cov)?;
        let mut src_ranges = Vec::with_capacity(sources.len());
        for (i, (block, jac)) in sources.iter().enumerate() {
            let range = self.block_range(*block)?;
            check_matrix("source jacobian", *jac, d, range.len())
                .map_err(|e| e.in_context(|| format!("source {i}")))?;
            src_ranges.push(range);
        }
        let n = self.dim();
        // B = P_x,L = Σ_i P[:, block_i] J_iᵀ (n×d), read from the lower triangle alone.
        let mut b = panel(&mut self.ws.c, n, d);
        for ((_, jac), range) in sources.iter().zip(&src_ranges) {
            self.p.mul_columns(
                range.start,
                range.len(),
                jac.transpose(),
                b.as_mut(),
                Accum::Add,
            );
        }
        let b = MatRef::from_column_major_slice(&self.ws.c, n, d);
        // P_LL = Σ_i J_i B[block_i, :] + added.
        let mut pll = added_cov.to_owned();
        for ((_, jac), range) in sources.iter().zip(&src_ranges) {
            matmul(
                pll.as_mut(),
                Accum::Add,
                *jac,
                b.subrows(range.start, range.len()),
                1.0,
                Par::Seq,
            );
        }
        let pll = Mat::from_fn(d, d, |i, j| 0.5 * (pll[(i, j)] + pll[(j, i)]));
        check_finite_mat("inserted cross-covariance", b)?;
        check_finite_mat("inserted covariance", pll.as_ref())?;
        self.guard_insert(pll.as_ref(), sources, &src_ranges, added_cov)?;
        self.p.reserve(n + d, false)?;
        let b = MatRef::from_column_major_slice(&self.ws.c, n, d);
        self.p.push_block(b, pll.as_ref());
        Ok(self.push_slot(BlockKind::Landmark, mean, sorted(angles)))
    }

    /// Clones components `components` of `source` into a new block (kind
    /// [`BlockKind::Clone`]): its mean is a copy, its covariance and every
    /// cross-covariance are copied exactly (the clone is fully correlated with its
    /// source), and its angles are the source's within the range. Typically the robot's
    /// pose when a view is taken, for a later observation or initialization from it.
    /// O(n) amortized.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::EmptyBlock`] (an empty range),
    /// [`EkfError::DimensionMismatch`] (a range beyond the source),
    /// [`EkfError::CapacityOverflow`], [`EkfError::AllocationFailed`]; the filter is
    /// unchanged on error.
    pub fn clone_block(
        &mut self,
        source: impl Into<Block>,
        components: Range<usize>,
    ) -> Result<BlockId> {
        let source = source.into();
        let range = self.block_range(source)?;
        if components.is_empty() {
            return Err(EkfError::EmptyBlock("cloned components".into()));
        }
        if components.end > range.len() {
            return Err(EkfError::DimensionMismatch {
                what: format!(
                    "cloned components {}..{} of {source} (its dimension)",
                    components.start, components.end
                ),
                expected: range.len(),
                got: components.end,
            });
        }
        let (start, d) = (range.start + components.start, components.len());
        let angles: Vec<usize> = self
            .block_angles(source)?
            .iter()
            .filter(|a| components.contains(a))
            .map(|a| a - components.start)
            .collect();
        let n = self.dim();
        self.p.reserve(n + d, false)?;
        let mean = self.x[start..start + d].to_vec();
        self.p.push_copy_of(start, d);
        Ok(self.push_slot(BlockKind::Clone, &mean, angles))
    }

    fn push_slot(&mut self, kind: BlockKind, mean: &[f64], angles: Vec<usize>) -> BlockId {
        let n = self.x.len();
        let id = BlockId(self.next_id);
        self.x.extend_from_slice(mean);
        self.angle_idx.extend(angles.iter().map(|a| n + a));
        self.slots.push(Slot {
            id,
            kind,
            offset: n,
            dim: mean.len(),
            angles,
        });
        self.next_id += 1;
        self.wrap_angles();
        self.touch();
        id
    }

    /// Marks the filter changed (a fresh revision: see `compressed.rs`).
    pub(crate) fn touch(&mut self) {
        self.revision = crate::compressed::next_revision();
    }

    /// Removes an added block (a landmark or a clone) by exact marginalization: its rows
    /// and columns are dropped. O(n²) at worst (the later blocks move up and left in
    /// place), no reallocation.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`]; the filter is unchanged on error.
    pub fn marginalize(&mut self, id: BlockId) -> Result<()> {
        let idx = self.slot_index(id)?;
        let Slot { offset, dim, .. } = self.slots.remove(idx);
        self.p.remove_range(offset, dim);
        self.x.drain(offset..offset + dim);
        for s in &mut self.slots[idx..] {
            s.offset -= dim;
        }
        self.rebuild_angles();
        self.touch();
        Ok(())
    }
}

fn sorted(angles: &[usize]) -> Vec<usize> {
    let mut a = angles.to_vec();
    a.sort_unstable();
    a.dedup();
    a
}

/// ½ (a + b) for finite a, b, without overflowing when a + b does (entries above
/// `f64::MAX / 2`); bit-identical to `0.5 * (a + b)` whenever that is finite.
fn symmetric_mean(a: f64, b: f64) -> f64 {
    let m = 0.5 * (a + b);
    if m.is_finite() { m } else { 0.5 * a + 0.5 * b }
}

pub(crate) fn check_finite_mat(what: &str, m: MatRef<'_, f64>) -> Result<()> {
    check_matrix(what, m, m.nrows(), m.ncols())
}
