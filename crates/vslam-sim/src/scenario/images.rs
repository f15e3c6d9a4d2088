//! The scenario's `[images]` table: run the pipeline from rendered camera images (the
//! renderer's marks, noise and blur, and how often a picture of what the front end did
//! is kept) instead of from labelled pixels.

use serde::{Deserialize, Serialize};

use crate::SimError;

/// Rendered images in, instead of labelled pixels (`vslam sim --images`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImagesConfig {
    /// Radius of a landmark's mark on its wall \[m\].
    #[serde(default = "default_mark_radius_m")]
    pub mark_radius_m: f64,
    /// Standard deviation of the image noise \[gray levels of 255\].
    #[serde(default = "default_noise_sigma")]
    pub noise_sigma: f64,
    /// Standard deviation of a Gaussian blur \[px\] (0: none).
    #[serde(default)]
    pub blur_px: f64,
    /// Keep a picture of the front end's work every this many frames (0: none).
    #[serde(default = "default_overlay_every")]
    pub overlay_every: u64,
    /// The nearest depth a tracked feature's point may have \[m\]: a feature not yet
    /// mapped is searched for along its epipolar segment from this depth to the camera's
    /// `max_range` (a nearer bound lengthens the segment and the ambiguity). 0.5 m,
    /// chosen on seeds 0–4 of the default scenario (0.1 m mapped more duplicates).
    #[serde(default = "default_min_track_depth_m")]
    pub min_track_depth_m: f64,
}

fn default_min_track_depth_m() -> f64 {
    0.5
}

fn default_mark_radius_m() -> f64 {
    0.12
}

fn default_noise_sigma() -> f64 {
    2.0
}

fn default_overlay_every() -> u64 {
    100
}

impl Default for ImagesConfig {
    fn default() -> Self {
        Self {
            mark_radius_m: default_mark_radius_m(),
            noise_sigma: default_noise_sigma(),
            blur_px: 0.0,
            overlay_every: default_overlay_every(),
            min_track_depth_m: default_min_track_depth_m(),
        }
    }
}

impl ImagesConfig {
    /// Checks the values; errors name the `images.…` key.
    ///
    /// # Errors
    /// [`SimError::OutOfRange`] naming the key.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.mark_radius_m > 0.0 && self.mark_radius_m <= 10.0) {
            return Err(SimError::out_of_range(
                "images.mark_radius_m",
                self.mark_radius_m,
                "must be in (0, 10] m",
            ));
        }
        if !(self.noise_sigma >= 0.0 && self.noise_sigma <= 255.0) {
            return Err(SimError::out_of_range(
                "images.noise_sigma",
                self.noise_sigma,
                "must be in [0, 255]",
            ));
        }
        if !(self.min_track_depth_m > 0.0 && self.min_track_depth_m <= 100.0) {
            return Err(SimError::out_of_range(
                "images.min_track_depth_m",
                self.min_track_depth_m,
                "must be in (0, 100] m",
            ));
        }
        if !(self.blur_px >= 0.0 && self.blur_px <= 20.0) {
            return Err(SimError::out_of_range(
                "images.blur_px",
                self.blur_px,
                "must be in [0, 20] px",
            ));
        }
        Ok(())
    }
}
