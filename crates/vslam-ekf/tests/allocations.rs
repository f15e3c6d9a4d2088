//! A warm update allocates nothing: a counting global allocator around the calls a
//! pipeline makes every step — refill a reused batch, gate each observation by its NIS,
//! the stacked update, a sequential update (a batch of one), a prediction. (One test in
//! this binary, so that no other test's allocations are counted.)

use std::alloc::System;

use faer::Mat;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use vslam_ekf::{Block, Ekf, Observations};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

#[test]
fn a_warm_step_allocates_nothing() {
    let p0 = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.1 } else { 0.0 });
    let mut ekf = Ekf::with_capacity(&[0.0, 0.0, 0.0], p0.as_ref(), &[2], 3 + 3 * 300).unwrap();
    let j = Mat::<f64>::from_fn(3, 3, |i, k| if i == k { 1.0 } else { 0.1 });
    let added = Mat::<f64>::identity(3, 3);
    let ids: Vec<_> = (0..300)
        .map(|i| {
            let mean = [i as f64, 1.0, 0.5];
            ekf.insert_landmark(&mean, &[], &[(Block::Robot, j.as_ref())], added.as_ref())
                .unwrap()
        })
        .collect();
    let h_r = Mat::<f64>::from_fn(2, 3, |i, k| 0.1 * (i + k) as f64 - 0.2);
    let h_l = Mat::<f64>::from_fn(2, 3, |i, k| if i == k { 1.0 } else { 0.05 });
    let r = Mat::<f64>::from_fn(2, 2, |i, k| if i == k { 0.01 } else { 0.0 });
    let g = Mat::<f64>::identity(3, 3);
    let q = Mat::<f64>::from_fn(3, 3, |i, k| if i == k { 1e-4 } else { 0.0 });
    let (mut batch, mut one) = (Observations::new(), Observations::new());
    let mut step = |ekf: &mut Ekf, k: usize| {
        let m = ekf.robot_mean();
        let x = [m[0] + 1e-3, m[1], m[2]];
        ekf.predict(&x, g.as_ref(), q.as_ref()).unwrap();
        batch.clear();
        for id in ids.iter().skip(k % 7).step_by(15) {
            let y = [1e-3 * k as f64, -1e-3];
            let jac = [(Block::Robot, h_r.as_ref()), (Block::Id(*id), h_l.as_ref())];
            batch.push(&y, &jac, r.as_ref()).unwrap();
        }
        let mut gated = 0.0;
        for i in 0..batch.len() {
            gated += ekf.nis(&batch, i).unwrap();
        }
        assert!(gated.is_finite());
        ekf.update(&batch).unwrap();
        one.clear();
        one.push_from(&batch, 0);
        ekf.update(&one).unwrap();
    };
    for k in 0..5 {
        step(&mut ekf, k); // warm-up: the buffers grow to their largest size
    }
    let region = Region::new(GLOBAL);
    for k in 5..25 {
        step(&mut ekf, k);
    }
    let stats = region.change();
    assert_eq!(
        (stats.allocations, stats.reallocations),
        (0, 0),
        "a warm step allocated: {stats:?}"
    );
}
