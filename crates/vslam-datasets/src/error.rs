//! The datasets crate's error type: every variant names the file (and line) it is about.

use std::path::PathBuf;

/// What went wrong while reading a dataset or a trajectory file.
///
/// Line numbers are 1-based and count every physical line of the file, header and blank
/// lines included, so `Malformed { line: 7, .. }` is what an editor shows as line 7.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Reading or writing failed in the operating system.
    #[error("I/O error on {}", path.display())]
    Io {
        /// The file being read or written (`<stream>` for a reader or writer without a
        /// name, as given to [`read_tum`](crate::read_tum) or [`write_tum`](crate::write_tum)).
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file the dataset needs does not exist.
    #[error("missing file {}", path.display())]
    MissingFile {
        /// The path that was looked for.
        path: PathBuf,
    },
    /// A path where a file is expected is a directory.
    #[error("{} is a directory, not a file", path.display())]
    IsADirectory {
        /// The path.
        path: PathBuf,
    },
    /// A path where a dataset directory is expected is not a directory (a file).
    #[error("{} is not a directory", path.display())]
    NotADirectory {
        /// The path.
        path: PathBuf,
    },
    /// A line longer than the limit ([`MAX_LINE_BYTES`](crate::MAX_LINE_BYTES)); the
    /// reader stopped after reading at most the limit of it.
    #[error(
        "{}:{line}: the line is longer than the limit of {limit} bytes (MAX_LINE_BYTES)",
        file.display()
    )]
    LineTooLong {
        /// The file (or stream name) the line is in.
        file: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The limit \[bytes\], the line ending excluded.
        limit: usize,
    },
    /// A text file larger than the limit
    /// ([`MAX_TEXT_FILE_BYTES`](crate::MAX_TEXT_FILE_BYTES)): a regular file refused
    /// from its size, a stream once more than the limit was read from it.
    #[error(
        "{} is larger than the limit of {limit} bytes for a text file (MAX_TEXT_FILE_BYTES)",
        path.display()
    )]
    FileTooLarge {
        /// The file (or stream name).
        path: PathBuf,
        /// The limit \[bytes\].
        limit: u64,
    },
    /// An image whose header claims more pixels than the limit
    /// ([`MAX_IMAGE_PIXELS`](crate::MAX_IMAGE_PIXELS)); nothing of it was decoded.
    #[error(
        "image {} is {width}×{height} pixels, more than the limit of {limit} pixels (MAX_IMAGE_PIXELS)",
        path.display()
    )]
    ImageTooLarge {
        /// The image file.
        path: PathBuf,
        /// Its width \[px\], from the header.
        width: u32,
        /// Its height \[px\], from the header.
        height: u32,
        /// The limit \[pixels\].
        limit: u64,
    },
    /// A robot number outside the dataset's robots (MRCLAM has robots 1–5).
    #[error("unknown robot {0}: MRCLAM has robots 1 to 5")]
    UnknownRobot(u8),
    /// A data line that could not be parsed: wrong column count, a token that is not a
    /// number, a NaN or infinite value, or a value out of its range.
    #[error("{}:{line}: {reason}", file.display())]
    Malformed {
        /// The file (or stream name) the line is in.
        file: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong, quoting the bad token or the column count.
        reason: String,
    },
    /// A time stamp smaller than the one on the line before (the MRCLAM files are
    /// non-decreasing in time; equal stamps are allowed).
    #[error(
        "{}:{line}: time {t} is earlier than the previous data line's time {previous}",
        file.display()
    )]
    NonMonotonicTime {
        /// The file.
        file: PathBuf,
        /// 1-based line number of the offending row.
        line: usize,
        /// Its time stamp \[s\].
        t: f64,
        /// The previous row's time stamp \[s\].
        previous: f64,
    },
    /// A pose to be written holds a NaN or infinite value (it would not read back).
    #[error("pose {index} has a NaN or infinite value")]
    NonFinitePose {
        /// 0-based index of the pose in the slice.
        index: usize,
    },
    /// A file that must hold data rows holds none (only comments or blank lines).
    #[error("{} has no data rows", file.display())]
    Empty {
        /// The file.
        file: PathBuf,
    },
    /// An option of a run is out of range.
    #[error("invalid option {name} = {value}: {reason}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// Ground truth does not cover the first odometry time (raw, or corrected).
    #[error(
        "no ground truth at the first odometry time (raw or delayed): cannot start from the true pose"
    )]
    NoStartPose,
    /// The odometry could not be integrated (a value the unicycle refuses).
    #[error("odometry")]
    Odometry(#[from] vslam_sensors::SensorError),
    /// An image's header could not be read (not a PNG, truncated).
    #[error("cannot read the image {}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// An image of a sequence has another size than the sequence's first image.
    #[error(
        "image {} is {}×{} pixels, but the sequence's first image is {}×{}",
        path.display(), found.0, found.1, expected.0, expected.1
    )]
    WrongImageSize {
        /// The image file.
        path: PathBuf,
        /// The first image's (width, height).
        expected: (u32, u32),
        /// This image's (width, height).
        found: (u32, u32),
    },
    /// The camera model refused a parameter made from the data.
    #[error("camera model")]
    Camera(#[source] vslam_sensors::SensorError),
    /// The image front end refused an image or an option.
    #[error("image front end")]
    Vision(#[from] vslam_vision::VisionError),
    /// The pipeline could not predict the step's measurements.
    #[error("pipeline prediction")]
    Prediction(#[from] vslam_map::MapError),
    /// [`StepSource::measure`](vslam_map::StepSource::measure) was called without a frame
    /// from the step just returned by `next_step`.
    #[error("measure called without a frame from next_step")]
    MeasureWithoutFrame,
}
