//! Bad input where it enters: the resource limits (line length, file size, image pixels)
//! and the MRCLAM loader's answer to each kind of broken file, every error asserted by
//! its variant and by a message that names the file (and line).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use image::{GrayImage, Luma};
use vslam_datasets::*;
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::{MapError, PredictedObservation, Predictor, StepSource};
use vslam_vision::FrontEndOptions;

const HEADER: &str = "# Time [s]    Subject #    range [m]    bearing [rad]\r\n";

fn mini() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mini")
}

/// A fresh directory under the temporary directory, unique to this process and `name`.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vslam-limits-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A copy of the fixture dataset's robot 1 (which loads), in a fresh directory.
fn robot1_copy(name: &str) -> PathBuf {
    let dir = temp_dir(name);
    for f in [
        "Barcodes.dat",
        "Landmark_Groundtruth.dat",
        "Robot1_Odometry.dat",
        "Robot1_Measurement.dat",
        "Robot1_Groundtruth.dat",
    ] {
        std::fs::copy(mini().join(f), dir.join(f)).unwrap();
    }
    assert!(Mrclam::load(&dir, 1).is_ok());
    dir
}

/// Robot 1 of a copy of the fixture dataset with `file` replaced by `contents`.
fn load_with(
    name: &str,
    file: &str,
    contents: &[u8],
) -> (Result<MrclamRobot, DatasetError>, PathBuf) {
    let dir = robot1_copy(name);
    let path = dir.join(file);
    std::fs::write(&path, contents).unwrap();
    let result = Mrclam::load(&dir, 1);
    let _ = std::fs::remove_dir_all(&dir);
    (result, path)
}

fn names(e: &DatasetError, path: &Path, line: Option<usize>) {
    let msg = e.to_string();
    let want = match line {
        Some(l) => format!("{}:{l}:", path.display()),
        None => path.display().to_string(),
    };
    assert!(msg.contains(&want), "{msg:?} does not name {want:?}");
}

/// Linux always has /dev/zero (and the symlink call is Unix's).
#[cfg(target_os = "linux")]
#[test]
fn dev_zero_as_the_measurement_file_is_refused_quickly_after_the_line_limit() {
    let zero = Path::new("/dev/zero");
    let dir = robot1_copy("dev-zero");
    let path = dir.join("Robot1_Measurement.dat");
    std::fs::remove_file(&path).unwrap();
    std::os::unix::fs::symlink(zero, &path).unwrap();
    let start = Instant::now();
    let e = Mrclam::load(&dir, 1).unwrap_err();
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "{:?}",
        start.elapsed()
    );
    assert!(
        matches!(&e, DatasetError::LineTooLong { file, line: 1, limit }
            if *file == path && *limit == MAX_LINE_BYTES),
        "{e:?}"
    );
    names(&e, &path, Some(1));
    assert!(e.to_string().contains(&MAX_LINE_BYTES.to_string()), "{e}");
    // The public parser over the device itself, too.
    let reader = std::io::BufReader::new(std::fs::File::open(zero).unwrap());
    let e = parse_measurements(reader, zero).unwrap_err();
    assert!(
        matches!(e, DatasetError::LineTooLong { line: 1, .. }),
        "{e:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_over_long_line_is_refused_naming_file_line_and_limit() {
    let long = "1".repeat(MAX_LINE_BYTES + 1);
    let text = format!("{HEADER}1.0 \t 14 \t 1 \t 0\r\n{long}\r\n2.0 \t 14 \t 1 \t 0\r\n");
    let (result, path) = load_with("long-line", "Robot1_Measurement.dat", text.as_bytes());
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::LineTooLong { file, line: 3, limit }
            if *file == path && *limit == MAX_LINE_BYTES),
        "{e:?}"
    );
    names(&e, &path, Some(3));
    assert!(e.to_string().contains("65536"), "{e}");
}

#[test]
fn a_line_of_exactly_the_limit_is_read() {
    // A comment line of MAX_LINE_BYTES bytes (CRLF not counted), then a data line.
    let comment = format!("#{}", "x".repeat(MAX_LINE_BYTES - 1));
    let text = format!("{comment}\r\n1.0 \t 63 \t 1 \t 0\r\n");
    let rows = parse_measurements(text.as_bytes(), Path::new("m.dat")).unwrap();
    assert_eq!(rows.len(), 1);
    let e = parse_measurements(format!("{comment}x\n").as_bytes(), Path::new("m.dat")).unwrap_err();
    assert!(
        matches!(e, DatasetError::LineTooLong { line: 1, .. }),
        "{e:?}"
    );
}

#[test]
fn a_file_over_the_size_limit_is_refused_from_its_size_before_reading() {
    let dir = robot1_copy("huge");
    let path = dir.join("Robot1_Groundtruth.dat");
    // A sparse file: its size is over the limit, its blocks are not written.
    let file = std::fs::File::create(&path).unwrap();
    file.set_len(MAX_TEXT_FILE_BYTES + 1).unwrap();
    drop(file);
    let start = Instant::now();
    let e = Mrclam::load(&dir, 1).unwrap_err();
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    assert!(
        matches!(&e, DatasetError::FileTooLarge { path: p, limit }
            if *p == path && *limit == MAX_TEXT_FILE_BYTES),
        "{e:?}"
    );
    names(&e, &path, None);
    assert!(
        e.to_string().contains(&MAX_TEXT_FILE_BYTES.to_string()),
        "{e}"
    );
    // A TUM file too.
    let e = read_tum_file(&path).unwrap_err();
    assert!(matches!(e, DatasetError::FileTooLarge { .. }), "{e:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_directory_where_a_file_is_expected_is_named() {
    let dir = robot1_copy("dir-as-file");
    let path = dir.join("Robot1_Measurement.dat");
    std::fs::remove_file(&path).unwrap();
    std::fs::create_dir(&path).unwrap();
    let e = Mrclam::load(&dir, 1).unwrap_err();
    assert!(
        matches!(&e, DatasetError::IsADirectory { path: p } if *p == path),
        "{e:?}"
    );
    names(&e, &path, None);
    assert!(e.to_string().contains("is a directory"), "{e}");
    let e = read_tum_file(&path).unwrap_err();
    assert!(
        matches!(&e, DatasetError::IsADirectory { path: p } if *p == path),
        "{e:?}"
    );
    // And a file where the dataset directory is expected.
    let file = dir.join("Barcodes.dat");
    let e = Mrclam::load(&file, 1).unwrap_err();
    assert!(
        matches!(&e, DatasetError::NotADirectory { path: p } if *p == file),
        "{e:?}"
    );
    names(&e, &file, None);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_file_is_named() {
    let dir = robot1_copy("missing");
    let path = dir.join("Robot1_Measurement.dat");
    std::fs::remove_file(&path).unwrap();
    let e = Mrclam::load(&dir, 1).unwrap_err();
    assert!(
        matches!(&e, DatasetError::MissingFile { path: p } if *p == path),
        "{e:?}"
    );
    names(&e, &path, None);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_nan_reading_is_refused_with_its_line() {
    for (bad, column) in [("nan", "range"), ("NaN", "bearing")] {
        let row = if column == "range" {
            format!("1.5 \t 63 \t {bad} \t 0.1\r\n")
        } else {
            format!("1.5 \t 63 \t 1.0 \t {bad}\r\n")
        };
        let text = format!("{HEADER}1.0 \t 63 \t 1 \t 0\r\n{row}");
        let (result, path) = load_with("nan", "Robot1_Measurement.dat", text.as_bytes());
        let e = result.unwrap_err();
        assert!(
            matches!(&e, DatasetError::Malformed { file, line: 3, reason }
                if *file == path && reason.contains(column) && reason.contains("not finite")),
            "{e:?}"
        );
        names(&e, &path, Some(3));
    }
}

#[test]
fn a_non_numeric_field_is_refused_with_its_line_and_token() {
    let text = format!("{HEADER}1.0 \t 63 \t 1 \t 0\r\n1.5 \t 63 \t 1,5 \t 0\r\n");
    let (result, path) = load_with("non-numeric", "Robot1_Measurement.dat", text.as_bytes());
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 3, reason }
            if *file == path && reason.contains("'1,5'")),
        "{e:?}"
    );
    names(&e, &path, Some(3));
}

#[test]
fn backwards_time_is_refused_and_repeated_time_is_read() {
    let text = format!(
        "{HEADER}100.0 \t 63 \t 1 \t 0\r\n101.0 \t 63 \t 1 \t 0\r\n100.5 \t 63 \t 1 \t 0\r\n"
    );
    let (result, path) = load_with("backwards", "Robot1_Measurement.dat", text.as_bytes());
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::NonMonotonicTime { file, line: 4, t, previous }
            if *file == path && *t == 100.5 && *previous == 101.0),
        "{e:?}"
    );
    names(&e, &path, Some(4));
    // Equal stamps are the files' own (several sightings in one camera frame; odometry
    // rows superseded by the next at the same time, counted): read, not refused.
    let text = format!("{HEADER}100.25 \t 63 \t 1 \t 0\r\n100.25 \t 63 \t 1 \t 0\r\n");
    let (result, _) = load_with("repeated", "Robot1_Measurement.dat", text.as_bytes());
    let r = result.unwrap();
    assert_eq!(r.measurements.len(), 2);
    assert_eq!(r.measurements[0].t, r.measurements[1].t);
    let odometry = "# t v w\r\n100.0 0.1 0\r\n100.0 0.2 0\r\n101.0 0.1 0\r\n";
    let (result, path) = load_with(
        "repeated-odometry",
        "Robot1_Odometry.dat",
        odometry.as_bytes(),
    );
    let r = result.unwrap();
    assert_eq!(r.dropped.superseded_odometry, 1, "{path:?}");
    let odometry = "# t v w\r\n100.0 0.1 0\r\n99.0 0.2 0\r\n";
    let (result, path) = load_with(
        "backwards-odometry",
        "Robot1_Odometry.dat",
        odometry.as_bytes(),
    );
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::NonMonotonicTime { file, line: 3, .. } if *file == path),
        "{e:?}"
    );
}

#[test]
fn extra_and_missing_columns_are_refused_with_the_count() {
    let text = format!("{HEADER}1.0 \t 63 \t 1 \t 0 \t 7\r\n");
    let (result, path) = load_with("extra", "Robot1_Measurement.dat", text.as_bytes());
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 2, reason }
            if *file == path && reason.contains("expected 4 columns") && reason.contains("found 5")),
        "{e:?}"
    );
    names(&e, &path, Some(2));
    // A truncated file: its last line cut in the middle, without a line ending.
    let text = format!("{HEADER}1.0 \t 63 \t 1 \t 0\r\n1.5 \t 6");
    let (result, path) = load_with("truncated", "Robot1_Measurement.dat", text.as_bytes());
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 3, reason }
            if *file == path && reason.contains("found 2")),
        "{e:?}"
    );
    names(&e, &path, Some(3));
}

#[test]
fn empty_files_are_refused_where_rows_are_needed() {
    for file in [
        "Barcodes.dat",
        "Landmark_Groundtruth.dat",
        "Robot1_Odometry.dat",
        "Robot1_Groundtruth.dat",
    ] {
        for contents in [&b""[..], b"# header only\r\n\r\n"] {
            let (result, path) = load_with("empty", file, contents);
            let e = result.unwrap_err();
            assert!(
                matches!(&e, DatasetError::Empty { file } if *file == path),
                "{e:?}"
            );
            names(&e, &path, None);
        }
    }
    // A robot that saw nothing has a valid, empty measurement file.
    let (result, _) = load_with("empty-measurements", "Robot1_Measurement.dat", b"");
    assert!(result.unwrap().measurements.is_empty());
}

#[test]
fn invalid_utf8_is_refused_with_its_line() {
    let mut bytes = format!("{HEADER}1.0 \t 63 \t 1 \t 0\r\n").into_bytes();
    bytes.extend_from_slice(b"1.5 \t 63 \t \xff \t 0\r\n");
    let (result, path) = load_with("utf8", "Robot1_Measurement.dat", &bytes);
    let e = result.unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, line: 3, .. } if *file == path),
        "{e:?}"
    );
}

/// A PNG file of only a header claiming `width` × `height` 8-bit gray pixels (an empty
/// IDAT, then IEND): decodable up to its size, not beyond.
fn png_header_only(width: u32, height: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0xedb8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&u32::try_from(data.len()).unwrap().to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]); // 8-bit, gray, deflate, adaptive, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &[]);
    chunk(&mut out, b"IEND", &[]);
    out
}

const CALIB: &str = "7.0e+02 0 3.0e+01 0 0 7.0e+02 2.0e+01 0 0 0 1 0\n";

/// A KITTI sequence of one frame per entry of `images` (the PNG bytes of each), moving
/// 1 m forward per frame.
fn kitti_dir(name: &str, images: &[Vec<u8>]) -> PathBuf {
    let dir = temp_dir(name);
    std::fs::create_dir(dir.join("image_l")).unwrap();
    std::fs::write(dir.join("calib.txt"), CALIB).unwrap();
    let poses: Vec<String> = (0..images.len())
        .map(|k| format!("1 0 0 0 0 1 0 0 0 0 1 {k}"))
        .collect();
    std::fs::write(dir.join("poses.txt"), poses.join("\n")).unwrap();
    for (k, png) in images.iter().enumerate() {
        std::fs::write(dir.join("image_l").join(format!("{k:06}.png")), png).unwrap();
    }
    dir
}

fn png(width: u32, height: u32) -> Vec<u8> {
    let img = GrayImage::from_fn(width, height, |x, y| Luma([((x * 7 + y * 13) % 251) as u8]));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn an_image_header_over_the_pixel_limit_is_refused_before_decoding() {
    let dir = kitti_dir("huge-image", &[png_header_only(65_535, 65_535)]);
    let first = dir.join("image_l/000000.png");
    let start = Instant::now();
    let e = KittiSequence::load(&dir).unwrap_err();
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    assert!(
        matches!(&e, DatasetError::ImageTooLarge { path, width: 65_535, height: 65_535, limit }
            if *path == first && *limit == MAX_IMAGE_PIXELS),
        "{e:?}"
    );
    names(&e, &first, None);
    assert!(e.to_string().contains(&MAX_IMAGE_PIXELS.to_string()), "{e}");
    // Just within the limit: the size is read.
    let _ = std::fs::remove_dir_all(&dir);
    let dir = kitti_dir("limit-image", &[png_header_only(16_384, 16_384)]);
    let s = KittiSequence::load(&dir).unwrap();
    assert_eq!(
        (s.image_size().width, s.image_size().height),
        (16_384, 16_384)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

struct Nothing;

impl Predictor<PanTilt, 2> for Nothing {
    fn predict(&self, _: &PanTilt) -> Result<Vec<PredictedObservation<2>>, MapError> {
        Ok(Vec::new())
    }

    fn pose(&self) -> Result<Pose2, MapError> {
        Ok(Pose2::identity())
    }
}

#[test]
fn a_later_image_claiming_another_size_is_refused_from_its_header() {
    // Frame 1's header claims 60000 × 60000 pixels (3.6 GB): refused as the wrong size
    // from the header, never decoded.
    let dir = kitti_dir(
        "later-image",
        &[png(40, 30), png_header_only(60_000, 60_000)],
    );
    let sequence = KittiSequence::load(&dir).unwrap();
    let mut source = KittiSource::new(
        sequence,
        &KittiSourceOptions::default(),
        FrontEndOptions::default(),
    )
    .unwrap();
    let mut step = source.next_step(None).unwrap().unwrap();
    source.measure(&mut step, &Nothing).unwrap();
    let e = source.next_step(None).unwrap_err();
    let second = dir.join("image_l/000001.png");
    assert!(
        matches!(&e, DatasetError::WrongImageSize { path, expected: (40, 30), found: (60_000, 60_000) }
            if *path == second),
        "{e:?}"
    );
    names(&e, &second, None);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_image_directory_where_an_image_is_expected_is_named() {
    let dir = kitti_dir("image-dir", &[png(40, 30)]);
    let first = dir.join("image_l/000000.png");
    std::fs::remove_file(&first).unwrap();
    std::fs::create_dir(&first).unwrap();
    let e = KittiSequence::load(&dir).unwrap_err();
    assert!(
        matches!(&e, DatasetError::IsADirectory { path } if *path == first),
        "{e:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const CAMERA: &str = "alpha_u = 500.0\nalpha_v = 500.0\nu0 = 20.0\nv0 = 15.0\n\
                      width = 40\nheight = 30\nsigma_px = 1.0\n";

fn image_folder(name: &str, camera: &str, image: &[u8]) -> PathBuf {
    let dir = temp_dir(name);
    std::fs::write(dir.join("camera.toml"), camera).unwrap();
    std::fs::write(dir.join("frames.txt"), "0.0 a.png 0 0\n").unwrap();
    std::fs::write(dir.join("odometry.txt"), "0.0 0 0\n").unwrap();
    std::fs::write(dir.join("a.png"), image).unwrap();
    dir
}

#[test]
fn an_image_folder_camera_over_the_pixel_limit_is_refused_naming_the_keys() {
    let camera = CAMERA.replace("width = 40\nheight = 30", "width = 100000\nheight = 100000");
    let dir = image_folder("folder-huge", &camera, &png(40, 30));
    let path = dir.join("camera.toml");
    let e = ImageFolder::load(&dir).unwrap_err();
    assert!(
        matches!(&e, DatasetError::Malformed { file, reason, .. }
            if *file == path && reason.contains("width × height")
                && reason.contains(&MAX_IMAGE_PIXELS.to_string())),
        "{e:?}"
    );
    names(&e, &path, None);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_image_folder_bounds_its_camera_file_and_refuses_an_oversized_image_unread() {
    // camera.toml of one endless line.
    let long = format!("# {}\n{CAMERA}", "x".repeat(MAX_LINE_BYTES));
    let dir = image_folder("folder-long", &long, &png(40, 30));
    let path = dir.join("camera.toml");
    let e = ImageFolder::load(&dir).unwrap_err();
    assert!(
        matches!(&e, DatasetError::LineTooLong { file, line: 1, .. } if *file == path),
        "{e:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);

    // An image whose header claims 60000 × 60000: skipped (or refused) from its header.
    let dir = image_folder("folder-image", CAMERA, &png_header_only(60_000, 60_000));
    let folder = ImageFolder::load(&dir).unwrap();
    let mut source =
        ImageFolderSource::new(folder.clone(), FrontEndOptions::default(), true).unwrap();
    let start = Instant::now();
    assert!(source.next_step(None).unwrap().is_some());
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(source.skipped().len(), 1);
    assert!(
        source.skipped()[0].reason.contains("60000"),
        "{:?}",
        source.skipped()
    );
    let mut source = ImageFolderSource::new(folder, FrontEndOptions::default(), false).unwrap();
    let e = source.next_step(None).unwrap_err();
    let image = dir.join("a.png");
    assert!(
        matches!(&e, DatasetError::Vision(vslam_vision::VisionError::WrongSize { path, found, .. })
            if *path == image && (found.width, found.height) == (60_000, 60_000)),
        "{e:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
