//! The loader on the real UTIAS MRCLAM Dataset 6 at `../shared/data/mrclam` (relative to
//! the workspace root, or under `$VSLAM_SHARED_DATA`). Robot 1's counts are pinned to
//! numbers computed independently with awk over the raw files (see the comments): a change
//! in any of them is a loader bug. Without the data every test here is skipped, saying so
//! (`VSLAM_REQUIRE_DATA=1` makes that a failure); `mrclam_slice.rs` runs on the committed
//! slice instead.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use vslam_datasets::*;
use vslam_eval::{aligned_ate_rmse, ate_rmse};
use vslam_geometry::Pose2;

/// The full Dataset 6 directory, or `None` (after one skip line) when it is absent.
fn dataset6(what: &str) -> Option<PathBuf> {
    vslam_testdata::shared_data("mrclam/MRCLAM_Dataset6", what)
}

fn robot(dir: &Path, k: u8) -> MrclamRobot {
    Mrclam::load(dir, k).unwrap_or_else(|e| panic!("robot {k}: {e}"))
}

// Counts for Robot 1, by awk over the raw files, skipping `#` and blank lines, e.g.
//   awk '{sub(/\r$/,"")} /^#/||NF==0{next} {n++} END{print n}' Robot1_Odometry.dat
// and mapping barcodes with Barcodes.dat (subjects 1–5 are robots).
const R1_ODOMETRY_ROWS: usize = 61_785;
const R1_MEASUREMENT_ROWS: usize = 1_942;
const R1_LANDMARK_SIGHTINGS: usize = 1_534;
const R1_ROBOT_SIGHTINGS: usize = 407;
const R1_UNKNOWN_BARCODES: usize = 1; // barcode 43, once
const R1_GROUNDTRUTH_ROWS: usize = 49_241;
// Distinct time stamps among odometry rows and kept sightings (47 sightings share a stamp
// with an odometry row), and distinct stamps among the kept sightings.
const R1_STEPS: usize = 62_750;
const R1_STEPS_WITH_MEASUREMENTS: usize = 1_012;
const R1_FIRST_ODOMETRY: f64 = 1248444187.156;
const R1_LAST_ODOMETRY: f64 = 1248445075.103;
const R1_LAST_TRUTH: f64 = 1248444946.976;

#[test]
fn robot1_counts_are_pinned() {
    let Some(dir) = dataset6("mrclam_dataset6::robot1_counts_are_pinned") else {
        return;
    };
    let r = robot(&dir, 1);
    assert_eq!(r.odometry.len(), R1_ODOMETRY_ROWS);
    assert_eq!(r.measurements.len(), R1_LANDMARK_SIGHTINGS);
    assert_eq!(r.dropped.robot_sightings, R1_ROBOT_SIGHTINGS);
    assert_eq!(r.dropped.unknown_barcodes, R1_UNKNOWN_BARCODES);
    assert_eq!(r.dropped.before_first_odometry, 0);
    assert_eq!(r.dropped.superseded_odometry, 0);
    assert_eq!(
        r.measurements.len() + r.dropped.measurements_dropped(),
        R1_MEASUREMENT_ROWS
    );
    assert_eq!(r.groundtruth.len(), R1_GROUNDTRUTH_ROWS);
    assert_eq!(r.landmarks.len(), 15);
    let subjects: Vec<u32> = r.landmarks.iter().map(|l| l.subject).collect();
    assert_eq!(subjects, (6..=20).collect::<Vec<_>>());
    assert!(r.measurements.iter().all(|m| (6..=20).contains(&m.subject)));
    assert_eq!(r.first_odometry_time(), Some(R1_FIRST_ODOMETRY));
    assert_eq!(r.odometry.last().map(|o| o.t), Some(R1_LAST_ODOMETRY));
    assert_eq!(r.groundtruth.time_range().map(|t| t.1), Some(R1_LAST_TRUTH));
}

#[test]
fn robot1_steps_cover_the_run_once() {
    let Some(dir) = dataset6("mrclam_dataset6::robot1_steps_cover_the_run_once") else {
        return;
    };
    let r = robot(&dir, 1);
    let steps = r.steps();
    assert_eq!(steps.len(), R1_STEPS);
    assert_eq!(
        steps.iter().filter(|s| !s.measurements.is_empty()).count(),
        R1_STEPS_WITH_MEASUREMENTS
    );
    assert_eq!(steps[0].t, R1_FIRST_ODOMETRY);
    assert_eq!(steps[0].dt, 0.0);
    assert_eq!(steps.last().map(|s| s.t), Some(R1_LAST_ODOMETRY));
    // Strictly increasing times; dt is the difference; Σ dt telescopes to the span.
    for w in steps.windows(2) {
        assert!(w[1].t > w[0].t, "{} then {}", w[0].t, w[1].t);
        assert!((w[1].dt - (w[1].t - w[0].t)).abs() < 1e-9);
    }
    let sum: f64 = steps.iter().map(|s| s.dt).sum();
    assert!(
        (sum - (R1_LAST_ODOMETRY - R1_FIRST_ODOMETRY)).abs() < 1e-6,
        "Σ dt = {sum}"
    );
    // Every kept measurement is in exactly one step, the one at its own time stamp.
    let mut seen = 0;
    for s in &steps {
        for m in &s.measurements {
            assert_eq!(m.t, s.t);
        }
        seen += s.measurements.len();
    }
    assert_eq!(seen, r.measurements.len());
    let flat: Vec<MeasurementRow> = steps.iter().flat_map(|s| s.measurements.clone()).collect();
    assert_eq!(flat, r.measurements);
    // Each odometry row is integrated over exactly its own interval: summing v·dt per
    // step equals Σ v_i (t_{i+1} − t_i) over the odometry rows.
    let per_row: f64 = r
        .odometry
        .windows(2)
        .map(|w| w[0].v * (w[1].t - w[0].t))
        .sum();
    let per_step: f64 = steps.iter().map(|s| s.control.v * s.dt).sum();
    assert!((per_row - per_step).abs() < 1e-6, "{per_row} vs {per_step}");
}

#[test]
fn robot1_first_120_s() {
    let Some(dir) = dataset6("mrclam_dataset6::robot1_first_120_s") else {
        return;
    };
    let r = robot(&dir, 1);
    let slice = r.steps_for(120.0);
    assert!(!slice.is_empty() && slice.len() < R1_STEPS);
    assert!(slice.iter().all(|s| s.t <= R1_FIRST_ODOMETRY + 120.0));
    let all = r.steps();
    assert_eq!(&all[..slice.len()], &slice[..]);
    assert!(all[slice.len()].t > R1_FIRST_ODOMETRY + 120.0);
    assert!(slice.iter().any(|s| !s.measurements.is_empty()));
    assert!(r.start_pose().is_some());
}

#[test]
fn robot1_truth_ends_before_its_odometry() {
    let Some(dir) = dataset6("mrclam_dataset6::robot1_truth_ends_before_its_odometry") else {
        return;
    };
    let r = robot(&dir, 1);
    let (first, last) = r.groundtruth.time_range().unwrap();
    assert!(first < R1_FIRST_ODOMETRY, "truth starts before odometry");
    // Exact at the samples.
    for row in r.groundtruth.rows().iter().step_by(997) {
        assert_eq!(r.groundtruth.interpolate(row.t), Some(row.pose));
    }
    assert!(r.groundtruth.interpolate(last - 0.005).is_some());
    assert_eq!(r.groundtruth.interpolate(last + 0.001), None);
    assert_eq!(r.groundtruth.interpolate(R1_LAST_ODOMETRY), None);
    // Of the run's steps, those after the truth ends have no truth to compare with.
    let without = r
        .iter_steps()
        .filter(|s| r.groundtruth.interpolate(s.t).is_none())
        .count();
    let after = r.iter_steps().filter(|s| s.t > last).count();
    assert!(without >= after && after > 5_000, "{without} {after}");
}

#[test]
fn robot4_truth_gap_is_not_bridged() {
    let Some(dir) = dataset6("mrclam_dataset6::robot4_truth_gap_is_not_bridged") else {
        return;
    };
    let r = robot(&dir, 4);
    // Robot 4's truth has no sample between these two (a 2.03 s gap).
    let (a, b) = (1248444871.044, 1248444873.074);
    let rows = r.groundtruth.rows();
    let i = rows.iter().position(|row| row.t == a).unwrap();
    assert_eq!(rows[i + 1].t, b);
    assert_eq!(r.groundtruth.interpolate(a), Some(rows[i].pose));
    assert_eq!(r.groundtruth.interpolate(b), Some(rows[i + 1].pose));
    for t in [a + 0.01, 0.5 * (a + b), b - 0.01] {
        assert_eq!(r.groundtruth.interpolate(t), None, "t = {t}");
    }
    // Ordinary spacing is bridged right next to it.
    let before = rows[i - 1].t;
    assert!(r.groundtruth.interpolate(0.5 * (before + a)).is_some());
}

#[test]
fn interpolated_truth_turns_the_short_way_on_real_data() {
    let Some(dir) =
        dataset6("mrclam_dataset6::interpolated_truth_turns_the_short_way_on_real_data")
    else {
        return;
    };
    // Wherever consecutive truth samples straddle ±π, the interpolated heading stays
    // near ±π (a naive lerp would swing through 0).
    let r = robot(&dir, 1);
    let rows = r.groundtruth.rows();
    let mut crossings = 0;
    for w in rows.windows(2) {
        if (w[0].pose.theta - w[1].pose.theta).abs() > std::f64::consts::PI {
            crossings += 1;
            let mid = r.groundtruth.interpolate(0.5 * (w[0].t + w[1].t)).unwrap();
            assert!(mid.theta.abs() > 2.5, "{:?} {:?} -> {mid:?}", w[0], w[1]);
        }
    }
    assert!(crossings > 0, "Robot 1 crosses ±π");
}

/// Per robot, by awk over the raw files as for Robot 1: odometry rows, measurement rows,
/// landmark sightings kept, robot sightings, unknown barcodes, odometry rows sharing a
/// stamp with the next row, ground-truth rows, steps (distinct stamps).
const ALL_ROBOTS: [(u8, [usize; 8]); 5] = [
    (1, [61_785, 1_942, 1_534, 407, 1, 0, 49_241, 62_750]),
    (2, [65_005, 4_031, 3_239, 792, 0, 1, 59_705, 66_853]),
    (3, [61_158, 5_627, 4_348, 1_277, 2, 8, 56_977, 63_235]),
    (4, [52_916, 2_399, 2_023, 373, 3, 10, 61_714, 54_041]),
    (5, [60_567, 5_378, 4_239, 1_139, 0, 4, 57_467, 62_707]),
];

#[test]
fn every_robot_loads_with_pinned_counts_and_consistent_steps() {
    let Some(dir) =
        dataset6("mrclam_dataset6::every_robot_loads_with_pinned_counts_and_consistent_steps")
    else {
        return;
    };
    let mut barcodes_seen = HashSet::new();
    for (k, want) in ALL_ROBOTS {
        let r = robot(&dir, k);
        let steps = r.steps();
        let got = [
            r.odometry.len(),
            r.measurements.len() + r.dropped.measurements_dropped(),
            r.measurements.len(),
            r.dropped.robot_sightings,
            r.dropped.unknown_barcodes,
            r.dropped.superseded_odometry,
            r.groundtruth.len(),
            steps.len(),
        ];
        assert_eq!(got, want, "robot {k}");
        assert_eq!(r.dropped.before_first_odometry, 0, "robot {k}");
        let sum: f64 = steps.iter().map(|s| s.dt).sum();
        let span = r.odometry.last().unwrap().t - r.first_odometry_time().unwrap();
        assert!((sum - span).abs() < 1e-6, "robot {k}");
        let n: usize = steps.iter().map(|s| s.measurements.len()).sum();
        assert_eq!(n, r.measurements.len(), "robot {k}");
        assert!(r.start_pose().is_some(), "robot {k}");
        barcodes_seen.extend(r.measurements.iter().map(|m| m.barcode));
    }
    assert_eq!(
        barcodes_seen.len(),
        15,
        "all 15 landmarks are seen by someone"
    );
}

#[test]
fn dead_reckoning_reproduces_the_reference_odometry_ate() {
    let Some(dir) =
        dataset6("mrclam_dataset6::dead_reckoning_reproduces_the_reference_odometry_ate")
    else {
        return;
    };
    // The data README gives each robot's odometry ATE (dead reckoning from the true start
    // pose, full run). Integrating the steps with the unicycle model (seed eq. 3–5) and
    // comparing with the interpolated truth wherever it exists must land close to it:
    // this checks the step timeline, the controls, the interpolation and the ATE at once.
    let reference = [(1, 2.64), (2, 2.99), (3, 4.26), (4, 1.85), (5, 1.74)];
    for (k, ate_ref) in reference {
        let r = robot(&dir, k);
        let mut p = r.start_pose().unwrap();
        let (mut est, mut truth) = (Vec::new(), Vec::new());
        for s in r.iter_steps() {
            let (v, w, dt) = (s.control.v, s.control.omega, s.dt);
            p = Pose2::new(
                p.x + v * p.theta.cos() * dt,
                p.y + v * p.theta.sin() * dt,
                p.theta + w * dt,
            );
            if let Some(g) = r.groundtruth.interpolate(s.t) {
                est.push((p.x, p.y));
                truth.push((g.x, g.y));
            }
        }
        let ate = ate_rmse(&est, &truth).unwrap();
        let aligned = aligned_ate_rmse(&est, &truth).unwrap();
        assert!(
            (ate - ate_ref).abs() < 0.05 * ate_ref,
            "robot {k}: odometry ATE {ate:.3} m, reference {ate_ref} m"
        );
        assert!(aligned <= ate, "robot {k}");
    }
}

#[test]
fn truth_written_as_tum_reads_back_exactly() {
    let Some(dir) = dataset6("mrclam_dataset6::truth_written_as_tum_reads_back_exactly") else {
        return;
    };
    let r = robot(&dir, 1);
    let poses: Vec<TumPose> = r
        .groundtruth
        .rows()
        .iter()
        .take(2_000)
        .map(|row| TumPose::from_pose2(row.t, &row.pose))
        .collect();
    let mut buf = Vec::new();
    write_tum(&mut buf, &poses).unwrap();
    assert_eq!(read_tum(buf.as_slice()).unwrap(), poses);
}
