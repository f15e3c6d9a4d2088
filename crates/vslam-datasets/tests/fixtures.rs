//! The loader against small fixture files in the MRCLAM layout (CRLF, tabs, trailing
//! spaces, four header lines): counts, steps, and the error for each kind of bad file.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use vslam_datasets::*;
use vslam_geometry::Pose2;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn mini() -> PathBuf {
    fixtures().join("mini")
}

fn reader(name: &str) -> (BufReader<File>, PathBuf) {
    let path = fixtures().join(name);
    (BufReader::new(File::open(&path).unwrap()), path)
}

#[test]
fn fixture_files_keep_their_crlf_line_endings() {
    // The loader is tested against the files as they are; git must not normalize them.
    let bytes = std::fs::read(mini().join("Robot1_Odometry.dat")).unwrap();
    assert!(bytes.windows(2).any(|w| w == b"\r\n"));
    assert!(bytes.contains(&b'\t'));
}

#[test]
fn mini_dataset_loads_with_every_drop_counted() {
    let r = Mrclam::load(&mini(), 1).unwrap();
    assert_eq!(r.robot, 1);
    assert_eq!(r.odometry.len(), 5);
    assert_eq!(r.measurements.len(), 4);
    assert_eq!(r.groundtruth.len(), 4);
    assert_eq!(r.landmarks.len(), 15);
    assert_eq!(
        r.dropped,
        DropCounts {
            robot_sightings: 1,
            unknown_barcodes: 1,
            before_first_odometry: 1,
            superseded_odometry: 1,
        }
    );
    let subjects: Vec<u32> = r.measurements.iter().map(|m| m.subject).collect();
    assert_eq!(subjects, [6, 7, 7, 18]);
    assert_eq!(r.measurements[3].barcode, 9);
    assert_eq!(r.landmark(18).map(|l| l.subject), Some(18));
    assert_eq!(r.first_odometry_time(), Some(100.0));
}

#[test]
fn mini_dataset_steps() {
    let r = Mrclam::load(&mini(), 1).unwrap();
    let steps = r.steps();
    let got: Vec<(f64, f64, f64, f64, usize)> = steps
        .iter()
        .map(|s| {
            (
                s.t,
                s.dt,
                s.control.v,
                s.control.omega,
                s.measurements.len(),
            )
        })
        .collect();
    let want = [
        (100.0, 0.0, 0.1, 0.0, 0),
        (100.25, 0.25, 0.1, 0.0, 2),
        (100.5, 0.25, 0.1, 0.0, 1),
        (101.0, 0.5, 0.2, 0.1, 0),
        (101.75, 0.75, 0.3, 0.2, 1),
        (102.0, 0.25, 0.3, 0.2, 0),
    ];
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!((g.2, g.3, g.4), (w.2, w.3, w.4), "{g:?} vs {w:?}");
        assert!(
            (g.0 - w.0).abs() < 1e-9 && (g.1 - w.1).abs() < 1e-9,
            "{g:?} vs {w:?}"
        );
    }
    assert_eq!(r.steps_for(0.5).len(), 3);
}

#[test]
fn mini_groundtruth_interpolates_across_pi_and_not_across_its_gap() {
    let r = Mrclam::load(&mini(), 1).unwrap();
    // 99.9 → 100.1: θ from 3.1 to −3.1 the short way, through π.
    let start = r.start_pose().unwrap();
    assert!((start.x - 1.01).abs() < 1e-9 && (start.y - 2.0).abs() < 1e-12);
    assert!(
        (start.theta.abs() - std::f64::consts::PI).abs() < 1e-9,
        "{start:?}"
    );
    let p = r.groundtruth.interpolate(100.2).unwrap();
    assert!((p.theta + 3.05).abs() < 1e-9, "{p:?}");
    // 100.3 → 101.5 is a 1.2 s gap.
    assert_eq!(r.groundtruth.interpolate(101.0), None);
    assert_eq!(
        r.groundtruth.interpolate(101.5),
        Some(Pose2::new(1.2, 2.1, -2.9))
    );
    assert_eq!(r.groundtruth.interpolate(101.6), None);
}

#[test]
fn malformed_odometry_line_names_file_and_line() {
    let (rd, path) = reader("malformed_odometry.dat");
    match parse_odometry(rd, &path).unwrap_err() {
        DatasetError::Malformed { file, line, reason } => {
            assert_eq!(file, path);
            assert_eq!(line, 8);
            assert!(reason.contains("expected 3 columns"), "{reason}");
            assert!(reason.contains("found 4"), "{reason}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn nan_and_inf_are_rejected_with_their_line() {
    let (rd, path) = reader("nan_groundtruth.dat");
    let e = parse_groundtruth(rd, &path).unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 6, reason }
            if *file == path && reason.contains("column 2 (x)") && reason.contains("'nan'")),
        "{e}"
    );
    let (rd, path) = reader("inf_measurement.dat");
    let e = parse_measurements(rd, &path).unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 5, reason }
            if *file == path && reason.contains("column 3 (range)") && reason.contains("not finite")),
        "{e}"
    );
    let msg = e.to_string();
    assert!(msg.contains("inf_measurement.dat:5:"), "{msg}");
}

#[test]
fn malformed_tum_line_gives_its_line_number() {
    let path = fixtures().join("malformed.tum");
    let e = read_tum_file(&path).unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 4, reason }
            if *file == path && reason.contains("found 7")),
        "{e}"
    );
}

#[test]
fn load_reports_the_bad_file_of_the_robot() {
    let dir = mini();
    // Robot 2: a bad token on line 7 of its odometry.
    match Mrclam::load(&dir, 2).unwrap_err() {
        DatasetError::Malformed { file, line, reason } => {
            assert_eq!(file, dir.join("Robot2_Odometry.dat"));
            assert_eq!(line, 7);
            assert!(reason.contains("'0.2O0'"), "{reason}");
        }
        other => panic!("unexpected {other:?}"),
    }
    // Robot 3: no ground-truth file.
    let e = Mrclam::load(&dir, 3).unwrap_err();
    assert!(
        matches!(&e, DatasetError::MissingFile { path } if *path == dir.join("Robot3_Groundtruth.dat")),
        "{e}"
    );
    // Robot 4: odometry with header lines only.
    let e = Mrclam::load(&dir, 4).unwrap_err();
    assert!(
        matches!(&e, DatasetError::Empty { file } if *file == dir.join("Robot4_Odometry.dat")),
        "{e}"
    );
    // Robot 5: a measurement time that goes back.
    let e = Mrclam::load(&dir, 5).unwrap_err();
    assert!(
        matches!(&e, DatasetError::NonMonotonicTime { file, line: 6, .. }
            if *file == dir.join("Robot5_Measurement.dat")),
        "{e}"
    );
    // No robot 6; no dataset at all.
    assert!(matches!(
        Mrclam::load(&dir, 6),
        Err(DatasetError::UnknownRobot(6))
    ));
    let e = Mrclam::load(&fixtures().join("nowhere"), 1).unwrap_err();
    assert!(matches!(e, DatasetError::MissingFile { .. }), "{e}");
}
