//! `vslam-vision`: the visual front end of vslam — from a camera image to the pixel
//! measurements of the filter.
//!
//! - [`load_gray`], [`check_size`]: read an 8-bit grayscale PNG (nothing else; no silent
//!   conversion), with errors naming the file.
//! - [`detect_corners`]: Harris corners ([`harris_response`]: Sobel gradients, Gaussian
//!   structure tensor, `det − k·tr²`), non-maximum suppression, a grid that spreads them
//!   over the image, sub-pixel refinement ([`subpixel`]).
//! - [`describe`]: a normalized patch ([`Patch`]) per corner, compared by [`ncc`].
//! - [`match_predictions`]: active search — each landmark's predicted pixel and
//!   innovation covariance bound a χ² ellipse, the corners inside it are compared with
//!   the landmark's stored patch, with a ratio test and a one-to-one assignment.
//! - [`lk`]: pyramidal Lucas–Kanade ([`Pyramid`], [`lk::track`]), which the front end
//!   may use to follow features from their last pixel ([`FrontEndOptions::lk`]).
//! - [`Tracker`]: frame-to-frame tracks of the corners not matched to landmarks, the
//!   candidates for new landmarks.
//! - [`FrontEnd`]: all of it for one camera, frame by frame (a feature's id is its
//!   track's, and stays its landmark's), and [`draw_frame`], a picture of what it did.
//!
//! # Pixel convention
//!
//! The centre of pixel column `i`, row `j` is at `(u, v) = (i, j)` (OpenCV's convention):
//! pixel `(i, j)` covers `[i − ½, i + ½] × [j − ½, j + ½]`. Every corner position,
//! prediction and track position in this crate is in this convention; `x` is `u` (the
//! column) and `y` is `v` (the row).
//!
//! # Example
//!
//! A bright square on a dark background has four corners, found to a fraction of a pixel
//! (the square's edges lie on pixel boundaries, so its corners are at half-integers):
//!
//! ```
//! use image::{GrayImage, Luma};
//! use vslam_vision::{HarrisOptions, describe, detect_corners};
//!
//! // Pixels 20..=39 are bright: the edges are at u = 19.5 and u = 39.5.
//! let img = GrayImage::from_fn(60, 60, |i, j| {
//!     Luma([if (20..40).contains(&i) && (20..40).contains(&j) { 200 } else { 30 }])
//! });
//! let corners = detect_corners(&img, &HarrisOptions::default())?;
//! assert_eq!(corners.len(), 4);
//! for c in &corners {
//!     let near = |v: f64| (v - 19.5).abs() < 0.15 || (v - 39.5).abs() < 0.15;
//!     assert!(near(c.x) && near(c.y), "corner at ({}, {})", c.x, c.y);
//! }
//! let patches = describe(&img, &corners, 5);
//! assert!(patches.iter().all(Option::is_some));
//! # Ok::<(), vslam_vision::VisionError>(())
//! ```
//!
//! # Cost
//!
//! On a 640×480 textured image, one core (x86-64 baseline SSE2), `detect_corners` with
//! the default options plus `describe` take about 3 ms (the response 1.6 ms, the
//! sub-pixel refinement about 4 µs per corner); matching 100 predictions against 500
//! corners about 0.05 ms. `examples/time_harris.rs` measures it.
//!
//! Library code never panics on its input and never prints; what it refuses is a
//! [`VisionError`] naming the value.

mod assign;
pub mod error;
mod filter;
pub mod frontend;
pub mod harris;
pub mod io;
pub mod lk;
pub mod matching;
pub mod overlay;
pub mod patch;
pub mod subpixel;
pub mod tracker;

pub use error::{ImageSize, VisionError};
pub use frontend::{
    FeatureObservation, Found, Frame, FrontEnd, FrontEndOptions, LandmarkGuess, LastSeen, LkFollow,
    LkReference,
};
pub use harris::{Corner, HarrisOptions, ResponseMap, detect_corners, harris_response};
pub use io::{check_size, load_gray};
pub use lk::{LkLoss, LkOptions, LkOutcome, LkPoint, Pyramid};
pub use matching::{Match, MatchOptions, Prediction, match_predictions};
pub use overlay::{TrackPath, draw_frame, draw_tracks};
pub use patch::{Patch, describe, ncc};
pub use tracker::{SearchSegment, Track, TrackedCorner, Tracker, TrackerOptions};
