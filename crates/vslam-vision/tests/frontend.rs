//! The front end over a camera that pans away and back: tracks that leave the image wait
//! (dormant) and are found again where the camera's motion brings them back, keep their
//! ids, and keep being tracked in the images after (a revived track used to be searched
//! for again, from its new position, in the image it was revived in, and lost); a track
//! back in view but not found at once (its corner hidden for an image) waits on, up to
//! its limit, and is then ended.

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

/// The features observed in one image, with their pixels.
type Seen = HashMap<u64, Vector2<f64>>;

/// Runs the front end over `views`: the scene shifted right by each offset, or a blank
/// image at that offset (every corner hidden) where `visible` is false; the features
/// observed in each image and those ended in it.
fn run_pan(
    options: FrontEndOptions,
    rects: &[Rect],
    views: &[(f64, bool)],
) -> (Vec<Seen>, Vec<Vec<u64>>) {
    let mut front = FrontEnd::new(options).unwrap();
    let (mut seen, mut ended) = (Vec::new(), Vec::new());
    for (k, &(o, visible)) in views.iter().enumerate() {
        let img = if visible {
            frame(rects, o)
        } else {
            GrayImage::from_pixel(W, H, image::Luma([128]))
        };
        let motion = |s: &LastSeen| {
            let then = views[k - s.frames_ago as usize].0;
            Some(SearchSegment::point(s.pixel + Vector2::new(o - then, 0.0)))
        };
        let f = front.process(&img, &[], &motion).unwrap();
        seen.push(f.observations.iter().map(|o| (o.feature, o.z)).collect());
        ended.push(f.ended);
    }
    (seen, ended)
}

#[test]
fn a_track_back_in_view_but_hidden_for_an_image_waits_on() {
    let mut rng = Rng(5);
    let rects = random_tilted_rects(&mut rng, W, H, 45);
    // Pan away, come back to a blank image (every corner hidden), then see again.
    let views = [
        (0.0, true),
        (60.0, true),
        (120.0, true),
        (0.0, false),
        (0.0, true),
        (0.0, true),
    ];
    let (seen, _) = run_pan(FrontEndOptions::default(), &rects, &views);
    let left: Vec<u64> = seen[0]
        .keys()
        .copied()
        .filter(|id| !seen[2].contains_key(id))
        .collect();
    let back: Vec<u64> = left
        .iter()
        .copied()
        .filter(|id| seen[4].contains_key(id) && seen[5].contains_key(id))
        .collect();
    assert!(left.len() >= 5, "{} features left the image", left.len());
    // Ending a track at its first miss after it came back kept none of them.
    assert!(
        back.len() * 10 >= left.len() * 6,
        "{} of {} that left and came back to a blank image are tracked again",
        back.len(),
        left.len()
    );
    for id in &back {
        let (a, b) = (seen[0][id], seen[5][id]);
        assert!((a - b).norm() < 1.0, "feature {id}: {a} then {b}");
    }
}

#[test]
fn a_track_not_found_within_its_limit_is_ended() {
    let mut rng = Rng(5);
    let rects = random_tilted_rects(&mut rng, W, H, 45);
    let options = FrontEndOptions {
        dormant_frames: 3,
        ..FrontEndOptions::default()
    };
    // Away, then back to blank images for longer than the limit, then the scene again.
    let mut views = vec![(0.0, true), (120.0, true)];
    views.extend([(0.0, false); 4]);
    views.push((0.0, true));
    let (seen, ended) = run_pan(options, &rects, &views);
    let left: Vec<u64> = seen[0]
        .keys()
        .copied()
        .filter(|id| !seen[1].contains_key(id))
        .collect();
    assert!(left.len() >= 5, "{} features left the image", left.len());
    let ended: HashSet<u64> = ended.iter().flatten().copied().collect();
    for id in &left {
        assert!(
            !seen[6].contains_key(id),
            "feature {id} found after its limit"
        );
        assert!(ended.contains(id), "feature {id} never reported ended");
    }
}
