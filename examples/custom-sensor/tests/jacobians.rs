//! The example sensor proves its Jacobians the way any model does: one line per check,
//! against numeric differences, over random poses, landmarks and measurements.

use custom_sensor::sensor;
use nalgebra::Vector3;
use proptest::prelude::*;
use vslam_geometry::{Pose2, strategies};
use vslam_sensors::testing::{check_inverse_model, check_landmark_point, check_observation_model};
use vslam_sensors::{ObservationModel, View};

/// A landmark 0.5–5 m away horizontally from `pose`, 2 m above or below the sensor at most.
fn landmark_near(pose: Pose2, (d, a, z): (f64, f64, f64)) -> Vector3<f64> {
    Vector3::new(pose.x + d * a.cos(), pose.y + d * a.sin(), z)
}

proptest! {
    #[test]
    fn jacobians_match_numeric_differences(
        pose in strategies::pose2(10.0),
        place in (0.5f64..5.0, -3.1f64..3.1, -1.5f64..2.5),
    ) {
        let (s, l) = (sensor(), landmark_near(pose, place));
        prop_assert!(check_observation_model(&s, &(), &pose, &l, 1e-6).unwrap() < 1e-6);
        let views = [View { pose, setting: (), z: s.linearize(&(), &pose, &l).unwrap().z }];
        prop_assert!(check_inverse_model(&s, &views, 1e-6).unwrap() < 1e-6);
        prop_assert!(check_landmark_point(&s, &l, 1e-6).unwrap() < 1e-6);
    }

    /// The inverse model inverts the observation model.
    #[test]
    fn initialization_inverts_the_measurement(
        pose in strategies::pose2(10.0),
        place in (0.5f64..5.0, -3.1f64..3.1, -1.5f64..2.5),
    ) {
        let (s, l) = (sensor(), landmark_near(pose, place));
        let views = [View { pose, setting: (), z: s.linearize(&(), &pose, &l).unwrap().z }];
        let back = vslam_sensors::InverseModel::initialize(&s, &views).unwrap();
        prop_assert!((back.landmark - l).norm() < 1e-9, "{} vs {}", back.landmark, l);
    }
}

#[test]
fn bad_parameters_and_measurements_are_named() {
    let mut s = sensor();
    s.sigma[1] = f64::NAN;
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("sigma.bearing"), "{e}");
    let e = sensor()
        .validate_measurement(&Vector3::new(-1.0, 0.0, 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("range"), "{e}");
    let e = sensor()
        .validate_measurement(&Vector3::new(1.0, 0.0, 1.6))
        .unwrap_err()
        .to_string();
    assert!(e.contains("elevation") && e.contains("1.6"), "{e}");
    let e = sensor()
        .validate_measurement(&Vector3::new(1.0, f64::INFINITY, 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("measurement"), "{e}");
}
