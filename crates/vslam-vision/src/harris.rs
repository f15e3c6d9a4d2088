//! The Harris corner detector: Sobel gradients, a Gaussian-weighted structure tensor,
//! the response `R = det − k·tr²`, a threshold, non-maximum suppression, a grid that
//! spreads the corners over the image, and sub-pixel refinement.
//!
//! Intensities are scaled to [0, 1] (a `u8` value `p` is `p / 255`), so the response
//! threshold does not depend on the image's bit depth. Gradients are the 3×3 Sobel
//! operator normalized by 1/8, i.e. intensity per pixel: a ramp of slope `a` has gradient
//! exactly `a`. Every filter replicates the border pixels (clamped indices), which treats
//! the four borders alike, so the response of a rotated image is the rotated response.

use crate::error::VisionError;
use crate::filter::{central_difference, filter_row, gaussian_kernel, smooth_121};
use crate::subpixel::refine;
use image::GrayImage;

/// Options of [`detect_corners`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HarrisOptions {
    /// Harris' `k` in `R = det − k·tr²`, in [0, 0.25). Default 0.04.
    pub k: f32,
    /// Standard deviation in pixels of the Gaussian window of the structure tensor
    /// (truncated at 3σ), in (0, 32]. Default 1.0.
    pub sigma: f32,
    /// Absolute response threshold, for intensities in [0, 1], finite and ≥ 0. Default
    /// `1e-6`. The response grows with the fourth power of the contrast: with the default
    /// `k` and `sigma`, a sharp right-angled corner of contrast `c` (a quarter plane of
    /// intensity `c` on 0) scores `5.2e-3·c⁴` when its edges lie between pixel centres
    /// and `2.4e-3·c⁴` when they run through pixel centres (anti-aliased), so the default
    /// keeps such corners from a contrast of 0.12–0.14 (30–37 grey levels of 255) on.
    /// Sensor noise alone scores far less: white noise of σ = 3 grey levels peaks at
    /// about `1e-8`.
    pub threshold: f32,
    /// Radius `r` of the non-maximum suppression window, (2r+1)² pixels. Default 3.
    pub nms_radius: u32,
    /// Columns of the spreading grid (≥ 1). Default 8.
    pub grid_cols: u32,
    /// Rows of the spreading grid (≥ 1). Default 6.
    pub grid_rows: u32,
    /// Most corners kept per grid cell, strongest first (≥ 1). Default 4.
    pub per_cell: u32,
    /// Pixels at each border where no corner is reported. Default 8, so that a
    /// descriptor of the default radius 5 exists for every corner (with room for the
    /// sub-pixel offset).
    pub border: u32,
    /// Refine the positions to sub-pixel accuracy (see [`crate::subpixel`]). Default
    /// true.
    pub subpixel: bool,
}

impl Default for HarrisOptions {
    fn default() -> Self {
        Self {
            k: 0.04,
            sigma: 1.0,
            threshold: 1e-6,
            nms_radius: 3,
            grid_cols: 8,
            grid_rows: 6,
            per_cell: 4,
            border: 8,
            subpixel: true,
        }
    }
}

/// Largest accepted Gaussian σ (a 193-tap kernel).
pub const MAX_SIGMA: f32 = 32.0;

fn check_k_sigma(k: f32, sigma: f32) -> Result<(), VisionError> {
    if !(0.0..0.25).contains(&k) {
        return Err(VisionError::InvalidOption {
            name: "harris.k",
            value: f64::from(k),
            reason: "must be 0 <= k < 0.25",
        });
    }
    if !(sigma > 0.0 && sigma <= MAX_SIGMA) {
        return Err(VisionError::InvalidOption {
            name: "harris.sigma",
            value: f64::from(sigma),
            reason: "must be 0 < sigma <= 32",
        });
    }
    Ok(())
}

impl HarrisOptions {
    /// Checks every option; the error names the first invalid one and its value.
    pub fn validate(&self) -> Result<(), VisionError> {
        check_k_sigma(self.k, self.sigma)?;
        if !(self.threshold >= 0.0 && self.threshold.is_finite()) {
            return Err(VisionError::InvalidOption {
                name: "harris.threshold",
                value: f64::from(self.threshold),
                reason: "must be a finite threshold >= 0",
            });
        }
        for (option, value) in [
            ("harris.grid_cols", self.grid_cols),
            ("harris.grid_rows", self.grid_rows),
            ("harris.per_cell", self.per_cell),
        ] {
            if value == 0 {
                return Err(VisionError::InvalidOption {
                    name: option,
                    value: 0.0,
                    reason: "must be at least 1",
                });
            }
        }
        Ok(())
    }
}

/// A detected corner, in the crate's pixel convention (the centre of column `i`, row `j`
/// is `(i, j)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// Column coordinate `u`.
    pub x: f64,
    /// Row coordinate `v`.
    pub y: f64,
    /// Harris response at the pixel of the corner.
    pub response: f32,
}

/// The Harris response of every pixel of an image.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseMap {
    width: u32,
    height: u32,
    data: Vec<f32>,
}

impl ResponseMap {
    /// Columns.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The responses, row-major (`y * width + x`).
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The response at column `x`, row `y`; `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        (x < self.width && y < self.height)
            .then(|| self.data[y as usize * self.width as usize + x as usize])
    }
}

/// The Harris response `R = det(M) − k·tr(M)²` of every pixel, where `M` is the
/// Gaussian-weighted (σ = `sigma`, truncated at 3σ) sum of `∇I ∇Iᵀ`, `∇I` the 3×3 Sobel
/// gradient / 8 of the image scaled to [0, 1]. Borders are replicated.
///
/// The image is processed row by row: each new row's gradients, their products and the
/// products' horizontal Gaussian go into a ring of `2·ceil(3σ) + 1` rows, from which the
/// vertical Gaussian and the response of one output row are taken; so the working set
/// stays in cache and nothing but the result is image-sized.
///
/// Errors: `k` outside [0, 0.25) or `sigma` outside (0, 32].
pub fn harris_response(img: &GrayImage, k: f32, sigma: f32) -> Result<ResponseMap, VisionError> {
    check_k_sigma(k, sigma)?;
    let (width, height) = img.dimensions();
    let (w, h) = (width as usize, height as usize);
    let mut data = vec![0.0f32; w * h];
    if w == 0 || h == 0 {
        return Ok(ResponseMap {
            width,
            height,
            data,
        });
    }
    let g = gaussian_kernel(sigma);
    let r = g.len() / 2;
    let slots = 2 * r + 1;
    // Per ring slot, the three horizontally smoothed products xx, xy, yy of one row.
    let mut ring = vec![0.0f32; slots * 3 * w];
    let mut rows = GradientRows::new(w);
    let mut acc = vec![0.0f32; 3 * w];
    let mut offsets = vec![0usize; slots];
    let mut pushed = 0;
    for (y, out) in data.chunks_exact_mut(w).enumerate() {
        while pushed <= (y + r).min(h - 1) {
            let slot = &mut ring[(pushed % slots) * 3 * w..][..3 * w];
            rows.products(img, pushed, &g, slot);
            pushed += 1;
        }
        for (t, o) in offsets.iter_mut().enumerate() {
            let row = (y + t).saturating_sub(r).min(h - 1);
            *o = (row % slots) * 3 * w;
        }
        vertical_sum(&ring, &offsets, &g, &mut acc);
        let (xx, rest) = acc.split_at(w);
        let (xy, yy) = rest.split_at(w);
        for (((o, &a), &b), &c) in out.iter_mut().zip(xx).zip(yy).zip(xy) {
            let tr = a + b;
            *o = (a * b - c * c) - k * tr * tr;
        }
    }
    Ok(ResponseMap {
        width,
        height,
        data,
    })
}

/// `out = Σₜ g[t] · ring[offsets[t]..][..out.len()]`, folded (`g` is symmetric): one
/// vectorized pass over `out` (three rows, in L1 cache) per pair of taps.
fn vertical_sum(ring: &[f32], offsets: &[usize], g: &[f32], out: &mut [f32]) {
    let r = g.len() / 2;
    let n = out.len();
    for (o, &v) in out.iter_mut().zip(&ring[offsets[r]..][..n]) {
        *o = g[r] * v;
    }
    for t in 1..=r {
        let gt = g[r + t];
        let up = &ring[offsets[r - t]..][..n];
        let down = &ring[offsets[r + t]..][..n];
        for ((o, &u), &d) in out.iter_mut().zip(up).zip(down) {
            *o += gt * (u + d);
        }
    }
}

/// Scratch rows for one row's gradients and products.
struct GradientRows {
    above: Vec<f32>,
    here: Vec<f32>,
    below: Vec<f32>,
    tmp: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    prod: Vec<f32>,
}

impl GradientRows {
    fn new(w: usize) -> Self {
        let row = || vec![0.0f32; w];
        Self {
            above: row(),
            here: row(),
            below: row(),
            tmp: row(),
            gx: row(),
            gy: row(),
            prod: row(),
        }
    }

    /// Row `y`'s products `gx², gx·gy, gy²`, each smoothed by `g` along the row, into
    /// `out` (three rows of `w`).
    fn products(&mut self, img: &GrayImage, y: usize, g: &[f32], out: &mut [f32]) {
        let h = img.height() as usize;
        let w = self.here.len();
        let raw = img.as_raw();
        let load = |row: usize, dst: &mut [f32]| {
            for (d, &p) in dst.iter_mut().zip(&raw[row * w..(row + 1) * w]) {
                *d = f32::from(p) * (1.0 / 255.0);
            }
        };
        load(y.saturating_sub(1), &mut self.above);
        load(y, &mut self.here);
        load((y + 1).min(h - 1), &mut self.below);
        // gx: [1 2 1]ᵀ down the columns, then the central difference along the row.
        for (((t, &a), &b), &c) in self
            .tmp
            .iter_mut()
            .zip(&self.above)
            .zip(&self.here)
            .zip(&self.below)
        {
            *t = a + 2.0 * b + c;
        }
        central_difference(&self.tmp, &mut self.gx);
        // gy: the central difference down the columns, then [1 2 1] along the row.
        for ((t, &a), &c) in self.tmp.iter_mut().zip(&self.above).zip(&self.below) {
            *t = c - a;
        }
        smooth_121(&self.tmp, &mut self.gy);
        let (oxx, rest) = out.split_at_mut(w);
        let (oxy, oyy) = rest.split_at_mut(w);
        let (gx, gy, prod) = (&self.gx, &self.gy, &mut self.prod);
        prod.iter_mut().zip(gx).for_each(|(p, &a)| *p = a * a);
        filter_row(prod, oxx, g);
        prod.iter_mut()
            .zip(gx)
            .zip(gy)
            .for_each(|((p, &a), &b)| *p = a * b);
        filter_row(prod, oxy, g);
        prod.iter_mut().zip(gy).for_each(|(p, &b)| *p = b * b);
        filter_row(prod, oyy, g);
    }
}

/// Detects Harris corners: the response above `threshold`, local maxima of a
/// (2r+1)² window (equal responses: the first in row-major order wins), at least
/// `border` pixels from each edge, at most `per_cell` per cell of a
/// `grid_cols × grid_rows` grid (strongest first), refined to sub-pixel accuracy if
/// asked. The result is sorted by decreasing response.
///
/// Errors: invalid options (see [`HarrisOptions::validate`]).
pub fn detect_corners(img: &GrayImage, opts: &HarrisOptions) -> Result<Vec<Corner>, VisionError> {
    opts.validate()?;
    let map = harris_response(img, opts.k, opts.sigma)?;
    let maxima = local_maxima(&map, opts);
    let kept = spread(maxima, &map, opts);
    let mut corners: Vec<Corner> = kept
        .into_iter()
        .map(|(x, y)| {
            let response = map.data[y as usize * map.width as usize + x as usize];
            let (dx, dy) = if opts.subpixel {
                refine(img, &map, x, y)
            } else {
                (0.0, 0.0)
            };
            // The refinement moves at most 1.5 px; it stays inside the image.
            let (w, h) = (f64::from(map.width - 1), f64::from(map.height - 1));
            Corner {
                x: (f64::from(x) + dx).clamp(0.0, w),
                y: (f64::from(y) + dy).clamp(0.0, h),
                response,
            }
        })
        .collect();
    corners.sort_by(|a, b| {
        b.response
            .total_cmp(&a.response)
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
    Ok(corners)
}

/// Pixels above the threshold, inside the border, that are maxima of their NMS window.
fn local_maxima(map: &ResponseMap, opts: &HarrisOptions) -> Vec<(u32, u32)> {
    let (w, h) = (map.width as usize, map.height as usize);
    let b = opts.border as usize;
    let mut out = Vec::new();
    if w <= 2 * b || h <= 2 * b {
        return out;
    }
    let d = &map.data;
    let rad = opts.nms_radius as usize;
    let t = opts.threshold;
    // Per row, a vectorizable first test of every pixel: above the threshold and a
    // maximum of its row neighbours (the earlier one strictly smaller); then the 3×3
    // and the full window for the few that pass.
    let mut candidate = vec![false; w];
    for y in b..h - b {
        let row = &d[y * w..(y + 1) * w];
        if rad == 0 {
            for (c, &v) in candidate.iter_mut().zip(row) {
                *c = v > t;
            }
        } else {
            if w >= 3 {
                let inner = &mut candidate[1..w - 1];
                for (((c, &l), &v), &r) in inner.iter_mut().zip(row).zip(&row[1..]).zip(&row[2..]) {
                    *c = (v > t) & (v > l) & (v >= r);
                }
            }
            candidate[0] = row[0] > t && row.get(1).is_none_or(|&r| row[0] >= r);
            if w > 1 {
                candidate[w - 1] = row[w - 1] > t && row[w - 1] > row[w - 2];
            }
        }
        let mut x = b;
        while x < w - b {
            // Skip eight pixels at a time where none is a candidate.
            if let Some(eight) = candidate.get(x..x + 8)
                && x + 8 <= w - b
                && eight.iter().all(|&c| !c)
            {
                x += 8;
                continue;
            }
            if candidate[x]
                && (rad == 0
                    || (is_window_max(d, w, h, x, y, 1, row[x])
                        && is_window_max(d, w, h, x, y, rad, row[x])))
            {
                out.push((x as u32, y as u32));
            }
            x += 1;
        }
    }
    out
}

/// Whether `r` (the value at `(x, y)`) is the maximum of the window of radius `rad`
/// clipped to the image, equal values earlier in row-major order winning.
fn is_window_max(d: &[f32], w: usize, h: usize, x: usize, y: usize, rad: usize, r: f32) -> bool {
    let (x0, x1) = (x.saturating_sub(rad), (x + rad).min(w - 1));
    let (y0, y1) = (y.saturating_sub(rad), (y + rad).min(h - 1));
    // Earlier rows (and the earlier part of row y) must be strictly smaller, the later
    // ones at most equal.
    let below = |s: &[f32]| s.iter().all(|&v| v < r);
    let at_most = |s: &[f32]| s.iter().all(|&v| v <= r);
    let row = |yy: usize| &d[yy * w + x0..=yy * w + x1];
    (y0..y).all(|yy| below(row(yy)))
        && below(&d[y * w + x0..y * w + x])
        && at_most(&d[y * w + x + 1..=y * w + x1])
        && (y + 1..=y1).all(|yy| at_most(row(yy)))
}

/// At most `per_cell` of the strongest maxima in each grid cell.
fn spread(maxima: Vec<(u32, u32)>, map: &ResponseMap, opts: &HarrisOptions) -> Vec<(u32, u32)> {
    let (w, h) = (u64::from(map.width), u64::from(map.height));
    let cell = |x: u32, y: u32| {
        let cx = u64::from(x) * u64::from(opts.grid_cols) / w;
        let cy = u64::from(y) * u64::from(opts.grid_rows) / h;
        cy * u64::from(opts.grid_cols) + cx
    };
    let mut keyed: Vec<(u64, f32, u32, u32)> = maxima
        .into_iter()
        .map(|(x, y)| {
            let r = map.data[y as usize * map.width as usize + x as usize];
            (cell(x, y), r, y, x)
        })
        .collect();
    keyed.sort_by(|a, b| {
        a.0.cmp(&b.0)
            .then(b.1.total_cmp(&a.1))
            .then(a.2.cmp(&b.2))
            .then(a.3.cmp(&b.3))
    });
    let mut out = Vec::with_capacity(keyed.len());
    let mut current = None;
    let mut count = 0u32;
    for (c, _, y, x) in keyed {
        if current != Some(c) {
            current = Some(c);
            count = 0;
        }
        if count < opts.per_cell {
            out.push((x, y));
            count += 1;
        }
    }
    out
}
