//! Observations over any list of blocks, pose clones, inflation and the read-only
//! measurement calls against the naive dense reference EKF: states to 1e-9 relative, NIS
//! to 1e-8, and `innovation_covariance`, `joint_nis`, `nis` and `marginal_covariance`
//! also against the dense formulas evaluated on the filter's own covariance. Clones are
//! checked to be bit-for-bit copies of their source right after cloning.

mod common;
mod reference;

use common::{
    Rng, assert_close, assert_mat_bits, assert_mat_close, assert_scalar_close, clone_both,
    insert_both, pair, random_obs_over,
};
use faer::{Mat, MatRef};
use proptest::prelude::*;
use reference::{NaiveEkf, RefObs, batch, inverse, selection};
use vslam_ekf::{Block, BlockId, BlockKind, Ekf};

/// States against the reference (as in agreement.rs).
const TOL: f64 = 1e-9;
/// NIS against the reference (as in agreement.rs).
const NIS_TOL: f64 = 1e-8;
/// S against H P Hᵀ + R on the filter's own P (only the summation order differs).
const DENSE_TOL: f64 = 1e-12;
/// NIS against yᵀ S⁻¹ y on the filter's own P (S⁻¹ by explicit inverse).
const DENSE_NIS_TOL: f64 = 1e-10;

/// The blocks of a test problem besides the robot.
#[derive(Debug, Clone)]
struct Setup {
    /// Landmarks; the first one is 3-D.
    lms: Vec<BlockId>,
    /// A clone of the whole robot (a past pose).
    pose: BlockId,
    /// A clone of components 1..3 of the first landmark.
    part: BlockId,
}

/// Both filters with an r-dimensional robot (last component an angle), `n_lm` ≥ 2
/// landmarks, a clone of the robot and a clone of part of the first landmark, after a
/// prediction (so that the clones and their sources differ from then on).
fn setup(rng: &mut Rng, r: usize, n_lm: usize, joseph: bool) -> (Ekf, NaiveEkf, Setup) {
    let (mut fast, mut naive) = pair(rng, r, joseph);
    let mut lms = vec![insert_both(rng, &mut fast, &mut naive, 3)];
    for _ in 1..n_lm {
        let d = 2 + rng.below(2);
        lms.push(insert_both(rng, &mut fast, &mut naive, d));
    }
    let pose = clone_both(&mut fast, &mut naive, Block::Robot, 0..r);
    let part = clone_both(&mut fast, &mut naive, Block::Id(lms[0]), 1..3);
    predict_both(rng, &mut fast, &mut naive);
    assert_close(&fast, &naive, TOL, "setup");
    (fast, naive, Setup { lms, pose, part })
}

fn predict_both(rng: &mut Rng, fast: &mut Ekf, naive: &mut NaiveEkf) {
    let r = fast.robot_dim();
    let mean = rng.vec(r, 3.0);
    let g = rng.jac(r, r);
    let q = rng.spd(r, 0.2, 0.01);
    fast.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
    naive.predict(&mean, g.as_ref(), q.as_ref());
}

/// The observation shapes: over 1, 2 and 3 blocks.
const SHAPES: [&str; 5] = [
    "robot",
    "robot + landmark",
    "robot + clone + landmark",
    "two landmarks",
    "part clone + landmark",
];

/// A random observation of shape `shape`, its blocks listed in a random order.
fn shaped_obs(rng: &mut Rng, fast: &Ekf, s: &Setup, shape: usize) -> RefObs {
    let lm = |rng: &mut Rng| Block::Id(s.lms[rng.below(s.lms.len())]);
    let mut blocks = match shape {
        0 => vec![Block::Robot],
        1 => vec![Block::Robot, lm(rng)],
        2 => vec![Block::Robot, Block::Id(s.pose), lm(rng)],
        3 => {
            let a = rng.below(s.lms.len());
            let b = (a + 1 + rng.below(s.lms.len() - 1)) % s.lms.len();
            vec![Block::Id(s.lms[a]), Block::Id(s.lms[b])]
        }
        _ => vec![Block::Id(s.part), lm(rng)],
    };
    if rng.below(2) == 0 {
        blocks.reverse();
    }
    let dims: Vec<(Block, usize)> = blocks
        .iter()
        .map(|&b| (b, fast.block_dim(b).unwrap()))
        .collect();
    let m = 1 + rng.below(3);
    random_obs_over(rng, &dims, m)
}

/// `innovation_covariance`, `joint_nis` and `nis(i)` of `obs` against the dense formulas on
/// the filter's own P (H from the reference, whose layout `assert_close` has checked is the
/// same), and against the reference.
fn check_reads(fast: &Ekf, naive: &NaiveEkf, obs: &[RefObs], ctx: &str) {
    let b = batch(obs);
    let p = fast.covariance().to_mat();
    let p = p.as_ref();
    let (h, y, rr) = naive.stack(obs);
    let s_dense = &h * p * h.transpose() + &rr;
    let s = fast.innovation_covariance(&b).unwrap();
    assert_mat_close(
        s.as_ref(),
        s_dense.as_ref(),
        DENSE_TOL,
        &format!("{ctx}: S"),
    );
    assert_mat_close(
        s.as_ref(),
        naive.innovation_covariance(obs).as_ref(),
        TOL,
        &format!("{ctx}: S against the reference"),
    );
    assert_mat_bits(s.as_ref(), s.transpose(), &format!("{ctx}: S symmetric"));
    let quad = |s: MatRef<'_, f64>, y: &[f64]| {
        let ym = Mat::from_fn(y.len(), 1, |i, _| y[i]);
        (ym.transpose() * inverse(s) * &ym)[(0, 0)]
    };
    let joint = fast.joint_nis(&b).unwrap();
    assert_scalar_close(
        joint,
        quad(s_dense.as_ref(), &y),
        DENSE_NIS_TOL,
        &format!("{ctx}: joint NIS"),
    );
    assert_scalar_close(
        joint,
        naive.joint_nis(obs),
        NIS_TOL,
        &format!("{ctx}: joint NIS against the reference"),
    );
    for (i, o) in obs.iter().enumerate() {
        let hi = naive.dense_h(o);
        let si = &hi * p * hi.transpose() + &o.noise;
        let nis = fast.nis(&b, i).unwrap();
        assert_scalar_close(
            nis,
            quad(si.as_ref(), &o.innovation),
            DENSE_NIS_TOL,
            &format!("{ctx}: nis({i})"),
        );
        assert_scalar_close(
            nis,
            naive.nis(o),
            NIS_TOL,
            &format!("{ctx}: nis({i}) against the reference"),
        );
        // Observation i's own S is the diagonal block of the joint S.
        let rows = b.rows(i);
        let own = fast
            .innovation_covariance(&batch(core::slice::from_ref(o)))
            .unwrap();
        assert_mat_close(
            own.as_ref(),
            s.as_ref()
                .submatrix(rows.start, rows.start, rows.len(), rows.len()),
            DENSE_TOL,
            &format!("{ctx}: S({i}, {i})"),
        );
    }
}

/// The sequential update (batches of one) of `obs` in both filters, NIS checked.
fn sequential_both(fast: &mut Ekf, naive: &mut NaiveEkf, obs: &[RefObs], ctx: &str) {
    for (i, o) in obs.iter().enumerate() {
        let one = batch(core::slice::from_ref(o));
        let nis = fast.nis(&one, 0).unwrap();
        let rep = fast.update(&one).unwrap();
        let want = naive.update(core::slice::from_ref(o));
        assert_scalar_close(rep.step_nis, want, NIS_TOL, &format!("{ctx}: step NIS {i}"));
        assert_scalar_close(nis, want, NIS_TOL, &format!("{ctx}: nis {i}"));
        assert_eq!(rep.step_dof, o.dim());
    }
}

/// The stacked update of `obs` in both filters, NIS checked.
fn stacked_both(fast: &mut Ekf, naive: &mut NaiveEkf, obs: &[RefObs], ctx: &str) {
    let b = batch(obs);
    let joint = fast.joint_nis(&b).unwrap();
    let rep = fast.update(&b).unwrap();
    let want = naive.update(obs);
    assert_scalar_close(rep.step_nis, want, NIS_TOL, &format!("{ctx}: step NIS"));
    assert_scalar_close(
        rep.step_nis,
        joint,
        DENSE_NIS_TOL,
        &format!("{ctx}: step NIS against joint_nis"),
    );
    assert_eq!(rep.step_dof, obs.iter().map(RefObs::dim).sum::<usize>());
}

/// Asserts that block `clone` is a bit-for-bit copy of the state components `src` (in a
/// filter whose other blocks are those of `before`, unchanged), mean and covariance: its
/// rows and columns against every old component, its corner, and its cross-covariance with
/// its source.
fn assert_exact_clone(fast: &Ekf, before: &Ekf, clone: BlockId, src: core::ops::Range<usize>) {
    let n = before.dim();
    let c = fast.block_range(clone).unwrap();
    assert_eq!(c, n..n + src.len());
    assert_eq!(fast.dim(), n + src.len());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&fast.mean()[..n]), bits(before.mean()), "old mean");
    assert_eq!(
        bits(fast.block_mean(clone).unwrap()),
        bits(&fast.mean()[src.clone()])
    );
    let p = fast.covariance().to_mat();
    let p = p.as_ref();
    assert_mat_bits(
        p.submatrix(0, 0, n, n),
        before.covariance().to_mat().as_ref(),
        "old covariance",
    );
    let d = src.len();
    // Rows and columns against every old component (which include the source itself).
    assert_mat_bits(
        p.submatrix(c.start, 0, d, n),
        p.submatrix(src.start, 0, d, n),
        "clone rows",
    );
    assert_mat_bits(
        p.submatrix(0, c.start, n, d),
        p.submatrix(0, src.start, n, d),
        "clone columns",
    );
    // Its corner equals the source's block.
    assert_mat_bits(
        p.submatrix(c.start, c.start, d, d),
        p.submatrix(src.start, src.start, d, d),
        "clone corner",
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Observations over 1, 2 and 3 blocks (the robot alone; robot + landmark;
    /// robot + clone + landmark; two landmarks without the robot; a part-of-a-landmark
    /// clone + landmark), blocks listed in either order: the reads before each update,
    /// then sequential updates of each shape alone and a stacked update of all shapes
    /// (with repeats), standard and Joseph, against the reference.
    #[test]
    fn observations_over_any_blocks_agree(
        seed in any::<u64>(),
        r in 2usize..5,
        n_lm in 2usize..6,
        rounds in 1usize..4,
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive, s) = setup(&mut rng, r, n_lm, joseph);
        for round in 0..rounds {
            for (shape, name) in SHAPES.iter().enumerate() {
                let ctx = format!("round {round}, {name}, sequential");
                let o = shaped_obs(&mut rng, &fast, &s, shape);
                check_reads(&fast, &naive, core::slice::from_ref(&o), &ctx);
                sequential_both(&mut fast, &mut naive, core::slice::from_ref(&o), &ctx);
                assert_close(&fast, &naive, TOL, &ctx);
            }
            // Every shape at least once, and some more, in one batch.
            let mut obs: Vec<RefObs> = (0..SHAPES.len())
                .map(|shape| shaped_obs(&mut rng, &fast, &s, shape))
                .collect();
            for _ in 0..rng.below(4) {
                let shape = rng.below(SHAPES.len());
                obs.insert(rng.below(obs.len() + 1), shaped_obs(&mut rng, &fast, &s, shape));
            }
            let ctx = format!("round {round}, stacked");
            check_reads(&fast, &naive, &obs, &ctx);
            stacked_both(&mut fast, &mut naive, &obs, &ctx);
            assert_close(&fast, &naive, TOL, &ctx);
            // The same kind of batch applied one observation at a time.
            let obs: Vec<RefObs> = (0..SHAPES.len())
                .map(|shape| shaped_obs(&mut rng, &fast, &s, shape))
                .collect();
            let ctx = format!("round {round}, batch applied sequentially");
            sequential_both(&mut fast, &mut naive, &obs, &ctx);
            assert_close(&fast, &naive, TOL, &ctx);
            predict_both(&mut rng, &mut fast, &mut naive);
            assert_close(&fast, &naive, TOL, &format!("round {round}, predict"));
        }
    }

    /// `clone_block` of the robot, of part of a landmark and of part of a clone: right
    /// after cloning, the clone is a bit-for-bit copy of its source (mean, covariance,
    /// every cross-covariance) and the rest is untouched; the reference (augmentation with
    /// a selection Jacobian and zero added covariance) agrees; cloning and marginalizing
    /// at once is a bit-for-bit no-op. Then updates through the clones, predictions and
    /// marginalization of the clones agree with the reference.
    #[test]
    fn clones_are_exact_copies_and_agree(
        seed in any::<u64>(),
        r in 2usize..5,
        n_lm in 2usize..6,
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive, s) = setup(&mut rng, r, n_lm, joseph);
        // A general P first: updates over all shapes.
        let obs: Vec<RefObs> = (0..SHAPES.len()).map(|k| shaped_obs(&mut rng, &fast, &s, k)).collect();
        stacked_both(&mut fast, &mut naive, &obs, "warm-up");
        let lm = s.lms[0];
        let lm_at = fast.block_range(lm).unwrap().start;
        let pose_at = fast.block_range(s.pose).unwrap().start;
        let mut clones = Vec::new();
        for (source, comps, abs) in [
            (Block::Robot, 0..r, 0..r),
            (Block::Robot, r - 1..r, r - 1..r),
            (Block::Id(lm), 1..3, lm_at + 1..lm_at + 3),
            (Block::Id(s.pose), 0..2, pose_at..pose_at + 2),
        ] {
            let ctx = format!("clone of {source} {comps:?}");
            let before = fast.clone();
            let naive_before = naive.clone();
            let c = clone_both(&mut fast, &mut naive, source, comps.clone());
            assert_exact_clone(&fast, &before, c, abs.clone());
            // The angles are the source's within the range.
            let want: Vec<usize> = fast.block_angles(source).unwrap().iter()
                .filter(|a| comps.contains(a)).map(|a| a - comps.start).collect();
            prop_assert_eq!(fast.block_angles(c).unwrap(), &want[..]);
            // The reference's clone is an exact copy too, and equals the filter's.
            let n = naive_before.dim();
            let d = comps.len();
            for i in 0..d {
                prop_assert_eq!(naive.x[n + i], naive.x[abs.start + i]);
                for j in 0..n + d {
                    let src_j = if j >= n { abs.start + j - n } else { j };
                    prop_assert_eq!(naive.p[(n + i, j)], naive.p[(abs.start + i, src_j)]);
                    prop_assert_eq!(naive.p[(j, n + i)], naive.p[(src_j, abs.start + i)]);
                }
            }
            assert_close(&fast, &naive, TOL, &ctx);
            // Clone and marginalize at once: nothing changed.
            let mut again = before.clone();
            let c2 = again.clone_block(source, comps.clone()).unwrap();
            again.marginalize(c2).unwrap();
            assert_mat_bits(again.covariance().to_mat().as_ref(), before.covariance().to_mat().as_ref(), &ctx);
            prop_assert_eq!(again.mean(), before.mean());
            prop_assert_eq!(again.blocks().collect::<Vec<_>>(), before.blocks().collect::<Vec<_>>());
            clones.push((c, d));
        }
        prop_assert_eq!(fast.num_clones(), 2 + clones.len());
        // Updates through the new clones (each with a landmark, the robot sometimes), a
        // prediction (which moves the robot, not its clones), and updates again.
        for step in 0..3 {
            let obs: Vec<RefObs> = clones.iter().map(|&(c, d)| {
                let l = s.lms[rng.below(s.lms.len())];
                let mut blocks = vec![(Block::Id(c), d), (Block::Id(l), fast.block_dim(l).unwrap())];
                if rng.below(2) == 0 {
                    blocks.insert(rng.below(3), (Block::Robot, r));
                }
                let m = 1 + rng.below(3);
                random_obs_over(&mut rng, &blocks, m)
            }).collect();
            let ctx = format!("step {step}");
            check_reads(&fast, &naive, &obs, &ctx);
            if step == 1 {
                sequential_both(&mut fast, &mut naive, &obs, &ctx);
            } else {
                stacked_both(&mut fast, &mut naive, &obs, &ctx);
            }
            assert_close(&fast, &naive, TOL, &ctx);
            predict_both(&mut rng, &mut fast, &mut naive);
            assert_close(&fast, &naive, TOL, &format!("{ctx}: predict"));
        }
        // Marginalize the clones (in a shuffled order) and the older pose clone.
        let mut ids: Vec<BlockId> = clones.iter().map(|c| c.0).chain([s.pose, s.part]).collect();
        let k = rng.below(ids.len());
        ids.rotate_left(k);
        for id in ids {
            fast.marginalize(id).unwrap();
            naive.remove(id);
            assert_close(&fast, &naive, TOL, &format!("marginalize {id}"));
        }
        prop_assert_eq!((fast.num_clones(), fast.num_landmarks()), (0, n_lm));
        // And the filter goes on.
        // (Shapes without the marginalized clones.)
        let obs: Vec<RefObs> = [0, 1, 3].into_iter().map(|k| shaped_obs(&mut rng, &fast, &s, k)).collect();
        stacked_both(&mut fast, &mut naive, &obs, "after marginalization");
        assert_close(&fast, &naive, TOL, "after marginalization");
    }

    /// `inflate` of the robot, a landmark and a clone: P_bb becomes exactly P_bb + added
    /// (for an exactly symmetric `added`), every other entry and the mean stay bit-for-bit;
    /// the reference (P + Eᵀ added E) agrees, also through later updates.
    #[test]
    fn inflate_agrees_with_reference(
        seed in any::<u64>(),
        r in 2usize..5,
        n_lm in 2usize..6,
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive, s) = setup(&mut rng, r, n_lm, joseph);
        for (k, block) in [Block::Robot, Block::Id(s.lms[1]), Block::Id(s.pose), Block::Id(s.part)].into_iter().enumerate() {
            let ctx = format!("inflate {block}");
            let d = fast.block_dim(block).unwrap();
            // A positive definite one, or a singular one (rank 1).
            let added = if k % 2 == 0 {
                rng.spd(d, 0.5, 0.01)
            } else {
                let v = rng.vec(d, 1.0);
                Mat::from_fn(d, d, |i, j| v[i] * v[j])
            };
            let before = fast.clone();
            fast.inflate(block, added.as_ref()).unwrap();
            naive.inflate(block, added.as_ref());
            let rg = fast.block_range(block).unwrap();
            let (p, p0) = (fast.covariance().to_mat(), before.covariance().to_mat());
    let (p, p0) = (p.as_ref(), p0.as_ref());
            for j in 0..fast.dim() {
                for i in 0..fast.dim() {
                    let want = if rg.contains(&i) && rg.contains(&j) {
                        p0[(i, j)] + added[(i - rg.start, j - rg.start)]
                    } else {
                        p0[(i, j)]
                    };
                    prop_assert_eq!(p[(i, j)].to_bits(), want.to_bits(), "{} ({}, {})", ctx, i, j);
                }
            }
            prop_assert_eq!(fast.mean(), before.mean());
            assert_close(&fast, &naive, TOL, &ctx);
            let obs: Vec<RefObs> = (0..SHAPES.len()).map(|k| shaped_obs(&mut rng, &fast, &s, k)).collect();
            check_reads(&fast, &naive, &obs, &ctx);
            stacked_both(&mut fast, &mut naive, &obs, &ctx);
            assert_close(&fast, &naive, TOL, &format!("{ctx}, then update"));
        }
    }

    /// `marginal_covariance` of random lists of blocks (any kinds, any order, repeats
    /// allowed) is exactly the dense selection E P Eᵀ of the filter's covariance, and
    /// agrees with the reference's.
    #[test]
    fn marginal_covariance_is_the_dense_selection(
        seed in any::<u64>(),
        r in 2usize..5,
        n_lm in 2usize..6,
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive, s) = setup(&mut rng, r, n_lm, joseph);
        let obs: Vec<RefObs> = (0..SHAPES.len()).map(|k| shaped_obs(&mut rng, &fast, &s, k)).collect();
        stacked_both(&mut fast, &mut naive, &obs, "warm-up");
        let all: Vec<Block> = core::iter::once(Block::Robot)
            .chain(fast.blocks().map(|b| Block::Id(b.0)))
            .collect();
        for _ in 0..10 {
            let blocks: Vec<Block> = (0..1 + rng.below(5)).map(|_| all[rng.below(all.len())]).collect();
            let m = fast.marginal_covariance(&blocks).unwrap();
            let e = selection(&naive.indices(&blocks), fast.dim());
            let dense = &e * fast.covariance().to_mat().as_ref() * e.transpose();
            prop_assert_eq!(m.as_ref(), dense.as_ref(), "{:?}", blocks);
            assert_mat_bits(m.as_ref(), m.transpose(), "symmetric");
            assert_mat_close(m.as_ref(), naive.marginal_covariance(&blocks).as_ref(), TOL, "reference");
            // Its blocks are the covariance blocks.
            let (a, b) = (blocks[0], blocks[blocks.len() - 1]);
            let (da, db) = (fast.block_dim(a).unwrap(), fast.block_dim(b).unwrap());
            let at_b = m.nrows() - db;
            assert_mat_bits(
                m.as_ref().submatrix(0, at_b, da, db),
                fast.cov_block(a, b).unwrap().as_ref(),
                "cov_block",
            );
        }
        prop_assert_eq!(fast.marginal_covariance(&[]).unwrap().nrows(), 0);
    }

    /// Random operation sequences over every kind of block: predictions, sequential and
    /// stacked updates of observations over 1–3 blocks, insertions, clones of any part of
    /// any block, inflations and marginalizations of landmarks and clones, with the reads
    /// checked before every update, standard and Joseph, against the reference.
    #[test]
    fn random_sequences_with_clones_agree(
        seed in any::<u64>(),
        r in 2usize..5,
        ops in proptest::collection::vec(any::<u8>(), 1..16),
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let (mut fast, mut naive) = pair(&mut rng, r, joseph);
        for _ in 0..2 {
            let d = 2 + rng.below(2);
            insert_both(&mut rng, &mut fast, &mut naive, d);
        }
        for (i, &op) in ops.iter().enumerate() {
            let ctx = format!("op {i} ({op})");
            let all: Vec<Block> = core::iter::once(Block::Robot)
                .chain(fast.blocks().map(|b| Block::Id(b.0)))
                .collect();
            match op % 7 {
                0 => predict_both(&mut rng, &mut fast, &mut naive),
                1 | 2 => {
                    let obs: Vec<RefObs> = (0..1 + rng.below(4)).map(|_| {
                        let mut blocks: Vec<(Block, usize)> = Vec::new();
                        for _ in 0..1 + rng.below(3) {
                            let b = all[rng.below(all.len())];
                            if blocks.iter().all(|(c, _)| *c != b) {
                                blocks.push((b, fast.block_dim(b).unwrap()));
                            }
                        }
                        let m = 1 + rng.below(3);
                        random_obs_over(&mut rng, &blocks, m)
                    }).collect();
                    check_reads(&fast, &naive, &obs, &ctx);
                    if op % 7 == 1 {
                        sequential_both(&mut fast, &mut naive, &obs, &ctx);
                    } else {
                        stacked_both(&mut fast, &mut naive, &obs, &ctx);
                    }
                }
                3 if all.len() > 3 => {
                    let Block::Id(id) = all[1 + rng.below(all.len() - 1)] else { unreachable!() };
                    fast.marginalize(id).unwrap();
                    naive.remove(id);
                }
                4 => {
                    let b = all[rng.below(all.len())];
                    let d = fast.block_dim(b).unwrap();
                    let start = rng.below(d);
                    let end = start + 1 + rng.below(d - start);
                    let before = fast.clone();
                    let c = clone_both(&mut fast, &mut naive, b, start..end);
                    let at = fast.block_range(b).unwrap().start;
                    assert_exact_clone(&fast, &before, c, at + start..at + end);
                }
                5 => {
                    let b = all[rng.below(all.len())];
                    let d = fast.block_dim(b).unwrap();
                    let added = rng.spd(d, 0.3, 0.0);
                    fast.inflate(b, added.as_ref()).unwrap();
                    naive.inflate(b, added.as_ref());
                }
                _ => {
                    let d = 1 + rng.below(3);
                    insert_both(&mut rng, &mut fast, &mut naive, d);
                }
            }
            assert_close(&fast, &naive, TOL, &ctx);
        }
        // A reference built from the filter's own state is the filter, exactly.
        assert_close(&fast, &NaiveEkf::from_filter(&fast), 0.0, "from_filter");
        let kinds = fast.blocks().map(|b| b.1).collect::<Vec<_>>();
        prop_assert_eq!(fast.num_clones(), kinds.iter().filter(|k| **k == BlockKind::Clone).count());
        prop_assert_eq!(fast.num_blocks(), kinds.len());
    }
}
