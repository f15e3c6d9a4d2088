//! Following features by pyramidal Lucas–Kanade ([`crate::lk`]) from their last pixel in
//! the previous image, for the front end ([`crate::FrontEndOptions::lk`]): a track is
//! followed from where it was, starting from where the caller expects it on its
//! [`SearchSegment`], and kept only if the result lies within the tracking corridor of
//! that segment and its patch still agrees (NCC) with the track's patch; a mapped
//! landmark seen in the previous image is followed the same way from its last match,
//! starting at its prediction, and kept only inside its χ² ellipse and if its patch
//! agrees with its template.
//!
//! A followed point is not a Harris corner: it is where the window's intensities agree
//! best, to a fraction of a pixel, with the window around the previous pixel. Corners are
//! still detected every frame, to start new tracks and to find what LK loses.

use image::GrayImage;
use nalgebra::{Matrix2, Vector2};

use super::{FeatureObservation, Found, LastSeen};
use crate::error::VisionError;
use crate::harris::Corner;
use crate::lk::{LkOptions, LkOutcome, Pyramid, track};
use crate::matching::Prediction;
use crate::patch::{Patch, ncc};
use crate::tracker::{SearchSegment, Track, TrackedCorner};

/// Which patch a followed track is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LkReference {
    /// The track's patch from its first view (no drift, but lost once its appearance
    /// changes).
    First,
    /// Its patch in the previous image (follows a changing appearance, may drift).
    Previous,
}

/// Where a landmark's following starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandmarkGuess {
    /// Its last pixel moved by its last image motion: the image alone, the filter's
    /// prediction only gates the result.
    Motion,
    /// The filter's prediction.
    Prediction,
    /// The motion guess, then the prediction if that fails.
    Both,
}

/// The options of following by Lucas–Kanade. The defaults are set a priori, not fitted
/// to a data set (on the KITTI excerpt no variant tried met its targets; see
/// `vslam::images::kitti_lk_front_end`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkFollow {
    /// The tracker itself.
    pub lk: LkOptions,
    /// Which patch a track is compared with.
    pub reference: LkReference,
    /// Smallest NCC of a followed track's patch with its reference, in (−1, 1].
    pub min_score: f32,
    /// Guesses tried along the segment (evenly, both ends included) when the first one
    /// (the segment's point nearest where the feature's last image motion takes it)
    /// fails, 0..=16.
    pub segment_guesses: u32,
    /// Whether mapped landmarks seen in the previous image are followed too (else they
    /// are only searched for among the corners inside their ellipses).
    pub landmarks: bool,
    /// Where a landmark's following starts.
    pub landmark_guess: LandmarkGuess,
    /// Which patch a followed landmark is compared with: its track's first patch, or its
    /// template (the patch of its latest match with
    /// [`crate::FrontEndOptions::refresh_templates`]).
    pub landmark_reference: LkReference,
    /// Corners this close to a followed point \[px\] start no track (they are it), ≥ 0.
    pub suppress_px: f64,
}

impl Default for LkFollow {
    fn default() -> Self {
        Self {
            lk: LkOptions::default(),
            reference: LkReference::First,
            min_score: 0.8,
            segment_guesses: 3,
            landmarks: true,
            landmark_guess: LandmarkGuess::Motion,
            landmark_reference: LkReference::First,
            suppress_px: 4.0,
        }
    }
}

impl LkFollow {
    /// Checks the values; errors name the field.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] naming the field.
    pub fn validate(&self) -> Result<(), VisionError> {
        self.lk.validate()?;
        let bad = |name, value: f64, reason| {
            Err(VisionError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        if !(self.min_score > -1.0 && self.min_score <= 1.0) {
            return bad(
                "lk_follow.min_score",
                f64::from(self.min_score),
                "must be in (-1, 1]",
            );
        }
        if self.segment_guesses > 16 {
            return bad(
                "lk_follow.segment_guesses",
                f64::from(self.segment_guesses),
                "must be in 0..=16",
            );
        }
        if !(self.suppress_px >= 0.0 && self.suppress_px <= 1000.0) {
            return bad(
                "lk_follow.suppress_px",
                self.suppress_px,
                "must be in [0, 1000]",
            );
        }
        Ok(())
    }
}

/// The point of `segment` nearest `p`.
fn nearest_on(segment: &SearchSegment, p: &Vector2<f64>) -> Vector2<f64> {
    let d = segment.near - segment.far;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        ((p - segment.far).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    segment.far + d * t
}

/// The guesses for a feature last at `last`, whose last image motion was `motion`,
/// expected on `segment`: the segment's point nearest `last + motion`, then
/// `extra` points evenly along it.
pub(crate) fn guesses(
    segment: &SearchSegment,
    last: &Vector2<f64>,
    motion: &Vector2<f64>,
    extra: u32,
) -> Vec<Vector2<f64>> {
    let mut out = vec![nearest_on(segment, &(last + motion))];
    if (segment.near - segment.far).norm() > 1.0 {
        for i in 0..extra {
            let t = if extra == 1 {
                0.5
            } else {
                f64::from(i) / f64::from(extra - 1)
            };
            out.push(segment.far + (segment.near - segment.far) * t);
        }
    }
    out
}

/// A track to follow: its last pixel, its last motion, its segment and its corridor, and
/// the patch it is compared with.
pub(crate) struct TrackToFollow<'a> {
    pub last: Vector2<f64>,
    pub motion: Vector2<f64>,
    pub segment: SearchSegment,
    pub corridor: f64,
    pub reference: &'a Patch,
}

/// Follows one track: the best-scoring result of its guesses that converges within the
/// corridor with an NCC of at least `min_score` (the first guess alone when it passes),
/// with its patch.
pub(crate) fn follow_track(
    prev: &Pyramid,
    next: &Pyramid,
    image: &GrayImage,
    t: &TrackToFollow<'_>,
    o: &LkFollow,
) -> Result<Option<(Vector2<f64>, Patch)>, VisionError> {
    let mut best: Option<(f32, Vector2<f64>, Patch)> = None;
    for (k, guess) in guesses(&t.segment, &t.last, &t.motion, o.segment_guesses)
        .into_iter()
        .enumerate()
    {
        if k > 0 && best.is_some() {
            break;
        }
        let LkOutcome::Converged(p) = track(prev, next, t.last, guess, &o.lk)? else {
            continue;
        };
        if t.segment.distance(&p.position) > t.corridor {
            continue;
        }
        if best
            .as_ref()
            .is_some_and(|b| (b.1 - p.position).norm() < 0.5)
        {
            continue;
        }
        let Some(patch) = Patch::sample(image, p.position.x, p.position.y, t.reference.radius())
        else {
            continue;
        };
        let score = ncc(t.reference, &patch);
        if score >= o.min_score && best.as_ref().is_none_or(|b| score > b.0) {
            best = Some((score, p.position, patch));
        }
    }
    Ok(best.map(|(_, z, p)| (z, p)))
}

/// Follows a mapped landmark from `last` starting at its prediction `z` with innovation
/// covariance `s`: kept inside the χ² ellipse `gate` and with an NCC of at least
/// `min_score` against its `template`; returns its pixel and patch.
#[allow(clippy::too_many_arguments)]
pub(crate) fn follow_landmark(
    prev: &Pyramid,
    next: &Pyramid,
    image: &GrayImage,
    last: Vector2<f64>,
    motion: Vector2<f64>,
    z: Vector2<f64>,
    s: &Matrix2<f64>,
    gate: f64,
    template: &Patch,
    min_score: f32,
    o: &LkFollow,
) -> Result<Option<(Vector2<f64>, Patch)>, VisionError> {
    let Some(s_inv) = s.try_inverse() else {
        return Ok(None);
    };
    let guesses: &[Vector2<f64>] = match o.landmark_guess {
        LandmarkGuess::Motion => &[last + motion],
        LandmarkGuess::Prediction => &[z],
        LandmarkGuess::Both => &[last + motion, z],
    };
    for guess in guesses {
        let LkOutcome::Converged(p) = track(prev, next, last, *guess, &o.lk)? else {
            continue;
        };
        let d = p.position - z;
        if !((d.transpose() * s_inv * d)[0] <= gate) {
            continue;
        }
        let Some(patch) = Patch::sample(image, p.position.x, p.position.y, template.radius())
        else {
            continue;
        };
        if ncc(template, &patch) >= min_score {
            return Ok(Some((p.position, patch)));
        }
    }
    Ok(None)
}

impl super::FrontEnd {
    /// Marks the corners within [`LkFollow::suppress_px`] of a followed point taken.
    pub(super) fn suppress(&self, corners: &[Corner], z: &Vector2<f64>, taken: &mut [bool]) {
        let Some(f) = &self.options.lk else { return };
        for (c, t) in corners.iter().zip(taken.iter_mut()) {
            if (Vector2::new(c.x, c.y) - z).norm() <= f.suppress_px {
                *t = true;
            }
        }
    }

    /// The `searched` landmarks seen in the previous image followed into this one (with
    /// [`LkFollow::landmarks`]): their indices, pixels and patches.
    pub(super) fn follow_landmarks(
        &self,
        image: &GrayImage,
        next: Option<&Pyramid>,
        searched: &[Prediction],
        templates: &[&Patch],
    ) -> Result<Vec<(usize, Vector2<f64>, Patch)>, VisionError> {
        let (Some(f), Some(prev), Some(next)) = (&self.options.lk, &self.previous, next) else {
            return Ok(Vec::new());
        };
        if !f.landmarks {
            return Ok(Vec::new());
        }
        let m = &self.options.matching;
        let mut out: Vec<(usize, Vector2<f64>, Patch)> = Vec::new();
        for (i, (p, template)) in searched.iter().zip(templates).enumerate() {
            let Some(seen) = prev.seen.get(&p.id) else {
                continue;
            };
            let template = match f.landmark_reference {
                LkReference::First => self.first_patches.get(&p.id).unwrap_or(template),
                LkReference::Previous => template,
            };
            let Some((z, patch)) = follow_landmark(
                &prev.pyramid,
                next,
                image,
                seen.pixel,
                seen.motion,
                p.z,
                &p.s,
                m.chi2_gate,
                template,
                m.min_score,
                f,
            )?
            else {
                continue;
            };
            // Two landmarks on one point: neither is trusted to be it.
            if let Some(at) = out.iter().position(|o| (o.1 - z).norm() < 1.0) {
                out.remove(at);
                continue;
            }
            out.push((i, z, patch));
        }
        Ok(out)
    }

    /// Follows the live tracks into this image (they were all seen in the previous one),
    /// observing the followed ones and marking the corners they are at taken; the lost
    /// ones leave the tracker (as missed tracks when those are looked for again). Then
    /// starts tracks on the free corners; returns the new ones.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn follow_tracks(
        &mut self,
        image: &GrayImage,
        next: &Pyramid,
        corners: &[Corner],
        patches: &[Option<Patch>],
        taken: &mut [bool],
        track_motion: &dyn Fn(&LastSeen) -> Option<SearchSegment>,
        observations: &mut Vec<FeatureObservation>,
    ) -> Result<Vec<TrackedCorner>, VisionError> {
        let (Some(f), Some(prev)) = (self.options.lk, self.previous.take()) else {
            return Ok(Vec::new());
        };
        let corridor = self.options.tracking.search_radius_px;
        let tracks: Vec<Track> = self.tracker.tracks().to_vec();
        for t in &tracks {
            let segment = track_motion(&LastSeen {
                pixel: t.last,
                frames_ago: 1,
            })
            .filter(SearchSegment::is_finite);
            let seen = prev.seen.get(&t.id);
            let reference = match f.reference {
                LkReference::First => &t.patch,
                LkReference::Previous => seen.and_then(|s| s.patch.as_ref()).unwrap_or(&t.patch),
            };
            let result = match segment {
                Some(segment) => follow_track(
                    &prev.pyramid,
                    next,
                    image,
                    &TrackToFollow {
                        last: t.last,
                        motion: seen.map_or_else(Vector2::zeros, |s| s.motion),
                        segment,
                        corridor,
                        reference,
                    },
                    &f,
                )?,
                None => None,
            };
            match result.and_then(|(z, _)| Some((z, self.tracker.advance(t.id, z)?))) {
                Some((z, length)) => {
                    self.suppress(corners, &z, taken);
                    observations.push(FeatureObservation {
                        feature: t.id,
                        z,
                        corner: None,
                        found: Found::Tracked { length },
                    });
                }
                None => {
                    if let Some(track) = self.tracker.remove(t.id)
                        && self.options.missed_frames > 0
                    {
                        self.dormant.push(super::Dormant {
                            track,
                            ago: 1,
                            missed: true,
                        });
                    }
                }
            }
        }
        self.previous = Some(prev);
        self.tracker.start(corners, patches, taken)
    }

    /// Keeps this image's pyramid and the features seen in it, for the next image.
    pub(super) fn remember(
        &mut self,
        image: &GrayImage,
        pyramid: Pyramid,
        observations: &[FeatureObservation],
    ) {
        let previous_image = self.previous.take();
        let keep_patch = self
            .options
            .lk
            .is_some_and(|f| f.reference == LkReference::Previous);
        let radius = self.options.patch_radius;
        let seen = observations
            .iter()
            .map(|o| {
                let motion = previous_image
                    .as_ref()
                    .and_then(|p| p.seen.get(&o.feature))
                    .map_or_else(Vector2::zeros, |s| o.z - s.pixel);
                let patch = keep_patch
                    .then(|| Patch::sample(image, o.z.x, o.z.y, radius))
                    .flatten();
                (
                    o.feature,
                    super::Seen {
                        pixel: o.z,
                        motion,
                        patch,
                    },
                )
            })
            .collect();
        self.previous = Some(super::Previous { pyramid, seen });
    }
}
