//! The fast paths against the naive dense reference EKF, to 1e-9 relative, on random
//! problems: predict, sequential update (batches of one), stacked update, insertion and
//! marginalization.

mod common;
mod reference;

use common::{Rng, assert_close, assert_scalar_close, insert_both, pair, random_obs};
use proptest::prelude::*;
use reference::{RefObs, batch};
use vslam_ekf::{Block, BlockId};

const TOL: f64 = 1e-9;

/// One random operation applied to both filters.
fn step(
    rng: &mut Rng,
    fast: &mut vslam_ekf::Ekf,
    naive: &mut reference::NaiveEkf,
    op: u8,
    ctx: &str,
) {
    let r = fast.robot_dim();
    let ids: Vec<BlockId> = fast.blocks().map(|b| b.0).collect();
    match op % 5 {
        0 => {
            let mean: Vec<f64> = rng.vec(r, 3.0);
            let g = rng.jac(r, r);
            let q = rng.spd(r, 0.2, 0.0);
            fast.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
            naive.predict(&mean, g.as_ref(), q.as_ref());
        }
        1 | 2 if !ids.is_empty() => {
            // Sequential (op 1) or stacked (op 2) update of 1..4 observations, repeats allowed.
            let count = 1 + rng.below(4);
            let obs: Vec<RefObs> = (0..count)
                .map(|_| {
                    let id = ids[rng.below(ids.len())];
                    let d = fast.block_dim(id).unwrap();
                    let m = 1 + rng.below(3);
                    let mut obs = random_obs(rng, id, r, d, m);
                    // Sometimes taken from a past pose held in another block of the
                    // robot's dimension (a pose clone inserted as a block).
                    let clones: Vec<BlockId> = ids
                        .iter()
                        .copied()
                        .filter(|&c| c != id && fast.block_dim(c).unwrap() == r)
                        .collect();
                    if !clones.is_empty() && rng.below(2) == 0 {
                        obs.jacobians[0].0 = Block::Id(clones[rng.below(clones.len())]);
                    }
                    obs
                })
                .collect();
            if op % 5 == 1 {
                for o in &obs {
                    let one = batch(core::slice::from_ref(o));
                    let nis_fast = fast.nis(&one, 0).unwrap();
                    let joint_fast = fast.joint_nis(&one).unwrap();
                    let rep = fast.update(&one).unwrap();
                    let nis_naive = naive.update(core::slice::from_ref(o));
                    assert_scalar_close(rep.step_nis, nis_naive, 1e-8, &format!("{ctx}: step nis"));
                    assert_eq!(rep.step_dof, o.dim(), "{ctx}: step dof");
                    assert_scalar_close(nis_fast, nis_naive, 1e-8, &format!("{ctx}: nis()"));
                    assert_scalar_close(
                        joint_fast,
                        nis_naive,
                        1e-8,
                        &format!("{ctx}: joint_nis()"),
                    );
                }
            } else {
                let rep = fast.update(&batch(&obs)).unwrap();
                let nis_naive = naive.update(&obs);
                assert_scalar_close(rep.step_nis, nis_naive, 1e-8, &format!("{ctx}: block nis"));
                assert_eq!(rep.step_dof, obs.iter().map(RefObs::dim).sum::<usize>());
            }
        }
        3 if !ids.is_empty() && ids.len() > 2 => {
            let id = ids[rng.below(ids.len())];
            fast.marginalize(id).unwrap();
            naive.remove(id);
        }
        _ => {
            // Landmarks of 2–3 dimensions, and now and then one of the robot's (a past pose
            // held as a block, which observations may then be taken from).
            let d = if rng.below(3) == 0 {
                r
            } else {
                2 + rng.below(2)
            };
            insert_both(rng, fast, naive, d);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Random operation sequences, standard and Joseph form, compared after every step.
    #[test]
    fn random_sequences_agree_with_reference(
        seed in any::<u64>(),
        r in 2usize..5,
        n_init in 0usize..8,
        ops in proptest::collection::vec(any::<u8>(), 1..14),
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive) = pair(&mut rng, r, joseph);
        for _ in 0..n_init {
            let d = 2 + rng.below(2);
            insert_both(&mut rng, &mut fast, &mut naive, d);
        }
        assert_close(&fast, &naive, TOL, "after insertions");
        for (i, &op) in ops.iter().enumerate() {
            let ctx = format!("op {i} ({op})");
            step(&mut rng, &mut fast, &mut naive, op, &ctx);
            assert_close(&fast, &naive, TOL, &ctx);
        }
    }

    /// Larger states (up to 50 landmarks, past the kernels' tile sizes for the stacked update)
    /// with one stacked update of many observations: the tiled rank-k kernel against the reference.
    #[test]
    fn large_block_update_agrees(seed in any::<u64>(), n_lm in 10usize..50, m in 5usize..12, joseph in any::<bool>()) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive) = pair(&mut rng, 3, joseph);
        for _ in 0..n_lm {
            insert_both(&mut rng, &mut fast, &mut naive, 3);
        }
        let ids: Vec<BlockId> = fast.landmark_ids().collect();
        let obs: Vec<RefObs> = (0..m)
            .map(|_| {
                let id = ids[rng.below(ids.len())];
                random_obs(&mut rng, id, 3, 3, 2)
            })
            .collect();
        fast.update(&batch(&obs)).unwrap();
        naive.update(&obs);
        assert_close(&fast, &naive, TOL, "large block");
    }
}

/// Insertion past the capacity many times (geometric growth) and removals at the front,
/// middle and back.
#[test]
fn growth_and_removal_agree() {
    let mut rng = Rng(7);
    let (mut fast, mut naive) = pair(&mut rng, 3, false);
    let mut caps = vec![fast.capacity()];
    for _ in 0..40 {
        insert_both(&mut rng, &mut fast, &mut naive, 3);
        caps.push(fast.capacity());
    }
    caps.dedup();
    assert!(caps.len() > 3, "capacity grew only {caps:?}");
    assert_close(&fast, &naive, TOL, "after growth");
    let ids: Vec<BlockId> = fast.landmark_ids().collect();
    for id in [ids[0], ids[20], ids[39], ids[1]] {
        fast.marginalize(id).unwrap();
        naive.remove(id);
        assert_close(&fast, &naive, TOL, "after removal");
    }
    // Ids are never reused.
    let id = insert_both(&mut rng, &mut fast, &mut naive, 2);
    assert_eq!(id, BlockId(40));
    assert_close(&fast, &naive, TOL, "after re-insertion");
}
