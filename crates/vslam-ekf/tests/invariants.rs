//! Covariance invariants under random operation sequences: P stays exactly symmetric and
//! positive semi-definite, through predictions, sequential and stacked updates (standard
//! and Joseph) over any blocks, insertions, clones, inflations and marginalizations.

mod common;
mod reference;

use common::{Rng, assert_sym_psd, random_insert, random_obs, random_obs_over};
use faer::{Mat, MatRef};
use proptest::prelude::*;
use reference::{RefObs, batch};
use vslam_ekf::{Block, BlockId, BlockKind, Ekf, EkfError, UpdateOptions};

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
        let mut ekf = Ekf::new(&x, p.as_ref(), &[2]).unwrap().with_options(UpdateOptions { joseph, ..Default::default() });
        for (i, &op) in ops.iter().enumerate() {
            let ids: Vec<BlockId> = ekf.blocks().map(|b| b.0).collect();
            match op {
                0 => {
                    let mean = rng.vec(r, 2.0);
                    let g = rng.jac(r, r);
                    let q = rng.spd(r, 0.1, 0.0);
                    ekf.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
                }
                1 | 2 if !ids.is_empty() => {
                    let count = if op == 1 { 1 } else { 1 + rng.below(12) };
                    let obs: Vec<RefObs> = (0..count).map(|_| {
                        let id = ids[rng.below(ids.len())];
                        let d = ekf.block_dim(id).unwrap();
                        random_obs(&mut rng, id, r, d, 2)
                    }).collect();
                    ekf.update(&batch(&obs)).unwrap();
                }
                3 if ids.len() > 1 => {
                    ekf.marginalize(ids[rng.below(ids.len())]).unwrap();
                }
                _ if ids.len() < 50 => {
                    let d = 2 + rng.below(2);
                    let (mean, angles, sources, added) = random_insert(&mut rng, &ekf, d);
                    let srcs: Vec<(Block, MatRef<'_, f64>)> = sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
                    ekf.insert_landmark(&mean, &angles, &srcs, added.as_ref()).unwrap();
                }
                _ => {}
            }
            assert_sym_psd(ekf.covariance().to_mat().as_ref(), 1e-9, &format!("op {i} ({op})"));
        }
    }
}

/// Many updates of the same landmarks with tiny noise (a badly conditioned gain): each is
/// either accepted, leaving P symmetric PSD with the observed directions' variance
/// collapsing without going negative, or — when one update would shrink a variance
/// further than f64 resolves — refused with the filter unchanged. With noise 1e-10 on
/// unit variances the first update of each landmark is refused; with 1e-3, all are
/// accepted.
#[test]
fn repeated_confident_updates_stay_psd() {
    for (noise, all_accepted) in [(1e-10, false), (1e-3, true)] {
        for joseph in [false, true] {
            let mut rng = Rng(5);
            let mut ekf = Ekf::new(&[0.0, 0.0, 0.0], Mat::<f64>::identity(3, 3).as_ref(), &[2])
                .unwrap()
                .with_options(UpdateOptions {
                    joseph,
                    ..Default::default()
                });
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
            let mut accepted = 0;
            for t in 0..200 {
                let mut o = random_obs(&mut rng, ids[t % 3], 3, 3, 2);
                o.noise = Mat::from_fn(2, 2, |i, j| if i == j { noise } else { 0.0 });
                let before = ekf.clone();
                match ekf.update(&batch(&[o])) {
                    Ok(_) => accepted += 1,
                    Err(EkfError::PrecisionLoss { .. }) => {
                        assert_eq!(
                            ekf.covariance().to_mat().as_ref(),
                            before.covariance().to_mat().as_ref()
                        );
                        assert_eq!(ekf.mean(), before.mean());
                    }
                    Err(e) => panic!("{e}"),
                }
                assert_sym_psd(
                    ekf.covariance().to_mat().as_ref(),
                    1e-9,
                    "confident updates",
                );
            }
            assert_eq!(
                accepted == 200,
                all_accepted,
                "noise {noise}: {accepted} accepted"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// The same with pose clones (which make P singular: a clone is fully correlated with
    /// its source), inflations, and observations over one to three blocks of any kind.
    #[test]
    fn covariance_stays_symmetric_psd_with_clones(
        seed in any::<u64>(),
        ops in proptest::collection::vec(0u8..9, 1..40),
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let r = 3;
        let x = rng.vec(r, 1.0);
        let p = rng.spd(r, 0.3, 0.0);
        let mut ekf = Ekf::new(&x, p.as_ref(), &[2]).unwrap().with_options(UpdateOptions { joseph, ..Default::default() });
        for (i, &op) in ops.iter().enumerate() {
            let all: Vec<Block> = core::iter::once(Block::Robot)
                .chain(ekf.blocks().map(|b| Block::Id(b.0)))
                .collect();
            match op {
                0 => {
                    let mean = rng.vec(r, 2.0);
                    let g = rng.jac(r, r);
                    let q = rng.spd(r, 0.1, 0.0);
                    ekf.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
                }
                1 | 2 => {
                    // 1..8 observations, each over 1..3 distinct blocks.
                    let count = if op == 1 { 1 } else { 1 + rng.below(8) };
                    let obs: Vec<RefObs> = (0..count).map(|_| {
                        let mut blocks: Vec<(Block, usize)> = Vec::new();
                        for _ in 0..1 + rng.below(3) {
                            let b = all[rng.below(all.len())];
                            if blocks.iter().all(|(c, _)| *c != b) {
                                blocks.push((b, ekf.block_dim(b).unwrap()));
                            }
                        }
                        let m = 1 + rng.below(3);
                        random_obs_over(&mut rng, &blocks, m)
                    }).collect();
                    ekf.update(&batch(&obs)).unwrap();
                }
                3 if all.len() > 2 => {
                    let b = all[1 + rng.below(all.len() - 1)];
                    let Block::Id(id) = b else { unreachable!() };
                    ekf.marginalize(id).unwrap();
                }
                4 if all.len() < 30 => {
                    // A clone of the whole robot or of a part of any block.
                    let b = all[rng.below(all.len())];
                    let d = ekf.block_dim(b).unwrap();
                    let start = if b == Block::Robot && rng.below(2) == 0 { 0 } else { rng.below(d) };
                    let end = start + 1 + rng.below(d - start);
                    let c = ekf.clone_block(b, start..end).unwrap();
                    assert_eq!(ekf.kind(c), Ok(BlockKind::Clone));
                }
                5 => {
                    let b = all[rng.below(all.len())];
                    let d = ekf.block_dim(b).unwrap();
                    let added = rng.spd(d, 0.2, 0.0);
                    ekf.inflate(b, added.as_ref()).unwrap();
                }
                _ if all.len() < 30 => {
                    let d = 2 + rng.below(2);
                    let (mean, angles, sources, added) = random_insert(&mut rng, &ekf, d);
                    let srcs: Vec<(Block, MatRef<'_, f64>)> = sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
                    ekf.insert_landmark(&mean, &angles, &srcs, added.as_ref()).unwrap();
                }
                _ => {}
            }
            assert_sym_psd(ekf.covariance().to_mat().as_ref(), 1e-9, &format!("op {i} ({op})"));
        }
    }
}
