//! Dead-reckoning drift of a scenario over several seeds: runs the simulator with its
//! pan–tilt camera, integrates its odometry, and prints the odometry ATE and final error
//! per seed, with the number of landmarks seen per image.
//!
//! `cargo run --release -p vslam-sim --example drift -- [SEEDS] [SCENARIO.toml]`
#![allow(clippy::print_stdout)]

use vslam_sim::{DeadReckoning, Scenario, Simulator};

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
        let mut sim = Simulator::ptz(&scenario)?;
        let still = scenario.start.still_seconds;
        let mut dr = DeadReckoning::new(sim.start_pose());
        let (mut obs_sum, mut obs_min, mut n, mut few) = (0usize, usize::MAX, 0usize, 0usize);
        let (mut sq_sum, mut last_error) = (0.0, 0.0);
        while let Some(step) = sim.next_step() {
            let odometry = dr.update(&step.odometry, step.dt)?;
            let (dx, dy) = (odometry.x - step.true_pose.x, odometry.y - step.true_pose.y);
            sq_sum += dx * dx + dy * dy;
            last_error = dx.hypot(dy);
            obs_sum += step.observations.len();
            n += 1;
            if step.t >= still {
                obs_min = obs_min.min(step.observations.len());
                few += usize::from(step.observations.len() < 5);
            }
        }
        let elapsed = started.elapsed().as_secs_f64();
        println!(
            "{seed:>4}  {n:>5}  {:>14.3}  {last_error:>22.3}  {:>8.1} {:>4} {few:>5}  {elapsed:.3}",
            (sq_sum / n.max(1) as f64).sqrt(),
            obs_sum as f64 / n.max(1) as f64,
            obs_min,
        );
    }
    Ok(())
}
