//! The front end with Lucas–Kanade following ([`FrontEndOptions::lk`]) on a rendered
//! scene moved by known sub-pixel steps: tracks are followed from their last pixel (at no
//! corner) to the true positions, a result outside the tracking corridor is refused, a
//! mapped landmark seen in the previous image is followed and gated by its ellipse, and
//! the options are checked by name.

mod common;

use std::collections::HashMap;

use common::*;
use image::GrayImage;
use nalgebra::{Matrix2, Vector2};
use vslam_vision::{
    Found, FrontEnd, FrontEndOptions, LastSeen, LkFollow, Prediction, SearchSegment, VisionError,
};

const W: u32 = 240;
const H: u32 = 180;
/// The scene's motion per image \[px\].
const STEP: (f64, f64) = (2.37, -1.19);

/// Image `k`: the scene moved by `k · STEP`.
fn frame(rects: &[Rect], k: f64) -> GrayImage {
    render_rects(W, H, rects, 4, |u, v| (u - k * STEP.0, v - k * STEP.1))
}

fn lk_options() -> FrontEndOptions {
    FrontEndOptions {
        lk: Some(LkFollow::default()),
        ..FrontEndOptions::default()
    }
}

/// The true motion per image, as a point prediction.
fn true_motion(s: &LastSeen) -> Option<SearchSegment> {
    let k = f64::from(s.frames_ago);
    Some(SearchSegment::point(
        s.pixel + Vector2::new(STEP.0, STEP.1) * k,
    ))
}

fn scene() -> Vec<Rect> {
    random_tilted_rects(&mut Rng(11), W, H, 45)
}

#[test]
fn tracks_are_followed_from_their_last_pixel_to_the_true_positions() {
    let rects = scene();
    let mut front = FrontEnd::new(lk_options()).unwrap();
    let mut first: HashMap<u64, Vector2<f64>> = HashMap::new();
    let (mut followed, mut errors) = (0usize, Vec::new());
    for k in 0..6 {
        let f = front
            .process(&frame(&rects, f64::from(k)), &[], &true_motion)
            .unwrap();
        for o in &f.observations {
            if k == 0 {
                first.insert(o.feature, o.z);
            } else if let Some(z0) = first.get(&o.feature) {
                assert_eq!(o.corner, None, "a followed track is at no corner");
                assert_eq!(
                    o.found,
                    Found::Tracked {
                        length: k as u32 + 1
                    }
                );
                let truth = z0 + Vector2::new(STEP.0, STEP.1) * f64::from(k);
                errors.push((o.z - truth).norm());
                followed += usize::from(k == 5);
            }
        }
    }
    assert!(first.len() >= 20, "{} features at the start", first.len());
    assert!(
        followed * 10 >= first.len() * 8,
        "{followed} of {} first features followed to the last image",
        first.len()
    );
    errors.sort_by(f64::total_cmp);
    let (median, worst) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    // Measured: median 0.033 px, worst 0.28 px over 288 views (the anti-aliased
    // rectangles' corners drift a little from image to image: each is followed from its
    // last pixel, not its first).
    assert!(
        median < 0.05 && worst < 0.5,
        "median {median} px, worst {worst} px"
    );
}

#[test]
fn a_result_outside_the_corridor_is_refused() {
    let rects = scene();
    let mut front = FrontEnd::new(lk_options()).unwrap();
    let f0 = front
        .process(&frame(&rects, 0.0), &[], &true_motion)
        .unwrap();
    // The caller expects everything 60 px to the left of where it is; LK from there finds
    // the true positions (the scene moved by STEP), outside the 25 px corridor.
    let wrong = |s: &LastSeen| Some(SearchSegment::point(s.pixel + Vector2::new(-60.0, 0.0)));
    let f1 = front.process(&frame(&rects, 1.0), &[], &wrong).unwrap();
    // Whatever continues lies inside the corridor of the (wrong) expectation.
    let mut continued = 0;
    for o in &f1.observations {
        if let Some(p) = f0.observations.iter().find(|p| p.feature == o.feature) {
            continued += 1;
            let expected = p.z + Vector2::new(-60.0, 0.0);
            assert!((o.z - expected).norm() <= 25.0, "{} from {}", o.z, p.z);
        }
    }
    assert!(
        continued * 10 <= f0.observations.len(),
        "{continued} continued"
    );
}

#[test]
fn a_mapped_landmark_is_followed_and_gated_by_its_ellipse() {
    let rects = scene();
    // Without the wide search for lost predictions (it looks far outside the ellipses).
    let mut front = FrontEnd::new(FrontEndOptions {
        lost: None,
        ..lk_options()
    })
    .unwrap();
    let f0 = front
        .process(&frame(&rects, 0.0), &[], &true_motion)
        .unwrap();
    let pick: Vec<(u64, Vector2<f64>)> = f0
        .observations
        .iter()
        .filter(|o| o.z.x > 40.0 && o.z.x < 200.0 && o.z.y > 40.0 && o.z.y < 140.0)
        .map(|o| (o.feature, o.z))
        .take(6)
        .collect();
    assert!(pick.len() >= 4);
    let step = Vector2::new(STEP.0, STEP.1);
    // Predicted 1.5 px off the truth, S = 4 px²: inside the ellipse.
    let predictions: Vec<Prediction> = pick
        .iter()
        .map(|&(id, z)| Prediction {
            id,
            z: z + step + Vector2::new(1.5, -1.0),
            s: Matrix2::identity() * 4.0,
        })
        .collect();
    let f1 = front
        .process(&frame(&rects, 1.0), &predictions, &true_motion)
        .unwrap();
    for &(id, z) in &pick {
        let o = f1
            .observations
            .iter()
            .find(|o| o.feature == id)
            .unwrap_or_else(|| panic!("landmark {id} not found"));
        assert_eq!((o.found, o.corner), (Found::Matched, None));
        assert!(
            (o.z - z - step).norm() < 0.1,
            "{id}: {} vs {}",
            o.z,
            z + step
        );
    }
    // Predicted 12 px off with S = 1 px²: the truth is outside the ellipse, and so is every
    // corner; not found.
    let predictions: Vec<Prediction> = pick
        .iter()
        .map(|&(id, z)| Prediction {
            id,
            z: z + step * 2.0 + Vector2::new(12.0, 0.0),
            s: Matrix2::identity(),
        })
        .collect();
    let f2 = front
        .process(&frame(&rects, 2.0), &predictions, &true_motion)
        .unwrap();
    for &(id, _) in &pick {
        assert!(
            f2.observations.iter().all(|o| o.feature != id),
            "landmark {id} matched outside its ellipse"
        );
    }
}

#[test]
fn lk_options_are_checked_by_name() {
    let bad = |lk: LkFollow| {
        FrontEnd::new(FrontEndOptions {
            lk: Some(lk),
            ..FrontEndOptions::default()
        })
    };
    let d = LkFollow::default();
    for (lk, field) in [
        (
            LkFollow {
                min_score: 1.5,
                ..d
            },
            "lk_follow.min_score",
        ),
        (
            LkFollow {
                segment_guesses: 17,
                ..d
            },
            "lk_follow.segment_guesses",
        ),
        (
            LkFollow {
                suppress_px: -1.0,
                ..d
            },
            "lk_follow.suppress_px",
        ),
        (
            LkFollow {
                lk: vslam_vision::LkOptions {
                    half_window: 0,
                    ..d.lk
                },
                ..d
            },
            "lk.half_window",
        ),
    ] {
        match bad(lk) {
            Err(VisionError::InvalidOption { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {:?}", other.map(|_| ())),
        }
    }
}
