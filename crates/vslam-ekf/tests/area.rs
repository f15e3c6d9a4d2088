//! The local filter of [`Ekf::open_area`] against the full filter: every operation the
//! pipeline makes — predict, plain, Joseph and iterated updates, updates with held
//! components, inflation, insertion from area blocks, pose clones, removal of area
//! blocks and of blocks added in the area — applied identically to both; after
//! [`Ekf::close_area`] the full filter's mean and covariance equal the full EKF's to 1e-9
//! relative, blocks outside the area included. Refusals leave the filter unchanged.

mod common;
mod reference;

use common::{Rng, assert_same_filter, correlated_map};
use faer::Mat;
use vslam_ekf::{Block, BlockId, Ekf, EkfError, Observations, UpdateOptions};

/// A linear observation of the robot and one landmark: z = Hr r + Hl l + noise, given
/// by its innovation at the state it was drawn at.
struct Linear {
    hr: Mat<f64>,
    hl: Mat<f64>,
    id: BlockId,
    y: [f64; 2],
}

/// Observations of `seen` (with the robot) with random Jacobians and innovations.
fn draw(rng: &mut Rng, seen: &[BlockId]) -> Vec<Linear> {
    seen.iter()
        .map(|&id| Linear {
            hr: rng.mat(2, 3, 1.0),
            hl: rng.mat(2, 3, 1.0),
            id,
            y: [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)],
        })
        .collect()
}

/// Pushes `lin` linearized at `at`, drawn at `x0`: the innovation y − H (at − x0).
fn push(out: &mut Observations, lin: &[Linear], x0: &Ekf, at: &Ekf) {
    let noise = Mat::<f64>::from_fn(2, 2, |a, b| if a == b { 0.01 } else { 0.0 });
    for o in lin {
        let dr: Vec<f64> = (0..3)
            .map(|i| at.robot_mean()[i] - x0.robot_mean()[i])
            .collect();
        let (l1, l0) = (at.block_mean(o.id).unwrap(), x0.block_mean(o.id).unwrap());
        let y: Vec<f64> = (0..2)
            .map(|r| {
                let hd: f64 = (0..3)
                    .map(|c| o.hr[(r, c)] * dr[c] + o.hl[(r, c)] * (l1[c] - l0[c]))
                    .sum();
                o.y[r] - hd
            })
            .collect();
        let blocks = [
            (Block::Robot, o.hr.as_ref()),
            (Block::Id(o.id), o.hl.as_ref()),
        ];
        out.push(&y, &blocks, noise.as_ref()).unwrap();
    }
}

fn observations(rng: &mut Rng, seen: &[BlockId]) -> Observations {
    let lin = draw(rng, seen);
    let mut obs = Observations::new();
    // At the state drawn at, the innovation is y itself.
    let noise = Mat::<f64>::from_fn(2, 2, |a, b| if a == b { 0.01 } else { 0.0 });
    for o in &lin {
        let blocks = [
            (Block::Robot, o.hr.as_ref()),
            (Block::Id(o.id), o.hl.as_ref()),
        ];
        obs.push(&o.y, &blocks, noise.as_ref()).unwrap();
    }
    obs
}

/// Applies `op` to both filters and checks that they agree on its result.
fn both<T: PartialEq + core::fmt::Debug>(
    full: &mut Ekf,
    local: &mut Ekf,
    mut op: impl FnMut(&mut Ekf) -> T,
) -> T {
    let a = op(full);
    let b = op(local);
    assert_eq!(a, b);
    a
}

/// The full filter's marginal of `blocks` equals the local filter's.
fn assert_marginals_agree(local: &Ekf, full: &Ekf, blocks: &[Block]) {
    let a = local.marginal_covariance(blocks).unwrap();
    let b = full.marginal_covariance(blocks).unwrap();
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let s = (b[(i, i)] * b[(j, j)]).sqrt();
            assert!((a[(i, j)] - b[(i, j)]).abs() <= 1e-10 * s, "({i},{j})");
        }
    }
}

/// Every operation of the pipeline, on a map of 40 correlated landmarks with two pose
/// clones, in an area of eight landmarks and the clones, over two areas in a row.
#[test]
fn every_operation_in_an_area_equals_the_full_filter_after_closing() {
    let mut rng = Rng(11);
    let (mut compressed, ids) = correlated_map(&mut rng, 40);
    let c1 = compressed.clone_block(Block::Robot, 0..3).unwrap();
    let c2 = compressed.clone_block(Block::Robot, 0..2).unwrap();
    let mut full = compressed.clone();
    let before = compressed.clone();
    let mut area_ids: Vec<BlockId> = ids[10..18].to_vec();
    area_ids.extend([c1, c2]);
    for round in 0..2 {
        let (mut local, area) = compressed.open_area(&area_ids).unwrap();
        assert_eq!(area.blocks().len(), area_ids.len());
        // The tracker takes the id the full filter would give its next block; the full
        // EKF skips it too, so that both give the same ids from here on.
        let skipped = full.clone_block(Block::Robot, 0..1).unwrap();
        full.marginalize(skipped).unwrap();
        assert_eq!(skipped, area.tracker());
        let mut clones = vec![];
        for t in 0..8 {
            let f = Mat::<f64>::identity(3, 3) + rng.mat(3, 3, 0.05);
            let q = Mat::<f64>::from_fn(3, 3, |a, b| if a == b { 1e-3 } else { 0.0 });
            let mean: Vec<f64> = full.robot_mean().iter().map(|x| x + 0.01).collect();
            both(&mut full, &mut local, |e| {
                e.predict(&mean, f.as_ref(), q.as_ref()).unwrap()
            });
            let landmarks: Vec<BlockId> = area_ids
                .iter()
                .copied()
                .filter(|&id| full.kind(id) == Ok(vslam_ekf::BlockKind::Landmark))
                .collect();
            let seen: Vec<BlockId> = (0..3)
                .map(|q| landmarks[(t * 3 + q) % landmarks.len()])
                .collect();
            let lin = draw(&mut rng, &seen);
            let mut obs = Observations::new();
            push(&mut obs, &lin, &full, &full);
            match t % 4 {
                0 => {
                    let a = full.update(&obs).unwrap();
                    let b = local.update(&obs).unwrap();
                    assert!((a.step_nis - b.step_nis).abs() <= 1e-9 * a.step_nis.max(1.0));
                }
                1 => {
                    let joseph = UpdateOptions {
                        joseph: true,
                        ..UpdateOptions::default()
                    };
                    for e in [&mut full, &mut local] {
                        let kept = e.options();
                        e.set_options(joseph);
                        e.update(&obs).unwrap();
                        e.set_options(kept);
                    }
                }
                2 => {
                    // A held robot component (the Schmidt update), then released.
                    for e in [&mut full, &mut local] {
                        let held = e.hold(Block::Robot, &[2]).unwrap();
                        e.update(&obs).unwrap();
                        e.release(held).unwrap();
                    }
                }
                _ => {
                    // The iterated update (its iterates relinearized).
                    for e in [&mut full, &mut local] {
                        let x0 = e.clone();
                        let r = e
                            .update_iterated(&obs, 3, |at, out| {
                                push(out, &lin, &x0, at);
                                true
                            })
                            .unwrap();
                        assert!(r.last.step_dof > 0);
                    }
                }
            }
            if t == 2 {
                let added = Mat::<f64>::from_fn(3, 3, |a, b| if a == b { 0.02 } else { 0.0 });
                both(&mut full, &mut local, |e| {
                    e.inflate(Block::Robot, added.as_ref()).unwrap()
                });
            }
            if t == 3 {
                // A landmark from the robot and an area landmark joins the area.
                let (jr, jl) = (rng.mat(3, 3, 1.0), rng.mat(3, 3, 0.5));
                let sources = [
                    (Block::Robot, jr.as_ref()),
                    (Block::Id(landmarks[0]), jl.as_ref()),
                ];
                let added = Mat::<f64>::from_fn(3, 3, |a, b| if a == b { 0.1 } else { 0.0 });
                let id = both(&mut full, &mut local, |e| {
                    e.insert_landmark(&[3.0, 2.0, 1.0], &[], &sources, added.as_ref())
                        .unwrap()
                });
                area_ids.push(id);
                let c = both(&mut full, &mut local, |e| {
                    e.clone_block(Block::Robot, 0..3).unwrap()
                });
                clones.push(c);
            }
            if t == 5 {
                // An area landmark, an old clone and one added in the area, removed.
                let gone = [
                    landmarks[1],
                    area_ids[area_ids.len() - 2 - round],
                    clones[0],
                ];
                for id in gone {
                    both(&mut full, &mut local, |e| e.marginalize(id).unwrap());
                    area_ids.retain(|&a| a != id);
                }
                clones.clear();
            }
            let mut blocks = vec![Block::Robot];
            blocks.extend(area_ids.iter().map(|&id| Block::Id(id)));
            assert_marginals_agree(&local, &full, &blocks);
        }
        // A block outside the area is read exactly without closing.
        let vslam_ekf::BlockEstimate { mean, cov } =
            area.passive_block(&compressed, &local, ids[30]).unwrap();
        let want = full.marginal_covariance(&[Block::Id(ids[30])]).unwrap();
        for i in 0..3 {
            let w = full.block_mean(ids[30]).unwrap()[i];
            assert!(
                (mean[i] - w).abs() <= 1e-9 * (1.0 + w.abs()),
                "passive mean {i}"
            );
            for j in 0..3 {
                let s = (want[(i, i)] * want[(j, j)]).sqrt();
                assert!(
                    (cov[(i, j)] - want[(i, j)]).abs() <= 1e-9 * s,
                    "passive P({i},{j})"
                );
            }
        }
        assert!(matches!(
            area.passive_block(&compressed, &local, area_ids[0]),
            Err(EkfError::DuplicateBlock(_))
        ));
        // Until it closes, the full filter has not moved.
        if round == 0 {
            assert_same_filter(&compressed, &before, 0.0, "before closing");
        }
        compressed.close_area(&local, &area).unwrap();
        assert_same_filter(&compressed, &full, 1e-9, &format!("after closing {round}"));
        // The area is spent: the filter changed since it opened.
        assert!(matches!(
            compressed.close_area(&local, &area),
            Err(EkfError::StaleArea)
        ));
    }
    // Blocks outside the area really moved (the comparison is not of unchanged blocks).
    let far = ids[35];
    let moved = (compressed.block_mean(far).unwrap()[0] - before.block_mean(far).unwrap()[0]).abs();
    assert!(moved > 1e-6, "outside block moved by {moved}");
}

#[test]
fn refusals_leave_the_filter_unchanged() {
    let mut rng = Rng(5);
    let (mut ekf, ids) = correlated_map(&mut rng, 20);
    assert!(matches!(
        ekf.open_area(&[ids[1], ids[2], ids[1]]),
        Err(EkfError::DuplicateBlock(id)) if id == ids[1]
    ));
    assert!(matches!(
        ekf.open_area(&[BlockId(999)]),
        Err(EkfError::UnknownBlock(_))
    ));
    let (mut local, area) = ekf.open_area(&ids[0..4]).unwrap();
    // An observation of a block outside the area is refused by the local filter.
    let outside = observations(&mut rng, &[ids[0], ids[12]]);
    assert!(matches!(local.update(&outside), Err(EkfError::UnknownBlock(id)) if id == ids[12]));
    local
        .update(&observations(&mut rng, &[ids[1], ids[3]]))
        .unwrap();
    let kept = ekf.clone();
    // Another area's local filter, or one that lost its tracker, is refused.
    let (other, _) = ekf.open_area(&ids[0..4]).unwrap();
    assert!(matches!(
        ekf.close_area(&other, &area),
        Err(EkfError::StaleArea)
    ));
    let mut broken = local.clone();
    broken.marginalize(area.tracker()).unwrap();
    assert!(matches!(
        ekf.close_area(&broken, &area),
        Err(EkfError::StaleArea)
    ));
    // A filter changed since the area opened refuses it.
    let mut changed = ekf.clone();
    changed.set_robot_mean(&[0.0, 0.0, 0.0]).unwrap();
    let changed_kept = changed.clone();
    assert!(matches!(
        changed.close_area(&local, &area),
        Err(EkfError::StaleArea)
    ));
    assert_same_filter(&changed, &changed_kept, 0.0, "a refused close");
    assert_same_filter(&ekf, &kept, 0.0, "refused closes");
    // The area is still good for its own filter.
    ekf.close_area(&local, &area).unwrap();
}
