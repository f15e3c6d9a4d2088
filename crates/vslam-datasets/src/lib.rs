//! Real data for vslam: a loader for the UTIAS MRCLAM dataset and its [`MrclamSource`]
//! (a [`vslam_map::StepSource`], with the odometry corrections a data set needs named as
//! options: [`OdometryCorrection`]), and the TUM trajectory format.
//!
//! The MRCLAM files are read as they are (CRLF line endings, tabs, trailing spaces, `#`
//! header lines). Every parser is a pure function over an [`std::io::BufRead`] (a
//! `&[u8]` works), so a malformed line is an error naming the file and the line, never
//! a panic. [`Mrclam::load`] reads one robot's files from a dataset directory; the
//! result's [`MrclamRobot::steps`] merges odometry and landmark sightings into filter
//! steps in time order, and its [`GroundTruth`] interpolates the true pose to any time
//! where the truth exists.
//!
//! # Limits
//! Every reader enforces three limits where its input enters, each far above what a real
//! data set meets, so that a wrong or hostile file (one endless line such as `/dev/zero`,
//! a huge file, an image header claiming gigapixels) is refused with an error naming the
//! file (and line) and the limit, before the reader allocates for it:
//! - [`MAX_LINE_BYTES`] = 64 KiB per line (a data line here is under 200 bytes):
//!   [`DatasetError::LineTooLong`], raised after at most that much of the line is read;
//! - [`MAX_TEXT_FILE_BYTES`] = 1 GiB per text file (MRCLAM's largest is tens of MB):
//!   [`DatasetError::FileTooLarge`], from a regular file's size before reading it, or
//!   once that much has been read from a stream or device;
//! - [`MAX_IMAGE_PIXELS`] = 2²⁸ pixels (16384 × 16384; a KITTI image is 1241 × 376):
//!   [`DatasetError::ImageTooLarge`] or a refused `camera.toml`, from the header; every
//!   later image must have the sequence's size, checked from its header before decoding.
//!
//! A directory where a file is expected is [`DatasetError::IsADirectory`], a file where
//! a dataset directory is expected [`DatasetError::NotADirectory`].
//!
//! Dataset reference (cite it wherever results on it are shown): K. Y. K. Leung,
//! Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS Multi-Robot Cooperative
//! Localization and Mapping Dataset", IJRR 30(8):969–974, 2011.
//!
//! # Example
//! ```
//! use std::path::Path;
//! use vslam_datasets::*;
//!
//! // Small excerpts in the files' own layout (header lines, tabs, CRLF).
//! let odometry = "# Time [s]  v [m/s]  w [rad/s]\r\n\
//!                 10.00 \t 0.1 \t 0.0 \r\n10.50 \t 0.2 \t 0.5 \r\n11.00 \t 0.0 \t 0.0 \r\n";
//! let measurements = "# Time [s]  Subject #  range [m]  bearing [rad]\r\n\
//!                     10.25 \t 63 \t 2.0 \t 0.1 \r\n10.25 \t 5 \t 3.0 \t 0.2 \r\n\
//!                     10.50 \t 43 \t 1.0 \t 0.0 \r\n";
//! let barcodes = "# Subject #  Barcode #\r\n  1 \t 5 \r\n  6 \t 63 \r\n";
//! let truth = "# Time [s]  x [m]  y [m]  orientation [rad]\r\n\
//!              9.90 \t 0.0 \t 0.0 \t 0.0 \r\n10.10 \t 0.02 \t 0.0 \t 0.0 \r\n";
//! let landmarks = "# Subject #  x  y  sx  sy\r\n  6 \t 2.0 \t 0.2 \t 0.0001 \t 0.0002 \r\n";
//!
//! let f = Path::new("excerpt.dat");
//! let robot = MrclamRobot::from_parts(
//!     1,
//!     parse_odometry(odometry.as_bytes(), f)?,
//!     parse_measurements(measurements.as_bytes(), f)?,
//!     &parse_barcodes(barcodes.as_bytes(), f)?,
//!     parse_groundtruth(truth.as_bytes(), f)?,
//!     parse_landmarks(landmarks.as_bytes(), f)?,
//! );
//! // Barcode 5 is robot 1, barcode 43 is in no row of Barcodes.dat: both dropped.
//! assert_eq!(robot.measurements.len(), 1);
//! assert_eq!(robot.measurements[0].subject, 6);
//! assert_eq!((robot.dropped.robot_sightings, robot.dropped.unknown_barcodes), (1, 1));
//!
//! // Steps at 10.0, 10.25 (the sighting), 10.5, 11.0; each odometry row integrated over
//! // its own interval, split at the sighting.
//! let steps = robot.steps();
//! let dts: Vec<f64> = steps.iter().map(|s| s.dt).collect();
//! assert_eq!(dts, [0.0, 0.25, 0.25, 0.5]);
//! assert_eq!(steps[1].measurements.len(), 1);
//! assert_eq!(steps[3].control, Control { v: 0.2, omega: 0.5 });
//!
//! // The true start pose, interpolated at the first odometry time.
//! let start = robot.start_pose().unwrap();
//! assert!((start.x - 0.01).abs() < 1e-12);
//! assert_eq!(robot.groundtruth.interpolate(10.5), None); // after the truth ends
//!
//! // A TUM file of the start pose, read back to full precision.
//! let mut tum = Vec::new();
//! write_tum(&mut tum, &[TumPose::from_pose2(10.0, &start)])?;
//! assert_eq!(read_tum(tum.as_slice())?[0].to_pose2(), start);
//! # Ok::<(), DatasetError>(())
//! ```

mod error;
mod groundtruth;
mod image_folder;
mod kitti;
mod kitti_source;
mod limits;
mod mrclam;
mod parse;
mod source;
mod steps;
mod tum;

pub use error::DatasetError;
pub use groundtruth::{Associated, GroundTruth};
pub use image_folder::{
    FolderCamera, FolderFrame, ImageFolder, ImageFolderSource, OdometrySample, SkippedFrame,
};
pub use kitti::{
    KITTI_CAMERA_HEIGHT, KITTI_DT, KittiCalibration, KittiCameraOptions, KittiControlForm,
    KittiOdometryNoise, KittiSequence, ROTATION_TOLERANCE, add_odometry_noise, kitti_camera,
    parse_calibration, parse_poses, planar_pose, truth_controls, world_from_kitti,
    world_from_kitti_rotation,
};
pub use kitti_source::{
    KittiFrameRecord, KittiObservation, KittiReport, KittiSource, KittiSourceOptions,
    MATCH_TOLERANCE_PX, MIN_BASELINE_M, TriangulationRefusal, front_end_report, reproject,
    triangulate,
};
pub use limits::{MAX_IMAGE_PIXELS, MAX_LINE_BYTES, MAX_TEXT_FILE_BYTES};
pub use mrclam::{
    BarcodeMap, Control, DropCounts, GroundTruthRow, LandmarkTruth, MeasurementRow, Mrclam,
    MrclamRobot, OdometryRow, ROBOT_SUBJECTS, RawMeasurementRow, parse_barcodes, parse_groundtruth,
    parse_landmarks, parse_measurements, parse_odometry,
};
pub use source::{MrclamSource, OdometryCorrection};
pub use steps::Step;
pub use tum::{TUM_HEADER, TumPose, read_tum, read_tum_file, write_tum, write_tum_file};
