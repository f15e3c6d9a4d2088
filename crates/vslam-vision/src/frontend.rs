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
mod follow;
mod lost;
use crate::harris::{Corner, HarrisOptions, detect_corners};
use crate::lk::Pyramid;
use crate::matching::{Match, MatchOptions, Prediction, match_predictions};
use crate::patch::{Patch, describe};
use crate::tracker::{
    SearchSegment, SegmentSearch, Track, Tracker, TrackerOptions, search_segments,
};
pub use follow::{LandmarkGuess, LkFollow, LkReference};
pub use lost::LostSearch;
use lost::wide_search;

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
    /// Following features seen in the previous image by Lucas–Kanade from their last
    /// pixel, before (and instead of) the corner search ([`LkFollow`]); `None` (the
    /// default): every feature is found among the detected corners. Off by default
    /// because it did not hold up where measured: on the rendered default scenario
    /// (seeds 0–4, `LkFollow::default()`) 8–15 % of the mapped landmarks are duplicates
    /// (allowed: 5 %; without LK 1–4 %) and seed 3 has 88 % of its landmarks within
    /// 0.1 m (needed: 90 %); with `suppress_px` 10 the duplicates are 6–16 %; on the
    /// KITTI excerpt see `vslam::images::kitti_lk_front_end`.
    pub lk: Option<LkFollow>,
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
            lk: None,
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
        if let Some(f) = &self.lk {
            f.validate()?;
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

/// How a feature was found in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// A mapped landmark, by active search inside its predicted ellipse (among the
    /// corners, or followed by Lucas–Kanade and gated by the ellipse).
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
    /// Its corner's index in [`Frame::corners`]; `None` for a feature followed by
    /// Lucas–Kanade ([`FrontEndOptions::lk`]), which is at no detected corner.
    pub corner: Option<usize>,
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
    /// The active-search matches among the corners (indices into `searched` and
    /// `corners`; the landmarks followed by Lucas–Kanade are among the observations
    /// only).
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
    /// With [`FrontEndOptions::lk`]: the previous image's pyramid, and every feature
    /// seen in it with its pixel, its image motion from the image before (zero if it was
    /// not seen there) and its patch there.
    previous: Option<Previous>,
    /// With [`FrontEndOptions::lk`]: the first patch of every mapped feature (its
    /// track's), which a followed landmark may be compared with.
    first_patches: HashMap<u64, Patch>,
}

/// What Lucas–Kanade follows features from.
#[derive(Debug, Clone)]
struct Previous {
    pyramid: Pyramid,
    seen: HashMap<u64, Seen>,
}

/// A feature in the previous image.
#[derive(Debug, Clone)]
struct Seen {
    pixel: Vector2<f64>,
    motion: Vector2<f64>,
    patch: Option<Patch>,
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
            previous: None,
            first_patches: HashMap::new(),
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
        let pyramid = self.options.lk.map(|f| Pyramid::new(image, f.lk.levels));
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
        // Landmarks seen in the previous image, followed by LK (with that option).
        let followed = self.follow_landmarks(image, pyramid.as_ref(), &searched, &templates)?;
        let matches = self.search_corners(&searched, &templates, &corners, &patches, &followed)?;
        let mut taken = vec![false; corners.len()];
        let mut observations = Vec::with_capacity(corners.len());
        let mut refreshed = Vec::new();
        for m in &matches {
            taken[m.corner] = true;
            if let Some(Some(p)) = patches.get(m.corner) {
                refreshed.push((searched[m.prediction].id, p.clone()));
            }
            observations.push(FeatureObservation {
                feature: searched[m.prediction].id,
                z: corner_z(&corners[m.corner]),
                corner: Some(m.corner),
                found: Found::Matched,
            });
        }
        for (i, z, patch) in &followed {
            self.suppress(&corners, z, &mut taken);
            refreshed.push((searched[*i].id, patch.clone()));
            observations.push(FeatureObservation {
                feature: searched[*i].id,
                z: *z,
                corner: None,
                found: Found::Matched,
            });
        }
        // The landmark's appearance follows its latest accepted match (its view changes
        // with the distance and the angle it is seen from).
        if self.options.refresh_templates {
            self.templates.extend(refreshed);
        }
        // A corner inside the ellipse of a landmark that was searched for but not found is
        // not a new feature: it is most likely that landmark, seen too differently to
        // match, and tracking it would map it twice.
        let found: HashSet<usize> = matches
            .iter()
            .map(|m| m.prediction)
            .chain(followed.iter().map(|f| f.0))
            .collect();
        for p in searched
            .iter()
            .enumerate()
            .filter(|(i, _)| !found.contains(i))
            .map(|(_, p)| p)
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
        }
        // A mapped feature is looked for by active search alone.
        for p in predictions {
            if let Some(track) = self.tracker.remove(p.id)
                && self.options.lk.is_some()
            {
                self.first_patches.insert(p.id, track.patch);
            }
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
        let tracked = match &pyramid {
            Some(next) if self.previous.is_some() => self.follow_tracks(
                image,
                next,
                &corners,
                &patches,
                &mut taken,
                track_motion,
                &mut observations,
            )?,
            _ => {
                let predict = |t: &Track| {
                    track_motion(&LastSeen {
                        pixel: t.last,
                        frames_ago: 1,
                    })
                };
                self.tracker.update(&corners, &patches, &taken, &predict)?
            }
        };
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
                corner: Some(t.corner),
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
        if let Some(pyramid) = pyramid {
            self.remember(image, pyramid, &observations);
        }
        Ok(Frame {
            corners,
            searched,
            matches,
            observations,
            ended,
        })
    }

    /// The active search among the corners for the `searched` landmarks not `followed`
    /// (with the wide search when most are not found); indices into `searched`.
    fn search_corners(
        &self,
        searched: &[Prediction],
        templates: &[&Patch],
        corners: &[Corner],
        patches: &[Option<Patch>],
        followed: &[(usize, Vector2<f64>, Patch)],
    ) -> Result<Vec<Match>, VisionError> {
        let done: HashSet<usize> = followed.iter().map(|f| f.0).collect();
        let rest: Vec<usize> = (0..searched.len()).filter(|i| !done.contains(i)).collect();
        let (searched_rest, templates_rest): (Vec<Prediction>, Vec<&Patch>) =
            rest.iter().map(|&i| (searched[i], templates[i])).unzip();
        let mut matches = match_predictions(
            &searched_rest,
            &templates_rest,
            corners,
            patches,
            &self.options.matching,
        )?;
        if let Some(lost) = self.options.lost
            && searched.len() >= lost.min_searched
            && ((matches.len() + followed.len()) as f64)
                < lost.found_fraction * searched.len() as f64
        {
            matches.extend(wide_search(
                &searched_rest,
                &templates_rest,
                corners,
                patches,
                &matches,
                &self.options.matching,
                &lost,
            )?);
        }
        for m in &mut matches {
            m.prediction = rest[m.prediction];
        }
        Ok(matches)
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
                        corner: Some(c),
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
