//! The Harris detector against independent truth: analytically rendered checkerboards
//! with known sub-pixel corners, a direct (non-separable, f64) evaluation of the
//! response, the symmetry of the response under rotation, and properties on random
//! images.

mod common;

use common::*;
use image::{GrayImage, Luma, imageops};
use proptest::prelude::*;
use vslam_vision::{Corner, HarrisOptions, VisionError, detect_corners, harris_response};

/// Options that keep every corner of a small board (no grid limit).
fn all_corners() -> HarrisOptions {
    HarrisOptions {
        per_cell: 1000,
        ..HarrisOptions::default()
    }
}

/// For each true corner, the distance to the nearest detection; and the distance of
/// each detection to the nearest true corner.
fn distances(truth: &[(f64, f64)], found: &[Corner]) -> (Vec<f64>, Vec<f64>) {
    let d = |t: &(f64, f64), c: &Corner| (c.x - t.0).hypot(c.y - t.1);
    let to_found = truth
        .iter()
        .map(|t| found.iter().map(|c| d(t, c)).fold(f64::INFINITY, f64::min))
        .collect();
    let to_truth = found
        .iter()
        .map(|c| truth.iter().map(|t| d(t, c)).fold(f64::INFINITY, f64::min))
        .collect();
    (to_found, to_truth)
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

#[test]
fn checkerboard_corners_are_found_within_a_tenth_of_a_pixel() {
    // Squares of 16 px; the board's corner at a fractional offset (0.3, 0.7). Pixels are
    // the exact area average of the board (the truth does not depend on the renderer).
    let (w, h) = (160, 128);
    let img = checkerboard_exact(w, h, 80.3, 64.7, 16.0);
    let found = detect_corners(&img, &all_corners()).unwrap();
    let truth = checkerboard_corners(w, h, 80.3, 64.7, 16.0, 0.0, 12.0);
    assert_eq!(truth.len(), 9 * 7);
    let (to_found, to_truth) = distances(&truth, &found);
    assert!(
        worst(&to_found) < 0.1,
        "worst error {:.4} px",
        worst(&to_found)
    );
    // Nothing else is reported (the corners 8–12 px from the border are real too).
    assert!(worst(&to_truth) < 0.5, "a spurious corner");
}

#[test]
fn checkerboard_accuracy_holds_at_every_sub_pixel_offset() {
    // 100 offsets on a 0.1 px lattice: the refinement's error depends on where the
    // corner falls between pixel centres (measured worst: 0.024 px).
    let (w, h) = (96, 96);
    let mut all = Vec::new();
    for i in 0..10 {
        for j in 0..10 {
            let (ox, oy) = (48.0 + f64::from(i) / 10.0, 48.0 + f64::from(j) / 10.0);
            let img = checkerboard_exact(w, h, ox, oy, 16.0);
            let found = detect_corners(&img, &all_corners()).unwrap();
            let truth = checkerboard_corners(w, h, ox, oy, 16.0, 0.0, 12.0);
            all.extend(distances(&truth, &found).0);
        }
    }
    assert!(worst(&all) < 0.05, "worst error {:.4} px", worst(&all));
}

#[test]
fn supersampled_and_rotated_checkerboards_agree_within_a_tenth_of_a_pixel() {
    // 8×8 supersampling puts the edges of an axis-aligned board on a 1/8 px lattice
    // (the rendering alone is off by up to 1/16 px), so this is a looser check of the
    // same thing; the rotated board's edges average that out along their length.
    for (angle, ss) in [(0.0, 8), (0.35, 16), (-0.6, 16)] {
        let (w, h) = (160, 128);
        let img = checkerboard_supersampled(w, h, 80.3, 64.7, 16.0, angle, ss);
        let found = detect_corners(&img, &all_corners()).unwrap();
        let truth = checkerboard_corners(w, h, 80.3, 64.7, 16.0, angle, 12.0);
        assert!(truth.len() > 40);
        let to_found = distances(&truth, &found).0;
        assert!(
            worst(&to_found) < 0.1,
            "angle {angle}: worst error {:.4} px",
            worst(&to_found)
        );
        // Every detection is a corner of the board (some lie near the border).
        let near_border = checkerboard_corners(w, h, 80.3, 64.7, 16.0, angle, -4.0);
        let to_truth = distances(&near_border, &found).1;
        assert!(
            worst(&to_truth) < 0.5,
            "angle {angle}: a spurious corner {to_truth:?}"
        );
    }
}

#[test]
fn without_refinement_corners_sit_on_pixel_centres() {
    let img = checkerboard_exact(96, 96, 48.3, 48.7, 16.0);
    let opts = HarrisOptions {
        subpixel: false,
        ..all_corners()
    };
    for c in detect_corners(&img, &opts).unwrap() {
        assert_eq!((c.x.fract(), c.y.fract()), (0.0, 0.0));
    }
}

/// The response evaluated directly: 2-D sums in f64, clamped indices, a 3σ-truncated
/// normalized Gaussian, the Sobel operator / 8.
fn direct_response(img: &GrayImage, k: f64, sigma: f64) -> Vec<f64> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let px = |x: i64, y: i64| {
        f64::from(
            img.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32)
                .0[0],
        ) / 255.0
    };
    let grad = |x: i64, y: i64| {
        let gx = (px(x + 1, y - 1) + 2.0 * px(x + 1, y) + px(x + 1, y + 1))
            - (px(x - 1, y - 1) + 2.0 * px(x - 1, y) + px(x - 1, y + 1));
        let gy = (px(x - 1, y + 1) + 2.0 * px(x, y + 1) + px(x + 1, y + 1))
            - (px(x - 1, y - 1) + 2.0 * px(x, y - 1) + px(x + 1, y - 1));
        (gx / 8.0, gy / 8.0)
    };
    let r = (3.0 * sigma).ceil() as i64;
    let g: Vec<f64> = (-r..=r)
        .map(|d| (-(d * d) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f64 = g.iter().sum();
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for dy in -r..=r {
                for dx in -r..=r {
                    let wt = g[(dy + r) as usize] * g[(dx + r) as usize] / (norm * norm);
                    // The window's pixels are clamped too (a replicated border).
                    let (gx, gy) = grad((x + dx).clamp(0, w - 1), (y + dy).clamp(0, h - 1));
                    a += wt * gx * gx;
                    b += wt * gy * gy;
                    c += wt * gx * gy;
                }
            }
            out.push(a * b - c * c - k * (a + b) * (a + b));
        }
    }
    out
}

#[test]
fn the_response_equals_a_direct_evaluation_of_its_definition() {
    let mut rng = Rng(11);
    let rects = random_rects(&mut rng, 41, 29, 12);
    let img = render_rects(41, 29, &rects, 2, |u, v| (u, v));
    for sigma in [1.0f32, 0.7, 1.6] {
        let map = harris_response(&img, 0.05, sigma).unwrap();
        let want = direct_response(&img, 0.05, f64::from(sigma));
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 1e-5, "{scale}");
        for (got, want) in map.data().iter().zip(&want) {
            assert!(
                (f64::from(*got) - want).abs() < 1e-5 * scale,
                "sigma {sigma}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn the_response_of_a_rotated_image_is_the_rotated_response() {
    let mut rng = Rng(5);
    let img = noise_image(&mut rng, 37, 23);
    let map = harris_response(&img, 0.04, 1.0).unwrap();
    let scale = map.data().iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let (w, h) = (img.width(), img.height());
    // rotate90 (clockwise) sends pixel (x, y) to (h − 1 − y, x); rotate180 to
    // (w − 1 − x, h − 1 − y); rotate270 to (y, w − 1 − x).
    type Place = fn(u32, u32, u32, u32) -> (u32, u32);
    let cases: [(GrayImage, Place); 3] = [
        (imageops::rotate90(&img), |x, y, _, h| (h - 1 - y, x)),
        (imageops::rotate180(&img), |x, y, w, h| {
            (w - 1 - x, h - 1 - y)
        }),
        (imageops::rotate270(&img), |x, y, w, _| (y, w - 1 - x)),
    ];
    for (rotated, place) in cases {
        let rmap = harris_response(&rotated, 0.04, 1.0).unwrap();
        for y in 0..h {
            for x in 0..w {
                let (u, v) = place(x, y, w, h);
                assert_eq!(rotated.get_pixel(u, v), img.get_pixel(x, y));
                let (a, b) = (map.get(x, y).unwrap(), rmap.get(u, v).unwrap());
                assert!((a - b).abs() <= 1e-5 * scale, "({x}, {y}): {a} vs {b}");
            }
        }
    }
}

#[test]
fn the_default_threshold_matches_its_documentation() {
    // A quarter plane of contrast `c` grey levels on 100 whose edges lie at 23.5 + `off`
    // (between pixel centres for off = 0, through them for off = 0.5).
    let corner = |c: f64, off: f64| {
        let cover = |i: u32| (f64::from(i) + 0.5 - (23.5 + off)).clamp(0.0, 1.0);
        GrayImage::from_fn(48, 48, |i, j| {
            Luma([(100.0 + c * cover(i) * cover(j)).round() as u8])
        })
    };
    let top = |img: &GrayImage| {
        let m = harris_response(img, 0.04, 1.0).unwrap();
        m.data().iter().copied().fold(f32::MIN, f32::max)
    };
    let c4 = (155.0f32 / 255.0).powi(4);
    let sharp = top(&corner(155.0, 0.0)) / c4;
    let smooth = top(&corner(155.0, 0.5)) / c4;
    assert!((sharp - 5.2e-3).abs() < 0.1e-3, "{sharp}");
    assert!((smooth - 2.4e-3).abs() < 0.1e-3, "{smooth}");
    let opts = HarrisOptions::default();
    for off in [0.0, 0.5] {
        // 40 grey levels are kept, 28 are not.
        assert_eq!(detect_corners(&corner(40.0, off), &opts).unwrap().len(), 1);
        assert!(
            detect_corners(&corner(28.0, off), &opts)
                .unwrap()
                .is_empty()
        );
    }
    // White noise of σ = 3 grey levels scores far below the threshold.
    let mut rng = Rng(3);
    let noisy = GrayImage::from_fn(128, 128, |_, _| {
        let n: f64 = (0..12).map(|_| rng.uniform()).sum::<f64>() - 6.0;
        Luma([(128.0 + 3.0 * n).round() as u8])
    });
    assert!(top(&noisy) < 3e-8, "{}", top(&noisy));
    assert!(detect_corners(&noisy, &opts).unwrap().is_empty());
}

#[test]
fn the_grid_keeps_the_strongest_corners_of_each_cell() {
    let mut rng = Rng(21);
    let rects = random_rects(&mut rng, 200, 150, 60);
    let img = render_rects(200, 150, &rects, 2, |u, v| (u, v));
    // Without refinement, so that positions are the pixels the grid sorted.
    let all = detect_corners(
        &img,
        &HarrisOptions {
            subpixel: false,
            ..all_corners()
        },
    )
    .unwrap();
    let opts = HarrisOptions {
        grid_cols: 4,
        grid_rows: 3,
        per_cell: 2,
        subpixel: false,
        ..HarrisOptions::default()
    };
    let kept = detect_corners(&img, &opts).unwrap();
    let cell = |c: &Corner| (c.x as u32 * 4 / 200, c.y as u32 * 3 / 150);
    assert!(kept.len() <= 24 && kept.len() >= 12, "{}", kept.len());
    for k in &kept {
        let in_cell = all
            .iter()
            .filter(|c| cell(c) == cell(k) && c.response > k.response);
        assert!(
            in_cell.count() < 2,
            "a weaker corner was kept over two stronger ones"
        );
    }
    // Sorted by decreasing response.
    assert!(kept.windows(2).all(|p| p[0].response >= p[1].response));
}

#[test]
fn invalid_options_are_refused_by_name() {
    let img = GrayImage::new(10, 10);
    let cases = [
        (
            HarrisOptions {
                k: 0.3,
                ..Default::default()
            },
            "harris.k",
        ),
        (
            HarrisOptions {
                sigma: 0.0,
                ..Default::default()
            },
            "harris.sigma",
        ),
        (
            HarrisOptions {
                sigma: f32::NAN,
                ..Default::default()
            },
            "harris.sigma",
        ),
        (
            HarrisOptions {
                threshold: -1.0,
                ..Default::default()
            },
            "harris.threshold",
        ),
        (
            HarrisOptions {
                grid_cols: 0,
                ..Default::default()
            },
            "harris.grid_cols",
        ),
        (
            HarrisOptions {
                per_cell: 0,
                ..Default::default()
            },
            "harris.per_cell",
        ),
    ];
    for (opts, name) in cases {
        let err = detect_corners(&img, &opts).unwrap_err();
        assert!(
            matches!(err, VisionError::InvalidOption { name: n, .. } if n == name),
            "{err}"
        );
        assert!(err.to_string().contains(name));
    }
    assert!(harris_response(&img, f32::INFINITY, 1.0).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn random_images_give_sane_corners(
        w in 0u32..40,
        h in 0u32..40,
        seed in any::<u64>(),
        border in 0u32..6,
        nms_radius in 0u32..5,
        grid_cols in 1u32..5,
        grid_rows in 1u32..5,
        per_cell in 1u32..4,
        sigma in 0.3f32..3.0,
        subpixel in any::<bool>(),
    ) {
        let mut rng = Rng(seed | 1);
        let img = noise_image(&mut rng, w, h);
        let opts = HarrisOptions {
            border, nms_radius, grid_cols, grid_rows, per_cell, sigma, subpixel,
            threshold: 0.0,
            ..HarrisOptions::default()
        };
        let map = harris_response(&img, opts.k, sigma).unwrap();
        prop_assert_eq!(map.data().len(), (w * h) as usize);
        prop_assert!(map.data().iter().all(|v| v.is_finite()));
        let corners = detect_corners(&img, &opts).unwrap();
        prop_assert!(corners.len() as u32 <= grid_cols * grid_rows * per_cell);
        for c in &corners {
            prop_assert!(c.x >= 0.0 && c.x <= f64::from(w) - 1.0, "x {}", c.x);
            prop_assert!(c.y >= 0.0 && c.y <= f64::from(h) - 1.0, "y {}", c.y);
            prop_assert!(c.response.is_finite() && c.response > 0.0);
        }
    }
}

#[test]
fn tiny_and_empty_images_give_no_corners() {
    for (w, h) in [(0, 0), (1, 1), (3, 7), (7, 3), (0, 5), (17, 17)] {
        let img = GrayImage::from_fn(w, h, |i, j| Luma([((i * 31 + j * 17) % 256) as u8]));
        assert!(
            detect_corners(&img, &HarrisOptions::default())
                .unwrap()
                .is_empty()
        );
        assert_eq!(
            harris_response(&img, 0.04, 1.0).unwrap().data().len(),
            (w * h) as usize
        );
    }
}
