//! The thread count of [`UpdateOptions`] changes how an update's covariance kernel is run,
//! never its result: updates on one and on several threads give the same mean and
//! covariance bit for bit, for the streaming kernel (one observation, rank 2) and the
//! tiled one (twenty observations, rank 40), in a state large enough to be split.

use faer::Mat;
use vslam_ekf::{Block, Ekf, Observations, UpdateOptions};

/// A deterministic generator for the problem's numbers.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// 300 correlated 3-D landmarks (state dimension 903, above the parallel threshold).
fn map(rng: &mut Lcg) -> (Ekf, Vec<vslam_ekf::BlockId>) {
    let p0 = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.1 } else { 0.0 });
    let mut ekf = Ekf::new(&[0.0; 3], p0.as_ref(), &[2]).unwrap();
    let added = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.5 } else { 0.0 });
    let ids = (0..300)
        .map(|i| {
            let j = Mat::from_fn(3, 3, |a, b| rng.next() + if a == b { 1.0 } else { 0.0 });
            ekf.insert_landmark(
                &[i as f64, 1.0, 0.5],
                &[],
                &[(Block::Robot, j.as_ref())],
                added.as_ref(),
            )
            .unwrap()
        })
        .collect();
    (ekf, ids)
}

fn batch(ids: &[vslam_ekf::BlockId], m: usize, rng: &mut Lcg) -> Observations {
    let mut obs = Observations::new();
    let noise = Mat::<f64>::from_fn(2, 2, |i, j| if i == j { 0.01 } else { 0.0 });
    for i in 0..m {
        let hr = Mat::from_fn(2, 3, |_, _| rng.next());
        let hl = Mat::from_fn(2, 3, |_, _| rng.next());
        let y = [0.01 * rng.next(), 0.01 * rng.next()];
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
    let mut rng = Lcg(7);
    let (ekf0, ids) = map(&mut rng);
    for m in [1, 20] {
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
