//! [`MrclamSource`] on the committed slice of MRCLAM Dataset 6 (robot 1, 125 s; it always
//! runs): its steps are the corrected robot's, the corrections delay and scale the
//! odometry as named, it starts at the truth of the corrected first stamp, every step
//! carries the interpolated truth (none where there is none), the dead reckoning of the raw
//! rows as its baseline and each sighting's subject as its truth, and bad options are
//! refused naming the field.

use std::path::PathBuf;

use nalgebra::{SVector, Vector1, Vector2, Vector3};
use vslam_datasets::*;
use vslam_geometry::{Pose2, wrap_angle};
use vslam_map::{FeatureId, SourceStep, StepSource};

fn slice_dir() -> PathBuf {
    vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s")
}

fn robot1() -> MrclamRobot {
    Mrclam::load(&slice_dir(), 1).unwrap_or_else(|e| panic!("robot 1 (slice): {e}"))
}

/// Robot 1's first odometry stamp.
const R1_FIRST_ODOMETRY: f64 = 1248444187.156;

fn range_bearing(m: &MeasurementRow) -> SVector<f64, 2> {
    Vector2::new(m.range, m.bearing)
}

fn bearing(m: &MeasurementRow) -> SVector<f64, 1> {
    Vector1::new(m.bearing)
}

/// The robot with its odometry corrected, written out here: each row's stamp delayed,
/// its v and ω scaled.
fn corrected(robot: &MrclamRobot, c: &OdometryCorrection) -> MrclamRobot {
    let mut r = robot.clone();
    for o in &mut r.odometry {
        o.t += c.delay_s;
        o.v *= c.scale_v;
        o.omega *= c.scale_omega;
    }
    r
}

/// Every step the source gives.
fn drain<const Z: usize>(source: &mut MrclamSource<Z>) -> Vec<SourceStep<(), 2, Z>> {
    let mut out = Vec::new();
    while let Some(step) = source.next_step(None).unwrap() {
        out.push(step);
    }
    assert_eq!(source.next_step(None).unwrap(), None, "and then none");
    out
}

/// The last of the time-sorted `rows` at or before `t` (by `time`), if any.
fn last_at<T>(rows: &[T], t: f64, time: impl Fn(&T) -> f64) -> Option<&T> {
    rows.iter().take_while(|r| time(r) <= t).last()
}

#[test]
fn steps_are_the_corrected_robots_steps() {
    let robot = robot1();
    for (c, duration) in [
        (OdometryCorrection::MRCLAM_DATASET6, Some(120.0)),
        (OdometryCorrection::MRCLAM_DATASET6, None),
        (OdometryCorrection::NONE, Some(60.0)),
    ] {
        let mut source = MrclamSource::new(&robot, &c, duration, range_bearing).unwrap();
        let fixed = corrected(&robot, &c);
        let t0 = fixed.first_odometry_time().unwrap();
        let want = match duration {
            Some(d) => fixed.steps_until(t0 + d),
            None => fixed.steps(),
        };
        assert!(want.len() > 1_000, "{c:?} {duration:?}");
        assert_eq!(source.steps(), want.as_slice(), "{c:?} {duration:?}");
        assert_eq!(source.robot(), &fixed);
        assert_eq!(source.steps_hint(), Some(want.len() as u64));
        let given = drain(&mut source);
        assert_eq!(given.len(), want.len());
        for (g, w) in given.iter().zip(&want) {
            assert_eq!((g.t, g.dt), (w.t, w.dt));
            assert_eq!(g.control, Vector2::new(w.control.v, w.control.omega));
            assert_eq!(g.measurements.len(), w.measurements.len());
            for (m, row) in g.measurements.iter().zip(&w.measurements) {
                assert_eq!(m.feature, Some(FeatureId(u64::from(row.subject))));
                assert_eq!(m.z, Vector2::new(row.range, row.bearing));
            }
        }
    }
}

#[test]
fn without_correction_the_controls_are_the_raw_rows() {
    let robot = robot1();
    let mut source = MrclamSource::new(
        &robot,
        &OdometryCorrection::NONE,
        Some(120.0),
        range_bearing,
    )
    .unwrap();
    assert_eq!(source.robot(), &robot);
    assert_eq!(
        source.steps(),
        robot.steps_until(R1_FIRST_ODOMETRY + 120.0).as_slice()
    );
    let steps = drain(&mut source);
    assert_eq!((steps[0].t, steps[0].dt), (R1_FIRST_ODOMETRY, 0.0));
    let first = robot.odometry[0];
    assert_eq!(steps[0].control, Vector2::new(first.v, first.omega));
    // Over each step's interval, the last raw row stamped at or before its start.
    for w in steps.windows(2) {
        let row = last_at(&robot.odometry, w[0].t, |o| o.t).unwrap();
        assert_eq!(
            w[1].control,
            Vector2::new(row.v, row.omega),
            "t = {}",
            w[1].t
        );
    }
}

#[test]
fn the_dataset6_correction_delays_the_odometry_and_scales_it() {
    let robot = robot1();
    let c = OdometryCorrection::MRCLAM_DATASET6;
    assert_eq!((c.delay_s, c.scale_v, c.scale_omega), (0.2, 0.93, 0.94));
    let mut source = MrclamSource::new(&robot, &c, Some(120.0), range_bearing).unwrap();
    let steps = drain(&mut source);
    let t0 = R1_FIRST_ODOMETRY + 0.2;
    assert_eq!((steps[0].t, steps[0].dt), (t0, 0.0));
    assert!(steps.last().unwrap().t <= t0 + 120.0);
    // Over each step's interval, the last row whose delayed stamp is at or before its
    // start, scaled.
    for w in steps.windows(2) {
        let row = last_at(&robot.odometry, w[0].t, |o| o.t + 0.2).unwrap();
        assert_eq!(
            w[1].control,
            Vector2::new(row.v * 0.93, row.omega * 0.94),
            "t = {}",
            w[1].t
        );
    }
    // The sightings keep their stamps: those from the delayed start to the end.
    let end = steps.last().unwrap().t;
    let rows: Vec<(f64, u32)> = robot
        .measurements
        .iter()
        .filter(|m| m.t >= t0 && m.t <= end)
        .map(|m| (m.t, m.subject))
        .collect();
    let given: Vec<(f64, u32)> = source
        .steps()
        .iter()
        .flat_map(|s| s.measurements.iter().map(move |m| (s.t, m.subject)))
        .collect();
    assert_eq!(given, rows);
    // And every step is at a delayed odometry stamp or a sighting's.
    for s in &steps {
        assert!(
            robot.odometry.iter().any(|o| o.t + 0.2 == s.t)
                || robot.measurements.iter().any(|m| m.t == s.t),
            "t = {}",
            s.t
        );
    }
}

#[test]
fn the_start_is_the_truth_at_the_corrected_first_stamp() {
    let robot = robot1();
    let source = MrclamSource::new(
        &robot,
        &OdometryCorrection::MRCLAM_DATASET6,
        Some(120.0),
        range_bearing,
    )
    .unwrap();
    let at_delayed = robot
        .groundtruth
        .interpolate(R1_FIRST_ODOMETRY + 0.2)
        .unwrap();
    assert_eq!(source.start(), at_delayed);
    // Not the truth at the raw stamp (the robot starts to move at about t₀ + 0.17 s, the
    // odometry's lead that the delay corrects).
    let at_raw = robot.start_pose().unwrap();
    assert_ne!(at_raw, at_delayed);
    let source = MrclamSource::new(&robot, &OdometryCorrection::NONE, None, range_bearing).unwrap();
    assert_eq!(source.start(), at_raw);
}

#[test]
fn the_truth_is_interpolated_where_it_exists_and_none_elsewhere() {
    let c = OdometryCorrection::MRCLAM_DATASET6;
    // On the slice the truth covers the whole run.
    let robot = robot1();
    let mut source = MrclamSource::new(&robot, &c, Some(120.0), range_bearing).unwrap();
    for s in drain(&mut source) {
        assert_eq!(s.truth, robot.groundtruth.interpolate(s.t));
        assert!(s.truth.is_some(), "t = {}", s.t);
    }
    // Without samples from 30 s to 32 s and after 100 s: no truth there.
    let mut robot = robot1();
    let t0 = R1_FIRST_ODOMETRY;
    let rows: Vec<GroundTruthRow> = robot
        .groundtruth
        .rows()
        .iter()
        .filter(|r| !(r.t > t0 + 30.0 && r.t < t0 + 32.0) && r.t <= t0 + 100.0)
        .copied()
        .collect();
    // The samples around the hole, and the last one.
    let before = last_at(&rows, t0 + 30.0, |r| r.t).unwrap().t;
    let after = rows.iter().find(|r| r.t >= t0 + 32.0).unwrap().t;
    let end = rows.last().unwrap().t;
    robot.groundtruth = GroundTruth::new(rows);
    let mut source = MrclamSource::new(&robot, &c, Some(120.0), range_bearing).unwrap();
    let (mut with, mut without) = (0, 0);
    for s in drain(&mut source) {
        assert_eq!(s.truth, robot.groundtruth.interpolate(s.t), "t = {}", s.t);
        let gap = (s.t > before && s.t < after) || s.t > end;
        if gap {
            without += 1;
        } else {
            with += 1;
        }
        assert_eq!(s.truth.is_none(), gap, "t = t₀ + {}", s.t - t0);
    }
    assert!(with > 5_000 && without > 1_000, "{with} {without}");
}

/// Dead reckoning as `vslam_sim::DeadReckoning` does it (the unicycle, heading wrapped),
/// written out: x += v cos θ dt, y += v sin θ dt, θ = wrap(θ + ω dt).
fn dead_reckoning(start: Pose2, steps: &[Step]) -> Vec<(f64, Pose2)> {
    let mut p = start;
    steps
        .iter()
        .map(|s| {
            let (v, w, dt) = (s.control.v, s.control.omega, s.dt);
            let (sin, cos) = p.theta.sin_cos();
            p = Pose2::new(
                p.x + v * cos * dt,
                p.y + v * sin * dt,
                wrap_angle(p.theta + w * dt),
            );
            (s.t, p)
        })
        .collect()
}

#[test]
fn the_baseline_is_dead_reckoning_of_the_raw_rows() {
    let robot = robot1();
    let raw = dead_reckoning(robot.start_pose().unwrap(), &robot.steps());
    for c in [
        OdometryCorrection::MRCLAM_DATASET6,
        OdometryCorrection::NONE,
    ] {
        let mut source = MrclamSource::new(&robot, &c, Some(120.0), range_bearing).unwrap();
        let steps = drain(&mut source);
        for s in &steps {
            // The raw pose at the last raw step at or before the step.
            let want = last_at(&raw, s.t, |r| r.0).unwrap().1;
            assert_eq!(s.baseline, Some(want), "{c:?}, t = {}", s.t);
            assert_eq!(source.raw_at(s.t), want);
        }
        assert_eq!(
            source.raw_at(R1_FIRST_ODOMETRY - 1.0),
            robot.start_pose().unwrap()
        );
        // It drifts from the truth (the odometry is biased: the correction's reason).
        let last = steps.last().unwrap();
        let (b, g) = (last.baseline.unwrap(), last.truth.unwrap());
        assert!((b.x - g.x).hypot(b.y - g.y) > 0.1, "{b:?} vs {g:?}");
    }
}

#[test]
fn each_measurements_truth_is_its_rows_subject() {
    let robot = robot1();
    // A bearing-only mapping of the same rows.
    let mut source = MrclamSource::new(
        &robot,
        &OdometryCorrection::MRCLAM_DATASET6,
        Some(120.0),
        bearing,
    )
    .unwrap();
    let rows: Vec<Step> = source.steps().to_vec();
    let steps = drain(&mut source);
    let mut n = 0;
    for (s, row) in steps.iter().zip(&rows) {
        let subjects: Vec<Option<u64>> = row
            .measurements
            .iter()
            .map(|m| Some(u64::from(m.subject)))
            .collect();
        assert_eq!(s.measurement_truth, subjects);
        for (m, r) in s.measurements.iter().zip(&row.measurements) {
            assert_eq!(m.feature, Some(FeatureId(u64::from(r.subject))));
            assert_eq!(m.z, Vector1::new(r.bearing));
        }
        n += s.measurements.len();
    }
    assert!(n > 150, "{n} sightings");
}

#[test]
fn bad_options_are_refused_naming_the_field() {
    let robot = robot1();
    let none = OdometryCorrection::NONE;
    let mut cases: Vec<(OdometryCorrection, Option<f64>, &str, f64)> = Vec::new();
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        cases.push((
            OdometryCorrection { delay_s: v, ..none },
            None,
            "odometry.delay_s",
            v,
        ));
    }
    for v in [0.0, -0.5, f64::NAN, f64::INFINITY] {
        cases.push((
            OdometryCorrection { scale_v: v, ..none },
            None,
            "odometry.scale_v",
            v,
        ));
        cases.push((
            OdometryCorrection {
                scale_omega: v,
                ..none
            },
            None,
            "odometry.scale_omega",
            v,
        ));
    }
    for v in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        cases.push((none, Some(v), "duration_s", v));
    }
    for (c, duration, field, bad) in cases {
        let err = MrclamSource::new(&robot, &c, duration, range_bearing).unwrap_err();
        let DatasetError::InvalidOption { name, value, .. } = &err else {
            panic!("{field}: {err:?}")
        };
        assert_eq!(*name, field, "{err}");
        assert!(*value == bad || (value.is_nan() && bad.is_nan()), "{err}");
        assert!(err.to_string().contains(field), "{err}");
        if duration.is_none() {
            assert!(
                matches!(c.validate(), Err(DatasetError::InvalidOption { name, .. }) if name == field)
            );
        }
    }
    OdometryCorrection::NONE.validate().unwrap();
    OdometryCorrection::MRCLAM_DATASET6.validate().unwrap();
}

#[test]
fn without_truth_at_a_first_stamp_there_is_no_start() {
    let robot = robot1();
    // Delayed before the truth starts, or past its end.
    for delay_s in [-20.0, 1_000.0] {
        let c = OdometryCorrection {
            delay_s,
            ..OdometryCorrection::NONE
        };
        let err = MrclamSource::new(&robot, &c, None, range_bearing).unwrap_err();
        assert!(
            matches!(err, DatasetError::NoStartPose),
            "{delay_s}: {err:?}"
        );
    }
    // Truth from just after the raw first stamp: the corrected start has it, the raw
    // baseline's start does not.
    let mut late = robot.clone();
    let rows: Vec<GroundTruthRow> = late
        .groundtruth
        .rows()
        .iter()
        .filter(|r| r.t > R1_FIRST_ODOMETRY + 0.05)
        .copied()
        .collect();
    late.groundtruth = GroundTruth::new(rows);
    assert!(late.start_pose().is_none());
    assert!(
        late.groundtruth
            .interpolate(R1_FIRST_ODOMETRY + 0.2)
            .is_some()
    );
    let err = MrclamSource::new(
        &late,
        &OdometryCorrection::MRCLAM_DATASET6,
        None,
        range_bearing,
    )
    .unwrap_err();
    assert!(matches!(err, DatasetError::NoStartPose), "{err:?}");
}

#[test]
fn the_world_is_the_fifteen_landmarks_at_z_0() {
    let robot = robot1();
    let source = MrclamSource::new(
        &robot,
        &OdometryCorrection::MRCLAM_DATASET6,
        Some(10.0),
        range_bearing,
    )
    .unwrap();
    let world = source.world();
    assert_eq!(world.len(), 15);
    assert_eq!(world.room, None);
    let ids: Vec<u64> = world.landmarks.iter().map(|l| l.id).collect();
    assert_eq!(ids, (6..=20).collect::<Vec<_>>());
    for (w, l) in world.landmarks.iter().zip(&robot.landmarks) {
        assert_eq!(u64::from(l.subject), w.id);
        assert_eq!(w.position, Vector3::new(l.x, l.y, 0.0));
        assert_eq!(world.get(w.id), Some(w));
    }
    assert!(source.events().is_empty());
    assert!(!source.wants_feedback());
}
