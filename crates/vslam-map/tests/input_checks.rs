//! The pipeline's own input checks, proven with models that check nothing themselves: a
//! sensor with unusable parameters is refused when the pipeline is built, a bad `dt` or
//! control is refused before anything changes, and an inverse model that returns the wrong
//! number of Jacobians is refused instead of indexed.

mod common;

use common::*;
use nalgebra::{Matrix3, SMatrix, SVector, Vector1, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::Pose2;
use vslam_map::{MapError, Slam, SlamConfig};
use vslam_sensors::{
    BearingOnly, Initialization, InverseModel, MotionLinearization, MotionModel,
    ObservationLinearization, ObservationModel, PlanarFov, RangeBearing, SensorError, Unicycle,
    UnicycleNoise, View,
};

/// A motion model that checks nothing (pose += (v·dt, 0, ω·dt) in the robot frame's
/// heading direction), so only the pipeline's own checks stand between it and the state.
struct Unchecked;

impl MotionModel<3, 2> for Unchecked {
    fn propagate(
        &self,
        state: &SVector<f64, 3>,
        u: &SVector<f64, 2>,
        dt: f64,
    ) -> Result<SVector<f64, 3>, SensorError> {
        let (s, c) = state[2].sin_cos();
        Ok(Vector3::new(
            state[0] + u[0] * c * dt,
            state[1] + u[0] * s * dt,
            state[2] + u[1] * dt,
        ))
    }

    fn linearize(
        &self,
        state: &SVector<f64, 3>,
        u: &SVector<f64, 2>,
        dt: f64,
    ) -> Result<MotionLinearization<3, 2>, SensorError> {
        Ok(MotionLinearization {
            state: self.propagate(state, u, dt)?,
            d_state: Matrix3::identity(),
            d_control: SMatrix::<f64, 3, 2>::zeros(),
        })
    }

    fn control_noise(&self, _: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
        SMatrix::<f64, 2, 2>::identity() * 1e-4
    }
}

fn refusal_of<O: InverseModel<Z, 2>, const Z: usize>(sensor: O) -> Option<&'static str> {
    match Slam::new(
        Unicycle::default(),
        sensor,
        SlamConfig::default(),
        Pose2::identity(),
        Matrix3::zeros(),
    ) {
        Err(MapError::Sensor(SensorError::InvalidParameter { name, .. })) => Some(name),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => None,
    }
}

#[test]
fn a_sensor_with_unusable_parameters_is_refused_when_the_pipeline_is_built() {
    assert_eq!(refusal_of(BearingOnly::new(0.01)), None);
    assert_eq!(refusal_of(BearingOnly::new(0.0)), Some("sigma_bearing"));
    assert_eq!(
        refusal_of(BearingOnly::new(f64::NAN)),
        Some("sigma_bearing")
    );
    let bo = BearingOnly {
        min_parallax_rad: -1.0,
        ..BearingOnly::new(0.01)
    };
    assert_eq!(refusal_of(bo), Some("min_parallax_rad"));
    assert_eq!(refusal_of(RangeBearing::new(0.1, 0.01)), None);
    assert_eq!(
        refusal_of(RangeBearing::new(0.0, 0.01)),
        Some("sigma_range")
    );
    let narrow = RangeBearing {
        fov: PlanarFov {
            max_bearing: 0.0,
            ..PlanarFov::default()
        },
        ..RangeBearing::new(0.1, 0.01)
    };
    assert_eq!(refusal_of(narrow), Some("fov.max_bearing"));
    let empty = RangeBearing {
        fov: PlanarFov {
            min_range: 2.0,
            max_range: 1.0,
            ..PlanarFov::default()
        },
        ..RangeBearing::new(0.1, 0.01)
    };
    assert_eq!(refusal_of(empty), Some("fov.max_range"));
}

#[test]
fn a_bad_dt_or_control_is_refused_and_changes_nothing() {
    let mut slam = Slam::new(
        Unchecked,
        RangeBearing::new(0.1, 0.01),
        SlamConfig::default(),
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let u = Vector2::new(0.5, 0.1);
    slam.step(&u, 0.1, &[]).unwrap();
    let (pose, time, steps) = (slam.pose(), slam.time(), slam.steps());
    let mean = slam.ekf().mean().to_vec();
    for (control, dt, what) in [
        (u, f64::NAN, "dt"),
        (u, f64::INFINITY, "dt"),
        (u, -0.1, "dt"),
        (Vector2::new(f64::NAN, 0.0), 0.1, "control"),
        (Vector2::new(0.0, f64::INFINITY), 0.1, "control"),
    ] {
        let err = slam.step(&control, dt, &[]).unwrap_err();
        let named = match &err {
            MapError::Sensor(SensorError::NonFinite { what, .. }) => *what,
            MapError::Sensor(SensorError::InvalidParameter { name, .. }) => *name,
            e => panic!("unexpected error {e}"),
        };
        assert_eq!(named, what, "{err}");
        assert_eq!(slam.pose(), pose);
        assert_eq!((slam.time(), slam.steps()), (time, steps));
        assert_eq!(slam.ekf().mean(), mean.as_slice());
    }
    // A zero-length step is allowed.
    slam.step(&u, 0.0, &[]).unwrap();
}

/// Bearing-only, except that its two-view initialization drops the second pose Jacobian.
struct ShortJacobians(BearingOnly);

impl ObservationModel<1, 2> for ShortJacobians {
    type Setting = ();

    fn linearize(
        &self,
        s: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<ObservationLinearization<1, 2>, SensorError> {
        self.0.linearize(s, robot, landmark)
    }

    fn observe(
        &self,
        s: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<Vector1<f64>, SensorError> {
        self.0.observe(s, robot, landmark)
    }

    fn noise(&self) -> SMatrix<f64, 1, 1> {
        self.0.noise()
    }

    fn residual(&self, a: &Vector1<f64>, b: &Vector1<f64>) -> Vector1<f64> {
        self.0.residual(a, b)
    }
}

impl InverseModel<1, 2> for ShortJacobians {
    const MIN_VIEWS: usize = 2;

    fn parallax(&self, views: &[View<(), 1>]) -> Option<f64> {
        self.0.parallax(views)
    }

    fn initialize(&self, views: &[View<(), 1>]) -> Result<Initialization<1, 2>, SensorError> {
        let mut init = self.0.initialize(views)?;
        init.d_poses.pop();
        Ok(init)
    }
}

#[test]
fn an_inverse_model_with_too_few_jacobians_is_refused_not_indexed() {
    let noise = UnicycleNoise {
        sigma_v: 0.01,
        sigma_omega: 0.01,
        k_v: 0.0,
        k_omega: 0.0,
        reference_dt: None,
    };
    let bo = BearingOnly::new(0.01);
    let mut slam = slam_at_origin(noise, ShortJacobians(bo), SlamConfig::default());
    let world = ring2(12, 5.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut refused = 0;
    for s in &circle(300, 0.1, 0.5, 2.0, noise, 3) {
        let obs = observe(&bo, (), &s.truth, &world, &[0.0], &mut rng);
        let r = slam.step(&s.control, s.dt, &obs).unwrap();
        for rej in &r.rejected {
            assert_eq!(
                rej.error,
                MapError::ModelOutput {
                    what: "d_poses",
                    expected: 2,
                    got: 1
                }
            );
            refused += 1;
        }
        assert!(r.initialized.is_empty());
    }
    assert!(refused > 0, "no initialization was attempted");
    assert_eq!(slam.num_landmarks(), 0);
}
