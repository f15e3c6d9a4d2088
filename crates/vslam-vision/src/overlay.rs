//! A picture of what the front end did in one frame, for a person to check it: the
//! detected corners (blue crosses), each searched landmark's predicted χ² ellipse
//! (yellow), the accepted matches (green circles, joined to their prediction) and the
//! tracked features not yet mapped (red dots).

use image::{GrayImage, Rgb, RgbImage};
use imageproc::drawing::{
    draw_cross_mut, draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut,
};
use nalgebra::{Matrix2, SymmetricEigen};

use crate::frontend::{Found, Frame};

const CORNER: Rgb<u8> = Rgb([40, 150, 255]);
const ELLIPSE: Rgb<u8> = Rgb([255, 215, 0]);
const MATCH: Rgb<u8> = Rgb([0, 220, 60]);
const TRACK: Rgb<u8> = Rgb([255, 50, 40]);

/// Draws `frame` (what [`FrontEnd::process`](crate::FrontEnd::process) made of `image`)
/// over the image; the ellipses are drawn at the χ² value `gate`.
pub fn draw_frame(image: &GrayImage, frame: &Frame, gate: f64) -> RgbImage {
    let mut out = RgbImage::from_fn(image.width(), image.height(), |x, y| {
        let g = image.get_pixel(x, y).0[0];
        Rgb([g, g, g])
    });
    let at = |v: f64| v.round().clamp(-1e6, 1e6) as i32;
    for c in &frame.corners {
        draw_cross_mut(&mut out, CORNER, at(c.x), at(c.y));
    }
    for p in &frame.searched {
        ellipse(&mut out, p.z.x, p.z.y, &p.s, gate);
    }
    for m in &frame.matches {
        let (Some(p), Some(c)) = (
            frame.searched.get(m.prediction),
            frame.corners.get(m.corner),
        ) else {
            continue;
        };
        draw_line_segment_mut(
            &mut out,
            (p.z.x as f32, p.z.y as f32),
            (c.x as f32, c.y as f32),
            MATCH,
        );
        draw_hollow_circle_mut(&mut out, (at(c.x), at(c.y)), 5, MATCH);
    }
    for o in &frame.observations {
        match (o.found, o.corner) {
            (Found::Tracked { .. }, _) => {
                draw_filled_circle_mut(&mut out, (at(o.z.x), at(o.z.y)), 2, TRACK);
            }
            // A landmark followed by Lucas–Kanade (at no corner; the corner matches are
            // drawn above).
            (Found::Matched, None) => {
                draw_hollow_circle_mut(&mut out, (at(o.z.x), at(o.z.y)), 5, MATCH);
            }
            (Found::Matched, Some(_)) => {}
        }
    }
    out
}

/// The ellipse (z − c)ᵀ S⁻¹ (z − c) = gate as a closed polyline; nothing for an S that is
/// not positive definite or an ellipse larger than the image a hundred times over.
fn ellipse(out: &mut RgbImage, cx: f64, cy: f64, s: &Matrix2<f64>, gate: f64) {
    let eig = SymmetricEigen::new(*s);
    if !(eig.eigenvalues.min() > 0.0) || !gate.is_finite() || gate <= 0.0 {
        return;
    }
    let axes = eig.eigenvalues.map(|l| (gate * l).sqrt());
    if axes.max() > 100.0 * f64::from(out.width().max(out.height())) {
        return;
    }
    let point = |k: usize| {
        let a = std::f64::consts::TAU * k as f64 / 48.0;
        let local = nalgebra::Vector2::new(axes[0] * a.cos(), axes[1] * a.sin());
        let p = eig.eigenvectors * local;
        ((cx + p.x) as f32, (cy + p.y) as f32)
    };
    for k in 0..48 {
        draw_line_segment_mut(out, point(k), point(k + 1), ELLIPSE);
    }
}

/// One feature's path through the frames, for [`draw_tracks`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackPath {
    /// Its positions, frame after frame \[px\].
    pub points: Vec<nalgebra::Vector2<f64>>,
    /// Whether it became a landmark (found by active search at some frame).
    pub mapped: bool,
}

/// Draws every path over `image` (green for a feature that became a landmark, red for
/// one that stayed a track), with a dot at its last position.
pub fn draw_tracks(image: &GrayImage, paths: &[TrackPath]) -> RgbImage {
    let mut out = RgbImage::from_fn(image.width(), image.height(), |x, y| {
        let g = image.get_pixel(x, y).0[0];
        Rgb([g, g, g])
    });
    for p in paths {
        let colour = if p.mapped { MATCH } else { TRACK };
        for w in p.points.windows(2) {
            draw_line_segment_mut(
                &mut out,
                (w[0].x as f32, w[0].y as f32),
                (w[1].x as f32, w[1].y as f32),
                colour,
            );
        }
        if let Some(last) = p.points.last()
            && last.iter().all(|v| v.is_finite())
        {
            let at = |v: f64| v.round().clamp(-1e6, 1e6) as i32;
            draw_filled_circle_mut(&mut out, (at(last.x), at(last.y)), 2, colour);
        }
    }
    out
}
