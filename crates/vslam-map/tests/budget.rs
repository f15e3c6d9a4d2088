//! The per-step budget of updates (`SlamConfig::max_updates`): a step applies at most
//! that many matched observations, those it predicts least well, and leaves the others
//! out of the update and out of the buffer; a budget above what is seen changes nothing.

mod common;

use common::{circle, observe, per_step_noise, ring2, slam_at_origin};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::Pose2;
use vslam_map::{SlamConfig, StepReport};
use vslam_sensors::RangeBearing;

/// 16 range–bearing landmarks on a ring of 5 m, all in view, a circle of 600 steps with
/// odometry noise; the reports and the pose after each step, the final pose's covariance.
fn run(max_updates: Option<usize>) -> (Vec<StepReport>, Vec<Pose2>, nalgebra::Matrix3<f64>) {
    let noise = per_step_noise(0.02, 0.02);
    let rb = RangeBearing::new(0.05, 0.01);
    let config = SlamConfig {
        max_updates: max_updates.and_then(std::num::NonZeroUsize::new),
        ..SlamConfig::default()
    };
    let mut slam = slam_at_origin(noise, rb, config);
    let world = ring2(16, 5.0);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut reports, mut poses) = (Vec::new(), Vec::new());
    let traj = circle(600, 0.1, 0.4, 2.0, noise, 9);
    for s in &traj {
        let obs = observe(&rb, (), &s.truth, &world, &[0.05, 0.01], &mut rng);
        let report = slam.step(&s.control, s.dt, &obs).unwrap();
        reports.push(report);
        poses.push(slam.pose());
    }
    let truth = traj.last().unwrap().truth;
    let last = poses.last().unwrap();
    let error = nalgebra::Vector2::new(last.x - truth.x, last.y - truth.y);
    let cov = slam.pose_covariance();
    // The estimate stays consistent with its covariance at the end, budget or not.
    let info = cov.fixed_view::<2, 2>(0, 0).try_inverse().unwrap();
    let nees = error.dot(&(info * error));
    assert!(nees < 13.8, "final position NEES {nees} (χ²₂ 99.9 %: 13.8)");
    (reports, poses, cov)
}

#[test]
fn a_budget_bounds_every_update_and_leaves_the_rest_unused() {
    let (reports, _, cov) = run(Some(4));
    let (full_reports, _, full_cov) = run(None);
    let mut over = 0;
    for r in &reports {
        assert!(
            r.matched.len() <= 4,
            "step {}: {} applied",
            r.step,
            r.matched.len()
        );
        over += r.over_budget.len();
        for i in &r.over_budget {
            assert!(
                !r.matched.iter().any(|m| m.0 == *i),
                "step {}: {i} applied",
                r.step
            );
            assert!(
                !r.gated_out.iter().any(|g| g.0 == *i),
                "step {}: {i} gated",
                r.step
            );
            // (The initialization would not buffer a mapped feature's view either; the
            // unit test `select::tests` is the one that fails if the budget handed its
            // observations to the buffer.)
            assert!(!r.buffered.contains(i), "step {}: {i} buffered", r.step);
        }
        // Over budget only when the budget is full.
        assert!(
            r.over_budget.is_empty() || r.matched.len() == 4,
            "step {}",
            r.step
        );
    }
    // Most steps see all 16 landmarks mapped: 12 left out of each such step.
    assert!(over > 12 * 400, "{over} observations over budget");
    assert!(full_reports.iter().all(|r| r.over_budget.is_empty()));
    assert!(full_reports.iter().any(|r| r.matched.len() > 4));
    // Fewer observations, less information: the budgeted filter is less certain.
    assert!(
        cov[(0, 0)] > full_cov[(0, 0)],
        "{} vs {}",
        cov[(0, 0)],
        full_cov[(0, 0)]
    );
}

#[test]
fn a_budget_above_what_is_seen_changes_nothing() {
    let (reports, poses, cov) = run(Some(16));
    let (full_reports, full_poses, full_cov) = run(None);
    assert_eq!(poses, full_poses);
    assert_eq!(cov, full_cov);
    for (a, b) in reports.iter().zip(&full_reports) {
        assert_eq!(a.matched, b.matched);
        assert_eq!(a.initialized, b.initialized);
    }
}
