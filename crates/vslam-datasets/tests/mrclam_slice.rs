//! The loader on the committed slice of UTIAS MRCLAM Dataset 6 (`testdata/mrclam/
//! MRCLAM_Dataset6_robot1_120s`: robot 1, every row up to 125 s after its first odometry
//! stamp; see testdata/README.md). It always runs. The counts are pinned to numbers
//! computed independently with awk over the slice files (see the comments): a change in
//! any of them is a loader bug, or a slice that git or an editor has rewritten.

use std::path::PathBuf;

use vslam_datasets::*;

fn slice_dir() -> PathBuf {
    vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s")
}

fn robot1() -> MrclamRobot {
    Mrclam::load(&slice_dir(), 1).unwrap_or_else(|e| panic!("robot 1 (slice): {e}"))
}

// Counts for the slice, by awk over its files, skipping `#` and blank lines, e.g.
//   awk '{sub(/\r$/,"")} /^#/||NF==0{next} {n++} END{print n}' Robot1_Odometry.dat
// and mapping barcodes with Barcodes.dat (subjects 1–5 are robots):
//   awk '{sub(/\r$/,"")} /^#/||NF==0{next} FNR==NR{subj[$2]=$1; next}
//        {if(!($2 in subj)) u++; else if(subj[$2]<=5) r++; else l++}
//        END{print l, r, u+0}' Barcodes.dat Robot1_Measurement.dat
// (the first sighting, at 1248444189.599, is after the first odometry row: none is
// dropped for that).
const SLICE_ODOMETRY_ROWS: usize = 7_909;
const SLICE_MEASUREMENT_ROWS: usize = 219;
const SLICE_LANDMARK_SIGHTINGS: usize = 188;
const SLICE_ROBOT_SIGHTINGS: usize = 31;
const SLICE_UNKNOWN_BARCODES: usize = 0; // the full file's barcode 43 comes later
const SLICE_GROUNDTRUTH_ROWS: usize = 8_385;
// Distinct time stamps among odometry rows and kept sightings (9 sightings, at 6 stamps,
// share a stamp with an odometry row), and distinct stamps among the kept sightings.
const SLICE_STEPS: usize = 8_033;
const SLICE_STEPS_WITH_MEASUREMENTS: usize = 130;
// First and last data rows of each file.
const R1_FIRST_ODOMETRY: f64 = 1248444187.156;
const SLICE_LAST_ODOMETRY: f64 = 1248444312.085;
const SLICE_FIRST_TRUTH: f64 = 1248444175.103;
const SLICE_LAST_TRUTH: f64 = 1248444312.155;
/// The slice keeps every row with t ≤ t₀ + this \[s\].
const SLICE_SPAN_S: f64 = 125.0;

#[test]
fn slice_counts_are_pinned() {
    let r = robot1();
    assert_eq!(r.robot, 1);
    assert_eq!(r.odometry.len(), SLICE_ODOMETRY_ROWS);
    assert_eq!(r.measurements.len(), SLICE_LANDMARK_SIGHTINGS);
    assert_eq!(r.dropped.robot_sightings, SLICE_ROBOT_SIGHTINGS);
    assert_eq!(r.dropped.unknown_barcodes, SLICE_UNKNOWN_BARCODES);
    assert_eq!(r.dropped.before_first_odometry, 0);
    assert_eq!(r.dropped.superseded_odometry, 0);
    assert_eq!(
        r.measurements.len() + r.dropped.measurements_dropped(),
        SLICE_MEASUREMENT_ROWS
    );
    assert_eq!(r.groundtruth.len(), SLICE_GROUNDTRUTH_ROWS);
    // Barcodes.dat and Landmark_Groundtruth.dat are the full files.
    assert_eq!(r.landmarks.len(), 15);
    let subjects: Vec<u32> = r.landmarks.iter().map(|l| l.subject).collect();
    assert_eq!(subjects, (6..=20).collect::<Vec<_>>());
    assert!(r.measurements.iter().all(|m| (6..=20).contains(&m.subject)));
    assert_eq!(r.first_odometry_time(), Some(R1_FIRST_ODOMETRY));
    assert_eq!(r.odometry.last().map(|o| o.t), Some(SLICE_LAST_ODOMETRY));
    assert_eq!(
        r.groundtruth.time_range(),
        Some((SLICE_FIRST_TRUTH, SLICE_LAST_TRUTH))
    );
    let cut = R1_FIRST_ODOMETRY + SLICE_SPAN_S;
    assert!(r.measurements.iter().all(|m| m.t <= cut));
}

#[test]
fn slice_steps_cover_it_once() {
    let r = robot1();
    let steps = r.steps();
    assert_eq!(steps.len(), SLICE_STEPS);
    assert_eq!(
        steps.iter().filter(|s| !s.measurements.is_empty()).count(),
        SLICE_STEPS_WITH_MEASUREMENTS
    );
    assert_eq!(steps[0].t, R1_FIRST_ODOMETRY);
    assert_eq!(steps[0].dt, 0.0);
    assert_eq!(steps.last().map(|s| s.t), Some(SLICE_LAST_ODOMETRY));
    for w in steps.windows(2) {
        assert!(w[1].t > w[0].t, "{} then {}", w[0].t, w[1].t);
        assert!((w[1].dt - (w[1].t - w[0].t)).abs() < 1e-9);
    }
    let sum: f64 = steps.iter().map(|s| s.dt).sum();
    assert!(
        (sum - (SLICE_LAST_ODOMETRY - R1_FIRST_ODOMETRY)).abs() < 1e-6,
        "Σ dt = {sum}"
    );
    let flat: Vec<MeasurementRow> = steps.iter().flat_map(|s| s.measurements.clone()).collect();
    assert_eq!(flat, r.measurements);
}

#[test]
fn slice_covers_a_120_s_run_after_the_odometry_delay() {
    // A run of 120 s counted from the first odometry stamp delayed by 0.2 s ends at
    // t₀ + 120.2: the raw odometry, the sightings and the truth must all reach past it.
    let r = robot1();
    let end = R1_FIRST_ODOMETRY + 0.2 + 120.0;
    assert!(SLICE_LAST_ODOMETRY > end);
    let (first, last) = r.groundtruth.time_range().unwrap();
    assert!(first < R1_FIRST_ODOMETRY, "truth starts before odometry");
    assert!(last > end + 1.0);
    assert!(r.start_pose().is_some());
    assert!(r.groundtruth.interpolate(end).is_some());
    assert!(
        r.steps_until(end)
            .iter()
            .any(|s| !s.measurements.is_empty())
    );
    // Beyond the cut there is nothing: the truth stops at its last sample.
    assert_eq!(r.groundtruth.interpolate(last + 0.001), None);
}

#[test]
fn slice_keeps_the_raw_bytes() {
    // CRLF line endings, tabs and trailing spaces, as in the full files (the loader must
    // cope with them; `.gitattributes` keeps git from normalizing them).
    for name in [
        "Barcodes.dat",
        "Landmark_Groundtruth.dat",
        "Robot1_Odometry.dat",
        "Robot1_Measurement.dat",
        "Robot1_Groundtruth.dat",
    ] {
        let bytes = std::fs::read(slice_dir().join(name)).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        let lines: Vec<&str> = text.split_inclusive('\n').collect();
        assert!(lines.iter().all(|l| l.ends_with("\r\n")), "{name}");
        assert_eq!(
            lines.iter().take_while(|l| l.starts_with('#')).count(),
            4,
            "{name}: four header lines"
        );
        assert!(text.contains('\t') && text.contains(" \r\n"), "{name}");
    }
}

#[test]
fn slice_is_the_start_of_the_full_data() {
    // With the full Dataset 6 at hand, the slice is exactly its rows up to the cut.
    let Some(full) = vslam_testdata::shared_data(
        "mrclam/MRCLAM_Dataset6",
        "mrclam_slice::slice_is_the_start_of_the_full_data",
    ) else {
        return;
    };
    let full = Mrclam::load(&full, 1).unwrap();
    let r = robot1();
    let cut = R1_FIRST_ODOMETRY + SLICE_SPAN_S;
    let upto = |n: usize, t: &dyn Fn(usize) -> f64| (0..n).take_while(|&i| t(i) <= cut).count();
    let n = upto(full.odometry.len(), &|i| full.odometry[i].t);
    assert_eq!(r.odometry, full.odometry[..n]);
    let n = upto(full.measurements.len(), &|i| full.measurements[i].t);
    assert_eq!(r.measurements, full.measurements[..n]);
    let rows = full.groundtruth.rows();
    let n = upto(rows.len(), &|i| rows[i].t);
    assert_eq!(r.groundtruth.rows(), &rows[..n]);
    assert_eq!(r.landmarks, full.landmarks);
    assert_eq!(r.steps(), full.steps_until(cut));
}
