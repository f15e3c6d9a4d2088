//! The visual front end of one camera, frame by frame: Harris corners and their patches;
//! each mapped landmark searched for only inside its predicted χ² ellipse (active search)
//! against the patch it was first seen with; every other corner tracked from frame to
//! frame, so that a feature's views are paired by its track, never by a label.
//!
//! A feature's id is its track's id, and it stays the id of the landmark the pipeline
//! makes of it: the caller hands the pipeline's predictions back with those ids, and the
//! front end keeps one template per feature that is tracked or mapped.

use std::collections::{HashMap, HashSet};

use image::GrayImage;
use nalgebra::Vector2;

use crate::VisionError;
use crate::harris::{Corner, HarrisOptions, detect_corners};
use crate::matching::{Match, MatchOptions, Prediction, match_predictions};
use crate::patch::{Patch, describe};
use crate::tracker::{
    SearchSegment, SegmentSearch, Track, Tracker, TrackerOptions, search_segments,
};

/// The front end's settings: one small struct per component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontEndOptions {
    /// The corner detector.
    pub harris: HarrisOptions,
    /// Half-size of the appearance patch \[px\] (11 × 11 for 5).
    pub patch_radius: u32,
    /// Active search of mapped landmarks.
    pub matching: MatchOptions,
    /// Tracking of features not yet mapped.
    pub tracking: TrackerOptions,
    /// The search when the predictions look lost (off: `None`).
    pub lost: Option<LostSearch>,
    /// How long a track that left the image is looked for again where the camera's
    /// motion brings it back \[frames\] (0: a track that leaves is ended); one back in
    /// view but not found is looked for in the next images, up to this limit.
    pub dormant_frames: u32,
    /// How long a track lost inside the image (its corner not detected or not
    /// recognized) is looked for again \[frames\] (0: a lost track is ended); once the
    /// camera's motion takes it out of view, it waits as one that left the image.
    pub missed_frames: u32,
    /// The search radius for a returning track grows by this much per frame away \[px\],
    /// up to [`MatchOptions::max_search_px`], from the tracker's radius.
    pub dormant_growth_px: f64,
    /// Corners this close to an unfound landmark's prediction \[px\] (or inside its
    /// ellipse) start no track.
    pub exclusion_px: f64,
    /// Whether a landmark's template becomes the patch of its latest accepted match
    /// (else it stays the patch of the feature's first view).
    pub refresh_templates: bool,
}

impl Default for FrontEndOptions {
    fn default() -> Self {
        Self {
            harris: HarrisOptions::default(),
            patch_radius: 5,
            matching: MatchOptions::default(),
            tracking: TrackerOptions::default(),
            lost: Some(LostSearch::default()),
            exclusion_px: 10.0,
            dormant_frames: 60,
            missed_frames: 3,
            dormant_growth_px: 1.0,
            refresh_templates: true,
        }
    }
}

impl FrontEndOptions {
    /// How many images back a feature the front end still looks for may have been last
    /// seen ([`LastSeen::frames_ago`] is at most this): a caller that predicts from past
    /// camera poses keeps that many besides the newest.
    pub fn frames_back(&self) -> u32 {
        self.dormant_frames.max(self.missed_frames).max(1)
    }

    /// Checks every component's options; errors name the field.
    ///
    /// # Errors
    /// [`VisionError`] naming the first invalid field.
    pub fn validate(&self) -> Result<(), VisionError> {
        self.harris.validate()?;
        self.matching.validate()?;
        self.tracking.validate()?;
        if let Some(l) = &self.lost {
            l.validate()?;
        }
        if self.patch_radius == 0 || self.patch_radius > 32 {
            return Err(VisionError::InvalidOption {
                name: "patch_radius",
                value: f64::from(self.patch_radius),
                reason: "must be in 1..=32",
            });
        }
        Ok(())
    }
}

/// When most searched landmarks are not found inside their ellipses, the odometry has
/// probably failed (a slip, a lift) and the predictions are off: the ones not found are
/// then looked for by appearance alone in a wide disc, and the pipeline's gate and fault
/// recovery judge the matches (they fail the gate, the recovery inflates the pose, the
/// association accepts those that agree).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LostSearch {
    /// At least this many landmarks must have been searched.
    pub min_searched: usize,
    /// Lost when fewer than this fraction of them were found, in (0, 1].
    pub found_fraction: f64,
    /// Radius of the wide search \[px\].
    pub radius_px: f64,
    /// Minimum NCC of a wide-search match (above the ellipse search's: appearance alone
    /// decides here).
    pub min_score: f32,
}

impl Default for LostSearch {
    fn default() -> Self {
        Self {
            min_searched: 4,
            found_fraction: 0.34,
            radius_px: 150.0,
            min_score: 0.95,
        }
    }
}

impl LostSearch {
    /// Checks the values; errors name the field.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] naming the field.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |name, value: f64, reason| VisionError::InvalidOption {
            name,
            value,
            reason,
        };
        if !(self.found_fraction > 0.0 && self.found_fraction <= 1.0) {
            return Err(bad(
                "lost.found_fraction",
                self.found_fraction,
                "must be in (0, 1]",
            ));
        }
        if !(self.radius_px > 0.0 && self.radius_px <= 10_000.0) {
            return Err(bad(
                "lost.radius_px",
                self.radius_px,
                "must be in (0, 10000]",
            ));
        }
        if !(self.min_score > -1.0 && self.min_score <= 1.0) {
            return Err(bad(
                "lost.min_score",
                f64::from(self.min_score),
                "must be in (-1, 1]",
            ));
        }
        Ok(())
    }
}

/// The wide search of [`LostSearch`] for the predictions `matches` did not find, over the
/// corners it did not take; indices as `matches`'.
fn wide_search(
    searched: &[Prediction],
    templates: &[&Patch],
    corners: &[Corner],
    patches: &[Option<Patch>],
    matches: &[Match],
    options: &MatchOptions,
    lost: &LostSearch,
) -> Result<Vec<Match>, VisionError> {
    let found: HashSet<usize> = matches.iter().map(|m| m.prediction).collect();
    let taken: HashSet<usize> = matches.iter().map(|m| m.corner).collect();
    let missing: Vec<usize> = (0..searched.len()).filter(|i| !found.contains(i)).collect();
    let free: Vec<usize> = (0..corners.len()).filter(|i| !taken.contains(i)).collect();
    // A disc of the radius as the χ² ellipse of an isotropic S.
    let wide = MatchOptions {
        min_score: lost.min_score,
        max_search_px: lost.radius_px,
        ..*options
    };
    let s = nalgebra::Matrix2::identity() * (lost.radius_px.powi(2) / wide.chi2_gate);
    let predictions: Vec<Prediction> = missing
        .iter()
        .map(|&i| Prediction { s, ..searched[i] })
        .collect();
    let their_templates: Vec<&Patch> = missing.iter().map(|&i| templates[i]).collect();
    let free_corners: Vec<Corner> = free.iter().map(|&i| corners[i]).collect();
    let free_patches: Vec<Option<Patch>> = free.iter().map(|&i| patches[i].clone()).collect();
    let wide_matches = match_predictions(
        &predictions,
        &their_templates,
        &free_corners,
        &free_patches,
        &wide,
    )?;
    Ok(wide_matches
        .into_iter()
        .map(|m| Match {
            prediction: missing[m.prediction],
            corner: free[m.corner],
            ..m
        })
        .collect())
}

/// How a feature was found in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// A mapped landmark, by active search inside its predicted ellipse.
    Matched,
    /// A feature not yet mapped, by its track (`length` frames so far, 1 when new).
    Tracked {
        /// Frames the track has been seen in, this one included.
        length: u32,
    },
}

/// One feature observed in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureObservation {
    /// The feature's id (its track's id, and its landmark's feature id once mapped).
    pub feature: u64,
    /// Where it is \[px\] (pixel centres at integers).
    pub z: Vector2<f64>,
    /// Its corner's index in [`Frame::corners`].
    pub corner: usize,
    /// How it was found.
    pub found: Found,
}

/// What the front end made of one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// Every corner detected.
    pub corners: Vec<Corner>,
    /// The predictions that were searched for (in the image, with a template).
    pub searched: Vec<Prediction>,
    /// The active-search matches (indices into `searched` and `corners`).
    pub matches: Vec<Match>,
    /// Every feature observed: the matches, then the tracked features.
    pub observations: Vec<FeatureObservation>,
    /// Tracks that ended in this frame (not found again; a feature that became a
    /// landmark is not among them): their features will not be seen again.
    pub ended: Vec<u64>,
}

/// The front end's state: the tracker and one template per tracked or mapped feature.
#[derive(Debug, Clone)]
pub struct FrontEnd {
    options: FrontEndOptions,
    tracker: Tracker,
    templates: HashMap<u64, Patch>,
    /// Every feature the pipeline has predicted (mapped at some time): their templates
    /// stay while they are out of view.
    mapped: HashSet<u64>,
    /// Tracks that left the image: where the camera's motion has taken them since, and
    /// for how many frames.
    dormant: Vec<Dormant>,
}

/// A track out of the image, waiting to come back.
#[derive(Debug, Clone)]
struct Dormant {
    track: Track,
    /// Frames since it was last seen, counting the current one.
    ago: u32,
    /// Whether it was lost inside the image (else it left the image).
    missed: bool,
}

/// What [`FrontEnd::revive`] did to the dormant tracks.
#[derive(Debug, Default)]
struct Revival {
    /// The tracks that expired.
    expired: Vec<u64>,
    /// The tracks found again with their pixels, to resume after the image's tracking.
    found: Vec<(Track, Vector2<f64>)>,
}

/// Where a feature was seen last, for the caller to predict where it is now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastSeen {
    /// Its pixel then.
    pub pixel: Vector2<f64>,
    /// How many processed images ago (1: the previous image).
    pub frames_ago: u32,
}

impl FrontEnd {
    /// A front end with these options.
    ///
    /// # Errors
    /// [`VisionError`] naming an invalid option.
    pub fn new(options: FrontEndOptions) -> Result<Self, VisionError> {
        options.validate()?;
        Ok(Self {
            tracker: Tracker::new(options.tracking)?,
            options,
            templates: HashMap::new(),
            mapped: HashSet::new(),
            dormant: Vec::new(),
        })
    }

    /// The options.
    pub fn options(&self) -> &FrontEndOptions {
        &self.options
    }

    /// The tracks of features not yet mapped.
    pub fn tracks(&self) -> &[Track] {
        self.tracker.tracks()
    }

    /// Processes one image. `predictions` are the mapped landmarks' predicted pixels and
    /// innovation covariances (id = feature id); `track_motion` says where a tracked
    /// feature [`LastSeen`] at a pixel some images ago is expected in this one: its
    /// epipolar segment from the camera's motion since then, or one point (for example
    /// the camera's rotation alone), `None` to drop it.
    ///
    /// # Errors
    /// [`VisionError`] for an image the detector cannot use (see
    /// [`detect_corners`]).
    pub fn process(
        &mut self,
        image: &GrayImage,
        predictions: &[Prediction],
        track_motion: &dyn Fn(&LastSeen) -> Option<SearchSegment>,
    ) -> Result<Frame, VisionError> {
        let corners = detect_corners(image, &self.options.harris)?;
        let patches = describe(image, &corners, self.options.patch_radius);
        let (w, h) = (f64::from(image.width()), f64::from(image.height()));
        let margin = f64::from(self.options.patch_radius);
        let searched: Vec<Prediction> = predictions
            .iter()
            .filter(|p| {
                p.z.x >= margin
                    && p.z.y >= margin
                    && p.z.x <= w - 1.0 - margin
                    && p.z.y <= h - 1.0 - margin
                    && self.templates.contains_key(&p.id)
            })
            .copied()
            .collect();
        let templates: Vec<&Patch> = searched
            .iter()
            .filter_map(|p| self.templates.get(&p.id))
            .collect();
        let mut matches = match_predictions(
            &searched,
            &templates,
            &corners,
            &patches,
            &self.options.matching,
        )?;
        if let Some(lost) = self.options.lost
            && searched.len() >= lost.min_searched
            && (matches.len() as f64) < lost.found_fraction * searched.len() as f64
        {
            matches.extend(wide_search(
                &searched,
                &templates,
                &corners,
                &patches,
                &matches,
                &self.options.matching,
                &lost,
            )?);
        }
        let mut taken = vec![false; corners.len()];
        let mut observations = Vec::with_capacity(corners.len());
        for m in &matches {
            taken[m.corner] = true;
            // The landmark's appearance follows its latest accepted match (its view
            // changes with the distance and the angle it is seen from).
            if self.options.refresh_templates
                && let Some(Some(p)) = patches.get(m.corner)
            {
                self.templates.insert(searched[m.prediction].id, p.clone());
            }
            observations.push(FeatureObservation {
                feature: searched[m.prediction].id,
                z: corner_z(&corners[m.corner]),
                corner: m.corner,
                found: Found::Matched,
            });
        }
        // A corner inside the ellipse of a landmark that was searched for but not found is
        // not a new feature: it is most likely that landmark, seen too differently to
        // match, and tracking it would map it twice.
        let found: HashSet<usize> = matches.iter().map(|m| m.prediction).collect();
        for (i, p) in searched
            .iter()
            .enumerate()
            .filter(|(i, _)| !found.contains(i))
        {
            let Some(s_inv) = p.s.try_inverse() else {
                continue;
            };
            let gate = self.options.matching.chi2_gate;
            for (c, t) in corners.iter().zip(taken.iter_mut()) {
                let d = Vector2::new(c.x, c.y) - p.z;
                if d.norm() <= self.options.exclusion_px || (d.transpose() * s_inv * d)[0] <= gate {
                    *t = true;
                }
            }
            let _ = i;
        }
        // A mapped feature is looked for by active search alone.
        for p in predictions {
            self.tracker.remove(p.id);
            self.mapped.insert(p.id);
        }
        // Nor is it revived as a track: that would observe it twice in one image.
        let mapped = &self.mapped;
        self.dormant.retain(|d| !mapped.contains(&d.track.id));
        let before: Vec<u64> = self.tracker.tracks().iter().map(|t| t.id).collect();
        let Revival {
            expired: ended_dormant,
            found: revived,
        } = self.revive(
            image,
            &corners,
            &patches,
            &mut taken,
            track_motion,
            &mut observations,
        )?;
        let predict = |t: &Track| {
            track_motion(&LastSeen {
                pixel: t.last,
                frames_ago: 1,
            })
        };
        let tracked = self.tracker.update(&corners, &patches, &taken, &predict)?;
        // The tracks found again join the tracker after its update, which predicts from
        // the previous image.
        for (track, z) in revived {
            self.tracker.resume(track, z)?;
        }
        // A track not found in this image (its corner not detected, or not recognized)
        // is looked for again in the next ones, like a track that left the image.
        if self.options.missed_frames > 0 {
            for track in self.tracker.take_lost() {
                self.dormant.push(Dormant {
                    track,
                    ago: 1,
                    missed: true,
                });
            }
        }
        for t in &tracked {
            if t.is_new
                && let Some(Some(p)) = patches.get(t.corner)
            {
                self.templates.insert(t.track, p.clone());
            }
            observations.push(FeatureObservation {
                feature: t.track,
                z: corner_z(&corners[t.corner]),
                corner: t.corner,
                found: Found::Tracked { length: t.length },
            });
        }
        let mut keep: HashSet<u64> = self
            .tracker
            .tracks()
            .iter()
            .map(|t| t.id)
            .chain(self.dormant.iter().map(|d| d.track.id))
            .collect();
        let mut ended: Vec<u64> = before.into_iter().filter(|id| !keep.contains(id)).collect();
        ended.extend(ended_dormant);
        // Keep the templates of features that are tracked (live or dormant), mapped, or
        // seen now (a feature seen now may become a landmark in this step).
        keep.extend(observations.iter().map(|o| o.feature));
        let mapped = &self.mapped;
        self.templates
            .retain(|id, _| keep.contains(id) || mapped.contains(id));
        Ok(Frame {
            corners,
            searched,
            matches,
            observations,
            ended,
        })
    }
}

impl FrontEnd {
    /// Moves the tracks the camera's motion takes out of the image to the dormant list,
    /// and looks for the dormant ones it brings back (marking their corners taken and
    /// observing them); returns the dormant tracks that expired and the ones found again
    /// with their pixels, for the caller to resume after this image's tracking.
    fn revive(
        &mut self,
        image: &GrayImage,
        corners: &[Corner],
        patches: &[Option<Patch>],
        taken: &mut [bool],
        track_motion: &dyn Fn(&LastSeen) -> Option<SearchSegment>,
        observations: &mut Vec<FeatureObservation>,
    ) -> Result<Revival, VisionError> {
        if self.options.dormant_frames == 0 && self.options.missed_frames == 0 {
            return Ok(Revival::default());
        }
        let (w, h) = (f64::from(image.width()), f64::from(image.height()));
        let margin = f64::from(self.options.patch_radius) + 1.0;
        let (lo, hi) = (
            Vector2::new(margin, margin),
            Vector2::new(w - 1.0 - margin, h - 1.0 - margin),
        );
        let expect = |track: &Track, ago: u32| {
            track_motion(&LastSeen {
                pixel: track.last,
                frames_ago: ago,
            })
            .filter(SearchSegment::is_finite)
        };
        // Tracks leaving the image now.
        let leaving: Vec<u64> = self
            .tracker
            .tracks()
            .iter()
            .filter(|_| self.options.dormant_frames > 0)
            .filter(|t| expect(t, 1).is_none_or(|s| !s.meets_rect(lo, hi)))
            .map(|t| t.id)
            .collect();
        // The dormant ones the camera's motion brings back are searched for.
        let mut expired = Vec::new();
        let mut back = Vec::new();
        for d in std::mem::take(&mut self.dormant) {
            let ago = d.ago.saturating_add(1);
            let limit = if d.missed {
                self.options.missed_frames
            } else {
                self.options.dormant_frames
            };
            if ago > limit {
                expired.push(d.track.id);
                continue;
            }
            match expect(&d.track, ago) {
                Some(s) if s.meets_rect(lo, hi) => back.push((d.track, ago, d.missed, s)),
                // Out of view (outside the image, or behind the camera): waits, as a
                // track that left the image, up to that limit.
                _ => self.dormant.push(Dormant {
                    ago,
                    missed: false,
                    ..d
                }),
            }
        }
        for id in leaving {
            if let Some(track) = self.tracker.remove(id) {
                self.dormant.push(Dormant {
                    track,
                    ago: 1,
                    missed: false,
                });
            }
        }
        if back.is_empty() {
            return Ok(Revival {
                expired,
                found: Vec::new(),
            });
        }
        let max_r = self.options.matching.max_search_px;
        let searches: Vec<SegmentSearch<'_>> = back
            .iter()
            .map(|(track, ago, _, segment)| SegmentSearch {
                segment: *segment,
                radius: (self.options.tracking.search_radius_px
                    + self.options.dormant_growth_px * f64::from(*ago))
                .min(max_r),
                patch: &track.patch,
            })
            .collect();
        let found = search_segments(
            &searches,
            corners,
            patches,
            &|j| !taken[j],
            self.options.tracking.min_score,
            self.options.tracking.ratio,
        );
        let mut revived = vec![None; back.len()];
        for m in &found {
            revived[m.searcher] = Some(m.corner);
        }
        let mut revived_tracks = Vec::new();
        for ((track, ago, missed, _), corner) in back.into_iter().zip(revived) {
            match corner {
                Some(c) => {
                    taken[c] = true;
                    let z = corner_z(&corners[c]);
                    observations.push(FeatureObservation {
                        feature: track.id,
                        z,
                        corner: c,
                        found: Found::Tracked {
                            length: track.length.saturating_add(1),
                        },
                    });
                    // Resumed after this image's tracking, which predicts from the
                    // previous image (this one is already where it is).
                    revived_tracks.push((track, z));
                }
                // Not found (lost in view, or back in view but its corner not detected
                // yet, say at the image's edge or hidden for a frame): looked for again,
                // up to its limit. Ending a returning track at its first miss lost most
                // of the tracks of the start's pan sweep, and with them the views from
                // the exactly known start pose (seed 0 of the rendered default scenario:
                // 63 % of the landmarks within 0.1 m, against 98 %).
                None => self.dormant.push(Dormant { track, ago, missed }),
            }
        }
        Ok(Revival {
            expired,
            found: revived_tracks,
        })
    }
}

/// A corner's position as a measurement.
fn corner_z(c: &Corner) -> Vector2<f64> {
    Vector2::new(c.x, c.y)
}
