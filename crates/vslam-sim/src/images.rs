//! The simulator with images in: each frame is rendered from the true pose at the
//! camera's pan–tilt, and the measurements are what the image front end
//! ([`vslam_vision::FrontEnd`]) finds in it — mapped landmarks by active search inside the
//! ellipses the pipeline predicts, the other corners by their tracks. No feature id of
//! the simulation reaches the pipeline: a feature's id is its track's.
//!
//! Evaluation truth comes from the geometry alone: the renderer says which landmark's
//! corner (if any) lies under each measured pixel ([`Renderer::point_under`]).

use image::RgbImage;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::{
    Event, FeatureId, Feedback, Measurement, Predictor, SourceStep, StepSource, World,
};
use vslam_sensors::{DepthRange, PtzCamera, ViewTrail};
use vslam_vision::{FrontEnd, FrontEndOptions, LastSeen, Prediction, SearchSegment};

use crate::render::{Frame as Rendered, RenderOptions, Renderer};
use crate::rng::{IMAGE_STREAM, stream};
use crate::scenario::{ImagesConfig, Scenario, WorldConfig};
use crate::{PtzSensing, SimError, SimSource, Simulator};

/// What the front end did over a run, for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FrontEndStats {
    /// Frames processed.
    pub frames: u64,
    /// Corners detected, summed over the frames.
    pub corners: u64,
    /// Landmark predictions searched for (in the image, with a template).
    pub searched: u64,
    /// Active-search matches the front end accepted.
    pub matched: u64,
    /// Observations of tracked (not yet mapped) features.
    pub tracked: u64,
    /// Tracks that reached at least two frames.
    pub tracks_continued: u64,
    /// Sum of the lengths of those tracks at their longest \[frames\].
    pub track_frames: u64,
}

/// A picture of what the front end did in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Overlay {
    /// The frame's index (0 for the first).
    pub index: u64,
    /// The image with the detections, predicted ellipses and accepted matches drawn.
    pub image: RgbImage,
}

/// The frame waiting for its measurements.
#[derive(Debug, Clone)]
struct Pending {
    index: u64,
    frame: Rendered,
    pose: Pose2,
    setting: PanTilt,
}

/// A scenario's simulation with rendered images in, as a [`StepSource`] for the PTZ
/// pipeline.
#[derive(Debug)]
pub struct ImageSource {
    inner: SimSource<PtzSensing, 2>,
    renderer: Renderer,
    front: FrontEnd,
    rng: ChaCha8Rng,
    pending: Option<Pending>,
    /// The estimated camera poses of the last frames, to predict tracked features.
    trail: ViewTrail,
    config: ImagesConfig,
    overlays: Vec<Overlay>,
    stats: FrontEndStats,
    /// The features whose tracks ended in the last frame.
    ended: Vec<FeatureId>,
    /// Longest length of each live track (to count the tracks that ended).
    lengths: std::collections::HashMap<u64, u32>,
}

impl ImageSource {
    /// The scenario's simulation with images (its `[images]` table, or the defaults).
    ///
    /// # Errors
    /// The scenario's, the renderer's and the front end's validation errors.
    pub fn new(scenario: &Scenario, front: FrontEndOptions) -> Result<Self, SimError> {
        let config = scenario.images.unwrap_or_default();
        config.validate()?;
        let sim = Simulator::ptz(scenario)?;
        let room_height = match &scenario.world {
            WorldConfig::Room(r) => Some(r.height),
            WorldConfig::Random(_) => None,
        };
        let options = RenderOptions {
            mark_radius_m: config.mark_radius_m,
            noise_sigma: config.noise_sigma,
            blur_px: config.blur_px,
            max_range: Some(sim.sensing().max_range),
            ..RenderOptions::default()
        };
        let trail = track_trail(
            *sim.camera(),
            config.min_track_depth_m,
            sim.sensing().max_range,
            &front,
        )?;
        let renderer = Renderer::new(
            *sim.camera(),
            sim.world(),
            room_height,
            options,
            scenario.seed,
        )?;
        Ok(Self {
            renderer,
            front: FrontEnd::new(front)?,
            rng: stream(scenario.seed, IMAGE_STREAM),
            inner: SimSource::new(sim),
            pending: None,
            trail,
            config,
            overlays: Vec::new(),
            stats: FrontEndStats::default(),
            lengths: std::collections::HashMap::new(),
            ended: Vec::new(),
        })
    }

    /// The simulator.
    pub fn simulator(&self) -> &Simulator<PtzSensing, 2> {
        self.inner.simulator()
    }

    /// The renderer.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// What the front end did so far.
    pub fn stats(&self) -> FrontEndStats {
        let mut s = self.stats;
        for &l in self.lengths.values().filter(|&&l| l >= 2) {
            s.tracks_continued += 1;
            s.track_frames += u64::from(l);
        }
        s
    }

    /// The pictures kept so far (every `images.overlay_every` frames).
    pub fn overlays(&self) -> &[Overlay] {
        &self.overlays
    }

    /// Takes the pictures kept so far.
    pub fn take_overlays(&mut self) -> Vec<Overlay> {
        std::mem::take(&mut self.overlays)
    }
}

impl StepSource<PanTilt, 2, 2> for ImageSource {
    type Error = SimError;

    fn start(&self) -> Pose2 {
        self.inner.start()
    }

    fn world(&self) -> World {
        self.inner.world()
    }

    fn wants_feedback(&self) -> bool {
        self.inner.wants_feedback()
    }

    fn wants_predictions(&self) -> bool {
        true
    }

    fn ended_features(&mut self) -> Vec<FeatureId> {
        std::mem::take(&mut self.ended)
    }

    /// A feature id is a track's, not a world landmark's.
    fn feature_ids_name_landmarks(&self) -> bool {
        false
    }

    fn steps_hint(&self) -> Option<u64> {
        self.inner.steps_hint()
    }

    fn events(&self) -> Vec<Event> {
        self.inner.events()
    }

    /// The simulated step with its frame rendered and no measurements yet (the labelled
    /// pixels of the simulation are dropped).
    fn next_step(
        &mut self,
        feedback: Option<&Feedback>,
    ) -> Result<Option<SourceStep<PanTilt, 2, 2>>, SimError> {
        let index = self.inner.simulator().next_index();
        let Some(step) = self.inner.next_sim_step(feedback)? else {
            return Ok(None);
        };
        let mut frame = self
            .renderer
            .render(&step.true_pose, step.setting, &mut self.rng);
        if step.fault == Some(crate::FaultKind::Outage) {
            // The camera sees nothing: a black frame with no mark under any pixel.
            frame.image.fill(0);
            frame.marks.fill(u32::MAX);
        }
        self.pending = Some(Pending {
            index,
            frame,
            pose: step.true_pose,
            setting: step.setting,
        });
        // The labelled pixels of the simulation are dropped: the front end measures.
        Ok(Some(SourceStep {
            t: step.t,
            dt: step.dt,
            control: step.odometry.to_vector(),
            measurements: Vec::new(),
            truth: Some(step.true_pose),
            baseline: None,
            measurement_points: Vec::new(),
            measurement_truth: Vec::new(),
        }))
    }

    fn measure(
        &mut self,
        step: &mut SourceStep<PanTilt, 2, 2>,
        predictor: &dyn Predictor<PanTilt, 2>,
    ) -> Result<(), SimError> {
        let Some(p) = self.pending.take() else {
            return Err(SimError::InvalidInput {
                reason: "measure called without a frame from next_step".into(),
            });
        };
        let predictions: Vec<Prediction> = predictor
            .predict(&p.setting)?
            .iter()
            .filter_map(|o| {
                o.feature.map(|f| Prediction {
                    id: f.0,
                    z: o.z,
                    s: o.s,
                })
            })
            .collect();
        self.trail.push(&predictor.pose()?, p.setting);
        let trail = &self.trail;
        let motion = |s: &LastSeen| {
            trail
                .segment(s.frames_ago, &s.pixel)
                .map(|g| SearchSegment {
                    far: g.far,
                    near: g.near,
                })
        };
        let found = self.front.process(&p.frame.image, &predictions, &motion)?;
        self.count(&found);
        self.ended = found.ended.iter().map(|&f| FeatureId(f)).collect();
        for o in &found.observations {
            step.measurements.push(Measurement {
                feature: Some(FeatureId(o.feature)),
                setting: p.setting,
                z: o.z,
            });
            let under = self.renderer.point_under(&p.frame, &p.pose, p.setting, o.z);
            step.measurement_truth.push(under.and_then(|s| s.landmark));
            step.measurement_points.push(under.map(|s| s.point));
        }
        if self.config.overlay_every > 0 && p.index.is_multiple_of(self.config.overlay_every) {
            let gate = self.front.options().matching.chi2_gate;
            self.overlays.push(Overlay {
                index: p.index,
                image: vslam_vision::draw_frame(&p.frame.image, &found, gate),
            });
        }
        Ok(())
    }
}

/// The trail of camera poses the tracker predicts features from: as many frames as a
/// dormant or missed track is looked for, and depths from `near` to `max_range`.
fn track_trail(
    camera: PtzCamera,
    near: f64,
    max_range: f64,
    front: &FrontEndOptions,
) -> Result<ViewTrail, SimError> {
    if !(near < max_range) {
        return Err(SimError::out_of_range(
            "images.min_track_depth_m",
            near,
            "must be below the camera's max_range",
        ));
    }
    let depths = DepthRange {
        near,
        far: max_range,
    };
    // The newest pose and those of the images a feature may have been last seen in.
    let frames = usize::try_from(front.frames_back()).map_or(usize::MAX, |n| n.saturating_add(1));
    Ok(ViewTrail::new(camera, depths, frames)?)
}

impl ImageSource {
    /// Adds a frame's counts to the statistics.
    fn count(&mut self, found: &vslam_vision::Frame) {
        let s = &mut self.stats;
        s.frames += 1;
        s.corners += found.corners.len() as u64;
        s.searched += found.searched.len() as u64;
        // Every landmark match: among the corners, or followed by Lucas–Kanade.
        s.matched += found
            .observations
            .iter()
            .filter(|o| matches!(o.found, vslam_vision::Found::Matched))
            .count() as u64;
        let mut live = std::collections::HashMap::new();
        for o in &found.observations {
            if let vslam_vision::Found::Tracked { length } = o.found {
                s.tracked += 1;
                live.insert(o.feature, length);
            }
        }
        // Tracks that did not continue into this frame ended at their last length.
        for (id, l) in self.lengths.drain() {
            if !live.contains_key(&id) && l >= 2 {
                s.tracks_continued += 1;
                s.track_frames += u64::from(l);
            }
        }
        self.lengths = live;
    }
}
