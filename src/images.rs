//! The image runs on real data: a KITTI excerpt (odometry made from its ground truth plus
//! seeded noise, camera fixed) and a user's own image folder, each through the image
//! front end into the PTZ pipeline and the runner.

use std::path::Path;

use image::RgbImage;
use nalgebra::Matrix3;
use vslam_datasets::{
    ImageFolder, ImageFolderSource, KittiReport, KittiSequence, KittiSource, KittiSourceOptions,
    SkippedFrame,
};
use vslam_eval::{RunOptions, RunResult};
use vslam_map::{Slam, SlamConfig, StepSource};
use vslam_sensors::{PtzInverseDepth, Unicycle, UnicycleNoise};
use vslam_vision::{FrontEndOptions, TrackPath};

use crate::{Error, PtzSlam};

/// A KITTI run: the run, the front end's report, and a picture of the tracks over the
/// last frame.
#[derive(Debug, Clone)]
pub struct KittiRun {
    /// The run and its evaluation (the baseline is the noisy odometry made from the
    /// ground truth).
    pub result: RunResult,
    /// Corners, matches and tracks, and the share of matches within 2 px of the truth.
    pub report: KittiReport,
    /// Every feature's path over the last image.
    pub tracks: RgbImage,
}

/// The odometry noise the filter assumes on KITTI: the noise the odometry was made with
/// (3 % of v and 0.05 m/s; 0.01 rad/s), the turn rate's doubled and 5 % of ω added for
/// the planar model's error on a car (the chord form's heading, the road's slope).
pub fn kitti_filter_noise() -> UnicycleNoise {
    UnicycleNoise {
        sigma_v: 0.05,
        sigma_omega: 0.02,
        k_v: 0.03,
        k_omega: 0.05,
        reference_dt: None,
    }
}

/// The front end on KITTI: the wide search for lost predictions is off (the odometry
/// made from the ground truth has no slips or lifts, and the wide search accepts far
/// matches there). Tracks are searched for along their epipolar segments (the car moves
/// 1.2 m between frames) within 10 px of them: correctly tracked corners lie within
/// 2.7 px (`sequence_1`) and 5.1 px (`sequence_2`) of the segment from the estimated
/// poses for 95 % of them, and the default 25 px corridor lets wrong corners in.
pub fn kitti_front_end() -> FrontEndOptions {
    let defaults = FrontEndOptions::default();
    FrontEndOptions {
        lost: None,
        tracking: vslam_vision::TrackerOptions {
            search_radius_px: 10.0,
            ..defaults.tracking
        },
        ..defaults
    }
}

/// [`kitti_front_end`] with features followed by Lucas–Kanade
/// ([`vslam_vision::LkFollow`]'s defaults, none of them fitted to KITTI: tracks and mapped
/// landmarks, 15×15 window, 3 levels, NCC ≥ 0.8 against the track's first patch), for
/// `vslam kitti --lk`. Not the KITTI default: measured on both excerpt sequences, seeds
/// 0–2, it makes tracks longer (mean 1.6 → 2.7 frames on `sequence_1`, 1.8 → 3.6–4.0 on
/// `sequence_2`) and the views of tracks more consistent, but the share of landmark matches
/// within 2 px of their re-projection falls (`sequence_1` 64–68 % → 55–56 %,
/// `sequence_2` 46–52 % → 20–21 %: the landmarks that fail are mostly on moving cars and
/// on the scaffolding's repeated bars, which LK follows for longer), the estimate's ATE
/// is better on two runs of six and worse on four, and the front end takes about 19 ms per
/// frame instead of 9. Variants measured without a better result: the previous patch
/// instead of the first, a forward–backward check of 0.5 px, 7×7 or 11×11 windows, a
/// minimum eigenvalue of 30–300, NCC ≥ 0.9, landmarks left to the corner search, the
/// prediction instead of the image motion as a landmark's starting guess.
pub fn kitti_lk_front_end() -> FrontEndOptions {
    FrontEndOptions {
        lk: Some(vslam_vision::LkFollow::default()),
        ..kitti_front_end()
    }
}

/// How the KITTI runs represent a landmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KittiLandmarks {
    /// An inverse-depth point ([`vslam_sensors::PtzInverseDepth`]), initialized from two
    /// views [`KITTI_MIN_PARALLAX_DEG`] apart: the default. Measured on both sequences,
    /// seeds 0–2, against the Euclidean point (2026-12-18): ATE better on 5 of 6 runs (sum
    /// 1.76 → 1.29 m), the share of matches within 2 px of the truth 46–68 % → 67–72 %.
    #[default]
    InverseDepth,
    /// A Euclidean point ([`vslam_sensors::PtzCamera`]) with the pipeline's default
    /// minimum parallax (5°): what the KITTI runs used until 2026-12-18. At 2° it is worse
    /// than at 5° (the bias of a point triangulated from rays 2° apart).
    Euclidean,
}

/// The minimum parallax of a two-view initialization on KITTI with inverse-depth points
/// \[deg\], chosen on the two excerpt sequences (seeds 0–2; sum of the six ATEs 1.29 m at 2°,
/// 1.43 at 1.5°, 1.62 at 3°, 1.51 at 4°, 1.55 at 5°, 1.84 at 1°).
pub const KITTI_MIN_PARALLAX_DEG: f64 = 2.0;

/// The pixel noise σ the filter assumes on KITTI \[px\]: the planar model drops the car's
/// pitch and roll, which change by up to 0.26° per frame and 0.78° over five frames
/// (3 and 10 px), so 1 px makes the landmarks' ellipses too small to hold them.
pub const KITTI_PIXEL_SIGMA: f64 = 2.0;

/// Runs one KITTI excerpt sequence with odometry noise seeded by `seed`.
///
/// # Errors
/// The data set's errors (a file or image that cannot be read), the pipeline's, the
/// runner's.
pub fn run_kitti(dir: &Path, seed: u64, progress: impl FnMut(u64)) -> Result<KittiRun, Error> {
    run_kitti_with(
        dir,
        seed,
        kitti_front_end(),
        KittiLandmarks::default(),
        progress,
    )
}

/// [`run_kitti`] with the front end's options `front` (e.g. [`kitti_lk_front_end`]) and
/// the landmarks `landmarks`.
///
/// # Errors
/// As [`run_kitti`], and [`Error`] for invalid front-end options.
pub fn run_kitti_with(
    dir: &Path,
    seed: u64,
    front: FrontEndOptions,
    landmarks: KittiLandmarks,
    progress: impl FnMut(u64),
) -> Result<KittiRun, Error> {
    let sequence = KittiSequence::load(dir)?;
    let defaults = KittiSourceOptions::default();
    let options = KittiSourceOptions {
        seed,
        camera: vslam_datasets::KittiCameraOptions {
            pixel_sigma: KITTI_PIXEL_SIGMA,
            ..defaults.camera
        },
        ..defaults
    };
    let mut source = KittiSource::new(sequence, &options, front)?;
    let motion = Unicycle::new(kitti_filter_noise())?;
    let (camera, start) = (*source.camera(), source.start());
    let run = RunOptions::default();
    let result = match landmarks {
        KittiLandmarks::InverseDepth => {
            let mut config = SlamConfig::default();
            config.init.min_parallax_deg = KITTI_MIN_PARALLAX_DEG;
            let sensor = PtzInverseDepth::new(camera);
            let mut slam = Slam::new(motion, sensor, config, start, Matrix3::zeros())?;
            vslam_eval::run(&mut slam, &mut source, &run, progress)?
        }
        KittiLandmarks::Euclidean => {
            let config = SlamConfig::default();
            let mut slam: PtzSlam = Slam::new(motion, camera, config, start, Matrix3::zeros())?;
            vslam_eval::run(&mut slam, &mut source, &run, progress)?
        }
    };
    let report = source.front_end_report();
    let last = source
        .sequence()
        .image_paths()
        .last()
        .cloned()
        .unwrap_or_default();
    let image = vslam_vision::load_gray(&last).map_err(vslam_datasets::DatasetError::from)?;
    let mut paths: std::collections::BTreeMap<u64, TrackPath> = Default::default();
    for o in source.observations() {
        let p = paths.entry(o.feature).or_insert_with(|| TrackPath {
            points: Vec::new(),
            mapped: false,
        });
        p.points.push(o.z);
        p.mapped |= o.matched;
    }
    let paths: Vec<TrackPath> = paths
        .into_values()
        .filter(|p| p.points.len() >= 2)
        .collect();
    Ok(KittiRun {
        result,
        report,
        tracks: vslam_vision::draw_tracks(&image, &paths),
    })
}

/// A run on a user's image folder.
#[derive(Debug, Clone)]
pub struct FolderRun {
    /// The run and its evaluation against the folder's `truth.tum`.
    pub result: RunResult,
    /// The frames left out (only with `skip_bad_frames`).
    pub skipped: Vec<SkippedFrame>,
    /// Corners detected and active-search matches, summed over the frames.
    pub corners: u64,
    /// Active-search matches, summed over the frames.
    pub matches: u64,
}

/// Runs a user's image folder (see [`vslam_datasets::ImageFolder`] for its layout) with
/// the default pipeline and front end; `skip_bad_frames` turns an unreadable or
/// wrong-sized image into a skipped frame instead of an error.
///
/// # Errors
/// The folder's errors (naming the file), [`Error::InvalidOption`] for a folder without
/// `truth.tum` (every output is an evaluation against it), the pipeline's, the runner's.
pub fn run_folder(
    dir: &Path,
    skip_bad_frames: bool,
    progress: impl FnMut(u64),
) -> Result<FolderRun, Error> {
    let folder = ImageFolder::load(dir)?;
    if folder.truth.is_none() {
        return Err(Error::InvalidOption {
            name: "truth.tum".into(),
            value: 0.0,
            reason: "missing: the outputs evaluate the run against the true poses",
        });
    }
    let mut source = ImageFolderSource::new(folder, FrontEndOptions::default(), skip_bad_frames)?;
    let mut slam: PtzSlam = Slam::new(
        Unicycle::default(),
        *source.camera(),
        SlamConfig::default(),
        source.start(),
        Matrix3::zeros(),
    )?;
    let result = vslam_eval::run(&mut slam, &mut source, &RunOptions::default(), progress)?;
    let (corners, matches) = source.counts();
    Ok(FolderRun {
        result,
        skipped: source.skipped().to_vec(),
        corners,
        matches,
    })
}
