//! The front end over a camera that pans away and back: tracks that leave the image wait
//! (dormant) and are found again where the camera's motion brings them back, keep their
//! ids, and keep being tracked in the images after (a revived track used to be searched
//! for again, from its new position, in the image it was revived in, and lost).

mod common;

use std::collections::{HashMap, HashSet};

use common::*;
use image::GrayImage;
use nalgebra::Vector2;
use vslam_vision::{FrontEnd, FrontEndOptions, LastSeen, SearchSegment};

const W: u32 = 240;
const H: u32 = 180;

/// The scene seen with its content shifted right by `offset` px (a pan).
fn frame(rects: &[Rect], offset: f64) -> GrayImage {
    render_rects(W, H, rects, 4, |u, v| (u - offset, v))
}

#[test]
fn tracks_that_leave_and_come_back_keep_their_ids_and_go_on() {
    let mut rng = Rng(5);
    let rects = random_tilted_rects(&mut rng, W, H, 45);
    // Pan right, far enough for the right half to leave, then back.
    let offsets = [0.0, 40.0, 80.0, 120.0, 80.0, 40.0, 0.0, 0.0];
    let mut front = FrontEnd::new(FrontEndOptions::default()).unwrap();
    let mut seen: Vec<HashMap<u64, Vector2<f64>>> = Vec::new();
    for (k, &o) in offsets.iter().enumerate() {
        let img = frame(&rects, o);
        let offsets = &offsets;
        // The camera's motion since the image the feature was seen in: a point.
        let motion = |s: &LastSeen| {
            let then = offsets[k - s.frames_ago as usize];
            Some(SearchSegment::point(s.pixel + Vector2::new(o - then, 0.0)))
        };
        let f = front.process(&img, &[], &motion).unwrap();
        seen.push(f.observations.iter().map(|o| (o.feature, o.z)).collect());
    }
    let first: HashSet<u64> = seen[0].keys().copied().collect();
    // Features of the first image out of view at the widest pan, back at the end.
    let left: Vec<u64> = first
        .iter()
        .copied()
        .filter(|id| !seen[3].contains_key(id))
        .collect();
    let back: Vec<u64> = left
        .iter()
        .copied()
        .filter(|id| seen[6].contains_key(id) && seen[7].contains_key(id))
        .collect();
    assert!(left.len() >= 5, "{} features left the image", left.len());
    assert!(
        back.len() * 10 >= left.len() * 6,
        "{} of {} that left are tracked again in the last two images",
        back.len(),
        left.len()
    );
    // Found again on their own corners: where they were first seen.
    for id in &back {
        let (a, b) = (seen[0][id], seen[7][id]);
        assert!((a - b).norm() < 1.0, "feature {id}: {a} then {b}");
    }
}
