//! Covariance invariants under random operation sequences: P stays exactly symmetric and
//! positive semi-definite, through predictions, sequential and stacked updates (standard
//! and Joseph), insertions and removals.

mod common;
mod reference;

use common::{Rng, assert_sym_psd, random_insert, random_obs};
use faer::{Mat, MatRef};
use proptest::prelude::*;
use vslam_ekf::{Block, Ekf, LandmarkId, UpdateOptions};

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn covariance_stays_symmetric_psd(
        seed in any::<u64>(),
        ops in proptest::collection::vec(0u8..6, 1..40),
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let r = 3;
        let x = rng.vec(r, 1.0);
        let p = rng.spd(r, 0.3, 0.0);
        let mut ekf = Ekf::new(&x, p.as_ref(), &[2]).unwrap().with_options(UpdateOptions { joseph });
        for (i, &op) in ops.iter().enumerate() {
            let ids: Vec<LandmarkId> = ekf.ids().collect();
            match op {
                0 => {
                    let mean = rng.vec(r, 2.0);
                    let g = rng.jac(r, r);
                    let q = rng.spd(r, 0.1, 0.0);
                    ekf.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
                }
                1 | 2 if !ids.is_empty() => {
                    let count = if op == 1 { 1 } else { 1 + rng.below(12) };
                    let obs: Vec<_> = (0..count).map(|_| {
                        let id = ids[rng.below(ids.len())];
                        let d = ekf.landmark_dim(id).unwrap();
                        random_obs(&mut rng, id, r, d, 2)
                    }).collect();
                    ekf.update_block(&obs).unwrap();
                }
                3 if ids.len() > 1 => {
                    ekf.remove_landmark(ids[rng.below(ids.len())]).unwrap();
                }
                _ if ids.len() < 50 => {
                    let d = 2 + rng.below(2);
                    let (mean, angles, sources, added) = random_insert(&mut rng, &ekf, d);
                    let srcs: Vec<(Block, MatRef<'_, f64>)> = sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
                    ekf.insert_landmark(&mean, &angles, &srcs, added.as_ref()).unwrap();
                }
                _ => {}
            }
            assert_sym_psd(ekf.covariance(), 1e-9, &format!("op {i} ({op})"));
        }
    }
}

/// Many updates of the same landmark with tiny noise (a badly conditioned gain): P stays
/// symmetric PSD and the observed directions' variance collapses without going negative.
#[test]
fn repeated_confident_updates_stay_psd() {
    for joseph in [false, true] {
        let mut rng = Rng(5);
        let mut ekf = Ekf::new(&[0.0, 0.0, 0.0], Mat::<f64>::identity(3, 3).as_ref(), &[2])
            .unwrap()
            .with_options(UpdateOptions { joseph });
        let mut ids = Vec::new();
        for _ in 0..10 {
            let (mean, angles, sources, added) = random_insert(&mut rng, &ekf, 3);
            let srcs: Vec<(Block, MatRef<'_, f64>)> =
                sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
            ids.push(
                ekf.insert_landmark(&mean, &angles, &srcs, added.as_ref())
                    .unwrap(),
            );
        }
        for t in 0..200 {
            let mut o = random_obs(&mut rng, ids[t % 3], 3, 3, 2);
            o.noise = Mat::from_fn(2, 2, |i, j| if i == j { 1e-10 } else { 0.0 });
            ekf.update(&o).unwrap();
        }
        assert_sym_psd(ekf.covariance(), 1e-9, "confident updates");
    }
}
