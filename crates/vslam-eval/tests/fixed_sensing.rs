//! A sensor fixed to the robot in the simulation ([`FixedSensing`]): its measurements have
//! the model's own noise (sample mean and covariance over many draws against R, with
//! tolerances from the sample size), it sees what its range and field of view allow, and
//! through a [`SimSource`] it drives a range–bearing pipeline in the runner.

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_eval::RunOptions;
use vslam_geometry::Pose2;
use vslam_map::{Slam, SlamConfig, StepSource, World};
use vslam_sensors::{
    ObservationLinearization, ObservationModel, PlanarFov, RangeBearing, SensorError,
};
use vslam_sim::{FixedSensing, Scenario, Sensing, SimSource, Simulator};

/// A sensor measuring a landmark's position in the robot frame, with a correlated noise
/// covariance (so that a noise drawn through Lᵀ instead of L, or with R's diagonal only,
/// shows).
#[derive(Debug, Clone, Copy)]
struct RelativePosition {
    r: Matrix2<f64>,
}

impl ObservationModel<2, 2> for RelativePosition {
    type Setting = ();

    fn linearize(
        &self,
        _: &(),
        robot: &Pose2,
        l: &Vector2<f64>,
    ) -> Result<ObservationLinearization<2, 2>, SensorError> {
        let (s, c) = robot.theta.sin_cos();
        let (dx, dy) = (l.x - robot.x, l.y - robot.y);
        Ok(ObservationLinearization {
            z: Vector2::new(c * dx + s * dy, -s * dx + c * dy),
            d_robot: SMatrix::<f64, 2, 3>::new(-c, -s, -s * dx + c * dy, s, -c, -c * dx - s * dy),
            d_landmark: Matrix2::new(c, s, -s, c),
        })
    }

    fn observe(
        &self,
        setting: &(),
        robot: &Pose2,
        l: &Vector2<f64>,
    ) -> Result<Vector2<f64>, SensorError> {
        Ok(self.linearize(setting, robot, l)?.z)
    }

    fn noise(&self) -> Matrix2<f64> {
        self.r
    }
}

/// Sample mean and covariance (divided by n − 1) of `n` draws of the one landmark of
/// `world` seen from `pose`, as residuals from the noise-free measurement `z`.
fn moments<O: ObservationModel<2, 2, Setting = ()>>(
    sensing: &FixedSensing<O, 2>,
    pose: &Pose2,
    world: &World,
    z: &Vector2<f64>,
    n: usize,
) -> (Vector2<f64>, Matrix2<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(20_240_601);
    let residuals: Vec<Vector2<f64>> = (0..n)
        .map(|_| {
            let seen = sensing.observe(&(), pose, world, &mut rng);
            assert_eq!(seen.len(), 1);
            assert_eq!(seen[0].feature_id, 0);
            sensing.model.residual(&seen[0].z, z)
        })
        .collect();
    let mean = residuals.iter().sum::<Vector2<f64>>() / n as f64;
    let cov = residuals
        .iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix2<f64>>()
        / (n - 1) as f64;
    (mean, cov)
}

/// Checks sample moments of `n` draws against N(0, R) at 5 standard errors each (a fixed
/// seed, so the test is deterministic; a correct sampler would fail one of the five checks
/// for fewer than 1 seed in 10⁵):
/// - the mean of component i has standard error √(Rᵢᵢ / n);
/// - the sample variance of component i has standard error Rᵢᵢ √(2 / (n − 1));
/// - the sample covariance has standard error √((R₀₀ R₁₁ + R₀₁²) / n) (the variance of a
///   product of two jointly normal variables).
fn assert_matches(mean: &Vector2<f64>, cov: &Matrix2<f64>, r: &Matrix2<f64>, n: usize) {
    let n = n as f64;
    for i in 0..2 {
        let se = (r[(i, i)] / n).sqrt();
        assert!(
            mean[i].abs() <= 5.0 * se,
            "mean[{i}] = {}, se {se}",
            mean[i]
        );
        let se = r[(i, i)] * (2.0 / (n - 1.0)).sqrt();
        assert!(
            (cov[(i, i)] - r[(i, i)]).abs() <= 5.0 * se,
            "var[{i}] = {} vs {}, se {se}",
            cov[(i, i)],
            r[(i, i)]
        );
    }
    let se = ((r[(0, 0)] * r[(1, 1)] + r[(0, 1)].powi(2)) / n).sqrt();
    assert!(
        (cov[(0, 1)] - r[(0, 1)]).abs() <= 5.0 * se,
        "cov = {} vs {}, se {se}",
        cov[(0, 1)],
        r[(0, 1)]
    );
    assert_eq!(cov[(0, 1)], cov[(1, 0)]);
}

const DRAWS: usize = 40_000;

#[test]
fn range_bearing_noise_has_the_models_covariance_for_the_measurement() {
    // σ_r grows with range: R depends on the measurement (`noise_for`), not `noise()`.
    let model = RangeBearing {
        range_fraction: 0.02,
        ..RangeBearing::new(0.05, 0.01)
    };
    let sensing = FixedSensing::<_, 2>::new(model, 20.0);
    let pose = Pose2::new(1.0, -0.5, 0.3);
    let world = World::from_positions([Vector3::new(5.0, 2.0, 1.5)]);
    let z = model.observe(&(), &pose, &Vector2::new(5.0, 2.0)).unwrap();
    let r = model.noise_for(&z);
    assert!(r[(0, 0)] > 4.0 * model.noise()[(0, 0)], "{r}");
    let (mean, cov) = moments(&sensing, &pose, &world, &z, DRAWS);
    assert_matches(&mean, &cov, &r, DRAWS);
}

#[test]
fn correlated_noise_has_the_models_covariance() {
    // ρ = 0.9: drawing through Lᵀ (or using only R's diagonal) gives another covariance.
    let r = Matrix2::new(0.04, 0.018, 0.018, 0.01);
    let model = RelativePosition { r };
    let sensing = FixedSensing::<_, 2>::new(model, 10.0);
    let pose = Pose2::new(0.0, 0.0, -0.4);
    let world = World::from_positions([Vector3::new(2.0, 1.0, 0.0)]);
    let z = model.observe(&(), &pose, &Vector2::new(2.0, 1.0)).unwrap();
    let (mean, cov) = moments(&sensing, &pose, &world, &z, DRAWS);
    assert_matches(&mean, &cov, &r, DRAWS);
    let l = r.cholesky().unwrap().l();
    assert!(
        (l.transpose() * l - r).abs().max() > 0.005,
        "Lᵀ L differs from R here"
    );
}

#[test]
fn fixed_sensing_sees_within_its_range_and_field_of_view_in_world_order() {
    let model = RangeBearing {
        fov: PlanarFov {
            max_bearing: 1.0,
            ..PlanarFov::default()
        },
        ..RangeBearing::new(0.05, 0.01)
    };
    let sensing = FixedSensing::<_, 2>::new(model, 5.0);
    let world = World::from_positions([
        Vector3::new(3.0, 1.0, 0.0),  // seen
        Vector3::new(-3.0, 0.0, 0.0), // behind: outside the field of view
        Vector3::new(4.5, 0.0, 3.0),  // 5.4 m away in 3-D: beyond the range
        Vector3::new(4.0, -1.0, 2.0), // 4.6 m away: seen
        Vector3::new(6.0, 0.0, 0.0),  // beyond the range
    ]);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let seen = sensing.observe(&(), &Pose2::identity(), &world, &mut rng);
    let ids: Vec<u64> = seen.iter().map(|o| o.feature_id).collect();
    assert_eq!(ids, [0, 3]);
    for o in &seen {
        let p = world.get(o.feature_id).unwrap().position;
        let exact = model
            .observe(&(), &Pose2::identity(), &Vector2::new(p.x, p.y))
            .unwrap();
        assert!((o.z - exact).norm() < 0.5, "{o:?} vs {exact}");
    }
    assert!(!sensing.is_active());
}

/// The default room (landmarks at z = 0) through a range–bearing sensor fixed to the
/// robot, as a source for the runner: every step recorded, every observation counted, no wrong match under known
/// association, and the estimate far better than dead reckoning.
#[test]
fn a_simulated_range_bearing_run_through_the_runner() {
    // The default room with its landmarks at z = 0, where a planar sensor's map lives.
    let mut s = Scenario::default_scenario().cut_to(40.0);
    s.faults.clear();
    let vslam_sim::scenario::WorldConfig::Room(room) = &mut s.world else {
        panic!("the default world is a room")
    };
    (room.min_height, room.max_height) = (0.0, 0.0);
    let model = RangeBearing::new(0.05, 0.01);
    let sensing = FixedSensing::<_, 2>::new(model, 4.0);
    let observations: usize = Simulator::<_, 2>::new(&s, sensing)
        .unwrap()
        .map(|step| step.observations.len())
        .sum();
    let mut source = SimSource::new(Simulator::<_, 2>::new(&s, sensing).unwrap());
    assert_eq!(source.steps_hint(), Some(401));
    assert!(!source.wants_feedback());
    let mut slam = Slam::new(
        *source.simulator().motion_model(),
        model,
        SlamConfig::default(),
        source.start(),
        Matrix3::zeros(),
    )
    .unwrap();
    let r = vslam_eval::run(&mut slam, &mut source, &RunOptions::default(), |_| {}).unwrap();
    assert_eq!(r.records.len(), 401);
    assert_eq!(r.world.len(), 72);
    let o = r.summary.observations;
    assert_eq!(o.total, observations);
    assert!(o.matched > observations / 2, "{o:?}");
    assert_eq!(o.wrong_matches, 0);
    assert!(
        r.landmarks
            .iter()
            .all(|l| r.world.get(l.feature_id).is_some())
    );
    let rmse = r.summary.landmark_rmse_m.unwrap();
    assert!(rmse < 0.2, "landmark RMSE {rmse}");
    assert!(
        r.summary.ate_estimate_m < 0.5 * r.summary.ate_odometry_m,
        "{} vs {}",
        r.summary.ate_estimate_m,
        r.summary.ate_odometry_m
    );
}
