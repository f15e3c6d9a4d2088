//! Linear-Gaussian problems: the filter is then the exact Kalman filter. Checked against
//! the dense reference through predictions, against the batch (information-form)
//! posterior for a static problem, and block against sequential updates.

mod common;
mod reference;

use common::{Rng, assert_close, insert_both, max_abs, pair};
use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, MatRef};
use proptest::prelude::*;
use vslam_ekf::{Block, Ekf, LandmarkId, Observation, UpdateOptions};

/// A linear measurement z = H_r x_r + H_l x_l + v of one landmark, with its innovation
/// computed at the filter's current mean (as a caller relinearizing between updates would).
#[derive(Clone)]
struct LinearMeas {
    id: LandmarkId,
    z: Vec<f64>,
    hr: Mat<f64>,
    hl: Mat<f64>,
    noise: Mat<f64>,
}

impl LinearMeas {
    fn random(rng: &mut Rng, ekf: &Ekf, id: LandmarkId) -> Self {
        let (r, d) = (ekf.robot_dim(), ekf.landmark_dim(id).unwrap());
        let m = 1 + rng.below(3);
        Self {
            id,
            z: rng.vec(m, 3.0),
            hr: rng.mat(m, r, 1.0),
            hl: rng.jac(m, d),
            noise: rng.spd(m, 0.3, 0.05),
        }
    }

    fn at(&self, ekf: &Ekf) -> Observation {
        let xr = ekf.robot_mean();
        let xl = ekf.landmark_mean(self.id).unwrap();
        let pred: Vec<f64> = (0..self.z.len())
            .map(|i| {
                (0..xr.len()).map(|j| self.hr[(i, j)] * xr[j]).sum::<f64>()
                    + (0..xl.len()).map(|j| self.hl[(i, j)] * xl[j]).sum::<f64>()
            })
            .collect();
        let y = self.z.iter().zip(&pred).map(|(z, p)| z - p).collect();
        Observation::new(
            self.id,
            y,
            self.hr.clone(),
            self.hl.clone(),
            self.noise.clone(),
        )
        .unwrap()
    }
}

/// A filter without angles (wrapping is the one non-linearity), with `n_lm` landmarks.
fn linear_pair(rng: &mut Rng, n_lm: usize, joseph: bool) -> (Ekf, reference::NaiveEkf) {
    let r = 3;
    let x = rng.vec(r, 2.0);
    let p = rng.spd(r, 0.5, 0.05);
    let mut fast = Ekf::new(&x, p.as_ref(), &[])
        .unwrap()
        .with_options(UpdateOptions { joseph });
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
        let ids: Vec<LandmarkId> = fast.ids().collect();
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
                fast.update(&meas.at(&fast)).unwrap();
                let nobs = {
                    // The reference's innovation at its own mean.
                    let xr: Vec<f64> = naive.x[..3].to_vec();
                    let lr = naive.range(Block::Landmark(meas.id));
                    let xl: Vec<f64> = naive.x[lr].to_vec();
                    let y: Vec<f64> = (0..meas.z.len()).map(|i| {
                        meas.z[i] - (0..3).map(|j| meas.hr[(i, j)] * xr[j]).sum::<f64>()
                            - (0..xl.len()).map(|j| meas.hl[(i, j)] * xl[j]).sum::<f64>()
                    }).collect();
                    Observation::new(meas.id, y, meas.hr.clone(), meas.hl.clone(), meas.noise.clone()).unwrap()
                };
                naive.update(core::slice::from_ref(&nobs));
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
        let ids: Vec<LandmarkId> = seq.ids().collect();
        let meas: Vec<LinearMeas> = (0..m).map(|_| {
            let id = ids[rng.below(ids.len())];
            LinearMeas::random(&mut rng, &seq, id)
        }).collect();
        let obs: Vec<Observation> = meas.iter().map(|me| me.at(&blk)).collect();
        let rep = blk.update_block(&obs).unwrap();
        let mut seq_nis = 0.0;
        for me in &meas {
            seq_nis += seq.update(&me.at(&seq)).unwrap().step_nis;
        }
        // The stacked NIS equals the sum of the sequential (whitened) innovations' NIS.
        prop_assert!((rep.step_nis - seq_nis).abs() <= 1e-8 * seq_nis.max(1.0));
        let (a, b) = (blk.covariance(), seq.covariance());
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
    let p0: Mat<f64> = fast.covariance().to_owned();
    let inv = |m: MatRef<'_, f64>| m.llt(faer::Side::Lower).unwrap().inverse();
    let mut info = inv(p0.as_ref());
    let mut eta = &info * &x0;
    let ids: Vec<LandmarkId> = fast.ids().collect();
    let mut blk = fast.clone();
    let mut all = Vec::new();
    for t in 0..30 {
        let meas = LinearMeas::random(&mut rng, &fast, ids[t % ids.len()]);
        // Dense H row block for the batch.
        let m = meas.z.len();
        let mut h = Mat::<f64>::zeros(m, n);
        let lr = fast.block_range(Block::Landmark(meas.id)).unwrap();
        for i in 0..m {
            for j in 0..3 {
                h[(i, j)] = meas.hr[(i, j)];
            }
            for j in 0..lr.len() {
                h[(i, lr.start + j)] = meas.hl[(i, j)];
            }
        }
        let rinv = inv(meas.noise.as_ref());
        info = &info + h.transpose() * &rinv * &h;
        let z = Mat::from_fn(m, 1, |i, _| meas.z[i]);
        eta = &eta + h.transpose() * &rinv * &z;
        fast.update(&meas.at(&fast)).unwrap();
        all.push(meas);
    }
    let p_batch = inv(info.as_ref());
    let x_batch = &p_batch * &eta;
    let p = fast.covariance();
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
    let obs: Vec<Observation> = all.iter().map(|me| me.at(&blk)).collect();
    blk.update_block(&obs).unwrap();
    let pb = blk.covariance();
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
