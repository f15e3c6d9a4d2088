//! The consensus test (one-point RANSAC, `SlamConfig::consensus`): two wrong ranges that
//! each pass the gate under an uncertain pose are held out of the update and stay out
//! (the gate after it refuses them), so the pose is not dragged; correct observations it
//! holds out come back after the update; it stays off in a fault-recovery step and with
//! too few matches.

use nalgebra::{Matrix3, Vector2};
use vslam_geometry::Pose2;
use vslam_map::{ConsensusConfig, FeatureId, Measurement, Slam, SlamConfig, StepReport};
use vslam_sensors::{RangeBearing, Unicycle, UnicycleNoise};

type RbSlam = Slam<Unicycle, RangeBearing, 3, 2, 2, 2>;

/// Twelve landmarks on a ring of radius 3 m around (1, 0).
fn world() -> Vec<Vector2<f64>> {
    (0..12)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 12.0;
            Vector2::new(1.0 + 3.0 * a.cos(), 3.0 * a.sin())
        })
        .collect()
}

/// Exact range–bearing readings of every landmark from `pose`, with `range_error` added
/// to the readings named in it.
fn readings(pose: &Pose2, range_error: &[(usize, f64)]) -> Vec<Measurement<(), 2>> {
    world()
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let d = l - Vector2::new(pose.x, pose.y);
            let extra: f64 = range_error.iter().filter(|e| e.0 == k).map(|e| e.1).sum();
            let bearing = vslam_geometry::wrap_angle(d.y.atan2(d.x) - pose.theta);
            Measurement {
                feature: Some(FeatureId(k as u64)),
                setting: (),
                z: Vector2::new(d.norm() + extra, bearing),
            }
        })
        .collect()
}

/// A map of the ring from the exactly known origin, then a 1 m drive whose odometry is
/// trusted to 0.3 m only, and the readings there (`range_error` added); the step's report
/// and the pose error after it.
fn drive(consensus: Option<ConsensusConfig>, range_error: &[(usize, f64)]) -> (StepReport, f64) {
    let noise = UnicycleNoise {
        sigma_v: 0.3,
        sigma_omega: 0.05,
        ..UnicycleNoise::default()
    };
    let config = SlamConfig {
        consensus,
        ..SlamConfig::default()
    };
    let mut slam: RbSlam = Slam::new(
        Unicycle::new(noise).unwrap(),
        RangeBearing::new(0.05, 0.01),
        config,
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let report = slam
        .step(&Vector2::zeros(), 0.0, &readings(&Pose2::identity(), &[]))
        .unwrap();
    assert_eq!(report.initialized.len(), 12);
    // Seen ten times more, standing still: established landmarks for the fault recovery.
    for _ in 0..10 {
        let report = slam
            .step(&Vector2::zeros(), 0.1, &readings(&Pose2::identity(), &[]))
            .unwrap();
        assert_eq!(report.matched.len(), 12);
    }
    let truth = Pose2::new(1.0, 0.0, 0.0);
    let report = slam
        .step(&Vector2::new(1.0, 0.0), 1.0, &readings(&truth, range_error))
        .unwrap();
    let p = slam.pose();
    (report, (p.x - truth.x).hypot(p.y - truth.y))
}

/// Ranges 0.6 m long on landmarks 0 and 1: within the gate at the prior (σ ≈ 0.3 m).
const WRONG: [(usize, f64); 2] = [(0, 0.6), (1, 0.6)];

#[test]
fn wrong_matches_within_the_gate_are_held_out_and_stay_out() {
    let (plain, plain_error) = drive(None, &WRONG);
    assert_eq!(plain.matched.len(), 12, "the gate alone accepts all");
    assert_eq!(plain.consensus_hypotheses, 0);
    let (report, error) = drive(Some(ConsensusConfig::default()), &WRONG);
    assert!(!report.fault_suspected);
    assert_eq!(report.consensus_hypotheses, 12);
    assert_eq!(report.consensus_held_out, 2);
    assert_eq!(report.consensus_rescued, 0);
    let gated: Vec<usize> = report.gated_out.iter().map(|g| g.0).collect();
    assert_eq!(gated, [0, 1]);
    assert_eq!(report.matched.len(), 10);
    assert!(
        error < 1e-3 && plain_error > 0.03,
        "pose error {error} with the test, {plain_error} without"
    );
}

#[test]
fn correct_observations_held_out_come_back_after_the_update() {
    // An inlier bound of 0.2 σ: most correct readings (2 cm off here, 0.4 σ) are held out
    // of the first update, and all of them pass the gate after it.
    let tight = ConsensusConfig {
        inlier_probability: 0.02,
        ..ConsensusConfig::default()
    };
    let small: Vec<(usize, f64)> = (0..12)
        .map(|k| (k, if k % 2 == 0 { 0.02 } else { -0.02 }))
        .collect();
    let (report, _) = drive(Some(tight), &small);
    assert!(report.consensus_held_out > 0);
    assert_eq!(report.consensus_rescued, report.consensus_held_out);
    assert!(report.gated_out.is_empty(), "{:?}", report.gated_out);
    assert_eq!(report.matched.len(), 12);
    let (total, dof) = report.step_nis.unwrap();
    assert!(total.is_finite() && dof == 24);
}

#[test]
fn too_few_matches_or_a_suspected_fault_skip_the_test() {
    let few = ConsensusConfig {
        min_matches: 13,
        ..ConsensusConfig::default()
    };
    let (report, _) = drive(Some(few), &WRONG);
    assert_eq!(report.consensus_hypotheses, 0);
    assert_eq!(report.matched.len(), 12);
    // Every reading 2 m long: the recovery takes the step over; no consensus test then.
    let all: Vec<(usize, f64)> = (0..12).map(|k| (k, 2.0)).collect();
    let (report, _) = drive(Some(ConsensusConfig::default()), &all);
    assert!(report.fault_suspected);
    assert_eq!(report.consensus_hypotheses, 0);
}
