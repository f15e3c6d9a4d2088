//! The benchmark's report: the table printed beside each case's bound, and
//! `target/bench/ekf.json`.

use crate::machine::Machine;
use crate::{BigCase, D, R, Record, WARMUP, bound_predict};

fn find<'a>(records: &'a [Record], n_lm: usize, m: usize, method: &str) -> Option<&'a Record> {
    records
        .iter()
        .find(|r| r.n_landmarks == n_lm && r.m_obs == m && r.method == method)
}

/// A per-call count as JSON: an integer when it is one.
fn count(x: f64) -> serde_json::Value {
    if x.fract() == 0.0 && x >= 0.0 && x < u64::MAX as f64 {
        (x as u64).into()
    } else {
        x.into()
    }
}

pub(crate) fn report(
    records: &[Record],
    big: Option<&BigCase>,
    mc: Machine,
    mc2: Machine,
    flops_500: f64,
    compressed_diffs: &[(usize, (f64, f64))],
) {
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
    for r in records {
        if let Some(a) = r.allocations {
            println!(
                "N = {}, m = {} {} update, heap allocations + reallocations (steady state, {} iterations after {WARMUP} warm-up): {} per update, {} per step including the batch refill ({} per refill: {} per clear, {} per push; {:.0} bytes requested per step)",
                r.n_landmarks,
                r.m_obs,
                r.method,
                a.iterations,
                a.update,
                a.with_refill,
                a.refill,
                a.clear,
                a.push,
                a.bytes_with_refill,
            );
        }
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
    for n_lm in [1000, 3000, 10_000] {
        for (one, two) in [("block", "block-2threads"), ("step", "step-2threads")] {
            if let (Some(a), Some(b)) = (find(records, n_lm, 20, one), find(records, n_lm, 20, two))
            {
                println!(
                    "  N={n_lm}: {one} 1 → 2 threads: {:.2}× faster (machine: bandwidth {:.2}×, matmul {:.2}×); {two} / bound = {:.2}",
                    a.median_s / b.median_s,
                    mc2.bandwidth / mc.bandwidth,
                    mc2.flops / mc.flops,
                    b.median_s / b.bound_s
                );
            }
        }
        if let (Some(l), Some(g)) = (
            find(records, n_lm, 20, "compressed-local"),
            find(records, n_lm, 20, "compressed-global"),
        ) {
            println!(
                "  N={n_lm}: compressed local step {:.3} ms (target ≤ 2 ms), global update / bound = {:.2} (target ≤ 1.5)",
                l.median_s * 1e3,
                g.median_s / g.bound_s
            );
        }
        if let Some(s) = find(records, n_lm, 20, "step") {
            println!(
                "  N={n_lm}: whole step / one-pass bound = {:.2} (target ≤ {})",
                s.median_s / s.bound_s,
                if n_lm >= 10_000 { "2" } else { "1.5" }
            );
        }
    }
    if let Ok(path) = std::env::var("EKF_BENCH_JSON") {
        let cases: Vec<serde_json::Value> = records
            .iter()
            .map(|r| {
                let mut v = serde_json::json!({
                    "n_landmarks": r.n_landmarks, "m_obs": r.m_obs, "method": r.method,
                    "median_s": r.median_s, "bound_s": r.bound_s, "ratio": r.median_s / r.bound_s,
                    "samples": r.samples,
                });
                if let (Some(a), Some(obj)) = (r.allocations, v.as_object_mut()) {
                    obj.insert("allocations".into(), count(a.update));
                    obj.insert(
                        "allocations_including_batch_refill".into(),
                        count(a.with_refill),
                    );
                    obj.insert("allocation_iterations".into(), a.iterations.into());
                }
                v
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
        let diffs: Vec<serde_json::Value> = compressed_diffs
            .iter()
            .map(|(n_lm, (dx, dp))| {
                serde_json::json!({
                    "n_landmarks": n_lm, "max_mean_rel_diff": dx, "max_cov_rel_diff": dp,
                })
            })
            .collect();
        let doc = serde_json::json!({
            "compressed_vs_full": diffs,
            "machine": {
                "triad_bandwidth_bytes_per_s": mc.bandwidth,
                "matmul_flops_per_s": mc.flops,
                "matmul_500_flops_per_s": flops_500,
                "triad_bandwidth_2threads_bytes_per_s": mc2.bandwidth,
                "matmul_2threads_flops_per_s": mc2.flops,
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
