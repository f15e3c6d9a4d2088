//! Frame-to-frame tracking of the corners that are not mapped yet (the candidates for new
//! landmarks), so that a feature seen in several frames can be initialized from them.
//!
//! Each frame, every track searches the free corners (not taken by the landmark matcher)
//! within `search_radius_px` of where the caller expects it — a [`SearchSegment`]: the
//! feature's epipolar segment when the camera moved (its depth is unknown), one point
//! when it only rotated — comparing their patches by NCC with the track's patch **from
//! its first frame**. Comparing with the first
//! appearance rather than the last one keeps the error from accumulating: a chain of
//! frame-to-frame matches can drift, one small step at a time, onto a neighbouring
//! structure, whereas every match to the first patch is judged on its own. (The price is
//! that a feature whose appearance changes a lot — strong rotation or scale — is lost,
//! which for landmark candidates is the safe side.)
//!
//! The best candidate must score at least `min_score` and pass the ratio test (as in
//! [`crate::MatchOptions::ratio`]); a corner wanted by two tracks goes to the higher
//! score and the other track is lost. Tracks not found leave the tracker (the caller may
//! take them, [`Tracker::take_lost`], look for them again and resume them). Then every
//! remaining free corner with a patch starts a new track (strongest first, up to
//! `max_tracks` in all), with a fresh id: ids increase by one from the first id (0, or
//! the one given to [`Tracker::with_first_id`]) and are never reused in the tracker's
//! lifetime.

use crate::assign::{Proposal, Ranking, XIndex, check_len, check_radii, check_score_ratio};
use crate::error::VisionError;
use crate::harris::Corner;
use crate::patch::{Patch, ncc};
use nalgebra::Vector2;

/// Options of the [`Tracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerOptions {
    /// Search radius in pixels around a track's predicted position, > 0. Default 25.
    pub search_radius_px: f64,
    /// Smallest NCC of a continued track, in [−1, 1]. Default 0.85.
    pub min_score: f32,
    /// The ratio test on patch distances, in (0, 1] (see
    /// [`crate::MatchOptions::ratio`]). Default 0.9.
    pub ratio: f32,
    /// Most tracks alive at once, ≥ 1; new tracks are not started beyond it. Default 200.
    pub max_tracks: usize,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        Self {
            search_radius_px: 25.0,
            min_score: 0.85,
            ratio: 0.9,
            max_tracks: 200,
        }
    }
}

impl TrackerOptions {
    /// Checks every option; the error names the first invalid one and its value.
    pub fn validate(&self) -> Result<(), VisionError> {
        if !(self.search_radius_px > 0.0 && self.search_radius_px.is_finite()) {
            return Err(VisionError::InvalidOption {
                name: "tracker.search_radius_px",
                value: self.search_radius_px,
                reason: "must be a finite radius > 0",
            });
        }
        if self.max_tracks == 0 {
            return Err(VisionError::InvalidOption {
                name: "tracker.max_tracks",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        check_score_ratio(
            "tracker.min_score",
            self.min_score,
            "tracker.ratio",
            self.ratio,
        )
    }
}

/// Where the caller expects a feature in the new image: somewhere on the segment from
/// `far` (its image if its point were at the largest depth it may have, for example at
/// infinity: the rotation-only prediction) to `near` (its image at the smallest depth),
/// its epipolar segment. Both ends are equal for a single predicted point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSegment {
    /// The image of the feature's point at its largest depth.
    pub far: Vector2<f64>,
    /// The image of the feature's point at its smallest depth.
    pub near: Vector2<f64>,
}

impl SearchSegment {
    /// A single predicted point.
    pub fn point(p: Vector2<f64>) -> Self {
        Self { far: p, near: p }
    }

    /// The distance from `p` to the segment \[px\].
    ///
    /// ```
    /// use vslam_vision::SearchSegment;
    /// use nalgebra::Vector2;
    /// let s = SearchSegment { far: Vector2::new(0.0, 0.0), near: Vector2::new(10.0, 0.0) };
    /// assert_eq!(s.distance(&Vector2::new(5.0, 3.0)), 3.0);
    /// assert_eq!(s.distance(&Vector2::new(13.0, 4.0)), 5.0);
    /// ```
    pub fn distance(&self, p: &Vector2<f64>) -> f64 {
        let d = self.near - self.far;
        let len2 = d.norm_squared();
        let t = if len2 > 0.0 {
            ((p - self.far).dot(&d) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - (self.far + d * t)).norm()
    }

    /// Whether both ends are finite.
    pub fn is_finite(&self) -> bool {
        self.far
            .iter()
            .chain(self.near.iter())
            .all(|v| v.is_finite())
    }

    /// Whether some part of the segment lies inside the rectangle `lo ≤ (u, v) ≤ hi`
    /// (Liang–Barsky clipping).
    pub fn meets_rect(&self, lo: Vector2<f64>, hi: Vector2<f64>) -> bool {
        let d = self.near - self.far;
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for axis in 0..2 {
            for (p, q) in [
                (-d[axis], self.far[axis] - lo[axis]),
                (d[axis], hi[axis] - self.far[axis]),
            ] {
                if p == 0.0 {
                    if q < 0.0 {
                        return false;
                    }
                } else {
                    let r = q / p;
                    if p < 0.0 {
                        t0 = t0.max(r);
                    } else {
                        t1 = t1.min(r);
                    }
                }
            }
        }
        t0 <= t1
    }
}

/// One feature to look for along its segment: its patch and how far from the segment.
pub(crate) struct SegmentSearch<'a> {
    pub segment: SearchSegment,
    pub radius: f64,
    pub patch: &'a Patch,
}

/// The best free corner within each search's radius of its segment that passes the score
/// and ratio tests, with every corner given to one search at most (the higher score).
/// Returns the kept proposals by increasing search index.
pub(crate) fn search_segments(
    searches: &[SegmentSearch<'_>],
    corners: &[Corner],
    patches: &[Option<Patch>],
    free: &dyn Fn(usize) -> bool,
    min_score: f32,
    ratio: f32,
) -> Vec<Proposal> {
    let index = XIndex::new(corners, patches, free);
    let mut proposals = Vec::new();
    for (i, s) in searches.iter().enumerate() {
        let (seg, r) = (&s.segment, s.radius);
        if !seg.is_finite() {
            continue;
        }
        let mut ranking = Ranking::default();
        let (x0, x1) = (seg.far.x.min(seg.near.x), seg.far.x.max(seg.near.x));
        for j in index.in_columns(x0 - r, x1 + r) {
            let (c, Some(patch)) = (&corners[j], &patches[j]) else {
                continue;
            };
            let d = seg.distance(&Vector2::new(c.x, c.y));
            if d <= r {
                ranking.offer(j, ncc(s.patch, patch), d);
            }
        }
        if let Some((corner, score, distance)) = ranking.accepted(min_score, ratio) {
            proposals.push(Proposal {
                searcher: i,
                corner,
                score,
                distance,
            });
        }
    }
    crate::assign::one_to_one(proposals, corners.len())
}

/// A tracked feature.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Its id, unique in the tracker's lifetime.
    pub id: u64,
    /// Where it was first seen (pixel convention of the crate).
    pub first: Vector2<f64>,
    /// Where it was seen last.
    pub last: Vector2<f64>,
    /// Its patch from the first frame, which every later frame is compared with.
    pub patch: Patch,
    /// Frames it was seen in, including the first.
    pub length: u32,
}

/// A corner of the current frame that belongs to a track.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackedCorner {
    /// Index into the frame's corners.
    pub corner: usize,
    /// The track's id.
    pub track: u64,
    /// Frames the track was seen in so far, this one included (1 for a new track).
    pub length: u32,
    /// Whether the track starts in this frame.
    pub is_new: bool,
}

/// Frame-to-frame tracker of unmapped corners (see the module documentation).
#[derive(Debug, Clone)]
pub struct Tracker {
    opts: TrackerOptions,
    tracks: Vec<Track>,
    next_id: Option<u64>,
    /// The tracks the last update did not find.
    lost: Vec<Track>,
}

impl Tracker {
    /// A tracker without tracks, whose first id is 0.
    ///
    /// Errors: invalid options.
    pub fn new(opts: TrackerOptions) -> Result<Tracker, VisionError> {
        Tracker::with_first_id(opts, 0)
    }

    /// A tracker without tracks, whose first id is `first` (e.g. to keep track ids apart
    /// from landmark ids).
    ///
    /// Errors: invalid options.
    pub fn with_first_id(opts: TrackerOptions, first: u64) -> Result<Tracker, VisionError> {
        opts.validate()?;
        Ok(Tracker {
            opts,
            tracks: Vec::new(),
            next_id: Some(first),
            lost: Vec::new(),
        })
    }

    /// The options.
    pub fn options(&self) -> &TrackerOptions {
        &self.opts
    }

    /// The live tracks, by increasing id.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// The id the next new track will get (`None` once all `u64` ids are used up, after
    /// which no track is started).
    pub fn next_id(&self) -> Option<u64> {
        self.next_id
    }

    /// Stops tracking the feature `id` (e.g. because it is now a landmark, whose template
    /// is the returned track's patch); `None` if there is no such track.
    pub fn remove(&mut self, id: u64) -> Option<Track> {
        let at = self.tracks.binary_search_by_key(&id, |t| t.id).ok()?;
        Some(self.tracks.remove(at))
    }

    /// Takes the tracks the last [`Tracker::update`] did not find (they are no longer
    /// tracked; a caller may look for them again and [`Tracker::resume`] them).
    pub fn take_lost(&mut self) -> Vec<Track> {
        std::mem::take(&mut self.lost)
    }

    /// Tracks again a feature that was [`Tracker::remove`]d (it left the image and came
    /// back), found now at `at`; returns its length with this frame.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] for an id this tracker never gave or tracks now.
    pub fn resume(&mut self, mut track: Track, at: Vector2<f64>) -> Result<u32, VisionError> {
        if self.next_id.is_some_and(|n| track.id >= n) {
            return Err(VisionError::InvalidOption {
                name: "track.id",
                value: track.id as f64,
                reason: "was never given by this tracker",
            });
        }
        let Err(slot) = self.tracks.binary_search_by_key(&track.id, |t| t.id) else {
            return Err(VisionError::InvalidOption {
                name: "track.id",
                value: track.id as f64,
                reason: "is already tracked",
            });
        };
        track.last = at;
        track.length = track.length.saturating_add(1);
        let length = track.length;
        self.tracks.insert(slot, track);
        Ok(length)
    }

    /// Moves the live track `id` to `at`, found there in this frame by other means than
    /// its corners (e.g. followed by Lucas–Kanade); returns its length with this frame,
    /// `None` if there is no such live track (nothing changes then).
    pub fn advance(&mut self, id: u64, at: Vector2<f64>) -> Option<u32> {
        let at_index = self.tracks.binary_search_by_key(&id, |t| t.id).ok()?;
        let track = &mut self.tracks[at_index];
        track.last = at;
        track.length = track.length.saturating_add(1);
        Some(track.length)
    }

    /// Checks a frame's inputs: one patch and one `taken` flag per corner, and every patch
    /// of the tracks' radius (or of the first patch's).
    fn check_inputs(
        &self,
        corners: &[Corner],
        patches: &[Option<Patch>],
        taken: &[bool],
    ) -> Result<(), VisionError> {
        check_len("patches", patches.len(), corners.len(), "corner")?;
        check_len("taken", taken.len(), corners.len(), "corner")?;
        let radius = self
            .tracks
            .first()
            .map(|t| t.patch.radius())
            .or_else(|| patches.iter().flatten().next().map(Patch::radius));
        if let Some(radius) = radius {
            check_radii(patches, radius)?;
        }
        Ok(())
    }

    /// Starts tracks on the free corners only (strongest first, up to `max_tracks` in
    /// all), leaving the live tracks as they are: for a caller that continued them by
    /// other means ([`Tracker::advance`]). Returns the new tracks.
    ///
    /// Errors: `patches` or `taken` of the wrong length, or patches of another radius
    /// than the tracks'; the tracker is then unchanged.
    pub fn start(
        &mut self,
        corners: &[Corner],
        patches: &[Option<Patch>],
        taken: &[bool],
    ) -> Result<Vec<TrackedCorner>, VisionError> {
        self.check_inputs(corners, patches, taken)?;
        let mut out = Vec::new();
        self.start_tracks(corners, patches, taken, &mut out);
        Ok(out)
    }

    /// Tracks the new frame's corners (see the module documentation). `patches[j]` is
    /// corner `j`'s patch; `taken[j]` says that the corner is already matched to a
    /// landmark, so no track may use it; `predicted(track)` says where the caller
    /// expects the track's feature in this frame (`None`, or a segment that is not
    /// finite, loses the track: see [`Tracker::take_lost`]). Returns the
    /// continued tracks (by id) and then the new ones.
    ///
    /// Errors: `patches` or `taken` of the wrong length, or a patch whose radius differs
    /// from the tracks' (or from the other patches'); the tracker is then unchanged.
    pub fn update(
        &mut self,
        corners: &[Corner],
        patches: &[Option<Patch>],
        taken: &[bool],
        predicted: &dyn Fn(&Track) -> Option<SearchSegment>,
    ) -> Result<Vec<TrackedCorner>, VisionError> {
        self.check_inputs(corners, patches, taken)?;
        let expected: Vec<Option<SearchSegment>> = self
            .tracks
            .iter()
            .map(|t| predicted(t).filter(SearchSegment::is_finite))
            .collect();
        let searches: Vec<SegmentSearch<'_>> = self
            .tracks
            .iter()
            .zip(&expected)
            .filter_map(|(t, e)| {
                e.map(|segment| SegmentSearch {
                    segment,
                    radius: self.opts.search_radius_px,
                    patch: &t.patch,
                })
            })
            .collect();
        // Searches are numbered among the predicted tracks: back to track indices (an
        // increasing map, so the proposals stay by increasing track index).
        let searched: Vec<usize> = (0..self.tracks.len())
            .filter(|&i| expected[i].is_some())
            .collect();
        let mut kept = search_segments(
            &searches,
            corners,
            patches,
            &|j| !taken[j],
            self.opts.min_score,
            self.opts.ratio,
        );
        for k in &mut kept {
            k.searcher = searched[k.searcher];
        }
        let mut used = taken.to_vec();
        let mut out = Vec::with_capacity(kept.len());
        let mut tracks = Vec::with_capacity(self.tracks.len());
        let mut old = std::mem::take(&mut self.tracks).into_iter().enumerate();
        let mut lost = Vec::new();
        for k in &kept {
            // `kept` is by increasing track index: the tracks up to it were lost.
            let Some(mut track) = old.by_ref().find_map(|(i, t)| {
                if i == k.searcher {
                    Some(t)
                } else {
                    lost.push(t);
                    None
                }
            }) else {
                continue;
            };
            let c = &corners[k.corner];
            track.last = Vector2::new(c.x, c.y);
            track.length = track.length.saturating_add(1);
            used[k.corner] = true;
            out.push(TrackedCorner {
                corner: k.corner,
                track: track.id,
                length: track.length,
                is_new: false,
            });
            tracks.push(track);
        }
        lost.extend(old.map(|(_, t)| t));
        self.lost = lost;
        self.tracks = tracks;
        self.start_tracks(corners, patches, &used, &mut out);
        Ok(out)
    }

    /// Starts a track on every free corner with a patch, strongest first, up to
    /// `max_tracks` tracks in all.
    fn start_tracks(
        &mut self,
        corners: &[Corner],
        patches: &[Option<Patch>],
        used: &[bool],
        out: &mut Vec<TrackedCorner>,
    ) {
        let mut free: Vec<usize> = (0..corners.len())
            .filter(|&j| !used[j] && patches[j].is_some())
            .filter(|&j| corners[j].x.is_finite() && corners[j].y.is_finite())
            .collect();
        free.sort_by(|&a, &b| corners[b].response.total_cmp(&corners[a].response));
        for j in free {
            if self.tracks.len() >= self.opts.max_tracks {
                break;
            }
            let (Some(id), Some(patch)) = (self.next_id, &patches[j]) else {
                break;
            };
            self.next_id = id.checked_add(1);
            let at = Vector2::new(corners[j].x, corners[j].y);
            self.tracks.push(Track {
                id,
                first: at,
                last: at,
                patch: patch.clone(),
                length: 1,
            });
            out.push(TrackedCorner {
                corner: j,
                track: id,
                length: 1,
                is_new: true,
            });
        }
    }
}
