//! Dead-reckoning drift of a scenario over several seeds: runs the simulator, integrates
//! its odometry, and prints the odometry ATE and final error per seed, with the number of
//! landmarks seen per image. Optionally writes the outputs of the first seed (with the
//! odometry standing in for an estimate) to a directory.
//!
//! `cargo run --release -p vslam-sim --example drift -- [SEEDS] [SCENARIO.toml] [OUT_DIR]`
#![allow(clippy::print_stdout)]

use nalgebra::Matrix3;
use vslam_sim::{
    DeadReckoning, Scenario, Simulator, StepRecord, Summary, TimeSpan, write_run_outputs,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).map_or(Ok(4), |s| s.parse())?;
    let base = match args.get(2).filter(|s| !s.is_empty() && s.as_str() != "-") {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default_scenario(),
    };
    println!(
        "seed  steps  ate_odometry_m  final_error_odometry_m  obs/image(mean,min after still,images with <5)  s"
    );
    for seed in 0..seeds {
        let scenario = Scenario {
            seed,
            ..base.clone()
        };
        let started = std::time::Instant::now();
        let mut sim = Simulator::new(&scenario)?;
        let still = scenario.start.still_seconds;
        let mut dr = DeadReckoning::new(sim.start_pose());
        let mut records = Vec::new();
        let (mut obs_sum, mut obs_min, mut n) = (0usize, usize::MAX, 0usize);
        let mut events: Vec<TimeSpan> = Vec::new();
        let mut last_moving = 0.0;
        let mut few = 0usize;
        while let Some(step) = sim.next_step() {
            let odometry = dr.update(&step.odometry, step.dt)?;
            obs_sum += step.observations.len();
            if step.true_velocity.v.abs() > 1e-9 || step.true_velocity.omega.abs() > 1e-9 {
                last_moving = step.t;
            }
            n += 1;
            if step.t >= still {
                obs_min = obs_min.min(step.observations.len());
                few += usize::from(step.observations.len() < 5);
            }
            if let Some(kind) = step.fault {
                let start = step.t - step.dt;
                match events.last_mut() {
                    Some(e) if (e.end - start).abs() < 1e-9 && e.label == kind.as_str() => {
                        e.end = step.t
                    }
                    _ => events.push(TimeSpan {
                        start,
                        end: step.t,
                        label: kind.as_str().into(),
                    }),
                }
            }
            records.push(StepRecord {
                t: step.t,
                truth: step.true_pose,
                odometry,
                estimate: odometry,
                estimate_cov: Matrix3::identity() * 1e-2,
                nis: None,
                nis_dof: 0,
                landmarks_mapped: 0,
                step_seconds: 0.0,
            });
        }
        let elapsed = started.elapsed().as_secs_f64();
        let s = Summary::compute(&records, &[], sim.world())?;
        println!(
            "{seed:>4}  {:>5}  {:>14.3}  {:>22.3}  {:>8.1} {:>4} {few:>5}  {elapsed:.3}",
            s.steps,
            s.ate_odometry_m,
            s.final_error_odometry_m,
            obs_sum as f64 / n as f64,
            obs_min,
        );
        if seed == 0
            && let Some(dir) = args.get(3)
        {
            let out = write_run_outputs(dir, &records, &[], sim.world(), &events)?;
            println!(
                "wrote {} files to {dir}; events {events:?}",
                out.files.len()
            );
            let last = records.last().unwrap();
            println!(
                "final truth {:?}; last moving at t = {last_moving:.1} s",
                last.truth
            );
        }
    }
    Ok(())
}
