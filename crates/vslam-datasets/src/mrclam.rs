//! The UTIAS MRCLAM dataset: its five text files per robot, parsed as they are, barcodes
//! mapped to landmark subjects, and what was dropped counted.
//!
//! Reference: K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS
//! Multi-Robot Cooperative Localization and Mapping Dataset", IJRR 30(8):969–974, 2011.

use std::collections::BTreeMap;
use std::io::BufRead;
use std::ops::RangeInclusive;
use std::path::Path;

use vslam_geometry::Pose2;

use crate::parse::{open, parse_rows};
use crate::{DatasetError, GroundTruth};

/// One row of `RobotK_Odometry.dat`: the commanded/measured velocities u = (v, ω) of the
/// unicycle model from time `t` on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryRow {
    /// Time stamp \[s, Unix epoch\].
    pub t: f64,
    /// Forward velocity v \[m/s\].
    pub v: f64,
    /// Angular velocity ω \[rad/s\], counter-clockwise positive.
    pub omega: f64,
}

impl OdometryRow {
    /// The control u = (v, ω) of this row.
    pub fn control(&self) -> Control {
        Control {
            v: self.v,
            omega: self.omega,
        }
    }
}

/// A velocity control u = (v, ω) of the unicycle model (seed eq. 3–5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Control {
    /// Forward velocity v \[m/s\].
    pub v: f64,
    /// Angular velocity ω \[rad/s\].
    pub omega: f64,
}

/// One row of `RobotK_Measurement.dat` as it is in the file (barcode not yet mapped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawMeasurementRow {
    /// Time stamp \[s\].
    pub t: f64,
    /// The barcode the camera read (see [`BarcodeMap`]).
    pub barcode: u32,
    /// Range \[m\] from the robot centre.
    pub range: f64,
    /// Bearing \[rad\], counter-clockwise positive from the robot's heading:
    /// bearing = wrap(atan2(ly − y, lx − x) − θ).
    pub bearing: f64,
}

/// A range–bearing sighting of a landmark, its barcode mapped to the landmark's subject.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementRow {
    /// Time stamp \[s\].
    pub t: f64,
    /// The barcode as read.
    pub barcode: u32,
    /// The landmark subject (6–20 in MRCLAM) the barcode belongs to.
    pub subject: u32,
    /// Range \[m\].
    pub range: f64,
    /// Bearing \[rad\] = wrap(atan2(ly − y, lx − x) − θ).
    pub bearing: f64,
}

/// One row of `RobotK_Groundtruth.dat` (Vicon motion capture).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruthRow {
    /// Time stamp \[s\].
    pub t: f64,
    /// The true pose (x, y, θ); θ as in the file.
    pub pose: Pose2,
}

/// One row of `Landmark_Groundtruth.dat`: a landmark's true position and its std-dev.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkTruth {
    /// The landmark's subject number (6–20).
    pub subject: u32,
    /// x \[m\].
    pub x: f64,
    /// y \[m\].
    pub y: f64,
    /// Standard deviation of x \[m\].
    pub sigma_x: f64,
    /// Standard deviation of y \[m\].
    pub sigma_y: f64,
}

/// `Barcodes.dat`: which subject (robot 1–5 or landmark 6–20) carries which barcode.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct BarcodeMap {
    subject_of: BTreeMap<u32, u32>,
}

impl BarcodeMap {
    /// The subject carrying `barcode`, or `None` for a barcode in no row (a misread).
    pub fn subject(&self, barcode: u32) -> Option<u32> {
        self.subject_of.get(&barcode).copied()
    }

    /// Number of (barcode, subject) pairs.
    pub fn len(&self) -> usize {
        self.subject_of.len()
    }

    /// Whether the map has no pairs.
    pub fn is_empty(&self) -> bool {
        self.subject_of.is_empty()
    }

    /// The pairs (barcode, subject) in barcode order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.subject_of.iter().map(|(&b, &s)| (b, s))
    }
}

/// What the loader left out of a robot's data, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DropCounts {
    /// Measurement rows whose barcode belongs to a robot (subjects 1–5), not a landmark.
    pub robot_sightings: usize,
    /// Measurement rows whose barcode is in no row of `Barcodes.dat` (misreads).
    pub unknown_barcodes: usize,
    /// Landmark sightings stamped before the first odometry row (no pose to attach to).
    pub before_first_odometry: usize,
    /// Odometry rows followed by a row with the same time stamp: their interval is 0 s,
    /// so the later row supersedes them and they are never integrated. They stay in
    /// [`MrclamRobot::odometry`]; this only counts them.
    #[serde(rename = "superseded_odometry_rows")]
    pub superseded_odometry: usize,
}

impl DropCounts {
    /// All measurement rows left out (robot sightings + unknown barcodes + too early).
    pub fn measurements_dropped(&self) -> usize {
        self.robot_sightings + self.unknown_barcodes + self.before_first_odometry
    }
}

/// The subjects that are robots, not landmarks.
pub const ROBOT_SUBJECTS: RangeInclusive<u32> = 1..=5;

/// One robot's data from an MRCLAM dataset directory, ready to run.
///
/// Invariants (kept by [`Mrclam::load`] and [`MrclamRobot::from_parts`]): `odometry` and
/// `measurements` are sorted by time (stably), and no measurement is earlier than the
/// first odometry row.
#[derive(Debug, Clone, PartialEq)]
pub struct MrclamRobot {
    /// The robot number K (1–5).
    pub robot: u8,
    /// Every odometry row, in time order.
    pub odometry: Vec<OdometryRow>,
    /// Landmark sightings only, barcodes mapped to subjects, in time order.
    pub measurements: Vec<MeasurementRow>,
    /// The robot's motion-capture trajectory.
    pub groundtruth: GroundTruth,
    /// The true landmark positions (shared by all robots of a dataset).
    pub landmarks: Vec<LandmarkTruth>,
    /// What was left out, by reason.
    pub dropped: DropCounts,
}

/// The UTIAS MRCLAM dataset layout: `RobotK_{Odometry,Measurement,Groundtruth}.dat`,
/// `Landmark_Groundtruth.dat` and `Barcodes.dat` in one directory (e.g. `MRCLAM_Dataset6`).
#[derive(Debug, Clone, Copy)]
pub struct Mrclam;

impl Mrclam {
    /// The robot numbers a dataset holds.
    pub const ROBOTS: RangeInclusive<u8> = 1..=5;

    /// Loads robot `robot` from the dataset directory `dir` (the one holding
    /// `Barcodes.dat`): parses the five files, drops robot sightings, unknown barcodes and
    /// sightings before the first odometry row (counting each), and maps barcodes to
    /// landmark subjects.
    ///
    /// Errors: [`DatasetError::UnknownRobot`] for a robot outside 1–5,
    /// [`DatasetError::MissingFile`], [`DatasetError::IsADirectory`] (a directory where a
    /// file is expected), [`DatasetError::NotADirectory`] (`dir` is a file),
    /// [`DatasetError::Malformed`] / [`DatasetError::NonMonotonicTime`] naming file and
    /// line, [`DatasetError::LineTooLong`] / [`DatasetError::FileTooLarge`] for a file
    /// over the limits ([`MAX_LINE_BYTES`](crate::MAX_LINE_BYTES),
    /// [`MAX_TEXT_FILE_BYTES`](crate::MAX_TEXT_FILE_BYTES)), and
    /// [`DatasetError::Empty`] when the odometry, ground truth, landmark or barcode file
    /// has no data rows (a measurement file with none is valid).
    pub fn load(dir: &Path, robot: u8) -> Result<MrclamRobot, DatasetError> {
        if !Self::ROBOTS.contains(&robot) {
            return Err(DatasetError::UnknownRobot(robot));
        }
        crate::limits::check_dir(dir)?;
        let path = |name: String| dir.join(name);
        let barcodes_path = path("Barcodes.dat".into());
        let landmarks_path = path("Landmark_Groundtruth.dat".into());
        let odometry_path = path(format!("Robot{robot}_Odometry.dat"));
        let measurement_path = path(format!("Robot{robot}_Measurement.dat"));
        let groundtruth_path = path(format!("Robot{robot}_Groundtruth.dat"));

        let barcodes = non_empty(
            parse_barcodes(open(&barcodes_path)?, &barcodes_path)?,
            &barcodes_path,
            BarcodeMap::is_empty,
        )?;
        let landmarks = non_empty(
            parse_landmarks(open(&landmarks_path)?, &landmarks_path)?,
            &landmarks_path,
            Vec::is_empty,
        )?;
        let odometry = non_empty(
            parse_odometry(open(&odometry_path)?, &odometry_path)?,
            &odometry_path,
            Vec::is_empty,
        )?;
        let measurements = parse_measurements(open(&measurement_path)?, &measurement_path)?;
        let groundtruth = non_empty(
            parse_groundtruth(open(&groundtruth_path)?, &groundtruth_path)?,
            &groundtruth_path,
            Vec::is_empty,
        )?;
        Ok(MrclamRobot::from_parts(
            robot,
            odometry,
            measurements,
            &barcodes,
            groundtruth,
            landmarks,
        ))
    }
}

fn non_empty<T>(value: T, file: &Path, is_empty: impl Fn(&T) -> bool) -> Result<T, DatasetError> {
    if is_empty(&value) {
        Err(DatasetError::Empty {
            file: file.to_path_buf(),
        })
    } else {
        Ok(value)
    }
}

impl MrclamRobot {
    /// Assembles a robot's data from parsed rows (what [`Mrclam::load`] does after
    /// reading the files): sorts odometry, measurements and ground truth stably by time,
    /// keeps the measurements whose barcode maps to a landmark subject (not 1–5) at or
    /// after the first odometry time, and counts the rest in [`MrclamRobot::dropped`].
    pub fn from_parts(
        robot: u8,
        mut odometry: Vec<OdometryRow>,
        mut raw_measurements: Vec<RawMeasurementRow>,
        barcodes: &BarcodeMap,
        groundtruth: Vec<GroundTruthRow>,
        landmarks: Vec<LandmarkTruth>,
    ) -> MrclamRobot {
        odometry.sort_by(|a, b| a.t.total_cmp(&b.t));
        raw_measurements.sort_by(|a, b| a.t.total_cmp(&b.t));
        let mut dropped = DropCounts {
            superseded_odometry: odometry.windows(2).filter(|w| w[0].t == w[1].t).count(),
            ..DropCounts::default()
        };
        let first_odometry = odometry.first().map(|o| o.t);
        let mut measurements = Vec::with_capacity(raw_measurements.len());
        for m in raw_measurements {
            match barcodes.subject(m.barcode) {
                None => dropped.unknown_barcodes += 1,
                Some(s) if ROBOT_SUBJECTS.contains(&s) => dropped.robot_sightings += 1,
                Some(subject) => match first_odometry {
                    Some(t0) if m.t >= t0 => measurements.push(MeasurementRow {
                        t: m.t,
                        barcode: m.barcode,
                        subject,
                        range: m.range,
                        bearing: m.bearing,
                    }),
                    _ => dropped.before_first_odometry += 1,
                },
            }
        }
        MrclamRobot {
            robot,
            odometry,
            measurements,
            groundtruth: GroundTruth::new(groundtruth),
            landmarks,
            dropped,
        }
    }

    /// The time of the first odometry row, where every run starts; `None` without odometry.
    pub fn first_odometry_time(&self) -> Option<f64> {
        self.odometry.first().map(|o| o.t)
    }

    /// The true pose at the first odometry time (the start pose of a run that needs no
    /// alignment), interpolated in the ground truth.
    pub fn start_pose(&self) -> Option<Pose2> {
        self.groundtruth.interpolate(self.first_odometry_time()?)
    }

    /// The true position of landmark `subject`.
    pub fn landmark(&self, subject: u32) -> Option<&LandmarkTruth> {
        self.landmarks.iter().find(|l| l.subject == subject)
    }
}

/// Parses `RobotK_Odometry.dat` (time, v, ω). `file` names the source in errors.
pub fn parse_odometry(reader: impl BufRead, file: &Path) -> Result<Vec<OdometryRow>, DatasetError> {
    parse_rows(reader, file, &["time", "v", "omega"], true, |f| {
        Ok(OdometryRow {
            t: f.f64(0)?,
            v: f.f64(1)?,
            omega: f.f64(2)?,
        })
    })
}

/// Parses `RobotK_Measurement.dat` (time, barcode, range, bearing); the range must be
/// non-negative. `file` names the source in errors.
pub fn parse_measurements(
    reader: impl BufRead,
    file: &Path,
) -> Result<Vec<RawMeasurementRow>, DatasetError> {
    parse_rows(
        reader,
        file,
        &["time", "barcode", "range", "bearing"],
        true,
        |f| {
            Ok(RawMeasurementRow {
                t: f.f64(0)?,
                barcode: f.u32(1)?,
                range: f.non_negative(2)?,
                bearing: f.f64(3)?,
            })
        },
    )
}

/// Parses `RobotK_Groundtruth.dat` (time, x, y, θ). `file` names the source in errors.
pub fn parse_groundtruth(
    reader: impl BufRead,
    file: &Path,
) -> Result<Vec<GroundTruthRow>, DatasetError> {
    parse_rows(reader, file, &["time", "x", "y", "theta"], true, |f| {
        Ok(GroundTruthRow {
            t: f.f64(0)?,
            pose: Pose2::new(f.f64(1)?, f.f64(2)?, f.f64(3)?),
        })
    })
}

/// Parses `Landmark_Groundtruth.dat` (subject, x, y, σx, σy); a subject listed twice or a
/// negative σ is an error. `file` names the source in errors.
pub fn parse_landmarks(
    reader: impl BufRead,
    file: &Path,
) -> Result<Vec<LandmarkTruth>, DatasetError> {
    let mut seen = BTreeMap::new();
    parse_rows(
        reader,
        file,
        &["subject", "x", "y", "sigma_x", "sigma_y"],
        false,
        |f| {
            let subject = f.u32(0)?;
            if let Some(first) = seen.insert(subject, f.line()) {
                return Err(f.malformed(format!(
                    "subject {subject} is already listed on line {first}"
                )));
            }
            Ok(LandmarkTruth {
                subject,
                x: f.f64(1)?,
                y: f.f64(2)?,
                sigma_x: f.non_negative(3)?,
                sigma_y: f.non_negative(4)?,
            })
        },
    )
}

/// Parses `Barcodes.dat` (subject, barcode) into a map; a barcode or subject listed twice
/// is an error. `file` names the source in errors.
pub fn parse_barcodes(reader: impl BufRead, file: &Path) -> Result<BarcodeMap, DatasetError> {
    let mut subject_of = BTreeMap::new();
    let mut subject_line = BTreeMap::new();
    let mut barcode_line = BTreeMap::new();
    parse_rows(reader, file, &["subject", "barcode"], false, |f| {
        let (subject, barcode) = (f.u32(0)?, f.u32(1)?);
        if let Some(first) = subject_line.insert(subject, f.line()) {
            return Err(f.malformed(format!(
                "subject {subject} is already listed on line {first}"
            )));
        }
        if let Some(first) = barcode_line.insert(barcode, f.line()) {
            return Err(f.malformed(format!(
                "barcode {barcode} is already listed on line {first}"
            )));
        }
        subject_of.insert(barcode, subject);
        Ok(())
    })?;
    Ok(BarcodeMap { subject_of })
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset\r\n\
                          # produced by Keith Leung\r\n# Data Fomat:\r\n# Time [s] ...\r\n";

    fn p() -> &'static Path {
        Path::new("fixture.dat")
    }

    #[test]
    fn odometry_as_in_the_files() {
        let text = format!(
            "{HEADER}1248444187.156 \t  0.086 \t -0.398 \r\n\r\n1248444187.186 \t  0.1 \t 0.0 \r\n"
        );
        let rows = parse_odometry(text.as_bytes(), p()).unwrap();
        assert_eq!(
            rows,
            vec![
                OdometryRow {
                    t: 1248444187.156,
                    v: 0.086,
                    omega: -0.398
                },
                OdometryRow {
                    t: 1248444187.186,
                    v: 0.1,
                    omega: 0.0
                },
            ]
        );
        assert_eq!(
            rows[0].control(),
            Control {
                v: 0.086,
                omega: -0.398
            }
        );
    }

    #[test]
    fn measurements_as_in_the_files() {
        let text = format!("{HEADER}1248444189.599 \t  14 \t  3.787 \t -0.257 \r\n");
        let rows = parse_measurements(text.as_bytes(), p()).unwrap();
        assert_eq!(
            rows,
            vec![RawMeasurementRow {
                t: 1248444189.599,
                barcode: 14,
                range: 3.787,
                bearing: -0.257
            }]
        );
    }

    #[test]
    fn measurement_barcode_must_be_an_integer_and_range_non_negative() {
        let e = parse_measurements(format!("{HEADER}1.0 \t 14.5 \t 1 \t 0\r\n").as_bytes(), p())
            .unwrap_err();
        assert!(
            matches!(&e, DatasetError::Malformed { line: 5, reason, .. } if reason.contains("'14.5'")),
            "{e}"
        );
        let e = parse_measurements(format!("{HEADER}1.0 \t 14 \t -1 \t 0\r\n").as_bytes(), p())
            .unwrap_err();
        assert!(
            matches!(&e, DatasetError::Malformed { line: 5, reason, .. } if reason.contains("negative")),
            "{e}"
        );
    }

    #[test]
    fn groundtruth_as_in_the_files() {
        let text =
            format!("{HEADER}1248444175.103 \t 1.41277290 \t -3.89107760 \t 2.26960000 \r\n");
        let rows = parse_groundtruth(text.as_bytes(), p()).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].t, 1248444175.103);
        assert_eq!(
            rows[0].pose,
            Pose2::new(1.41277290, -3.89107760, 2.26960000)
        );
    }

    #[test]
    fn landmarks_as_in_the_files_and_duplicates_rejected() {
        let text = format!(
            "{HEADER}  6 \t 0.58831396 \t -4.28264845 \t 0.00004570 \t 0.00027395 \r\n\
             \x20 7 \t 0.68214396 \t -4.44595833 \t 0.00005198 \t 0.00026762 \r\n"
        );
        let rows = parse_landmarks(text.as_bytes(), p()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            rows[0],
            LandmarkTruth {
                subject: 6,
                x: 0.58831396,
                y: -4.28264845,
                sigma_x: 0.00004570,
                sigma_y: 0.00027395
            }
        );
        let dup = format!("{HEADER}6 0 0 0 0\r\n6 1 1 0 0\r\n");
        let e = parse_landmarks(dup.as_bytes(), p()).unwrap_err();
        assert!(
            matches!(&e, DatasetError::Malformed { line: 6, reason, .. } if reason.contains("line 5")),
            "{e}"
        );
    }

    #[test]
    fn barcodes_as_in_the_files_and_duplicates_rejected() {
        let text = format!("{HEADER}  1 \t   5 \r\n  6 \t  63 \r\n");
        let map = parse_barcodes(text.as_bytes(), p()).unwrap();
        assert_eq!(map.len(), 2);
        assert_eq!(map.subject(5), Some(1));
        assert_eq!(map.subject(63), Some(6));
        assert_eq!(map.subject(43), None);
        assert_eq!(map.iter().collect::<Vec<_>>(), vec![(5, 1), (63, 6)]);
        for dup in ["1 5\n2 5\n", "1 5\n1 6\n"] {
            let e = parse_barcodes(dup.as_bytes(), p()).unwrap_err();
            assert!(matches!(e, DatasetError::Malformed { line: 2, .. }), "{e}");
        }
    }

    fn tiny() -> (BarcodeMap, Vec<OdometryRow>, Vec<RawMeasurementRow>) {
        let barcodes = parse_barcodes("1 5\n6 63\n7 81\n".as_bytes(), p()).unwrap();
        let odo = |t, v, omega| OdometryRow { t, v, omega };
        let m = |t, barcode| RawMeasurementRow {
            t,
            barcode,
            range: 1.0,
            bearing: 0.0,
        };
        (
            barcodes,
            vec![odo(1.0, 0.1, 0.0), odo(2.0, 0.2, 0.1), odo(2.0, 0.3, 0.1)],
            vec![m(0.5, 63), m(1.0, 63), m(1.5, 5), m(1.5, 81), m(3.0, 43)],
        )
    }

    #[test]
    fn from_parts_maps_barcodes_and_counts_every_drop() {
        let (barcodes, odometry, raw) = tiny();
        let r = MrclamRobot::from_parts(1, odometry, raw, &barcodes, vec![], vec![]);
        assert_eq!(
            r.dropped,
            DropCounts {
                robot_sightings: 1,
                unknown_barcodes: 1,
                before_first_odometry: 1,
                superseded_odometry: 1,
            }
        );
        assert_eq!(r.dropped.measurements_dropped(), 3);
        let kept: Vec<(f64, u32)> = r.measurements.iter().map(|m| (m.t, m.subject)).collect();
        assert_eq!(kept, vec![(1.0, 6), (1.5, 7)]);
        assert_eq!(r.first_odometry_time(), Some(1.0));
        assert_eq!(r.start_pose(), None);
    }

    #[test]
    fn from_parts_sorts_stably() {
        let (barcodes, mut odometry, raw) = tiny();
        odometry.reverse();
        let r = MrclamRobot::from_parts(1, odometry, raw, &barcodes, vec![], vec![]);
        let ts: Vec<(f64, f64)> = r.odometry.iter().map(|o| (o.t, o.v)).collect();
        // Stable: of the two rows at t = 2, the one first in the input stays first.
        assert_eq!(ts, vec![(1.0, 0.1), (2.0, 0.3), (2.0, 0.2)]);
    }

    #[test]
    fn unknown_robot_is_an_error() {
        for k in [0, 6, 255] {
            let e = Mrclam::load(Path::new("."), k).unwrap_err();
            assert!(matches!(e, DatasetError::UnknownRobot(r) if r == k), "{e}");
        }
    }
}
