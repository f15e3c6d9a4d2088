//! Every operation on the filter's layout (insert, clone, inflate, marginalize), its
//! accessors, capacity and numeric range, and the iterated update: on error, the filter
//! is exactly unchanged.

mod common;
mod reference;
mod unchanged;

use unchanged::*;

use common::{Rng, random_obs};
use faer::{Mat, mat};
use reference::{RefObs, batch};
use vslam_ekf::{Block, BlockId, BlockKind, Ekf, EkfError};

#[test]
fn insert_and_marginalize_errors_leave_filter_unchanged() {
    let (mut e, ids) = filter();
    let j3 = Mat::<f64>::identity(3, 3);
    let a3 = Mat::<f64>::identity(3, 3);
    let j23 = Mat::<f64>::zeros(2, 3);
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[], &[], &[], Mat::<f64>::zeros(0, 0).as_ref())
    });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0, 1.0, f64::NAN], &[], &[], a3.as_ref())
    });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[5], &[], a3.as_ref())
    });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[(Block::Robot, j23.as_ref())], a3.as_ref())
    });
    let err = assert_unchanged(&mut e, |e| {
        e.insert_landmark(
            &[0.0; 3],
            &[],
            &[(Block::Id(BlockId(77)), j3.as_ref())],
            a3.as_ref(),
        )
    });
    assert_eq!(err, EkfError::UnknownBlock(BlockId(77)));
    let neg = Mat::from_fn(3, 3, |i, j| if i == j { -1.0 } else { 0.0 });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[], neg.as_ref())
    });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[], Mat::<f64>::identity(2, 2).as_ref())
    });
    let err = assert_unchanged(&mut e, |e| e.marginalize(BlockId(99)));
    assert_eq!(err, EkfError::UnknownBlock(BlockId(99)));
    e.marginalize(ids[1]).unwrap();
    assert!(!e.contains(ids[1]));
    assert_eq!(
        assert_unchanged(&mut e, |e| e.marginalize(ids[1])),
        EkfError::UnknownBlock(ids[1])
    );
    assert!(matches!(
        e.block_mean(ids[1]),
        Err(EkfError::UnknownBlock(_))
    ));
    assert_eq!(e.block_dim(ids[1]), Err(EkfError::UnknownBlock(ids[1])));
    assert_eq!(e.kind(ids[1]), Err(EkfError::UnknownBlock(ids[1])));
    assert!(e.block_angles(ids[1]).is_err());
    assert!(e.block_range(Block::Id(ids[1])).is_err());
    assert!(e.cov_block(Block::Robot, Block::Id(ids[1])).is_err());
    assert_eq!(
        e.marginal_covariance(&[Block::Robot, Block::Id(ids[1])])
            .unwrap_err(),
        EkfError::UnknownBlock(ids[1])
    );
    assert_unchanged(&mut e, |e| e.set_robot_mean(&[0.0; 2]));
    assert_unchanged(&mut e, |e| e.set_robot_mean(&[0.0, f64::NAN, 0.0]));
    assert_unchanged(&mut e, |e| e.set_block_mean(Block::Id(ids[1]), &[0.0; 3]));
    // A clone is marginalized like a landmark, and is then unknown too.
    let c = e.clone_block(Block::Robot, 0..3).unwrap();
    e.marginalize(c).unwrap();
    assert_eq!(
        assert_unchanged(&mut e, |e| e.marginalize(c)),
        EkfError::UnknownBlock(c)
    );
}

/// `clone_block` refuses an unknown source, an empty component range and one that reaches
/// past the source, with the filter unchanged and no id consumed.
#[test]
fn clone_errors_leave_filter_unchanged() {
    let (mut e, ids) = filter();
    assert_eq!(
        assert_unchanged(&mut e, |e| e.clone_block(BlockId(99), 0..1)),
        EkfError::UnknownBlock(BlockId(99))
    );
    e.marginalize(ids[2]).unwrap();
    assert_eq!(
        assert_unchanged(&mut e, |e| e.clone_block(ids[2], 0..1)),
        EkfError::UnknownBlock(ids[2])
    );
    let reversed = core::ops::Range { start: 2, end: 1 };
    for empty in [0..0, 1..1, 3..3, reversed] {
        for source in [Block::Robot, Block::Id(ids[0])] {
            assert!(matches!(
                assert_unchanged(&mut e, |e| e.clone_block(source, empty.clone())),
                EkfError::EmptyBlock(_)
            ));
        }
    }
    for beyond in [0..4, 2..4, 3..4, 5..9] {
        for source in [Block::Robot, Block::Id(ids[1])] {
            assert!(matches!(
                assert_unchanged(&mut e, |e| e.clone_block(source, beyond.clone())),
                EkfError::DimensionMismatch { expected: 3, .. }
            ));
        }
    }
    // A clone of a clone is checked against the clone's dimension.
    let c = e.clone_block(Block::Robot, 1..3).unwrap();
    assert_eq!(c, BlockId(4), "failed clones consumed ids");
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.clone_block(c, 0..3)),
        EkfError::DimensionMismatch {
            expected: 2,
            got: 3,
            ..
        }
    ));
    e.clone_block(c, 1..2).unwrap();
}

/// `inflate` refuses an unknown block and an added covariance of the wrong size, with a
/// non-finite entry, or that is not a covariance, with the filter unchanged.
#[test]
fn inflate_errors_leave_filter_unchanged() {
    let (mut e, ids) = filter();
    let i3 = Mat::<f64>::identity(3, 3);
    assert_eq!(
        assert_unchanged(&mut e, |e| e.inflate(BlockId(99), i3.as_ref())),
        EkfError::UnknownBlock(BlockId(99))
    );
    for wrong in [
        Mat::<f64>::identity(2, 2),
        Mat::<f64>::identity(4, 4),
        Mat::<f64>::zeros(3, 2),
    ] {
        for block in [Block::Robot, Block::Id(ids[0])] {
            assert!(matches!(
                assert_unchanged(&mut e, |e| e.inflate(block, wrong.as_ref())),
                EkfError::DimensionMismatch { .. }
            ));
        }
    }
    for bad in [f64::NAN, f64::INFINITY] {
        let mut a = i3.clone();
        a[(2, 1)] = bad;
        a[(1, 2)] = bad;
        assert!(matches!(
            assert_unchanged(&mut e, |e| e.inflate(Block::Robot, a.as_ref())),
            EkfError::NonFinite { .. }
        ));
    }
    let asym = mat![[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.inflate(ids[1], asym.as_ref())),
        EkfError::NotSymmetric { row: 0, col: 1, .. }
    ));
    let neg = mat![[1.0, 0.0, 0.0], [0.0, -1e-3, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.inflate(Block::Robot, neg.as_ref())),
        EkfError::NegativeVariance { index: 1, .. }
    ));
    let corr = mat![[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.inflate(Block::Robot, corr.as_ref())),
        EkfError::CorrelationAboveOne { row: 0, col: 1, .. }
    ));
    // Every correlation −0.6: each 2×2 minor is fine, the matrix is not.
    let c = -0.6;
    let tri = mat![[1.0, c, c], [c, 1.0, c], [c, c, 1.0]];
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.inflate(ids[0], tri.as_ref())),
        EkfError::NotPositiveSemidefinite { .. }
    ));
    // Zero and singular (positive semidefinite) inflations are valid; zero changes nothing.
    let before = snapshot(&e);
    e.inflate(Block::Robot, Mat::<f64>::zeros(3, 3).as_ref())
        .unwrap();
    assert_eq!(before, snapshot(&e));
    e.inflate(
        ids[0],
        mat![[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]].as_ref(),
    )
    .unwrap();
}

#[test]
fn accessors_are_consistent() {
    let (mut e, ids) = filter();
    assert_eq!(e.robot_dim(), 3);
    assert_eq!(e.dim(), 15);
    assert_eq!(
        (e.num_landmarks(), e.num_clones(), e.num_blocks()),
        (4, 0, 4)
    );
    assert_eq!(e.landmark_ids().collect::<Vec<_>>(), ids);
    assert_eq!(
        e.blocks().collect::<Vec<_>>(),
        ids.iter()
            .map(|&id| (id, BlockKind::Landmark))
            .collect::<Vec<_>>()
    );
    assert_eq!(e.block_range(Block::Id(ids[2])).unwrap(), 9..12);
    assert_eq!(e.block_range(ids[2]).unwrap(), 9..12);
    assert_eq!(e.block_dim(ids[2]).unwrap(), 3);
    assert_eq!(e.block_dim(Block::Robot).unwrap(), 3);
    let b = e.cov_block(Block::Id(ids[2]), Block::Robot).unwrap();
    assert_eq!((b.nrows(), b.ncols()), (3, 3));
    assert_eq!(b[(1, 2)], e.covariance()[(10, 2)]);
    assert_eq!(e.block_mean(ids[2]).unwrap(), &e.mean()[9..12]);
    assert_eq!(e.block_mean(Block::Robot).unwrap(), e.robot_mean());
    assert_eq!(format!("{}", ids[2]), "B2");
    assert_eq!(format!("{}", Block::Id(ids[2])), "B2");
    assert_eq!(format!("{}", Block::Robot), "robot");
    assert!(e.allocated_bytes() >= 15 * 15 * 8);
    assert_eq!(e.block_angles(Block::Robot).unwrap(), &[2]);
    assert!(e.is_angle(2) && !e.is_angle(1) && !e.is_angle(14) && !e.is_angle(15));
    // A clone of the robot's components 1..3: the robot's angle θ is its component 1.
    let c = e.clone_block(Block::Robot, 1..3).unwrap();
    assert_eq!(c, BlockId(4));
    assert_eq!(e.kind(c), Ok(BlockKind::Clone));
    assert_eq!(e.kind(ids[0]), Ok(BlockKind::Landmark));
    assert_eq!(
        (e.num_landmarks(), e.num_clones(), e.num_blocks()),
        (4, 1, 5)
    );
    assert_eq!(e.landmark_ids().collect::<Vec<_>>(), ids);
    assert_eq!(e.blocks().last(), Some((c, BlockKind::Clone)));
    assert_eq!(e.block_range(c).unwrap(), 15..17);
    assert_eq!(e.block_angles(c).unwrap(), &[1]);
    assert!(e.is_angle(16) && !e.is_angle(15));
    assert!(e.contains(c));
    // Marginalizing a landmark before the clone moves the clone and its angle.
    e.marginalize(ids[0]).unwrap();
    assert_eq!(e.block_range(c).unwrap(), 12..14);
    assert!(e.is_angle(13) && !e.is_angle(16));
    assert_eq!((e.num_landmarks(), e.num_clones()), (3, 1));
    let m = e
        .marginal_covariance(&[Block::Id(c), Block::Robot])
        .unwrap();
    assert_eq!((m.nrows(), m.ncols()), (5, 5));
    assert_eq!(m[(0, 3)], e.covariance()[(12, 1)]);
    assert_eq!(e.marginal_covariance(&[]).unwrap().nrows(), 0);
}

/// Capacities the machine cannot provide are errors, not aborts, and a failed `reserve`
/// leaves the filter as it was.
///
/// 3·10⁸ state components need 3·10⁸² × 8 B = 7.2·10¹⁷ B (640 PiB): below `isize::MAX`, so
/// past the overflow check, but beyond the user address space of any 64-bit machine
/// (at most 2⁵⁷ B with 5-level paging; 2⁴⁷ by default on x86-64 Linux). The anonymous map and
/// the heap fallback are therefore refused deterministically whatever the overcommit policy,
/// and no memory is touched. (A smaller impossible size such as 2·10⁶ landmarks × 3 = 288 TB
/// is only refused by overcommit accounting or a 48-bit address space: an overcommitting
/// system with a larger address space could map it lazily, which is not an error.)
#[cfg(target_pointer_width = "64")]
#[test]
fn impossible_capacity_is_an_error_not_an_abort() {
    const HUGE: usize = 300_000_000;
    const BYTES: usize = HUGE * HUGE * 8;
    let i3 = Mat::<f64>::identity(3, 3);
    assert_eq!(
        Ekf::with_capacity(&[0.0; 3], i3.as_ref(), &[], HUGE).unwrap_err(),
        EkfError::AllocationFailed {
            requested: HUGE,
            bytes: BYTES
        }
    );
    let (mut e, _) = filter();
    let (cap, bytes) = (e.capacity(), e.allocated_bytes());
    let err = assert_unchanged(&mut e, |e| e.reserve(HUGE - e.dim()));
    assert_eq!(
        err,
        EkfError::AllocationFailed {
            requested: HUGE,
            bytes: BYTES
        }
    );
    assert_eq!((e.capacity(), e.allocated_bytes()), (cap, bytes));
    // Past isize::MAX it is still the overflow error, and the filter keeps working.
    let err = assert_unchanged(&mut e, |e| e.reserve(usize::MAX / 2));
    assert!(matches!(err, EkfError::CapacityOverflow { .. }));
    e.reserve(10).unwrap();
    assert!(e.capacity() >= 25);
}

/// An update whose correction is finite but whose new mean overflows is rejected with the
/// filter unchanged (it used to commit x = +∞).
#[test]
fn update_overflowing_the_mean_is_rejected() {
    let mut e = Ekf::new(&[f64::MAX, 0.0], Mat::<f64>::identity(2, 2).as_ref(), &[]).unwrap();
    let id = e
        .insert_landmark(&[0.0], &[], &[], Mat::<f64>::identity(1, 1).as_ref())
        .unwrap();
    let obs = batch(&[overflow_obs(id)]);
    let err = assert_unchanged(&mut e, |e| e.update(&obs));
    assert!(
        matches!(&err, EkfError::NonFinite { what, index: 0, .. } if what.contains("mean")),
        "{err}"
    );
}

fn overflow_obs(id: BlockId) -> RefObs {
    RefObs::new(
        vec![1e308],
        vec![
            (Block::Robot, mat![[1.0, 0.0]]),
            (Block::Id(id), mat![[0.0]]),
        ],
        mat![[1e-6]],
    )
}

/// A first update that fails leaves the filter of `update_iterated` unchanged, and the
/// relinearization is never asked for.
#[test]
fn failing_first_iterated_update_leaves_filter_unchanged() {
    let (mut e, ids) = filter();
    let mut rng = Rng(4);
    let good = random_obs(&mut rng, ids[0], 3, 3, 2);
    let mut unknown = good.clone();
    unknown.jacobians[1].0 = Block::Id(BlockId(99));
    let mut columns = good.clone();
    columns.jacobians[0].1 = Mat::zeros(2, 4);
    for (o, want) in [
        (unknown, Some(EkfError::UnknownBlock(BlockId(99)))),
        (columns, None),
    ] {
        let mut calls = 0;
        let b = batch(&[good.clone(), o]);
        let err = assert_unchanged(&mut e, |e| {
            e.update_iterated(&b, 5, |_, _| {
                calls += 1;
                true
            })
        });
        match want {
            Some(want) => assert_eq!(err, want),
            None => assert!(matches!(err, EkfError::DimensionMismatch { .. }), "{err}"),
        }
        assert_eq!(calls, 0);
    }
    // An overflowing mean.
    let mut e = Ekf::new(&[f64::MAX, 0.0], Mat::<f64>::identity(2, 2).as_ref(), &[]).unwrap();
    let id = e
        .insert_landmark(&[0.0], &[], &[], Mat::<f64>::identity(1, 1).as_ref())
        .unwrap();
    let b = batch(&[overflow_obs(id)]);
    let err = assert_unchanged(&mut e, |e| {
        e.update_iterated(&b, 3, |_, _| panic!("called"))
    });
    assert!(matches!(err, EkfError::NonFinite { .. }), "{err}");
}

/// A valid covariance with entries above `f64::MAX / 2` is stored as given: the
/// symmetrization ½ (Pᵢⱼ + Pⱼᵢ) used to overflow and commit P₀₀ = +∞.
#[test]
fn constructor_keeps_entries_near_the_top_of_the_range() {
    for big in [f64::MAX, 1e308, -1e308] {
        let p = mat![[f64::MAX, big], [big, f64::MAX]];
        let e = Ekf::new(&[0.0, 0.0], p.as_ref(), &[]).unwrap();
        assert_eq!(e.covariance().to_mat(), p);
    }
    // Nearly symmetric huge entries are averaged without overflow.
    let (a, b) = (f64::MAX, f64::MAX * (1.0 - 1e-12));
    let p = mat![[f64::MAX, a], [b, f64::MAX]];
    let e = Ekf::new(&[0.0, 0.0], p.as_ref(), &[]).unwrap();
    let c = e.covariance().to_mat();
    let c = c.as_ref();
    assert!(c[(0, 1)].is_finite() && c[(0, 1)] == c[(1, 0)]);
    assert!(b <= c[(0, 1)] && c[(0, 1)] <= a);
}

/// An inflation whose result is finite is valid even with entries above `f64::MAX / 2`
/// (the constructor accepts such a covariance, see above).
#[test]
fn inflate_near_the_top_of_the_range_still_works() {
    let mut e = Ekf::new(&[0.0, 0.0], Mat::<f64>::identity(2, 2).as_ref(), &[]).unwrap();
    e.inflate(Block::Robot, mat![[1e308, 0.0], [0.0, 1.0]].as_ref())
        .unwrap();
    assert_eq!(
        e.covariance().to_mat(),
        mat![[1e308 + 1.0, 0.0], [0.0, 2.0]]
    );
}

/// Entries near the top of the f64 range are valid: an update that does not overflow gives
/// the same result as on the same problem with that entry in the normal range.
#[test]
fn update_near_the_top_of_the_range_still_works() {
    let big = 1e308;
    let make = |p00: f64| {
        let p = mat![[p00, 0.0], [0.0, 2.0]];
        let mut e = Ekf::new(&[0.0, 0.0], p.as_ref(), &[]).unwrap();
        let id = e
            .insert_landmark(&[0.0], &[], &[], Mat::<f64>::identity(1, 1).as_ref())
            .unwrap();
        let obs = batch(&[RefObs::new(
            vec![0.5],
            vec![
                (Block::Robot, mat![[0.0, 1.0]]),
                (Block::Id(id), mat![[1.0]]),
            ],
            mat![[0.5]],
        )]);
        (e, obs)
    };
    let (mut near, obs) = make(big);
    let (mut normal, _) = make(1.0);
    let a = near.update(&obs).unwrap();
    let b = normal.update(&obs).unwrap();
    assert_eq!(a, b);
    assert_eq!(near.mean(), normal.mean());
    let (pn, pm) = (near.covariance().to_mat(), normal.covariance().to_mat());
    let (pn, pm) = (pn.as_ref(), pm.as_ref());
    assert_eq!(pn[(0, 0)], big);
    for j in 0..3 {
        for i in 0..3 {
            if (i, j) != (0, 0) {
                assert_eq!(pn[(i, j)].to_bits(), pm[(i, j)].to_bits(), "({i}, {j})");
            }
        }
    }
    // And again.
    near.update(&obs).unwrap();
    assert_eq!(near.covariance()[(0, 0)], big);
}

/// Indefinite covariances are refused where they enter: correlations above 1 everywhere
/// (O(d²), as cheap as the symmetry check), and negative eigenvalues for the initial
/// covariance and a new landmark's added covariance. Before, [[1, 1e200], [1e200, 1]]
/// passed and an update then committed P₁₁ = −∞. Singular (fully correlated) covariances
/// are valid.
#[test]
fn indefinite_covariances_are_refused_where_they_enter() {
    let corr = mat![[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Ekf::new(&[0.0; 3], corr.as_ref(), &[]),
        Err(EkfError::CorrelationAboveOne { row: 0, col: 1, value, bound, .. })
            if value == 2.0 && bound == 1.0
    ));
    let huge = mat![[1.0, 1e200], [1e200, 1.0]];
    assert!(matches!(
        Ekf::new(&[0.0; 2], huge.as_ref(), &[]),
        Err(EkfError::CorrelationAboveOne { .. })
    ));
    // Every correlation −0.6: each 2×2 minor is fine, the matrix is not (eigenvalue −0.2).
    let c = -0.6;
    let tri = mat![[1.0, c, c], [c, 1.0, c], [c, c, 1.0]];
    match Ekf::new(&[0.0; 3], tri.as_ref(), &[]) {
        Err(EkfError::NotPositiveSemidefinite {
            eigenvalue,
            largest,
            ..
        }) => {
            assert!((eigenvalue + 0.2).abs() < 1e-12, "{eigenvalue}");
            assert!((largest - 1.6).abs() < 1e-12, "{largest}");
        }
        other => panic!("{other:?}"),
    }
    // Valid edge cases: zero, fully correlated, and −0.5 (the limit of the equicorrelated
    // 3×3, singular).
    for ok in [
        Mat::<f64>::zeros(3, 3),
        mat![[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
        mat![[4.0, -2.0, -2.0], [-2.0, 4.0, -2.0], [-2.0, -2.0, 4.0]],
    ] {
        Ekf::new(&[0.0; 3], ok.as_ref(), &[]).unwrap();
    }
    // Inputs of a running filter: the filter is unchanged on error.
    let (mut e, _) = filter();
    let i3 = Mat::<f64>::identity(3, 3);
    let err = assert_unchanged(&mut e, |e| e.predict(&[0.0; 3], i3.as_ref(), corr.as_ref()));
    assert!(matches!(err, EkfError::CorrelationAboveOne { .. }));
    let err = assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[], tri.as_ref())
    });
    assert!(matches!(err, EkfError::NotPositiveSemidefinite { .. }));
    let err = assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[], corr.as_ref())
    });
    assert!(matches!(err, EkfError::CorrelationAboveOne { .. }));
    let singular = mat![[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
    e.insert_landmark(&[0.0; 3], &[], &[], singular.as_ref())
        .unwrap();
}
