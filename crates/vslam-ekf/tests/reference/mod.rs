//! A naive dense reference EKF, obviously correct and slow: full Jacobians, full H,
//! S⁻¹ by explicit inverse, the Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ with dense n×n
//! products, augmentation (landmarks and clones), inflation, marginal covariances and
//! marginalization by dense selection matrices. The fast filter is tested against it (and
//! the benchmark uses it as its baseline).

#![allow(dead_code, missing_docs)]

use core::ops::Range;

use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, MatRef, Side};
use vslam_ekf::{Block, BlockId, BlockKind, Ekf, EkfError, Observations, wrap_angle};

/// One linearized observation, owned: its innovation y = z − h(x̂) (m), the Jacobian H_b
/// (m × dim b) of each block b it depends on, and its noise R (m×m).
#[derive(Debug, Clone, PartialEq)]
pub struct RefObs {
    pub innovation: Vec<f64>,
    pub jacobians: Vec<(Block, Mat<f64>)>,
    pub noise: Mat<f64>,
}

impl RefObs {
    pub fn new(innovation: Vec<f64>, jacobians: Vec<(Block, Mat<f64>)>, noise: Mat<f64>) -> Self {
        Self {
            innovation,
            jacobians,
            noise,
        }
    }

    /// The measurement dimension m.
    pub fn dim(&self) -> usize {
        self.innovation.len()
    }

    /// The Jacobians as the borrowed list [`Observations::push`] takes.
    pub fn jacobian_refs(&self) -> Vec<(Block, MatRef<'_, f64>)> {
        self.jacobians
            .iter()
            .map(|(b, h)| (*b, h.as_ref()))
            .collect()
    }

    /// Appends this observation to a batch of the filter under test.
    pub fn push_to(&self, batch: &mut Observations) -> Result<(), EkfError> {
        batch.push(&self.innovation, &self.jacobian_refs(), self.noise.as_ref())
    }
}

/// The batch of the filter under test holding `obs`, in order.
pub fn batch(obs: &[RefObs]) -> Observations {
    let mut b = Observations::new();
    for o in obs {
        o.push_to(&mut b).expect("a valid observation");
    }
    b
}

/// A block of the reference's state.
#[derive(Debug, Clone, PartialEq)]
pub struct NaiveBlock {
    pub id: BlockId,
    pub kind: BlockKind,
    pub offset: usize,
    pub dim: usize,
    /// Angle indices within the block.
    pub angles: Vec<usize>,
}

#[derive(Debug, Clone)]
pub struct NaiveEkf {
    pub x: Vec<f64>,
    pub p: Mat<f64>,
    pub r: usize,
    pub blocks: Vec<NaiveBlock>,
    pub robot_angles: Vec<usize>,
    pub next_id: u64,
}

/// The k×n selection matrix E with E[i, idx[i]] = 1: E x = x[idx], E P Eᵀ = P[idx, idx].
pub fn selection(idx: &[usize], n: usize) -> Mat<f64> {
    Mat::from_fn(idx.len(), n, |i, j| if idx[i] == j { 1.0 } else { 0.0 })
}

/// S⁻¹ by explicit inverse (through a Cholesky factorization).
pub fn inverse(s: MatRef<'_, f64>) -> Mat<f64> {
    s.llt(Side::Lower).expect("positive definite").inverse()
}

impl NaiveEkf {
    pub fn new(x: &[f64], p: MatRef<'_, f64>, robot_angles: &[usize]) -> Self {
        let mut me = Self {
            x: x.to_vec(),
            p: p.to_owned(),
            r: x.len(),
            blocks: Vec::new(),
            robot_angles: robot_angles.to_vec(),
            next_id: 0,
        };
        me.wrap();
        me
    }

    /// A reference holding the state of `ekf`: mean, covariance, block layout and angles
    /// (ids continue after the last block's).
    pub fn from_filter(ekf: &Ekf) -> Self {
        let blocks: Vec<NaiveBlock> = ekf
            .blocks()
            .map(|(id, kind)| {
                let rg = ekf.block_range(id).expect("block");
                NaiveBlock {
                    id,
                    kind,
                    offset: rg.start,
                    dim: rg.len(),
                    angles: ekf.block_angles(id).expect("block").to_vec(),
                }
            })
            .collect();
        Self {
            x: ekf.mean().to_vec(),
            p: ekf.covariance().to_mat(),
            r: ekf.robot_dim(),
            next_id: blocks.last().map_or(0, |b| b.id.0 + 1),
            blocks,
            robot_angles: ekf.block_angles(Block::Robot).expect("robot").to_vec(),
        }
    }

    pub fn dim(&self) -> usize {
        self.x.len()
    }

    /// The added blocks' ids and kinds in state order.
    pub fn ids(&self) -> Vec<(BlockId, BlockKind)> {
        self.blocks.iter().map(|b| (b.id, b.kind)).collect()
    }

    fn block(&self, id: BlockId) -> &NaiveBlock {
        self.blocks.iter().find(|b| b.id == id).expect("known id")
    }

    pub fn range(&self, b: Block) -> Range<usize> {
        match b {
            Block::Robot => 0..self.r,
            Block::Id(id) => {
                let b = self.block(id);
                b.offset..b.offset + b.dim
            }
        }
    }

    pub fn angles(&self, b: Block) -> Vec<usize> {
        match b {
            Block::Robot => self.robot_angles.clone(),
            Block::Id(id) => self.block(id).angles.clone(),
        }
    }

    /// The state indices of `blocks`, concatenated in the order given.
    pub fn indices(&self, blocks: &[Block]) -> Vec<usize> {
        blocks.iter().flat_map(|&b| self.range(b)).collect()
    }

    fn wrap(&mut self) {
        for &a in &self.robot_angles {
            self.x[a] = wrap_angle(self.x[a]);
        }
        for b in &self.blocks {
            for a in &b.angles {
                self.x[b.offset + a] = wrap_angle(self.x[b.offset + a]);
            }
        }
    }

    /// P ← F P Fᵀ + Q_full with F = blockdiag(G, I).
    pub fn predict(&mut self, new_mean: &[f64], g: MatRef<'_, f64>, q: MatRef<'_, f64>) {
        let (n, r) = (self.dim(), self.r);
        let f = Mat::from_fn(n, n, |i, j| {
            if i < r && j < r {
                g[(i, j)]
            } else if i == j {
                1.0
            } else {
                0.0
            }
        });
        let qf = Mat::from_fn(n, n, |i, j| if i < r && j < r { q[(i, j)] } else { 0.0 });
        self.p = &f * &self.p * f.transpose() + qf;
        self.x[..r].copy_from_slice(new_mean);
        self.wrap();
    }

    /// One observation's dense H (m×n): each block's Jacobian in its columns, zero elsewhere.
    pub fn dense_h(&self, o: &RefObs) -> Mat<f64> {
        let mut h = Mat::<f64>::zeros(o.dim(), self.dim());
        for (b, jac) in &o.jacobians {
            let rg = self.range(*b);
            assert_eq!((jac.nrows(), jac.ncols()), (o.dim(), rg.len()));
            for i in 0..o.dim() {
                for j in 0..rg.len() {
                    h[(i, rg.start + j)] += jac[(i, j)];
                }
            }
        }
        h
    }

    /// The dense stacked H (k×n), y (k) and block-diagonal R (k×k).
    pub fn stack(&self, obs: &[RefObs]) -> (Mat<f64>, Vec<f64>, Mat<f64>) {
        let n = self.dim();
        let k: usize = obs.iter().map(|o| o.dim()).sum();
        let mut h = Mat::<f64>::zeros(k, n);
        let mut rr = Mat::<f64>::zeros(k, k);
        let mut y = Vec::new();
        let mut row = 0;
        for o in obs {
            let ho = self.dense_h(o);
            for i in 0..o.dim() {
                for j in 0..n {
                    h[(row + i, j)] = ho[(i, j)];
                }
                for j in 0..o.dim() {
                    rr[(row + i, row + j)] = o.noise[(i, j)];
                }
            }
            y.extend_from_slice(&o.innovation);
            row += o.dim();
        }
        (h, y, rr)
    }

    /// S = H P Hᵀ + R of the stacked observations, dense.
    pub fn innovation_covariance(&self, obs: &[RefObs]) -> Mat<f64> {
        let (h, _, rr) = self.stack(obs);
        &h * &self.p * h.transpose() + &rr
    }

    /// yᵀ S⁻¹ y of the stacked observations, with the explicit inverse of the full S.
    pub fn joint_nis(&self, obs: &[RefObs]) -> f64 {
        let (_, y, _) = self.stack(obs);
        let s_inv = inverse(self.innovation_covariance(obs).as_ref());
        let ym = Mat::from_fn(y.len(), 1, |i, _| y[i]);
        (ym.transpose() * &s_inv * &ym)[(0, 0)]
    }

    /// One observation's NIS alone.
    pub fn nis(&self, o: &RefObs) -> f64 {
        self.joint_nis(core::slice::from_ref(o))
    }

    /// The stacked update, Joseph form, all dense. Returns the step NIS.
    pub fn update(&mut self, obs: &[RefObs]) -> f64 {
        let n = self.dim();
        let (h, y, rr) = self.stack(obs);
        let k = y.len();
        let s = &h * &self.p * h.transpose() + &rr;
        let s_inv = inverse(s.as_ref());
        let kg = &self.p * h.transpose() * &s_inv;
        let ym = Mat::from_fn(k, 1, |i, _| y[i]);
        let nis = (ym.transpose() * &s_inv * &ym)[(0, 0)];
        let dx = &kg * &ym;
        let ikh = Mat::<f64>::identity(n, n) - &kg * &h;
        self.p = &ikh * &self.p * ikh.transpose() + &kg * &rr * kg.transpose();
        for i in 0..n {
            self.x[i] += dx[(i, 0)];
        }
        self.wrap();
        nis
    }

    /// The same observations applied one at a time. Returns each step's NIS.
    pub fn update_sequential(&mut self, obs: &[RefObs]) -> Vec<f64> {
        obs.iter()
            .map(|o| self.update(core::slice::from_ref(o)))
            .collect()
    }

    /// Augmentation: x' = [x; mean], P' = A P Aᵀ + blockdiag(0, added), A = [I; J].
    fn augment(
        &mut self,
        kind: BlockKind,
        mean: &[f64],
        angles: &[usize],
        jac: MatRef<'_, f64>,
        added: MatRef<'_, f64>,
    ) -> BlockId {
        let (n, d) = (self.dim(), mean.len());
        let a = Mat::from_fn(n + d, n, |i, j| {
            if i < n {
                if i == j { 1.0 } else { 0.0 }
            } else {
                jac[(i - n, j)]
            }
        });
        let ad = Mat::from_fn(n + d, n + d, |i, j| {
            if i >= n && j >= n {
                added[(i - n, j - n)]
            } else {
                0.0
            }
        });
        self.p = &a * &self.p * a.transpose() + ad;
        self.x.extend_from_slice(mean);
        let id = BlockId(self.next_id);
        self.next_id += 1;
        self.blocks.push(NaiveBlock {
            id,
            kind,
            offset: n,
            dim: d,
            angles: angles.to_vec(),
        });
        self.wrap();
        id
    }

    /// A landmark L = g(sources, z): the augmentation Jacobian J = Σ J_i at the sources'
    /// columns, and the added covariance.
    pub fn insert(
        &mut self,
        mean: &[f64],
        angles: &[usize],
        sources: &[(Block, MatRef<'_, f64>)],
        added: MatRef<'_, f64>,
    ) -> BlockId {
        let (n, d) = (self.dim(), mean.len());
        let mut jac = Mat::<f64>::zeros(d, n);
        for (b, j_b) in sources {
            let rg = self.range(*b);
            for i in 0..d {
                for j in 0..rg.len() {
                    jac[(i, rg.start + j)] += j_b[(i, j)];
                }
            }
        }
        self.augment(BlockKind::Landmark, mean, angles, jac.as_ref(), added)
    }

    /// A clone of components `components` of `source`: augmentation with the selection
    /// Jacobian of those components and zero added covariance.
    pub fn clone_block(&mut self, source: Block, components: Range<usize>) -> BlockId {
        let rg = self.range(source);
        assert!(!components.is_empty() && components.end <= rg.len());
        let idx: Vec<usize> = components.clone().map(|c| rg.start + c).collect();
        let e = selection(&idx, self.dim());
        let mean: Vec<f64> = idx.iter().map(|&i| self.x[i]).collect();
        let angles: Vec<usize> = self
            .angles(source)
            .into_iter()
            .filter(|a| components.contains(a))
            .map(|a| a - components.start)
            .collect();
        let zero = Mat::<f64>::zeros(idx.len(), idx.len());
        self.augment(BlockKind::Clone, &mean, &angles, e.as_ref(), zero.as_ref())
    }

    /// P ← P + Eᵀ added E with E the selection of `block`.
    pub fn inflate(&mut self, block: Block, added: MatRef<'_, f64>) {
        let e = selection(&self.indices(&[block]), self.dim());
        self.p = &self.p + e.transpose() * added * &e;
    }

    /// E P Eᵀ with E selecting `blocks` in the order given.
    pub fn marginal_covariance(&self, blocks: &[Block]) -> Mat<f64> {
        let e = selection(&self.indices(blocks), self.dim());
        &e * &self.p * e.transpose()
    }

    /// Marginalization by a dense selection matrix: P' = E P Eᵀ, x' = E x.
    pub fn remove(&mut self, id: BlockId) {
        let rg = self.range(Block::Id(id));
        let n = self.dim();
        let keep: Vec<usize> = (0..n).filter(|i| !rg.contains(i)).collect();
        let e = selection(&keep, n);
        self.p = &e * &self.p * e.transpose();
        self.x = keep.iter().map(|&i| self.x[i]).collect();
        let d = rg.len();
        self.blocks.retain(|b| b.id != id);
        for b in &mut self.blocks {
            if b.offset > rg.start {
                b.offset -= d;
            }
        }
    }
}
