//! The crate's one error type: every refused input names the value (and, for files, the
//! path) that was refused.

use std::path::PathBuf;

/// A width and a height in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageSize {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl std::fmt::Display for ImageSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}×{}", self.width, self.height)
    }
}

/// Everything that `vslam-vision` refuses.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// An option is outside its valid range (or not finite).
    #[error("option `{name}` = {value} is invalid: {reason}")]
    InvalidOption {
        /// The option's name, e.g. `harris.sigma`.
        name: &'static str,
        /// The refused value.
        value: f64,
        /// What the option must satisfy, e.g. `must be in (0, 32]`.
        reason: &'static str,
    },
    /// Two slices that must be parallel have different lengths.
    #[error("`{name}` has {found} entries but must have {expected} (one per {per})")]
    LengthMismatch {
        /// The argument whose length is wrong.
        name: &'static str,
        /// Its length.
        found: usize,
        /// The length it must have.
        expected: usize,
        /// What it is parallel to.
        per: &'static str,
    },
    /// Patches of different sizes cannot be compared.
    #[error("{what} has a patch of radius {found}, but the templates have radius {expected}")]
    PatchRadiusMismatch {
        /// Which patch, e.g. `corner 17`.
        what: String,
        /// Its radius.
        found: u32,
        /// The radius of the patches it is compared with.
        expected: u32,
    },
    /// The image file does not exist.
    #[error("image file {} not found", path.display())]
    FileNotFound {
        /// The file.
        path: PathBuf,
    },
    /// The image file exists but could not be read.
    #[error("cannot read image file {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not a decodable image (corrupt, truncated or of an unknown format).
    #[error("image file {} is corrupt or truncated: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The image is not 8-bit grayscale; it is not converted.
    #[error("image file {} is {found}, but 8-bit grayscale (L8) is required", path.display())]
    NotGray8 {
        /// The file.
        path: PathBuf,
        /// The colour type found in the file, e.g. `Rgb8` or `L16`.
        found: String,
    },
    /// The image has another size than the camera's.
    #[error("image file {} is {found} pixels, but {expected} are expected", path.display())]
    WrongSize {
        /// The file.
        path: PathBuf,
        /// The size expected (the camera's).
        expected: ImageSize,
        /// The size found.
        found: ImageSize,
    },
}
