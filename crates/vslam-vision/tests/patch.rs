//! The patch descriptor: NCC's invariances, the border and flatness rules, and the
//! measurement behind sampling the patch bilinearly at the sub-pixel position.

mod common;

use common::*;
use image::{GrayImage, Luma};
use vslam_vision::{Corner, HarrisOptions, Patch, describe, detect_corners, ncc};

fn textured(seed: u64, w: u32, h: u32) -> GrayImage {
    let mut rng = Rng(seed);
    let rects = random_rects(&mut rng, w, h, 40);
    render_rects(w, h, &rects, 2, |u, v| (u, v))
}

#[test]
fn ncc_is_one_for_the_same_patch_and_minus_one_for_the_inverted_one() {
    let img = textured(1, 64, 64);
    let inverted = GrayImage::from_fn(64, 64, |i, j| Luma([255 - img.get_pixel(i, j).0[0]]));
    for (x, y) in [(20.0, 20.0), (31.4, 40.6), (40.0, 33.25)] {
        let a = Patch::sample(&img, x, y, 5).unwrap();
        let b = Patch::sample(&inverted, x, y, 5).unwrap();
        assert!((ncc(&a, &a) - 1.0).abs() < 1e-5);
        assert!((ncc(&a, &b) + 1.0).abs() < 1e-5);
        // Unit norm and zero mean.
        let norm: f32 = a.values().iter().map(|v| v * v).sum();
        let mean: f32 = a.values().iter().sum::<f32>() / a.values().len() as f32;
        assert!((norm - 1.0).abs() < 1e-5 && mean.abs() < 1e-6);
        assert_eq!(a.values().len(), 121);
    }
}

#[test]
fn ncc_ignores_brightness_and_contrast() {
    // Grey levels in 0..=100, so that 2·I + 30 and I / 2 + 100 stay exact enough.
    let base = GrayImage::from_fn(48, 48, |i, j| Luma([((i * 7 + j * j * 3) % 101) as u8]));
    let brighter = GrayImage::from_fn(48, 48, |i, j| Luma([2 * base.get_pixel(i, j).0[0] + 30]));
    let flatter = GrayImage::from_fn(48, 48, |i, j| Luma([base.get_pixel(i, j).0[0] / 2 + 100]));
    let a = Patch::sample(&base, 24.0, 24.0, 5).unwrap();
    let b = Patch::sample(&brighter, 24.0, 24.0, 5).unwrap();
    let c = Patch::sample(&flatter, 24.0, 24.0, 5).unwrap();
    assert!((ncc(&a, &b) - 1.0).abs() < 1e-5, "{}", ncc(&a, &b));
    // Halving rounds (I / 2 drops a bit): still nearly 1.
    assert!(ncc(&a, &c) > 0.99, "{}", ncc(&a, &c));
    // A different place is not similar.
    let d = Patch::sample(&base, 14.0, 30.0, 5).unwrap();
    assert!(ncc(&a, &d) < 0.9);
}

#[test]
fn patches_exist_exactly_where_they_fit_and_not_on_flat_ground() {
    let img = textured(2, 40, 30);
    // radius ≤ x ≤ w − 1 − radius.
    assert!(Patch::sample(&img, 5.0, 5.0, 5).is_some());
    assert!(Patch::sample(&img, 34.0, 24.0, 5).is_some());
    assert!(Patch::sample(&img, 4.99, 10.0, 5).is_none());
    assert!(Patch::sample(&img, 34.01, 10.0, 5).is_none());
    assert!(Patch::sample(&img, 10.0, 24.5, 5).is_none());
    assert!(Patch::sample(&img, f64::NAN, 10.0, 5).is_none());
    assert!(Patch::sample(&img, 10.0, f64::INFINITY, 5).is_none());
    assert!(Patch::sample(&img, 10.0, 10.0, u32::MAX).is_none());
    let flat = GrayImage::from_pixel(40, 30, Luma([77]));
    assert!(Patch::sample(&flat, 20.0, 15.0, 5).is_none());
    // Different radii cannot match.
    let a = Patch::sample(&img, 20.0, 15.0, 5).unwrap();
    let b = Patch::sample(&img, 20.0, 15.0, 4).unwrap();
    assert_eq!(ncc(&a, &b), -1.0);
    assert!(Patch::from_intensities(1, vec![0.0; 8]).is_none());
    assert!(Patch::from_intensities(1, vec![0.5; 9]).is_none());
}

#[test]
fn describe_gives_one_entry_per_corner() {
    let img = textured(3, 64, 48);
    let corners = detect_corners(&img, &HarrisOptions::default()).unwrap();
    assert!(!corners.is_empty());
    let mut with_edge = corners.clone();
    with_edge.push(Corner {
        x: 1.0,
        y: 1.0,
        response: 1.0,
    });
    let patches = describe(&img, &with_edge, 5);
    assert_eq!(patches.len(), with_edge.len());
    // The detector's default border leaves room for the default patch.
    assert!(patches[..corners.len()].iter().all(Option::is_some));
    assert!(patches[corners.len()].is_none());
}

/// Mean NCC of each corner of one rendering with the same scene point in a rendering
/// shifted by `shift`, patches sampled bilinearly at the sub-pixel positions or at the
/// rounded ones.
fn shifted_scores(shift: (f64, f64)) -> (f32, f32) {
    let mut rng = Rng(9);
    let rects = random_rects(&mut rng, 160, 120, 50);
    let a = render_rects(160, 120, &rects, 8, |u, v| (u, v));
    let b = render_rects(160, 120, &rects, 8, |u, v| (u - shift.0, v - shift.1));
    let corners = detect_corners(&a, &HarrisOptions::default()).unwrap();
    let (mut bilinear, mut rounded, mut n) = (0.0, 0.0, 0);
    for c in corners {
        let (x, y) = (c.x + shift.0, c.y + shift.1);
        let pa = Patch::sample(&a, c.x, c.y, 5);
        let pb = Patch::sample(&b, x, y, 5);
        let ra = Patch::sample(&a, c.x.round(), c.y.round(), 5);
        let rb = Patch::sample(&b, x.round(), y.round(), 5);
        if let (Some(pa), Some(pb), Some(ra), Some(rb)) = (pa, pb, ra, rb) {
            bilinear += ncc(&pa, &pb);
            rounded += ncc(&ra, &rb);
            n += 1;
        }
    }
    assert!(n > 30, "{n}");
    (bilinear / n as f32, rounded / n as f32)
}

#[test]
fn bilinear_sampling_at_the_sub_pixel_position_matches_better_than_rounding() {
    // The same scene shifted by a fraction of a pixel: patches at the true sub-pixel
    // positions agree better than patches at the rounded ones (measured mean NCC: 0.993
    // vs 0.950 for a shift of (0.4, 0.3) px, 0.991 vs 0.938 for (0.5, 0.5), 0.993 vs
    // 0.955 for (0.2, −0.45)).
    for shift in [(0.4, 0.3), (0.5, 0.5), (0.2, -0.45)] {
        let (bilinear, rounded) = shifted_scores(shift);
        assert!(bilinear > 0.98, "{shift:?}: {bilinear}");
        assert!(
            bilinear > rounded + 0.02,
            "{shift:?}: {bilinear} vs {rounded}"
        );
    }
}
