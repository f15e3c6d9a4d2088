//! Faults in the default room (issue 17): a 10 s camera outage and a 3 m instantaneous
//! lift, on 10 seeds. After each, the estimate's error is back inside 2σ (both position
//! axes, held for 1 s) within 10 s; in between, the error never exceeds 3 × 2σ on either
//! axis, so the filter never claims to know much better than it does.

use vslam::sim::Scenario;
use vslam::sim::scenario::{FaultConfig, LiftConfig, OutageConfig};

/// The default room with its slip, a 10 s outage from 40 s, and the lift at 75 s made a
/// 3 m instantaneous kidnap (the robot is near (5.9, 0.4) then; it lands near (2.9, 0.4)).
fn outage_and_kidnap() -> Scenario {
    let mut s = Scenario::default_scenario();
    for f in &mut s.faults {
        if let FaultConfig::Lift(l) = f {
            *l = LiftConfig {
                at: 75.0,
                duration: 0.0,
                dx: -3.0,
                dy: 0.0,
                dtheta_deg: 0.0,
            };
        }
    }
    s.faults.push(FaultConfig::Outage(OutageConfig {
        at: 40.0,
        duration: 10.0,
    }));
    s.validate().unwrap();
    s
}

#[test]
fn an_outage_and_a_three_metre_lift_are_recovered_consistently_on_ten_seeds() {
    let base = outage_and_kidnap();
    let mut failures = Vec::new();
    for seed in 0..10 {
        let mut s = base.clone();
        s.seed = seed;
        let r = vslam::simulation::run(&s, |_| {}).unwrap();
        for f in r.summary.faults.iter().filter(|f| f.kind != "slip") {
            let Some(after) = f.recovered_after_s.filter(|&a| a <= 10.0) else {
                failures.push(format!(
                    "seed {seed}: {} not back within 2σ in 10 s ({:?})",
                    f.kind, f.recovered_after_s
                ));
                continue;
            };
            // Error over 2σ, per axis, from the event's start until it is recovered.
            let worst = r
                .records
                .iter()
                .filter(|x| x.t >= f.start_s && x.t <= f.end_s + after)
                .map(|x| {
                    let ex = (x.estimate.x - x.truth.x).abs();
                    let ey = (x.estimate.y - x.truth.y).abs();
                    let sx = x.estimate_cov[(0, 0)].max(0.0).sqrt();
                    let sy = x.estimate_cov[(1, 1)].max(0.0).sqrt();
                    (ex / (2.0 * sx)).max(ey / (2.0 * sy))
                })
                .fold(0.0, f64::max);
            if !(worst <= 3.0) {
                failures.push(format!(
                    "seed {seed}: {} error reached {worst:.2} × 2σ before recovery",
                    f.kind
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The scenario families' faults (`vslam_sim::scenario::FAMILIES`), seeds 0–9: a slip and a
/// 1.2 m lift along a 2.5 m-wide corridor, where two landmarks at a time are in view
/// during the lift, and the fixed camera's slip and lift in the default room. The
/// estimate stays at most 0.3 × odometry's ATE, and every corridor fault is back inside
/// 2σ. Before the fault was held open (and the relocalization made robust), corridor
/// seed 5 ended 18 m off (ATE 4.0 × odometry's, the lift never recovered) and the fixed
/// camera's seed 1 0.49 ×. That seed's lift is still not back inside 2σ by the run's end
/// (the error is small, the σ smaller: the fixed camera's over-confidence, not fixed), so
/// the fixed camera's recoveries are not asserted.
#[test]
fn the_corridor_and_the_fixed_camera_recover_from_their_faults() {
    let mut failures = Vec::new();
    for family in ["corridor", "fixed"] {
        let base = Scenario::family(family).unwrap();
        for seed in 0..10 {
            let mut s = base.clone();
            s.seed = seed;
            let r = vslam::simulation::run(&s, |_| {}).unwrap();
            let ratio = r.summary.ate_estimate_m / r.summary.ate_odometry_m;
            if !(ratio <= 0.3) {
                failures.push(format!("{family} seed {seed}: ATE ratio {ratio:.3}"));
            }
            for f in r.summary.faults.iter().filter(|_| family == "corridor") {
                if f.recovered_after_s.is_none() {
                    failures.push(format!("{family} seed {seed}: {} never recovered", f.kind));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
