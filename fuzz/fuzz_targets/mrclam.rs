//! Fuzzes the MRCLAM reader: the five parsers (`parse_odometry`, `parse_measurements`,
//! `parse_barcodes`, `parse_groundtruth`, `parse_landmarks`) on arbitrary bytes, then the
//! assembly of a robot (`MrclamRobot::from_parts`), its step timeline and its
//! `MrclamSource` when every file parsed.
//!
//! Input: the five files' contents in that order, separated by NUL bytes (a file that is
//! absent from the input is empty). Every parser gets its part; a parser may refuse it
//! with an error, never panic. On success it asserts what the readers document: every
//! value finite, time stamps non-decreasing, ranges and standard deviations non-negative,
//! no measurement kept before the first odometry row, every dropped row counted, the
//! steps in strictly increasing time with non-negative intervals that add up to the
//! span of the run.

#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use vslam_datasets::{
    MrclamRobot, MrclamSource, OdometryCorrection, ROBOT_SUBJECTS, parse_barcodes,
    parse_groundtruth, parse_landmarks, parse_measurements, parse_odometry,
};
use vslam_map::StepSource;

fuzz_target!(|data: &[u8]| {
    let mut parts = data.splitn(5, |&b| b == 0);
    let mut next = || parts.next().unwrap_or(&[]);
    let (odo, meas, bar, truth, marks) = (next(), next(), next(), next(), next());
    let file = Path::new("fuzz.dat");

    let odometry = parse_odometry(odo, file);
    if let Ok(rows) = &odometry {
        assert!(rows.windows(2).all(|w| w[0].t <= w[1].t), "odometry times");
        assert!(
            rows.iter()
                .all(|r| [r.t, r.v, r.omega].iter().all(|v| v.is_finite()))
        );
    }
    let measurements = parse_measurements(meas, file);
    if let Ok(rows) = &measurements {
        assert!(
            rows.windows(2).all(|w| w[0].t <= w[1].t),
            "measurement times"
        );
        for r in rows {
            assert!(r.t.is_finite() && r.bearing.is_finite());
            assert!(r.range.is_finite() && r.range >= 0.0, "range {}", r.range);
        }
    }
    let barcodes = parse_barcodes(bar, file);
    if let Ok(map) = &barcodes {
        assert_eq!(map.iter().count(), map.len());
        for (barcode, subject) in map.iter() {
            assert_eq!(map.subject(barcode), Some(subject));
        }
    }
    let groundtruth = parse_groundtruth(truth, file);
    if let Ok(rows) = &groundtruth {
        assert!(rows.windows(2).all(|w| w[0].t <= w[1].t), "truth times");
        for r in rows {
            let p = r.pose;
            assert!([r.t, p.x, p.y, p.theta].iter().all(|v| v.is_finite()));
        }
    }
    let landmarks = parse_landmarks(marks, file);
    if let Ok(rows) = &landmarks {
        for l in rows {
            assert!(l.x.is_finite() && l.y.is_finite());
            assert!(l.sigma_x >= 0.0 && l.sigma_y >= 0.0);
        }
    }

    let (Ok(odometry), Ok(measurements), Ok(barcodes), Ok(groundtruth), Ok(landmarks)) =
        (odometry, measurements, barcodes, groundtruth, landmarks)
    else {
        return;
    };
    let raw = measurements.len();
    let robot =
        MrclamRobot::from_parts(1, odometry, measurements, &barcodes, groundtruth, landmarks);
    check_robot(&robot, raw);

    if robot.odometry.is_empty() {
        return;
    }
    for correction in [
        OdometryCorrection::NONE,
        OdometryCorrection::MRCLAM_DATASET6,
    ] {
        let Ok(mut source) = MrclamSource::<2>::new(&robot, &correction, None, |m| {
            nalgebra::Vector2::new(m.range, m.bearing)
        }) else {
            continue;
        };
        let expected = source.steps().len();
        let mut given = 0;
        while let Ok(Some(step)) = source.next_step(None) {
            assert_eq!(step.measurements.len(), step.measurement_truth.len());
            given += 1;
            assert!(given <= expected, "more steps than the source's own list");
        }
        assert_eq!(given, expected);
    }
});

/// The documented invariants of an assembled robot and its step timeline.
fn check_robot(robot: &MrclamRobot, raw_measurements: usize) {
    assert_eq!(
        robot.measurements.len() + robot.dropped.measurements_dropped(),
        raw_measurements,
        "every measurement row is kept or counted"
    );
    assert!(robot.odometry.windows(2).all(|w| w[0].t <= w[1].t));
    assert!(robot.measurements.windows(2).all(|w| w[0].t <= w[1].t));
    let t0 = robot.first_odometry_time();
    for m in &robot.measurements {
        assert!(
            !ROBOT_SUBJECTS.contains(&m.subject),
            "a robot sighting was kept"
        );
        assert!(
            t0.is_some_and(|t0| m.t >= t0),
            "a sighting before the odometry"
        );
    }
    let superseded = robot
        .odometry
        .windows(2)
        .filter(|w| w[0].t == w[1].t)
        .count();
    assert_eq!(robot.dropped.superseded_odometry, superseded);

    let steps = robot.steps();
    assert_eq!(steps, robot.iter_steps().collect::<Vec<_>>());
    let kept: usize = steps.iter().map(|s| s.measurements.len()).sum();
    assert_eq!(
        kept,
        robot.measurements.len(),
        "every kept sighting is in a step"
    );
    if let (Some(first), Some(last)) = (steps.first(), steps.last()) {
        assert_eq!(Some(first.t), t0);
        assert_eq!(first.dt, 0.0);
        for w in steps.windows(2) {
            assert!(w[1].t > w[0].t, "step times increase strictly");
            assert!(w[1].dt >= 0.0);
        }
        // Σ dt = last − first up to rounding (each dt is a difference of the times).
        let sum: f64 = steps.iter().map(|s| s.dt).sum();
        let span = last.t - first.t;
        if span.is_finite() {
            let scale = first.t.abs().max(last.t.abs()).max(1.0);
            let tol = 4.0 * f64::EPSILON * scale * steps.len() as f64;
            assert!((sum - span).abs() <= tol, "Σ dt {sum} vs span {span}");
        }
    } else {
        assert!(robot.odometry.is_empty());
    }
    if let Some(t0) = t0 {
        let start = robot.start_pose();
        assert_eq!(start, robot.groundtruth.interpolate(t0));
    }
}
