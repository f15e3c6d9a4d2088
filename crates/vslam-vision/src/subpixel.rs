//! Sub-pixel refinement of a corner found at an integer pixel.
//!
//! Two steps:
//! 1. The least-squares 2-D quadratic over the 3×3 response neighbourhood; its peak's
//!    offset is clamped to ±0.5 px per axis. On its own this is not accurate enough: the
//!    Harris response of an X-junction (a checkerboard's corner) with σ = 1 has a flat
//!    top whose maximum can lie a pixel from the junction along a diagonal, and that of an
//!    L-corner is shifted into the corner. Measured on an anti-aliased checkerboard offset
//!    by (0.3, 0.7) px: 0.33 px worst error.
//! 2. From there, the gradient-orthogonality estimate (Förstner; OpenCV's
//!    `cornerSubPix`) on the image itself: every image gradient `g_i` near a corner `q`
//!    is orthogonal to the line from its pixel `p_i` to `q`, so `q` solves
//!    `Σ w_i (g_i g_iᵀ / |g_i|) (q − p_i) = 0` in closed form; it is iterated with
//!    weights `w_i` centred at the current estimate. The result is kept only if the
//!    normal matrix is well conditioned (not an edge) and the corner moved at most
//!    [`MAX_SHIFT`] px per axis from the detected pixel; otherwise the quadratic's peak is
//!    kept.
//!
//! Three details make the second step accurate to a few hundredths of a pixel on sharp
//! (aliased) images, where a textbook version is biased by up to 0.1 px depending on the
//! corner's sub-pixel position:
//! - each gradient term is weighted by `1/|g|` (so by `|g|`, not `|g|²`): across a
//!   pixel-integrated edge the first moment of the sampled derivative is exactly the edge
//!   position, the second is not;
//! - the image is smoothed by a Gaussian of σ = [`BLUR_SIGMA`] before its (Sobel)
//!   gradients are taken, which makes the sampled gradient field smooth enough for sums
//!   over pixels to stand for integrals near the junction;
//! - the weights are separable, `w(dx)·w(dy)` with `w(t) = exp(−t²/2σ²) − exp(−4.5)` for
//!   `|t| < 3σ` (σ = [`WINDOW_SIGMA`]) and 0 beyond: smooth and of compact support, so
//!   the window (3σ + 0.5 px around the rounded estimate) never truncates them.
//!
//! Measured on checkerboards of 16 px squares (the crate's `tests/harris.rs`): exact
//! (area-integrated) renderings at 100 sub-pixel offsets, 0.024 px worst error (0.007 px
//! at the offset (0.3, 0.7), where the integer maximum alone is 0.99 px off and the
//! quadratic peak 0.33 px); 8×8-supersampled, 0.063 px (most of it the rendering's own
//! 1/16 px quantization of the edges); rotated by 20° and 16×16-supersampled, 0.056 px.
//! L-corners of an exact bright square: 0.072 px worst, 0.022 px mean per axis, into
//! the corner.

use crate::harris::ResponseMap;
use image::GrayImage;

/// Standard deviation in pixels of the refinement's window weights.
pub const WINDOW_SIGMA: f64 = 1.5;
/// Radius in pixels of the refinement's window: 3σ + 0.5, rounded up.
pub const WINDOW_RADIUS: usize = 5;
/// exp(−4.5): the window weight at 3σ, subtracted so that the weights reach 0 there.
const WEIGHT_FLOOR: f64 = 0.011_108_996_538_242_306;
/// Standard deviation in pixels of the smoothing before the refinement's gradients.
pub const BLUR_SIGMA: f64 = 1.0;
/// Radius of the smoothing kernel (3σ).
const BLUR_RADIUS: usize = 3;
/// Largest move per axis from the detected pixel that the refinement may make.
pub const MAX_SHIFT: f64 = 1.5;
/// Steps at most; it stops earlier once a step is below [`TOLERANCE`] px.
const MAX_ITERATIONS: usize = 20;
/// Step size in pixels below which the iteration stops.
const TOLERANCE: f64 = 1e-3;
/// Smallest accepted ratio of the normal matrix's eigenvalues (about det / tr²): an
/// edge, whose position along itself is undetermined, has one near zero.
const MIN_EIGEN_RATIO: f64 = 1e-2;

/// Radius of the gradient grid around the detected pixel: the window may move by up to
/// 2 px (a rounded [`MAX_SHIFT`]).
const GRID_RADIUS: usize = WINDOW_RADIUS + 2;
const GRID_SIDE: usize = 2 * GRID_RADIUS + 1;
/// Radius of the smoothed region: the grid and its Sobel stencil.
const SMOOTH_RADIUS: usize = GRID_RADIUS + 1;
const SMOOTH_SIDE: usize = 2 * SMOOTH_RADIUS + 1;
/// Radius of the raw region read from the image (borders replicated).
const RAW_RADIUS: usize = SMOOTH_RADIUS + BLUR_RADIUS;
const RAW_SIDE: usize = 2 * RAW_RADIUS + 1;

/// The offset (dx, dy) of the refined corner from the pixel `(x, y)`.
pub(crate) fn refine(img: &GrayImage, map: &ResponseMap, x: u32, y: u32) -> (f64, f64) {
    let start = quadratic_peak(map, x, y);
    orthogonality(img, x, y, start).unwrap_or(start)
}

/// Peak of the least-squares quadratic `a + b·x + c·y + d·x² + e·xy + f·y²` over the
/// 3×3 neighbourhood, clamped to ±0.5 per axis; (0, 0) where the fit has no maximum or
/// the neighbourhood leaves the image.
pub(crate) fn quadratic_peak(map: &ResponseMap, x: u32, y: u32) -> (f64, f64) {
    let (w, h) = (map.width(), map.height());
    if x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
        return (0.0, 0.0);
    }
    let d = map.data();
    let (mut sx, mut sy, mut sxx, mut syy, mut sxy, mut s) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (j, dy) in (-1i32..=1).enumerate() {
        let row = (y as usize + j - 1) * w as usize;
        for (i, dx) in (-1i32..=1).enumerate() {
            let v = f64::from(d[row + x as usize + i - 1]);
            let (fx, fy) = (f64::from(dx), f64::from(dy));
            s += v;
            sx += fx * v;
            sy += fy * v;
            sxx += fx * fx * v;
            syy += fy * fy * v;
            sxy += fx * fy * v;
        }
    }
    // Orthogonal basis over the 3×3 grid: x, y (Σ² = 6), x² − 2/3, y² − 2/3 (Σ² = 2),
    // xy (Σ² = 4).
    let b = sx / 6.0;
    let c = sy / 6.0;
    let dd = (sxx - 2.0 / 3.0 * s) / 2.0;
    let ff = (syy - 2.0 / 3.0 * s) / 2.0;
    let e = sxy / 4.0;
    // Stationary point: b + 2d·x + e·y = 0, c + e·x + 2f·y = 0; a maximum needs a
    // negative definite Hessian.
    let (h11, h12, h22) = (2.0 * dd, e, 2.0 * ff);
    let det = h11 * h22 - h12 * h12;
    if !(h11 < 0.0 && det > 0.0) {
        return (0.0, 0.0);
    }
    let ox = (-h22 * b + h12 * c) / det;
    let oy = (h12 * b - h11 * c) / det;
    (ox.clamp(-0.5, 0.5), oy.clamp(-0.5, 0.5))
}

/// Per grid pixel, the terms `g gᵀ / |g|` of the normal equations (row-major).
struct Terms {
    m11: [f32; GRID_SIDE * GRID_SIDE],
    m12: [f32; GRID_SIDE * GRID_SIDE],
    m22: [f32; GRID_SIDE * GRID_SIDE],
}

/// The normalized Gaussian smoothing kernel.
fn blur_kernel() -> [f32; 2 * BLUR_RADIUS + 1] {
    let mut kernel = [0.0f64; 2 * BLUR_RADIUS + 1];
    for (i, k) in kernel.iter_mut().enumerate() {
        let d = i as f64 - BLUR_RADIUS as f64;
        *k = (-d * d / (2.0 * BLUR_SIGMA * BLUR_SIGMA)).exp();
    }
    let sum: f64 = kernel.iter().sum();
    kernel.map(|k| (k / sum) as f32)
}

/// `dst += k · src`, elementwise.
fn axpy(dst: &mut [f32], k: f32, src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += k * s;
    }
}

/// The gradient terms on the grid around `(x, y)`: Sobel of the smoothed image, whose
/// borders are replicated.
fn terms(img: &GrayImage, x: u32, y: u32) -> Terms {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let raw = img.as_raw();
    let kernel = blur_kernel();
    let (cx, cy) = (x as usize, y as usize);
    let clamp = |c: usize, i: usize, n: usize| (c + i).saturating_sub(RAW_RADIUS).min(n - 1);
    let cols: [usize; RAW_SIDE] = std::array::from_fn(|i| clamp(cx, i, w));
    let mut px = [0.0f32; RAW_SIDE * RAW_SIDE];
    for (j, dst) in px.chunks_exact_mut(RAW_SIDE).enumerate() {
        let line = &raw[clamp(cy, j, h) * w..][..w];
        for (d, &c) in dst.iter_mut().zip(&cols) {
            *d = f32::from(line[c]);
        }
    }
    // Rows first: RAW_SIDE rows × SMOOTH_SIDE columns; then the columns.
    let mut rows = [0.0f32; RAW_SIDE * SMOOTH_SIDE];
    for (dst, src) in rows
        .chunks_exact_mut(SMOOTH_SIDE)
        .zip(px.chunks_exact(RAW_SIDE))
    {
        for (t, &k) in kernel.iter().enumerate() {
            axpy(dst, k, &src[t..t + SMOOTH_SIDE]);
        }
    }
    let mut s = [0.0f32; SMOOTH_SIDE * SMOOTH_SIDE];
    for (j, dst) in s.chunks_exact_mut(SMOOTH_SIDE).enumerate() {
        for (t, &k) in kernel.iter().enumerate() {
            axpy(dst, k, &rows[(j + t) * SMOOTH_SIDE..][..SMOOTH_SIDE]);
        }
    }
    let mut out = Terms {
        m11: [0.0; GRID_SIDE * GRID_SIDE],
        m12: [0.0; GRID_SIDE * GRID_SIDE],
        m22: [0.0; GRID_SIDE * GRID_SIDE],
    };
    let (mut sv, mut dv) = ([0.0f32; SMOOTH_SIDE], [0.0f32; SMOOTH_SIDE]);
    for j in 0..GRID_SIDE {
        // Grid row j is smoothed row j + 1; grid column i is smoothed column i + 1.
        let up = &s[j * SMOOTH_SIDE..][..SMOOTH_SIDE];
        let mid = &s[(j + 1) * SMOOTH_SIDE..][..SMOOTH_SIDE];
        let down = &s[(j + 2) * SMOOTH_SIDE..][..SMOOTH_SIDE];
        for i in 0..SMOOTH_SIDE {
            sv[i] = up[i] + 2.0 * mid[i] + down[i];
            dv[i] = down[i] - up[i];
        }
        let base = j * GRID_SIDE;
        for i in 0..GRID_SIDE {
            let gx = sv[i + 2] - sv[i];
            let gy = dv[i] + 2.0 * dv[i + 1] + dv[i + 2];
            let m2 = gx * gx + gy * gy;
            let inv = if m2 > 0.0 { 1.0 / m2.sqrt() } else { 0.0 };
            out.m11[base + i] = gx * gx * inv;
            out.m12[base + i] = gx * gy * inv;
            out.m22[base + i] = gy * gy * inv;
        }
    }
    out
}

const WINDOW_SIDE: usize = 2 * WINDOW_RADIUS + 1;

/// The 1-D window weights at the offsets `−R..=R` from `round(q)`, for the estimate `q`.
fn weights(q: f64) -> [f32; WINDOW_SIDE] {
    let r = q.round();
    let inv_two_s2 = 1.0 / (2.0 * WINDOW_SIGMA * WINDOW_SIGMA);
    std::array::from_fn(|i| {
        let e = r + i as f64 - WINDOW_RADIUS as f64 - q;
        (((-e * e * inv_two_s2).exp() - WEIGHT_FLOOR) as f32).max(0.0)
    })
}

/// One step of the fixed-point iteration: the solution of the normal equations with the
/// weights centred at `q`; `None` if they are ill-conditioned.
fn step(t: &Terms, q: (f64, f64)) -> Option<(f64, f64)> {
    let (wx, wy) = (weights(q.0), weights(q.1));
    // Grid column and row of the window's first pixel (|q| ≤ MAX_SHIFT keeps the window
    // inside the grid).
    let x0 = (q.0.round() as i64 + (GRID_RADIUS - WINDOW_RADIUS) as i64) as usize;
    let y0 = (q.1.round() as i64 + (GRID_RADIUS - WINDOW_RADIUS) as i64) as usize;
    // Offset of a window index from the detected pixel.
    let off = |start: usize, i: usize| (start + i) as f32 - GRID_RADIUS as f32;
    // Column sums over the window's rows: Σ_j w_j m(j, i) and Σ_j w_j y_j m(j, i).
    let (mut c11, mut c12, mut c22) = (
        [0.0f32; WINDOW_SIDE],
        [0.0; WINDOW_SIDE],
        [0.0; WINDOW_SIDE],
    );
    let (mut d12, mut d22) = ([0.0f32; WINDOW_SIDE], [0.0; WINDOW_SIDE]);
    for (j, &wj) in wy.iter().enumerate() {
        let k = (y0 + j) * GRID_SIDE + x0;
        let wy_j = wj * off(y0, j);
        let (r11, r12, r22) = (
            &t.m11[k..k + WINDOW_SIDE],
            &t.m12[k..k + WINDOW_SIDE],
            &t.m22[k..k + WINDOW_SIDE],
        );
        axpy(&mut c11, wj, r11);
        axpy(&mut c12, wj, r12);
        axpy(&mut c22, wj, r22);
        axpy(&mut d12, wy_j, r12);
        axpy(&mut d22, wy_j, r22);
    }
    let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..WINDOW_SIDE {
        let wi = f64::from(wx[i]);
        let wxi = wi * f64::from(off(x0, i));
        a11 += wi * f64::from(c11[i]);
        a12 += wi * f64::from(c12[i]);
        a22 += wi * f64::from(c22[i]);
        b1 += wxi * f64::from(c11[i]) + wi * f64::from(d12[i]);
        b2 += wxi * f64::from(c12[i]) + wi * f64::from(d22[i]);
    }
    let det = a11 * a22 - a12 * a12;
    let tr = a11 + a22;
    if !(tr > 0.0 && det > MIN_EIGEN_RATIO * tr * tr) {
        return None;
    }
    Some(((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det))
}

/// The gradient-orthogonality refinement from `start` (an offset from `(x, y)`); `None`
/// where it is ill-conditioned or leaves the allowed shift.
///
/// The fixed-point iteration converges linearly (each step shrinks the error by about
/// half), so every third iterate is extrapolated per axis by Aitken's Δ² when the last
/// two steps shrink geometrically; the fixed point is the same, reached in fewer steps.
fn orthogonality(img: &GrayImage, x: u32, y: u32, start: (f64, f64)) -> Option<(f64, f64)> {
    let t = terms(img, x, y);
    let inside = |q: (f64, f64)| q.0.abs() <= MAX_SHIFT && q.1.abs() <= MAX_SHIFT;
    let mut q = start;
    // The last two iterates since the last extrapolation.
    let mut first = None;
    for _ in 0..MAX_ITERATIONS {
        let next = step(&t, q)?;
        if !inside(next) {
            return None;
        }
        if (next.0 - q.0).abs().max((next.1 - q.1).abs()) < TOLERANCE {
            return Some(next);
        }
        match first.take() {
            None => {
                first = Some(q);
                q = next;
            }
            Some(q0) => {
                let ext = (aitken(q0.0, q.0, next.0), aitken(q0.1, q.1, next.1));
                q = if inside(ext) { ext } else { next };
            }
        }
    }
    Some(q)
}

/// Aitken's Δ² extrapolation of the iterates `a, b, c` of a linearly converging
/// sequence; `c` itself unless the steps shrink by a ratio of magnitude below 0.9.
fn aitken(a: f64, b: f64, c: f64) -> f64 {
    let (d1, d2) = (b - a, c - b);
    if d1 == 0.0 || !((d2 / d1).abs() < 0.9) {
        return c;
    }
    c - d2 * d2 / (d2 - d1)
}
