//! Pyramidal Lucas–Kanade tracking of single points, in Bouguet's formulation
//! ("Pyramidal implementation of the Lucas Kanade feature tracker", 2000): translation
//! only, the image gradient taken once from the *previous* image's window (so the 2×2
//! gradient matrix `G` is fixed per level, as in the inverse-compositional form), and at
//! each level the displacement refined by `d ← d + G⁻¹ b` until the step is below
//! `epsilon` (or `max_iterations`), then doubled for the next finer level.
//!
//! - [`Pyramid`]: the image as `f32` grey levels, then each level low-passed by the 5-tap
//!   binomial `[1 4 6 4 1]/16` (separably, edges replicated) and subsampled 2× (output
//!   pixel `i` is the filtered input at `2i`, so `x_{L+1} = x_L / 2` in the crate's pixel
//!   convention).
//! - [`track`]: one point from the previous pyramid to the next, starting from a guess of
//!   where it is; the result is [`LkOutcome::Converged`] or [`LkOutcome::Lost`] with the
//!   reason ([`LkLoss`]): the window leaves the image, the gradient matrix is (nearly)
//!   singular, the iteration does not converge at the finest level, or the optional
//!   forward–backward check fails.
//!
//! Sampling is bilinear; windows are `(2·half_window + 1)²` pixels. Nothing here panics
//! on any input (non-finite points are lost, not errors) and nothing prints.
//!
//! # Example
//!
//! A smooth texture moved by (3.3, −1.6) px is followed to within a few hundredths:
//!
//! ```
//! use image::{GrayImage, Luma};
//! use nalgebra::Vector2;
//! use vslam_vision::lk::{LkOptions, LkOutcome, Pyramid, track};
//!
//! let texture = |x: f64, y: f64| {
//!     128.0 + 50.0 * (0.31 * x + 0.1 * y).sin() + 40.0 * (0.23 * y - 0.07 * x).cos()
//! };
//! let (dx, dy) = (3.3, -1.6);
//! let a = GrayImage::from_fn(120, 100, |i, j| Luma([texture(i as f64, j as f64) as u8]));
//! let b = GrayImage::from_fn(120, 100, |i, j| {
//!     Luma([texture(i as f64 - dx, j as f64 - dy) as u8])
//! });
//! let options = LkOptions::default();
//! let (pa, pb) = (Pyramid::new(&a, options.levels), Pyramid::new(&b, options.levels));
//! let from = Vector2::new(60.0, 50.0);
//! match track(&pa, &pb, from, from, &options)? {
//!     LkOutcome::Converged(p) => {
//!         assert!((p.position - from - Vector2::new(dx, dy)).norm() < 0.1);
//!     }
//!     LkOutcome::Lost(why) => panic!("lost: {why:?}"),
//! }
//! # Ok::<(), vslam_vision::VisionError>(())
//! ```

use image::GrayImage;
use nalgebra::{Matrix2, Vector2};

use crate::error::{ImageSize, VisionError};

/// The options of [`track`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkOptions {
    /// Pyramid levels above the image itself, 0..=8 (0: no pyramid). Displacements up to
    /// about `half_window · 2^levels` px are followed. Default 3.
    pub levels: u32,
    /// Half-size of the window \[px\], 1..=32 (a `(2r+1)²` window). Default 7 (15×15).
    pub half_window: u32,
    /// Iterations per level, 1..=1000. Default 30.
    pub max_iterations: u32,
    /// A level has converged when the step is below this \[px of that level\], in
    /// (0, 1]. Default 0.01.
    pub epsilon: f64,
    /// The smallest eigenvalue of the gradient matrix divided by the window's pixel
    /// count, at the finest level \[(grey levels / px)²\], ≥ 0: below it the window is
    /// too flat or only an edge, and the point is lost as singular. Default 1.0 (an rms
    /// gradient of one grey level per pixel in the weakest direction).
    pub min_eigenvalue: f64,
    /// When `Some(ε)`: the result is tracked back to the previous image and must land
    /// within `ε` px of the start (> 0), else it is lost. Default `None`.
    pub forward_backward_px: Option<f64>,
}

impl Default for LkOptions {
    fn default() -> Self {
        Self {
            levels: 3,
            half_window: 7,
            max_iterations: 30,
            epsilon: 0.01,
            min_eigenvalue: 1.0,
            forward_backward_px: None,
        }
    }
}

impl LkOptions {
    /// Checks every option; the error names the first invalid one and its value.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] naming the field.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |name, value: f64, reason| {
            Err(VisionError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        if self.levels > 8 {
            return bad("lk.levels", f64::from(self.levels), "must be in 0..=8");
        }
        if !(1..=32).contains(&self.half_window) {
            return bad(
                "lk.half_window",
                f64::from(self.half_window),
                "must be in 1..=32",
            );
        }
        if !(1..=1000).contains(&self.max_iterations) {
            return bad(
                "lk.max_iterations",
                f64::from(self.max_iterations),
                "must be in 1..=1000",
            );
        }
        if !(self.epsilon > 0.0 && self.epsilon <= 1.0) {
            return bad("lk.epsilon", self.epsilon, "must be in (0, 1]");
        }
        if !(self.min_eigenvalue >= 0.0 && self.min_eigenvalue.is_finite()) {
            return bad(
                "lk.min_eigenvalue",
                self.min_eigenvalue,
                "must be finite and ≥ 0",
            );
        }
        if let Some(fb) = self.forward_backward_px
            && !(fb > 0.0 && fb.is_finite())
        {
            return bad(
                "lk.forward_backward_px",
                fb,
                "must be finite and > 0 (or None)",
            );
        }
        Ok(())
    }
}

/// One pyramid level: grey levels (0–255) as `f32`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Level {
    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The values, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The pixel `(i, j)`, clamped into the level (edges replicated).
    fn at(&self, i: isize, j: isize) -> f32 {
        if self.data.is_empty() {
            return 0.0;
        }
        let i = i.clamp(0, self.width as isize - 1) as usize;
        let j = j.clamp(0, self.height as isize - 1) as usize;
        self.data[j * self.width + i]
    }

    /// Bilinear value at `(x, y)` (edges replicated; 0 for an empty level or a
    /// coordinate that is not finite).
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        if !(x.is_finite() && y.is_finite()) {
            return 0.0;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (i, j) = (x0 as isize, y0 as isize);
        let (i1, j1) = (i.saturating_add(1), j.saturating_add(1));
        let top = self.at(i, j) * (1.0 - fx) + self.at(i1, j) * fx;
        let bottom = self.at(i, j1) * (1.0 - fx) + self.at(i1, j1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// The bilinear samples of the `side × side` grid whose top-left point is `(x, y)`,
    /// row-major into `out` (`side²` values, edges replicated): one weight set for the
    /// whole grid (its points share their fractional offsets) and the clamped rows and
    /// columns looked up once — the fast path of [`Level::sample_grid_naive`].
    pub fn sample_grid(&self, x: f64, y: f64, side: usize, out: &mut [f32]) {
        let far = 1e9;
        if self.data.is_empty()
            || out.len() < side * side
            || !(x.abs() < far && y.abs() < far)
            || side > 126
        {
            self.sample_grid_naive(x, y, side, out);
            return;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (i0, j0) = (x0 as isize, y0 as isize);
        let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
        let mut cols = [0usize; 128];
        for (k, c) in cols.iter_mut().take(side + 1).enumerate() {
            *c = clamp(i0 + k as isize, self.width);
        }
        let w = [
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        ];
        let inside = i0 >= 0 && (i0 as usize) + side < self.width;
        for (j, row_out) in out.chunks_exact_mut(side).take(side).enumerate() {
            let r0 = &self.data[clamp(j0 + j as isize, self.height) * self.width..][..self.width];
            let r1 =
                &self.data[clamp(j0 + j as isize + 1, self.height) * self.width..][..self.width];
            if inside {
                let (a, b) = (
                    &r0[i0 as usize..][..side + 1],
                    &r1[i0 as usize..][..side + 1],
                );
                for (i, o) in row_out.iter_mut().enumerate() {
                    *o = w[0] * a[i] + w[1] * a[i + 1] + w[2] * b[i] + w[3] * b[i + 1];
                }
            } else {
                for (i, o) in row_out.iter_mut().enumerate() {
                    let (c0, c1) = (cols[i], cols[i + 1]);
                    *o = w[0] * r0[c0] + w[1] * r0[c1] + w[2] * r1[c0] + w[3] * r1[c1];
                }
            }
        }
    }

    /// The reference of [`Level::sample_grid`]: [`Level::sample`] at every grid point
    /// (as many as fit in `out`).
    pub fn sample_grid_naive(&self, x: f64, y: f64, side: usize, out: &mut [f32]) {
        for (k, o) in out.iter_mut().enumerate().take(side * side) {
            let (i, j) = (k % side, k / side);
            *o = self.sample(x + i as f64, y + j as f64);
        }
    }
}

/// An image pyramid: level 0 is the image, each next one low-passed and half the size.
#[derive(Debug, Clone, PartialEq)]
pub struct Pyramid {
    levels: Vec<Level>,
}

/// Levels smaller than this in either direction are not built \[px\].
const MIN_LEVEL_SIDE: usize = 8;

impl Pyramid {
    /// The pyramid of `image` with up to `levels` levels above it (fewer when a level
    /// would be under 8 px wide or high); an empty image gives one empty level.
    pub fn new(image: &GrayImage, levels: u32) -> Self {
        let base = Level {
            width: image.width() as usize,
            height: image.height() as usize,
            data: image.as_raw().iter().map(|&v| f32::from(v)).collect(),
        };
        let mut out = vec![base];
        for _ in 0..levels.min(16) {
            let Some(last) = out.last() else { break };
            let (w, h) = (last.width.div_ceil(2), last.height.div_ceil(2));
            if w < MIN_LEVEL_SIDE || h < MIN_LEVEL_SIDE {
                break;
            }
            let next = downsample(last);
            out.push(next);
        }
        Self { levels: out }
    }

    /// The levels, finest (the image) first.
    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// The image's size.
    pub fn size(&self) -> ImageSize {
        let l = &self.levels[0];
        ImageSize {
            width: l.width as u32,
            height: l.height as u32,
        }
    }
}

/// The binomial low-pass taps.
const TAPS: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// The next level: `[1 4 6 4 1]/16` separably (edges replicated), kept at even pixels.
/// Only the kept rows and columns are filtered (the fast path of [`downsample_naive`]).
pub fn downsample(level: &Level) -> Level {
    let (w, h) = (level.width, level.height);
    let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
    // Horizontal pass at the even columns, every row.
    let mut horizontal = vec![0.0f32; nw * h];
    for j in 0..h {
        let row = &level.data[j * w..(j + 1) * w];
        for i in 0..nw {
            let c = 2 * i as isize;
            let mut acc = 0.0;
            for (k, t) in TAPS.iter().enumerate() {
                let x = (c + k as isize - 2).clamp(0, w as isize - 1) as usize;
                acc += t * row[x];
            }
            horizontal[j * nw + i] = acc;
        }
    }
    // Vertical pass at the even rows.
    let mut data = vec![0.0f32; nw * nh];
    for j in 0..nh {
        let c = 2 * j as isize;
        for (k, t) in TAPS.iter().enumerate() {
            let y = (c + k as isize - 2).clamp(0, h as isize - 1) as usize;
            let src = &horizontal[y * nw..(y + 1) * nw];
            for (d, s) in data[j * nw..(j + 1) * nw].iter_mut().zip(src) {
                *d += t * s;
            }
        }
    }
    Level {
        width: nw,
        height: nh,
        data,
    }
}

/// The reference of [`downsample`]: the full 5×5 binomial convolution of every pixel
/// (edges replicated), then every second row and column kept.
pub fn downsample_naive(level: &Level) -> Level {
    let (w, h) = (level.width, level.height);
    let mut full = vec![0.0f32; w * h];
    for j in 0..h {
        for i in 0..w {
            let mut acc = 0.0;
            for (b, tb) in TAPS.iter().enumerate() {
                for (a, ta) in TAPS.iter().enumerate() {
                    acc += ta
                        * tb
                        * level.at(i as isize + a as isize - 2, j as isize + b as isize - 2);
                }
            }
            full[j * w + i] = acc;
        }
    }
    let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
    let mut data = Vec::with_capacity(nw * nh);
    for j in 0..nh {
        for i in 0..nw {
            data.push(full[2 * j * w + 2 * i]);
        }
    }
    Level {
        width: nw,
        height: nh,
        data,
    }
}

/// A point [`track`] followed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkPoint {
    /// Where it is in the next image \[px\].
    pub position: Vector2<f64>,
    /// Iterations at the finest level.
    pub iterations: u32,
    /// Mean absolute difference of the windows at the result \[grey levels\].
    pub residual: f64,
    /// The finest level's smallest eigenvalue of the gradient matrix per pixel.
    pub min_eigenvalue: f64,
}

/// Why [`track`] lost a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LkLoss {
    /// The start, the guess or the result (with its window) is outside the image, or
    /// not finite.
    OutOfImage,
    /// The gradient matrix is (nearly) singular: a flat window or a straight edge.
    Singular,
    /// The finest level did not converge within `max_iterations`.
    NotConverged,
    /// Tracked back, it landed this far from the start \[px\].
    ForwardBackward {
        /// The distance from the start.
        error_px: f64,
    },
}

/// The outcome of [`track`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LkOutcome {
    /// Followed.
    Converged(LkPoint),
    /// Lost, and why.
    Lost(LkLoss),
}

impl LkOutcome {
    /// The position when converged.
    pub fn position(&self) -> Option<Vector2<f64>> {
        match self {
            LkOutcome::Converged(p) => Some(p.position),
            LkOutcome::Lost(_) => None,
        }
    }
}

/// Follows the point at `from` in `prev` into `next`, starting at `guess` (where the
/// caller expects it; `from` when it has no better idea). See the module documentation.
///
/// # Errors
/// [`VisionError::InvalidOption`] for invalid options (naming the field) or pyramids of
/// different image sizes (`lk.next_pyramid`, its width).
pub fn track(
    prev: &Pyramid,
    next: &Pyramid,
    from: Vector2<f64>,
    guess: Vector2<f64>,
    options: &LkOptions,
) -> Result<LkOutcome, VisionError> {
    options.validate()?;
    if prev.size() != next.size() {
        return Err(VisionError::InvalidOption {
            name: "lk.next_pyramid",
            value: f64::from(next.size().width),
            reason: "must be of the previous image's size",
        });
    }
    let forward = track_one(prev, next, from, guess, options);
    let (LkOutcome::Converged(p), Some(fb)) = (forward, options.forward_backward_px) else {
        return Ok(forward);
    };
    Ok(match track_one(next, prev, p.position, from, options) {
        LkOutcome::Converged(back) => {
            let error_px = (back.position - from).norm();
            if error_px <= fb {
                forward
            } else {
                LkOutcome::Lost(LkLoss::ForwardBackward { error_px })
            }
        }
        LkOutcome::Lost(_) => LkOutcome::Lost(LkLoss::ForwardBackward {
            error_px: f64::INFINITY,
        }),
    })
}

/// Whether the window of half-size `r` around `p` lies inside a `w × h` image.
fn window_inside(p: &Vector2<f64>, r: f64, w: usize, h: usize) -> bool {
    p.x.is_finite()
        && p.y.is_finite()
        && p.x - r >= 0.0
        && p.y - r >= 0.0
        && p.x + r <= w as f64 - 1.0
        && p.y + r <= h as f64 - 1.0
}

/// [`track`] without the option check and the backward pass.
fn track_one(
    prev: &Pyramid,
    next: &Pyramid,
    from: Vector2<f64>,
    guess: Vector2<f64>,
    o: &LkOptions,
) -> LkOutcome {
    let base = &prev.levels[0];
    let r = o.half_window as isize;
    let rf = f64::from(o.half_window);
    if !window_inside(&from, rf, base.width, base.height)
        || !guess.x.is_finite()
        || !guess.y.is_finite()
    {
        return LkOutcome::Lost(LkLoss::OutOfImage);
    }
    let top = (o.levels as usize)
        .min(prev.levels.len() - 1)
        .min(next.levels.len() - 1);
    let side = (2 * r + 1) as usize;
    let n = (side * side) as f64;
    let mut template = vec![0.0f32; side * side];
    let mut gx = vec![0.0f32; side * side];
    let mut gy = vec![0.0f32; side * side];
    let mut window = vec![0.0f32; side * side];
    let mut wide = vec![0.0f32; (side + 2) * (side + 2)];
    let scale_top = 0.5f64.powi(top as i32);
    let mut d = (guess - from) * scale_top;
    let mut finest = (0u32, 0.0f64);
    for level in (0..=top).rev() {
        let (pl, nl) = (&prev.levels[level], &next.levels[level]);
        let scale = 0.5f64.powi(level as i32);
        let p = from * scale;
        // The template and its gradient: central differences of the bilinear samples of
        // a grid one pixel larger on each side (the same as sampling at ±1 px).
        pl.sample_grid(p.x - rf - 1.0, p.y - rf - 1.0, side + 2, &mut wide);
        let (mut gxx, mut gxy, mut gyy) = (0.0f32, 0.0f32, 0.0f32);
        let big = side + 2;
        for j in 0..side {
            for i in 0..side {
                let c = (j + 1) * big + i + 1;
                let k = j * side + i;
                template[k] = wide[c];
                let ix = 0.5 * (wide[c + 1] - wide[c - 1]);
                let iy = 0.5 * (wide[c + big] - wide[c - big]);
                gx[k] = ix;
                gy[k] = iy;
                gxx += ix * ix;
                gxy += ix * iy;
                gyy += iy * iy;
            }
        }
        let (gxx, gxy, gyy) = (f64::from(gxx), f64::from(gxy), f64::from(gyy));
        let g = Matrix2::new(gxx, gxy, gxy, gyy);
        let min_eig = 0.5 * (gxx + gyy - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt()) / n;
        if level == 0 && !(min_eig >= o.min_eigenvalue) {
            return LkOutcome::Lost(LkLoss::Singular);
        }
        let Some(g_inv) = g
            .try_inverse()
            .filter(|_| g.determinant() > 1e-9 * (gxx + gyy).powi(2).max(1e-30))
        else {
            return LkOutcome::Lost(LkLoss::Singular);
        };
        let mut converged = false;
        let mut last_step = Vector2::zeros();
        let mut iterations = 0;
        for _ in 0..o.max_iterations {
            iterations += 1;
            let q = p + d;
            // Far outside (the whole window beyond the edge): lost.
            if !window_inside(&q, -rf - 1.0, nl.width, nl.height) {
                return LkOutcome::Lost(LkLoss::OutOfImage);
            }
            nl.sample_grid(q.x - rf, q.y - rf, side, &mut window);
            let (mut bx, mut by) = (0.0f32, 0.0f32);
            for k in 0..side * side {
                let e = template[k] - window[k];
                bx += e * gx[k];
                by += e * gy[k];
            }
            let step = g_inv * Vector2::new(f64::from(bx), f64::from(by));
            if !(step.x.is_finite() && step.y.is_finite()) {
                return LkOutcome::Lost(LkLoss::Singular);
            }
            d += step;
            if step.norm() < o.epsilon {
                converged = true;
                break;
            }
            // An oscillation between two points: their middle, as OpenCV does.
            if iterations > 1 && (step + last_step).norm() < o.epsilon {
                d -= step * 0.5;
                converged = true;
                break;
            }
            last_step = step;
        }
        if level == 0 {
            if !converged {
                return LkOutcome::Lost(LkLoss::NotConverged);
            }
            finest = (iterations, min_eig);
        } else {
            d *= 2.0;
        }
    }
    let position = from + d;
    if !window_inside(&position, rf, base.width, base.height) {
        return LkOutcome::Lost(LkLoss::OutOfImage);
    }
    next.levels[0].sample_grid(position.x - rf, position.y - rf, side, &mut window);
    let residual: f64 = template
        .iter()
        .zip(&window)
        .map(|(t, v)| f64::from((t - v).abs()))
        .sum();
    LkOutcome::Converged(LkPoint {
        position,
        iterations: finest.0,
        residual: residual / n,
        min_eigenvalue: finest.1,
    })
}
