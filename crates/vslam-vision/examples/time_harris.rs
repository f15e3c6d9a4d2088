//! Times the detector on a 640×480 synthetic textured image (random overlapping
//! rectangles of random grey levels, plus noise), single-threaded, and prints the best
//! and the median of many runs of each stage. Run with
//! `cargo run --release -p vslam-vision --example time_harris`.

#![allow(clippy::print_stdout)]

use image::{GrayImage, Luma};
use nalgebra::{Matrix2, Vector2};
use vslam_vision::{
    HarrisOptions, MatchOptions, Patch, Prediction, describe, detect_corners, harris_response,
    match_predictions, patch,
};

mod common;

use common::{Rng, time};

fn texture(w: u32, h: u32, seed: u64) -> GrayImage {
    let mut rng = Rng(seed);
    let mut img = GrayImage::from_pixel(w, h, Luma([128]));
    for _ in 0..400 {
        let (x0, y0) = (rng.below(w), rng.below(h));
        let (rw, rh) = (4 + rng.below(60), 4 + rng.below(60));
        let v = rng.below(256) as u8;
        for y in y0..(y0 + rh).min(h) {
            for x in x0..(x0 + rw).min(w) {
                img.put_pixel(x, y, Luma([v]));
            }
        }
    }
    for p in img.pixels_mut() {
        let n = rng.below(7) as i32 - 3;
        p.0[0] = (i32::from(p.0[0]) + n).clamp(0, 255) as u8;
    }
    img
}

fn main() -> Result<(), vslam_vision::VisionError> {
    let img = texture(640, 480, 7);
    let opts = HarrisOptions::default();
    let coarse = HarrisOptions {
        subpixel: false,
        ..opts
    };
    let corners = detect_corners(&img, &opts)?;
    let with_patch = describe(&img, &corners, patch::DEFAULT_RADIUS)
        .iter()
        .flatten()
        .count();
    let runs = 300;
    let mut t: [Vec<f64>; 5] = Default::default();
    for _ in 0..runs {
        t[0].push(time(|| harris_response(&img, opts.k, opts.sigma)));
        t[1].push(time(|| detect_corners(&img, &coarse)));
        t[2].push(time(|| detect_corners(&img, &opts)));
        t[3].push(time(|| describe(&img, &corners, patch::DEFAULT_RADIUS)));
        t[4].push(time(|| {
            detect_corners(&img, &opts).map(|c| describe(&img, &c, patch::DEFAULT_RADIUS))
        }));
    }
    let names = [
        "harris_response",
        "detect_corners, no sub-pixel",
        "detect_corners",
        "describe",
        "detect_corners + describe",
    ];
    println!(
        "640x480, {} corners ({with_patch} with patches), {runs} runs:",
        corners.len()
    );
    for (name, mut v) in names.iter().zip(t) {
        v.sort_by(f64::total_cmp);
        println!(
            "  {name:30} best {:6.3} ms, median {:6.3} ms",
            v[0],
            v[runs / 2]
        );
    }
    // Matching: 100 predictions against 500 corners (the corners of a detector run
    // without the grid limit), ellipses of σ = 3–15 px, templates from the image.
    let many = detect_corners(
        &img,
        &HarrisOptions {
            per_cell: 20,
            ..opts
        },
    )?;
    let many: Vec<_> = many.into_iter().take(500).collect();
    let patches = describe(&img, &many, patch::DEFAULT_RADIUS);
    let mut rng = Rng(3);
    let (mut preds, mut templates): (Vec<Prediction>, Vec<&Patch>) = (Vec::new(), Vec::new());
    for (i, (c, p)) in many.iter().zip(&patches).enumerate().step_by(5).take(100) {
        let Some(p) = p else { continue };
        let sigma = 3.0 + f64::from(rng.below(12));
        let z = Vector2::new(c.x + f64::from(rng.below(5)) - 2.0, c.y);
        preds.push(Prediction {
            id: i as u64,
            z,
            s: Matrix2::identity() * sigma * sigma,
        });
        templates.push(p);
    }
    let mut m = Vec::new();
    let mut found = 0;
    for _ in 0..runs {
        m.push(time(|| {
            let r = match_predictions(
                &preds,
                &templates,
                &many,
                &patches,
                &MatchOptions::default(),
            );
            found = r.as_ref().map_or(0, Vec::len);
            r
        }));
    }
    m.sort_by(f64::total_cmp);
    println!(
        "match_predictions, {} predictions x {} corners ({found} matched): best {:6.3} ms, median {:6.3} ms",
        preds.len(),
        many.len(),
        m[0],
        m[runs / 2]
    );
    Ok(())
}
