//! The covariance guarantee (issue 17): after every accepted operation P is finite,
//! exactly symmetric and has no negative variance, and an operation that f64 cannot carry
//! out to the precision guard's tolerance is refused ([`EkfError::PrecisionLoss`]) with the
//! filter bit-for-bit unchanged. Checked on the fuzzer's case (five predicts inflating P to
//! ~1e13, then an update over a block) and on 10⁵ random operations of every kind with
//! variances from 1e-6 to 1e13: under the strict guard (1e-9) also positive semidefinite
//! after every accepted one (smallest eigenvalue ≥ −[`PSD_TOL`] × largest |eigenvalue|).
//! The tallies are printed (`--nocapture`).

#![allow(clippy::print_stdout)]

mod common;
mod reference;

use common::{Rng, random_insert};
use faer::{Mat, MatRef};
use vslam_ekf::{Block, BlockId, Ekf, EkfError, Observations, UpdateOptions};

/// Relative slack of the eigenvalue check under the strict guard (1e-9). Each accepted
/// operation's own rounding is then bounded by ~1e-9 of its result in correlation
/// coordinates (so by ~1e-9 × n of the largest eigenvalue), but errors already in P can be
/// amplified by later updates that shrink correlated variances; the guard does not bound
/// that. Measured worst λ_min / max|λ| over the 10⁵ operations below: −1.8e-7 (standard
/// form, seed 17), −1.1e-9 (Joseph, seed 18); with the default guard (1e-6) −0.59 and
/// −0.76, with a guard of 1e-8 −2e-2; without any guard negative variances. The
/// eigensolver's own error on 15×15 is ~1e-15.
const PSD_TOL: f64 = 1e-6;

/// Mean and covariance bits.
fn bits(e: &Ekf) -> (Vec<u64>, Vec<u64>) {
    let p = e.covariance().to_mat();
    let p = p.as_ref();
    let mut pb = Vec::with_capacity(p.nrows() * p.ncols());
    for j in 0..p.ncols() {
        for i in 0..p.nrows() {
            pb.push(p[(i, j)].to_bits());
        }
    }
    (e.mean().iter().map(|x| x.to_bits()).collect(), pb)
}

/// Finite, exactly symmetric, no negative variance, λ_min ≥ −PSD_TOL·max|λ|. Returns
/// λ_min / max|λ| (0 for a zero P).
fn assert_covariance(p: MatRef<'_, f64>, ctx: &str) -> f64 {
    check_covariance(p, Some(PSD_TOL), ctx)
}

/// As [`assert_covariance`], the eigenvalue bound only with `tol`.
fn check_covariance(p: MatRef<'_, f64>, tol: Option<f64>, ctx: &str) -> f64 {
    let n = p.nrows();
    for j in 0..n {
        assert!(p[(j, j)] >= 0.0, "{ctx}: variance {} at {j}", p[(j, j)]);
        for i in 0..n {
            assert!(p[(i, j)].is_finite(), "{ctx}: P({i},{j}) = {}", p[(i, j)]);
            assert_eq!(
                p[(i, j)].to_bits(),
                p[(j, i)].to_bits(),
                "{ctx}: P not exactly symmetric at ({i},{j})"
            );
        }
    }
    let ev = p.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
    let (lo, hi) = (ev[0], ev[n - 1].abs().max(ev[0].abs()));
    if hi == 0.0 {
        return 0.0;
    }
    assert!(
        lo >= -tol.unwrap_or(f64::INFINITY) * hi,
        "{ctx}: smallest eigenvalue {lo:e}, largest |λ| {hi:e}"
    );
    lo / hi
}

/// log-uniform in [lo, hi].
fn log_uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    (rng.uniform(lo.ln(), hi.ln())).exp()
}

/// A random SPD matrix with eigenvalues log-uniform in [lo, hi] (a random rotation of
/// them), symmetrized.
fn spd_spread(rng: &mut Rng, d: usize, lo: f64, hi: f64) -> Mat<f64> {
    let q = rng.mat(d, d, 1.0).qr().compute_Q();
    let l: Vec<f64> = (0..d).map(|_| log_uniform(rng, lo, hi)).collect();
    let s = Mat::from_fn(d, d, |i, j| {
        (0..d).map(|t| q[(i, t)] * l[t] * q[(j, t)]).sum::<f64>()
    });
    Mat::from_fn(d, d, |i, j| 0.5 * (s[(i, j)] + s[(j, i)]))
}

/// A random covariance with eigenvalues log-uniform between 1e-6 and a top that is itself
/// log-uniform in [1e-6, 1e13].
fn random_cov(rng: &mut Rng, d: usize) -> Mat<f64> {
    let top = log_uniform(rng, 1e-6, 1e13);
    spd_spread(rng, d, 1e-6, top)
}

/// A linear observation z = Σ H_b x_b + v over some blocks, so that the iterated update can
/// relinearize it at any iterate.
struct Linear {
    z: Vec<f64>,
    blocks: Vec<(Block, Mat<f64>)>,
    noise: Mat<f64>,
}

impl Linear {
    fn residual(&self, at: &Ekf) -> Vec<f64> {
        let mut y = self.z.clone();
        for (b, h) in &self.blocks {
            let x = at.block_mean(*b).unwrap();
            for (r, yr) in y.iter_mut().enumerate() {
                *yr -= (0..x.len()).map(|c| h[(r, c)] * x[c]).sum::<f64>();
            }
        }
        y
    }

    fn push(&self, at: &Ekf, out: &mut Observations) -> bool {
        let hs: Vec<(Block, MatRef<'_, f64>)> =
            self.blocks.iter().map(|(b, h)| (*b, h.as_ref())).collect();
        out.push(&self.residual(at), &hs, self.noise.as_ref())
            .is_ok()
    }
}

/// A random linear observation over 1–3 distinct blocks of `ekf`, dimension 1–3, noise
/// eigenvalues log-uniform in [lo, hi].
fn random_linear(rng: &mut Rng, ekf: &Ekf, lo: f64, hi: f64) -> Linear {
    let all: Vec<Block> = core::iter::once(Block::Robot)
        .chain(ekf.blocks().map(|b| Block::Id(b.0)))
        .collect();
    let m = 1 + rng.below(3);
    let mut blocks: Vec<(Block, Mat<f64>)> = Vec::new();
    for _ in 0..1 + rng.below(3) {
        let b = all[rng.below(all.len())];
        if blocks.iter().all(|(c, _)| *c != b) {
            let d = ekf.block_dim(b).unwrap();
            blocks.push((b, rng.jac(m, d)));
        }
    }
    let mut z = vec![0.0; m];
    for (b, h) in &blocks {
        let x = ekf.block_mean(*b).unwrap();
        for (r, zr) in z.iter_mut().enumerate() {
            *zr += (0..x.len()).map(|c| h[(r, c)] * x[c]).sum::<f64>();
        }
    }
    for zr in &mut z {
        *zr += rng.uniform(-0.1, 0.1);
    }
    Linear {
        z,
        blocks,
        noise: spd_spread(rng, m, lo, hi),
    }
}

fn batch_of(lin: &[Linear], ekf: &Ekf) -> Observations {
    let mut obs = Observations::new();
    for l in lin {
        assert!(l.push(ekf, &mut obs));
    }
    obs
}

/// A filter with a 3-D robot (heading an angle) and three 3-D landmarks, variances O(1).
fn small_map(rng: &mut Rng, joseph: bool) -> (Ekf, Vec<BlockId>) {
    let mut ekf = Ekf::new(&[0.0; 3], Mat::<f64>::identity(3, 3).as_ref(), &[2])
        .unwrap()
        .with_options(UpdateOptions {
            joseph,
            ..Default::default()
        });
    let mut ids = Vec::new();
    for _ in 0..3 {
        let (mean, angles, sources, added) = random_insert(rng, &ekf, 3);
        let srcs: Vec<(Block, MatRef<'_, f64>)> =
            sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
        ids.push(
            ekf.insert_landmark(&mean, &angles, &srcs, added.as_ref())
                .unwrap(),
        );
    }
    (ekf, ids)
}

/// The fuzzer's sequence: five predicts with G ≈ 20·I inflate the robot block to ~1e13,
/// then a precise (R = 1e-6) update over the robot and a landmark. Before the precision
/// guard this was accepted with negative variances (down to −69 here; −0.0013 in the
/// fuzzer's report). Now each such update is refused, naming the variance, with the filter
/// unchanged; the updates that are accepted leave P a covariance.
fn fuzzer_case(rng: &mut Rng, ekf: &mut Ekf, lm: BlockId) -> Result<(), EkfError> {
    let r = ekf.robot_dim();
    for _ in 0..5 {
        let g = Mat::from_fn(
            r,
            r,
            |i, j| {
                if i == j { 20.0 } else { rng.uniform(-1.0, 1.0) }
            },
        );
        let q = rng.spd(r, 1e3, 1.0);
        ekf.predict(&rng.vec(r, 1.0), g.as_ref(), q.as_ref())
            .unwrap();
    }
    assert!(ekf.covariance()[(0, 0)] > 1e12);
    let mut obs = Observations::new();
    let (h_r, h_l) = (rng.jac(3, r), rng.mat(3, 3, 1.0));
    let noise = Mat::from_fn(3, 3, |i, j| if i == j { 1e-6 } else { 0.0 });
    obs.push(
        &rng.vec(3, 0.1),
        &[(Block::Robot, h_r.as_ref()), (Block::Id(lm), h_l.as_ref())],
        noise.as_ref(),
    )
    .unwrap();
    let before = bits(ekf);
    let res = ekf.update(&obs).map(|_| ());
    match &res {
        Ok(()) => {
            assert_covariance(ekf.covariance().to_mat().as_ref(), "accepted 1e13 update");
        }
        Err(e) => assert_eq!(bits(ekf), before, "refused update changed the filter ({e})"),
    }
    res
}

#[test]
fn the_fuzzers_1e13_case_is_refused_and_leaves_the_filter_unchanged() {
    for joseph in [false, true] {
        let mut refused = 0;
        for seed in 0..50 {
            let mut rng = Rng(seed);
            let (mut ekf, ids) = small_map(&mut rng, joseph);
            match fuzzer_case(&mut rng, &mut ekf, ids[0]) {
                Ok(()) => {}
                Err(
                    e @ EkfError::PrecisionLoss {
                        value,
                        bound,
                        tolerance,
                        ..
                    },
                ) => {
                    assert!(bound > tolerance * value, "{e}");
                    let msg = e.to_string();
                    assert!(msg.starts_with("updated covariance: "), "{msg}");
                    assert!(msg.contains(&format!("{value}")), "{msg}");
                    refused += 1;
                }
                Err(e) => panic!("unexpected error {e}"),
            }
        }
        // A variance of ~1e13 cannot be brought down to ~1e-6 in f64.
        assert_eq!(refused, 50, "joseph {joseph}");
    }
}

#[derive(Debug, Default)]
struct Tally {
    accepted: [usize; 9],
    refused: [usize; 9],
    worst: f64,
    worst_op: [f64; 9],
}

const OPS: [&str; 9] = [
    "predict",
    "update",
    "update over blocks",
    "iterated update",
    "insert_landmark",
    "clone_block",
    "inflate",
    "marginalize",
    "1e13 case",
];

/// One random operation of kind `op` (its accepted/refused outcome).
fn random_op(rng: &mut Rng, ekf: &mut Ekf, op: usize) -> Result<(), EkfError> {
    let r = ekf.robot_dim();
    let ids: Vec<BlockId> = ekf.blocks().map(|b| b.0).collect();
    let all: Vec<Block> = core::iter::once(Block::Robot)
        .chain(ids.iter().map(|&i| Block::Id(i)))
        .collect();
    let (lo, hi) = (1e-6_f64, 1e13_f64);
    match op {
        0 => {
            // G near the identity scaled by 0.5–20 (as far as the robot's variances stay
            // below 1e13), Q with eigenvalues log-uniform up to anywhere in [1e-6, 1e13].
            let vmax = (0..r)
                .map(|i| ekf.covariance()[(i, i)])
                .fold(1e-300, f64::max);
            let scale = log_uniform(rng, 0.5, 20.0).min((1e13 / vmax).sqrt().max(0.5));
            let g = rng.jac(r, r);
            let g = Mat::from_fn(r, r, |i, j| scale * g[(i, j)]);
            let q = random_cov(rng, r);
            ekf.predict(&rng.vec(r, 2.0), g.as_ref(), q.as_ref())
        }
        1..=3 => {
            // Noise of any magnitude in [1e-6, 1e13], or (half the time) 1e-6 to 1e2 times
            // the largest variance, so that updates can bring a large P back down.
            let count = if op == 1 { 1 } else { 1 + rng.below(5) };
            let noise_hi = if rng.below(2) == 0 {
                log_uniform(rng, lo, hi)
            } else {
                let pmax = (0..ekf.dim())
                    .map(|i| ekf.covariance()[(i, i)])
                    .fold(lo, f64::max);
                (pmax * log_uniform(rng, 1e-6, 1e2)).clamp(lo, hi)
            };
            let lin: Vec<Linear> = (0..count)
                .map(|_| random_linear(rng, ekf, lo.min(noise_hi), noise_hi))
                .collect();
            let obs = batch_of(&lin, ekf);
            if op == 3 {
                ekf.update_iterated(&obs, 1 + rng.below(4), |at, out| {
                    lin.iter().all(|l| l.push(at, out))
                })
                .map(|_| ())
            } else {
                ekf.update(&obs).map(|_| ())
            }
        }
        4 => {
            let d = 1 + rng.below(3);
            let (mean, angles, sources, _) = random_insert(rng, ekf, d);
            let added = random_cov(rng, d);
            let srcs: Vec<(Block, MatRef<'_, f64>)> =
                sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
            ekf.insert_landmark(&mean, &angles, &srcs, added.as_ref())
                .map(|_| ())
        }
        5 => {
            let b = all[rng.below(all.len())];
            let d = ekf.block_dim(b).unwrap();
            let start = rng.below(d);
            let end = start + 1 + rng.below(d - start);
            ekf.clone_block(b, start..end).map(|_| ())
        }
        6 => {
            let b = all[rng.below(all.len())];
            let d = ekf.block_dim(b).unwrap();
            let added = random_cov(rng, d);
            ekf.inflate(b, added.as_ref())
        }
        7 if !ids.is_empty() => ekf.marginalize(ids[rng.below(ids.len())]),
        8 if !ids.is_empty() => {
            let lm = ids[rng.below(ids.len())];
            (0..5).try_for_each(|_| {
                let g = Mat::from_fn(
                    r,
                    r,
                    |i, j| {
                        if i == j { 20.0 } else { rng.uniform(-1.0, 1.0) }
                    },
                );
                ekf.predict(&rng.vec(r, 1.0), g.as_ref(), rng.spd(r, 1e3, 1.0).as_ref())
            })?;
            let lin = random_linear(rng, ekf, 1e-6, 1e-6);
            let mut lin = lin;
            lin.blocks
                .retain(|(b, _)| *b != Block::Robot && *b != Block::Id(lm));
            lin.blocks
                .insert(0, (Block::Robot, rng.jac(lin.z.len(), r)));
            let d = ekf.block_dim(lm).unwrap();
            lin.blocks
                .push((Block::Id(lm), rng.mat(lin.z.len(), d, 1.0)));
            check_covariance(
                ekf.covariance().to_mat().as_ref(),
                None,
                "after the 1e13 predicts",
            );
            let snap = bits(ekf);
            let res = ekf.update(&batch_of(&[lin], ekf)).map(|_| ());
            if let Err(e) = &res {
                assert_eq!(
                    bits(ekf),
                    snap,
                    "the refused 1e13 update ({e}) changed the filter"
                );
            }
            res
        }
        _ => Ok(()),
    }
}

fn run(seed: u64, ops: usize, joseph: bool, strict: bool) -> Tally {
    let mut rng = Rng(seed);
    let (mut ekf, _) = small_map(&mut rng, joseph);
    if strict {
        ekf.set_variance_accuracy(STRICT).unwrap();
    }
    let tol = strict.then_some(PSD_TOL);
    let mut tally = Tally::default();
    for step in 0..ops {
        // Every 1000th operation is the fuzzer's sequence; the rest are uniform over kinds.
        let op = if step % 1000 == 999 { 8 } else { rng.below(8) };
        // A state at its dimension cap (15) marginalizes instead of growing.
        let op = if (op == 4 || op == 5) && ekf.dim() + 3 > 15 {
            7
        } else {
            op
        };
        let before = ekf.clone();
        let snap = bits(&ekf);
        match random_op(&mut rng, &mut ekf, op) {
            Ok(()) => {
                tally.accepted[op] += 1;
                let ratio = check_covariance(
                    ekf.covariance().to_mat().as_ref(),
                    tol,
                    &format!("step {step} ({}) accepted", OPS[op]),
                );
                tally.worst = tally.worst.min(ratio);
                tally.worst_op[op] = tally.worst_op[op].min(ratio);
            }
            Err(e) => {
                tally.refused[op] += 1;
                if op == 8 {
                    // Its predicts were accepted (and checked) before its update was
                    // refused, which changed nothing (checked in `random_op`); go back to
                    // before the sequence so that P does not stay at 1e13.
                    ekf = before;
                } else {
                    assert_eq!(
                        bits(&ekf),
                        snap,
                        "step {step} ({}) refused ({e}) but changed the filter",
                        OPS[op]
                    );
                }
            }
        }
        // Keep the map from collapsing to the robot.
        if ekf.num_blocks() == 0 {
            let (mean, angles, sources, added) = random_insert(&mut rng, &ekf, 3);
            let srcs: Vec<(Block, MatRef<'_, f64>)> =
                sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
            if ekf
                .insert_landmark(&mean, &angles, &srcs, added.as_ref())
                .is_ok()
            {
                check_covariance(
                    ekf.covariance().to_mat().as_ref(),
                    tol,
                    "re-inserted landmark",
                );
            }
        }
    }
    tally
}

/// The strict precision guard under which the 10⁵ operations are checked PSD.
const STRICT: f64 = 1e-9;

/// 10⁵ random accepted-or-refused operations (every kind, variances from 1e-6 to 1e13,
/// every 1000th one the fuzzer's 1e13 sequence), half with the standard update and half
/// with the Joseph form, under the strict guard (1e-9): after each accepted one P is
/// checked in full (finite, exactly symmetric, no negative variance, λ_min ≥ −PSD_TOL ×
/// max|λ|), after each refused one the filter is checked unchanged.
#[test]
fn covariance_stays_psd_over_1e5_random_operations() {
    let mut total = 0;
    for (seed, joseph) in [(17u64, false), (18, true)] {
        let t = run(seed, 50_000, joseph, true);
        report(&t, joseph, "strict");
        // Every kind was exercised and accepted often; the 1e13 sequence was refused.
        assert!(t.accepted[..8].iter().all(|&a| a >= 400), "{t:?}");
        assert!(t.refused[8] > 0, "{t:?}");
        total += t.accepted.iter().sum::<usize>() + t.refused.iter().sum::<usize>();
    }
    assert_eq!(total, 100_000);
}

/// The same 10⁵ operations under the default guard (1e-6): P stays finite, exactly
/// symmetric and without a negative variance, refusals change nothing, the 1e13 sequence
/// is refused — but the smallest eigenvalue is not bounded (measured, printed): errors
/// accepted at 1e-6 of a variance compound through later updates.
#[test]
fn default_guard_keeps_variances_non_negative_over_1e5_random_operations() {
    for (seed, joseph) in [(17u64, false), (18, true)] {
        let t = run(seed, 50_000, joseph, false);
        report(&t, joseph, "default");
        assert!(t.accepted[..8].iter().all(|&a| a >= 400), "{t:?}");
        assert!(t.refused[8] > 0, "{t:?}");
    }
}

fn report(t: &Tally, joseph: bool, guard: &str) {
    let accepted: usize = t.accepted.iter().sum();
    let refused: usize = t.refused.iter().sum();
    println!(
        "{guard} guard, joseph {joseph}: {accepted} accepted, {refused} refused, worst λ_min/max|λ| {:e}",
        t.worst
    );
    for (k, name) in OPS.iter().enumerate() {
        println!(
            "  {name:>20}: {:>6} accepted {:>6} refused, worst {:e}",
            t.accepted[k], t.refused[k], t.worst_op[k]
        );
    }
}

#[test]
fn the_tolerance_is_checked() {
    let mut e = Ekf::new(&[0.0], Mat::<f64>::identity(1, 1).as_ref(), &[]).unwrap();
    assert_eq!(e.variance_accuracy(), vslam_ekf::DEFAULT_VARIANCE_ACCURACY);
    for bad in [0.0, -1.0, 0.6, f64::NAN] {
        assert!(matches!(
            e.set_variance_accuracy(bad),
            Err(EkfError::InvalidTolerance(_))
        ));
        assert_eq!(e.variance_accuracy(), 1e-6);
    }
    assert_eq!(
        EkfError::InvalidTolerance(0.6).to_string(),
        "variance accuracy 0.6 is not in (0, 0.5]"
    );
    e.set_variance_accuracy(0.5).unwrap();
    assert_eq!(e.variance_accuracy(), 0.5);
}
