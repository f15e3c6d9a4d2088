//! The iterated update in the pipeline: it corrects a large heading error better than the
//! plain update, converges to the step's MAP estimate (checked with a dense cost and P⁻¹),
//! and keeps no iterate that raises the cost.

mod common;

use common::*;

use nalgebra::{Matrix3, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::Pose2;
use vslam_map::{
    FeatureId, InitConfig, LandmarkId, Measurement, Recovery, Slam, SlamConfig, UpdateConfig,
};
use vslam_sensors::{
    BearingOnly, ObservationModel, PtzCamera, RangeBearing, TwoViewInverseDepth, Unicycle,
    UnicycleNoise,
};

/// After a stretch without observations the heading is far off; the iterated update
/// (relinearizing at the updated estimate) lands nearer the truth than one linearization,
/// and `iterations = 1` is the plain EKF.
#[test]
fn iterated_update_corrects_a_large_heading_error_better() {
    let world = ring2(12, 4.0);
    let rb = RangeBearing::new(0.02, 0.005);
    let run = |iterations: usize| {
        let config = SlamConfig {
            update: UpdateConfig::block(iterations),
            recovery: Recovery::Off,
            ..SlamConfig::default()
        };
        let motion = Unicycle::new(per_step_noise(1.0, 0.4)).unwrap();
        let mut slam = Slam::new(motion, rb, config, Pose2::identity(), Matrix3::zeros()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut at = |p: &Pose2| observe(&rb, (), p, &world, &[0.0, 0.0], &mut rng);
        slam.step(&Vector2::zeros(), 0.0, &at(&Pose2::identity()))
            .unwrap();
        // The robot moved 0.8 m and turned 0.5 rad unseen by odometry (σ = 1 m, 0.4 rad).
        let truth = Pose2::new(0.8, 0.0, 0.5);
        let r = slam.step(&Vector2::zeros(), 1.0, &at(&truth)).unwrap();
        assert!(r.matched.len() >= 6, "{} matched", r.matched.len());
        // The kept iterates lowered the MAP cost below the plain step's; without
        // iterations nothing is reported.
        assert!(r.iterations < iterations.max(1));
        match r.iterated_cost {
            Some((plain, last)) => {
                assert!(iterations > 1 && r.iterations >= 1, "{r:?}");
                assert!(last < plain, "cost {last} vs the plain step's {plain}");
            }
            None => assert_eq!(iterations, 1),
        }
        let p = slam.pose();
        (p.theta - truth.theta).abs() + ((p.x - truth.x).powi(2) + (p.y - truth.y).powi(2)).sqrt()
    };
    let (plain, iterated) = (run(1), run(4));
    assert!(
        iterated < 0.5 * plain,
        "iterated error {iterated} vs plain {plain}"
    );
    // Zero linearizations cannot be written (it was refused by `validate`, naming
    // `iterations`; the count is now a non-zero integer, and the parser's error names the
    // table and the expected type, not the key).
    let err = toml::from_str::<SlamConfig>("[update]\nmode = \"block\"\niterations = 0")
        .unwrap_err()
        .to_string();
    assert!(err.contains("[update]") && err.contains("nonzero"), "{err}");
    assert_eq!(UpdateConfig::block(0).iterations(), 1);
}

/// The dense MAP cost of a step and half its gradient, with P₀ of `prior` inverted
/// densely: J(x) = (x − x₀)ᵀ P₀⁻¹ (x − x₀) + Σ eᵀ R⁻¹ e and
/// ∇J / 2 = P₀⁻¹ (x − x₀) − Σ Hᵀ R⁻¹ e, at the state of `at`, for the observations of
/// `matched`, with the sensor's own (unconstrained) Jacobians.
fn dense_map_cost<O, const Z: usize, const L: usize>(
    sensor: &O,
    prior: &vslam_ekf::Ekf,
    at: &vslam_ekf::Ekf,
    observations: &[Measurement<O::Setting, Z>],
    matched: &[(usize, LandmarkId)],
) -> (f64, nalgebra::DVector<f64>)
where
    O: ObservationModel<Z, L>,
{
    let n = prior.dim();
    assert_eq!(at.dim(), n);
    assert!(prior.blocks().eq(at.blocks()), "the same layout");
    let c = prior.covariance().to_mat();
    let c = c.as_ref();
    let p_inv = nalgebra::DMatrix::from_fn(n, n, |i, j| c[(i, j)])
        .try_inverse()
        .unwrap();
    let mut dx = nalgebra::DVector::from_fn(n, |i, _| at.mean()[i] - prior.mean()[i]);
    dx[2] = vslam_geometry::angle_diff(at.mean()[2], prior.mean()[2]);
    let mut grad = &p_inv * &dx;
    let mut cost = dx.dot(&grad);
    let r = at.robot_mean();
    let pose = Pose2::new(r[0], r[1], r[2]);
    for &(i, id) in matched {
        let m = &observations[i];
        let l = nalgebra::SVector::<f64, L>::from_column_slice(at.block_mean(id).unwrap());
        let lin = sensor.linearize(&m.setting, &pose, &l).unwrap();
        let e = sensor.residual(&m.z, &lin.z);
        let r_inv = sensor.noise_for(&m.z).try_inverse().unwrap();
        cost += e.dot(&(r_inv * e));
        let (gr, gl) = (
            lin.d_robot.transpose() * r_inv * e,
            lin.d_landmark.transpose() * r_inv * e,
        );
        for k in 0..3 {
            grad[k] -= gr[k];
        }
        for (k, idx) in at.block_range(id).unwrap().enumerate() {
            grad[idx] -= gl[k];
        }
    }
    (cost, grad)
}

/// A PTZ camera maps six 3-D landmarks over a 1.2 m drive (odometry exact), then in
/// step 41 the robot slips a little more than odometry says. Returns the pipeline after
/// step 41 — with the slipped observations, or without any (`observe_last = false`: its
/// state is then the prior of step 41's update, since a step without observations only
/// predicts and the prediction is deterministic) — with step 41's report and
/// observations.
fn ptz_slip(
    update: UpdateConfig,
    observe_last: bool,
) -> (
    Slam<Unicycle, PtzCamera, 3, 2, 2, 3>,
    vslam_map::StepReport,
    Vec<Measurement<vslam_geometry::PanTilt, 2>>,
) {
    let cam = PtzCamera::default();
    let setting = RIGHT;
    let config = SlamConfig {
        recovery: Recovery::Off,
        update,
        init: InitConfig {
            min_parallax_deg: 3.0,
            ..InitConfig::default()
        },
        ..SlamConfig::default()
    };
    let p0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(4e-4, 4e-4, 1e-4));
    let mut slam = Slam::new(Unicycle::default(), cam, config, Pose2::identity(), p0).unwrap();
    let world: Vec<nalgebra::Vector3<f64>> = (0..6)
        .map(|k| nalgebra::Vector3::new(-1.0 + 0.7 * k as f64, -3.0, 0.8 + 0.1 * k as f64))
        .collect();
    let obs_at = |pose: &Pose2| -> Vec<Measurement<vslam_geometry::PanTilt, 2>> {
        world
            .iter()
            .enumerate()
            .filter_map(|(k, l)| {
                Some(Measurement {
                    feature: Some(FeatureId(k as u64)),
                    setting,
                    z: cam.observe(&setting, pose, l).ok()?,
                })
            })
            .collect()
    };
    // Drive 1.2 m along x (odometry says 0.3 m/s, truth moves 0.03 m per step).
    let mut pose = Pose2::identity();
    for _ in 0..40 {
        pose = Pose2::new(pose.x + 0.03, pose.y, pose.theta);
        slam.step(&Vector2::new(0.3, 0.0), 0.1, &obs_at(&pose))
            .unwrap();
    }
    assert_eq!(slam.num_landmarks(), 6);
    // The robot slipped a little more than odometry says.
    let obs = if observe_last {
        obs_at(&Pose2::new(
            pose.x + 0.04,
            pose.y + 0.005,
            pose.theta + 0.004,
        ))
    } else {
        Vec::new()
    };
    let report = slam.step(&Vector2::new(0.3, 0.0), 0.1, &obs).unwrap();
    (slam, report, obs)
}

/// The iterated update converges to the MAP estimate of its step: with a camera
/// (3-D landmarks, pixels), the gradient of the dense MAP cost
/// P₀⁻¹ (x − x₀) − Σ Hᵀ R⁻¹ (z − h(x)), computed with P₀ inverted, is ≥ 1000× smaller
/// after 8 linearizations than after the plain update (measured: 4.2e1 → 1.9e-2); the
/// reported cost falls at every iterate and agrees with the dense one.
///
/// (It used the pipeline's private association and relinearization to run the iterates
/// one by one from one prior; here each iteration limit is a run of its own, and the
/// prior x₀, P₀ is a run whose last step has no observations.)
#[test]
fn iterated_update_converges_to_the_map_estimate() {
    let cam = PtzCamera::default();
    let mut results = Vec::new();
    for k in 1..=8 {
        let (prior, _, _) = ptz_slip(UpdateConfig::block(k), false);
        let (slam, report, obs) = ptz_slip(UpdateConfig::block(k), true);
        assert!(
            report.matched.len() >= 4,
            "{} matched",
            report.matched.len()
        );
        assert!(report.gated_out.is_empty() && report.initialized.is_empty());
        let (cost, grad) = dense_map_cost(&cam, prior.ekf(), slam.ekf(), &obs, &report.matched);
        results.push((k, report, cost, grad.norm()));
    }
    let (_, plain_report, plain_cost, plain_grad) = &results[0];
    assert_eq!(plain_report.iterated_cost, None);
    assert_eq!(plain_report.iterations, 0);
    for (k, report, cost, _) in &results[1..] {
        let (plain, last) = report.iterated_cost.expect("iterated");
        // The plain step of every run is the 1-linearization run's update.
        assert!(
            (plain - plain_cost).abs() <= 1e-9 * (1.0 + plain_cost),
            "{k}: plain cost {plain} vs dense {plain_cost}"
        );
        assert!(
            (last - cost).abs() <= 1e-9 * (1.0 + cost),
            "{k}: cost {last} vs dense {cost}"
        );
        assert!(last < plain, "{k}: cost {last} after the plain {plain}");
        // Every relinearization lowered the cost and was kept.
        assert_eq!(report.iterations, k - 1, "{report:?}");
    }
    // So the cost falls at every iterate.
    for w in results.windows(2) {
        let ((k0, _, c0, _), (k1, _, c1, _)) = (&w[0], &w[1]);
        assert!(
            c1 < c0,
            "{k1} linearizations end at cost {c1}, {k0} at {c0}"
        );
    }
    let (_, report, _, last_grad) = &results[7];
    assert!(
        *last_grad < 1e-3 * plain_grad,
        "gradient {last_grad:.3e} after 8 linearizations ({} kept), {plain_grad:.3e} after the plain step",
        report.iterations
    );
}

/// An iterate that would raise the cost is not kept. Two-view inverse-depth
/// landmarks are mapped over a 0.5 m drive; then odometry reports 1.54 m and a 0.3 rad
/// turn with σ ≈ 0.3 m, about the range to the landmarks, while the robot went
/// elsewhere. The first relinearization raises the cost, so the step ends on the plain
/// EKF update: the same state as with one linearization.
#[test]
fn an_iterate_that_raises_the_cost_is_not_kept() {
    let bo = BearingOnly::new(0.005);
    let world = [
        Vector2::new(1.71, 1.08),
        Vector2::new(-0.16, -1.93),
        Vector2::new(2.47, 0.04),
    ];
    let obs_at = |pose: &Pose2| -> Vec<Measurement<(), 1>> {
        world
            .iter()
            .enumerate()
            .filter_map(|(i, l)| {
                Some(Measurement {
                    feature: Some(FeatureId(i as u64)),
                    setting: (),
                    z: bo.observe(&(), pose, l).ok()?,
                })
            })
            .collect()
    };
    let run = |iterations: usize| {
        let config = SlamConfig {
            update: UpdateConfig::block(iterations),
            recovery: Recovery::Off,
            gate_probability: 0.9999999,
            init: InitConfig {
                min_parallax_deg: 5.0,
                ..InitConfig::default()
            },
            ..SlamConfig::default()
        };
        let noise = UnicycleNoise {
            sigma_v: 0.0,
            sigma_omega: 0.001,
            k_v: 0.21,
            k_omega: 0.077,
            reference_dt: None,
        };
        let motion = Unicycle::new(noise).unwrap();
        let sensor = TwoViewInverseDepth::new(0.005);
        let mut slam =
            Slam::new(motion, sensor, config, Pose2::identity(), Matrix3::zeros()).unwrap();
        let mut pose = Pose2::identity();
        slam.step(&Vector2::zeros(), 0.0, &obs_at(&pose)).unwrap();
        for _ in 0..10 {
            pose = Pose2::new(pose.x + 0.05, 0.0, 0.0);
            slam.step(&Vector2::new(0.05, 0.0), 1.0, &obs_at(&pose))
                .unwrap();
        }
        assert!(slam.num_landmarks() >= 2);
        let truth = Pose2::new(1.72, -0.65, 0.41);
        let report = slam
            .step(&Vector2::new(1.54, 0.3), 1.0, &obs_at(&truth))
            .unwrap();
        (slam, report)
    };
    let (iterated, report) = run(3);
    assert!(report.matched.len() >= 2, "{report:?}");
    assert_eq!(report.iterations, 0, "{report:?}");
    let (plain, last) = report.iterated_cost.unwrap();
    assert_eq!(plain, last);
    // (The earlier steps iterate too, so the two runs agree to rounding only.)
    let (reference, r1) = run(1);
    assert_eq!(r1.iterated_cost, None);
    for (a, b) in iterated.ekf().mean().iter().zip(reference.ekf().mean()) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    let (a, b) = (
        iterated.ekf().covariance().to_mat(),
        reference.ekf().covariance().to_mat(),
    );
    let (a, b) = (a.as_ref(), b.as_ref());
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            assert!((a[(i, j)] - b[(i, j)]).abs() < 1e-9, "P[{i}, {j}]");
        }
    }
}
