//! The pan–tilt–zoom camera on the robot (paper eq. 6–11) and its two-view inverse model
//! (eq. 12–15, with the system E·L = b derived from eq. 9 as the paper's print lost it).
//!
//! Chain world ← robot ← pan ← tilt ← camera (see [`vslam_geometry::MountOffsets`]);
//! M = camera_from_world (the paper's M_cg); p_c = M·[L; 1] = (X, Y, Z);
//! pinhole u = α_u X/Z + u0, v = α_v Y/Z + v0 (eq. 10). Pixel noise (eq. 11) is
//! (σ_u, σ_v) — noise, not the intrinsics the paper's print names.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Matrix4, SMatrix, Vector2, Vector3, Vector4};
use vslam_geometry::{MountOffsets, PanTilt, Pose2, Transform3};

use crate::error::{finite, finite_pose, finite_slice, positive};
use crate::{
    Initialization, InverseModel, ObservationLinearization, ObservationModel, SensorError, View,
    lsq,
};

/// Pinhole intrinsics in pixels (eq. 10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along u \[px\].
    pub alpha_u: f64,
    /// Focal length along v \[px\].
    pub alpha_v: f64,
    /// Principal point column \[px\].
    pub u0: f64,
    /// Principal point row \[px\].
    pub v0: f64,
}

impl Default for Intrinsics {
    fn default() -> Self {
        Self {
            alpha_u: 500.0,
            alpha_v: 480.0,
            u0: 320.0,
            v0: 240.0,
        }
    }
}

/// Image size in pixels; a pixel (u, v) is inside when 0 ≤ u ≤ width and 0 ≤ v ≤ height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageSize {
    /// Width \[px\].
    pub width: u32,
    /// Height \[px\].
    pub height: u32,
}

impl Default for ImageSize {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
        }
    }
}

/// Pixel noise standard deviations (σ_u, σ_v) (eq. 11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelNoise {
    /// σ_u \[px\].
    pub sigma_u: f64,
    /// σ_v \[px\].
    pub sigma_v: f64,
}

impl Default for PixelNoise {
    fn default() -> Self {
        Self {
            sigma_u: 1.0,
            sigma_v: 1.0,
        }
    }
}

/// Thresholds of the two-view triangulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangulationConfig {
    /// Minimum angle between the two viewing rays \[rad\].
    pub min_parallax_rad: f64,
    /// Minimum σ_min/σ_max of the stacked system E.
    pub min_condition: f64,
}

impl Default for TriangulationConfig {
    fn default() -> Self {
        Self {
            min_parallax_rad: 0.5f64.to_radians(),
            min_condition: 1e-6,
        }
    }
}

/// The PTZ camera model: mount, intrinsics, image size, pixel noise, minimum depth and
/// triangulation thresholds. Pan and tilt are the [`ObservationModel::Setting`].
///
/// ```
/// use vslam_sensors::{PtzCamera, ObservationModel};
/// use vslam_geometry::{PanTilt, Pose2};
/// use nalgebra::Vector3;
/// let cam = PtzCamera::default();
/// // At pan = tilt = 0 a point straight ahead of the camera centre lands on (u0, v0).
/// let centre = cam.mount.world_from_camera(&Pose2::identity(), PanTilt::default()).translation();
/// let z = cam.observe(&PanTilt::default(), &Pose2::identity(), &(centre + Vector3::new(4.0, 0.0, 0.0))).unwrap();
/// assert!((z[0] - 320.0).abs() < 1e-9 && (z[1] - 240.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PtzCamera {
    /// Mount offsets of the pan–tilt unit and camera.
    pub mount: MountOffsets,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Image size.
    pub image: ImageSize,
    /// Pixel noise.
    pub noise: PixelNoise,
    /// Points nearer than this depth \[m\] are "behind the camera".
    pub min_depth: f64,
    /// Triangulation thresholds.
    pub triangulation: TriangulationConfig,
}

impl Default for PtzCamera {
    fn default() -> Self {
        Self {
            mount: MountOffsets::default(),
            intrinsics: Intrinsics::default(),
            image: ImageSize::default(),
            noise: PixelNoise::default(),
            min_depth: 0.05,
            triangulation: TriangulationConfig::default(),
        }
    }
}

/// A projection with everything a caller may want: the pixel, the point in the camera
/// frame, and the Jacobians of the pixel w.r.t. robot pose, landmark, pan and tilt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Pixel (u, v).
    pub pixel: Vector2<f64>,
    /// The point in the camera frame (X, Y, Z).
    pub point_in_camera: Vector3<f64>,
    /// ∂(u, v)/∂(x, y, θ).
    pub d_robot: SMatrix<f64, 2, 3>,
    /// ∂(u, v)/∂L.
    pub d_landmark: Matrix2x3,
    /// ∂(u, v)/∂(pan, tilt).
    pub d_pan_tilt: Matrix2<f64>,
}

/// 2×3 matrix alias.
pub type Matrix2x3 = SMatrix<f64, 2, 3>;

/// d/dφ of the rotation about z by φ.
fn d_rot_z(phi: f64) -> Matrix3<f64> {
    let (s, c) = phi.sin_cos();
    Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)
}

/// d/dφ of the rotation about y by φ.
fn d_rot_y(phi: f64) -> Matrix3<f64> {
    let (s, c) = phi.sin_cos();
    Matrix3::new(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
}

/// The derivative of the inverse transform [Rᵀ, −Rᵀt] given dR (t constant), as a 4×4
/// matrix with a zero last row.
fn d_inverse(d_rot: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix4<f64> {
    let drt = d_rot.transpose();
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&drt);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-(drt * t)));
    m
}

impl PtzCamera {
    /// Checks every parameter: finite offsets, positive focal lengths, non-empty image,
    /// positive noise (the filter's measurement covariance must be positive definite),
    /// positive minimum depth, sensible thresholds.
    pub fn validate(&self) -> Result<(), SensorError> {
        self.mount.validate()?;
        let i = &self.intrinsics;
        positive("alpha_u", i.alpha_u)?;
        positive("alpha_v", i.alpha_v)?;
        finite("u0", i.u0)?;
        finite("v0", i.v0)?;
        if self.image.width == 0 || self.image.height == 0 {
            return Err(SensorError::InvalidParameter {
                name: "image size",
                value: f64::from(self.image.width.min(self.image.height)),
                reason: "must be > 0",
            });
        }
        positive("sigma_u", self.noise.sigma_u)?;
        positive("sigma_v", self.noise.sigma_v)?;
        positive("min_depth", self.min_depth)?;
        Ok(())
    }

    /// M = camera_from_world at this pose and pan/tilt (eq. 9).
    pub fn camera_from_world(&self, pan_tilt: PanTilt, robot: &Pose2) -> Transform3 {
        self.mount.camera_from_world(robot, pan_tilt)
    }

    /// ∂M/∂(x, y, θ): camera_from_robot · ∂(robot_from_world)/∂pose_k.
    fn d_camera_from_world_d_pose(&self, pan_tilt: PanTilt, robot: &Pose2) -> [Matrix4<f64>; 3] {
        let c = self.mount.robot_from_camera(pan_tilt).inverse();
        let c = c.matrix();
        let rot = vslam_geometry::rot_z(robot.theta);
        let t = Vector3::new(robot.x, robot.y, 0.0);
        let rt = rot.transpose();
        let mut dx = Matrix4::zeros();
        dx.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&(-(rt * Vector3::x())));
        let mut dy = Matrix4::zeros();
        dy.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&(-(rt * Vector3::y())));
        let dth = d_inverse(&d_rot_z(robot.theta), &t);
        [c * dx, c * dy, c * dth]
    }

    /// ∂M/∂pan and ∂M/∂tilt.
    fn d_camera_from_world_d_pan_tilt(
        &self,
        pan_tilt: PanTilt,
        robot: &Pose2,
    ) -> [Matrix4<f64>; 2] {
        let m = &self.mount;
        let camera_from_tilt = *m.tilt_from_camera().inverse().matrix();
        let tilt_from_pan = *m.pan_from_tilt(pan_tilt.tilt).inverse().matrix();
        let pan_from_robot = *m.robot_from_pan(pan_tilt.pan).inverse().matrix();
        let robot_from_world = *robot.to_transform3().inverse().matrix();
        // robot_from_pan has rotation R_z(−pan): d/dpan = −R_z'(−pan).
        let d_pan_from_robot = d_inverse(
            &(-d_rot_z(-pan_tilt.pan)),
            &Vector3::new(m.x_pr, 0.0, m.z_pr),
        );
        let d_tilt_from_pan = d_inverse(
            &(-d_rot_y(-pan_tilt.tilt)),
            &Vector3::new(m.x_tp, 0.0, m.z_tp),
        );
        [
            camera_from_tilt * tilt_from_pan * d_pan_from_robot * robot_from_world,
            camera_from_tilt * d_tilt_from_pan * pan_from_robot * robot_from_world,
        ]
    }

    fn check_inputs(
        pan_tilt: &PanTilt,
        robot: &Pose2,
        landmark: &Vector3<f64>,
    ) -> Result<(), SensorError> {
        finite_pose(robot)?;
        finite("pan", pan_tilt.pan)?;
        finite("tilt", pan_tilt.tilt)?;
        finite_slice("landmark", landmark.as_slice())
    }

    /// Projects a landmark with all Jacobians; errors on non-finite input or a point
    /// behind the camera (depth < `min_depth`). Does not check the image bounds
    /// (see [`PtzCamera::project`]).
    pub fn project_with_jacobians(
        &self,
        pan_tilt: PanTilt,
        robot: &Pose2,
        landmark: &Vector3<f64>,
    ) -> Result<Projection, SensorError> {
        Self::check_inputs(&pan_tilt, robot, landmark)?;
        let m = self.camera_from_world(pan_tilt, robot);
        let p = m.transform_point(landmark);
        // (A point at or behind the optical centre is refused even with a `min_depth` ≤ 0.)
        if !(p.z > 0.0 && p.z >= self.min_depth) {
            return Err(SensorError::BehindCamera {
                depth: p.z,
                min_depth: self.min_depth,
            });
        }
        let k = &self.intrinsics;
        let (x, y, z) = (p.x, p.y, p.z);
        let pixel = Vector2::new(k.alpha_u * x / z + k.u0, k.alpha_v * y / z + k.v0);
        let d_pix_d_p = Matrix2x3::new(
            k.alpha_u / z,
            0.0,
            -k.alpha_u * x / (z * z),
            0.0,
            k.alpha_v / z,
            -k.alpha_v * y / (z * z),
        );
        let lh = Vector4::new(landmark.x, landmark.y, landmark.z, 1.0);
        let mut d_p_d_robot = Matrix3::zeros();
        for (col, dm) in self
            .d_camera_from_world_d_pose(pan_tilt, robot)
            .iter()
            .enumerate()
        {
            d_p_d_robot.set_column(col, &(dm * lh).xyz());
        }
        let mut d_p_d_pt = SMatrix::<f64, 3, 2>::zeros();
        for (col, dm) in self
            .d_camera_from_world_d_pan_tilt(pan_tilt, robot)
            .iter()
            .enumerate()
        {
            d_p_d_pt.set_column(col, &(dm * lh).xyz());
        }
        Ok(Projection {
            pixel,
            point_in_camera: p,
            d_robot: d_pix_d_p * d_p_d_robot,
            d_landmark: d_pix_d_p * m.rotation(),
            d_pan_tilt: d_pix_d_p * d_p_d_pt,
        })
    }

    /// The pixel of a landmark, with the image bounds enforced.
    pub fn project(
        &self,
        pan_tilt: PanTilt,
        robot: &Pose2,
        landmark: &Vector3<f64>,
    ) -> Result<Vector2<f64>, SensorError> {
        let p = self.project_with_jacobians(pan_tilt, robot, landmark)?;
        self.check_in_image(&p.pixel)?;
        Ok(p.pixel)
    }

    /// `Err(OutsideImage)` unless 0 ≤ u ≤ width and 0 ≤ v ≤ height.
    pub fn check_in_image(&self, pixel: &Vector2<f64>) -> Result<(), SensorError> {
        let (w, h) = (f64::from(self.image.width), f64::from(self.image.height));
        if (0.0..=w).contains(&pixel.x) && (0.0..=h).contains(&pixel.y) {
            Ok(())
        } else {
            Err(SensorError::OutsideImage {
                u: pixel.x,
                v: pixel.y,
                width: self.image.width,
                height: self.image.height,
            })
        }
    }

    /// Where a point at infinite depth seen at `pixel` with the pan–tilt `before` is seen
    /// after the robot turned by `turn` \[rad\] and the pan–tilt moved to `now` (the
    /// rotation-only prediction of a feature's motion in the image, which a tracker widens
    /// by its search radius for the parallax); `None` if it is then behind the camera.
    ///
    /// ```
    /// use vslam_sensors::PtzCamera;
    /// use vslam_geometry::PanTilt;
    /// use nalgebra::Vector2;
    /// let cam = PtzCamera::default();
    /// let z = Vector2::new(100.0, 200.0);
    /// // The robot turns left by 0.1 rad and the pan turns the camera back by as much
    /// // (the mount's pan rotates by −pan about z): nothing moves.
    /// let now = PanTilt { pan: 0.1, tilt: 0.0 };
    /// let back = cam.rotated_pixel(PanTilt::default(), now, 0.1, &z).unwrap();
    /// assert!((back - z).norm() < 1e-9);
    /// // The turn alone moves the point to the right in the image (u grows).
    /// let moved = cam.rotated_pixel(PanTilt::default(), PanTilt::default(), 0.1, &z).unwrap();
    /// assert!(moved.x > z.x + 40.0);
    /// ```
    pub fn rotated_pixel(
        &self,
        before: PanTilt,
        now: PanTilt,
        turn: f64,
        pixel: &Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let k = &self.intrinsics;
        let d = self.pixel_ray(pixel);
        let w = self
            .mount
            .world_from_camera(&Pose2::identity(), before)
            .rotation()
            * d;
        let c = self
            .mount
            .world_from_camera(&Pose2::new(0.0, 0.0, turn), now)
            .rotation()
            .transpose()
            * w;
        (c.z > 1e-9 && c.iter().all(|v| v.is_finite()))
            .then(|| Vector2::new(k.alpha_u * c.x / c.z + k.u0, k.alpha_v * c.y / c.z + k.v0))
    }

    /// The viewing ray of a pixel in the camera frame, scaled to unit depth:
    /// ((u − u0)/α_u, (v − v0)/α_v, 1).
    pub(crate) fn pixel_ray(&self, pixel: &Vector2<f64>) -> Vector3<f64> {
        let k = &self.intrinsics;
        Vector3::new(
            (pixel.x - k.u0) / k.alpha_u,
            (pixel.y - k.v0) / k.alpha_v,
            1.0,
        )
    }

    /// The unit viewing ray of a pixel in the world frame.
    pub fn ray_in_world(
        &self,
        pan_tilt: PanTilt,
        robot: &Pose2,
        pixel: &Vector2<f64>,
    ) -> Vector3<f64> {
        let d = self.pixel_ray(pixel);
        self.mount
            .world_from_camera(robot, pan_tilt)
            .transform_vector(&d)
            .normalize()
    }

    /// The two rows of E and b one view contributes, and their derivatives w.r.t.
    /// (x, y, θ, u, v) of that view: rows (a·M3[0..3] − M1[0..3]) · L = M1[3] − a·M3[3]
    /// with a = (u − u0)/α_u, and the same with M2, v, v0, α_v.
    #[allow(clippy::type_complexity)]
    fn view_rows(
        &self,
        view: &View<PanTilt, 2>,
    ) -> (
        SMatrix<f64, 2, 3>,
        Vector2<f64>,
        [(SMatrix<f64, 2, 3>, Vector2<f64>); 5],
    ) {
        let k = &self.intrinsics;
        let m = *self.camera_from_world(view.setting, &view.pose).matrix();
        let dm = self.d_camera_from_world_d_pose(view.setting, &view.pose);
        let a = [
            (view.z[0] - k.u0) / k.alpha_u,
            (view.z[1] - k.v0) / k.alpha_v,
        ];
        let alpha = [k.alpha_u, k.alpha_v];
        let rows = |m: &Matrix4<f64>, a: &[f64; 2]| {
            let mut e = SMatrix::<f64, 2, 3>::zeros();
            let mut b = Vector2::zeros();
            for r in 0..2 {
                for c in 0..3 {
                    e[(r, c)] = a[r] * m[(2, c)] - m[(r, c)];
                }
                b[r] = m[(r, 3)] - a[r] * m[(2, 3)];
            }
            (e, b)
        };
        let (e, b) = rows(&m, &a);
        let mut d = [(SMatrix::<f64, 2, 3>::zeros(), Vector2::zeros()); 5];
        for (kk, dmk) in dm.iter().enumerate() {
            d[kk] = rows(dmk, &a);
        }
        // ∂/∂u and ∂/∂v: only row r depends on a_r, with ∂a_r = 1/α_r.
        for r in 0..2 {
            let (mut de, mut db) = (SMatrix::<f64, 2, 3>::zeros(), Vector2::zeros());
            for c in 0..3 {
                de[(r, c)] = m[(2, c)] / alpha[r];
            }
            db[r] = -m[(2, 3)] / alpha[r];
            d[3 + r] = (de, db);
        }
        (e, b, d)
    }
}

impl ObservationModel<2, 3> for PtzCamera {
    type Setting = PanTilt;

    /// The landmark itself.
    fn landmark_point(&self, l: &Vector3<f64>) -> Option<(Vector3<f64>, nalgebra::Matrix3<f64>)> {
        Some((*l, nalgebra::Matrix3::identity()))
    }

    /// [`PtzCamera::validate`].
    fn validate(&self) -> Result<(), SensorError> {
        PtzCamera::validate(self)
    }

    fn linearize(
        &self,
        setting: &PanTilt,
        robot: &Pose2,
        landmark: &Vector3<f64>,
    ) -> Result<ObservationLinearization<2, 3>, SensorError> {
        let p = self.project_with_jacobians(*setting, robot, landmark)?;
        Ok(ObservationLinearization {
            z: p.pixel,
            d_robot: p.d_robot,
            d_landmark: p.d_landmark,
        })
    }

    fn observe(
        &self,
        setting: &PanTilt,
        robot: &Pose2,
        landmark: &Vector3<f64>,
    ) -> Result<Vector2<f64>, SensorError> {
        self.project(*setting, robot, landmark)
    }

    fn validate_setting(&self, setting: &PanTilt) -> Result<(), SensorError> {
        finite("pan", setting.pan)?;
        finite("tilt", setting.tilt)?;
        Ok(())
    }

    fn validate_measurement(&self, z: &Vector2<f64>) -> Result<(), SensorError> {
        finite("pixel u", z[0])?;
        finite("pixel v", z[1])?;
        Ok(())
    }

    fn noise(&self) -> Matrix2<f64> {
        Matrix2::new(
            self.noise.sigma_u.powi(2),
            0.0,
            0.0,
            self.noise.sigma_v.powi(2),
        )
    }
}

impl InverseModel<2, 3> for PtzCamera {
    const MIN_VIEWS: usize = 2;

    fn parallax(&self, views: &[View<PanTilt, 2>]) -> Option<f64> {
        let [a, b] = views else { return None };
        let ra = self.ray_in_world(a.setting, &a.pose, &a.z);
        let rb = self.ray_in_world(b.setting, &b.pose, &b.z);
        Some(ra.dot(&rb).clamp(-1.0, 1.0).acos())
    }

    /// Two-view least-squares triangulation (eq. 12–14 as derived in DESIGN.md §3), with
    /// ∂L/∂pose_i and ∂L/∂(u_i, v_i) (eq. 15) from the exact derivative of the LS solution.
    fn initialize(&self, views: &[View<PanTilt, 2>]) -> Result<Initialization<2, 3>, SensorError> {
        if views.len() != 2 {
            return Err(SensorError::NotEnoughViews {
                needed: 2,
                got: views.len(),
            });
        }
        for v in views {
            finite_pose(&v.pose)?;
            v.setting.validate()?;
            finite_slice("pixel", v.z.as_slice())?;
        }
        let parallax = self.parallax(views).unwrap_or(0.0);
        if !(parallax >= self.triangulation.min_parallax_rad) {
            return Err(SensorError::InsufficientParallax {
                parallax_rad: parallax,
                min_rad: self.triangulation.min_parallax_rad,
            });
        }
        let mut e = DMatrix::zeros(4, 3);
        let mut b = DVector::zeros(4);
        // Parameters: (x1, y1, θ1, x2, y2, θ2, u1, v1, u2, v2).
        let mut de = vec![DMatrix::zeros(4, 3); 10];
        let mut db = vec![DVector::zeros(4); 10];
        for (i, v) in views.iter().enumerate() {
            let (ei, bi, di) = self.view_rows(v);
            e.view_mut((2 * i, 0), (2, 3)).copy_from(&ei);
            b.rows_mut(2 * i, 2).copy_from(&bi);
            for (k, (dek, dbk)) in di.iter().enumerate() {
                let param = if k < 3 {
                    3 * i + k
                } else {
                    6 + 2 * i + (k - 3)
                };
                de[param].view_mut((2 * i, 0), (2, 3)).copy_from(dek);
                db[param].rows_mut(2 * i, 2).copy_from(dbk);
            }
        }
        let sol = lsq::solve(&e, &b, &de, &db, self.triangulation.min_condition)?;
        let landmark = Vector3::new(sol.x[0], sol.x[1], sol.x[2]);
        for (i, v) in views.iter().enumerate() {
            let depth = self
                .camera_from_world(v.setting, &v.pose)
                .transform_point(&landmark)
                .z;
            if !(depth > 0.0 && depth >= self.min_depth) {
                return Err(SensorError::TriangulatedBehind { view: i, depth });
            }
        }
        let block = |c0: usize, nc: usize| -> DMatrix<f64> { sol.dx.columns(c0, nc).into_owned() };
        let to3x3 = |m: DMatrix<f64>| SMatrix::<f64, 3, 3>::from_column_slice(m.as_slice());
        let to3x2 = |m: DMatrix<f64>| SMatrix::<f64, 3, 2>::from_column_slice(m.as_slice());
        Ok(Initialization {
            landmark,
            d_poses: vec![to3x3(block(0, 3)), to3x3(block(3, 3))],
            d_measurements: vec![to3x2(block(6, 2)), to3x2(block(8, 2))],
        })
    }
}
