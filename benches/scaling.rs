//! The whole pipeline's step time as its map grows (`cargo xtask bench-scaling`, or
//! `cargo bench -p vslam --bench scaling`), release.
//!
//! Question asked: what does one step of `vslam sim` (predict, association, update,
//! retire, initialization, on simulated pan–tilt camera pixels) cost as the number of
//! mapped landmarks grows, against the machine's limit for that map size?
//!
//! Setting: the default scenario with its room replaced by a random field of
//! `SCALING_COUNT` (default 3 000) landmarks in the box x ∈ [−3, 9], y ∈ [−3, 7],
//! z ∈ [0, 3] around the path, run for `SCALING_DURATION` (default 120) simulated
//! seconds, four ways: the full EKF on one thread, on two (`slam.threads = 2`), the
//! bounded map (`slam.retire.map_limit`, 200 landmarks, least recently seen removed) and
//! the compressed mode with the library's defaults (`[slam.compressed]`, radius 10 m,
//! leave 1 m: in this box, within the camera's 9 m range, the area is nearly the whole
//! map, so it measures what the mode costs where it cannot pay). Each
//! step's wall time comes from the runner's records (the machine should be otherwise
//! idle; the summary's CPU time per step is reported beside it). Steps are grouped by the
//! number of landmarks mapped (bins of 100: 0–99, 100–199, …; steps without an update,
//! such as the first ones, left out); per bin the median step time and the bound
//! of that step: predict plus one pass over one triangle of P and the flops of its
//! stacked update (the step's `nis_dof` rows), from the triad bandwidth and faer's matmul
//! rate measured in the same run (the estimator bench's `machine.rs`), on one or two
//! cores as the run uses.
//!
//! A second world, the **strip**, is where the compressed EKF should pay: 3 000 landmarks
//! in x ∈ [−4, 94], y ∈ [−4, 8], z ∈ [0, 3], the default robot driving 60 m down it in
//! 150 s (waypoints to x = 90), the camera's range 6 m; the full EKF and the compressed
//! mode (`slam.compressed`, radius 8 m, leave 1.5 m: wider than the range plus the leave,
//! so both give the same estimate), one thread each (`SCALING_STRIP=0` skips it). The
//! strip's steps are binned and bounded as above (the bound is the full filter's).
//!
//! A third world, the **big strip** (`SCALING_BIG=0` skips it), is where the map grows to
//! thousands of landmarks: the strip with `BIG_COUNT` (10 000, the most an unbounded map
//! may hold) landmarks, the robot at 1 m/s out along it and back in 200 s, the camera's
//! range 9 m, a buffer of 1 000 views, and a budget of 20 matched observations per update
//! (`slam.max_updates`, the most uncertain first: k ≤ 40 rows, the estimator bench's
//! m = 20); the full EKF on one and two threads and the bounded map (200), binned by 500
//! landmarks; the compressed mode (radius 11 m, leave 1.5 m) only with
//! `SCALING_BIG_COMPRESSED=1` (its area covers about a fifth of the field: see `main`).
//! `SCALING_BOX=0` skips the box world.
//!
//! Memory: each run's peak resident size (`VmHWM`, reset before the run), against one n×n
//! matrix at its final map size, and per bin the largest resident size (`VmRSS`) after
//! any of its steps.
//!
//! Writes `target/bench/scaling.json`, `target/bench/scaling.svg`,
//! `target/bench/scaling-strip.svg` and `target/bench/scaling-big.svg` (time per step
//! against landmarks mapped, with the bounds), and prints the tables.

#![allow(clippy::print_stdout, clippy::print_stderr, missing_docs)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use plotters::prelude::*;
use vslam::sim::Scenario;

#[path = "../crates/vslam-ekf/benches/ekf/machine.rs"]
mod machine;

use machine::{Machine, vm_status};

/// Landmarks per bin of the table (the box and the strip).
const BIN: usize = 100;
/// Landmarks per bin of the big strip's table.
const BIG_BIN: usize = 500;
/// The big strip's landmarks (the most an unbounded map may hold).
const BIG_COUNT: usize = 10_000;
/// The big strip's run \[s\]: out along the strip at 1 m/s and back.
const BIG_DURATION_S: f64 = 200.0;
/// The big strip's budget of matched observations per update (`slam.max_updates`).
const BIG_BUDGET: usize = 20;
/// The bounded map's limit.
const LIMIT: usize = 200;

/// One configuration's run.
struct Run {
    name: &'static str,
    threads: usize,
    /// One sample per recorded step.
    steps: Vec<StepSample>,
    ms_per_step: f64,
    cpu_ms_per_step: Option<f64>,
    mapped: usize,
    /// The process's peak resident memory during the run \[bytes\] (`VmHWM`, reset before
    /// it through `/proc/self/clear_refs`; `None` where that is not available).
    peak_rss: Option<f64>,
}

/// One recorded step of a run.
struct StepSample {
    /// Landmarks mapped after it.
    mapped: usize,
    /// Its wall time \[s\].
    seconds: f64,
    /// The rows its update stacked.
    rows: usize,
    /// The process's resident memory after it (`VmRSS`) \[bytes\]; `None` where that is
    /// not available or the run recorded a step less often than it ran one.
    rss: Option<f64>,
}

fn scenario(
    count: usize,
    duration: f64,
    threads: usize,
    limit: Option<usize>,
    compressed: bool,
) -> Scenario {
    let mut t: toml::Table = toml::from_str(Scenario::default_toml()).expect("default scenario");
    t.insert("duration".into(), toml::Value::Float(duration));
    let world: toml::Table = toml::from_str(&format!(
        "kind = \"random\"\ncount = {count}\nx = [-3.0, 9.0]\ny = [-3.0, 7.0]\nz = [0.0, 3.0]\n"
    ))
    .expect("world");
    t.insert("world".into(), toml::Value::Table(world));
    let traj = t
        .get_mut("trajectory")
        .and_then(|v| v.as_table_mut())
        .expect("trajectory");
    // Enough laps for the duration (the default has 2).
    traj.insert("laps".into(), toml::Value::Integer(100));
    let slam = t
        .get_mut("slam")
        .and_then(|v| v.as_table_mut())
        .expect("slam");
    slam.insert("threads".into(), toml::Value::Integer(threads as i64));
    bound_map(slam, limit);
    if compressed {
        // The library's defaults (radius 10 m, leave 1 m).
        slam.insert("compressed".into(), toml::Value::Table(toml::Table::new()));
    }
    // The default's faults are at 30 s and 75 s: inside any duration ≥ 80 s.
    Scenario::from_toml_str(&toml::to_string(&t).expect("toml")).expect("scenario")
}

/// Bounds the map of a scenario's `[slam]` table to `limit` landmarks (least recently seen
/// removed first); `None` leaves it unbounded.
fn bound_map(slam: &mut toml::Table, limit: Option<usize>) {
    if let Some(n) = limit {
        let retire: toml::Table = toml::from_str(&format!(
            "map_limit = {{ max_landmarks = {n}, rule = \"least_recently_seen\" }}\n"
        ))
        .expect("retire");
        slam.insert("retire".into(), toml::Value::Table(retire));
    }
}

/// The strip world (see the file's documentation), with or without compressed mode.
fn strip(compressed: bool) -> Scenario {
    let t = strip_table(compressed);
    Scenario::from_toml_str(&toml::to_string(&t).expect("toml")).expect("scenario")
}

/// The strip world's scenario as a TOML table.
fn strip_table(compressed: bool) -> toml::Table {
    let mut t: toml::Table = toml::from_str(Scenario::default_toml()).expect("default scenario");
    t.insert("duration".into(), toml::Value::Float(150.0));
    let world: toml::Table = toml::from_str(
        "kind = \"random\"\ncount = 3000\nx = [-4.0, 94.0]\ny = [-4.0, 8.0]\nz = [0.0, 3.0]\n",
    )
    .expect("world");
    t.insert("world".into(), toml::Value::Table(world));
    let traj = t.get_mut("trajectory").and_then(|v| v.as_table_mut());
    let waypoints: toml::Table =
        toml::from_str("w = [[0.0, 0.0], [90.0, 0.0], [90.0, 4.0], [0.0, 4.0]]").expect("path");
    traj.expect("trajectory")
        .insert("waypoints".into(), waypoints["w"].clone());
    let camera = t.get_mut("camera").and_then(|v| v.as_table_mut());
    camera
        .expect("camera")
        .insert("max_range".into(), toml::Value::Float(6.0));
    if compressed {
        let slam = t.get_mut("slam").and_then(|v| v.as_table_mut());
        let area: toml::Table = toml::from_str("radius_m = 8.0\nleave_m = 1.5").expect("area");
        slam.expect("slam")
            .insert("compressed".into(), toml::Value::Table(area));
    }
    t
}

/// The big strip (see the file's documentation): 10 000 landmarks, the robot at 1 m/s,
/// a budget of 20 updates a step; `threads`, the bounded map's `limit`, compressed mode.
fn big_strip(threads: usize, limit: Option<usize>, compressed: bool) -> Scenario {
    let mut t = strip_table(false);
    t.insert("duration".into(), toml::Value::Float(BIG_DURATION_S));
    let world: toml::Table = toml::from_str(&format!(
        "kind = \"random\"\ncount = {BIG_COUNT}\nx = [-4.0, 94.0]\ny = [-4.0, 8.0]\nz = [0.0, 3.0]\n"
    ))
    .expect("world");
    t.insert("world".into(), toml::Value::Table(world));
    let traj = t.get_mut("trajectory").and_then(|v| v.as_table_mut());
    let traj = traj.expect("trajectory");
    traj.insert("max_v".into(), toml::Value::Float(1.0));
    traj.insert("max_accel".into(), toml::Value::Float(1.0));
    let camera = t.get_mut("camera").and_then(|v| v.as_table_mut());
    camera
        .expect("camera")
        .insert("max_range".into(), toml::Value::Float(9.0));
    let slam = t.get_mut("slam").and_then(|v| v.as_table_mut());
    let slam = slam.expect("slam");
    slam.insert(
        "max_updates".into(),
        toml::Value::Integer(BIG_BUDGET as i64),
    );
    slam.insert("threads".into(), toml::Value::Integer(threads as i64));
    let init = slam.get_mut("init").and_then(|v| v.as_table_mut());
    let buffer: toml::Table =
        toml::from_str("max_age_s = 30.0\nmax_entries = 1000").expect("buffer");
    init.expect("init")
        .insert("buffer".into(), toml::Value::Table(buffer));
    bound_map(slam, limit);
    if compressed {
        let area: toml::Table = toml::from_str("radius_m = 11.0\nleave_m = 1.5").expect("area");
        slam.insert("compressed".into(), toml::Value::Table(area));
    }
    Scenario::from_toml_str(&toml::to_string(&t).expect("toml")).expect("scenario")
}

fn run(name: &'static str, s: &Scenario, threads: usize) -> Run {
    // Resets the peak resident size to the current one (Linux ≥ 4.0), so that VmHWM after
    // the run is this run's peak.
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let t = std::time::Instant::now();
    // The resident size after every step (the progress callback runs once per step).
    let mut rss = Vec::new();
    let r = vslam::simulation::run(s, |_| rss.push(vm_status("VmRSS:"))).expect("run");
    eprintln!("scaling bench: {name}: {:.0} s", t.elapsed().as_secs_f64());
    let aligned = rss.len() == r.records.len();
    Run {
        name,
        threads,
        steps: r
            .records
            .iter()
            .enumerate()
            .map(|(i, x)| StepSample {
                mapped: x.landmarks_mapped,
                seconds: x.step_seconds,
                rows: x.nis_dof,
                rss: rss.get(i).copied().flatten().filter(|_| aligned),
            })
            .collect(),
        ms_per_step: r.summary.ms_per_step,
        cpu_ms_per_step: r.summary.cpu_ms_per_step,
        mapped: r.summary.landmarks_mapped,
        peak_rss: vm_status("VmHWM:").filter(|_| reset),
    }
}

/// Predict plus the update of one step: one pass over one triangle of P (8 n² bytes) or
/// the triangle's rank-k flops (n² k), whichever is longer (the gathers not counted).
fn bound(mapped: usize, k: usize, mc: Machine) -> f64 {
    let n = 3 + 3 * mapped;
    mc.predict_bound(n, 3) + mc.update_bound(n, k, 0)
}

/// One bin of landmarks mapped.
struct Bin {
    /// Its first count (the bin holds `from..from + width`).
    from: usize,
    /// Its width \[landmarks\].
    width: usize,
    /// Median step time \[s\].
    median_s: f64,
    /// Median bound of those steps \[s\].
    bound_s: f64,
    /// Steps in the bin.
    steps: usize,
    /// The largest resident size after any of them \[bytes\].
    rss_max: Option<f64>,
}

/// Per bin of landmarks mapped, over the steps with an update (k > 0).
fn bins(run: &Run, mc: Machine, width: usize) -> Vec<Bin> {
    type Samples = (Vec<f64>, Vec<f64>, Option<f64>);
    let mut by: BTreeMap<usize, Samples> = BTreeMap::new();
    for s in run.steps.iter().filter(|s| s.rows > 0) {
        let e = by.entry(s.mapped / width).or_default();
        e.0.push(s.seconds);
        e.1.push(bound(s.mapped, s.rows, mc));
        e.2 = match (e.2, s.rss) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
    }
    by.into_iter()
        .map(|(b, (mut t, mut bd, rss_max))| {
            let c = t.len();
            Bin {
                from: b * width,
                width,
                median_s: median(&mut t),
                bound_s: median(&mut bd),
                steps: c,
                rss_max,
            }
        })
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn plot(path: &PathBuf, title: &str, series: &[(&str, Vec<Bin>)]) {
    let xmax = series
        .iter()
        .flat_map(|(_, b)| b.iter().map(|x| x.from + x.width))
        .max()
        .unwrap_or(100) as f64;
    let ymax = series
        .iter()
        .flat_map(|(_, b)| b.iter().map(|x| x.median_s.max(x.bound_s) * 1e3))
        .fold(1.0, f64::max);
    let root = SVGBackend::new(path, (760, 460)).into_drawing_area();
    root.fill(&WHITE).expect("svg");
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..xmax * 1.05, 0.0..ymax * 1.1)
        .expect("chart");
    chart
        .configure_mesh()
        .x_desc("landmarks mapped")
        .y_desc("ms per step (median per bin of landmarks)")
        .draw()
        .expect("mesh");
    let colours = [BLUE, RED, GREEN, MAGENTA];
    for ((name, b), colour) in series.iter().zip(colours) {
        let mid = |x: &Bin| (x.from + x.width / 2) as f64;
        let pts: Vec<(f64, f64)> = b.iter().map(|x| (mid(x), x.median_s * 1e3)).collect();
        chart
            .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
            .expect("series")
            .label(name.to_string())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        let bd: Vec<(f64, f64)> = b.iter().map(|x| (mid(x), x.bound_s * 1e3)).collect();
        chart
            .draw_series(LineSeries::new(bd, colour.mix(0.5).stroke_width(1)))
            .expect("bound")
            .label(format!("{name}: bound"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.mix(0.5)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .expect("legend");
    root.present().expect("svg");
}

/// Prints each run's table and adds its bins to `json` (under `world`); returns the
/// series to plot.
fn table<'a>(
    runs: &'a [Run],
    mc1: Machine,
    mc2: Machine,
    world: &str,
    width: usize,
    json: &mut Vec<serde_json::Value>,
    runs_json: &mut Vec<serde_json::Value>,
) -> Vec<(&'a str, Vec<Bin>)> {
    let mut series = Vec::new();
    for r in runs {
        let mc = if r.threads > 1 { mc2 } else { mc1 };
        let b = bins(r, mc, width);
        // One n×n matrix at the final map size, beside the run's peak resident memory.
        let n = 3 + 3 * r.mapped;
        let matrix = 8.0 * (n * n) as f64;
        println!(
            "{}: {} landmarks mapped at the end, {:.1} ms/step ({} ms CPU), peak RSS {} (one n×n matrix at the end: {:.0} MB)",
            r.name,
            r.mapped,
            r.ms_per_step,
            r.cpu_ms_per_step
                .map_or("n/a".into(), |c| format!("{c:.1}")),
            r.peak_rss
                .map_or("n/a".into(), |b| format!("{:.0} MB", b / 1e6)),
            matrix / 1e6
        );
        runs_json.push(serde_json::json!({
            "world": world, "run": r.name, "threads": r.threads,
            "landmarks_mapped": r.mapped, "ms_per_step": r.ms_per_step,
            "cpu_ms_per_step": r.cpu_ms_per_step, "peak_rss_bytes": r.peak_rss,
            "matrix_bytes_at_end": matrix,
        }));
        println!("  mapped ≥   steps   median ms   bound ms   ratio   RSS max MB");
        for &Bin {
            from: c,
            median_s: t,
            bound_s: bd,
            steps: k,
            rss_max,
            ..
        } in &b
        {
            println!(
                "  {c:>8} {k:>7} {:>11.2} {:>10.2} {:>7.2} {:>12}",
                t * 1e3,
                bd * 1e3,
                t / bd,
                rss_max.map_or("n/a".into(), |m| format!("{:.0}", m / 1e6))
            );
            json.push(serde_json::json!({
                "world": world, "run": r.name, "threads": r.threads, "landmarks_mapped": c, "steps": k,
                "median_s": t, "bound_s": bd, "rss_max_bytes": rss_max,
            }));
        }
        series.push((r.name, b));
    }
    series
}

fn main() {
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let count = env("SCALING_COUNT", 3000.0) as usize;
    let duration = env("SCALING_DURATION", 120.0);
    let (mc1, mc2) = (Machine::measure(1), Machine::measure(2));
    let box_runs = env("SCALING_BOX", 1.0) > 0.0;
    let runs = if box_runs {
        vec![
            run(
                "full EKF, 1 thread",
                &scenario(count, duration, 1, None, false),
                1,
            ),
            run(
                "full EKF, 2 threads",
                &scenario(count, duration, 2, None, false),
                2,
            ),
            run(
                "bounded map (200), 1 thread",
                &scenario(count, duration, 1, Some(LIMIT), false),
                1,
            ),
            run(
                "compressed (10 m, 1 m), 1 thread",
                &scenario(count, duration, 1, None, true),
                1,
            ),
        ]
    } else {
        Vec::new()
    };
    let (mc1, mc2) = (mc1.max(Machine::measure(1)), mc2.max(Machine::measure(2)));
    println!(
        "machine: triad {:.1} GB/s, matmul {:.1} GFlop/s; two threads {:.1} GB/s, {:.1} GFlop/s",
        mc1.bandwidth / 1e9,
        mc1.flops / 1e9,
        mc2.bandwidth / 1e9,
        mc2.flops / 1e9
    );
    let (mut json, mut runs_json) = (Vec::new(), Vec::new());
    let series = table(&runs, mc1, mc2, "box", BIN, &mut json, &mut runs_json);
    let strip_runs = if env("SCALING_STRIP", 1.0) > 0.0 {
        vec![
            run("strip, full EKF", &strip(false), 1),
            run("strip, compressed (8 m, 1.5 m)", &strip(true), 1),
        ]
    } else {
        Vec::new()
    };
    let strip_series = table(
        &strip_runs,
        mc1,
        mc2,
        "strip",
        BIN,
        &mut json,
        &mut runs_json,
    );
    let big = env("SCALING_BIG", 1.0) > 0.0;
    let mut big_runs = if big {
        vec![
            run(
                "big strip, full EKF, 1 thread",
                &big_strip(1, None, false),
                1,
            ),
            run(
                "big strip, full EKF, 2 threads",
                &big_strip(2, None, false),
                2,
            ),
            run(
                "big strip, bounded map (200)",
                &big_strip(1, Some(LIMIT), false),
                1,
            ),
        ]
    } else {
        Vec::new()
    };
    // Compressed mode in the big strip is opt-in: its area (radius 11 m in a 12 m wide
    // field of 10 000 landmarks) covers about a fifth of the field, and each global update
    // is a rank update of that size over all of P (measured 2026-12-18: still running
    // after 21 minutes, 90 % of its time in faer's gemm, where the full EKF took 552 s).
    if big && env("SCALING_BIG_COMPRESSED", 0.0) > 0.0 {
        let s = big_strip(1, None, true);
        big_runs.push(run("big strip, compressed (11 m, 1.5 m)", &s, 1));
    }
    let big_series = table(
        &big_runs,
        mc1,
        mc2,
        "big_strip",
        BIG_BIN,
        &mut json,
        &mut runs_json,
    );
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench");
    std::fs::create_dir_all(&dir).expect("target/bench");
    let doc = serde_json::json!({
        "machine": {
            "triad_bandwidth_bytes_per_s": mc1.bandwidth, "matmul_flops_per_s": mc1.flops,
            "triad_bandwidth_2threads_bytes_per_s": mc2.bandwidth,
            "matmul_2threads_flops_per_s": mc2.flops,
        },
        "world_landmarks": count, "duration_s": duration,
        "big_world_landmarks": BIG_COUNT, "big_duration_s": BIG_DURATION_S,
        "bins": json, "runs": runs_json,
    });
    std::fs::write(
        dir.join("scaling.json"),
        serde_json::to_string_pretty(&doc).expect("json"),
    )
    .expect("scaling.json");
    if !series.is_empty() {
        plot(
            &dir.join("scaling.svg"),
            "Pipeline step time against landmarks mapped",
            &series,
        );
    }
    if !strip_series.is_empty() {
        plot(
            &dir.join("scaling-strip.svg"),
            "The strip: full EKF and compressed mode",
            &strip_series,
        );
    }
    if !big_series.is_empty() {
        plot(
            &dir.join("scaling-big.svg"),
            "The big strip (10 000 landmarks, 20 updates a step)",
            &big_series,
        );
    }
    eprintln!(
        "scaling bench: wrote {} and scaling.svg",
        dir.join("scaling.json").display()
    );
}
