//! Recovery from a lift (the robot carried elsewhere while the wheels report nothing),
//! through the public pipeline: a range–bearing sensor maps a ring of landmarks from a
//! noisy circle, then the robot is put down metres away in one step. The recovery
//! relocalizes the pose on the established landmarks, sizes the inflation from the
//! displacement and linearizes the step's observations there: the estimate is back at the
//! map's accuracy in that step and 2σ covers the error afterwards. With the fixed
//! inflation alone the first update, linearized metres away, lands short of the robot with
//! a small σ.

mod common;

use common::*;

use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::Pose2;
use vslam_map::{FaultRecovery, NisAlarm, Recovery, SlamConfig};
use vslam_sensors::RangeBearing;

/// What a run with a lift of `lift` at step `at` shows from the lift on: (the position
/// error after the lift's step, the largest per-axis |error| / 2σ over the 100 steps
/// from it, whether a fault was suspected at the lift).
fn lifted(relocalize: bool, seed: u64, lift: Vector2<f64>) -> (f64, f64, bool) {
    let sensor = RangeBearing::new(0.05, 0.01);
    let world = ring2(24, 6.0);
    let config = SlamConfig {
        recovery: Recovery::InflatePose(FaultRecovery {
            relocalize,
            ..FaultRecovery::default()
        }),
        ..SlamConfig::default()
    };
    let noise = per_step_noise(0.02, 0.02);
    let mut slam = slam_at_origin(noise, sensor, config);
    let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
    let at = 300;
    let (mut error_at_lift, mut worst, mut suspected) = (f64::NAN, 0.0_f64, false);
    for (k, s) in circle(at + 100, 0.1, 0.5, 3.0, noise, seed)
        .iter()
        .enumerate()
    {
        let truth = if k >= at {
            Pose2::new(s.truth.x + lift.x, s.truth.y + lift.y, s.truth.theta)
        } else {
            s.truth
        };
        let obs = observe(&sensor, (), &truth, &world, &[0.05, 0.01], &mut rng);
        let report = slam.step(&s.control, s.dt, &obs).unwrap();
        let (p, c) = (slam.pose(), slam.pose_covariance());
        if k < at {
            continue;
        }
        let (ex, ey) = (p.x - truth.x, p.y - truth.y);
        if k == at {
            suspected = report.fault_suspected;
            error_at_lift = ex.hypot(ey);
        }
        let rx = ex.abs() / (2.0 * c[(0, 0)].sqrt());
        let ry = ey.abs() / (2.0 * c[(1, 1)].sqrt());
        worst = worst.max(rx).max(ry);
    }
    (error_at_lift, worst, suspected)
}

/// A 2 m lift: with the relocalization the lift's own step brings the estimate back
/// within 5 cm (measured ≤ 0.032 m over seeds 0–4) and the error stays within 2 × 2σ on
/// each axis for the 100 steps from it (measured ≤ 1.57); the fixed inflation alone is
/// 0.09–0.27 m off after that step and its error reaches 9.7 × 2σ (seed 2).
#[test]
fn a_lift_of_metres_is_recovered_at_once_with_the_error_covered() {
    let lift = Vector2::new(-1.5, 1.3);
    let mut worst_fixed = 0.0_f64;
    for seed in 0..5 {
        let (error, worst, suspected) = lifted(true, seed, lift);
        assert!(suspected, "seed {seed}: the lift was not noticed");
        assert!(error < 0.05, "seed {seed}: {error:.3} m off after the lift");
        assert!(worst <= 2.0, "seed {seed}: error {worst:.2} × 2σ");
        let (fixed_error, fixed_worst, _) = lifted(false, seed, lift);
        assert!(
            fixed_error > error,
            "seed {seed}: {fixed_error:.3} m with the fixed inflation"
        );
        worst_fixed = worst_fixed.max(fixed_worst);
    }
    assert!(worst_fixed > 3.0, "fixed inflation: {worst_fixed:.2} × 2σ");
}

/// A lift seen by hundreds of precise observations: the recovery inflates the pose to
/// σ ≈ 0.5 m, and the stacked update would bring that variance down by ~10⁵ at once, more
/// than the estimator's precision guard lets f64 do (it refuses the update whole). The
/// step applies the block in halves instead: the lift's step updates, with no error, and
/// the estimate is back on the robot, as close as it was before the lift (≈ 1.5 cm, with
/// σ ≈ 3 mm: these precise sensors make the plain EKF over-confident before any fault).
/// Before the fallback every step from the lift on updated nothing (the inflated pose
/// stayed inflated, the error stayed the lift's 1 m) — the failure of the dense simulated
/// world after its lift.
#[test]
fn a_block_the_precision_guard_refuses_whole_is_applied_in_parts() {
    let sensor = RangeBearing::new(0.002, 0.0002);
    let world = ring2(250, 6.0);
    let noise = per_step_noise(0.02, 0.02);
    let mut slam = slam_at_origin(noise, sensor, SlamConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (at, lift) = (80, Vector2::new(0.8, -0.6));
    let (mut before, mut parts_at_lift) = (0.0_f64, 0);
    for (k, s) in circle(at + 20, 0.1, 0.5, 3.0, noise, 3).iter().enumerate() {
        let truth = if k >= at {
            Pose2::new(s.truth.x + lift.x, s.truth.y + lift.y, s.truth.theta)
        } else {
            s.truth
        };
        let obs = observe(&sensor, (), &truth, &world, &[0.002, 0.0002], &mut rng);
        let report = slam.step(&s.control, s.dt, &obs).unwrap();
        let p = slam.pose();
        let error = (p.x - truth.x).hypot(p.y - truth.y);
        if k < at {
            before = before.max(error);
            continue;
        }
        assert!(
            report.update_error.is_none(),
            "step {k}: {:?}",
            report.update_error
        );
        assert!(
            report.matched.len() > 100,
            "step {k}: {} matched",
            report.matched.len()
        );
        assert!(
            error < before + 0.005,
            "step {k}: {error:.4} m off, {before:.4} m before the lift"
        );
        if k == at {
            assert!(report.fault_suspected, "the lift was not noticed");
            parts_at_lift = report.update_parts;
        }
    }
    assert!(parts_at_lift > 1, "the lift's update was applied whole");
}

/// A small jump (0.1 m, the robot put down a little off its path): every landmark's
/// range and bearing move by less than its own gate lets through, so no observation is
/// gated and the per-observation trigger does not fire, but all of them move the same
/// way. With `nis_alarm` the joint NIS of the jump's own step, tested before its update,
/// triggers the recovery in that step; without it nothing is suspected.
#[test]
fn the_nis_alarm_fires_in_the_step_of_a_jump_no_observation_shows() {
    let jumped = |alarm: Option<NisAlarm>| {
        let sensor = RangeBearing::new(0.05, 0.01);
        let world = ring2(24, 6.0);
        let config = SlamConfig {
            recovery: Recovery::InflatePose(FaultRecovery {
                nis_alarm: alarm,
                ..FaultRecovery::default()
            }),
            ..SlamConfig::default()
        };
        let noise = per_step_noise(0.02, 0.02);
        let mut slam = slam_at_origin(noise, sensor, config);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (at, jump) = (300, Vector2::new(0.1, 0.0));
        let mut suspected = Vec::new();
        for (k, s) in circle(at + 1, 0.1, 0.5, 3.0, noise, 4).iter().enumerate() {
            let truth = if k >= at {
                Pose2::new(s.truth.x + jump.x, s.truth.y + jump.y, s.truth.theta)
            } else {
                s.truth
            };
            let obs = observe(&sensor, (), &truth, &world, &[0.05, 0.01], &mut rng);
            let report = slam.step(&s.control, s.dt, &obs).unwrap();
            if k == at {
                assert!(
                    report.gated_out.len() < report.matched.len() / 4,
                    "{report:?}"
                );
            }
            suspected.push(report.fault_suspected);
        }
        suspected
    };
    let alarm = NisAlarm {
        steps: 1,
        probability: 0.999,
    };
    let without = jumped(None);
    let with = jumped(Some(alarm));
    assert!(!without[300], "the gate trigger saw the jump");
    assert!(with[300], "the alarm missed the jump");
    // Before the jump, the alarm did not fire more often than its false-alarm rate lets
    // one expect (0.1 % of 300 tests).
    let false_alarms = with[..300].iter().filter(|&&s| s).count();
    assert!(false_alarms <= 2, "{false_alarms} false alarms");
}
