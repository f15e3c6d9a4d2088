//! A user's own camera data as a folder, and its [`ImageFolderSource`] for the PTZ
//! pipeline (`vslam images DIR`):
//!
//! ```text
//! DIR/
//!   camera.toml    intrinsics, image size, pixel noise and the pan–tilt mount
//!   frames.txt     one line per image:  t  image  pan_deg  tilt_deg
//!   odometry.txt   wheel odometry:      t  v  omega   (held until the next line)
//!   truth.tum      optional: the true poses (TUM: t tx ty tz qx qy qz qw), planar part
//!   <images>       the PNGs frames.txt names (8-bit gray, width × height of camera.toml)
//! ```
//!
//! `camera.toml` (every key required except `min_depth`, default 0.1 m, and the mount,
//! default [`MountOffsets::default`]):
//! ```toml
//! alpha_u = 500.0   # focal lengths [px]
//! alpha_v = 500.0
//! u0 = 320.0        # principal point [px]; pixel centres are at integers
//! v0 = 240.0
//! width = 640       # image size [px]
//! height = 480
//! sigma_px = 1.0    # measurement noise of a corner [px]
//! [mount]           # the chain robot ← pan ← tilt ← camera [m]
//! x_pr = 0.1
//! z_pr = 0.3
//! x_tp = 0.02
//! z_tp = 0.05
//! x_ct = 0.03
//! y_ct = 0.0
//! z_ct = 0.02
//! ```
//! The text files use the conventions of the other formats here: whitespace-separated
//! columns, `#` comments, LF or CRLF. Frame times must increase strictly; odometry times
//! must not decrease, and the control of the step to a frame is the odometry averaged
//! over the interval since the previous frame (each line's velocities held until the
//! next line; before the first line the robot is still).

use std::path::{Path, PathBuf};

use image::GrayImage;
use nalgebra::Vector2;
use serde::Deserialize;
use vslam_geometry::{MountOffsets, PanTilt, Pose2};
use vslam_map::{FeatureId, Feedback, Measurement, Predictor, SourceStep, StepSource, World};
use vslam_sensors::{DepthRange, ImageSize, Intrinsics, PixelNoise, PtzCamera, ViewTrail};
use vslam_vision::{FrontEnd, FrontEndOptions, LastSeen, Prediction, SearchSegment, VisionError};

use crate::parse::{open, parse_rows};
use crate::{DatasetError, MAX_IMAGE_PIXELS, TumPose, read_tum_file};

/// `camera.toml` of an image folder.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FolderCamera {
    /// Focal length along u \[px\].
    pub alpha_u: f64,
    /// Focal length along v \[px\].
    pub alpha_v: f64,
    /// Principal point column \[px\].
    pub u0: f64,
    /// Principal point row \[px\].
    pub v0: f64,
    /// Image width \[px\].
    pub width: u32,
    /// Image height \[px\].
    pub height: u32,
    /// Corner measurement noise \[px\].
    pub sigma_px: f64,
    /// Points nearer than this depth are behind the camera \[m\]; it is also the
    /// nearest depth a tracked feature is searched for at (along its epipolar segment).
    #[serde(default = "default_min_depth")]
    pub min_depth: f64,
    /// The pan–tilt mount.
    #[serde(default)]
    pub mount: MountOffsets,
}

fn default_min_depth() -> f64 {
    0.1
}

impl FolderCamera {
    /// The camera model.
    pub fn to_camera(&self) -> PtzCamera {
        PtzCamera {
            mount: self.mount,
            intrinsics: Intrinsics {
                alpha_u: self.alpha_u,
                alpha_v: self.alpha_v,
                u0: self.u0,
                v0: self.v0,
            },
            image: ImageSize {
                width: self.width,
                height: self.height,
            },
            noise: PixelNoise {
                sigma_u: self.sigma_px,
                sigma_v: self.sigma_px,
            },
            min_depth: self.min_depth,
            ..PtzCamera::default()
        }
    }
}

/// One line of `frames.txt`.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderFrame {
    /// Capture time \[s\].
    pub t: f64,
    /// The image file.
    pub image: PathBuf,
    /// The pan–tilt at capture.
    pub pan_tilt: PanTilt,
}

/// One line of `odometry.txt`: velocities from `t` until the next line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometrySample {
    /// Time \[s\].
    pub t: f64,
    /// Forward speed \[m/s\].
    pub v: f64,
    /// Turn rate \[rad/s\].
    pub omega: f64,
}

/// An image folder, read and checked (every image exists; their contents are read frame
/// by frame).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageFolder {
    /// The folder.
    pub dir: PathBuf,
    /// The camera.
    pub camera: FolderCamera,
    /// The frames in time order.
    pub frames: Vec<FolderFrame>,
    /// The odometry in time order.
    pub odometry: Vec<OdometrySample>,
    /// The true poses, if the folder has them.
    pub truth: Option<Vec<TumPose>>,
}

impl ImageFolder {
    /// Reads `dir`'s `camera.toml`, `frames.txt`, `odometry.txt` and `truth.tum` (if
    /// present) and checks that every image it names exists.
    ///
    /// # Errors
    /// [`DatasetError::MissingFile`] naming a missing file or image,
    /// [`DatasetError::IsADirectory`] for a directory where a file or image is expected,
    /// [`DatasetError::NotADirectory`] when `dir` is a file,
    /// [`DatasetError::Malformed`] naming the file and line of a bad value (and a
    /// `camera.toml` whose width × height is over [`MAX_IMAGE_PIXELS`]),
    /// [`DatasetError::LineTooLong`] / [`DatasetError::FileTooLarge`] for a file over the
    /// limits ([`MAX_LINE_BYTES`](crate::MAX_LINE_BYTES),
    /// [`MAX_TEXT_FILE_BYTES`](crate::MAX_TEXT_FILE_BYTES)),
    /// [`DatasetError::NonMonotonicTime`] for a frame time that does not increase.
    pub fn load(dir: &Path) -> Result<Self, DatasetError> {
        crate::limits::check_dir(dir)?;
        let camera = read_camera(&dir.join("camera.toml"))?;
        let frames = read_frames(dir, &dir.join("frames.txt"))?;
        let odometry = read_odometry(&dir.join("odometry.txt"))?;
        let truth_path = dir.join("truth.tum");
        let truth = truth_path
            .exists()
            .then(|| read_tum_file(&truth_path))
            .transpose()?;
        for f in &frames {
            if f.image.is_dir() {
                return Err(DatasetError::IsADirectory {
                    path: f.image.clone(),
                });
            }
            if !f.image.is_file() {
                return Err(DatasetError::MissingFile {
                    path: f.image.clone(),
                });
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            camera,
            frames,
            odometry,
            truth,
        })
    }

    /// The odometry averaged over `[t0, t1]` (zero before the first sample).
    pub fn control(&self, t0: f64, t1: f64) -> Vector2<f64> {
        let span = t1 - t0;
        if !(span > 0.0) {
            return Vector2::zeros();
        }
        let mut sum = Vector2::zeros();
        for (i, s) in self.odometry.iter().enumerate() {
            let end = self.odometry.get(i + 1).map_or(f64::INFINITY, |n| n.t);
            let overlap = end.min(t1) - s.t.max(t0);
            if overlap > 0.0 {
                sum += Vector2::new(s.v, s.omega) * overlap;
            }
        }
        sum / span
    }

    /// The true planar pose at `t`, linearly interpolated (heading along the shorter
    /// arc), if the folder has a truth covering `t`.
    pub fn truth_at(&self, t: f64) -> Option<Pose2> {
        let truth = self.truth.as_ref()?;
        let i = truth.partition_point(|p| p.t <= t);
        let (a, b) = (
            truth.get(i.checked_sub(1)?)?,
            truth.get(i).or(truth.last())?,
        );
        let (pa, pb) = (a.to_pose2(), b.to_pose2());
        if b.t <= a.t {
            return (t == a.t).then_some(pa);
        }
        let s = (t - a.t) / (b.t - a.t);
        if !(0.0..=1.0).contains(&s) {
            return None;
        }
        let dth = vslam_geometry::wrap_angle(pb.theta - pa.theta);
        Some(Pose2::new(
            pa.x + s * (pb.x - pa.x),
            pa.y + s * (pb.y - pa.y),
            vslam_geometry::wrap_angle(pa.theta + s * dth),
        ))
    }
}

fn read_camera(path: &Path) -> Result<FolderCamera, DatasetError> {
    let text = crate::limits::read_text(path)?;
    let camera: FolderCamera = toml::from_str(&text).map_err(|e| DatasetError::Malformed {
        file: path.to_path_buf(),
        line: e.span().map_or(0, |s| {
            text[..s.start.min(text.len())].lines().count().max(1)
        }),
        reason: e.message().to_owned(),
    })?;
    let pixels = u64::from(camera.width) * u64::from(camera.height);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(DatasetError::Malformed {
            file: path.to_path_buf(),
            line: 0,
            reason: format!(
                "width × height = {}×{} = {pixels} pixels, more than the limit of \
                 {MAX_IMAGE_PIXELS} pixels (MAX_IMAGE_PIXELS)",
                camera.width, camera.height
            ),
        });
    }
    camera
        .to_camera()
        .validate()
        .map_err(|e| DatasetError::Malformed {
            file: path.to_path_buf(),
            line: 0,
            reason: e.to_string(),
        })?;
    Ok(camera)
}

fn read_frames(dir: &Path, path: &Path) -> Result<Vec<FolderFrame>, DatasetError> {
    let mut previous: Option<f64> = None;
    let frames = parse_rows(
        open(path)?,
        path,
        &["t", "image", "pan_deg", "tilt_deg"],
        true,
        |f| {
            let t = f.f64(0)?;
            if previous == Some(t) {
                return Err(f.malformed(format!("time {t} repeats the previous frame's")));
            }
            previous = Some(t);
            Ok(FolderFrame {
                t,
                image: dir.join(f.text(1)),
                pan_tilt: PanTilt {
                    pan: f.f64(2)?.to_radians(),
                    tilt: f.f64(3)?.to_radians(),
                },
            })
        },
    )?;
    if frames.is_empty() {
        return Err(DatasetError::Empty {
            file: path.to_path_buf(),
        });
    }
    Ok(frames)
}

fn read_odometry(path: &Path) -> Result<Vec<OdometrySample>, DatasetError> {
    parse_rows(open(path)?, path, &["t", "v", "omega"], true, |f| {
        Ok(OdometrySample {
            t: f.f64(0)?,
            v: f.f64(1)?,
            omega: f.f64(2)?,
        })
    })
}

/// The frame waiting for its measurements: its image, or why it was skipped.
#[derive(Debug)]
struct Pending {
    image: Option<GrayImage>,
    pan_tilt: PanTilt,
}

/// An [`ImageFolder`] as a source of steps for the PTZ pipeline: the front end measures
/// each image where the pipeline predicts; a feature's id is its track's.
#[derive(Debug)]
pub struct ImageFolderSource {
    folder: ImageFolder,
    front: FrontEnd,
    camera: PtzCamera,
    next: usize,
    skip_bad_frames: bool,
    pending: Option<Pending>,
    /// The estimated camera poses of the last frames, to predict tracked features.
    trail: ViewTrail,
    skipped: Vec<SkippedFrame>,
    corners: u64,
    matched: u64,
    /// The features whose tracks ended in the last frame measured.
    ended: Vec<FeatureId>,
}

/// A frame left out because its image could not be used.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedFrame {
    /// Its index in `frames.txt` (0-based).
    pub index: usize,
    /// Why.
    pub reason: String,
}

impl ImageFolderSource {
    /// The source of a folder. With `skip_bad_frames`, an image that cannot be read or has
    /// the wrong size is a skipped frame (the step predicts with odometry alone), counted
    /// in [`ImageFolderSource::skipped`]; without, it ends the run with its error.
    ///
    /// # Errors
    /// [`DatasetError::Vision`] for invalid front-end options.
    pub fn new(
        folder: ImageFolder,
        front: FrontEndOptions,
        skip_bad_frames: bool,
    ) -> Result<Self, DatasetError> {
        let camera = folder.camera.to_camera();
        Ok(Self {
            trail: track_trail(camera, &front)?,
            camera,
            folder,
            front: FrontEnd::new(front)?,
            next: 0,
            skip_bad_frames,
            pending: None,
            skipped: Vec::new(),
            corners: 0,
            matched: 0,
            ended: Vec::new(),
        })
    }

    /// The camera model (as the pipeline should use it).
    pub fn camera(&self) -> &PtzCamera {
        &self.camera
    }

    /// The frames skipped so far.
    pub fn skipped(&self) -> &[SkippedFrame] {
        &self.skipped
    }

    /// Corners detected and active-search matches made so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.corners, self.matched)
    }

    fn read_image(&self, path: &Path) -> Result<GrayImage, VisionError> {
        let expected = vslam_vision::ImageSize {
            width: self.camera.image.width,
            height: self.camera.image.height,
        };
        // An image of another size is refused from its header, before it is decoded
        // (the camera's size is within MAX_IMAGE_PIXELS); an unreadable header is left
        // to the decoder to explain.
        if let Some((width, height)) = crate::limits::header_size(path)
            && (width, height) != (expected.width, expected.height)
        {
            return Err(VisionError::WrongSize {
                path: path.to_path_buf(),
                expected,
                found: vslam_vision::ImageSize { width, height },
            });
        }
        let image = vslam_vision::load_gray(path)?;
        vslam_vision::check_size(
            &image,
            self.camera.image.width,
            self.camera.image.height,
            path,
        )?;
        Ok(image)
    }
}

impl StepSource<PanTilt, 2, 2> for ImageFolderSource {
    type Error = DatasetError;

    fn start(&self) -> Pose2 {
        self.folder
            .frames
            .first()
            .and_then(|f| self.folder.truth_at(f.t))
            .unwrap_or_default()
    }

    fn world(&self) -> World {
        World::default()
    }

    fn wants_predictions(&self) -> bool {
        true
    }

    fn feature_ids_name_landmarks(&self) -> bool {
        false
    }

    fn steps_hint(&self) -> Option<u64> {
        Some(self.folder.frames.len() as u64)
    }

    fn next_step(
        &mut self,
        _: Option<&Feedback>,
    ) -> Result<Option<SourceStep<PanTilt, 2, 2>>, DatasetError> {
        let Some(frame) = self.folder.frames.get(self.next) else {
            return Ok(None);
        };
        let index = self.next;
        let previous_t = index
            .checked_sub(1)
            .and_then(|i| self.folder.frames.get(i))
            .map_or(frame.t, |f| f.t);
        let dt = frame.t - previous_t;
        let control = self.folder.control(previous_t, frame.t);
        let image = match self.read_image(&frame.image) {
            Ok(image) => Some(image),
            Err(e) if self.skip_bad_frames => {
                self.skipped.push(SkippedFrame {
                    index,
                    reason: e.to_string(),
                });
                None
            }
            Err(e) => return Err(e.into()),
        };
        self.pending = Some(Pending {
            image,
            pan_tilt: frame.pan_tilt,
        });
        let step = SourceStep {
            t: frame.t,
            dt,
            control,
            measurements: Vec::new(),
            truth: self.folder.truth_at(frame.t),
            baseline: None,
            measurement_points: Vec::new(),
            measurement_truth: Vec::new(),
        };
        self.next += 1;
        Ok(Some(step))
    }

    /// The features whose tracks ended in the last frame (their buffered views are of no
    /// more use: they will not be seen again).
    fn ended_features(&mut self) -> Vec<FeatureId> {
        std::mem::take(&mut self.ended)
    }

    fn measure(
        &mut self,
        step: &mut SourceStep<PanTilt, 2, 2>,
        predictor: &dyn Predictor<PanTilt, 2>,
    ) -> Result<(), DatasetError> {
        let Some(Pending {
            image: Some(image),
            pan_tilt,
        }) = self.pending.take()
        else {
            return Ok(());
        };
        let predictions = search_predictions(predictor, &pan_tilt)?;
        self.trail.push(&predictor.pose()?, pan_tilt);
        let trail = &self.trail;
        let found = self
            .front
            .process(&image, &predictions, &|s| along_trail(trail, s))?;
        self.corners += found.corners.len() as u64;
        // Every landmark match: among the corners, or followed by Lucas–Kanade.
        self.matched += found
            .observations
            .iter()
            .filter(|o| matches!(o.found, vslam_vision::Found::Matched))
            .count() as u64;
        self.ended = found.ended.iter().map(|&f| FeatureId(f)).collect();
        for o in &found.observations {
            step.measurements.push(Measurement {
                feature: Some(FeatureId(o.feature)),
                setting: pan_tilt,
                z: o.z,
            });
        }
        Ok(())
    }
}

/// The trail of camera poses the tracker predicts features from: as many frames as a
/// dormant or missed track is looked for, depths from the camera's nearest to infinity.
pub(crate) fn track_trail(
    camera: PtzCamera,
    front: &FrontEndOptions,
) -> Result<ViewTrail, DatasetError> {
    let depths = DepthRange {
        near: camera.min_depth,
        far: f64::INFINITY,
    };
    // The newest pose and those of the images a feature may have been last seen in.
    let frames = usize::try_from(front.frames_back()).map_or(usize::MAX, |n| n.saturating_add(1));
    ViewTrail::new(camera, depths, frames).map_err(DatasetError::Camera)
}

/// Where the front end should look for a feature last seen as `seen`: its epipolar
/// segment from the trail's pose then to the newest.
pub(crate) fn along_trail(trail: &ViewTrail, seen: &LastSeen) -> Option<SearchSegment> {
    trail
        .segment(seen.frames_ago, &seen.pixel)
        .map(|g| SearchSegment {
            far: g.far,
            near: g.near,
        })
}

/// The pipeline's predictions at `setting` as the front end searches for them: the mapped
/// landmarks that have a feature id (the id the front end gave them).
pub(crate) fn search_predictions(
    predictor: &dyn Predictor<PanTilt, 2>,
    setting: &PanTilt,
) -> Result<Vec<Prediction>, DatasetError> {
    Ok(predictor
        .predict(setting)?
        .iter()
        .filter_map(|o| {
            o.feature.map(|f| Prediction {
                id: f.0,
                z: o.z,
                s: o.s,
            })
        })
        .collect())
}
