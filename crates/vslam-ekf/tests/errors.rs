//! Every mutating call validates first: on error, the filter is exactly unchanged (and a
//! refused observation leaves its batch unchanged).

mod common;
mod reference;
mod unchanged;

use unchanged::*;

use common::{Rng, random_obs};
use faer::{Mat, mat};
use reference::{RefObs, batch};
use vslam_ekf::{Block, BlockId, Ekf, EkfError, Observations};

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

/// An update that fails on an overflowing intermediate leaves non-finite numbers in the
/// filter's reused buffers (P Hᵀ, W): the next update overwrites them entirely and gives
/// exactly what a filter that never saw the failing one gives.
#[test]
fn an_update_after_an_overflow_is_not_affected_by_it() {
    let (mut e, ids) = filter();
    let mut twin = e.clone();
    let mut rng = Rng(3);
    let good = random_obs(&mut rng, ids[1], 3, 3, 2);
    let mut huge = good.clone();
    huge.jacobians[1].1 = Mat::from_fn(2, 3, |_, _| 1e300);
    assert!(matches!(
        assert_unchanged(&mut e, |e| e.update(&batch(core::slice::from_ref(&huge)))),
        EkfError::NonFinite { .. }
    ));
    let b = batch(core::slice::from_ref(&good));
    e.update(&b).unwrap();
    twin.update(&b).unwrap();
    assert_eq!(snapshot(&e), snapshot(&twin));
}

#[test]
fn update_errors_leave_filter_unchanged() {
    let (mut e, ids) = filter();
    let mut rng = Rng(2);
    let good = random_obs(&mut rng, ids[0], 3, 3, 2);
    // Unknown block.
    let mut o = good.clone();
    o.jacobians[1].0 = Block::Id(BlockId(99));
    assert_eq!(
        update_fails(&mut e, &o),
        EkfError::UnknownBlock(BlockId(99))
    );
    // Wrong Jacobian widths (of the robot, of the landmark).
    let mut o = good.clone();
    o.jacobians[0].1 = Mat::zeros(2, 2);
    assert!(matches!(
        update_fails(&mut e, &o),
        EkfError::DimensionMismatch {
            expected: 3,
            got: 2,
            ..
        }
    ));
    let mut o = good.clone();
    o.jacobians[1].1 = Mat::zeros(2, 4);
    assert!(matches!(
        update_fails(&mut e, &o),
        EkfError::DimensionMismatch {
            expected: 3,
            got: 4,
            ..
        }
    ));
    // A pose block that is unknown.
    let mut o = good.clone();
    o.jacobians[0].0 = Block::Id(BlockId(77));
    assert_eq!(
        update_fails(&mut e, &o),
        EkfError::UnknownBlock(BlockId(77))
    );
    // A marginalized block is unknown.
    e.marginalize(ids[3]).unwrap();
    let mut o = good.clone();
    o.jacobians[1].0 = Block::Id(ids[3]);
    assert_eq!(update_fails(&mut e, &o), EkfError::UnknownBlock(ids[3]));
    // A clone's Jacobian must match the clone's (not its source's) dimension.
    let clone = e.clone_block(Block::Robot, 1..3).unwrap();
    let mut o = good.clone();
    o.jacobians[0].0 = Block::Id(clone);
    assert!(matches!(
        update_fails(&mut e, &o),
        EkfError::DimensionMismatch {
            expected: 2,
            got: 3,
            ..
        }
    ));
    // A noise that passes push's checks but is indefinite (every correlation −0.6) shows
    // as an S that is not positive definite (with zero Jacobians, S = R).
    let c = -0.6;
    let o = RefObs::new(
        vec![0.1, 0.2, 0.3],
        vec![(Block::Robot, Mat::zeros(3, 3))],
        mat![[1.0, c, c], [c, 1.0, c], [c, c, 1.0]],
    );
    assert!(matches!(
        update_fails(&mut e, &o),
        EkfError::NotPositiveDefinite { .. }
    ));
    assert!(matches!(
        e.nis(&batch(&[o]), 0),
        Err(EkfError::NotPositiveDefinite { .. })
    ));
    // In a batch, one bad observation rejects the whole batch, wherever it is.
    let mut bad = good.clone();
    bad.jacobians[1].0 = Block::Id(BlockId(1234));
    for obs in [[good.clone(), bad.clone()], [bad.clone(), good.clone()]] {
        let b = batch(&obs);
        assert_eq!(
            assert_unchanged(&mut e, |e| e.update(&b)),
            EkfError::UnknownBlock(BlockId(1234))
        );
        assert!(e.joint_nis(&b).is_err());
        assert!(e.innovation_covariance(&b).is_err());
    }
    // The good one alone works, and an empty batch is a no-op.
    e.update(&batch(core::slice::from_ref(&good))).unwrap();
    let before = snapshot(&e);
    let rep = e.update(&Observations::new()).unwrap();
    assert_eq!((rep.step_dof, rep.step_nis), (0, 0.0));
    assert_eq!(before, snapshot(&e));
}

/// `Observations::push` checks each observation on its own and refuses it with the batch
/// unchanged: no innovation, no Jacobian, a Jacobian without columns, a block listed twice,
/// non-finite values, wrong heights, and a noise that is not a covariance.
#[test]
fn push_refuses_bad_observations() {
    let mut rng = Rng(3);
    let (h3, h2) = (rng.mat(2, 3, 1.0), rng.jac(2, 2));
    let r = mat![[0.5, 0.1], [0.1, 0.4]];
    let (robot, lm) = (Block::Robot, Block::Id(BlockId(0)));
    let mut obs = Observations::new();
    // One good observation first, so that "unchanged" means "nothing half-appended".
    obs.push(
        &[0.1, 0.2],
        &[(robot, h3.as_ref()), (lm, h2.as_ref())],
        r.as_ref(),
    )
    .unwrap();
    let good = [(robot, h3.as_ref()), (lm, h2.as_ref())];
    assert!(matches!(
        push_fails(&mut obs, &[], &[], Mat::<f64>::zeros(0, 0).as_ref()),
        EkfError::EmptyBlock(_)
    ));
    assert!(matches!(
        push_fails(&mut obs, &[], &good, r.as_ref()),
        EkfError::EmptyBlock(_)
    ));
    assert!(matches!(
        push_fails(&mut obs, &[0.1, 0.2], &[], r.as_ref()),
        EkfError::EmptyBlock(_)
    ));
    let empty = Mat::<f64>::zeros(2, 0);
    assert!(matches!(
        push_fails(
            &mut obs,
            &[0.1, 0.2],
            &[(robot, h3.as_ref()), (lm, empty.as_ref())],
            r.as_ref()
        ),
        EkfError::EmptyBlock(_)
    ));
    // A block listed twice (also the old "pose block is the observed landmark itself").
    for twice in [
        [(robot, h3.as_ref()), (robot, h3.as_ref())],
        [(lm, h2.as_ref()), (lm, h2.as_ref())],
    ] {
        assert!(matches!(
            push_fails(&mut obs, &[0.1, 0.2], &twice, r.as_ref()),
            EkfError::DimensionMismatch { .. }
        ));
    }
    let h3x3 = rng.mat(3, 3, 1.0);
    assert!(matches!(
        push_fails(
            &mut obs,
            &[0.1, 0.2, 0.3],
            &[(robot, h3x3.as_ref()), (lm, h2.as_ref())],
            Mat::<f64>::identity(3, 3).as_ref()
        ),
        EkfError::DimensionMismatch {
            expected: 3,
            got: 2,
            ..
        }
    ));
    // Wrong heights: innovation against Jacobians, and a noise of the wrong size.
    assert!(matches!(
        push_fails(&mut obs, &[0.0; 3], &good, r.as_ref()),
        EkfError::DimensionMismatch {
            expected: 3,
            got: 2,
            ..
        }
    ));
    assert!(matches!(
        push_fails(
            &mut obs,
            &[0.1, 0.2],
            &good,
            Mat::<f64>::identity(3, 3).as_ref()
        ),
        EkfError::DimensionMismatch { .. }
    ));
    // Non-finite values.
    assert!(matches!(
        push_fails(&mut obs, &[0.1, f64::NAN], &good, r.as_ref()),
        EkfError::NonFinite { index: 1, .. }
    ));
    let mut bad_h = h2.clone();
    bad_h[(1, 0)] = f64::INFINITY;
    assert!(matches!(
        push_fails(
            &mut obs,
            &[0.1, 0.2],
            &[(robot, h3.as_ref()), (lm, bad_h.as_ref())],
            r.as_ref()
        ),
        EkfError::NonFinite { index: 1, .. }
    ));
    let mut bad_r = r.clone();
    bad_r[(1, 1)] = f64::NAN;
    assert!(matches!(
        push_fails(&mut obs, &[0.1, 0.2], &good, bad_r.as_ref()),
        EkfError::NonFinite { index: 3, .. }
    ));
    // Noises that are not covariances: not symmetric, a zero or negative variance, a
    // correlation above 1 (refused here, before it reaches S).
    let asym = mat![[0.5, 0.1], [0.2, 0.4]];
    assert!(matches!(
        push_fails(&mut obs, &[0.1, 0.2], &good, asym.as_ref()),
        EkfError::NotSymmetric { row: 0, col: 1, .. }
    ));
    for (v, index) in [(0.0, 0), (-1.0, 1)] {
        let mut z = r.clone();
        z[(index, index)] = v;
        assert!(matches!(
            push_fails(&mut obs, &[0.1, 0.2], &good, z.as_ref()),
            EkfError::NegativeVariance { index: i, .. } if i == index
        ));
    }
    let corr = mat![[1.0, 5.0], [5.0, 1.0]];
    assert!(matches!(
        push_fails(&mut obs, &[0.1, 0.2], &good, corr.as_ref()),
        EkfError::CorrelationAboveOne { row: 0, col: 1, .. }
    ));
    // The batch still holds exactly the good observation.
    assert_eq!((obs.len(), obs.dim()), (1, 2));
    assert_eq!(obs.innovation(0), &[0.1, 0.2]);
    assert_eq!(obs.jacobian(0, lm), Some(h2.as_ref()));
    assert_eq!(obs.noise(0), r.as_ref());
}
