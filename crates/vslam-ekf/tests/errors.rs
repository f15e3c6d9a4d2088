//! Every mutating call validates first: on error, the filter is exactly unchanged.

mod common;
mod reference;

use common::{Rng, random_obs};
use faer::{Mat, mat};
use vslam_ekf::{Block, Ekf, EkfError, LandmarkId, Observation};

/// A snapshot of everything observable.
fn snapshot(e: &Ekf) -> (Vec<u64>, Vec<u64>, Vec<LandmarkId>, usize) {
    let p = e.covariance();
    let mut pb = Vec::new();
    for j in 0..p.ncols() {
        for i in 0..p.nrows() {
            pb.push(p[(i, j)].to_bits());
        }
    }
    (
        e.mean().iter().map(|x| x.to_bits()).collect(),
        pb,
        e.ids().collect(),
        e.dim(),
    )
}

fn filter() -> (Ekf, Vec<LandmarkId>) {
    let mut rng = Rng(1);
    let mut e = Ekf::new(&[1.0, 2.0, 0.5], rng.spd(3, 0.5, 0.1).as_ref(), &[2]).unwrap();
    let mut ids = Vec::new();
    for _ in 0..4 {
        let j = rng.jac(3, 3);
        let a = rng.spd(3, 0.3, 0.05);
        ids.push(
            e.insert_landmark(
                &rng.vec(3, 4.0),
                &[],
                &[(Block::Robot, j.as_ref())],
                a.as_ref(),
            )
            .unwrap(),
        );
    }
    (e, ids)
}

fn assert_unchanged<T: std::fmt::Debug>(
    e: &mut Ekf,
    f: impl FnOnce(&mut Ekf) -> Result<T, EkfError>,
) -> EkfError {
    let before = snapshot(e);
    let err = f(e).expect_err("the call should fail");
    assert_eq!(
        before,
        snapshot(e),
        "filter changed by a failing call ({err})"
    );
    err
}

#[test]
fn constructor_rejects_bad_input() {
    let i3 = Mat::<f64>::identity(3, 3);
    assert!(matches!(
        Ekf::new(&[], Mat::<f64>::zeros(0, 0).as_ref(), &[]),
        Err(EkfError::EmptyBlock(_))
    ));
    assert!(matches!(
        Ekf::new(&[0.0, 0.0], i3.as_ref(), &[]),
        Err(EkfError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Ekf::new(&[0.0, f64::NAN, 0.0], i3.as_ref(), &[]),
        Err(EkfError::NonFinite { index: 1, .. })
    ));
    let asym = mat![[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Ekf::new(&[0.0; 3], asym.as_ref(), &[]),
        Err(EkfError::NotSymmetric { row: 0, col: 1, .. })
    ));
    let neg = mat![[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Ekf::new(&[0.0; 3], neg.as_ref(), &[]),
        Err(EkfError::NegativeVariance { index: 1, .. })
    ));
    assert!(matches!(
        Ekf::new(&[0.0; 3], i3.as_ref(), &[3]),
        Err(EkfError::InvalidAngleIndex { index: 3, .. })
    ));
    assert!(matches!(
        Ekf::with_capacity(&[0.0; 3], i3.as_ref(), &[], usize::MAX / 2),
        Err(EkfError::CapacityOverflow { .. })
    ));
}

#[test]
fn predict_errors_leave_filter_unchanged() {
    let (mut e, _) = filter();
    let i3 = Mat::<f64>::identity(3, 3);
    let i2 = Mat::<f64>::identity(2, 2);
    assert_unchanged(&mut e, |e| e.predict(&[0.0; 2], i3.as_ref(), i3.as_ref()));
    assert_unchanged(&mut e, |e| {
        e.predict(&[0.0, f64::INFINITY, 0.0], i3.as_ref(), i3.as_ref())
    });
    assert_unchanged(&mut e, |e| e.predict(&[0.0; 3], i2.as_ref(), i3.as_ref()));
    assert_unchanged(&mut e, |e| e.predict(&[0.0; 3], i3.as_ref(), i2.as_ref()));
    let mut g = i3.clone();
    g[(1, 2)] = f64::NAN;
    assert_unchanged(&mut e, |e| e.predict(&[0.0; 3], g.as_ref(), i3.as_ref()));
    let asym = mat![[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert_unchanged(&mut e, |e| e.predict(&[0.0; 3], i3.as_ref(), asym.as_ref()));
    // Overflow to infinity inside the product is caught before anything is written.
    let huge = Mat::from_fn(3, 3, |i, j| if i == j { 1e300 } else { 0.0 });
    let err = assert_unchanged(&mut e, |e| e.predict(&[0.0; 3], huge.as_ref(), i3.as_ref()));
    assert!(matches!(err, EkfError::NonFinite { .. }));
}

#[test]
fn update_errors_leave_filter_unchanged() {
    let (mut e, ids) = filter();
    let mut rng = Rng(2);
    let good = random_obs(&mut rng, ids[0], 3, 3, 2);
    // Unknown landmark (also after removal).
    let mut o = good.clone();
    o.landmark = LandmarkId(99);
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::UnknownLandmark(LandmarkId(99))
    ));
    // Wrong Jacobian widths.
    let mut o = good.clone();
    o.h_robot = Mat::zeros(2, 2);
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::DimensionMismatch { .. }
    ));
    let mut o = good.clone();
    o.h_landmark = Mat::zeros(2, 2);
    assert_unchanged(&mut e, |e| e.update(&o));
    // Wrong heights, NaN, bad noise.
    let mut o = good.clone();
    o.innovation = vec![0.0; 3];
    assert_unchanged(&mut e, |e| e.update(&o));
    let mut o = good.clone();
    o.innovation[1] = f64::NAN;
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::NonFinite { index: 1, .. }
    ));
    let mut o = good.clone();
    o.noise[(0, 0)] = 0.0;
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::NegativeVariance { .. }
    ));
    // An indefinite noise (correlation 5) is refused before it reaches S.
    let mut o = good.clone();
    o.noise = mat![[1.0, 5.0], [5.0, 1.0]];
    o.h_robot = Mat::zeros(2, 3);
    o.h_landmark = Mat::zeros(2, 3);
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::CorrelationAboveOne { row: 0, col: 1, .. }
    ));
    assert!(matches!(
        e.nis(&o),
        Err(EkfError::CorrelationAboveOne { .. })
    ));
    // A pose block that is unknown or the observed landmark itself.
    let o = good
        .clone()
        .from_pose_block(Block::Landmark(LandmarkId(77)));
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::UnknownLandmark(LandmarkId(77))
    ));
    let o = good.clone().from_pose_block(Block::Landmark(ids[0]));
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&o)),
        EkfError::DimensionMismatch { .. }
    ));
    assert!(e.nis(&o).is_err());
    // In a block, one bad observation rejects the whole block.
    let mut bad = good.clone();
    bad.landmark = LandmarkId(1234);
    assert_unchanged(&mut e, |e| e.update_block(&[good.clone(), bad.clone()]));
    // The good one alone works, and an empty block is a no-op.
    e.update(&good).unwrap();
    let before = snapshot(&e);
    let rep = e.update_block(&[]).unwrap();
    assert_eq!(rep.step_dof, 0);
    assert_eq!(before, snapshot(&e));
    // Observation::new validates its own consistency.
    assert!(
        Observation::new(
            ids[0],
            vec![],
            Mat::zeros(0, 3),
            Mat::zeros(0, 3),
            Mat::zeros(0, 0)
        )
        .is_err()
    );
    assert!(
        Observation::new(
            ids[0],
            vec![0.0],
            Mat::zeros(2, 3),
            Mat::zeros(1, 3),
            Mat::identity(1, 1)
        )
        .is_err()
    );
}

#[test]
fn insert_and_remove_errors_leave_filter_unchanged() {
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
            &[(Block::Landmark(LandmarkId(77)), j3.as_ref())],
            a3.as_ref(),
        )
    });
    assert_eq!(err, EkfError::UnknownLandmark(LandmarkId(77)));
    let neg = Mat::from_fn(3, 3, |i, j| if i == j { -1.0 } else { 0.0 });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[], neg.as_ref())
    });
    assert_unchanged(&mut e, |e| {
        e.insert_landmark(&[0.0; 3], &[], &[], Mat::<f64>::identity(2, 2).as_ref())
    });
    let err = assert_unchanged(&mut e, |e| e.remove_landmark(LandmarkId(99)));
    assert_eq!(err, EkfError::UnknownLandmark(LandmarkId(99)));
    e.remove_landmark(ids[1]).unwrap();
    assert!(!e.contains(ids[1]));
    assert_unchanged(&mut e, |e| e.remove_landmark(ids[1]));
    assert!(matches!(
        e.landmark_mean(ids[1]),
        Err(EkfError::UnknownLandmark(_))
    ));
    assert!(e.block_range(Block::Landmark(ids[1])).is_err());
    assert!(e.cov_block(Block::Robot, Block::Landmark(ids[1])).is_err());
    assert_unchanged(&mut e, |e| e.set_robot_mean(&[0.0; 2]));
    assert_unchanged(&mut e, |e| e.set_robot_mean(&[0.0, f64::NAN, 0.0]));
    assert_unchanged(&mut e, |e| {
        e.set_block_mean(Block::Landmark(ids[1]), &[0.0; 3])
    });
}

#[test]
fn accessors_are_consistent() {
    let (e, ids) = filter();
    assert_eq!(e.robot_dim(), 3);
    assert_eq!(e.dim(), 15);
    assert_eq!(e.num_landmarks(), 4);
    assert_eq!(e.ids().collect::<Vec<_>>(), ids);
    assert_eq!(e.block_range(Block::Landmark(ids[2])).unwrap(), 9..12);
    let b = e.cov_block(Block::Landmark(ids[2]), Block::Robot).unwrap();
    assert_eq!((b.nrows(), b.ncols()), (3, 3));
    assert_eq!(b[(1, 2)], e.covariance()[(10, 2)]);
    assert_eq!(e.landmark_mean(ids[2]).unwrap(), &e.mean()[9..12]);
    assert_eq!(format!("{}", ids[2]), "L2");
    assert!(e.allocated_bytes() >= 15 * 15 * 8);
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
    let obs =
        Observation::new(id, vec![1e308], mat![[1.0, 0.0]], mat![[0.0]], mat![[1e-6]]).unwrap();
    let err = assert_unchanged(&mut e, |e| e.update(&obs));
    assert!(
        matches!(&err, EkfError::NonFinite { what, index: 0, .. } if what.contains("mean")),
        "{err}"
    );
}

/// A valid covariance with entries above `f64::MAX / 2` is stored as given: the
/// symmetrization ½ (Pᵢⱼ + Pⱼᵢ) used to overflow and commit P₀₀ = +∞.
#[test]
fn constructor_keeps_entries_near_the_top_of_the_range() {
    for big in [f64::MAX, 1e308, -1e308] {
        let p = mat![[f64::MAX, big], [big, f64::MAX]];
        let e = Ekf::new(&[0.0, 0.0], p.as_ref(), &[]).unwrap();
        assert_eq!(e.covariance(), p.as_ref());
    }
    // Nearly symmetric huge entries are averaged without overflow.
    let (a, b) = (f64::MAX, f64::MAX * (1.0 - 1e-12));
    let p = mat![[f64::MAX, a], [b, f64::MAX]];
    let e = Ekf::new(&[0.0, 0.0], p.as_ref(), &[]).unwrap();
    let c = e.covariance();
    assert!(c[(0, 1)].is_finite() && c[(0, 1)] == c[(1, 0)]);
    assert!(b <= c[(0, 1)] && c[(0, 1)] <= a);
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
        let obs =
            Observation::new(id, vec![0.5], mat![[0.0, 1.0]], mat![[1.0]], mat![[0.5]]).unwrap();
        (e, obs)
    };
    let (mut near, obs) = make(big);
    let (mut normal, _) = make(1.0);
    let a = near.update(&obs).unwrap();
    let b = normal.update(&obs).unwrap();
    assert_eq!(a, b);
    assert_eq!(near.mean(), normal.mean());
    let (pn, pm) = (near.covariance(), normal.covariance());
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
