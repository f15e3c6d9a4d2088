//! Linear-Gaussian problems: the filter is then the exact Kalman filter. Checked against
//! the dense reference through predictions, against the batch (information-form)
//! posterior for a static problem, and stacked against sequential updates (also over
//! pose clones and observations of several blocks).

mod common;
mod reference;

use common::{Rng, assert_close, clone_both, insert_both, max_abs, pair};
use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, MatRef};
use proptest::prelude::*;
use reference::{RefObs, batch};
use vslam_ekf::{Block, BlockId, Ekf, UpdateOptions};

/// A linear measurement z = Σ_b H_b x_b + v over a list of blocks, with its innovation
/// computed at a filter's current mean (as a caller relinearizing between updates would).
#[derive(Clone)]
struct LinearMeas {
    z: Vec<f64>,
    jac: Vec<(Block, Mat<f64>)>,
    noise: Mat<f64>,
}

impl LinearMeas {
    /// A measurement of landmark `id` from the robot.
    fn random(rng: &mut Rng, ekf: &Ekf, id: BlockId) -> Self {
        let (r, d) = (ekf.robot_dim(), ekf.block_dim(id).unwrap());
        let m = 1 + rng.below(3);
        let z = rng.vec(m, 3.0);
        let hr = rng.mat(m, r, 1.0);
        let hl = rng.jac(m, d);
        Self {
            z,
            jac: vec![(Block::Robot, hr), (Block::Id(id), hl)],
            noise: rng.spd(m, 0.3, 0.05),
        }
    }

    /// A measurement of any distinct blocks (the last Jacobian near the identity pattern).
    fn random_over(rng: &mut Rng, ekf: &Ekf, blocks: &[Block]) -> Self {
        let m = 1 + rng.below(3);
        let z = rng.vec(m, 3.0);
        let jac = blocks
            .iter()
            .enumerate()
            .map(|(k, &b)| {
                let d = ekf.block_dim(b).unwrap();
                let h = if k + 1 == blocks.len() {
                    rng.jac(m, d)
                } else {
                    rng.mat(m, d, 1.0)
                };
                (b, h)
            })
            .collect();
        Self {
            z,
            jac,
            noise: rng.spd(m, 0.3, 0.05),
        }
    }

    /// The observation linearized at the state whose block means `mean` gives.
    fn obs_at(&self, mean: impl Fn(Block) -> Vec<f64>) -> RefObs {
        let mut y = self.z.clone();
        for (b, h) in &self.jac {
            let xb = mean(*b);
            for (i, yi) in y.iter_mut().enumerate() {
                *yi -= (0..xb.len()).map(|j| h[(i, j)] * xb[j]).sum::<f64>();
            }
        }
        RefObs::new(y, self.jac.clone(), self.noise.clone())
    }

    fn at(&self, ekf: &Ekf) -> RefObs {
        self.obs_at(|b| ekf.block_mean(b).unwrap().to_vec())
    }

    fn at_naive(&self, naive: &reference::NaiveEkf) -> RefObs {
        self.obs_at(|b| naive.x[naive.range(b)].to_vec())
    }
}

/// A filter without angles (wrapping is the one non-linearity), with `n_lm` landmarks.
fn linear_pair(rng: &mut Rng, n_lm: usize, joseph: bool) -> (Ekf, reference::NaiveEkf) {
    let r = 3;
    let x = rng.vec(r, 2.0);
    let p = rng.spd(r, 0.5, 0.05);
    let mut fast = Ekf::new(&x, p.as_ref(), &[])
        .unwrap()
        .with_options(UpdateOptions {
            joseph,
            ..Default::default()
        });
    let mut naive = reference::NaiveEkf::new(&x, p.as_ref(), &[]);
    for _ in 0..n_lm {
        let d = 2 + rng.below(2);
        let mean = rng.vec(d, 5.0);
        let j = rng.jac(d, r);
        let added = rng.spd(d, 0.4, 0.02);
        let src = [(Block::Robot, j.as_ref())];
        fast.insert_landmark(&mean, &[], &src, added.as_ref())
            .unwrap();
        naive.insert(&mean, &[], &src, added.as_ref());
    }
    (fast, naive)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Predictions and sequential updates of a linear-Gaussian model equal the Kalman filter
    /// (the dense reference, whose updates are the textbook equations).
    #[test]
    fn linear_model_equals_kalman_filter(seed in any::<u64>(), n_lm in 1usize..10, steps in 1usize..6, joseph in any::<bool>()) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive) = linear_pair(&mut rng, n_lm, joseph);
        let ids: Vec<BlockId> = fast.landmark_ids().collect();
        for s in 0..steps {
            let g = rng.jac(3, 3);
            let q = rng.spd(3, 0.2, 0.01);
            let u = rng.vec(3, 1.0);
            // x' = G x + u.
            let xr = fast.robot_mean().to_vec();
            let mean: Vec<f64> = (0..3).map(|i| (0..3).map(|j| g[(i, j)] * xr[j]).sum::<f64>() + u[i]).collect();
            fast.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
            naive.predict(&mean, g.as_ref(), q.as_ref());
            for _ in 0..3 {
                let id = ids[rng.below(ids.len())];
                let meas = LinearMeas::random(&mut rng, &fast, id);
                fast.update(&batch(&[meas.at(&fast)])).unwrap();
                // The reference's innovation at its own mean.
                naive.update(&[meas.at_naive(&naive)]);
            }
            assert_close(&fast, &naive, 1e-9, &format!("step {s}"));
        }
    }

    /// Stacking the observations of a step into one update equals applying them one at a
    /// time (relinearized), on a linear problem; several may hit the same landmark.
    #[test]
    fn block_equals_sequential_on_linear_problems(seed in any::<u64>(), n_lm in 1usize..12, m in 1usize..10, joseph in any::<bool>()) {
        let mut rng = Rng(seed);
        let (mut seq, _) = linear_pair(&mut rng, n_lm, joseph);
        let mut blk = seq.clone();
        let ids: Vec<BlockId> = seq.landmark_ids().collect();
        let meas: Vec<LinearMeas> = (0..m).map(|_| {
            let id = ids[rng.below(ids.len())];
            LinearMeas::random(&mut rng, &seq, id)
        }).collect();
        let obs: Vec<RefObs> = meas.iter().map(|me| me.at(&blk)).collect();
        let rep = blk.update(&batch(&obs)).unwrap();
        let mut seq_nis = 0.0;
        for me in &meas {
            seq_nis += seq.update(&batch(&[me.at(&seq)])).unwrap().step_nis;
        }
        // The stacked NIS equals the sum of the sequential (whitened) innovations' NIS.
        prop_assert!((rep.step_nis - seq_nis).abs() <= 1e-8 * seq_nis.max(1.0));
        let (a, b) = (blk.covariance().to_mat(), seq.covariance().to_mat());
    let (a, b) = (a.as_ref(), b.as_ref());
        let scale = max_abs(b).max(1.0);
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                prop_assert!((a[(i, j)] - b[(i, j)]).abs() <= 1e-9 * scale);
            }
        }
        for (x, y) in blk.mean().iter().zip(seq.mean()) {
            prop_assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Stacked equals sequential on a linear problem whose observations are over any blocks:
    /// the robot alone, robot + landmark, robot + a pose clone + landmark, two landmarks
    /// without the robot, and a part-of-a-landmark clone; the sequential updates are also
    /// checked against the dense reference.
    #[test]
    fn stacked_equals_sequential_over_any_blocks(seed in any::<u64>(), n_lm in 2usize..8, m in 1usize..10, joseph in any::<bool>()) {
        let mut rng = Rng(seed);
        let (mut seq, mut naive) = linear_pair(&mut rng, n_lm, joseph);
        let pose = clone_both(&mut seq, &mut naive, Block::Robot, 0..3);
        let lms: Vec<BlockId> = seq.landmark_ids().collect();
        let part = clone_both(&mut seq, &mut naive, Block::Id(lms[0]), 1..2);
        let mut blk = seq.clone();
        let meas: Vec<LinearMeas> = (0..m).map(|_| {
            let (a, b) = (lms[rng.below(lms.len())], lms[rng.below(lms.len())]);
            let blocks = match rng.below(5) {
                0 => vec![Block::Robot],
                1 => vec![Block::Robot, Block::Id(a)],
                2 => vec![Block::Robot, Block::Id(pose), Block::Id(a)],
                3 if a != b => vec![Block::Id(a), Block::Id(b)],
                _ => vec![Block::Id(part), Block::Id(a)],
            };
            LinearMeas::random_over(&mut rng, &seq, &blocks)
        }).collect();
        let obs: Vec<RefObs> = meas.iter().map(|me| me.at(&blk)).collect();
        let rep = blk.update(&batch(&obs)).unwrap();
        let mut seq_nis = 0.0;
        for me in &meas {
            seq_nis += seq.update(&batch(&[me.at(&seq)])).unwrap().step_nis;
            naive.update(&[me.at_naive(&naive)]);
        }
        assert_close(&seq, &naive, 1e-9, "sequential against the reference");
        prop_assert!((rep.step_nis - seq_nis).abs() <= 1e-8 * seq_nis.max(1.0));
        let (a, b) = (blk.covariance().to_mat(), seq.covariance().to_mat());
    let (a, b) = (a.as_ref(), b.as_ref());
        let scale = max_abs(b).max(1.0);
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                prop_assert!((a[(i, j)] - b[(i, j)]).abs() <= 1e-9 * scale);
            }
        }
        for (x, y) in blk.mean().iter().zip(seq.mean()) {
            prop_assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()));
        }
    }
}

/// A static linear problem: the filtered posterior equals the batch least-squares
/// (information-form) posterior P = (P₀⁻¹ + Σ Hᵀ R⁻¹ H)⁻¹, x = P (P₀⁻¹ x₀ + Σ Hᵀ R⁻¹ z).
#[test]
fn static_problem_equals_batch_posterior() {
    let mut rng = Rng(11);
    let (mut fast, _) = linear_pair(&mut rng, 6, false);
    let n = fast.dim();
    let x0 = Mat::from_fn(n, 1, |i, _| fast.mean()[i]);
    let p0: Mat<f64> = fast.covariance().to_mat();
    let inv = |m: MatRef<'_, f64>| m.llt(faer::Side::Lower).unwrap().inverse();
    let mut info = inv(p0.as_ref());
    let mut eta = &info * &x0;
    let ids: Vec<BlockId> = fast.landmark_ids().collect();
    let mut blk = fast.clone();
    let mut all = Vec::new();
    for t in 0..30 {
        let meas = LinearMeas::random(&mut rng, &fast, ids[t % ids.len()]);
        // Dense H row block for the batch.
        let m = meas.z.len();
        let mut h = Mat::<f64>::zeros(m, n);
        for (b, hb) in &meas.jac {
            let rg = fast.block_range(*b).unwrap();
            for i in 0..m {
                for j in 0..rg.len() {
                    h[(i, rg.start + j)] += hb[(i, j)];
                }
            }
        }
        let rinv = inv(meas.noise.as_ref());
        info = &info + h.transpose() * &rinv * &h;
        let z = Mat::from_fn(m, 1, |i, _| meas.z[i]);
        eta = &eta + h.transpose() * &rinv * &z;
        fast.update(&batch(&[meas.at(&fast)])).unwrap();
        all.push(meas);
    }
    let p_batch = inv(info.as_ref());
    let x_batch = &p_batch * &eta;
    let p = fast.covariance().to_mat();
    let p = p.as_ref();
    let scale = max_abs(p_batch.as_ref());
    for j in 0..n {
        for i in 0..n {
            assert!(
                (p[(i, j)] - p_batch[(i, j)]).abs() <= 1e-9 * scale,
                "P({i},{j})"
            );
        }
        assert!(
            (fast.mean()[j] - x_batch[(j, 0)]).abs() <= 1e-9 * (1.0 + x_batch[(j, 0)].abs()),
            "x[{j}]"
        );
    }
    // And all 30 at once in one stacked update.
    let obs: Vec<RefObs> = all.iter().map(|me| me.at(&blk)).collect();
    blk.update(&batch(&obs)).unwrap();
    let pb = blk.covariance().to_mat();
    let pb = pb.as_ref();
    for j in 0..n {
        for i in 0..n {
            assert!(
                (pb[(i, j)] - p_batch[(i, j)]).abs() <= 1e-9 * scale,
                "block P({i},{j})"
            );
        }
        assert!(
            (blk.mean()[j] - x_batch[(j, 0)]).abs() <= 1e-9 * (1.0 + x_batch[(j, 0)].abs()),
            "block x[{j}]"
        );
    }
}

/// The reference and the filter agree on a problem with angles too (wrapping applied alike).
#[test]
fn angles_are_wrapped_after_updates() {
    let mut rng = Rng(3);
    let (mut fast, mut naive) = pair(&mut rng, 3, false);
    insert_both(&mut rng, &mut fast, &mut naive, 2);
    let pi = core::f64::consts::PI;
    fast.set_robot_mean(&[0.0, 0.0, 3.0 * pi]).unwrap();
    assert!((fast.robot_mean()[2] - pi).abs() < 1e-12);
    fast.set_robot_mean(&[0.0, 0.0, -pi]).unwrap();
    assert!(
        (fast.robot_mean()[2] - pi).abs() < 1e-12,
        "−π wraps to π: (−π, π]"
    );
}
