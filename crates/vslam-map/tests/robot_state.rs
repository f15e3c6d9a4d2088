//! A robot state larger than the pose works with an existing sensor unchanged: a unicycle
//! whose reported turn rate has an unknown scale s_ω, estimated in the state
//! (x, y, θ, s_ω), maps a range–bearing world and learns the scale of a gyro that
//! over-reports by 5 %.

mod common;

use common::ring2;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector4};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use vslam_geometry::Pose2;
use vslam_map::{Measurement, Slam, SlamConfig};
use vslam_sensors::{
    MotionLinearization, MotionModel, ObservationModel, Odometry, RangeBearing, SensorError,
    Unicycle, UnicycleNoise, testing::check_motion_model,
};

/// The unicycle with an unknown turn-rate scale: θ' = θ + s_ω ω dt, the scale a slow
/// random walk.
#[derive(Debug, Clone, Copy)]
struct ScaledTurnRate {
    sigma_v: f64,
    sigma_omega: f64,
    /// σ of the scale's random walk per √s.
    scale_walk: f64,
}

impl MotionModel<4, 2> for ScaledTurnRate {
    fn propagate(
        &self,
        x: &SVector<f64, 4>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> Result<SVector<f64, 4>, SensorError> {
        let (s, c) = x[2].sin_cos();
        Ok(Vector4::new(
            x[0] + u[0] * c * dt,
            x[1] + u[0] * s * dt,
            vslam_geometry::wrap_angle(x[2] + x[3] * u[1] * dt),
            x[3],
        ))
    }

    fn linearize(
        &self,
        x: &SVector<f64, 4>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> Result<MotionLinearization<4, 2>, SensorError> {
        let (s, c) = x[2].sin_cos();
        let mut d_state = SMatrix::<f64, 4, 4>::identity();
        d_state[(0, 2)] = -u[0] * s * dt;
        d_state[(1, 2)] = u[0] * c * dt;
        d_state[(2, 3)] = u[1] * dt;
        let mut d_control = SMatrix::<f64, 4, 2>::zeros();
        d_control[(0, 0)] = c * dt;
        d_control[(1, 0)] = s * dt;
        d_control[(2, 1)] = x[3] * dt;
        Ok(MotionLinearization {
            state: self.propagate(x, u, dt)?,
            d_state,
            d_control,
        })
    }

    fn control_noise(&self, _u: &Vector2<f64>) -> SMatrix<f64, 2, 2> {
        SMatrix::from_diagonal(&Vector2::new(
            self.sigma_v.powi(2),
            self.sigma_omega.powi(2),
        ))
    }

    fn state_noise(&self, _x: &SVector<f64, 4>, dt: f64) -> SMatrix<f64, 4, 4> {
        let mut q = SMatrix::zeros();
        q[(3, 3)] = self.scale_walk.powi(2) * dt;
        q
    }
}

const MODEL: ScaledTurnRate = ScaledTurnRate {
    sigma_v: 0.02,
    sigma_omega: 0.02,
    scale_walk: 1e-3,
};

proptest! {
    #[test]
    fn scaled_turn_rate_jacobians_are_right(x in -5.0..5.0f64, y in -5.0..5.0f64, th in vslam_geometry::strategies::angle(),
                                            s in 0.5..1.5f64, v in -2.0..2.0f64, w in -2.0..2.0f64, dt in 0.01..0.5f64) {
        prop_assert!(check_motion_model(&MODEL, &Vector4::new(x, y, th, s), &Vector2::new(v, w), dt, 1e-6).is_ok());
    }
}

/// The gyro reports 5 % more turn than the robot makes.
const GYRO_SCALE: f64 = 1.05;

/// One simulated run: true poses, and the odometry (v, ω) as reported.
fn drive(steps: usize, seed: u64) -> Vec<(Pose2, Vector2<f64>)> {
    let truth_model = Unicycle::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nv = Normal::new(0.0, MODEL.sigma_v).unwrap();
    let nw = Normal::new(0.0, MODEL.sigma_omega).unwrap();
    let mut pose = Pose2::identity();
    let (v, r) = (0.5, 2.0);
    (0..steps)
        .map(|_| {
            let true_u = Odometry::new(v, v / r);
            pose = truth_model.propagate_pose(&pose, &true_u, 0.1).unwrap();
            let reported = Vector2::new(
                true_u.v + nv.sample(&mut rng),
                GYRO_SCALE * true_u.omega + nw.sample(&mut rng),
            );
            (pose, reported)
        })
        .collect()
}

/// Range–bearing observations of the landmarks within `max_range` of the truth.
fn observe(
    rb: &RangeBearing,
    truth: &Pose2,
    world: &[Vector2<f64>],
    max_range: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Measurement<(), 2>> {
    let (nr, nb) = (
        Normal::new(0.0, rb.sigma_range).unwrap(),
        Normal::new(0.0, rb.sigma_bearing).unwrap(),
    );
    world
        .iter()
        .enumerate()
        .filter_map(|(k, l)| {
            let mut z = rb.observe(&(), truth, l).ok()?;
            if z[0] > max_range {
                return None;
            }
            z[0] += nr.sample(rng);
            z[1] += nb.sample(rng);
            Some(Measurement {
                feature: Some(vslam_map::FeatureId(k as u64)),
                setting: (),
                z,
            })
        })
        .collect()
}

/// What a run found: the scale estimate and its σ at the end, and the RMS position error
/// over the run.
struct Outcome {
    scale: Option<(f64, f64)>,
    rms_position_error: f64,
    landmarks: usize,
}

fn run_scaled(seed: u64) -> Outcome {
    let rb = RangeBearing::new(0.05, 0.01);
    let world = ring2(16, 5.0);
    let start_cov =
        SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::new(0.0, 0.0, 0.0, 0.1f64.powi(2)));
    let mut slam: Slam<ScaledTurnRate, RangeBearing, 4, 2, 2, 2> = Slam::new(
        MODEL,
        rb,
        SlamConfig::default(),
        Vector4::new(0.0, 0.0, 0.0, 1.0),
        start_cov,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
    let mut sq = 0.0;
    let steps = drive(STEPS, seed);
    for (truth, u) in &steps {
        let obs = observe(&rb, truth, &world, MAX_RANGE, &mut rng);
        let r = slam.step(u, 0.1, &obs).unwrap();
        assert!(r.rejected.is_empty(), "{:?}", r.rejected);
        let p = slam.pose();
        assert_eq!(slam.robot_state().fixed_rows::<3>(0), p.to_vector());
        sq += (p.x - truth.x).powi(2) + (p.y - truth.y).powi(2);
    }
    let state = slam.robot_state();
    let cov = slam.robot_covariance();
    assert_eq!(
        slam.pose_covariance(),
        cov.fixed_view::<3, 3>(0, 0).into_owned()
    );
    Outcome {
        scale: Some((state[3], cov[(3, 3)].sqrt())),
        rms_position_error: (sq / steps.len() as f64).sqrt(),
        landmarks: slam.num_landmarks(),
    }
}

fn run_plain(seed: u64) -> Outcome {
    let rb = RangeBearing::new(0.05, 0.01);
    let world = ring2(16, 5.0);
    let motion = Unicycle::new(UnicycleNoise {
        sigma_v: MODEL.sigma_v,
        sigma_omega: MODEL.sigma_omega,
        ..UnicycleNoise::default()
    })
    .unwrap();
    let mut slam = Slam::new(
        motion,
        rb,
        SlamConfig::default(),
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
    let mut sq = 0.0;
    let steps = drive(STEPS, seed);
    for (truth, u) in &steps {
        let obs = observe(&rb, truth, &world, MAX_RANGE, &mut rng);
        slam.step(u, 0.1, &obs).unwrap();
        let p = slam.pose();
        sq += (p.x - truth.x).powi(2) + (p.y - truth.y).powi(2);
    }
    Outcome {
        scale: None,
        rms_position_error: (sq / steps.len() as f64).sqrt(),
        landmarks: slam.num_landmarks(),
    }
}

const STEPS: usize = 600;
const MAX_RANGE: f64 = 4.0;

/// Over 8 seeded runs (600 steps of 0.1 s on a 2 m circle, range–bearing to landmarks
/// within 4 m, the gyro over-reporting by 5 %), s_ω starts at 1 ± 0.1 and ends near
/// 1/1.05: within 3 of the filter's own σ (≈ 0.005) and within 0.01. Measured over 24
/// seeds: at most 1.22 σ and 0.0057 off, so the bounds test the filter's consistency
/// with margin, not luck. The pose is better for it: the mean RMS position error is under
/// half the plain unicycle's on the same data (measured 0.023 m vs 0.082 m; one seed in
/// 24 was worse, so the comparison is over the batch).
#[test]
fn the_turn_rate_scale_is_learned_and_the_pose_is_better_for_it() {
    let want = 1.0 / GYRO_SCALE;
    let (mut scaled_rms, mut plain_rms) = (0.0, 0.0);
    for seed in 0..8 {
        let scaled = run_scaled(seed);
        let plain = run_plain(seed);
        assert_eq!(scaled.landmarks, plain.landmarks, "seed {seed}");
        assert!(
            scaled.landmarks >= 8,
            "seed {seed}: {} landmarks",
            scaled.landmarks
        );
        let (s, sigma) = scaled.scale.unwrap();
        assert!(
            sigma < 0.01,
            "seed {seed}: σ(s_ω) = {sigma}, learned from 0.1"
        );
        assert!(
            (s - want).abs() < 3.0 * sigma && (s - want).abs() < 0.01,
            "seed {seed}: s_ω = {s} ± {sigma}, want {want}"
        );
        scaled_rms += scaled.rms_position_error / 8.0;
        plain_rms += plain.rms_position_error / 8.0;
    }
    assert!(
        scaled_rms < 0.5 * plain_rms,
        "mean RMS position error {scaled_rms:.4} m with s_ω vs {plain_rms:.4} m without"
    );
}

/// The same 4-dim robot state through every part of the pipeline that handles the robot
/// block: observability-constrained Jacobians (the gauge's robot rows beyond the pose),
/// delayed two-view initialization over inverse-depth landmarks from pose clones (the
/// clone is the pose part of the robot block), replayed views, and iterated updates. Noise-free
/// bearings from the true poses: the run must map the ring, keep no clone it does not
/// need, and end near the truth with the scale learned.
#[test]
fn every_stage_handles_a_robot_state_larger_than_the_pose() {
    use vslam_map::{Jacobians, PastPose, UpdateConfig};
    use vslam_sensors::TwoViewInverseDepth;
    let sensor = TwoViewInverseDepth::new(0.002);
    let world = ring2(12, 4.0);
    let mut config = SlamConfig {
        jacobians: Jacobians::ObservabilityConstrained,
        update: UpdateConfig::block(3),
        ..SlamConfig::default()
    };
    config.init.past_pose = PastPose::Cloned { replay_views: 8 };
    config.init.min_parallax_deg = 4.0;
    let start_cov =
        SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::new(0.0, 0.0, 0.0, 0.05f64.powi(2)));
    let mut slam: Slam<ScaledTurnRate, TwoViewInverseDepth, 4, 2, 1, 4> = Slam::new(
        MODEL,
        sensor,
        config,
        Vector4::new(0.0, 0.0, 0.0, 1.0),
        start_cov,
    )
    .unwrap();
    let mut iterations = 0;
    for (truth, u) in drive(STEPS, 0) {
        let obs: Vec<Measurement<(), 1>> = world
            .iter()
            .enumerate()
            .filter_map(|(k, l)| {
                let z = vslam_sensors::BearingOnly::new(0.002)
                    .observe(&(), &truth, l)
                    .ok()?;
                Some(Measurement {
                    feature: Some(vslam_map::FeatureId(k as u64)),
                    setting: (),
                    z,
                })
            })
            .collect();
        let r = slam.step(&u, 0.1, &obs).unwrap();
        assert!(r.rejected.is_empty() && r.update_error.is_none(), "{r:?}");
        iterations += r.iterations;
        // Every clone still in the state is one a buffered view refers to.
        let used: std::collections::BTreeSet<_> =
            slam.buffer().iter().flat_map(|e| e.clones()).collect();
        assert_eq!(slam.ekf().num_clones(), used.len());
    }
    assert_eq!(slam.num_landmarks(), world.len());
    let truth = drive(STEPS, 0).last().unwrap().0;
    let p = slam.pose();
    assert!(
        (p.x - truth.x).hypot(p.y - truth.y) < 0.05,
        "{p:?} vs {truth:?}"
    );
    let s = slam.robot_state()[3];
    assert!((s - 1.0 / GYRO_SCALE).abs() < 0.02, "s_ω = {s}");
    assert!(
        iterations > 0,
        "the iterated update kept no relinearization"
    );
}
