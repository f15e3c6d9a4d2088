//! Pyramidal Lucas–Kanade on a texture shifted by known amounts (sub-pixel and tens of
//! pixels, the latter needing the pyramid), its losses (flat, edge, out of the image,
//! forward–backward), option checks, the pyramid's fast downsampling against the naive
//! convolution, and a property test that no input panics and every result lies inside
//! the image.

use image::{GrayImage, Luma};
use nalgebra::Vector2;
use proptest::prelude::*;
use vslam_vision::VisionError;
use vslam_vision::lk::{
    Level, LkLoss, LkOptions, LkOutcome, Pyramid, downsample, downsample_naive, track,
};

/// A smooth texture of several orientations and scales — Gaussian blobs of 4–16 px at
/// pseudo-random places (so the coarse pyramid levels have structure too) over fine
/// sinusoids — an analytic function, so a shifted copy is exact up to the 8-bit rounding.
fn texture(x: f64, y: f64) -> f64 {
    let mut v =
        128.0 + 12.0 * (0.41 * x + 0.23 * y).sin() + 10.0 * (0.37 * y - 0.19 * x + 1.0).cos();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut unit = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..120 {
        let (cx, cy) = (-60.0 + 440.0 * unit(), -60.0 + 360.0 * unit());
        let sigma = 4.0 + 12.0 * unit();
        let amp = 120.0 * (unit() - 0.5);
        let r2 = (x - cx).powi(2) + (y - cy).powi(2);
        if r2 < 25.0 * sigma * sigma {
            v += amp * (-r2 / (2.0 * sigma * sigma)).exp();
        }
    }
    v
}

/// The texture moved by `(dx, dy)`: what was at `(u, v)` is at `(u + dx, v + dy)`.
fn shifted(w: u32, h: u32, dx: f64, dy: f64) -> GrayImage {
    GrayImage::from_fn(w, h, |i, j| {
        Luma([texture(f64::from(i) - dx, f64::from(j) - dy)
            .round()
            .clamp(0.0, 255.0) as u8])
    })
}

/// Tracks a grid of points of the texture through the shift and returns the largest
/// error (panics on a lost point).
fn worst_error(dx: f64, dy: f64, options: &LkOptions) -> f64 {
    let (a, b) = (shifted(320, 240, 0.0, 0.0), shifted(320, 240, dx, dy));
    let (pa, pb) = (
        Pyramid::new(&a, options.levels),
        Pyramid::new(&b, options.levels),
    );
    let mut worst: f64 = 0.0;
    for x in (110..=210).step_by(25) {
        for y in (80..=160).step_by(20) {
            let from = Vector2::new(f64::from(x) + 0.3, f64::from(y) - 0.2);
            let out = track(&pa, &pb, from, from, options).unwrap();
            let LkOutcome::Converged(p) = out else {
                panic!("({dx}, {dy}) at {from:?}: {out:?}");
            };
            worst = worst.max((p.position - from - Vector2::new(dx, dy)).norm());
        }
    }
    worst
}

#[test]
fn sub_pixel_shifts_are_recovered_within_five_hundredths() {
    for (dx, dy) in [
        (0.25, -0.4),
        (0.5, 0.5),
        (-0.73, 0.18),
        (1.7, -2.3),
        (4.45, 3.1),
    ] {
        let e = worst_error(dx, dy, &LkOptions::default());
        assert!(e < 0.05, "shift ({dx}, {dy}): worst error {e} px");
    }
}

#[test]
fn large_shifts_are_recovered_through_the_pyramid() {
    // Four levels: with three (and the 15×15 window) 11 of these 100 points converge
    // elsewhere on this texture, with four none (measured).
    let options = LkOptions {
        levels: 4,
        ..LkOptions::default()
    };
    for (dx, dy) in [(25.3, -31.7), (-38.2, 22.6), (40.0, 0.4), (-20.5, -20.5)] {
        let e = worst_error(dx, dy, &options);
        assert!(e < 0.05, "shift ({dx}, {dy}): worst error {e} px");
    }
}

#[test]
fn without_the_pyramid_a_large_shift_is_not_followed() {
    let options = LkOptions {
        levels: 0,
        ..LkOptions::default()
    };
    let (a, b) = (shifted(320, 240, 0.0, 0.0), shifted(320, 240, 30.0, -25.0));
    let (pa, pb) = (Pyramid::new(&a, 0), Pyramid::new(&b, 0));
    let from = Vector2::new(160.0, 120.0);
    let out = track(&pa, &pb, from, from, &options).unwrap();
    let right = out
        .position()
        .is_some_and(|p| (p - from - Vector2::new(30.0, -25.0)).norm() < 1.0);
    assert!(!right, "{out:?}");
}

#[test]
fn a_good_guess_replaces_the_pyramid() {
    let options = LkOptions {
        levels: 0,
        ..LkOptions::default()
    };
    let (a, b) = (shifted(320, 240, 0.0, 0.0), shifted(320, 240, 30.0, -25.0));
    let (pa, pb) = (Pyramid::new(&a, 0), Pyramid::new(&b, 0));
    let from = Vector2::new(160.0, 120.0);
    let guess = from + Vector2::new(29.0, -24.2);
    let p = track(&pa, &pb, from, guess, &options)
        .unwrap()
        .position()
        .unwrap();
    assert!(
        (p - from - Vector2::new(30.0, -25.0)).norm() < 0.05,
        "{p:?}"
    );
}

#[test]
fn flat_windows_and_edges_are_singular() {
    let flat = GrayImage::from_pixel(100, 100, Luma([90]));
    let edge = GrayImage::from_fn(100, 100, |i, _| Luma([if i < 50 { 40 } else { 200 }]));
    let o = LkOptions::default();
    for img in [&flat, &edge] {
        let p = Pyramid::new(img, o.levels);
        let at = Vector2::new(50.0, 50.0);
        assert_eq!(
            track(&p, &p, at, at, &o).unwrap(),
            LkOutcome::Lost(LkLoss::Singular)
        );
    }
}

#[test]
fn points_outside_or_not_finite_are_lost() {
    let a = shifted(120, 90, 0.0, 0.0);
    let p = Pyramid::new(&a, 3);
    let o = LkOptions::default();
    for (from, guess) in [
        (Vector2::new(3.0, 45.0), Vector2::new(3.0, 45.0)),
        (Vector2::new(60.0, 88.0), Vector2::new(60.0, 88.0)),
        (Vector2::new(f64::NAN, 45.0), Vector2::new(60.0, 45.0)),
        (Vector2::new(60.0, 45.0), Vector2::new(f64::INFINITY, 45.0)),
        (Vector2::new(60.0, 45.0), Vector2::new(-5000.0, 45.0)),
    ] {
        assert_eq!(
            track(&p, &p, from, guess, &o).unwrap(),
            LkOutcome::Lost(LkLoss::OutOfImage),
            "{from:?} → {guess:?}"
        );
    }
}

#[test]
fn forward_backward_check_keeps_true_motion_and_drops_a_changed_scene() {
    let o = LkOptions {
        forward_backward_px: Some(0.1),
        ..LkOptions::default()
    };
    let (a, b) = (shifted(320, 240, 0.0, 0.0), shifted(320, 240, 3.4, -2.2));
    let (pa, pb) = (Pyramid::new(&a, o.levels), Pyramid::new(&b, o.levels));
    let from = Vector2::new(150.0, 100.0);
    let p = track(&pa, &pb, from, from, &o).unwrap().position().unwrap();
    assert!((p - from - Vector2::new(3.4, -2.2)).norm() < 0.05);
    // Another scene: random blocks. The forward pass lands somewhere; backward it does
    // not come home.
    let mut state = 12345u64;
    let c = GrayImage::from_fn(320, 240, |i, j| {
        let _ = (i, j);
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        Luma([(state >> 56) as u8])
    });
    let pc = Pyramid::new(&c, o.levels);
    let mut lost = 0;
    let mut total = 0;
    for x in (60..260).step_by(20) {
        for y in (60..180).step_by(20) {
            let from = Vector2::new(f64::from(x), f64::from(y));
            total += 1;
            if matches!(track(&pa, &pc, from, from, &o).unwrap(), LkOutcome::Lost(_)) {
                lost += 1;
            }
        }
    }
    assert!(lost * 10 >= total * 9, "{lost} of {total} lost");
}

#[test]
fn options_are_checked_by_name() {
    let d = LkOptions::default();
    let cases = [
        (LkOptions { levels: 9, ..d }, "lk.levels"),
        (
            LkOptions {
                half_window: 0,
                ..d
            },
            "lk.half_window",
        ),
        (
            LkOptions {
                max_iterations: 0,
                ..d
            },
            "lk.max_iterations",
        ),
        (
            LkOptions {
                epsilon: f64::NAN,
                ..d
            },
            "lk.epsilon",
        ),
        (
            LkOptions {
                min_eigenvalue: -1.0,
                ..d
            },
            "lk.min_eigenvalue",
        ),
        (
            LkOptions {
                forward_backward_px: Some(0.0),
                ..d
            },
            "lk.forward_backward_px",
        ),
    ];
    for (o, field) in cases {
        match o.validate() {
            Err(VisionError::InvalidOption { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    assert!(d.validate().is_ok());
    // Pyramids of different sizes are refused.
    let (a, b) = (shifted(64, 64, 0.0, 0.0), shifted(65, 64, 0.0, 0.0));
    let at = Vector2::new(30.0, 30.0);
    assert!(matches!(
        track(&Pyramid::new(&a, 2), &Pyramid::new(&b, 2), at, at, &d),
        Err(VisionError::InvalidOption {
            name: "lk.next_pyramid",
            ..
        })
    ));
}

#[test]
fn pyramid_levels_halve_and_stop_at_eight_pixels() {
    let p = Pyramid::new(&shifted(101, 40, 0.0, 0.0), 8);
    let sizes: Vec<(usize, usize)> = p.levels().iter().map(|l| (l.width(), l.height())).collect();
    assert_eq!(sizes, vec![(101, 40), (51, 20), (26, 10)]);
}

fn level_of(img: &GrayImage) -> Level {
    Pyramid::new(img, 0).levels()[0].clone()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn fast_downsampling_equals_the_naive_convolution(
        w in 1u32..40,
        h in 1u32..40,
        seed in any::<u64>(),
    ) {
        let mut state = seed;
        let img = GrayImage::from_fn(w, h, |_, _| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            Luma([(state >> 56) as u8])
        });
        let level = level_of(&img);
        let (fast, naive) = (downsample(&level), downsample_naive(&level));
        prop_assert_eq!((fast.width(), fast.height()), (naive.width(), naive.height()));
        for (a, b) in fast.data().iter().zip(naive.data()) {
            prop_assert!((a - b).abs() < 1e-3, "{} vs {}", a, b);
        }
    }

    #[test]
    fn no_input_panics_and_results_lie_inside_the_image(
        w in 0u32..70,
        h in 0u32..70,
        seed in any::<u64>(),
        smooth in any::<bool>(),
        from in (-20.0f64..90.0, -20.0f64..90.0),
        motion in (-40.0f64..40.0, -40.0f64..40.0),
        weird in 0usize..4,
        levels in 0u32..5,
        half_window in 1u32..10,
        fb in proptest::option::of(0.01f64..3.0),
    ) {
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 56) as u8
        };
        let a = GrayImage::from_fn(w, h, |i, j| {
            Luma([if smooth { texture(f64::from(i), f64::from(j)) as u8 } else { next() }])
        });
        let b = GrayImage::from_fn(w, h, |i, j| {
            Luma([if smooth { texture(f64::from(i) - motion.0, f64::from(j) - motion.1) as u8 } else { next() }])
        });
        let specials = [f64::NAN, f64::INFINITY, -1e300, 1e18];
        let mut start = Vector2::new(from.0, from.1);
        if weird > 0 {
            start[weird % 2] = specials[weird];
        }
        let o = LkOptions { levels, half_window, forward_backward_px: fb, ..LkOptions::default() };
        let (pa, pb) = (Pyramid::new(&a, levels), Pyramid::new(&b, levels));
        let out = track(&pa, &pb, start, start + Vector2::new(motion.0, motion.1), &o).unwrap();
        if let LkOutcome::Converged(p) = out {
            let r = f64::from(half_window);
            prop_assert!(p.position.x >= r && p.position.x <= f64::from(w) - 1.0 - r);
            prop_assert!(p.position.y >= r && p.position.y <= f64::from(h) - 1.0 - r);
            prop_assert!(p.residual.is_finite() && p.min_eigenvalue >= o.min_eigenvalue);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn fast_grid_sampling_equals_per_point_sampling(
        w in 1u32..40,
        h in 1u32..40,
        seed in any::<u64>(),
        x in -10.0f64..45.0,
        y in -10.0f64..45.0,
        side in 1usize..20,
    ) {
        let mut state = seed;
        let img = GrayImage::from_fn(w, h, |_, _| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            Luma([(state >> 56) as u8])
        });
        let level = level_of(&img);
        let (mut fast, mut naive) = (vec![0.0; side * side], vec![0.0; side * side]);
        level.sample_grid(x, y, side, &mut fast);
        level.sample_grid_naive(x, y, side, &mut naive);
        for (a, b) in fast.iter().zip(&naive) {
            prop_assert!((a - b).abs() < 1e-3, "{} vs {}", a, b);
        }
    }
}
