//! Test support: synthetic images with known geometry, rendered independently of the
//! crate (exact pixel-area integration or supersampling), and a tiny deterministic
//! random generator.

#![allow(dead_code)] // each test file uses a part

use image::{GrayImage, Luma};

/// xorshift64*: deterministic, enough for textures and random positions.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Uniform in 0..n (n > 0; the modulo bias is irrelevant for textures).
    pub fn below(&mut self, n: u32) -> u32 {
        (self.next_u64() % u64::from(n)) as u32
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// Maps an intensity in [0, 1] to grey levels 40..=215.
fn grey(f: f64) -> Luma<u8> {
    Luma([(40.0 + 175.0 * f).round() as u8])
}

/// The average over the pixel `[i − ½, i + ½]` of the ±1 square wave of period
/// `2·square` that is +1 on `[origin, origin + square)`.
fn square_wave_average(i: f64, origin: f64, square: f64) -> f64 {
    // F is the integral of the wave: a triangle wave.
    let f = |t: f64| {
        let x = (t - origin) / square;
        let k = x.floor();
        let r = x - k;
        square
            * if (k as i64).rem_euclid(2) == 0 {
                r
            } else {
                1.0 - r
            }
    };
    f(i + 0.5) - f(i - 0.5)
}

/// An axis-aligned checkerboard with squares of `square` px and a corner at
/// `(ox, oy)`, each pixel the exact average of the board over its area (the board is
/// the product of two square waves, so the average is the product of their averages).
pub fn checkerboard_exact(w: u32, h: u32, ox: f64, oy: f64, square: f64) -> GrayImage {
    GrayImage::from_fn(w, h, |i, j| {
        let p = square_wave_average(f64::from(i), ox, square)
            * square_wave_average(f64::from(j), oy, square);
        grey((1.0 - p) / 2.0)
    })
}

/// A checkerboard with squares of `square` px, rotated by `angle` about its corner at
/// `(ox, oy)`, each pixel the mean of `ss × ss` samples.
pub fn checkerboard_supersampled(
    w: u32,
    h: u32,
    ox: f64,
    oy: f64,
    square: f64,
    angle: f64,
    ss: u32,
) -> GrayImage {
    let (s, c) = angle.sin_cos();
    GrayImage::from_fn(w, h, |i, j| {
        let mut dark = 0u32;
        for a in 0..ss {
            for b in 0..ss {
                let u = f64::from(i) - 0.5 + (f64::from(a) + 0.5) / f64::from(ss) - ox;
                let v = f64::from(j) - 0.5 + (f64::from(b) + 0.5) / f64::from(ss) - oy;
                let (p, q) = (c * u + s * v, -s * u + c * v);
                let k = (p / square).floor() as i64 + (q / square).floor() as i64;
                dark += k.rem_euclid(2) as u32;
            }
        }
        grey(f64::from(dark) / f64::from(ss * ss))
    })
}

/// The true corners `(u, v)` of [`checkerboard_supersampled`] (or, with `angle = 0`,
/// [`checkerboard_exact`]) at least `margin` px inside the image.
pub fn checkerboard_corners(
    w: u32,
    h: u32,
    ox: f64,
    oy: f64,
    square: f64,
    angle: f64,
    margin: f64,
) -> Vec<(f64, f64)> {
    let (s, c) = angle.sin_cos();
    let n = (f64::from(w.max(h)) / square).ceil() as i64 + 2;
    let mut out = Vec::new();
    for m in -2 * n..=2 * n {
        for k in -2 * n..=2 * n {
            let (p, q) = (square * m as f64, square * k as f64);
            let (u, v) = (ox + c * p - s * q, oy + s * p + c * q);
            let (hi_u, hi_v) = (f64::from(w) - 1.0 - margin, f64::from(h) - 1.0 - margin);
            if u >= margin && v >= margin && u <= hi_u && v <= hi_v {
                out.push((u, v));
            }
        }
    }
    out
}

/// A rectangle of intensity `level` (in [0, 1]), `[x0, x1] × [y0, y1]` rotated by
/// `angle` about its centre.
#[derive(Debug, Clone, Copy)]
pub struct Rect {
    /// Left edge, u.
    pub x0: f64,
    /// Top edge, v.
    pub y0: f64,
    /// Right edge.
    pub x1: f64,
    /// Bottom edge.
    pub y1: f64,
    /// Intensity.
    pub level: f64,
    /// Rotation about the centre, radians.
    pub angle: f64,
}

/// `n` random rectangles of 6–40 px over a `w × h` image, at random angles.
pub fn random_tilted_rects(rng: &mut Rng, w: u32, h: u32, n: usize) -> Vec<Rect> {
    let mut rects = random_rects(rng, w, h, n);
    for r in &mut rects {
        r.angle = rng.range(-1.5, 1.5);
    }
    rects
}

/// `n` random axis-aligned rectangles of 6–40 px over a `w × h` image.
pub fn random_rects(rng: &mut Rng, w: u32, h: u32, n: usize) -> Vec<Rect> {
    (0..n)
        .map(|_| {
            let (x0, y0) = (
                rng.range(-20.0, f64::from(w)),
                rng.range(-20.0, f64::from(h)),
            );
            Rect {
                x0,
                y0,
                x1: x0 + rng.range(6.0, 40.0),
                y1: y0 + rng.range(6.0, 40.0),
                level: rng.uniform(),
                angle: 0.0,
            }
        })
        .collect()
}

/// A rectangle prepared for rendering: its centre, rotation and bounding box.
struct Prepared {
    rect: Rect,
    centre: (f64, f64),
    sin_cos: (f64, f64),
    bbox: (f64, f64, f64, f64),
}

impl Prepared {
    fn new(rect: Rect) -> Prepared {
        let centre = ((rect.x0 + rect.x1) / 2.0, (rect.y0 + rect.y1) / 2.0);
        let r = (rect.x1 - rect.x0).hypot(rect.y1 - rect.y0) / 2.0;
        Prepared {
            rect,
            centre,
            sin_cos: rect.angle.sin_cos(),
            bbox: (centre.0 - r, centre.1 - r, centre.0 + r, centre.1 + r),
        }
    }

    fn contains(&self, x: f64, y: f64) -> bool {
        if x < self.bbox.0 || y < self.bbox.1 || x > self.bbox.2 || y > self.bbox.3 {
            return false;
        }
        let ((cx, cy), (s, c)) = (self.centre, self.sin_cos);
        let (dx, dy) = (x - cx, y - cy);
        let (u, v) = (c * dx + s * dy + cx, -s * dx + c * dy + cy);
        let r = &self.rect;
        u >= r.x0 && u < r.x1 && v >= r.y0 && v < r.y1
    }
}

/// The rectangles painted in order over a mid-grey background, under the map
/// `image point ↦ scene point`, each pixel the mean of `ss × ss` samples.
pub fn render_rects(
    w: u32,
    h: u32,
    rects: &[Rect],
    ss: u32,
    to_scene: impl Fn(f64, f64) -> (f64, f64),
) -> GrayImage {
    let prepared: Vec<Prepared> = rects.iter().map(|r| Prepared::new(*r)).collect();
    GrayImage::from_fn(w, h, |i, j| {
        let mut sum = 0.0;
        for a in 0..ss {
            for b in 0..ss {
                let u = f64::from(i) - 0.5 + (f64::from(a) + 0.5) / f64::from(ss);
                let v = f64::from(j) - 0.5 + (f64::from(b) + 0.5) / f64::from(ss);
                let (x, y) = to_scene(u, v);
                let level = prepared
                    .iter()
                    .rev()
                    .find(|p| p.contains(x, y))
                    .map_or(0.5, |p| p.rect.level);
                sum += level;
            }
        }
        grey(sum / f64::from(ss * ss))
    })
}

/// A random image of uniform grey levels.
pub fn noise_image(rng: &mut Rng, w: u32, h: u32) -> GrayImage {
    GrayImage::from_fn(w, h, |_, _| Luma([(rng.next_u64() >> 56) as u8]))
}
