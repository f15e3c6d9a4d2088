//! A KITTI image sequence (the excerpts under `kitti-excerpt/`): the left camera's
//! calibration, its ground-truth 3-D poses, the planar robot poses made from them, an
//! odometry input made from that truth, and the pan–tilt camera model of the car's fixed
//! camera.
//!
//! # Files
//! - `calib.txt`: one or two lines of 12 numbers (no `P0:` label), the 3×4 projection
//!   matrices P0 (left camera) and P1, row-major. Only P0 is used: f_x = P\[0\],
//!   c_x = P\[2\], f_y = P\[5\], c_y = P\[6\]. KITTI's pixel centres are at integer (u, v),
//!   the project's convention too, so the calibration is used as it is.
//! - `poses.txt`: one line of 12 numbers per frame, the row-major 3×4 matrix [R | t] of
//!   camera k in camera 0's frame (x right, y down, z forward, metres).
//! - `image_l/NNNNNN.png`: one 8-bit gray image per pose (listed, not decoded, at load).
//!
//! # Frames
//! The project's world has x forward, y left, z up, its origin on the road under camera 0:
//! world X = camera-0 z, world Y = −camera-0 x, world Z = −camera-0 y, plus the camera's
//! height [`KITTI_CAMERA_HEIGHT`] (the rotation is [`world_from_kitti_rotation`]). The
//! robot's planar pose at frame k ([`planar_pose`]) is the camera centre's (X, Y) and the
//! heading θ = atan2(Y, X) of the camera's optical axis R·(0, 0, 1) in the world; pitch,
//! roll and the height change of the road (up to 1.2 m over a sequence) are dropped.
//!
//! # Odometry
//! **KITTI has no wheel odometry.** [`KittiSequence::odometry`] makes the unicycle input
//! from the planar ground truth ([`truth_controls`], in a [`KittiControlForm`]) and adds
//! seeded noise ([`KittiOdometryNoise`]); every result that uses it must say so.
//!
//! Dataset reference (cite it wherever results on it are shown): A. Geiger, P. Lenz,
//! C. Stiller, R. Urtasun, "Vision meets Robotics: The KITTI Dataset", IJRR 32(11), 2013.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix3x4, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use vslam_geometry::{MountOffsets, Pose2, Transform3, wrap_angle};
use vslam_sensors::{ImageSize, Intrinsics, Odometry, PixelNoise, PtzCamera};

use crate::DatasetError;
use crate::parse::{open, parse_rows};

/// KITTI's frame period \[s\] (10 Hz; the excerpts have no time stamps, so frame k is at
/// t = k · `KITTI_DT`).
pub const KITTI_DT: f64 = 0.1;

/// Height of the KITTI left camera above the road \[m\] (the setup's published value).
pub const KITTI_CAMERA_HEIGHT: f64 = 1.65;

/// Tolerance of the rotation check on `poses.txt` (|RᵀR − I| and |det R − 1|): the file
/// prints 7 significant digits.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Column names of a 3×4 matrix row in the files.
const MATRIX_COLUMNS: [&str; 12] = [
    "m00", "m01", "m02", "m03", "m10", "m11", "m12", "m13", "m20", "m21", "m22", "m23",
];

/// The rotation world ← KITTI camera 0: world X = camera z, world Y = −camera x, world
/// Z = −camera y (the same matrix as the pan–tilt chain's camera mount).
pub fn world_from_kitti_rotation() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)
}

/// The world pose of a camera whose KITTI pose (camera 0 ← camera k) is `kitti`:
/// world ← camera k = [W R | W t + (0, 0, h)] with W = [`world_from_kitti_rotation`] and h
/// = [`KITTI_CAMERA_HEIGHT`].
pub fn world_from_kitti(kitti: &Transform3) -> Transform3 {
    let w = world_from_kitti_rotation();
    Transform3::from_parts(
        w * kitti.rotation(),
        w * kitti.translation() + Vector3::new(0.0, 0.0, KITTI_CAMERA_HEIGHT),
    )
}

/// The planar robot pose of a camera with world pose `world_from_camera`: its centre's
/// (X, Y) and the heading atan2(Y, X) of its optical axis in the world.
pub fn planar_pose(world_from_camera: &Transform3) -> Pose2 {
    let c = world_from_camera.translation();
    let axis = world_from_camera.transform_vector(&Vector3::z());
    Pose2::new(c.x, c.y, axis.y.atan2(axis.x))
}

/// The projection matrices of `calib.txt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KittiCalibration {
    /// P0, the left camera's projection matrix.
    pub p0: Matrix3x4<f64>,
    /// P1, the right camera's, when the file has a second line.
    pub p1: Option<Matrix3x4<f64>>,
}

impl KittiCalibration {
    /// P0's pinhole intrinsics: α_u = f_x = P\[0\], α_v = f_y = P\[5\], u0 = c_x = P\[2\],
    /// v0 = c_y = P\[6\] (row-major indices).
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            alpha_u: self.p0[(0, 0)],
            alpha_v: self.p0[(1, 1)],
            u0: self.p0[(0, 2)],
            v0: self.p0[(1, 2)],
        }
    }
}

/// Reads `calib.txt`: one or two lines of 12 numbers (P0, then optionally P1). Each must
/// be a rectified pinhole projection: f_x, f_y > 0, no skew, last row (0, 0, 1, ·).
/// `file` names the source in errors.
///
/// # Errors
/// [`DatasetError::Malformed`] naming the file and line (a wrong column count, a token
/// that is not a finite number, a third line, a matrix that is not a rectified
/// projection), [`DatasetError::Empty`] without a line, [`DatasetError::Io`].
pub fn parse_calibration<R: BufRead>(
    reader: R,
    file: &Path,
) -> Result<KittiCalibration, DatasetError> {
    let mut count = 0usize;
    let rows = parse_rows(reader, file, &MATRIX_COLUMNS, false, |f| {
        count += 1;
        if count > 2 {
            return Err(f.malformed("a third line: expected two projection matrices (P0, P1)"));
        }
        let m = Matrix3x4::from_row_iterator(
            (0..12)
                .map(|c| f.f64(c))
                .collect::<Result<Vec<f64>, DatasetError>>()?,
        );
        let rectified = m[(0, 0)] > 0.0
            && m[(1, 1)] > 0.0
            && m[(0, 1)] == 0.0
            && m[(1, 0)] == 0.0
            && m[(2, 0)] == 0.0
            && m[(2, 1)] == 0.0
            && m[(2, 2)] == 1.0;
        if !rectified {
            return Err(f.malformed(format!(
                "not a rectified projection matrix (need f_x = {} > 0, f_y = {} > 0, \
                 no skew, last row (0, 0, 1, ·))",
                m[(0, 0)],
                m[(1, 1)]
            )));
        }
        Ok(m)
    })?;
    let Some(&p0) = rows.first() else {
        return Err(DatasetError::Empty {
            file: file.to_path_buf(),
        });
    };
    Ok(KittiCalibration {
        p0,
        p1: rows.get(1).copied(),
    })
}

/// Reads `poses.txt`: one row-major [R | t] per line, camera 0 ← camera k. R must be a
/// rotation to [`ROTATION_TOLERANCE`] (|RᵀR − I| entry-wise and |det R − 1|); it is then
/// replaced by the nearest rotation (the polar factor), so that every returned transform
/// is rigid to rounding. `file` names the source in errors.
///
/// # Errors
/// [`DatasetError::Malformed`] naming the file and line (a wrong column count, a token
/// that is not a finite number, an R that is not a rotation), [`DatasetError::Empty`]
/// without a line, [`DatasetError::Io`].
pub fn parse_poses<R: BufRead>(reader: R, file: &Path) -> Result<Vec<Transform3>, DatasetError> {
    let poses = parse_rows(reader, file, &MATRIX_COLUMNS, false, |f| {
        let v = (0..12)
            .map(|c| f.f64(c))
            .collect::<Result<Vec<f64>, DatasetError>>()?;
        let m = Matrix3x4::from_row_slice(&v);
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        let det = r.determinant();
        if !(ortho <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE) {
            return Err(f.malformed(format!(
                "R is not a rotation: max |RᵀR − I| = {ortho:e}, det R = {det} \
                 (tolerance {ROTATION_TOLERANCE:e})"
            )));
        }
        Ok(Transform3::from_parts(
            nearest_rotation(&r),
            m.fixed_view::<3, 1>(0, 3).into_owned(),
        ))
    })?;
    if poses.is_empty() {
        return Err(DatasetError::Empty {
            file: file.to_path_buf(),
        });
    }
    Ok(poses)
}

/// The rotation nearest to `r` (which is within [`ROTATION_TOLERANCE`] of one): U Vᵀ of
/// its SVD.
fn nearest_rotation(r: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = r.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => u * v_t,
        _ => *r,
    }
}

/// The noise added to the ground-truth odometry: per frame,
/// v' = v·(1 + n₁ σ_scale) + n₂ σ_v and ω' = ω + n₃ σ_ω, with n₁, n₂, n₃ standard normal
/// draws (in that order) from a ChaCha8 stream seeded by the caller's seed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KittiOdometryNoise {
    /// Relative error of the forward velocity (a scale error, dimensionless).
    pub sigma_scale: f64,
    /// Additive error of the forward velocity \[m/s\].
    pub sigma_v: f64,
    /// Additive error of the turn rate \[rad/s\].
    pub sigma_omega: f64,
}

impl Default for KittiOdometryNoise {
    /// σ_scale = 0.03, σ_v = 0.05 m/s, σ_ω = 0.01 rad/s.
    fn default() -> Self {
        Self {
            sigma_scale: 0.03,
            sigma_v: 0.05,
            sigma_omega: 0.01,
        }
    }
}

impl KittiOdometryNoise {
    /// No noise: the controls are the ground truth's.
    pub const NONE: Self = Self {
        sigma_scale: 0.0,
        sigma_v: 0.0,
        sigma_omega: 0.0,
    };

    /// Checks every deviation is finite and ≥ 0; the error names the field.
    ///
    /// # Errors
    /// [`DatasetError::InvalidOption`].
    pub fn validate(&self) -> Result<(), DatasetError> {
        for (name, v) in [
            ("odometry.sigma_scale", self.sigma_scale),
            ("odometry.sigma_v", self.sigma_v),
            ("odometry.sigma_omega", self.sigma_omega),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(DatasetError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be finite and ≥ 0",
                });
            }
        }
        Ok(())
    }
}

/// How [`truth_controls`] turns the planar truth into unicycle controls. Both use
/// v = ±|chord| / dt, the chord from pose k−1 to pose k (negative when it points
/// backwards); they differ in ω.
///
/// The pipeline's unicycle steps the position along the heading *before* the step, while
/// the camera's chord runs along its mid-step heading plus a sideslip (the camera is ahead
/// of the car's rear axle: about −1.7° in `sequence_2`'s turn). So no ω can make the
/// dead reckoning match both the truth's positions and its headings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KittiControlForm {
    /// ω steers the dead reckoning along the chords: the heading before step k is the
    /// direction of chord k (θ_0 before step 1, θ_{n−1} after the last step), so
    /// ω_k = wrap(φ_{k+1} − φ_k) / dt with φ the chord directions. The dead reckoning of
    /// the noise-free controls reproduces the positions (to the first step's slip; the
    /// excerpts end within 0.06 m) but its heading at frame k is the next chord's
    /// direction, up to 3.3° from θ_k in `sequence_2`. ω_k uses pose k+1 (one frame of
    /// look-ahead).
    #[default]
    Chord,
    /// ω_k = wrap(θ_k − θ_{k−1}) / dt: the dead reckoning has the truth's heading at every
    /// frame, and its position drifts sideways by |chord|·(Δθ/2 + slip) per frame
    /// (1.8 m at the end of `sequence_2`).
    Heading,
}

/// The unicycle controls made from the planar poses `truth` (one per frame, `dt` apart),
/// in the given form: element 0 is zero (frame 0 only observes), element k ≥ 1 drives
/// the robot from frame k−1 to frame k.
pub fn truth_controls(truth: &[Pose2], dt: f64, form: KittiControlForm) -> Vec<Odometry> {
    let n = truth.len();
    // (signed chord length, direction of travel) of step k, for k ≥ 1.
    let chords: Vec<(f64, f64)> = truth
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            let mid = a.theta + wrap_angle(b.theta - a.theta) / 2.0;
            let chord = dx.hypot(dy);
            let direction = if chord > 0.0 { dy.atan2(dx) } else { mid };
            if dx * mid.cos() + dy * mid.sin() < 0.0 {
                (-chord, wrap_angle(direction + std::f64::consts::PI))
            } else {
                (chord, direction)
            }
        })
        .collect();
    let mut out = Vec::with_capacity(n);
    if n > 0 {
        out.push(Odometry::default());
    }
    for k in 1..n {
        let (chord, _) = chords[k - 1];
        let turn = match form {
            KittiControlForm::Heading => wrap_angle(truth[k].theta - truth[k - 1].theta),
            KittiControlForm::Chord => {
                let before = if k == 1 {
                    truth[0].theta
                } else {
                    chords[k - 1].1
                };
                let after = chords.get(k).map_or(truth[n - 1].theta, |c| c.1);
                wrap_angle(after - before)
            }
        };
        out.push(Odometry::new(chord / dt, turn / dt));
    }
    out
}

/// `controls` with the noise of `noise` from a ChaCha8 stream seeded by `seed` (element 0,
/// the zero control of frame 0, is left alone; three draws per later element).
///
/// # Errors
/// [`DatasetError::InvalidOption`] for an invalid `noise`.
pub fn add_odometry_noise(
    controls: &[Odometry],
    noise: &KittiOdometryNoise,
    seed: u64,
) -> Result<Vec<Odometry>, DatasetError> {
    noise.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = controls.to_vec();
    for u in out.iter_mut().skip(1) {
        let n1: f64 = rng.sample(StandardNormal);
        let n2: f64 = rng.sample(StandardNormal);
        let n3: f64 = rng.sample(StandardNormal);
        u.v = u.v * (1.0 + n1 * noise.sigma_scale) + n2 * noise.sigma_v;
        u.omega += n3 * noise.sigma_omega;
    }
    Ok(out)
}

/// The camera model's options for a KITTI sequence.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KittiCameraOptions {
    /// Pixel noise σ (both axes) \[px\].
    pub pixel_sigma: f64,
    /// Points nearer than this depth are refused \[m\] (nothing of the road scene is
    /// nearer than the car's bonnet).
    pub min_depth: f64,
    /// The largest distance from the camera at which a point is trusted \[m\]: the
    /// evaluation does not triangulate features farther than this from every camera
    /// that saw them (their depth is not fixed by the sequence's baselines).
    pub max_range: f64,
}

impl Default for KittiCameraOptions {
    /// σ = 1 px, min depth 1 m, max range 80 m.
    fn default() -> Self {
        Self {
            pixel_sigma: 1.0,
            min_depth: 1.0,
            max_range: 80.0,
        }
    }
}

impl KittiCameraOptions {
    /// Checks σ > 0, min depth > 0 and max range > min depth (all finite); the error
    /// names the field.
    ///
    /// # Errors
    /// [`DatasetError::InvalidOption`].
    pub fn validate(&self) -> Result<(), DatasetError> {
        for (name, v) in [
            ("camera.pixel_sigma", self.pixel_sigma),
            ("camera.min_depth", self.min_depth),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(DatasetError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        if !(self.max_range.is_finite() && self.max_range > self.min_depth) {
            return Err(DatasetError::InvalidOption {
                name: "camera.max_range",
                value: self.max_range,
                reason: "must be finite and > camera.min_depth",
            });
        }
        Ok(())
    }
}

/// The pan–tilt camera model of the car's fixed camera: these intrinsics and image size,
/// every mount offset zero but the pan frame's height [`KITTI_CAMERA_HEIGHT`] (so the
/// camera centre is 1.65 m above the robot origin, and at pan = tilt = 0 it looks along
/// the robot's x axis), the options' pixel noise and minimum depth.
///
/// # Errors
/// [`DatasetError::InvalidOption`] for invalid options, [`DatasetError::Camera`] when the
/// model refuses a parameter.
pub fn kitti_camera(
    intrinsics: Intrinsics,
    image: ImageSize,
    options: &KittiCameraOptions,
) -> Result<PtzCamera, DatasetError> {
    options.validate()?;
    let camera = PtzCamera {
        mount: MountOffsets {
            x_pr: 0.0,
            z_pr: KITTI_CAMERA_HEIGHT,
            x_tp: 0.0,
            z_tp: 0.0,
            x_ct: 0.0,
            y_ct: 0.0,
            z_ct: 0.0,
        },
        intrinsics,
        image,
        noise: PixelNoise {
            sigma_u: options.pixel_sigma,
            sigma_v: options.pixel_sigma,
        },
        min_depth: options.min_depth,
        ..PtzCamera::default()
    };
    camera.validate().map_err(DatasetError::Camera)?;
    Ok(camera)
}

/// One KITTI sequence: calibration, poses and the list of its left images.
#[derive(Debug, Clone)]
pub struct KittiSequence {
    dir: PathBuf,
    calibration: KittiCalibration,
    kitti_poses: Vec<Transform3>,
    world_poses: Vec<Transform3>,
    planar: Vec<Pose2>,
    images: Vec<PathBuf>,
    image_size: ImageSize,
}

impl KittiSequence {
    /// Loads the sequence in `dir`: `calib.txt`, `poses.txt`, and the image
    /// `image_l/NNNNNN.png` of every pose (checked to exist; only the first one's header
    /// is read, for the image size).
    ///
    /// # Errors
    /// [`DatasetError::MissingFile`] naming a missing file, [`DatasetError::IsADirectory`]
    /// for a directory where a file is expected, [`DatasetError::NotADirectory`] when
    /// `dir` is a file, the parsers' errors (the limits' included:
    /// [`DatasetError::LineTooLong`], [`DatasetError::FileTooLarge`]),
    /// [`DatasetError::Image`] when the first image's size cannot be read and
    /// [`DatasetError::ImageTooLarge`] when it is over
    /// [`MAX_IMAGE_PIXELS`](crate::MAX_IMAGE_PIXELS).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let dir = dir.as_ref();
        crate::limits::check_dir(dir)?;
        let calib_path = dir.join("calib.txt");
        let calibration = parse_calibration(open(&calib_path)?, &calib_path)?;
        let poses_path = dir.join("poses.txt");
        let kitti_poses = parse_poses(open(&poses_path)?, &poses_path)?;
        let images: Vec<PathBuf> = (0..kitti_poses.len())
            .map(|k| dir.join("image_l").join(format!("{k:06}.png")))
            .collect();
        if let Some(dir) = images.iter().find(|p| p.is_dir()) {
            return Err(DatasetError::IsADirectory { path: dir.clone() });
        }
        if let Some(missing) = images.iter().find(|p| !p.is_file()) {
            return Err(DatasetError::MissingFile {
                path: missing.clone(),
            });
        }
        let Some(first) = images.first() else {
            return Err(DatasetError::Empty { file: poses_path });
        };
        let (width, height) = crate::limits::image_size(first)?;
        let world_poses: Vec<Transform3> = kitti_poses.iter().map(world_from_kitti).collect();
        Ok(Self {
            dir: dir.to_path_buf(),
            calibration,
            planar: world_poses.iter().map(planar_pose).collect(),
            kitti_poses,
            world_poses,
            images,
            image_size: ImageSize { width, height },
        })
    }

    /// The directory it was loaded from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The calibration.
    pub fn calibration(&self) -> &KittiCalibration {
        &self.calibration
    }

    /// Number of frames (poses, and images).
    pub fn len(&self) -> usize {
        self.kitti_poses.len()
    }

    /// Whether there is no frame (never, for a loaded sequence).
    pub fn is_empty(&self) -> bool {
        self.kitti_poses.is_empty()
    }

    /// The time of frame `k` \[s\]: k · [`KITTI_DT`].
    pub fn time(&self, k: usize) -> f64 {
        k as f64 * KITTI_DT
    }

    /// The poses as in `poses.txt`: camera 0 ← camera k (KITTI axes).
    pub fn kitti_poses(&self) -> &[Transform3] {
        &self.kitti_poses
    }

    /// The true 3-D camera poses in the project's world: world ← camera k
    /// ([`world_from_kitti`]).
    pub fn world_from_camera(&self) -> &[Transform3] {
        &self.world_poses
    }

    /// The planar robot poses ([`planar_pose`] of each world pose).
    pub fn planar_truth(&self) -> &[Pose2] {
        &self.planar
    }

    /// The left image of every frame.
    pub fn image_paths(&self) -> &[PathBuf] {
        &self.images
    }

    /// The first image's size (every frame's, checked when a frame is read).
    pub fn image_size(&self) -> ImageSize {
        self.image_size
    }

    /// The odometry input, made from the ground truth: [`truth_controls`] of the planar
    /// truth with [`KITTI_DT`] in `form`, with `noise` added from `seed`
    /// ([`add_odometry_noise`]). One control per frame; element 0 is zero.
    ///
    /// # Errors
    /// [`DatasetError::InvalidOption`] for an invalid `noise`.
    pub fn odometry(
        &self,
        form: KittiControlForm,
        noise: &KittiOdometryNoise,
        seed: u64,
    ) -> Result<Vec<Odometry>, DatasetError> {
        add_odometry_noise(&truth_controls(&self.planar, KITTI_DT, form), noise, seed)
    }

    /// The camera model ([`kitti_camera`] with P0's intrinsics and the image size).
    ///
    /// # Errors
    /// As [`kitti_camera`].
    pub fn camera(&self, options: &KittiCameraOptions) -> Result<PtzCamera, DatasetError> {
        kitti_camera(self.calibration.intrinsics(), self.image_size, options)
    }
}
