//! The pipeline's prediction for a step (what an active-search front end looks for)
//! against a naive reference: the same step taken without observations, and S = J P Jᵀ + N
//! built over the whole state from the filter's covariance afterwards.

use nalgebra::{DMatrix, Matrix3, Vector2};
use vslam_geometry::Pose2;
use vslam_map::{FeatureId, Measurement, Predictor, Slam, SlamConfig};
use vslam_sensors::{
    Initialization, InverseModel, ObservationLinearization, ObservationModel, RangeBearing,
    SensorError, Unicycle, View,
};

fn mapped_slam() -> (Slam<Unicycle, RangeBearing, 3, 2, 2, 2>, RangeBearing) {
    let sensor = RangeBearing::new(0.05, 0.02);
    let start = Pose2::new(0.2, -0.1, 0.3);
    let mut slam = Slam::new(
        Unicycle::default(),
        sensor,
        SlamConfig::default(),
        start,
        Matrix3::from_diagonal(&nalgebra::Vector3::new(0.01, 0.02, 0.003)),
    )
    .unwrap();
    let world = [
        Vector2::new(3.0, 1.0),
        Vector2::new(2.0, -2.0),
        Vector2::new(-1.0, 2.5),
    ];
    let mut truth = start;
    for k in 0..6 {
        let u = Vector2::new(0.5, 0.2);
        truth = Pose2::new(
            truth.x + 0.05 * truth.theta.cos(),
            truth.y + 0.05 * truth.theta.sin(),
            truth.theta + 0.02,
        );
        let obs: Vec<_> = world
            .iter()
            .enumerate()
            .map(|(i, l)| Measurement {
                feature: Some(FeatureId(i as u64)),
                setting: (),
                z: sensor.observe(&(), &truth, l).unwrap()
                    + Vector2::new(0.01, -0.003) * (k as f64),
            })
            .collect();
        slam.step(&u, if k == 0 { 0.0 } else { 0.1 }, &obs).unwrap();
    }
    assert_eq!(slam.num_landmarks(), 3);
    (slam, sensor)
}

#[test]
fn predictions_equal_the_step_taken_without_observations() {
    let (mut slam, sensor) = mapped_slam();
    let (u, dt) = (Vector2::new(0.7, -0.4), 0.25);
    let predicted = slam.predictor(&u, dt).predict(&()).unwrap();
    assert_eq!(predicted.len(), 3);
    slam.step(&u, dt, &[]).unwrap();
    let pose = slam.pose();
    let p = slam.ekf().covariance().to_mat();
    let p = p.as_ref();
    let n = slam.ekf().dim();
    let p = DMatrix::from_fn(n, n, |i, j| p[(i, j)]);
    for (k, pred) in predicted.iter().enumerate() {
        assert_eq!(pred.feature, Some(FeatureId(k as u64)));
        let range = slam.ekf().block_range(pred.landmark).unwrap();
        let l = Vector2::from_column_slice(slam.ekf().block_mean(pred.landmark).unwrap());
        let lin = sensor.linearize(&(), &pose, &l).unwrap();
        let mut j = DMatrix::zeros(2, n);
        j.view_mut((0, 0), (2, 3)).copy_from(&lin.d_robot);
        j.view_mut((0, range.start), (2, 2))
            .copy_from(&lin.d_landmark);
        let s = &j * &p * j.transpose()
            + DMatrix::from_column_slice(2, 2, sensor.noise_for(&lin.z).as_slice());
        assert!((pred.z - lin.z).norm() <= 1e-12 * lin.z.norm(), "{k}: z");
        let err = (DMatrix::from_column_slice(2, 2, pred.s.as_slice()) - &s).norm();
        assert!(
            err <= 1e-12 * s.norm(),
            "{k}: S off by {err:e} of {:e}",
            s.norm()
        );
    }
}

#[test]
fn a_bad_control_is_an_error_from_predict_and_changes_nothing() {
    let (slam, _) = mapped_slam();
    let before = (slam.robot_state(), slam.steps());
    let err = slam
        .predictor(&Vector2::new(f64::NAN, 0.0), 0.1)
        .predict(&())
        .unwrap_err();
    // The cause is in the error's chain (each cause printed once, as the CLI prints it).
    let chain: Vec<String> =
        std::iter::successors(Some(&err as &dyn std::error::Error), |e| e.source())
            .map(|e| e.to_string())
            .collect();
    assert!(chain.join(": ").contains("control"), "{chain:?}");
    assert!(
        slam.predictor(&Vector2::zeros(), -1.0)
            .predict(&())
            .is_err()
    );
    assert_eq!((slam.robot_state(), slam.steps()), before);
}

/// Range–bearing, except that once `unpredictable` is set a landmark beyond x = 2.5 m has
/// no point to predict (as an inverse-depth landmark whose inverse depth an update has
/// pushed through zero).
struct SometimesUnpredictable {
    inner: RangeBearing,
    unpredictable: std::cell::Cell<bool>,
}

impl ObservationModel<2, 2> for SometimesUnpredictable {
    type Setting = ();

    fn linearize(
        &self,
        setting: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<ObservationLinearization<2, 2>, SensorError> {
        if self.unpredictable.get() && landmark.x > 2.5 {
            return Err(SensorError::BehindFirstView {
                inverse_depth: -0.01,
            });
        }
        self.inner.linearize(setting, robot, landmark)
    }

    fn observe(
        &self,
        setting: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<Vector2<f64>, SensorError> {
        self.inner.observe(setting, robot, landmark)
    }

    fn noise(&self) -> nalgebra::Matrix2<f64> {
        self.inner.noise()
    }
}

impl InverseModel<2, 2> for SometimesUnpredictable {
    const MIN_VIEWS: usize = 1;

    fn parallax(&self, views: &[View<(), 2>]) -> Option<f64> {
        self.inner.parallax(views)
    }

    fn initialize(&self, views: &[View<(), 2>]) -> Result<Initialization<2, 2>, SensorError> {
        self.inner.initialize(views)
    }
}

/// A landmark the model cannot predict from here (its parametrization has no point) is
/// left out of the prediction, as one behind the camera is; the run goes on.
#[test]
fn a_landmark_without_a_point_is_left_out_of_the_prediction() {
    let sensor = SometimesUnpredictable {
        inner: RangeBearing::new(0.05, 0.02),
        unpredictable: std::cell::Cell::new(false),
    };
    let mut slam = Slam::new(
        Unicycle::default(),
        sensor,
        SlamConfig::default(),
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let world = [Vector2::new(3.0, 1.0), Vector2::new(2.0, -2.0)];
    let obs: Vec<_> = world
        .iter()
        .enumerate()
        .map(|(i, l)| Measurement {
            feature: Some(FeatureId(i as u64)),
            setting: (),
            z: slam
                .sensor()
                .inner
                .observe(&(), &Pose2::identity(), l)
                .unwrap(),
        })
        .collect();
    slam.step(&Vector2::zeros(), 0.0, &obs).unwrap();
    assert_eq!(slam.num_landmarks(), 2);
    slam.sensor().unpredictable.set(true);
    let predicted = slam.predictor(&Vector2::zeros(), 0.1).predict(&()).unwrap();
    assert_eq!(predicted.len(), 1);
    assert_eq!(predicted[0].feature, Some(FeatureId(1)));
}
