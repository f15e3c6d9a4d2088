//! `cargo run --release -p custom-sensor [OUT]`: the default scenario with the example's
//! range–bearing–elevation sensor; writes every output into OUT (default
//! `out/custom-sensor`) and prints the ATE of dead reckoning and of the estimate.

#![allow(clippy::print_stdout)]

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "out/custom-sensor".into());
    let scenario = vslam_sim::Scenario::default_scenario();
    let r = custom_sensor::run(&scenario, Some(std::path::Path::new(&out)))?;
    let s = &r.summary;
    println!(
        "custom sensor: ATE odometry {:.3} m, estimate {:.3} m ({:.1}× better); {} / {} landmarks mapped; outputs in {out}",
        s.ate_odometry_m,
        s.ate_estimate_m,
        s.ate_odometry_m / s.ate_estimate_m,
        s.landmarks_mapped,
        s.landmarks_true
    );
    Ok(())
}
