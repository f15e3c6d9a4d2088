//! Frame-to-frame tracking on renderings of one scene shifted by known amounts: tracks
//! keep their ids and land on the true positions, new corners get new ids, and the
//! caller's exclusions and removals are honoured.

mod common;

use common::*;
use image::GrayImage;
use nalgebra::Vector2;
use vslam_vision::{
    Corner, HarrisOptions, Patch, SearchSegment, TrackedCorner, Tracker, TrackerOptions,
    VisionError, describe, detect_corners,
};

/// Frame `k` of a scene seen through a camera that moves by `shift` per frame.
fn frame(rects: &[Rect], shift: (f64, f64), k: f64) -> GrayImage {
    render_rects(240, 180, rects, 4, |u, v| {
        (u - k * shift.0, v - k * shift.1)
    })
}

fn features(img: &GrayImage) -> (Vec<Corner>, Vec<Option<Patch>>) {
    let corners = detect_corners(img, &HarrisOptions::default()).unwrap();
    let patches = describe(img, &corners, 5);
    (corners, patches)
}

/// A prediction that the feature stays where it was.
fn in_place(t: &vslam_vision::Track) -> Option<SearchSegment> {
    Some(SearchSegment::point(t.last))
}

fn scene() -> Vec<Rect> {
    let mut rng = Rng(77);
    random_tilted_rects(&mut rng, 240, 180, 45)
}

/// A feature that moved farther than the search radius is lost by a point prediction at
/// its last position and found by a segment that contains its new one (the epipolar
/// segment of an unknown depth), on its true position.
#[test]
fn a_segment_follows_a_motion_beyond_the_radius() {
    let rects = scene();
    let shift = (45.0, 0.0);
    let lost_or_found = |expect: &dyn Fn(&vslam_vision::Track) -> Option<SearchSegment>| {
        let mut tracker = Tracker::new(TrackerOptions::default()).unwrap();
        let (c0, p0) = features(&frame(&rects, shift, 0.0));
        tracker
            .update(&c0, &p0, &vec![false; c0.len()], &in_place)
            .unwrap();
        let before = tracker.tracks().to_vec();
        let (c, p) = features(&frame(&rects, shift, 1.0));
        let out = tracker
            .update(&c, &p, &vec![false; c.len()], expect)
            .unwrap();
        let cont: Vec<&TrackedCorner> = out.iter().filter(|t| !t.is_new).collect();
        let mut worst: f64 = 0.0;
        for t in &cont {
            let was = before.iter().find(|b| b.id == t.track).unwrap().last;
            let now = Vector2::new(c[t.corner].x, c[t.corner].y);
            worst = worst.max((now - was - Vector2::new(shift.0, shift.1)).norm());
        }
        (cont.len(), before.len(), worst)
    };
    let (at_point, n, _) = lost_or_found(&in_place);
    assert!(
        at_point * 10 < n,
        "{at_point} of {n} found at the old point"
    );
    // The segment runs from the old position to 80 px to the right, through the new one.
    let (on_segment, n, worst) = lost_or_found(&|t| {
        Some(SearchSegment {
            far: t.last,
            near: t.last + Vector2::new(80.0, 0.0),
        })
    });
    assert!(
        on_segment * 10 >= n * 6,
        "{on_segment} of {n} found on the segment"
    );
    assert!(
        worst < 1.0,
        "a continued track {worst} px off its true position"
    );
}

#[test]
fn a_segment_meets_a_rectangle_when_some_part_is_inside() {
    let (lo, hi) = (Vector2::new(0.0, 0.0), Vector2::new(10.0, 10.0));
    let seg = |a: (f64, f64), b: (f64, f64)| SearchSegment {
        far: Vector2::new(a.0, a.1),
        near: Vector2::new(b.0, b.1),
    };
    assert!(seg((5.0, 5.0), (5.0, 5.0)).meets_rect(lo, hi));
    assert!(seg((-5.0, 5.0), (15.0, 5.0)).meets_rect(lo, hi), "crosses");
    assert!(seg((-5.0, 5.0), (2.0, 5.0)).meets_rect(lo, hi), "enters");
    assert!(
        !seg((-5.0, -5.0), (-1.0, 20.0)).meets_rect(lo, hi),
        "beside"
    );
    assert!(
        !seg((-2.0, 9.0), (1.0, 12.0)).meets_rect(lo, hi),
        "past the corner"
    );
    assert!(!seg((20.0, 20.0), (20.0, 20.0)).meets_rect(lo, hi));
}

#[test]
fn a_shifted_image_keeps_the_track_ids() {
    let rects = scene();
    let shift = (3.4, -2.2);
    let mut tracker = Tracker::new(TrackerOptions::default()).unwrap();
    let (c0, p0) = features(&frame(&rects, shift, 0.0));
    let first = tracker
        .update(&c0, &p0, &vec![false; c0.len()], &in_place)
        .unwrap();
    let n0 = first.len() as u64;
    assert!(n0 > 40, "{n0}");
    assert!(first.iter().all(|t| t.is_new && t.length == 1));
    let ids: Vec<u64> = first.iter().map(|t| t.track).collect();
    assert_eq!(
        ids,
        (0..n0).collect::<Vec<_>>(),
        "ids start at 0 and increase"
    );

    let expect = |t: &vslam_vision::Track| {
        Some(SearchSegment::point(
            t.last + Vector2::new(shift.0, shift.1),
        ))
    };
    // The frame each track started in.
    let mut started: std::collections::HashMap<u64, u32> = ids.iter().map(|&id| (id, 0)).collect();
    let mut errors = Vec::new();
    for k in 1..=3u32 {
        let (c, p) = features(&frame(&rects, shift, f64::from(k)));
        let before = tracker.tracks().to_vec();
        let next_id = tracker.next_id().unwrap();
        let out = tracker
            .update(&c, &p, &vec![false; c.len()], &expect)
            .unwrap();
        let (cont, new): (Vec<&TrackedCorner>, Vec<&TrackedCorner>) =
            out.iter().partition(|t| !t.is_new);
        // Most features survive a pure shift, each on its own true position: where it
        // was first seen, moved by the shifts since.
        assert!(
            cont.len() * 10 >= before.len() * 7,
            "frame {k}: {} of {}",
            cont.len(),
            before.len()
        );
        for t in &cont {
            let track = before
                .iter()
                .find(|b| b.id == t.track)
                .expect("an existing id");
            let frames = f64::from(k - started[&t.track]);
            let want = track.first + Vector2::new(shift.0, shift.1) * frames;
            let got = Vector2::new(c[t.corner].x, c[t.corner].y);
            errors.push((got - want).norm());
            assert_eq!(t.length, track.length + 1);
        }
        // New tracks get fresh, increasing ids.
        for (i, t) in new.iter().enumerate() {
            assert_eq!(t.track, next_id + i as u64);
            assert_eq!(t.length, 1);
            started.insert(t.track, k);
        }
        // Each corner is used once.
        let mut used: Vec<usize> = out.iter().map(|t| t.corner).collect();
        used.sort();
        used.dedup();
        assert_eq!(used.len(), out.len());
        assert!(tracker.tracks().windows(2).all(|w| w[0].id < w[1].id));
    }
    let continued_total = errors.len();
    // No track jumps to another feature (the detector's NMS keeps distinct corners more
    // than 3 px apart); most land within 0.3 px of the truth — the rest are mostly
    // junctions of overlapping rectangles, whose detected position varies with the
    // sampling (measured: 172 of 191 within 0.3 px, the worst 2.04 px off, on the
    // nearest corner detected). With axis-aligned rectangles only, whose corners all look
    // alike, 4 of 183 continued tracks took a look-alike 5–25 px away.
    errors.sort_by(f64::total_cmp);
    let worst = errors[errors.len() - 1];
    let within = errors.iter().filter(|&&e| e < 0.3).count();
    assert!(worst < 3.0, "a track jumped by {worst} px");
    assert!(
        within * 10 >= errors.len() * 8,
        "{within} of {}",
        errors.len()
    );
    assert!(continued_total > 100);
    // Three shifts later, tracks from the first frame are 4 frames long.
    assert!(tracker.tracks().iter().any(|t| t.length == 4 && t.id < n0));
}

#[test]
fn taken_corners_are_left_alone_and_removed_ids_are_not_reused() {
    let rects = scene();
    let (c, p) = features(&frame(&rects, (0.0, 0.0), 0.0));
    let mut tracker = Tracker::with_first_id(TrackerOptions::default(), 1000).unwrap();
    let taken: Vec<bool> = (0..c.len()).map(|j| j % 3 == 0).collect();
    let out = tracker.update(&c, &p, &taken, &in_place).unwrap();
    assert!(out.iter().all(|t| !taken[t.corner] && t.track >= 1000));
    assert_eq!(out[0].track, 1000);
    // The same frame again: every track continues (where it is expected, unmoved).
    let out2 = tracker.update(&c, &p, &taken, &in_place).unwrap();
    assert_eq!(out2.len(), out.len());
    assert!(out2.iter().all(|t| !t.is_new && t.length == 2));
    // A feature that becomes a landmark is removed; its track and patch are returned.
    let id = out[0].track;
    let removed = tracker.remove(id).unwrap();
    assert_eq!(removed.id, id);
    assert_eq!(Some(&removed.patch), p[out[0].corner].as_ref());
    assert!(tracker.remove(id).is_none());
    // Its corner, free again, starts a new track with a new id.
    let out3 = tracker.update(&c, &p, &taken, &in_place).unwrap();
    let fresh: Vec<_> = out3.iter().filter(|t| t.is_new).collect();
    assert_eq!(fresh.len(), 1);
    assert_eq!(fresh[0].corner, out[0].corner);
    assert!(fresh[0].track > out.iter().map(|t| t.track).max().unwrap());
}

#[test]
fn a_track_the_caller_does_not_expect_is_dropped() {
    let rects = scene();
    let (c, p) = features(&frame(&rects, (0.0, 0.0), 0.0));
    let mut tracker = Tracker::new(TrackerOptions::default()).unwrap();
    tracker
        .update(&c, &p, &vec![false; c.len()], &in_place)
        .unwrap();
    let n = tracker.tracks().len();
    // Even ids are expected off the image, odd ones nowhere (None), except id 1.
    let expect = |t: &vslam_vision::Track| match t.id {
        1 => Some(SearchSegment::point(t.last)),
        id if id % 2 == 0 => Some(SearchSegment::point(Vector2::new(-1000.0, -1000.0))),
        _ => None,
    };
    let out = tracker
        .update(&c, &p, &vec![false; c.len()], &expect)
        .unwrap();
    let cont: Vec<_> = out.iter().filter(|t| !t.is_new).collect();
    assert_eq!(cont.len(), 1);
    assert_eq!(cont[0].track, 1);
    // The dropped tracks' corners start new tracks, ids after the first frame's.
    assert_eq!(out.len(), n);
    assert!(out.iter().filter(|t| t.is_new).all(|t| t.track >= n as u64));
    // The dropped ones are handed over once, every one but id 1, for the caller to look
    // for again.
    let lost: Vec<u64> = tracker.take_lost().iter().map(|t| t.id).collect();
    assert_eq!(
        lost,
        (0..n as u64).filter(|&id| id != 1).collect::<Vec<_>>()
    );
    assert!(tracker.take_lost().is_empty());
}

#[test]
fn max_tracks_bounds_the_live_tracks() {
    let rects = scene();
    let (c, p) = features(&frame(&rects, (0.0, 0.0), 0.0));
    let opts = TrackerOptions {
        max_tracks: 10,
        ..TrackerOptions::default()
    };
    let mut tracker = Tracker::new(opts).unwrap();
    let out = tracker
        .update(&c, &p, &vec![false; c.len()], &in_place)
        .unwrap();
    assert_eq!(out.len(), 10);
    assert_eq!(tracker.tracks().len(), 10);
    // The strongest corners were chosen.
    let weakest_kept = out
        .iter()
        .map(|t| c[t.corner].response)
        .fold(f32::MAX, f32::min);
    let kept: Vec<usize> = out.iter().map(|t| t.corner).collect();
    assert!(
        (0..c.len())
            .filter(|j| !kept.contains(j))
            .all(|j| c[j].response <= weakest_kept)
    );
}

#[test]
fn bad_inputs_are_refused_and_leave_the_tracker_unchanged() {
    let rects = scene();
    let (c, p) = features(&frame(&rects, (0.0, 0.0), 0.0));
    let mut tracker = Tracker::new(TrackerOptions::default()).unwrap();
    tracker
        .update(&c, &p, &vec![false; c.len()], &in_place)
        .unwrap();
    let before = tracker.tracks().to_vec();
    let err = tracker.update(&c, &p, &[false], &in_place).unwrap_err();
    assert!(
        matches!(err, VisionError::LengthMismatch { name: "taken", .. }),
        "{err}"
    );
    let err = tracker
        .update(&c, &p[1..], &vec![false; c.len()], &in_place)
        .unwrap_err();
    assert!(
        matches!(
            err,
            VisionError::LengthMismatch {
                name: "patches",
                ..
            }
        ),
        "{err}"
    );
    let other = describe(&frame(&rects, (0.0, 0.0), 0.0), &c, 4);
    let err = tracker
        .update(&c, &other, &vec![false; c.len()], &in_place)
        .unwrap_err();
    assert!(
        matches!(
            err,
            VisionError::PatchRadiusMismatch {
                found: 4,
                expected: 5,
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(tracker.tracks(), &before[..]);
    for (bad, name) in [
        (
            TrackerOptions {
                search_radius_px: -1.0,
                ..Default::default()
            },
            "tracker.search_radius_px",
        ),
        (
            TrackerOptions {
                min_score: f32::NAN,
                ..Default::default()
            },
            "tracker.min_score",
        ),
        (
            TrackerOptions {
                ratio: 1.5,
                ..Default::default()
            },
            "tracker.ratio",
        ),
        (
            TrackerOptions {
                max_tracks: 0,
                ..Default::default()
            },
            "tracker.max_tracks",
        ),
    ] {
        let err = Tracker::new(bad).unwrap_err();
        assert!(err.to_string().contains(name), "{err}");
    }
}
