//! A naive dense reference EKF, obviously correct and slow: full Jacobians, full H,
//! S⁻¹ by explicit inverse, the Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ with dense n×n
//! products, augmentation and marginalization by dense selection matrices. The fast
//! filter is tested against it (and the benchmark uses it as its baseline).

#![allow(dead_code, missing_docs)]

use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, MatRef, Side};
use vslam_ekf::{Block, LandmarkId, Observation, wrap_angle};

#[derive(Debug, Clone)]
pub struct NaiveEkf {
    pub x: Vec<f64>,
    pub p: Mat<f64>,
    pub r: usize,
    /// (id, offset, dim, angles within the block)
    pub blocks: Vec<(LandmarkId, usize, usize, Vec<usize>)>,
    pub robot_angles: Vec<usize>,
    pub next_id: u64,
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

    pub fn dim(&self) -> usize {
        self.x.len()
    }

    pub fn range(&self, b: Block) -> std::ops::Range<usize> {
        match b {
            Block::Robot => 0..self.r,
            Block::Landmark(id) => {
                let (_, o, d, _) = self.blocks.iter().find(|b| b.0 == id).expect("known id");
                *o..*o + *d
            }
        }
    }

    fn wrap(&mut self) {
        for &a in &self.robot_angles {
            self.x[a] = wrap_angle(self.x[a]);
        }
        for (_, o, _, angles) in &self.blocks {
            for a in angles {
                self.x[o + a] = wrap_angle(self.x[o + a]);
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

    /// The dense stacked H (k×n), y (k) and R (k×k).
    pub fn stack(&self, obs: &[Observation]) -> (Mat<f64>, Vec<f64>, Mat<f64>) {
        let n = self.dim();
        let k: usize = obs.iter().map(|o| o.dim()).sum();
        let mut h = Mat::<f64>::zeros(k, n);
        let mut rr = Mat::<f64>::zeros(k, k);
        let mut y = Vec::new();
        let mut row = 0;
        for o in obs {
            let lr = self.range(Block::Landmark(o.landmark));
            let pr = self.range(o.pose_block);
            for i in 0..o.dim() {
                for j in 0..self.r {
                    h[(row + i, pr.start + j)] += o.h_robot[(i, j)];
                }
                for j in 0..lr.len() {
                    h[(row + i, lr.start + j)] += o.h_landmark[(i, j)];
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

    /// The stacked update, Joseph form, all dense. Returns the step NIS.
    pub fn update(&mut self, obs: &[Observation]) -> f64 {
        let n = self.dim();
        let (h, y, rr) = self.stack(obs);
        let k = y.len();
        let s = &h * &self.p * h.transpose() + &rr;
        let s_inv = s.llt(Side::Lower).expect("S positive definite").inverse();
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

    /// Augmentation: x' = [x; mean], P' = A P Aᵀ + blockdiag(0, added) with A = [I; J].
    pub fn insert(
        &mut self,
        mean: &[f64],
        angles: &[usize],
        sources: &[(Block, MatRef<'_, f64>)],
        added: MatRef<'_, f64>,
    ) -> LandmarkId {
        let (n, d) = (self.dim(), mean.len());
        let mut a = Mat::<f64>::zeros(n + d, n);
        for i in 0..n {
            a[(i, i)] = 1.0;
        }
        for (b, jac) in sources {
            let rg = self.range(*b);
            for i in 0..d {
                for j in 0..rg.len() {
                    a[(n + i, rg.start + j)] += jac[(i, j)];
                }
            }
        }
        let ad = Mat::from_fn(n + d, n + d, |i, j| {
            if i >= n && j >= n {
                added[(i - n, j - n)]
            } else {
                0.0
            }
        });
        self.p = &a * &self.p * a.transpose() + ad;
        self.x.extend_from_slice(mean);
        let id = LandmarkId(self.next_id);
        self.next_id += 1;
        self.blocks.push((id, n, d, angles.to_vec()));
        self.wrap();
        id
    }

    /// Marginalization by a dense selection matrix: P' = E P Eᵀ.
    pub fn remove(&mut self, id: LandmarkId) {
        let rg = self.range(Block::Landmark(id));
        let n = self.dim();
        let keep: Vec<usize> = (0..n).filter(|i| !rg.contains(i)).collect();
        let e = Mat::from_fn(keep.len(), n, |i, j| if keep[i] == j { 1.0 } else { 0.0 });
        self.p = &e * &self.p * e.transpose();
        self.x = keep.iter().map(|&i| self.x[i]).collect();
        let d = rg.len();
        self.blocks.retain(|b| b.0 != id);
        for b in &mut self.blocks {
            if b.1 > rg.start {
                b.1 -= d;
            }
        }
    }
}
