//! The filter: state mean, dense symmetric covariance, block layout, and the operations
//! predict, update (sequential and stacked), insert and remove.

use core::ops::Range;

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Mat, MatMut, MatRef, Par};

use crate::error::{EkfError, Result};
use crate::kernel::{KernelWorkspace, sym_rank_update};
use crate::storage::SymStorage;
use crate::types::{Block, LandmarkId, Observation, UpdateOptions, UpdateReport};
use crate::validate::{
    check_angles, check_covariance, check_finite_slice, check_len, check_matrix, check_psd,
    wrap_angle,
};

/// One landmark's place in the state.
#[derive(Debug, Clone)]
struct Slot {
    id: LandmarkId,
    offset: usize,
    dim: usize,
    angles: Vec<usize>,
}

/// Reusable buffers of the update (n×k and n×2k panels), so that a step does not allocate
/// anything of size n after the first.
#[derive(Debug, Clone, Default)]
struct Workspace {
    c: Vec<f64>,
    w: Vec<f64>,
    k: Vec<f64>,
    u: Vec<f64>,
    kernel: KernelWorkspace,
}

fn panel(buf: &mut Vec<f64>, n: usize, k: usize) -> MatMut<'_, f64> {
    buf.clear();
    buf.resize(n * k, 0.0);
    MatMut::from_column_major_slice_mut(buf, n, k)
}

/// An extended Kalman filter over a robot block and any number of landmark blocks, with one
/// dense symmetric covariance.
///
/// The state is y = (R, L₁, …, L_N) with the robot block first and the landmarks in
/// insertion order. The filter knows no sensor: it takes linearized blocks (Jacobians,
/// innovations, noises) from the caller's models. See the crate documentation for an example.
///
/// Costs, for state dimension n: [`predict`](Self::predict) O(n); [`update`](Self::update)
/// and [`update_block`](Self::update_block) O(n k) for the gathering plus one O(n²) pass of
/// a rank-k update (k = stacked measurement dimension); [`insert_landmark`](Self::insert_landmark)
/// O(n) amortized (geometric capacity growth); [`remove_landmark`](Self::remove_landmark)
/// O(n²) at worst (moving the later blocks), without reallocation.
#[derive(Clone)]
pub struct Ekf {
    x: Vec<f64>,
    p: SymStorage,
    r: usize,
    robot_angles: Vec<usize>,
    slots: Vec<Slot>,
    /// Absolute indices of every angle component of the state (robot and landmarks).
    angle_idx: Vec<usize>,
    next_id: u64,
    options: UpdateOptions,
    ws: Workspace,
}

impl core::fmt::Debug for Ekf {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Ekf")
            .field("robot_dim", &self.r)
            .field("dim", &self.dim())
            .field("num_landmarks", &self.slots.len())
            .field("capacity", &self.p.capacity())
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl Ekf {
    /// A filter with only the robot block: mean, covariance (r×r, symmetric, finite,
    /// positive semidefinite) and the indices within the robot block that are angles (their
    /// mean is kept wrapped to (−π, π]).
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
    /// `state_capacity` (robot plus landmark components), so that no reallocation happens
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
        let mut angles = robot_angles.to_vec();
        angles.sort_unstable();
        angles.dedup();
        let mut ekf = Self {
            x: robot_mean.to_vec(),
            p,
            r,
            robot_angles: angles.clone(),
            slots: Vec::new(),
            angle_idx: angles,
            next_id: 0,
            options: UpdateOptions::default(),
            ws: Workspace::default(),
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

    /// The state dimension n = r + Σ landmark dimensions.
    pub fn dim(&self) -> usize {
        self.x.len()
    }

    /// The number of landmark blocks.
    pub fn num_landmarks(&self) -> usize {
        self.slots.len()
    }

    /// The landmark ids in state order (which is also increasing id order).
    pub fn ids(&self) -> impl ExactSizeIterator<Item = LandmarkId> + '_ {
        self.slots.iter().map(|s| s.id)
    }

    /// Whether the landmark is in the state.
    pub fn contains(&self, id: LandmarkId) -> bool {
        self.slot_index(id).is_ok()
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
    /// filter is unchanged on error. ([`EkfError::CapacityOverflow`] cannot happen: the new
    /// buffer is smaller.)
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

    /// One landmark's mean.
    ///
    /// # Errors
    /// [`EkfError::UnknownLandmark`].
    pub fn landmark_mean(&self, id: LandmarkId) -> Result<&[f64]> {
        let s = &self.slots[self.slot_index(id)?];
        Ok(&self.x[s.offset..s.offset + s.dim])
    }

    /// One landmark's dimension.
    ///
    /// # Errors
    /// [`EkfError::UnknownLandmark`].
    pub fn landmark_dim(&self, id: LandmarkId) -> Result<usize> {
        Ok(self.slots[self.slot_index(id)?].dim)
    }

    /// The indices of a block in the state vector.
    ///
    /// # Errors
    /// [`EkfError::UnknownLandmark`].
    pub fn block_range(&self, block: Block) -> Result<Range<usize>> {
        match block {
            Block::Robot => Ok(0..self.r),
            Block::Landmark(id) => {
                let s = &self.slots[self.slot_index(id)?];
                Ok(s.offset..s.offset + s.dim)
            }
        }
    }

    /// The covariance P (n×n view of the active part; exactly symmetric).
    pub fn covariance(&self) -> MatRef<'_, f64> {
        self.p.view()
    }

    /// A copy of the covariance block P_ab.
    ///
    /// # Errors
    /// [`EkfError::UnknownLandmark`].
    pub fn cov_block(&self, a: Block, b: Block) -> Result<Mat<f64>> {
        let (ra, rb) = (self.block_range(a)?, self.block_range(b)?);
        Ok(self
            .p
            .view()
            .submatrix(ra.start, rb.start, ra.len(), rb.len())
            .to_owned())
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
    /// [`EkfError::UnknownLandmark`], [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`].
    pub fn set_block_mean(&mut self, block: Block, mean: &[f64]) -> Result<()> {
        let range = self.block_range(block)?;
        check_len("block mean", range.len(), mean.len())?;
        check_finite_slice("block mean", mean)?;
        self.x[range].copy_from_slice(mean);
        self.wrap_angles();
        Ok(())
    }

    fn slot_index(&self, id: LandmarkId) -> Result<usize> {
        self.slots
            .binary_search_by_key(&id, |s| s.id)
            .map_err(|_| EkfError::UnknownLandmark(id))
    }

    fn wrap_angles(&mut self) {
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
    /// P_RR ← G P_RR Gᵀ + Q and P_RL ← G P_RL (and its mirror). Only the robot rows and
    /// columns change: O(n). (Seed eq. 3–5 for the unicycle model.)
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`], [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`], [`EkfError::CorrelationAboveOne`] (Q); the filter is
    /// unchanged on error.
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
        let p = self.p.view();
        // P_RR' = G P_RR Gᵀ + Q.
        let gp = jacobian * p.submatrix(0, 0, r, r);
        let mut prr = &gp * jacobian.transpose();
        for j in 0..r {
            for i in 0..r {
                prr[(i, j)] += noise[(i, j)];
            }
        }
        let prr = Mat::from_fn(r, r, |i, j| 0.5 * (prr[(i, j)] + prr[(j, i)]));
        // P_LR' = P_LR Gᵀ ((n−r)×r), from the contiguous columns 0..r.
        let mut t = panel(&mut self.ws.c, n - r, r);
        matmul(
            t.as_mut(),
            Accum::Replace,
            p.submatrix(r, 0, n - r, r),
            jacobian.transpose(),
            1.0,
            Par::Seq,
        );
        check_finite_mat("predicted covariance", prr.as_ref())?;
        check_finite_mat("predicted cross-covariance", t.as_ref())?;
        let t = MatRef::from_column_major_slice(&self.ws.c, n - r, r);
        let mut v = self.p.view_mut();
        v.rb_mut_sub(0, 0, r, r).copy_from(&prr);
        v.rb_mut_sub(r, 0, n - r, r).copy_from(t);
        v.rb_mut_sub(0, r, r, n - r).copy_from(t.transpose());
        self.x[..r].copy_from_slice(new_robot_mean);
        self.wrap_angles();
        Ok(())
    }

    /// Checks an observation against the state; returns its landmark's range.
    /// Validates an observation against the state; returns the ranges of its pose block
    /// and of its landmark block.
    fn check_observation(
        &self,
        i: usize,
        obs: &Observation,
    ) -> Result<(Range<usize>, Range<usize>)> {
        let checks = || -> Result<(Range<usize>, Range<usize>)> {
            obs.check_self()?;
            let range = self.block_range(Block::Landmark(obs.landmark))?;
            let pose = self.block_range(obs.pose_block)?;
            check_len("pose block dimension", self.r, pose.len())?;
            if obs.pose_block == Block::Landmark(obs.landmark) {
                return Err(EkfError::DimensionMismatch {
                    what: format!("pose block {} is the observed landmark", obs.landmark),
                    expected: 0,
                    got: 1,
                });
            }
            check_len("h_robot columns", self.r, obs.h_robot.ncols())?;
            check_len("h_landmark columns", range.len(), obs.h_landmark.ncols())?;
            Ok((pose, range))
        };
        checks().map_err(|e| e.in_context(|| format!("observation {i}")))
    }

    /// The innovation covariance S = H P Hᵀ + R of one observation (m×m), from the four
    /// covariance blocks it touches: O(1) in n.
    ///
    /// # Errors
    /// The observation's validation errors.
    pub fn innovation_covariance(&self, obs: &Observation) -> Result<Mat<f64>> {
        let (pose, range) = self.check_observation(0, obs)?;
        let p = self.p.view();
        let (o, r, l, d) = (pose.start, self.r, range.start, range.len());
        let hr = obs.h_robot.as_ref();
        let hl = obs.h_landmark.as_ref();
        // H P Hᵀ = Hr Prr Hrᵀ + Hr PrL Hlᵀ + Hl PLr Hrᵀ + Hl PLL Hlᵀ.
        let a = hr * p.submatrix(o, o, r, r) + hl * p.submatrix(l, o, d, r);
        let b = hr * p.submatrix(o, l, r, d) + hl * p.submatrix(l, l, d, d);
        let s = &a * hr.transpose() + &b * hl.transpose() + &obs.noise;
        let m = obs.dim();
        Ok(Mat::from_fn(m, m, |i, j| 0.5 * (s[(i, j)] + s[(j, i)])))
    }

    /// The normalized innovation squared yᵀ S⁻¹ y of one observation, without changing
    /// anything (for gating against [`crate::chi2_quantile`] with m degrees of freedom).
    ///
    /// # Errors
    /// The observation's validation errors, and [`EkfError::NotPositiveDefinite`] for S.
    pub fn nis(&self, obs: &Observation) -> Result<f64> {
        let s = self.innovation_covariance(obs)?;
        let l = cholesky_lower(s.as_ref()).map_err(|pivot| EkfError::NotPositiveDefinite {
            what: "innovation covariance S".into(),
            pivot,
        })?;
        Ok(forward_norm2(l.as_ref(), &obs.innovation))
    }

    /// One observation's update (the caller relinearizes between sequential calls).
    ///
    /// P Hᵀ is gathered from the robot and landmark column blocks (O(n m)), S = H P Hᵀ + R
    /// is factorized by Cholesky, and P ← P − K S Kᵀ (or the Joseph form, see
    /// [`UpdateOptions`]) is applied as one symmetric rank-m pass over P.
    ///
    /// # Errors
    /// As [`update_block`](Self::update_block).
    pub fn update(&mut self, obs: &Observation) -> Result<UpdateReport> {
        self.update_block(core::slice::from_ref(obs))
    }

    /// The stacked update of several observations at once (possibly several of the same
    /// landmark): one rank-k update of P with k = Σ mᵢ, one pass over P instead of one per
    /// observation. Equal, on linear problems, to the sequential updates.
    ///
    /// With C = P Hᵀ (n×k), S = H C + R = L Lᵀ, W = C L⁻ᵀ and v = L⁻¹ y:
    /// x ← x + W v, P ← P − W Wᵀ (= P − K S Kᵀ with K = C S⁻¹), and NIS = vᵀ v.
    ///
    /// The updated mean is checked to be finite before anything is committed.
    ///
    /// # Errors
    /// [`EkfError::UnknownLandmark`], [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`]
    /// (an input, an intermediate result, or an updated mean that overflows),
    /// [`EkfError::NotSymmetric`], [`EkfError::NegativeVariance`], [`EkfError::EmptyBlock`],
    /// [`EkfError::NotPositiveDefinite`] (S); the filter is unchanged on error.
    pub fn update_block(&mut self, obs: &[Observation]) -> Result<UpdateReport> {
        if obs.is_empty() {
            return Ok(UpdateReport::default());
        }
        let (n, r) = (self.dim(), self.r);
        let mut poses = Vec::with_capacity(obs.len());
        let mut ranges = Vec::with_capacity(obs.len());
        let mut rows = Vec::with_capacity(obs.len());
        let mut k = 0;
        for (i, o) in obs.iter().enumerate() {
            let (pose, range) = self.check_observation(i, o)?;
            poses.push(pose.start);
            ranges.push(range);
            rows.push(k);
            k += o.dim();
        }
        let joseph = self.options.joseph;
        let p = self.p.view();
        let ws = &mut self.ws;
        // C = P Hᵀ from the two non-zero column blocks of each observation's H.
        let mut c = panel(&mut ws.c, n, k);
        for (((o, range), &row), &pose) in obs.iter().zip(&ranges).zip(&rows).zip(&poses) {
            let m = o.dim();
            let mut cm = c.rb_mut_sub(0, row, n, m);
            matmul(
                cm.as_mut(),
                Accum::Replace,
                p.subcols(pose, r),
                o.h_robot.transpose(),
                1.0,
                Par::Seq,
            );
            matmul(
                cm,
                Accum::Add,
                p.subcols(range.start, range.len()),
                o.h_landmark.transpose(),
                1.0,
                Par::Seq,
            );
        }
        let c = MatRef::from_column_major_slice(&ws.c, n, k);
        check_finite_mat("P Hᵀ", c)?;
        // S = H C + R.
        let mut s = Mat::<f64>::zeros(k, k);
        for (((o, range), &row), &pose) in obs.iter().zip(&ranges).zip(&rows).zip(&poses) {
            let m = o.dim();
            let mut sm = s.as_mut().subrows_mut(row, m);
            matmul(
                sm.as_mut(),
                Accum::Replace,
                o.h_robot.as_ref(),
                c.subrows(pose, r),
                1.0,
                Par::Seq,
            );
            matmul(
                sm,
                Accum::Add,
                o.h_landmark.as_ref(),
                c.subrows(range.start, range.len()),
                1.0,
                Par::Seq,
            );
            for j in 0..m {
                for i in 0..m {
                    s[(row + i, row + j)] += o.noise[(i, j)];
                }
            }
        }
        let s = Mat::from_fn(k, k, |i, j| 0.5 * (s[(i, j)] + s[(j, i)]));
        check_finite_mat("innovation covariance S", s.as_ref())?;
        let l = cholesky_lower(s.as_ref()).map_err(|pivot| EkfError::NotPositiveDefinite {
            what: "innovation covariance S".into(),
            pivot,
        })?;
        // NIS per observation (from the diagonal blocks of S) and of the stacked innovation.
        let mut y = Vec::with_capacity(k);
        let mut nis = Vec::with_capacity(obs.len());
        for (o, &row) in obs.iter().zip(&rows) {
            let m = o.dim();
            let lo = cholesky_lower(s.as_ref().submatrix(row, row, m, m)).map_err(|pivot| {
                EkfError::NotPositiveDefinite {
                    what: "innovation covariance S (diagonal block)".into(),
                    pivot,
                }
            })?;
            nis.push(forward_norm2(lo.as_ref(), &o.innovation));
            y.extend_from_slice(&o.innovation);
        }
        let v = forward_solve(l.as_ref(), &y);
        let step_nis = v.iter().map(|x| x * x).sum::<f64>();
        // W = C L⁻ᵀ, i.e. Wᵀ = L⁻¹ Cᵀ.
        let mut w = panel(&mut ws.w, n, k);
        w.copy_from(c);
        solve_lower_triangular_in_place(l.as_ref(), w.as_mut().transpose_mut(), Par::Seq);
        let w = MatRef::from_column_major_slice(&ws.w, n, k);
        let mut dx = vec![0.0; n];
        let signs: Vec<f64>;
        if !joseph {
            for (kk, &vk) in v.iter().enumerate() {
                let col = w.col(kk);
                for (i, d) in dx.iter_mut().enumerate() {
                    *d += col[i] * vk;
                }
            }
            check_finite_mat("update factor W", w)?;
            signs = vec![1.0; k];
            let mut u = panel(&mut ws.u, n, k);
            u.copy_from(w);
        } else {
            // K = C S⁻¹: Kᵀ = L⁻ᵀ Wᵀ.
            let mut kg = panel(&mut ws.k, n, k);
            kg.copy_from(w);
            solve_upper_triangular_in_place(
                l.as_ref().transpose(),
                kg.as_mut().transpose_mut(),
                Par::Seq,
            );
            let kg = MatRef::from_column_major_slice(&ws.k, n, k);
            for (kk, &yk) in y.iter().enumerate() {
                let col = kg.col(kk);
                for (i, d) in dx.iter_mut().enumerate() {
                    *d += col[i] * yk;
                }
            }
            // A = C − ½ K S; P⁺ = P − (A Kᵀ + K Aᵀ) = P − X Xᵀ + Y Yᵀ with, per column,
            // X = (αK + A/α)/√2, Y = (αK − A/α)/√2 and α balancing the two norms.
            let ks = kg * &s;
            let mut u = panel(&mut ws.u, n, 2 * k);
            let h = core::f64::consts::FRAC_1_SQRT_2;
            for kk in 0..k {
                let (kc, cc, ksc) = (kg.col(kk), c.col(kk), ks.col(kk));
                let a: Vec<f64> = (0..n).map(|i| cc[i] - 0.5 * ksc[i]).collect();
                let na = a.iter().map(|x| x * x).sum::<f64>().sqrt();
                let nk = (0..n).map(|i| kc[i] * kc[i]).sum::<f64>().sqrt();
                let alpha = if na > 0.0 && nk > 0.0 {
                    (na / nk).sqrt()
                } else {
                    1.0
                };
                for (i, &ai) in a.iter().enumerate() {
                    let (p1, p2) = (alpha * kc[i], ai / alpha);
                    u[(i, kk)] = h * (p1 + p2);
                    u[(i, k + kk)] = h * (p1 - p2);
                }
            }
            let u = MatRef::from_column_major_slice(&ws.u, n, 2 * k);
            check_finite_mat("Joseph update factor", u)?;
            signs = (0..2 * k)
                .map(|kk| if kk < k { 1.0 } else { -1.0 })
                .collect();
        }
        check_finite_slice("state correction", &dx)?;
        // The new mean, x + dx, in place of dx (same rounding as x += dx).
        for (d, x) in dx.iter_mut().zip(&self.x) {
            *d += *x;
        }
        check_finite_slice("updated mean", &dx)?;
        let u = MatRef::from_column_major_slice(&ws.u, n, signs.len());
        // Validation is over: mutate.
        let (data, ld, np) = self.p.raw_mut();
        sym_rank_update(data, ld, np, u, &signs, &mut ws.kernel);
        self.x.copy_from_slice(&dx);
        self.wrap_angles();
        Ok(UpdateReport {
            nis,
            dof: obs.iter().map(Observation::dim).collect(),
            step_nis,
            step_dof: k,
        })
    }

    /// Inserts a landmark L = g(sources…, z) with mean `mean` (d) and returns its new id.
    ///
    /// `sources` are blocks already in the state with J_i = ∂g/∂block_i (d × dim_i); then
    /// P_LL = Σ_i Σ_j J_i P_ij J_jᵀ + `added_cov` and P_L,x = Σ_i J_i P_i,x for every x,
    /// where `added_cov` (d×d) is G_z R G_zᵀ plus anything the caller adds. (Seed: the
    /// initialization from the inverse model's Jacobians.) `angles` are the indices within
    /// the new block that are angles. O(n) amortized: the covariance capacity grows
    /// geometrically.
    ///
    /// # Errors
    /// [`EkfError::EmptyBlock`], [`EkfError::UnknownLandmark`] (a source),
    /// [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`], [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`], [`EkfError::CorrelationAboveOne`] and
    /// [`EkfError::NotPositiveSemidefinite`] (`added_cov`), [`EkfError::InvalidAngleIndex`],
    /// [`EkfError::CapacityOverflow`], [`EkfError::AllocationFailed`] (growing the
    /// covariance storage); the filter is unchanged on error.
    pub fn insert_landmark(
        &mut self,
        mean: &[f64],
        angles: &[usize],
        sources: &[(Block, MatRef<'_, f64>)],
        added_cov: MatRef<'_, f64>,
    ) -> Result<LandmarkId> {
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
        let p = self.p.view();
        // B = P_x,L = Σ_i P[:, block_i] J_iᵀ (n×d).
        let mut b = panel(&mut self.ws.c, n, d);
        for ((_, jac), range) in sources.iter().zip(&src_ranges) {
            matmul(
                b.as_mut(),
                Accum::Add,
                p.subcols(range.start, range.len()),
                jac.transpose(),
                1.0,
                Par::Seq,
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
        let id = LandmarkId(self.next_id);
        self.p.reserve(n + d, false)?;
        let b = MatRef::from_column_major_slice(&self.ws.c, n, d);
        self.p.push_block(b, pll.as_ref());
        self.x.extend_from_slice(mean);
        let mut angles = angles.to_vec();
        angles.sort_unstable();
        angles.dedup();
        self.angle_idx.extend(angles.iter().map(|a| n + a));
        self.slots.push(Slot {
            id,
            offset: n,
            dim: d,
            angles,
        });
        self.next_id += 1;
        self.wrap_angles();
        Ok(id)
    }

    /// Removes a landmark by exact marginalization: its rows and columns are dropped.
    /// O(n²) at worst (the later blocks move up and left in place), no reallocation.
    ///
    /// # Errors
    /// [`EkfError::UnknownLandmark`]; the filter is unchanged on error.
    pub fn remove_landmark(&mut self, id: LandmarkId) -> Result<()> {
        let idx = self.slot_index(id)?;
        let Slot { offset, dim, .. } = self.slots.remove(idx);
        self.p.remove_range(offset, dim);
        self.x.drain(offset..offset + dim);
        for s in &mut self.slots[idx..] {
            s.offset -= dim;
        }
        self.rebuild_angles();
        Ok(())
    }
}

/// A small helper trait: a mutable sub-view by (row, col, nrows, ncols).
trait SubMut<'a> {
    fn rb_mut_sub(&mut self, i: usize, j: usize, nr: usize, nc: usize) -> MatMut<'_, f64>;
}

impl<'a> SubMut<'a> for MatMut<'a, f64> {
    fn rb_mut_sub(&mut self, i: usize, j: usize, nr: usize, nc: usize) -> MatMut<'_, f64> {
        self.as_mut().submatrix_mut(i, j, nr, nc)
    }
}

/// ½ (a + b) for finite a, b, without overflowing when a + b does (entries above
/// `f64::MAX / 2`); bit-identical to `0.5 * (a + b)` whenever that is finite.
fn symmetric_mean(a: f64, b: f64) -> f64 {
    let m = 0.5 * (a + b);
    if m.is_finite() { m } else { 0.5 * a + 0.5 * b }
}

fn check_finite_mat(what: &str, m: MatRef<'_, f64>) -> Result<()> {
    check_matrix(what, m, m.nrows(), m.ncols())
}

/// Cholesky factor L (lower) of a small symmetric matrix; Err(pivot) if not positive definite.
fn cholesky_lower(a: MatRef<'_, f64>) -> core::result::Result<Mat<f64>, usize> {
    let k = a.nrows();
    let mut l = Mat::<f64>::zeros(k, k);
    for j in 0..k {
        let mut d = a[(j, j)];
        for q in 0..j {
            d -= l[(j, q)] * l[(j, q)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in j + 1..k {
            let mut s = a[(i, j)];
            for q in 0..j {
                s -= l[(i, q)] * l[(j, q)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    Ok(l)
}

/// L⁻¹ y by forward substitution.
fn forward_solve(l: MatRef<'_, f64>, y: &[f64]) -> Vec<f64> {
    let mut v = y.to_vec();
    for i in 0..v.len() {
        let mut s = v[i];
        for q in 0..i {
            s -= l[(i, q)] * v[q];
        }
        v[i] = s / l[(i, i)];
    }
    v
}

/// ‖L⁻¹ y‖² = yᵀ (L Lᵀ)⁻¹ y.
fn forward_norm2(l: MatRef<'_, f64>, y: &[f64]) -> f64 {
    forward_solve(l, y).iter().map(|x| x * x).sum()
}
