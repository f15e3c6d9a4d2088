//! The compressed EKF's local area against the full filter: the same predictions, updates
//! and insertions applied to both, the full filter's mean and covariance after each global
//! update ([`Ekf::apply_local`]) equal the full EKF's to 1e-9 relative — blocks outside
//! the area included — over two local phases (the second with a landmark inserted in the
//! first). Errors leave the area and the filter unchanged.

mod common;
mod reference;

use common::{Rng, correlated_map};

fn assert_close(got: &Ekf, want: &Ekf, what: &str) {
    common::assert_same_filter(got, want, 1e-9, what);
}
use faer::Mat;
use vslam_ekf::{Block, BlockId, Ekf, EkfError, LocalArea, Observations};

fn world(rng: &mut Rng) -> (Ekf, Vec<BlockId>) {
    correlated_map(rng, 40)
}

/// One step's operations, applied identically to the full filter and to the area.
struct Step {
    mean: Vec<f64>,
    f: Mat<f64>,
    q: Mat<f64>,
    obs: Observations,
}

fn step(rng: &mut Rng, robot: &[f64], seen: &[BlockId]) -> Step {
    let f = Mat::<f64>::identity(3, 3) + rng.mat(3, 3, 0.05);
    let q = Mat::<f64>::from_fn(3, 3, |a, b| if a == b { 1e-3 } else { 0.0 });
    let mean: Vec<f64> = robot.iter().map(|x| x + rng.uniform(-0.05, 0.05)).collect();
    let mut obs = Observations::new();
    let noise = Mat::<f64>::from_fn(2, 2, |a, b| if a == b { 0.01 } else { 0.0 });
    for &id in seen {
        let (hr, hl) = (rng.mat(2, 3, 1.0), rng.mat(2, 3, 1.0));
        let y = [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)];
        obs.push(
            &y,
            &[(Block::Robot, hr.as_ref()), (Block::Id(id), hl.as_ref())],
            noise.as_ref(),
        )
        .unwrap();
    }
    Step { mean, f, q, obs }
}

/// The area's filter holds exactly the full filter's blocks of the area.
fn assert_area_matches(area: &LocalArea, full: &Ekf, ids: &[BlockId]) {
    let inner = area.filter();
    let mut blocks = vec![Block::Robot];
    blocks.extend(ids.iter().map(|&id| Block::Id(id)));
    let a = inner.marginal_covariance(&blocks).unwrap();
    let b = full.marginal_covariance(&blocks).unwrap();
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            assert!((a[(i, j)] - b[(i, j)]).abs() <= 1e-10 * (a[(i, i)] * a[(j, j)]).sqrt());
        }
    }
}

#[test]
fn global_updates_equal_the_full_filter() {
    let mut rng = Rng(3);
    let (mut compressed, ids) = world(&mut rng);
    let mut full = compressed.clone();
    let mut local: Vec<BlockId> = ids[10..18].to_vec();
    let mut area = compressed.local_area(&local).unwrap();
    let before = compressed.clone();
    for phase in 0..2 {
        for t in 0..6 {
            let seen: Vec<BlockId> = (0..3).map(|q| local[(t * 3 + q) % local.len()]).collect();
            let s = step(&mut rng, full.robot_mean(), &seen);
            full.predict(&s.mean, s.f.as_ref(), s.q.as_ref()).unwrap();
            area.predict(&s.mean, s.f.as_ref(), s.q.as_ref()).unwrap();
            let a = full.update(&s.obs).unwrap();
            let b = area.update(&s.obs).unwrap();
            assert!((a.step_nis - b.step_nis).abs() <= 1e-9 * a.step_nis.max(1.0));
            if phase == 0 && t == 2 {
                // A landmark from the robot and an area landmark joins the area.
                let (jr, jl) = (rng.mat(3, 3, 1.0), rng.mat(3, 3, 0.5));
                let sources = [
                    (Block::Robot, jr.as_ref()),
                    (Block::Id(local[0]), jl.as_ref()),
                ];
                let added = Mat::<f64>::from_fn(3, 3, |a, b| if a == b { 0.1 } else { 0.0 });
                let x = full
                    .insert_landmark(&[3.0, 2.0, 1.0], &[], &sources, added.as_ref())
                    .unwrap();
                let y = area
                    .insert_landmark(&[3.0, 2.0, 1.0], &[], &sources, added.as_ref())
                    .unwrap();
                assert_eq!(x, y);
                local.push(x);
            }
            assert_area_matches(&area, &full, &local);
        }
        // Until the global update, the full filter has not moved at all.
        if phase == 0 {
            assert_close(&compressed, &before, "before the global update");
        }
        compressed.apply_local(&mut area).unwrap();
        assert_close(&compressed, &full, &format!("after global update {phase}"));
    }
    // Blocks outside the area really moved (the comparison is not of unchanged blocks).
    let far = ids[35];
    let moved = (compressed.block_mean(far).unwrap()[0] - before.block_mean(far).unwrap()[0]).abs();
    assert!(moved > 1e-6, "outside block moved by {moved}");
}

#[test]
fn errors_leave_the_area_and_the_filter_unchanged() {
    let mut rng = Rng(5);
    let (mut ekf, ids) = world(&mut rng);
    assert!(matches!(
        ekf.local_area(&[ids[1], ids[2], ids[1]]),
        Err(EkfError::DuplicateBlock(id)) if id == ids[1]
    ));
    assert!(matches!(
        ekf.local_area(&[BlockId(999)]),
        Err(EkfError::UnknownBlock(_))
    ));
    let mut full = ekf.clone();
    let mut area = ekf.local_area(&ids[0..4]).unwrap();
    // An observation of a block outside the area is refused, the area unchanged.
    let outside = step(&mut rng, ekf.robot_mean(), &[ids[0], ids[20]]);
    assert!(matches!(area.update(&outside.obs), Err(EkfError::UnknownBlock(id)) if id == ids[20]));
    let s = step(&mut rng, ekf.robot_mean(), &[ids[1], ids[3]]);
    area.update(&s.obs).unwrap();
    full.update(&s.obs).unwrap();
    // A filter changed since the area opened refuses it, and stays as it was.
    let mut changed = ekf.clone();
    changed.set_robot_mean(&[0.0, 0.0, 0.0]).unwrap();
    let kept = changed.clone();
    assert!(matches!(
        changed.apply_local(&mut area),
        Err(EkfError::StaleArea)
    ));
    assert_close(&changed, &kept, "after a refused global update");
    // The area is still good for its own filter.
    ekf.apply_local(&mut area).unwrap();
    assert_close(&ekf, &full, "after the refusals");
    // And once applied it restarted from the filter: applying again changes nothing.
    let again = ekf.clone();
    ekf.apply_local(&mut area).unwrap();
    assert_close(&ekf, &again, "applied twice");
}
