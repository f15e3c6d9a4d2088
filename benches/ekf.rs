//! Estimator benchmark (`cargo bench --bench ekf`, or `cargo xtask bench-ekf`, which also
//! writes `target/bench/ekf.json`).
//!
//! Question asked: how close to this machine's limits do predict, the sequential update,
//! the stacked (block) update and the naive dense update run, as the map grows?
//!
//! Setting: robot dimension r = 3, N point landmarks of dimension d = 3 (n = 3 + 3N),
//! observations of dimension 2; N = 10, 100, 1000, 3000 and m = 1, 20 observations per
//! step, plus one N = 10,000 step (predict + block update of m = 20) timed with three
//! samples, reporting its memory. All filter kernels run on one core (`Par::Seq`); the
//! naive reference is also run with faer's global parallelism set to `Par::Seq`.
//!
//! In the same run the bench measures
//! - memory bandwidth B: a STREAM triad a[i] = b[i] + s·c[i] over three arrays of 2²⁵
//!   doubles (768 MiB in all, far beyond any cache), counted as STREAM does, 24 bytes per
//!   element (write-allocate traffic not counted), best of 5;
//! - matmul throughput F: faer's dense matmul C = A·B of 1000×1000 matrices, `Par::Seq`,
//!   2·1000³ flops per product, best of 3;
//!
//! and prints each case's median beside its lower bound and their ratio. The models:
//! - predict (run back to back, so its rows and columns stay in cache up to N = 3000; the
//!   N = 10,000 step measures it cold, after an update): bytes = 2·(8·r·n) (the r
//!   contiguous columns P_:,R read and written) + 2·(64·n) (the r rows P_R,: : their r
//!   entries of each column share a cache line, read and written) → bound = bytes / B;
//! - one update with k = Σ mᵢ stacked measurement rows (k = 2 for one observation, 40 for
//!   m = 20): bytes = 16·n² (every entry of the dense P read and written once — the least
//!   any update of a full-storage P must move) + 8·n·(r + d) per observation (the two
//!   column blocks gathered for P Hᵀ); flops = n²·k (the multiply-adds of one triangle of the
//!   rank-k product, 2 flops each, n(n+1)/2·k·2 ≈ n²k) → bound = max(bytes / B, flops / F);
//! - m sequential updates: m times the bound of one (k = 2) update;
//! - the naive dense update is given the bound of the task it performs (the same as the
//!   fast update with the same m), so its ratio says how far it is from the machine's limit.
//!
//! Environment: `EKF_BENCH_JSON=<path>` writes the records as JSON; `EKF_BENCH_N=10,100`
//! restricts the map sizes; `EKF_BENCH_BIG=0` skips the N = 10,000 case.

#![allow(clippy::print_stdout, clippy::print_stderr, missing_docs)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode};
use faer::{Accum, Mat, Par};
use vslam_ekf::{Block, Ekf, LandmarkId, Observation};

#[path = "../crates/vslam-ekf/tests/reference/mod.rs"]
mod reference;

const R: usize = 3;
const D: usize = 3;
const M: usize = 2;
const SAMPLES: usize = 10;

/// This machine's measured limits.
#[derive(Clone, Copy)]
struct Machine {
    /// Bytes per second (STREAM triad).
    bandwidth: f64,
    /// Flops per second (faer matmul, one core).
    flops: f64,
}

fn triad_bandwidth() -> f64 {
    let len = 1 << 25;
    let mut a = vec![0.0f64; len];
    let b = vec![1.0f64; len];
    let c = vec![2.0f64; len];
    let mut best = f64::INFINITY;
    for rep in 0..6 {
        let s = 3.0 + rep as f64;
        let t = Instant::now();
        for ((x, &y), &z) in a.iter_mut().zip(&b).zip(&c) {
            *x = y + s * z;
        }
        black_box(&mut a);
        if rep > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    24.0 * len as f64 / best
}

fn matmul_throughput(size: usize) -> f64 {
    let a = Mat::<f64>::from_fn(size, size, |i, j| ((i * 31 + j * 17) % 100) as f64 * 1e-2);
    let b = Mat::<f64>::from_fn(size, size, |i, j| ((i * 7 + j * 13) % 100) as f64 * 1e-2);
    let mut c = Mat::<f64>::zeros(size, size);
    let mut best = f64::INFINITY;
    for rep in 0..4 {
        let t = Instant::now();
        faer::linalg::matmul::matmul(
            c.as_mut(),
            Accum::Replace,
            a.as_ref(),
            b.as_ref(),
            1.0,
            Par::Seq,
        );
        black_box(&mut c);
        if rep > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    2.0 * (size as f64).powi(3) / best
}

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

/// A map of `n_lm` 3-D landmarks, each inserted from the robot pose (so all correlated).
fn build(n_lm: usize, rng: &mut Lcg) -> (Ekf, Vec<LandmarkId>) {
    let n = R + D * n_lm;
    let p0 = Mat::<f64>::from_fn(R, R, |i, j| if i == j { 0.1 } else { 0.0 });
    let mut ekf = Ekf::with_capacity(&[0.0, 0.0, 0.0], p0.as_ref(), &[2], n).expect("filter");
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

/// `m` observations of distinct landmarks spread over the map.
fn observations(ids: &[LandmarkId], m: usize, rng: &mut Lcg) -> Vec<Observation> {
    (0..m)
        .map(|i| {
            let id = ids[(i * ids.len()) / m];
            let noise = Mat::<f64>::from_fn(M, M, |a, b| if a == b { 0.01 } else { 0.0 });
            Observation::new(
                id,
                vec![0.01 * rng.next(), 0.01 * rng.next()],
                rng.mat(M, R),
                rng.mat(M, D),
                noise,
            )
            .expect("observation")
        })
        .collect()
}

fn naive_from(ekf: &Ekf) -> reference::NaiveEkf {
    let mut naive = reference::NaiveEkf::new(ekf.mean(), ekf.covariance(), &[2]);
    naive.r = ekf.robot_dim();
    naive.blocks = ekf
        .ids()
        .map(|id| {
            let rg = ekf.block_range(Block::Landmark(id)).expect("block");
            (id, rg.start, rg.len(), Vec::new())
        })
        .collect();
    naive
}

fn bound_predict(n: usize, mc: Machine) -> f64 {
    let bytes = 2.0 * (8 * R * n) as f64 + 2.0 * (64 * n) as f64;
    bytes / mc.bandwidth
}

fn bound_update(n: usize, k: usize, nobs: usize, mc: Machine) -> f64 {
    let nf = n as f64;
    let bytes = 16.0 * nf * nf + (nobs * 8 * n * (R + D)) as f64;
    let flops = nf * nf * k as f64;
    (bytes / mc.bandwidth).max(flops / mc.flops)
}

struct Record {
    n_landmarks: usize,
    m_obs: usize,
    method: &'static str,
    median_s: f64,
    bound_s: f64,
    samples: usize,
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

fn vm_status(key: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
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

/// The N = 10,000 step: three samples of predict + block update (m = 20).
fn big_case(mc: Machine) -> BigCase {
    let n_lm = 10_000;
    let mut rng = Lcg(99);
    let rss0 = vm_status("VmRSS:");
    let t = Instant::now();
    let (mut ekf, ids) = build(n_lm, &mut rng);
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
    for _ in 0..3 {
        let mean = ekf.robot_mean().to_vec();
        let t = Instant::now();
        ekf.predict(&mean, g.as_ref(), q.as_ref()).expect("predict");
        tp.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        ekf.update_block(&obs).expect("update");
        tu.push(t.elapsed().as_secs_f64());
    }
    let n = ekf.dim();
    BigCase {
        n_landmarks: n_lm,
        n,
        predict_s: median(&mut tp),
        update_s: median(&mut tu),
        bound_update_s: bound_update(n, 40, 20, mc),
        matrix_bytes: 8.0 * (n * n) as f64,
        allocated_bytes: ekf.allocated_bytes() as f64,
        rss_delta_bytes: rss0.zip(rss1).map(|(a, b)| b - a),
        peak_rss_bytes: vm_status("VmHWM:"),
    }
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
    let mc0 = Machine {
        bandwidth: triad_bandwidth(),
        flops: matmul_throughput(1000),
    };
    let big = run_big.then(|| big_case(mc0));
    // Measure the machine again (the maximum of both), now that the big matrix is freed.
    let mc = Machine {
        bandwidth: mc0.bandwidth.max(triad_bandwidth()),
        flops: mc0.flops.max(matmul_throughput(1000)),
    };
    let flops_500 = matmul_throughput(500);
    eprintln!(
        "ekf bench: triad bandwidth {:.2} GB/s, matmul {:.1} GFlop/s (1000²; {:.1} at 500²)",
        mc.bandwidth / 1e9,
        mc.flops / 1e9,
        flops_500 / 1e9
    );

    let mut c = Criterion::default()
        .sample_size(SAMPLES)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .configure_from_args();
    let mut records = Vec::new();
    for &n_lm in &sizes {
        let mut rng = Lcg(n_lm as u64 + 1);
        let (ekf0, ids) = build(n_lm, &mut rng);
        let n = ekf0.dim();
        let obs20 = observations(&ids, 20, &mut rng);
        let obs1 = observations(&ids, 1, &mut rng);
        let mut group = c.benchmark_group(format!("ekf/N={n_lm}"));
        group.sampling_mode(SamplingMode::Flat);
        let mut push = |m_obs, method, r: Option<(f64, usize)>, bound_s| {
            if let Some((median_s, samples)) = r {
                records.push(Record {
                    n_landmarks: n_lm,
                    m_obs,
                    method,
                    median_s,
                    bound_s,
                    samples,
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
            push(0, "predict", r, bound_predict(n, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "sequential/m=1", || {
                black_box(ekf.update(&obs1[0]).expect("update"));
            });
            push(1, "sequential", r, bound_update(n, M, 1, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "sequential/m=20", || {
                for o in &obs20 {
                    black_box(ekf.update(o).expect("update"));
                }
            });
            push(20, "sequential", r, 20.0 * bound_update(n, M, 1, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "block/m=1", || {
                black_box(ekf.update_block(&obs1).expect("update"));
            });
            push(1, "block", r, bound_update(n, M, 1, mc));
        }
        {
            let mut ekf = ekf0.clone();
            let r = run_case(&mut group, "block/m=20", || {
                black_box(ekf.update_block(&obs20).expect("update"));
            });
            push(20, "block", r, bound_update(n, 20 * M, 20, mc));
        }
        {
            let mut ekf = ekf0
                .clone()
                .with_options(vslam_ekf::UpdateOptions { joseph: true });
            let r = run_case(&mut group, "block-joseph/m=20", || {
                black_box(ekf.update_block(&obs20).expect("update"));
            });
            push(20, "block-joseph", r, bound_update(n, 20 * M, 20, mc));
        }
        if n_lm <= 1000 {
            let mut naive = naive_from(&ekf0);
            let r = run_case(&mut group, "naive/m=1", || {
                black_box(naive.update(&obs1));
            });
            push(1, "naive", r, bound_update(n, M, 1, mc));
            let mut naive = naive_from(&ekf0);
            let r = run_case(&mut group, "naive/m=20", || {
                black_box(naive.update(&obs20));
            });
            push(20, "naive", r, bound_update(n, 20 * M, 20, mc));
        }
        group.finish();
    }
    c.final_summary();

    report(&records, big.as_ref(), mc, flops_500);
}

fn find<'a>(records: &'a [Record], n_lm: usize, m: usize, method: &str) -> Option<&'a Record> {
    records
        .iter()
        .find(|r| r.n_landmarks == n_lm && r.m_obs == m && r.method == method)
}

fn report(records: &[Record], big: Option<&BigCase>, mc: Machine, flops_500: f64) {
    println!();
    println!(
        "machine: STREAM triad {:.2} GB/s, faer matmul (Par::Seq) {:.1} GFlop/s at 1000² ({:.1} at 500²)",
        mc.bandwidth / 1e9,
        mc.flops / 1e9,
        flops_500 / 1e9
    );
    println!(
        "{:>6} {:>4} {:<13} {:>12} {:>12} {:>7}",
        "N", "m", "method", "median", "bound", "ratio"
    );
    for r in records {
        println!(
            "{:>6} {:>4} {:<13} {:>10.3}ms {:>10.3}ms {:>7.2}",
            r.n_landmarks,
            r.m_obs,
            r.method,
            r.median_s * 1e3,
            r.bound_s * 1e3,
            r.median_s / r.bound_s
        );
    }
    if let Some(b) = big {
        println!(
            "{:>6} {:>4} {:<13} {:>10.3}ms {:>10.3}ms {:>7.2}",
            b.n_landmarks,
            0,
            "predict",
            b.predict_s * 1e3,
            bound_predict(b.n, mc) * 1e3,
            b.predict_s / bound_predict(b.n, mc)
        );
        println!(
            "{:>6} {:>4} {:<13} {:>10.3}ms {:>10.3}ms {:>7.2}",
            b.n_landmarks,
            20,
            "block",
            b.update_s * 1e3,
            b.bound_update_s * 1e3,
            b.update_s / b.bound_update_s
        );
        let gib = |x: f64| x / (1u64 << 30) as f64;
        println!(
            "N = {}: n = {}, one n×n matrix = {:.2} GiB, covariance allocation = {:.2} GiB, RSS growth while building = {}, peak RSS = {}",
            b.n_landmarks,
            b.n,
            gib(b.matrix_bytes),
            gib(b.allocated_bytes),
            b.rss_delta_bytes
                .map_or("n/a".into(), |x| format!("{:.2} GiB", gib(x))),
            b.peak_rss_bytes
                .map_or("n/a".into(), |x| format!("{:.2} GiB", gib(x))),
        );
    }
    // The targets of the issue.
    println!("targets:");
    // Predict: the work is 2·r·n entries; print the time per state component for each size.
    let mut pr: Vec<(usize, f64)> = records
        .iter()
        .filter(|r| r.method == "predict")
        .map(|r| (R + D * r.n_landmarks, r.median_s))
        .collect();
    if let Some(b) = big {
        pr.push((b.n, b.predict_s));
    }
    let per_n: Vec<String> = pr
        .iter()
        .map(|(n, t)| format!("n={n}: {:.1} ns", t / *n as f64 * 1e9))
        .collect();
    println!("  predict time per state component: {}", per_n.join(", "));
    for w in pr.windows(2) {
        let (a, b) = (w[0], w[1]);
        println!(
            "  predict n {}→{}: time ×{:.2} for n ×{:.2}",
            a.0,
            b.0,
            b.1 / a.1,
            b.0 as f64 / a.0 as f64
        );
    }
    for n_lm in [1000, 3000] {
        if let Some(s) = find(records, n_lm, 1, "sequential") {
            println!(
                "  N={n_lm}: sequential update / bound = {:.2} (target ≤ 2)",
                s.median_s / s.bound_s
            );
        }
        if let (Some(s), Some(bk)) = (
            find(records, n_lm, 20, "sequential"),
            find(records, n_lm, 20, "block"),
        ) {
            println!(
                "  N={n_lm}: 20 sequential / block(m=20) = {:.1}× (target ≥ 4), block / bound = {:.2} (target ≤ 2)",
                s.median_s / bk.median_s,
                bk.median_s / bk.bound_s
            );
        }
        if let (Some(nv), Some(bk)) = (
            find(records, n_lm, 20, "naive"),
            find(records, n_lm, 20, "block"),
        ) {
            println!(
                "  N={n_lm}: naive / block (m=20) = {:.0}× (target ≥ 50)",
                nv.median_s / bk.median_s
            );
        }
        if let (Some(nv), Some(s)) = (
            find(records, n_lm, 1, "naive"),
            find(records, n_lm, 1, "sequential"),
        ) {
            println!(
                "  N={n_lm}: naive / sequential (m=1) = {:.0}×",
                nv.median_s / s.median_s
            );
        }
    }
    if let Ok(path) = std::env::var("EKF_BENCH_JSON") {
        let cases: Vec<serde_json::Value> = records
            .iter()
            .map(|r| {
                serde_json::json!({
                    "n_landmarks": r.n_landmarks, "m_obs": r.m_obs, "method": r.method,
                    "median_s": r.median_s, "bound_s": r.bound_s, "ratio": r.median_s / r.bound_s,
                    "samples": r.samples,
                })
            })
            .chain(big.into_iter().flat_map(|b| {
                [
                    serde_json::json!({
                        "n_landmarks": b.n_landmarks, "m_obs": 0, "method": "predict",
                        "median_s": b.predict_s, "bound_s": bound_predict(b.n, mc),
                        "ratio": b.predict_s / bound_predict(b.n, mc), "samples": 3,
                    }),
                    serde_json::json!({
                        "n_landmarks": b.n_landmarks, "m_obs": 20, "method": "block",
                        "median_s": b.update_s, "bound_s": b.bound_update_s,
                        "ratio": b.update_s / b.bound_update_s, "samples": 3,
                        "state_dim": b.n, "matrix_bytes": b.matrix_bytes,
                        "allocated_bytes": b.allocated_bytes, "rss_growth_bytes": b.rss_delta_bytes,
                        "peak_rss_bytes": b.peak_rss_bytes,
                    }),
                ]
            }))
            .collect();
        let doc = serde_json::json!({
            "machine": {
                "triad_bandwidth_bytes_per_s": mc.bandwidth,
                "matmul_flops_per_s": mc.flops,
                "matmul_500_flops_per_s": flops_500,
            },
            "cases": cases,
        });
        let text = serde_json::to_string_pretty(&doc).expect("json");
        if let Some(dir) = std::path::Path::new(&path).parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        match std::fs::write(&path, text) {
            Ok(()) => eprintln!("ekf bench: wrote {path}"),
            Err(e) => eprintln!("ekf bench: cannot write {path}: {e}"),
        }
    }
}
