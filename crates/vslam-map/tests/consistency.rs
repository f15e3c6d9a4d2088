//! Observability-constrained Jacobians keep the filter honest about the global heading.
//!
//! The robot drives blind for 20 s, so its heading σ grows. Then it maps landmarks it has
//! never seen, all from the same pose. Their frame inherits the heading error at that pose,
//! and no later relative measurement can reduce it. So the robot's heading σ must stay at
//! least the σ it had when it mapped them. The standard EKF breaks this: its Jacobians move
//! with the estimates, and the σ shrinks well below. The OC-EKF keeps it, with
//! range–bearing landmarks mapped at once and with bearing-only landmarks initialized from
//! cloned poses.

mod common;

use common::{circle, observe, ring2, slam_at_origin};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_map::{Jacobians, SlamConfig};
use vslam_sensors::{BearingOnly, RangeBearing, UnicycleNoise};

/// (heading σ when the landmarks were mapped, smallest heading σ afterwards, heading error
/// at the end).
fn run(observability_constrained: bool) -> (f64, f64, f64) {
    let noise = UnicycleNoise {
        sigma_v: 0.02,
        sigma_omega: 0.08,
        ..UnicycleNoise::default()
    };
    let rb = RangeBearing::new(0.05, 0.01);
    let config = SlamConfig {
        jacobians: if observability_constrained {
            Jacobians::ObservabilityConstrained
        } else {
            Jacobians::Standard
        },
        ..SlamConfig::default()
    };
    let mut slam = slam_at_origin(noise, rb, config);
    let world = ring2(16, 5.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut at_mapping, mut smallest) = (f64::NAN, f64::INFINITY);
    let mut last_error = 0.0;
    for (k, s) in circle(900, 0.1, 0.4, 2.0, noise, 7).iter().enumerate() {
        let obs = if k >= 200 {
            observe(&rb, (), &s.truth, &world, &[0.05, 0.01], &mut rng)
        } else {
            Vec::new()
        };
        let report = slam.step(&s.control, s.dt, &obs).unwrap();
        let sd = slam.pose_covariance()[(2, 2)].sqrt();
        if !report.initialized.is_empty() && at_mapping.is_nan() {
            at_mapping = sd;
        } else if k > 200 {
            smallest = smallest.min(sd);
        }
        last_error = vslam_geometry::angle_diff(slam.pose().theta, s.truth.theta);
    }
    assert_eq!(slam.num_landmarks(), 16);
    (at_mapping, smallest, last_error)
}

#[test]
fn heading_sigma_does_not_collapse_on_landmarks_mapped_after_a_blind_stretch() {
    let (at_mapping, smallest, error) = run(true);
    assert!(
        at_mapping > 0.1,
        "the blind stretch should leave σθ large: {at_mapping}"
    );
    assert!(
        smallest >= 0.9 * at_mapping,
        "OC-EKF: σθ fell from {at_mapping} to {smallest}"
    );
    assert!(
        error.abs() < 3.0 * smallest,
        "OC-EKF: heading error {error} vs σ {smallest}"
    );
    // The test has teeth: the standard EKF does lose the σ here.
    let (at_mapping, smallest, _) = run(false);
    assert!(
        smallest < 0.7 * at_mapping,
        "standard EKF: σθ {at_mapping} → {smallest}; expected the known spurious collapse"
    );
}

/// The same blind stretch with a bearing-only sensor: a landmark needs a second view, so
/// the first view's pose is cloned into the state at the first sighting (step 200) and
/// the landmark is initialized later from clone and current pose. Its frame inherits the
/// heading error at the clone, so the heading σ must stay at least the σ of that step.
/// With constrained Jacobians the directions of every clone and of every landmark made
/// from one must be right for that: measured, σθ stays at 1.000–1.001 × its value at the
/// first sighting, while the standard EKF's falls to 3 % of it. Returns (σθ at the first
/// sighting, smallest σθ after it, heading error at the end, landmarks mapped).
fn run_bearing_only(observability_constrained: bool, seed: u64) -> (f64, f64, f64, usize) {
    let noise = UnicycleNoise {
        sigma_v: 0.02,
        sigma_omega: 0.08,
        ..UnicycleNoise::default()
    };
    let bo = BearingOnly::new(0.01);
    let config = SlamConfig {
        jacobians: if observability_constrained {
            Jacobians::ObservabilityConstrained
        } else {
            Jacobians::Standard
        },
        ..SlamConfig::default()
    };
    let mut slam = slam_at_origin(noise, bo, config);
    let world = ring2(16, 5.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3 + seed);
    let (mut at_sighting, mut smallest) = (f64::NAN, f64::INFINITY);
    let mut last_error = 0.0;
    let mut clones_used = false;
    for (k, s) in circle(900, 0.1, 0.4, 2.0, noise, 7 + seed)
        .iter()
        .enumerate()
    {
        let obs = if k >= 200 {
            observe(&bo, (), &s.truth, &world, &[0.01], &mut rng)
        } else {
            Vec::new()
        };
        slam.step(&s.control, s.dt, &obs).unwrap();
        clones_used |= slam.ekf().num_clones() > 0;
        let sd = slam.pose_covariance()[(2, 2)].sqrt();
        if k == 200 {
            at_sighting = sd;
        } else if k > 200 {
            smallest = smallest.min(sd);
        }
        last_error = vslam_geometry::angle_diff(slam.pose().theta, s.truth.theta);
    }
    assert!(clones_used);
    (at_sighting, smallest, last_error, slam.num_landmarks())
}

#[test]
fn heading_sigma_does_not_collapse_on_bearing_only_landmarks_from_cloned_poses() {
    for seed in 0..2 {
        let (at_sighting, smallest, error, mapped) = run_bearing_only(true, seed);
        assert_eq!(mapped, 16, "seed {seed}");
        assert!(
            at_sighting > 0.1,
            "the blind stretch should leave σθ large: {at_sighting}"
        );
        assert!(
            smallest >= 0.9 * at_sighting,
            "seed {seed}, OC-EKF: σθ fell from {at_sighting} to {smallest}"
        );
        assert!(
            error.abs() < 3.0 * smallest,
            "seed {seed}, OC-EKF: heading error {error} vs σ {smallest}"
        );
        // The test has teeth: the standard EKF does lose the σ here.
        let (at_sighting, smallest, _, mapped) = run_bearing_only(false, seed);
        assert_eq!(mapped, 16, "seed {seed}");
        assert!(
            smallest < 0.7 * at_sighting,
            "seed {seed}, standard EKF: σθ {at_sighting} → {smallest}; expected the spurious collapse"
        );
    }
}
