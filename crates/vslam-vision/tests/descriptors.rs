//! Why the descriptor is an NCC patch and not a binary (BRIEF-like) string: both are
//! measured on the task they serve here — picking the right corner among the corners of
//! a small search region — on renderings of one scene under known changes of view
//! (sub-pixel shift, rotation, scale, brightness and contrast, noise).
//!
//! Run with `--nocapture` to see the table; the assertions hold the conclusions drawn
//! from it. Measured, rank-1 accuracy over searches of 60 px (over the tracker's 25 px
//! in the last column), the tilted-rectangle scene:
//!
//! | view            | NCC 11×11 | NCC 17×17 | NCC 23×23 | BRIEF-256, 23×23 | NCC 11×11, 25 px |
//! |-----------------|-----------|-----------|-----------|------------------|------------------|
//! | shift 0.5 px    | 0.955     | 0.991     | 1.000     | 0.982            | 1.000            |
//! | gain 0.7, +40   | 0.977     | 1.000     | 1.000     | 1.000            | 1.000            |
//! | noise σ = 4     | 0.938     | 0.991     | 0.991     | 0.946            | 1.000            |
//! | rotation 10°    | 0.832     | 0.897     | 0.944     | 0.944            | 0.990            |
//! | rotation 20°    | 0.553     | 0.544     | 0.631     | 0.680            | 0.950            |
//! | scale 1.1       | 0.990     | 1.000     | 1.000     | 0.970            | 1.000            |
//!
//! So for equal support NCC is about as discriminating as BRIEF or better under
//! sub-pixel shift, photometric change, noise and scale, and BRIEF is better under
//! in-plane rotation of 20°; the default 11×11 patch gives up discrimination in wide
//! searches for locality, and is near-perfect in searches of the tracker's 25 px.

mod common;

use common::*;
use image::{GrayImage, Luma};
use vslam_vision::{Corner, HarrisOptions, describe, detect_corners, ncc};

const W: u32 = 320;
const H: u32 = 240;

/// A BRIEF descriptor: 256 intensity comparisons of point pairs (isotropic Gaussian,
/// σ = 23/5 px, clamped to ±11 px) on the image smoothed by a 5×5 binomial filter.
struct Brief {
    pairs: Vec<[(i32, i32); 2]>,
}

impl Brief {
    fn new() -> Brief {
        let mut rng = Rng(1234);
        let mut gauss = || {
            let n: f64 = (0..12).map(|_| rng.uniform()).sum::<f64>() - 6.0;
            (n * 23.0 / 5.0).round().clamp(-11.0, 11.0) as i32
        };
        let pairs = (0..256)
            .map(|_| [(gauss(), gauss()), (gauss(), gauss())])
            .collect();
        Brief { pairs }
    }

    fn describe(&self, smooth: &GrayImage, c: &Corner) -> Option<[u64; 4]> {
        let (x, y) = (c.x.round() as i32, c.y.round() as i32);
        let (w, h) = (smooth.width() as i32, smooth.height() as i32);
        if x < 11 || y < 11 || x + 11 >= w || y + 11 >= h {
            return None;
        }
        let at = |(dx, dy): (i32, i32)| smooth.get_pixel((x + dx) as u32, (y + dy) as u32).0[0];
        let mut d = [0u64; 4];
        for (i, [a, b]) in self.pairs.iter().enumerate() {
            if at(*a) < at(*b) {
                d[i / 64] |= 1 << (i % 64);
            }
        }
        Some(d)
    }
}

fn binomial5(img: &GrayImage) -> GrayImage {
    let k = [1u32, 4, 6, 4, 1];
    let (w, h) = (img.width() as i64, img.height() as i64);
    let px = |x: i64, y: i64| {
        u32::from(
            img.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32)
                .0[0],
        )
    };
    GrayImage::from_fn(img.width(), img.height(), |i, j| {
        let mut s = 0;
        for (a, ka) in k.iter().enumerate() {
            for (b, kb) in k.iter().enumerate() {
                s += ka * kb * px(i64::from(i) + a as i64 - 2, i64::from(j) + b as i64 - 2);
            }
        }
        Luma([((s + 128) / 256) as u8])
    })
}

/// One change of view: the map from reference-image points to the new image's points,
/// and an intensity change `(gain, offset, noise σ)`.
struct View {
    name: &'static str,
    forward: Box<dyn Fn(f64, f64) -> (f64, f64)>,
    inverse: Box<dyn Fn(f64, f64) -> (f64, f64)>,
    photometric: (f64, f64, f64),
}

fn similarity(name: &'static str, angle: f64, scale: f64, shift: (f64, f64)) -> View {
    let (cx, cy) = (f64::from(W) / 2.0, f64::from(H) / 2.0);
    let (s, c) = angle.sin_cos();
    View {
        name,
        forward: Box::new(move |x, y| {
            let (dx, dy) = (x - cx, y - cy);
            (
                cx + scale * (c * dx - s * dy) + shift.0,
                cy + scale * (s * dx + c * dy) + shift.1,
            )
        }),
        inverse: Box::new(move |u, v| {
            let (dx, dy) = ((u - shift.0 - cx) / scale, (v - shift.1 - cy) / scale);
            (cx + c * dx + s * dy, cy - s * dx + c * dy)
        }),
        photometric: (1.0, 0.0, 0.0),
    }
}

/// How one descriptor did over the searches of one view.
#[derive(Debug, Default, Clone, Copy)]
struct Score {
    /// Searches with exactly one true corner and at least one other.
    searches: usize,
    /// The true corner scored best.
    rank1: usize,
    /// The best passed the acceptance test and was another corner.
    accepted_wrong: usize,
}

impl Score {
    fn rank1(&self) -> f64 {
        self.rank1 as f64 / self.searches as f64
    }

    fn wrong(&self) -> f64 {
        self.accepted_wrong as f64 / self.searches as f64
    }

    fn tally(&mut self, best_is_true: bool, accepted: bool) {
        self.searches += 1;
        self.rank1 += usize::from(best_is_true);
        self.accepted_wrong += usize::from(!best_is_true && accepted);
    }
}

/// The crate's acceptance of an NCC match: at least 0.8, and its ratio test (0.9).
fn ncc_accepts(best: f32, second: f32) -> bool {
    best >= 0.8 && (1.0 - best) < 0.81 * (1.0 - second)
}

/// The usual acceptance of a Hamming distance: at most 64 of 256 bits, ratio 0.9.
fn brief_accepts(best: u32, second: u32) -> bool {
    best <= 64 && f64::from(best) < 0.9 * f64::from(second)
}

/// A reference rendering and a changed view of one scene, with their corners.
struct Pair {
    reference: GrayImage,
    moved: GrayImage,
    ca: Vec<Corner>,
    cb: Vec<Corner>,
    /// For each reference corner, its true position in the moved view.
    truth: Vec<(f64, f64)>,
}

fn render_pair(rects: &[Rect], view: &View) -> Pair {
    let reference = render_rects(W, H, rects, 4, |u, v| (u, v));
    let mut rng = Rng(99);
    let (gain, offset, sigma) = view.photometric;
    let moved = render_rects(W, H, rects, 4, |u, v| (view.inverse)(u, v));
    let moved = GrayImage::from_fn(W, H, |i, j| {
        let n: f64 = (0..12).map(|_| rng.uniform()).sum::<f64>() - 6.0;
        let v = gain * f64::from(moved.get_pixel(i, j).0[0]) + offset + sigma * n;
        Luma([v.round().clamp(0.0, 255.0) as u8])
    });
    let opts = HarrisOptions {
        per_cell: 12,
        ..HarrisOptions::default()
    };
    let ca = detect_corners(&reference, &opts).unwrap();
    let cb = detect_corners(&moved, &opts).unwrap();
    let truth = ca.iter().map(|a| (view.forward)(a.x, a.y)).collect();
    Pair {
        reference,
        moved,
        ca,
        cb,
        truth,
    }
}

/// For each search of `search` px around a reference corner's true position that holds
/// exactly one true corner (within 1.5 px) and some other: the candidates' indices, the
/// true one first. Only corners at least 13 px from the borders take part, so that every
/// descriptor compared exists for all of them (the same searches for each).
fn searches(pair: &Pair, search: f64) -> Vec<(usize, Vec<usize>)> {
    let inside = |c: &Corner| {
        c.x >= 13.0 && c.y >= 13.0 && c.x <= f64::from(W) - 14.0 && c.y <= f64::from(H) - 14.0
    };
    let mut out = Vec::new();
    for (i, &(tx, ty)) in pair.truth.iter().enumerate() {
        if !inside(&pair.ca[i]) {
            continue;
        }
        let dist = |j: usize| (pair.cb[j].x - tx).hypot(pair.cb[j].y - ty);
        let (truth, others): (Vec<usize>, Vec<usize>) = (0..pair.cb.len())
            .filter(|&j| inside(&pair.cb[j]) && dist(j) <= search)
            .partition(|&j| dist(j) < 1.5);
        if truth.len() == 1 && !others.is_empty() {
            out.push((i, [truth, others].concat()));
        }
    }
    out
}

/// NCC with patches of `radius`, over the searches where every descriptor exists.
fn ncc_score(pair: &Pair, found: &[(usize, Vec<usize>)], radius: u32) -> Score {
    let pa = describe(&pair.reference, &pair.ca, radius);
    let pb = describe(&pair.moved, &pair.cb, radius);
    let mut score = Score::default();
    for (i, cands) in found {
        let Some(a) = &pa[*i] else { continue };
        let Some(b) = cands
            .iter()
            .map(|&j| pb[j].as_ref())
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let mut s: Vec<(f32, usize)> = b.iter().enumerate().map(|(k, b)| (ncc(a, b), k)).collect();
        s.sort_by(|x, y| y.0.total_cmp(&x.0));
        score.tally(s[0].1 == 0, ncc_accepts(s[0].0, s[1].0));
    }
    score
}

/// BRIEF over the same kind of searches.
fn brief_score(pair: &Pair, found: &[(usize, Vec<usize>)], brief: &Brief) -> Score {
    let (sa, sb) = (binomial5(&pair.reference), binomial5(&pair.moved));
    let mut score = Score::default();
    for (i, cands) in found {
        let Some(a) = brief.describe(&sa, &pair.ca[*i]) else {
            continue;
        };
        let Some(b) = cands
            .iter()
            .map(|&j| brief.describe(&sb, &pair.cb[j]))
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let hamming = |d: &[u64; 4]| {
            d.iter()
                .zip(&a)
                .map(|(x, y)| (x ^ y).count_ones())
                .sum::<u32>()
        };
        let mut s: Vec<(u32, usize)> = b.iter().enumerate().map(|(k, d)| (hamming(d), k)).collect();
        s.sort();
        score.tally(s[0].1 == 0, brief_accepts(s[0].0, s[1].0));
    }
    score
}

#[test]
#[allow(clippy::print_stderr)]
fn ncc_patches_discriminate_as_well_as_brief_for_equal_support() {
    let brief = Brief::new();
    let mut rng = Rng(2024);
    // Tilted rectangles (varied corners) and axis-aligned ones (corners that all look
    // alike: the hard case for any descriptor).
    let scenes = [
        ("tilted", random_tilted_rects(&mut rng, W, H, 90)),
        ("aligned", random_rects(&mut rng, W, H, 90)),
    ];
    let mut photometric = similarity("gain 0.7, offset +40", 0.0, 1.0, (0.5, 0.5));
    photometric.photometric = (0.7, 40.0, 0.0);
    let mut noisy = similarity("noise σ = 4 grey levels", 0.0, 1.0, (0.5, 0.5));
    noisy.photometric = (1.0, 0.0, 4.0);
    let views = [
        similarity("shift (0.5, 0.5) px", 0.0, 1.0, (0.5, 0.5)),
        photometric,
        noisy,
        similarity("rotation 10°", 10f64.to_radians(), 1.0, (0.0, 0.0)),
        similarity("rotation 20°", 20f64.to_radians(), 1.0, (0.0, 0.0)),
        similarity("scale 1.1", 0.0, 1.1, (0.0, 0.0)),
    ];
    eprintln!("rank-1 accuracy (accepted wrong) per descriptor; searches");
    eprintln!(
        "{:8} {:24} {:>6} | {:>12} {:>12} {:>12} {:>12} | {:>12}",
        "scene", "view", "search", "NCC 11", "NCC 17", "NCC 23", "BRIEF 23", "NCC 11 @25px"
    );
    let cell = |s: &Score| format!("{:.3} ({:.3})", s.rank1(), s.wrong());
    for (scene, rects) in &scenes {
        for v in &views {
            let pair = render_pair(rects, v);
            let wide = searches(&pair, 60.0);
            let n = [5, 8, 11].map(|r| ncc_score(&pair, &wide, r));
            let b = brief_score(&pair, &wide, &brief);
            let near = ncc_score(&pair, &searches(&pair, 25.0), 5);
            eprintln!(
                "{scene:8} {:24} {:>6} | {:>12} {:>12} {:>12} {:>12} | {:>12}",
                v.name,
                wide.len(),
                cell(&n[0]),
                cell(&n[1]),
                cell(&n[2]),
                cell(&b),
                cell(&near)
            );
            assert!(
                n.iter().chain([&b, &near]).all(|s| s.searches >= 30),
                "{scene}, {}",
                v.name
            );
            if !v.name.starts_with("rotation") {
                // For equal support NCC is about as discriminating as BRIEF or better:
                // within two searches of ~100 (the sampling noise of this comparison).
                assert!(
                    n[2].rank1() >= b.rank1() - 0.025,
                    "{scene}, {}: {n:?} {b:?}",
                    v.name
                );
                assert!(
                    n[2].wrong() <= b.wrong() + 0.025,
                    "{scene}, {}: {n:?} {b:?}",
                    v.name
                );
            }
            if *scene == "tilted" && !v.name.contains("20°") {
                // The default patch in a tracker-sized search.
                assert!(near.rank1() >= 0.95, "{scene}, {}: {near:?}", v.name);
            }
        }
    }
}
