//! Helpers of the error tests: a snapshot of everything observable in a filter, a small
//! filter to break, and calls that must fail leaving the filter or the batch unchanged.

#![allow(dead_code)]

use faer::MatRef;
use vslam_ekf::{Block, BlockId, BlockKind, Ekf, EkfError, Observations};

use crate::common::Rng;
use crate::reference::{RefObs, batch};

/// Mean and covariance bits, blocks, which components are angles, capacity.
pub type Snapshot = (
    Vec<u64>,
    Vec<u64>,
    Vec<(BlockId, BlockKind)>,
    Vec<bool>,
    usize,
);

/// A snapshot of everything observable.
pub fn snapshot(e: &Ekf) -> Snapshot {
    let p = e.covariance().to_mat();
    let p = p.as_ref();
    let mut pb = Vec::new();
    for j in 0..p.ncols() {
        for i in 0..p.nrows() {
            pb.push(p[(i, j)].to_bits());
        }
    }
    (
        e.mean().iter().map(|x| x.to_bits()).collect(),
        pb,
        e.blocks().collect(),
        (0..e.dim()).map(|i| e.is_angle(i)).collect(),
        e.capacity(),
    )
}

pub fn filter() -> (Ekf, Vec<BlockId>) {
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

pub fn assert_unchanged<T: std::fmt::Debug>(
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

/// The update of `o` alone, which must fail with the filter unchanged.
pub fn update_fails(e: &mut Ekf, o: &RefObs) -> EkfError {
    let b = batch(core::slice::from_ref(o));
    let err = assert_unchanged(e, |e| e.update(&b));
    // The read-only calls refuse the same batch (S itself exists when only its
    // factorization failed).
    assert!(e.nis(&b, 0).is_err(), "nis accepted {o:?}");
    assert!(e.joint_nis(&b).is_err());
    let structural = !matches!(err, EkfError::NotPositiveDefinite { .. });
    assert_eq!(e.innovation_covariance(&b).is_err(), structural);
    err
}

/// A push that must fail with the batch unchanged.
pub fn push_fails(
    obs: &mut Observations,
    innovation: &[f64],
    jacobians: &[(Block, MatRef<'_, f64>)],
    noise: MatRef<'_, f64>,
) -> EkfError {
    let before = obs.clone();
    let err = obs
        .push(innovation, jacobians, noise)
        .expect_err("the push should fail");
    assert_eq!(*obs, before, "batch changed by a refused push ({err})");
    err
}
