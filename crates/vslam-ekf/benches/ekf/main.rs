//! The estimator's benchmark (`cargo bench -p vslam-ekf --bench ekf`, or
//! `cargo xtask bench-ekf`, which also writes `target/bench/ekf.json`).
//!
//! Question asked: how close to this machine's limits do predict, the sequential update,
//! the stacked (block) update and the naive dense update run, as the map grows?
//!
//! Setting: robot dimension r = 3, N point landmarks of dimension d = 3 (n = 3 + 3N),
//! observations of dimension 2, each over the robot block and one landmark block;
//! N = 10, 100, 1000, 3000 and m = 1, 20 observations (of distinct landmarks) per step,
//! plus one N = 10,000 step (predict + block update of m = 20) timed with three samples,
//! reporting its memory. The filter kernels run on one core (`Par::Seq`) except in the
//! `-2threads` cases (`UpdateOptions::threads = 2`, rayon's pool); the naive reference is
//! run with faer's global parallelism set to `Par::Seq`.
//!
//! Whole steps (`step`, `step-2threads`, [`Stepper`]): predict, a block update of m = 20,
//! a clone of the robot's pose, a landmark inserted from the robot, the previous step's
//! clone marginalized — at every N, and three samples of each at N = 10,000. The one-thread
//! step's layout operations are also timed inside it and recorded on their own
//! (`clone`, `insert`, `marginalize`, `m_obs` = 0), each against the bytes it must move
//! (`steps::layout_bytes`) over the triad bandwidth.
//!
//! The compressed EKF ([`Local`], `compressed-local` and `compressed-global`): a local
//! area of the robot and the 20 observed landmarks; a local step is predict, the block
//! update and an insertion in the area; a global update ([`Ekf::apply_local`]) follows
//! ten local steps. At N = 1000 and 3000 the bench also runs the same ten steps on a copy
//! of the full filter and prints (and writes as `compressed_vs_full`) the largest
//! relative differences of the mean and covariance after the global update.
//!
//! Each timed update is what a pipeline does each step: it refills one reused
//! [`Observations`] batch (`clear`, then one `push` per observation) and calls
//! [`Ekf::update`] on it. The block update pushes the m observations into one batch; the
//! sequential update pushes one observation per batch and updates m times (so "block",
//! m = 1 and "sequential", m = 1 are the same call, both kept as records).
//!
//! In the same run the bench measures
//! - memory bandwidth B: a STREAM triad a[i] = b[i] + s·c[i] over three arrays of 2²⁵
//!   doubles (768 MiB in all, far beyond any cache), counted as STREAM does, 24 bytes per
//!   element (write-allocate traffic not counted), best of 5;
//! - matmul throughput F: faer's dense matmul C = A·B of 1000×1000 matrices, `Par::Seq`,
//!   2·1000³ flops per product, best of 3;
//! - at N = 1000, the heap allocations (allocations + reallocations, counted by the
//!   `stats_alloc` global allocator) per block update (m = 20) in the steady state: over
//!   many iterations after a few warm-up ones (which may grow buffers), of the batch
//!   refill + update and of the update alone;
//!
//! and prints each case's median beside its lower bound and their ratio. The models:
//! - predict (run back to back, so its rows and columns stay in cache up to N = 3000; the
//!   N = 10,000 step measures it cold, after an update): bytes = 2·(8·r·n) (the r
//!   contiguous columns P_:,R read and written; the robot's rows are in the upper
//!   triangle, which the filter does not keep) → bound = bytes / B;
//! - one update with k = Σ mᵢ stacked measurement rows (k = 2 for one observation, 40 for
//!   m = 20): bytes = 8·n² (every entry of one triangle of P read and written once — the
//!   least any update must move; the filter keeps the lower triangle) + 8·n·(r + d) per
//!   observation (the two column blocks gathered for P Hᵀ); flops = n²·k (the multiply-adds of one triangle of the
//!   rank-k product, 2 flops each, n(n+1)/2·k·2 ≈ n²k) → bound = max(bytes / B, flops / F);
//!   the batch refill (O(m), no n) is not in the bound;
//! - m sequential updates: m times the bound of one (k = 2) update;
//! - a whole step: predict's bound + the update's (the clone, the insertion and the
//!   marginalization of a clone at the end of the state move O(n) bytes, not counted);
//! - a global update of the compressed EKF: bytes 8·n², flops n²·n_a0 (the rank of its
//!   P_BB correction, the area's starting dimension 63) → max of the two; a local step is
//!   given the bound of a whole step at the area's dimension (it is O(n_a²), not O(n²):
//!   its target is absolute, ≤ 2 ms);
//! - on two threads: the same models with the two-thread triad (each thread on its half of
//!   the three arrays) and faer's matmul on `Par::rayon(2)`;
//! - the naive dense update is given the bound of the task it performs (the same as the
//!   fast update with the same m), so its ratio says how far it is from the machine's limit.
//!
//! Environment: `EKF_BENCH_JSON=<path>` writes the records as JSON (the N = 1000, m = 20
//! block record carries `allocations` and `allocations_including_batch_refill`, per
//! update); `EKF_BENCH_N=10,100` restricts the map sizes; `EKF_BENCH_BIG=0` skips the
//! N = 10,000 case.

#![allow(clippy::print_stdout, clippy::print_stderr, missing_docs)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode};
use faer::{Mat, Par};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;
use vslam_ekf::{Block, BlockId, Ekf, Observations};

#[path = "../../tests/reference/mod.rs"]
mod reference;

use reference::RefObs;

mod machine;
mod report;
mod steps;

use machine::{Machine, matmul_throughput, vm_status};
use report::report;
use steps::{
    LAYOUT_OPS, Local, Stepper, bound_global, bound_step, compressed_difference, layout_bytes,
    two_threads,
};

/// Counts every heap allocation of the bench (for the allocations per update).
#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

const R: usize = 3;
const D: usize = 3;
const M: usize = 2;
const SAMPLES: usize = 10;

/// A deterministic LCG for the synthetic problems.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
    fn mat(&mut self, r: usize, c: usize) -> Mat<f64> {
        Mat::from_fn(r, c, |i, j| self.next() + if i == j { 1.0 } else { 0.0 })
    }
}

/// A map of `n_lm` 3-D landmarks, each inserted from the robot pose (so all correlated),
/// with room for `spare` more state components.
fn build(n_lm: usize, spare: usize, rng: &mut Lcg) -> (Ekf, Vec<BlockId>) {
    let n = R + D * n_lm;
    let p0 = Mat::<f64>::from_fn(R, R, |i, j| if i == j { 0.1 } else { 0.0 });
    let mut ekf =
        Ekf::with_capacity(&[0.0, 0.0, 0.0], p0.as_ref(), &[2], n + spare).expect("filter");
    let added = Mat::<f64>::from_fn(D, D, |i, j| if i == j { 0.5 } else { 0.0 });
    let mut ids = Vec::with_capacity(n_lm);
    for i in 0..n_lm {
        let j = rng.mat(D, R);
        let mean = [i as f64, 1.0, 0.5];
        ids.push(
            ekf.insert_landmark(&mean, &[], &[(Block::Robot, j.as_ref())], added.as_ref())
                .expect("insert"),
        );
    }
    (ekf, ids)
}

/// `m` observations of distinct landmarks spread over the map, each over the robot block
/// and one landmark block (owned, so that each step can push them into a batch).
fn observations(ids: &[BlockId], m: usize, rng: &mut Lcg) -> Vec<RefObs> {
    (0..m)
        .map(|i| {
            let id = ids[(i * ids.len()) / m];
            let noise = Mat::<f64>::from_fn(M, M, |a, b| if a == b { 0.01 } else { 0.0 });
            let innovation = vec![0.01 * rng.next(), 0.01 * rng.next()];
            let h_robot = rng.mat(M, R);
            let h_landmark = rng.mat(M, D);
            RefObs::new(
                innovation,
                vec![(Block::Robot, h_robot), (Block::Id(id), h_landmark)],
                noise,
            )
        })
        .collect()
}

/// Appends one observation (robot and one landmark block) to `batch`, as a pipeline does:
/// the Jacobians are borrowed from a fixed-size array, no allocation of our own.
fn push(batch: &mut Observations, o: &RefObs) {
    let [(b0, h0), (b1, h1)] = &o.jacobians[..] else {
        unreachable!("two blocks per observation")
    };
    batch
        .push(
            &o.innovation,
            &[(*b0, h0.as_ref()), (*b1, h1.as_ref())],
            o.noise.as_ref(),
        )
        .expect("observation");
}

/// Refills the reused `batch` with `obs` (one step's observations).
fn refill(batch: &mut Observations, obs: &[RefObs]) {
    batch.clear();
    for o in obs {
        push(batch, o);
    }
}

fn bound_predict(n: usize, mc: Machine) -> f64 {
    mc.predict_bound(n, R)
}

/// The update's bound with `nobs` observations, each gathering a robot and a landmark block.
fn bound_update(n: usize, k: usize, nobs: usize, mc: Machine) -> f64 {
    mc.update_bound(n, k, nobs * (R + D))
}

struct Record {
    n_landmarks: usize,
    m_obs: usize,
    method: &'static str,
    median_s: f64,
    bound_s: f64,
    samples: usize,
    allocations: Option<Allocations>,
}

/// Heap allocations (allocations + reallocations) per block update, steady state.
#[derive(Clone, Copy)]
struct Allocations {
    /// Per `update` call alone (the batch already filled).
    update: f64,
    /// Per step: batch refill (`clear` + m `push`) + `update`.
    with_refill: f64,
    /// Per step, of the refill alone, and per `clear` and per `push`.
    refill: f64,
    clear: f64,
    push: f64,
    /// Bytes requested per step (refill + update).
    bytes_with_refill: f64,
    /// Iterations counted (after `WARMUP` uncounted ones).
    iterations: usize,
}

/// Uncounted iterations before the allocation count (they may grow buffers).
const WARMUP: usize = 5;
/// Counted iterations.
const COUNTED: usize = 100;

fn allocs(s: stats_alloc::Stats) -> usize {
    s.allocations + s.reallocations
}

/// Counts the heap allocations of the block update of `obs` on a copy of `ekf0`.
fn count_allocations(ekf0: &Ekf, obs: &[RefObs]) -> Allocations {
    let mut ekf = ekf0.clone();
    let mut batch = Observations::new();
    for _ in 0..WARMUP {
        refill(&mut batch, obs);
        black_box(ekf.update(&batch).expect("update"));
    }
    let per = |count: usize, calls: usize| count as f64 / calls as f64;
    let region = Region::new(GLOBAL);
    for _ in 0..COUNTED {
        refill(&mut batch, obs);
        black_box(ekf.update(&batch).expect("update"));
    }
    let step = region.change();
    let region = Region::new(GLOBAL);
    for _ in 0..COUNTED {
        black_box(ekf.update(&batch).expect("update"));
    }
    let update = allocs(region.change());
    // Bisection of the refill: the whole refill, then `clear` and `push` apart.
    let region = Region::new(GLOBAL);
    for _ in 0..COUNTED {
        refill(&mut batch, obs);
        black_box(&batch);
    }
    let refill_count = allocs(region.change());
    let (mut clear, mut pushes) = (0, 0);
    for _ in 0..COUNTED {
        let region = Region::new(GLOBAL);
        batch.clear();
        clear += allocs(region.change());
        let region = Region::new(GLOBAL);
        for o in obs {
            push(&mut batch, o);
        }
        pushes += allocs(region.change());
    }
    Allocations {
        update: per(update, COUNTED),
        with_refill: per(allocs(step), COUNTED),
        refill: per(refill_count, COUNTED),
        clear: per(clear, COUNTED),
        push: per(pushes, COUNTED * obs.len()),
        bytes_with_refill: per(step.bytes_allocated, COUNTED),
        iterations: COUNTED,
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// Runs one case under criterion and returns the median time per call of its samples.
fn run_case(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    mut f: impl FnMut(),
) -> Option<(f64, usize)> {
    let mut per_call = Vec::new();
    group.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let t = Instant::now();
            for _ in 0..iters {
                f();
            }
            let e = t.elapsed();
            per_call.push(e.as_secs_f64() / iters as f64);
            e
        })
    });
    if per_call.is_empty() {
        return None; // filtered out on the command line
    }
    let start = per_call.len().saturating_sub(SAMPLES);
    let samples = &mut per_call[start..];
    Some((median(samples), samples.len()))
}

/// As [`run_case`], for a call that returns its own timed part.
fn run_timed_case(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    mut f: impl FnMut() -> Duration,
) -> Option<(f64, usize)> {
    let mut per_call = Vec::new();
    group.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let e: Duration = (0..iters).map(|_| f()).sum();
            per_call.push(e.as_secs_f64() / iters as f64);
            e
        })
    });
    if per_call.is_empty() {
        return None;
    }
    let start = per_call.len().saturating_sub(SAMPLES);
    let samples = &mut per_call[start..];
    Some((median(samples), samples.len()))
}

struct BigCase {
    n_landmarks: usize,
    n: usize,
    predict_s: f64,
    update_s: f64,
    bound_update_s: f64,
    matrix_bytes: f64,
    allocated_bytes: f64,
    rss_delta_bytes: Option<f64>,
    peak_rss_bytes: Option<f64>,
}

/// The N = 10,000 case: three samples of predict + block update (m = 20), then three of
/// the block update on two threads and three whole steps ([`Stepper`]) on one and on
/// two threads (records of their own, returned beside the case).
fn big_case(mc: Machine, mc2: Machine) -> (BigCase, Vec<Record>) {
    let n_lm = 10_000;
    let mut rng = Lcg(99);
    let rss0 = vm_status("VmRSS:");
    let t = Instant::now();
    // Room for the steps' landmarks and clones and the global updates' landmarks.
    let (mut ekf, ids) = build(n_lm, 48 * D, &mut rng);
    eprintln!(
        "ekf bench: built N = {n_lm} (n = {}) in {:.1} s",
        ekf.dim(),
        t.elapsed().as_secs_f64()
    );
    let rss1 = vm_status("VmRSS:");
    let obs = observations(&ids, 20, &mut rng);
    let g = Mat::<f64>::from_fn(R, R, |i, j| {
        if i == j {
            1.0
        } else if j == 2 {
            0.01
        } else {
            0.0
        }
    });
    let q = Mat::<f64>::from_fn(R, R, |i, j| if i == j { 1e-4 } else { 0.0 });
    let (mut tp, mut tu) = (Vec::new(), Vec::new());
    let mut batch = Observations::new();
    for _ in 0..3 {
        let mean = ekf.robot_mean().to_vec();
        let t = Instant::now();
        ekf.predict(&mean, g.as_ref(), q.as_ref()).expect("predict");
        tp.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        refill(&mut batch, &obs);
        ekf.update(&batch).expect("update");
        tu.push(t.elapsed().as_secs_f64());
    }
    let n = ekf.dim();
    let mut tu2 = Vec::new();
    ekf.set_options(two_threads());
    for _ in 0..3 {
        let t = Instant::now();
        refill(&mut batch, &obs);
        ekf.update(&batch).expect("update");
        tu2.push(t.elapsed().as_secs_f64());
    }
    let record = |method, median_s, bound_s| Record {
        n_landmarks: n_lm,
        m_obs: 20,
        method,
        median_s,
        bound_s,
        samples: 3,
        allocations: None,
    };
    let mut extra = vec![record(
        "block-2threads",
        median(&mut tu2),
        bound_update(n, 40, 20, mc2),
    )];
    // The steps run on the filter itself (no second n×n matrix: the memory figures stay
    // those of one), in the capacity reserved when it was built.
    let mut stepper = Stepper::owning(ekf, &obs);
    for (threads, method, machine) in [(1, "step", mc), (2, "step-2threads", mc2)] {
        stepper.set_threads(threads);
        let mut ts: Vec<f64> = (0..3).map(|_| stepper.step(&g, &q).as_secs_f64()).collect();
        extra.push(record(method, median(&mut ts), bound_step(n, machine)));
    }
    // The compressed EKF on the same filter (no copy: never reset).
    let mut local = Local::new(None, stepper.ekf, 1, &obs);
    let mut tl: Vec<f64> = (0..3)
        .map(|_| local.local_step(&g, &q).as_secs_f64())
        .collect();
    extra.push(record(
        "compressed-local",
        median(&mut tl),
        bound_step(R + D * 20, mc),
    ));
    local.steps = Local::CYCLE; // reopen before the cycle
    let mut tg: Vec<f64> = (0..3)
        .map(|_| local.global_update(&g, &q).as_secs_f64())
        .collect();
    extra.push(record(
        "compressed-global",
        median(&mut tg),
        bound_global(n, local.rank(), mc),
    ));
    let ekf = local.ekf;
    let case = BigCase {
        n_landmarks: n_lm,
        n,
        predict_s: median(&mut tp),
        update_s: median(&mut tu),
        bound_update_s: bound_update(n, 40, 20, mc),
        matrix_bytes: 8.0 * (n * n) as f64,
        allocated_bytes: ekf.allocated_bytes() as f64,
        rss_delta_bytes: rss0.zip(rss1).map(|(a, b)| b - a),
        peak_rss_bytes: vm_status("VmHWM:"),
    };
    (case, extra)
}

fn main() {
    faer::set_global_parallelism(Par::Seq);
    let sizes: Vec<usize> = std::env::var("EKF_BENCH_N")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![10, 100, 1000, 3000]);
    let run_big = std::env::var("EKF_BENCH_BIG")
        .map(|v| v != "0")
        .unwrap_or(true);

    // The big case first, so that the peak RSS it reports is its own.
    let (mc0, mc20) = (Machine::measure(1), Machine::measure(2));
    let (big, big_records) = match run_big.then(|| big_case(mc0, mc20)) {
        Some((case, records)) => (Some(case), records),
        None => (None, Vec::new()),
    };
    // Measure the machine again (the maximum of both), now that the big matrix is freed.
    let mc = mc0.max(Machine::measure(1));
    let mc2 = mc20.max(Machine::measure(2));
    let flops_500 = matmul_throughput(500, 1);
    eprintln!(
        "ekf bench: triad bandwidth {:.2} GB/s, matmul {:.1} GFlop/s (1000²; {:.1} at 500²); two threads: {:.2} GB/s, {:.1} GFlop/s",
        mc.bandwidth / 1e9,
        mc.flops / 1e9,
        flops_500 / 1e9,
        mc2.bandwidth / 1e9,
        mc2.flops / 1e9
    );

    let mut c = Criterion::default()
        .sample_size(SAMPLES)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .configure_from_args();
    let mut records = Vec::new();
    let mut compressed_diffs = Vec::new();
    for &n_lm in &sizes {
        let mut rng = Lcg(n_lm as u64 + 1);
        let (ekf0, ids) = build(n_lm, (Stepper::REGROW + 2) * 2 * D, &mut rng);
        let n = ekf0.dim();
        let obs20 = observations(&ids, 20, &mut rng);
        let obs1 = observations(&ids, 1, &mut rng);
        let mut group = c.benchmark_group(format!("ekf/N={n_lm}"));
        group.sampling_mode(SamplingMode::Flat);
        let mut record = |m_obs, method, r: Option<(f64, usize)>, bound_s| {
            if let Some((median_s, samples)) = r {
                records.push(Record {
                    n_landmarks: n_lm,
                    m_obs,
                    method,
                    median_s,
                    bound_s,
                    samples,
                    allocations: None,
                });
            }
        };

        // Each case gets its own copy of the map, dropped after the case (one n×n matrix
        // besides ekf0 alive at a time).
        let g = Mat::<f64>::from_fn(R, R, |i, j| {
            if i == j {
                1.0
            } else if j == 2 {
                0.01
            } else {
                0.0
            }
        });
        let q = Mat::<f64>::from_fn(R, R, |i, j| if i == j { 1e-4 } else { 0.0 });
        {
            let mut ekf = ekf0.clone();
            let mean = ekf.robot_mean().to_vec();
            let r = run_case(&mut group, "predict", || {
                ekf.predict(&mean, g.as_ref(), q.as_ref()).expect("predict")
            });
            record(0, "predict", r, bound_predict(n, mc));
        }
        // One reused batch, refilled at every step (sequential: one observation per batch).
        let mut batch = Observations::new();
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "sequential/m=1", || {
                refill(&mut batch, &obs1);
                black_box(ekf.update(&batch).expect("update"));
            });
            record(1, "sequential", r, bound_update(n, M, 1, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "sequential/m=20", || {
                for o in &obs20 {
                    refill(&mut batch, core::slice::from_ref(o));
                    black_box(ekf.update(&batch).expect("update"));
                }
            });
            record(20, "sequential", r, 20.0 * bound_update(n, M, 1, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "block/m=1", || {
                refill(&mut batch, &obs1);
                black_box(ekf.update(&batch).expect("update"));
            });
            record(1, "block", r, bound_update(n, M, 1, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "block/m=20", || {
                refill(&mut batch, &obs20);
                black_box(ekf.update(&batch).expect("update"));
            });
            record(20, "block", r, bound_update(n, 20 * M, 20, mc));
        }
        {
            let mut ekf = ekf0.clone().with_options(vslam_ekf::UpdateOptions {
                joseph: true,
                ..Default::default()
            });
            let r = run_case(&mut group, "block-joseph/m=20", || {
                refill(&mut batch, &obs20);
                black_box(ekf.update(&batch).expect("update"));
            });
            record(20, "block-joseph", r, bound_update(n, 20 * M, 20, mc));
        }
        {
            let mut ekf = ekf0.clone().with_options(two_threads());
            let r = run_case(&mut group, "block-2threads/m=20", || {
                refill(&mut batch, &obs20);
                black_box(ekf.update(&batch).expect("update"));
            });
            record(20, "block-2threads", r, bound_update(n, 20 * M, 20, mc2));
        }
        if n_lm == 1000 || n_lm == 3000 {
            let d = compressed_difference(&ekf0, &obs20, &g, &q);
            eprintln!(
                "ekf bench: N = {n_lm}: compressed vs full after a global update (10 local steps, 10 insertions): max |Δx|/(1+|x|) = {:.1e}, max |ΔP_ij|/√(P_ii P_jj) = {:.1e}",
                d.0, d.1
            );
            compressed_diffs.push((n_lm, d));
        }
        {
            let mut local = Local::new(Some(&ekf0), ekf0.clone(), 1, &obs20);
            let r = run_timed_case(&mut group, "compressed-local", || local.local_step(&g, &q));
            record(20, "compressed-local", r, bound_step(R + D * 20, mc));
            let rank = local.rank();
            let r = run_timed_case(&mut group, "compressed-global", || {
                local.global_update(&g, &q)
            });
            record(20, "compressed-global", r, bound_global(n, rank, mc));
        }
        for (threads, method, machine) in [(1, "step", mc), (2, "step-2threads", mc2)] {
            let mut stepper = Stepper::new(&ekf0, threads, &obs20);
            let r = run_timed_case(&mut group, method, || stepper.step(&g, &q));
            record(20, method, r, bound_step(n, machine));
            if threads == 1 {
                // The step's layout operations, timed inside it (the last SAMPLES × 8
                // steps), each against its byte model at the dimension it ran at.
                for (op, name) in LAYOUT_OPS.iter().enumerate() {
                    let v = &stepper.layout[op];
                    let tail = &v[v.len().saturating_sub(8 * SAMPLES)..];
                    if tail.is_empty() {
                        continue;
                    }
                    let mut t: Vec<f64> = tail.iter().map(|x| x.0).collect();
                    let mut b: Vec<f64> = tail
                        .iter()
                        .map(|x| layout_bytes(op, x.1) / mc.bandwidth)
                        .collect();
                    let r = Some((median(&mut t), t.len()));
                    record(0, name, r, median(&mut b));
                }
            }
        }
        if n_lm <= 1000 {
            let mut naive = reference::NaiveEkf::from_filter(&ekf0);
            let r = run_case(&mut group, "naive/m=1", || {
                black_box(naive.update(&obs1));
            });
            record(1, "naive", r, bound_update(n, M, 1, mc));
            let mut naive = reference::NaiveEkf::from_filter(&ekf0);
            let r = run_case(&mut group, "naive/m=20", || {
                black_box(naive.update(&obs20));
            });
            record(20, "naive", r, bound_update(n, 20 * M, 20, mc));
        }
        group.finish();
        // The allocation count, on the record of the case it counts (if that case ran).
        if n_lm == 1000
            && let Some(r) = records
                .iter_mut()
                .find(|r| r.n_landmarks == 1000 && r.m_obs == 20 && r.method == "block")
        {
            r.allocations = Some(count_allocations(&ekf0, &obs20));
        }
    }
    c.final_summary();
    records.extend(big_records);

    report(
        &records,
        big.as_ref(),
        mc,
        mc2,
        flops_500,
        &compressed_diffs,
    );
}
