//! The appearance descriptor: a square patch of intensities around a corner, normalized
//! to zero mean and unit norm, compared by normalized cross-correlation (NCC).
//!
//! The patch is sampled **bilinearly at the corner's sub-pixel position**, not at the
//! rounded pixel: the detector's refinement is accurate to a few hundredths of a pixel,
//! so two views of the same corner give patches aligned to that accuracy, whereas
//! rounding misaligns them by up to half a pixel per axis, which on sharp texture costs
//! more correlation than bilinear interpolation's slight smoothing does. Measured on a
//! rendered texture shifted by (0.4, 0.3) px (the crate's `tests/patch.rs`): mean NCC
//! of the same corners 0.993 bilinear vs 0.950 rounded; (0.5, 0.5) px: 0.991 vs 0.938.
//! That margin matters against thresholds of 0.8–0.85.
//!
//! NCC is invariant to an affine change of brightness `a·I + b` with `a > 0` (the
//! normalization removes it) and changes sign with `a < 0`.
//!
//! # Why an NCC patch rather than a binary descriptor
//!
//! The descriptor's job here is active search: choosing among the few corners inside a
//! landmark's innovation ellipse or a track's search disc, with a score that a threshold
//! and a ratio test can judge, and storing the landmark's appearance as a template.
//! Measured on renderings of one scene under known changes of view (the crate's
//! `tests/descriptors.rs`): for equal support (23×23) NCC picks the right corner about
//! as often as a 256-bit BRIEF or more often under sub-pixel shift, brightness and
//! contrast change, noise and scale (e.g. noise σ = 4 grey levels: 0.991 vs 0.946 in
//! 60 px searches), and BRIEF is better under 20° of in-plane rotation (0.68 vs 0.63),
//! which a pan–tilt camera on a ground robot hardly produces. The default 11×11 patch
//! is weaker in wide searches (0.94–0.99 at 60 px) but ≥ 0.99 in the tracker's 25 px
//! searches and keeps the support local (less affected by perspective and occlusion
//! boundaries). A binary descriptor's advantages — speed and memory over thousands of
//! comparisons — do not matter for a handful of candidates per search.

use crate::harris::Corner;
use image::GrayImage;

/// Default patch radius: 11×11 pixels.
pub const DEFAULT_RADIUS: u32 = 5;

/// Patches whose intensity standard deviation (in [0, 1] units) is below this are flat:
/// they have no descriptor (half a grey level of an 8-bit image).
pub const FLAT_STD: f32 = 0.5 / 255.0;

/// A normalized square patch: `(2r+1)²` values, row-major, zero mean and unit norm.
#[derive(Debug, Clone, PartialEq)]
pub struct Patch {
    radius: u32,
    values: Vec<f32>,
}

impl Patch {
    /// Samples the patch of radius `radius` centred at `(x, y)` (the crate's pixel
    /// convention) bilinearly. `None` when the patch would leave the image (it needs
    /// `radius ≤ x ≤ width − 1 − radius`, and the same for `y`), when `(x, y)` is not
    /// finite, or when the patch is flat (standard deviation below [`FLAT_STD`]).
    pub fn sample(img: &GrayImage, x: f64, y: f64, radius: u32) -> Option<Patch> {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let r = f64::from(radius);
        let inside = |c: f64, n: usize| c.is_finite() && c - r >= 0.0 && c + r <= n as f64 - 1.0;
        if !inside(x, w) || !inside(y, h) {
            return None;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        // The top-left sample's pixel; `inside` guarantees it is in the image.
        let (left, top) = ((x0 - r) as usize, (y0 - r) as usize);
        let side = 2 * radius as usize + 1;
        let raw = img.as_raw();
        let weights = [
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        ];
        let mut values = Vec::with_capacity(side * side);
        for j in 0..side {
            let row0 = &raw[(top + j) * w..][..w];
            // The row below, clamped: its weight is 0 when it would leave the image.
            let row1 = &raw[(top + j + 1).min(h - 1) * w..][..w];
            for i in 0..side {
                let c0 = left + i;
                let c1 = (c0 + 1).min(w - 1);
                let v = weights[0] * f32::from(row0[c0])
                    + weights[1] * f32::from(row0[c1])
                    + weights[2] * f32::from(row1[c0])
                    + weights[3] * f32::from(row1[c1]);
                values.push(v / 255.0);
            }
        }
        Patch::from_intensities(radius, values)
    }

    /// Normalizes raw intensities (in [0, 1] units, `(2r+1)²` of them, row-major) to a
    /// patch; `None` when their count is wrong, one is not finite, or they are flat.
    pub fn from_intensities(radius: u32, mut values: Vec<f32>) -> Option<Patch> {
        let side = 2 * u64::from(radius) + 1;
        if values.len() as u64 != side * side || values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let n = values.len() as f32;
        let mean = values.iter().sum::<f32>() / n;
        values.iter_mut().for_each(|v| *v -= mean);
        Patch::normalized_centred(radius, values)
    }

    fn normalized_centred(radius: u32, mut values: Vec<f32>) -> Option<Patch> {
        let norm2: f32 = values.iter().map(|v| v * v).sum();
        let std = (norm2 / values.len() as f32).sqrt();
        if !(std >= FLAT_STD) {
            return None;
        }
        let inv = 1.0 / norm2.sqrt();
        values.iter_mut().for_each(|v| *v *= inv);
        Some(Patch { radius, values })
    }

    /// The radius `r` (the patch is `(2r+1)²` pixels).
    pub fn radius(&self) -> u32 {
        self.radius
    }

    /// The normalized values, row-major: zero mean, unit Euclidean norm.
    pub fn values(&self) -> &[f32] {
        &self.values
    }
}

/// The normalized cross-correlation of two patches, in [−1, 1]: 1 for the same
/// appearance up to brightness and contrast, −1 for the inverted one. Patches of
/// different radii cannot match and score −1 (the matcher and the tracker refuse them
/// with an error before comparing).
pub fn ncc(a: &Patch, b: &Patch) -> f32 {
    if a.radius != b.radius {
        return -1.0;
    }
    dot(&a.values, &b.values).clamp(-1.0, 1.0)
}

/// The patches of radius `radius` of the corners, in their order; `None` for a corner
/// too close to the border or on a flat patch (see [`Patch::sample`]).
pub fn describe(img: &GrayImage, corners: &[Corner], radius: u32) -> Vec<Option<Patch>> {
    corners
        .iter()
        .map(|c| Patch::sample(img, c.x, c.y, radius))
        .collect()
}

/// A dot product in eight independent lanes, which the compiler can vectorize (a single
/// running sum cannot be reordered).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}
