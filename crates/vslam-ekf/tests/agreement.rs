//! The fast paths against the naive dense reference EKF, to 1e-9 relative, on random
//! problems: predict, sequential update, block update, insertion and removal.

mod common;
mod reference;

use common::{Rng, assert_close, insert_both, pair, random_obs};
use proptest::prelude::*;
use vslam_ekf::{Block, LandmarkId};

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
    let ids: Vec<LandmarkId> = fast.ids().collect();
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
            let obs: Vec<_> = (0..count)
                .map(|_| {
                    let id = ids[rng.below(ids.len())];
                    let d = fast.landmark_dim(id).unwrap();
                    let m = 1 + rng.below(3);
                    let obs = random_obs(rng, id, r, d, m);
                    // Sometimes taken from a past pose held in another block of the
                    // robot's dimension (a clone).
                    let clones: Vec<LandmarkId> = ids
                        .iter()
                        .copied()
                        .filter(|&c| c != id && fast.landmark_dim(c).unwrap() == r)
                        .collect();
                    if !clones.is_empty() && rng.below(2) == 0 {
                        obs.from_pose_block(Block::Landmark(clones[rng.below(clones.len())]))
                    } else {
                        obs
                    }
                })
                .collect();
            if op % 5 == 1 {
                for o in &obs {
                    let nis_fast = fast.nis(o).unwrap();
                    let rep = fast.update(o).unwrap();
                    let nis_naive = naive.update(core::slice::from_ref(o));
                    assert!(
                        (rep.step_nis - nis_naive).abs() <= 1e-8 * nis_naive.max(1.0),
                        "{ctx}: step nis"
                    );
                    assert!(
                        (rep.nis[0] - nis_naive).abs() <= 1e-8 * nis_naive.max(1.0),
                        "{ctx}: nis"
                    );
                    assert!(
                        (nis_fast - nis_naive).abs() <= 1e-8 * nis_naive.max(1.0),
                        "{ctx}: nis()"
                    );
                }
            } else {
                let rep = fast.update_block(&obs).unwrap();
                let nis_naive = naive.update(&obs);
                assert!(
                    (rep.step_nis - nis_naive).abs() <= 1e-8 * nis_naive.max(1.0),
                    "{ctx}: block nis"
                );
                assert_eq!(rep.nis.len(), obs.len());
            }
        }
        3 if !ids.is_empty() && ids.len() > 2 => {
            let id = ids[rng.below(ids.len())];
            fast.remove_landmark(id).unwrap();
            naive.remove(id);
        }
        _ => {
            // Landmarks of 2–3 dimensions, and now and then one of the robot's (a clone).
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
        let ids: Vec<LandmarkId> = fast.ids().collect();
        let obs: Vec<_> = (0..m)
            .map(|_| {
                let id = ids[rng.below(ids.len())];
                random_obs(&mut rng, id, 3, 3, 2)
            })
            .collect();
        fast.update_block(&obs).unwrap();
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
    let ids: Vec<LandmarkId> = fast.ids().collect();
    for id in [ids[0], ids[20], ids[39], ids[1]] {
        fast.remove_landmark(id).unwrap();
        naive.remove(id);
        assert_close(&fast, &naive, TOL, "after removal");
    }
    // Ids are never reused.
    let id = insert_both(&mut rng, &mut fast, &mut naive, 2);
    assert_eq!(id, LandmarkId(40));
    assert_close(&fast, &naive, TOL, "after re-insertion");
}
