//! The thread count of [`UpdateOptions`] changes how an update's covariance kernel is run,
//! never its result: updates on one and on several threads give the same mean and
//! covariance bit for bit, for the streaming kernel (one observation, rank 2) and the
//! tiled one (twenty observations, rank 40; two hundred, rank 400, whose triangular solve
//! for W runs in parallel too), in a state large enough to be split.

mod common;
mod reference;

use common::{Rng, correlated_map};
use faer::Mat;
use vslam_ekf::{Block, Ekf, Observations, UpdateOptions};

fn batch(ids: &[vslam_ekf::BlockId], m: usize, rng: &mut Rng) -> Observations {
    let mut obs = Observations::new();
    let noise = Mat::<f64>::from_fn(2, 2, |i, j| if i == j { 0.01 } else { 0.0 });
    for i in 0..m {
        let (hr, hl) = (rng.mat(2, 3, 1.0), rng.mat(2, 3, 1.0));
        let y = [rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005)];
        let id = ids[i * ids.len() / m];
        obs.push(
            &y,
            &[(Block::Robot, hr.as_ref()), (Block::Id(id), hl.as_ref())],
            noise.as_ref(),
        )
        .unwrap();
    }
    obs
}

fn bits(ekf: &Ekf) -> (Vec<u64>, Vec<u64>) {
    let p = ekf.covariance().to_mat();
    let p = p.as_ref();
    let cov = (0..p.ncols())
        .flat_map(|j| (0..p.nrows()).map(move |i| p[(i, j)].to_bits()))
        .collect();
    (ekf.mean().iter().map(|x| x.to_bits()).collect(), cov)
}

#[test]
fn updates_on_several_threads_equal_the_single_threaded_ones_bit_for_bit() {
    let mut rng = Rng(7);
    // 300 landmarks: state dimension 903, above the parallel threshold.
    let (ekf0, ids) = correlated_map(&mut rng, 300);
    for m in [1, 20, 200] {
        let obs = batch(&ids, m, &mut rng);
        for joseph in [false, true] {
            let run = |threads| {
                let mut ekf = ekf0.clone().with_options(UpdateOptions { joseph, threads });
                ekf.update(&obs).unwrap();
                bits(&ekf)
            };
            let one = run(1);
            for threads in [0, 2, 3] {
                assert!(
                    run(threads) == one,
                    "m = {m}, joseph = {joseph}, threads = {threads}"
                );
            }
            // And the update did something (the comparison is not of two unchanged filters).
            assert!(one != bits(&ekf0));
        }
    }
}
