//! A KITTI sequence as a [`StepSource`] for the pan–tilt camera pipeline: one step per
//! frame, with the odometry made from the ground truth plus seeded noise (KITTI has no
//! wheel odometry; see [`KittiSequence::odometry`]), and the measurements found by the
//! image front end ([`vslam_vision::FrontEnd`]) in the frame's left image — mapped
//! landmarks by active search inside the ellipses the pipeline predicts, the other
//! corners by their frame-to-frame tracks.
//!
//! The data has no landmark truth: the world is empty and no measurement is labelled. The
//! front end is judged instead by [`front_end_report`]: every feature seen in two frames
//! or more is triangulated with the *true* camera poses ([`triangulate`]), and each
//! active-search match is compared with that point's re-projection.

use std::collections::BTreeMap;

use image::GrayImage;
use nalgebra::{DMatrix, Matrix3x4, Vector2, Vector3};
use vslam_geometry::{PanTilt, Pose2, Transform3};
use vslam_map::{FeatureId, Feedback, Measurement, Predictor, SourceStep, StepSource, World};
use vslam_sensors::{Intrinsics, Odometry, PtzCamera, ViewTrail};
use vslam_vision::{Found, FrontEnd, FrontEndOptions};

use crate::{
    DatasetError, KITTI_DT, KittiCameraOptions, KittiControlForm, KittiOdometryNoise, KittiSequence,
};

/// A match within this distance of its feature's re-projection \[px\] counts as right.
pub const MATCH_TOLERANCE_PX: f64 = 2.0;

/// Camera centres closer than this to each other \[m\] give no baseline to triangulate.
pub const MIN_BASELINE_M: f64 = 1e-3;

/// What a [`KittiSource`] is made of, besides the sequence and the front end's options.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KittiSourceOptions {
    /// How the odometry is made from the ground truth.
    pub controls: KittiControlForm,
    /// The noise added to it.
    pub noise: KittiOdometryNoise,
    /// The seed of that noise.
    pub seed: u64,
    /// The camera model's options.
    pub camera: KittiCameraOptions,
}

/// One feature observation the front end made, for evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KittiObservation {
    /// The frame's index.
    pub frame: usize,
    /// The feature's id (its track's).
    pub feature: u64,
    /// Where it was seen \[px\].
    pub z: Vector2<f64>,
    /// Whether it was an active-search match of a mapped landmark (else a track).
    pub matched: bool,
}

/// What the front end did in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KittiFrameRecord {
    /// The frame's index.
    pub frame: usize,
    /// Corners detected.
    pub corners: usize,
    /// Active-search matches.
    pub matches: usize,
    /// Tracked (not yet mapped) features observed.
    pub tracked: usize,
}

/// The frame waiting for its measurements.
#[derive(Debug, Clone)]
struct Pending {
    index: usize,
    image: GrayImage,
}

/// A KITTI sequence as a source of steps for the PTZ camera pipeline (`U` = 2: the
/// unicycle's (v, ω); `Z` = 2: pixels), with pan = tilt = 0 throughout.
#[derive(Debug)]
pub struct KittiSource {
    sequence: KittiSequence,
    camera: PtzCamera,
    options: KittiSourceOptions,
    controls: Vec<Odometry>,
    front: FrontEnd,
    /// The estimated camera poses of the last frames, to predict tracked features.
    trail: ViewTrail,
    next: usize,
    pending: Option<Pending>,
    observations: Vec<KittiObservation>,
    frames: Vec<KittiFrameRecord>,
    /// The features whose tracks ended in the last frame measured.
    ended: Vec<FeatureId>,
}

impl KittiSource {
    /// The source of `sequence`'s frames, with the front end's `front` options.
    ///
    /// # Errors
    /// [`DatasetError::InvalidOption`] (the noise or the camera options),
    /// [`DatasetError::Camera`], [`DatasetError::Vision`] (invalid front-end options).
    pub fn new(
        sequence: KittiSequence,
        options: &KittiSourceOptions,
        front: FrontEndOptions,
    ) -> Result<Self, DatasetError> {
        let camera = sequence.camera(&options.camera)?;
        let controls = sequence.odometry(options.controls, &options.noise, options.seed)?;
        Ok(Self {
            trail: crate::image_folder::track_trail(camera, &front)?,
            front: FrontEnd::new(front)?,
            sequence,
            camera,
            options: *options,
            controls,
            next: 0,
            pending: None,
            observations: Vec::new(),
            frames: Vec::new(),
            ended: Vec::new(),
        })
    }

    /// The sequence.
    pub fn sequence(&self) -> &KittiSequence {
        &self.sequence
    }

    /// The camera model the pipeline should use (the one the evaluation projects with).
    pub fn camera(&self) -> &PtzCamera {
        &self.camera
    }

    /// The options it was made with.
    pub fn options(&self) -> &KittiSourceOptions {
        &self.options
    }

    /// The noisy odometry, one control per frame (element 0 is zero).
    pub fn controls(&self) -> &[Odometry] {
        &self.controls
    }

    /// Every feature observation so far, in frame order.
    pub fn observations(&self) -> &[KittiObservation] {
        &self.observations
    }

    /// What the front end did in each frame so far.
    pub fn frame_records(&self) -> &[KittiFrameRecord] {
        &self.frames
    }

    /// The front end's report over the frames so far ([`front_end_report`] with the true
    /// camera poses and the camera's intrinsics and max range).
    pub fn front_end_report(&self) -> KittiReport {
        front_end_report(
            &self.frames,
            &self.observations,
            self.sequence.world_from_camera(),
            &self.camera.intrinsics,
            self.options.camera.max_range,
        )
    }
}

impl StepSource<PanTilt, 2, 2> for KittiSource {
    type Error = DatasetError;

    /// The planar truth at frame 0.
    fn start(&self) -> Pose2 {
        self.sequence
            .planar_truth()
            .first()
            .copied()
            .unwrap_or_default()
    }

    /// Empty: the data has no landmark truth.
    fn world(&self) -> World {
        World::default()
    }

    fn wants_predictions(&self) -> bool {
        true
    }

    /// A feature id is a track's, not a world landmark's.
    fn feature_ids_name_landmarks(&self) -> bool {
        false
    }

    fn steps_hint(&self) -> Option<u64> {
        Some(self.sequence.len() as u64)
    }

    /// Frame k's step: t = 0.1 k, dt = 0.1 (0 for frame 0), the noisy odometry, the planar
    /// truth; its image is read (and its size checked) for [`StepSource::measure`].
    fn next_step(
        &mut self,
        _: Option<&Feedback>,
    ) -> Result<Option<SourceStep<PanTilt, 2, 2>>, DatasetError> {
        let k = self.next;
        let (Some(path), Some(truth), Some(control)) = (
            self.sequence.image_paths().get(k),
            self.sequence.planar_truth().get(k),
            self.controls.get(k),
        ) else {
            return Ok(None);
        };
        let size = self.sequence.image_size();
        let wrong_size = |found| DatasetError::WrongImageSize {
            path: path.clone(),
            expected: (size.width, size.height),
            found,
        };
        // Another size is refused from the header, before decoding (the first image's
        // size is within MAX_IMAGE_PIXELS); an unreadable header is left to the decoder.
        if let Some(found) = crate::limits::header_size(path)
            && found != (size.width, size.height)
        {
            return Err(wrong_size(found));
        }
        let image = vslam_vision::load_gray(path)?;
        if (image.width(), image.height()) != (size.width, size.height) {
            return Err(wrong_size((image.width(), image.height())));
        }
        let dt = if k == 0 { 0.0 } else { KITTI_DT };
        self.pending = Some(Pending { index: k, image });
        self.next += 1;
        Ok(Some(SourceStep {
            t: self.sequence.time(k),
            dt,
            control: control.to_vector(),
            measurements: Vec::new(),
            truth: Some(*truth),
            baseline: None,
            measurement_points: Vec::new(),
            measurement_truth: Vec::new(),
        }))
    }

    /// The features whose tracks ended in the last frame (their buffered views are of no
    /// more use: they will not be seen again).
    fn ended_features(&mut self) -> Vec<FeatureId> {
        std::mem::take(&mut self.ended)
    }

    /// Runs the front end on the step's image with the pipeline's predictions (those with
    /// a feature id), and adds one measurement per feature it observed.
    fn measure(
        &mut self,
        step: &mut SourceStep<PanTilt, 2, 2>,
        predictor: &dyn Predictor<PanTilt, 2>,
    ) -> Result<(), DatasetError> {
        let Some(p) = self.pending.take() else {
            return Err(DatasetError::MeasureWithoutFrame);
        };
        let setting = PanTilt::default();
        let predictions = crate::image_folder::search_predictions(predictor, &setting)?;
        self.trail.push(&predictor.pose()?, setting);
        let trail = &self.trail;
        let found = self.front.process(&p.image, &predictions, &|s| {
            crate::image_folder::along_trail(trail, s)
        })?;
        self.ended = found.ended.iter().map(|&f| FeatureId(f)).collect();
        let mut record = KittiFrameRecord {
            frame: p.index,
            corners: found.corners.len(),
            matches: 0,
            tracked: 0,
        };
        for o in &found.observations {
            let matched = matches!(o.found, Found::Matched);
            if matched {
                record.matches += 1;
            } else {
                record.tracked += 1;
            }
            self.observations.push(KittiObservation {
                frame: p.index,
                feature: o.feature,
                z: o.z,
                matched,
            });
            step.measurements.push(Measurement {
                feature: Some(FeatureId(o.feature)),
                setting,
                z: o.z,
            });
        }
        self.frames.push(record);
        Ok(())
    }
}

/// Why [`triangulate`] refused a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriangulationRefusal {
    /// Fewer than two views.
    TooFewViews,
    /// The camera centres are within [`MIN_BASELINE_M`] of each other.
    TinyBaseline,
    /// The least-squares solution is at infinity (or not finite).
    Degenerate,
    /// The point is at or behind one of the cameras.
    BehindCamera,
    /// The point is farther than the max range from every camera.
    TooFar,
}

/// The 3-D point seen at pixel `z` by each camera `world_from_camera` of `views`, by
/// linear least squares (DLT) on the normalized image coordinates: each view gives the
/// rows x·m₃ − m₁ and y·m₃ − m₂ of camera_from_world = [m₁; m₂; m₃], the homogeneous
/// point is the right singular vector of the smallest singular value (world coordinates
/// centred on the cameras' mean for conditioning). Exact views give the exact point.
///
/// # Errors
/// A [`TriangulationRefusal`]: fewer than two views, a baseline under
/// [`MIN_BASELINE_M`], a solution at infinity, a point at or behind a camera, or one
/// farther than `max_range` from every camera.
pub fn triangulate(
    views: &[(Transform3, Vector2<f64>)],
    intrinsics: &Intrinsics,
    max_range: f64,
) -> Result<Vector3<f64>, TriangulationRefusal> {
    if views.len() < 2 {
        return Err(TriangulationRefusal::TooFewViews);
    }
    let centres: Vec<Vector3<f64>> = views.iter().map(|(w, _)| w.translation()).collect();
    let baseline = centres
        .iter()
        .flat_map(|a| centres.iter().map(move |b| (a - b).norm()))
        .fold(0.0, f64::max);
    if !(baseline >= MIN_BASELINE_M) {
        return Err(TriangulationRefusal::TinyBaseline);
    }
    let mean = centres.iter().sum::<Vector3<f64>>() / centres.len() as f64;
    let k = intrinsics;
    let mut a = DMatrix::<f64>::zeros(2 * views.len(), 4);
    for (i, (world_from_camera, z)) in views.iter().enumerate() {
        let m = shifted_projection(world_from_camera, &mean);
        let xy = [(z.x - k.u0) / k.alpha_u, (z.y - k.v0) / k.alpha_v];
        for (r, coord) in xy.iter().enumerate() {
            let row = m.row(2) * *coord - m.row(r);
            let norm = row.norm();
            let row = if norm > 0.0 { row / norm } else { row };
            a.row_mut(2 * i + r).copy_from(&row);
        }
    }
    let svd = a.svd(false, true);
    let (Some(v_t), values) = (svd.v_t, svd.singular_values) else {
        return Err(TriangulationRefusal::Degenerate);
    };
    let smallest = values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .map_or(0, |(i, _)| i);
    let h = v_t.row(smallest);
    if !(h[3].abs() > 1e-12 * h.norm()) {
        return Err(TriangulationRefusal::Degenerate);
    }
    let point = Vector3::new(h[0], h[1], h[2]) / h[3] + mean;
    if point.iter().any(|c| !c.is_finite()) {
        return Err(TriangulationRefusal::Degenerate);
    }
    let mut nearest = f64::INFINITY;
    for ((world_from_camera, _), centre) in views.iter().zip(&centres) {
        let depth = world_from_camera.inverse().transform_point(&point).z;
        if !(depth > 0.0) {
            return Err(TriangulationRefusal::BehindCamera);
        }
        nearest = nearest.min((point - centre).norm());
    }
    if !(nearest <= max_range) {
        return Err(TriangulationRefusal::TooFar);
    }
    Ok(point)
}

/// camera_from_world's 3×4 matrix in world coordinates shifted by `origin`
/// (X = X' + origin): [R | t + R·origin].
fn shifted_projection(world_from_camera: &Transform3, origin: &Vector3<f64>) -> Matrix3x4<f64> {
    let m = world_from_camera.inverse();
    let r = m.rotation();
    let t = m.translation() + r * origin;
    let mut p = Matrix3x4::zeros();
    p.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    p.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    p
}

/// The pixel of `point` in the camera `world_from_camera`, if it is in front of it.
pub fn reproject(
    world_from_camera: &Transform3,
    intrinsics: &Intrinsics,
    point: &Vector3<f64>,
) -> Option<Vector2<f64>> {
    let p = world_from_camera.inverse().transform_point(point);
    let k = intrinsics;
    (p.z > 0.0).then(|| Vector2::new(k.alpha_u * p.x / p.z + k.u0, k.alpha_v * p.y / p.z + k.v0))
}

/// What the front end did over a KITTI run, judged against the true camera poses. Every
/// number is finite; a value that is undefined (a mean over nothing) is `None`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct KittiReport {
    /// Frames processed.
    pub frames: usize,
    /// Corners detected per frame: mean.
    pub corners_mean: Option<f64>,
    /// Corners detected per frame: fewest.
    pub corners_min: Option<usize>,
    /// Corners detected per frame: most.
    pub corners_max: Option<usize>,
    /// Active-search matches per frame: mean.
    pub matches_mean: Option<f64>,
    /// Features observed (tracked or matched) at least once.
    pub features: usize,
    /// A feature's track length (frames it was observed in): mean.
    pub track_length_mean: Option<f64>,
    /// A feature's track length: longest.
    pub track_length_max: Option<usize>,
    /// Active-search matches in all.
    pub matches: usize,
    /// Matches whose feature was triangulated, and so compared with its re-projection.
    pub matches_evaluated: usize,
    /// Matches whose feature could not be triangulated (seen in one frame, or refused by
    /// [`triangulate`]).
    pub matches_not_triangulated: usize,
    /// The share of the evaluated matches within [`MATCH_TOLERANCE_PX`] of their feature's
    /// re-projection (a point behind the camera counts as outside).
    pub matches_within_2px_fraction: Option<f64>,
}

/// The mean of `values`, `None` for none.
fn mean(values: impl ExactSizeIterator<Item = usize>) -> Option<f64> {
    let n = values.len();
    (n > 0).then(|| values.sum::<usize>() as f64 / n as f64)
}

/// The report of a run's `frames` and `observations` ([`KittiReport`]), with the true
/// camera poses `world_from_camera` (indexed by frame) and the camera's `intrinsics`.
/// Each feature observed in two frames or more is triangulated from all its observations
/// ([`triangulate`], with `max_range`); an observation of a frame without a pose makes its
/// feature untriangulable.
pub fn front_end_report(
    frames: &[KittiFrameRecord],
    observations: &[KittiObservation],
    world_from_camera: &[Transform3],
    intrinsics: &Intrinsics,
    max_range: f64,
) -> KittiReport {
    let mut by_feature: BTreeMap<u64, Vec<&KittiObservation>> = BTreeMap::new();
    for o in observations {
        by_feature.entry(o.feature).or_default().push(o);
    }
    let lengths: Vec<usize> = by_feature
        .values()
        .map(|obs| {
            let mut f: Vec<usize> = obs.iter().map(|o| o.frame).collect();
            f.sort_unstable();
            f.dedup();
            f.len()
        })
        .collect();
    let mut report = KittiReport {
        frames: frames.len(),
        corners_mean: mean(frames.iter().map(|f| f.corners)),
        corners_min: frames.iter().map(|f| f.corners).min(),
        corners_max: frames.iter().map(|f| f.corners).max(),
        matches_mean: mean(frames.iter().map(|f| f.matches)),
        features: by_feature.len(),
        track_length_mean: mean(lengths.iter().copied()),
        track_length_max: lengths.iter().copied().max(),
        ..KittiReport::default()
    };
    let mut within = 0usize;
    for (obs, &length) in by_feature.values().zip(&lengths) {
        let matched: Vec<&KittiObservation> = obs.iter().copied().filter(|o| o.matched).collect();
        if matched.is_empty() {
            continue;
        }
        report.matches += matched.len();
        let views: Option<Vec<(Transform3, Vector2<f64>)>> = obs
            .iter()
            .map(|o| world_from_camera.get(o.frame).map(|w| (*w, o.z)))
            .collect();
        let point = match views {
            Some(views) if length >= 2 => triangulate(&views, intrinsics, max_range).ok(),
            _ => None,
        };
        let Some(point) = point else {
            report.matches_not_triangulated += matched.len();
            continue;
        };
        for m in matched {
            report.matches_evaluated += 1;
            let close = world_from_camera
                .get(m.frame)
                .and_then(|w| reproject(w, intrinsics, &point))
                .is_some_and(|z| (z - m.z).norm() <= MATCH_TOLERANCE_PX);
            within += usize::from(close);
        }
    }
    report.matches_within_2px_fraction =
        (report.matches_evaluated > 0).then(|| within as f64 / report.matches_evaluated as f64);
    report
}
