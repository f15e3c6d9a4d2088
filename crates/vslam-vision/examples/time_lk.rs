//! Times pyramidal Lucas–Kanade on a 640×480 synthetic textured image (random
//! overlapping rectangles plus noise, as `time_harris`) shifted by (3.3, −1.2) px,
//! single-threaded: the pyramid of one image, and 200 points (at the image's Harris
//! corners) followed with the default options; prints the best and the median of 20 runs.
//! Run with `cargo run --release -p vslam-vision --example time_lk`.

#![allow(clippy::print_stdout)]

use image::{GrayImage, Luma};
use nalgebra::Vector2;
use vslam_vision::lk::{LkOptions, Pyramid, track};
use vslam_vision::{HarrisOptions, detect_corners};

mod common;

use common::{Rng, time};

/// The texture, its rectangles moved by `(dx, dy)` (whole pixels and a blend for the
/// fraction: enough for timing).
fn texture(w: u32, h: u32, dx: f64, dy: f64) -> GrayImage {
    let mut rng = Rng(7);
    let mut rects = Vec::new();
    for _ in 0..400 {
        let (x0, y0) = (rng.below(w), rng.below(h));
        let (rw, rh) = (4 + rng.below(60), 4 + rng.below(60));
        rects.push((
            f64::from(x0) + dx,
            f64::from(y0) + dy,
            rw,
            rh,
            rng.below(256),
        ));
    }
    GrayImage::from_fn(w, h, |i, j| {
        let (u, v) = (f64::from(i), f64::from(j));
        let mut value = 128;
        for &(x0, y0, rw, rh, g) in &rects {
            if u >= x0 && u < x0 + f64::from(rw) && v >= y0 && v < y0 + f64::from(rh) {
                value = g;
            }
        }
        Luma([value as u8])
    })
}

fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2])
}

fn main() -> Result<(), vslam_vision::VisionError> {
    let (a, b) = (texture(640, 480, 0.0, 0.0), texture(640, 480, 3.3, -1.2));
    let o = LkOptions::default();
    let corners = detect_corners(&a, &HarrisOptions::default())?;
    let points: Vec<Vector2<f64>> = corners
        .iter()
        .take(200)
        .map(|c| Vector2::new(c.x, c.y))
        .collect();
    let (pa, pb) = (Pyramid::new(&a, o.levels), Pyramid::new(&b, o.levels));
    let pyramid: Vec<f64> = (0..20)
        .map(|_| time(|| Pyramid::new(&b, o.levels)))
        .collect();
    let mut converged = 0;
    let tracking: Vec<f64> = (0..20)
        .map(|_| {
            time(|| {
                converged = 0;
                for p in &points {
                    if let Ok(out) = track(&pa, &pb, *p, *p, &o) {
                        converged += usize::from(out.position().is_some());
                    }
                }
            })
        })
        .collect();
    let (pb_best, pb_median) = stats(pyramid);
    let (t_best, t_median) = stats(tracking);
    println!(
        "pyramid ({} levels): best {pb_best:.2} ms, median {pb_median:.2} ms",
        o.levels
    );
    println!(
        "{} points ({converged} converged): best {t_best:.2} ms, median {t_median:.2} ms",
        points.len()
    );
    Ok(())
}
