//! The TUM RGB-D trajectory format: one pose per line,
//! `timestamp tx ty tz qx qy qz qw`, `#` comment lines; what trajectory-evaluation tools
//! (evo, the TUM benchmark scripts) read.

use std::io::{BufRead, Write};
use std::path::Path;

use vslam_geometry::{Pose2, wrap_angle};

use crate::DatasetError;
use crate::parse::{open, parse_rows, stream_path};

/// The header line [`write_tum`] writes first.
pub const TUM_HEADER: &str = "# timestamp tx ty tz qx qy qz qw";

/// One pose of a TUM trajectory: time, translation, and orientation as a unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TumPose {
    /// Time stamp \[s\].
    pub t: f64,
    /// Translation (tx, ty, tz) \[m\].
    pub translation: [f64; 3],
    /// Orientation (qx, qy, qz, qw), in the file's column order.
    pub quaternion: [f64; 4],
}

impl TumPose {
    /// The planar pose (x, y, θ) at time `t` as a 3-D pose: z = 0, a rotation by θ about
    /// z, i.e. q = (0, 0, sin θ/2, cos θ/2).
    pub fn from_pose2(t: f64, pose: &Pose2) -> Self {
        let (s, c) = (0.5 * pose.theta).sin_cos();
        Self {
            t,
            translation: [pose.x, pose.y, 0.0],
            quaternion: [0.0, 0.0, s, c],
        }
    }

    /// The planar part: (tx, ty) and the yaw of the quaternion,
    /// θ = atan2(2(qw qz + qx qy), 1 − 2(qy² + qz²)) (the scale of q does not matter),
    /// wrapped to (−π, π]. Roll, pitch and tz are discarded.
    pub fn to_pose2(&self) -> Pose2 {
        let [mut qx, mut qy, mut qz, mut qw] = self.quaternion;
        let mut n2 = qx * qx + qy * qy + qz * qz + qw * qw;
        if !(n2 > 1e-300 && n2 < 1e300) {
            // Scaled by its largest component: the yaw does not depend on the norm, and
            // unscaled a quaternion of 1e200 overflowed to a NaN heading (1e-170
            // underflowed to 0 instead of π/2). An all-zero quaternion is refused by the
            // reader; ordinary quaternions keep their bits.
            let scale = self
                .quaternion
                .iter()
                .fold(0.0f64, |m, c| m.max(c.abs()))
                .max(f64::MIN_POSITIVE);
            [qx, qy, qz, qw] = self.quaternion.map(|c| c / scale);
            n2 = qx * qx + qy * qy + qz * qz + qw * qw;
        }
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(n2 - 2.0 * (qy * qy + qz * qz));
        Pose2::new(self.translation[0], self.translation[1], wrap_angle(yaw))
    }

    fn values(&self) -> [f64; 8] {
        let [tx, ty, tz] = self.translation;
        let [qx, qy, qz, qw] = self.quaternion;
        [self.t, tx, ty, tz, qx, qy, qz, qw]
    }
}

/// Writes `poses` in TUM format: the [`TUM_HEADER`] line, then one line per pose with
/// every value in the shortest form that reads back to the same `f64` (full precision).
///
/// A pose with a NaN or infinite value is refused ([`DatasetError::NonFinitePose`])
/// before anything is written, so the file reads back.
pub fn write_tum(writer: impl Write, poses: &[TumPose]) -> Result<(), DatasetError> {
    write_tum_named(writer, poses, &stream_path())
}

/// [`write_tum`] to a new file at `path` (replacing it).
pub fn write_tum_file(path: &Path, poses: &[TumPose]) -> Result<(), DatasetError> {
    let file = std::fs::File::create(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    write_tum_named(std::io::BufWriter::new(file), poses, path)
}

fn write_tum_named(
    mut writer: impl Write,
    poses: &[TumPose],
    path: &Path,
) -> Result<(), DatasetError> {
    if let Some(index) = poses
        .iter()
        .position(|p| p.values().iter().any(|v| !v.is_finite()))
    {
        return Err(DatasetError::NonFinitePose { index });
    }
    let io = |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    };
    writeln!(writer, "{TUM_HEADER}").map_err(io)?;
    for p in poses {
        let [t, tx, ty, tz, qx, qy, qz, qw] = p.values();
        writeln!(writer, "{t} {tx} {ty} {tz} {qx} {qy} {qz} {qw}").map_err(io)?;
    }
    writer.flush().map_err(io)
}

/// Reads a TUM trajectory: skips `#` comments and blank lines (CRLF, tabs and repeated
/// spaces are fine); a line without exactly 8 numbers, a NaN/infinite value or an
/// all-zero quaternion is [`DatasetError::Malformed`] with its line number (the file is
/// named `<stream>`). Time stamps need not be sorted.
pub fn read_tum(reader: impl BufRead) -> Result<Vec<TumPose>, DatasetError> {
    read_tum_named(reader, &stream_path())
}

/// [`read_tum`] from the file at `path` (errors name it).
pub fn read_tum_file(path: &Path) -> Result<Vec<TumPose>, DatasetError> {
    read_tum_named(open(path)?, path)
}

fn read_tum_named(reader: impl BufRead, path: &Path) -> Result<Vec<TumPose>, DatasetError> {
    parse_rows(
        reader,
        path,
        &["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"],
        false,
        |f| {
            let quaternion = [f.f64(4)?, f.f64(5)?, f.f64(6)?, f.f64(7)?];
            if quaternion.iter().all(|q| *q == 0.0) {
                return Err(f.malformed("quaternion is zero"));
            }
            Ok(TumPose {
                t: f.f64(0)?,
                translation: [f.f64(1)?, f.f64(2)?, f.f64(3)?],
                quaternion,
            })
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn round_trip(poses: &[TumPose]) -> Vec<TumPose> {
        let mut buf = Vec::new();
        write_tum(&mut buf, poses).unwrap();
        read_tum(buf.as_slice()).unwrap()
    }

    /// The fuzzer's reproducer (fuzz/artifacts-found/tum/huge-quaternion.tum): a
    /// quaternion of 1e200 gave a NaN heading, one of 1e-170 a heading of 0.
    #[test]
    fn huge_and_tiny_quaternions_give_their_heading() {
        for c in [1e200, 1e-170, 1e308, 5e-324] {
            let poses = read_tum(format!("0 0 0 0 0 0 {c:e} {c:e}\n").as_bytes()).unwrap();
            let yaw = poses[0].to_pose2().theta;
            assert!((yaw - PI / 2.0).abs() < 1e-12, "{c:e}: yaw {yaw}");
        }
    }

    #[test]
    fn writes_one_line_per_pose_after_the_header() {
        let poses = [
            TumPose::from_pose2(1248444187.156, &Pose2::new(1.5, -2.0, 0.0)),
            TumPose::from_pose2(1248444187.186, &Pose2::new(0.1, 0.2, PI)),
        ];
        let mut buf = Vec::new();
        write_tum(&mut buf, &poses).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[0], TUM_HEADER);
        assert_eq!(lines[1], "1248444187.156 1.5 -2 0 0 0 0 1");
        assert_eq!(lines[2].split(' ').count(), 8);
    }

    #[test]
    fn yaw_quaternion_round_trips_through_pose2() {
        for theta in [0.0, 0.3, -1.2, PI, -PI + 1e-9, 3.0] {
            let p = Pose2::new(1.0, 2.0, theta);
            let q = TumPose::from_pose2(0.0, &p);
            let n: f64 = q.quaternion.iter().map(|v| v * v).sum();
            assert!((n - 1.0).abs() < 1e-15);
            let back = q.to_pose2();
            assert!(vslam_geometry::angle_diff(back.theta, theta).abs() < 1e-12);
            assert_eq!((back.x, back.y), (1.0, 2.0));
        }
        // A non-unit quaternion gives the same yaw.
        let mut q = TumPose::from_pose2(0.0, &Pose2::new(0.0, 0.0, 0.7));
        q.quaternion.iter_mut().for_each(|v| *v *= 3.0);
        assert!((q.to_pose2().theta - 0.7).abs() < 1e-12);
    }

    #[test]
    fn reads_comments_blank_lines_crlf_tabs() {
        let text = "# timestamp tx ty tz qx qy qz qw\r\n\r\n1.0\t2 3 4  0 0 0 1 \r\n# c\n2.5 0 0 0 0 0 1 0\n";
        let poses = read_tum(text.as_bytes()).unwrap();
        assert_eq!(poses.len(), 2);
        assert_eq!(poses[0].translation, [2.0, 3.0, 4.0]);
        assert_eq!(poses[1].t, 2.5);
        assert!((poses[1].to_pose2().theta.abs() - PI).abs() < 1e-12);
    }

    #[test]
    fn malformed_lines_give_their_line_number() {
        let cases = [
            ("# h\n1 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n", 3, "found 7"),
            ("1 0 0 0 0 0 0 1 9\n", 1, "found 9"),
            ("\n\n1 0 0 zero 0 0 0 1\n", 3, "'zero'"),
            ("1 0 0 0 0 0 0 nan\n", 1, "not finite"),
            ("1 0 0 0 0 0 0 0\n", 1, "quaternion is zero"),
        ];
        for (text, want_line, want_reason) in cases {
            match read_tum(text.as_bytes()).unwrap_err() {
                DatasetError::Malformed { line, reason, file } => {
                    assert_eq!(line, want_line, "{text:?}");
                    assert!(reason.contains(want_reason), "{reason}");
                    assert_eq!(file, stream_path());
                }
                other => panic!("unexpected {other:?}"),
            }
        }
    }

    #[test]
    fn non_finite_poses_are_not_written() {
        let mut p = TumPose::from_pose2(0.0, &Pose2::identity());
        let ok = p;
        p.translation[1] = f64::INFINITY;
        let mut buf = Vec::new();
        let e = write_tum(&mut buf, &[ok, p]).unwrap_err();
        assert!(matches!(e, DatasetError::NonFinitePose { index: 1 }), "{e}");
        assert!(buf.is_empty());
    }

    #[test]
    fn files_round_trip_and_missing_files_are_named() {
        let dir = std::env::temp_dir().join(format!("vslam-datasets-tum-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("estimate.tum");
        let poses = [TumPose::from_pose2(0.1, &Pose2::new(1.0 / 3.0, -0.0, 2.0))];
        write_tum_file(&path, &poses).unwrap();
        let back = read_tum_file(&path).unwrap();
        assert_eq!(back, poses);
        assert!(back[0].translation[1].is_sign_negative(), "-0 survives");
        std::fs::remove_dir_all(&dir).unwrap();
        let e = read_tum_file(&path).unwrap_err();
        assert!(
            matches!(&e, DatasetError::MissingFile { path: p } if *p == path),
            "{e}"
        );
    }

    fn finite() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1e3f64..1e3,
            any::<f64>().prop_filter("finite", |v| v.is_finite()),
        ]
    }

    proptest! {
        #[test]
        fn write_then_read_is_bit_exact(
            raw in prop::collection::vec((finite(), finite(), finite(), -10.0f64..10.0), 0..20)
        ) {
            let poses: Vec<TumPose> = raw
                .iter()
                .map(|&(t, x, y, th)| TumPose::from_pose2(t, &Pose2::new(x, y, th)))
                .collect();
            let back = round_trip(&poses);
            prop_assert_eq!(back.len(), poses.len());
            for (a, b) in poses.iter().zip(&back) {
                prop_assert_eq!(a.values().map(f64::to_bits), b.values().map(f64::to_bits));
            }
        }

        #[test]
        fn arbitrary_quaternions_round_trip(
            t in finite(), tr in prop::array::uniform3(finite()),
            q in prop::array::uniform4(-1.0f64..1.0).prop_filter("non-zero", |q| q.iter().any(|v| *v != 0.0))
        ) {
            let p = TumPose { t, translation: tr, quaternion: q };
            let back = round_trip(&[p]);
            prop_assert_eq!(back, vec![p]);
        }

        #[test]
        fn pose2_survives_the_trip(x in -1e4f64..1e4, y in -1e4f64..1e4, th in -PI..PI) {
            let p = Pose2::new(x, y, th);
            let back = round_trip(&[TumPose::from_pose2(0.0, &p)])[0].to_pose2();
            prop_assert_eq!((back.x, back.y), (x, y));
            prop_assert!(vslam_geometry::angle_diff(back.theta, th).abs() < 1e-12);
        }
    }
}
