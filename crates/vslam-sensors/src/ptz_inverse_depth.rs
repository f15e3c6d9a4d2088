//! The pan–tilt camera over inverse-depth points in 3-D (Civera, Davison & Montiel, IEEE
//! T-RO 24(5), 2008): a landmark is m = (x₀, y₀, z₀, θ, φ, ρ), the camera centre c₀ it was
//! first seen from, the world azimuth θ and elevation φ of that ray, and the inverse depth
//! ρ along it, so that the point is
//!
//! p = c₀ + u(θ, φ) / ρ,  u = (cos φ cos θ, cos φ sin θ, sin φ).
//!
//! A point triangulated from rays a few degrees apart has a depth whose uncertainty is far
//! from Gaussian (it spreads towards infinity), and a Euclidean point linearized there is
//! biased; its inverse depth is nearly linear in the measurements, so a Gaussian in ρ
//! holds it. The projection is the Euclidean camera's ([`PtzCamera`]) of p, and every
//! Jacobian is the chain rule through p: ∂h/∂m = ∂h/∂p · ∂p/∂m with ∂p/∂c₀ = I,
//! ∂p/∂(θ, φ) = ∂u/∂(θ, φ) / ρ, ∂p/∂ρ = −u / ρ². The two-view initialization is the
//! Euclidean camera's triangulation, expressed from the first view: ρ = 1/‖p − c₀‖ and the
//! ray's angles, with the chain rule's Jacobians (the same function of the views, so the
//! new landmark's covariance is the first-order one in ρ rather than in depth).
//!
//! ```
//! use nalgebra::{Vector3, Vector6};
//! use vslam_geometry::{PanTilt, Pose2};
//! use vslam_sensors::{testing, ObservationModel, PtzCamera, PtzInverseDepth};
//!
//! let model = PtzInverseDepth::new(PtzCamera::default());
//! // A point 5 m ahead of a camera at (0, 0, 1) m, along the x axis.
//! let m = Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.2);
//! let (p, _) = model.landmark_point(&m).unwrap();
//! assert!((p - Vector3::new(5.0, 0.0, 1.0)).norm() < 1e-12);
//! let robot = Pose2::new(-1.0, 0.3, 0.1);
//! let worst = testing::check_observation_model(&model, &PanTilt::default(), &robot, &m, 1e-6)?;
//! assert!(worst < 1e-5);
//! # Ok::<(), vslam_sensors::SensorError>(())
//! ```

use nalgebra::{Matrix2, SMatrix, Vector2, Vector3, Vector6};
use vslam_geometry::{PanTilt, Pose2};

use crate::{
    Initialization, InverseModel, ObservationLinearization, ObservationModel, PtzCamera,
    SensorError, View,
};

/// A 3-D inverse-depth landmark (x₀, y₀, z₀, θ, φ, ρ).
pub type PtzInverseDepthLandmark = Vector6<f64>;

/// The pan–tilt camera ([`PtzCamera`]: the same intrinsics, mount, noise and checks) over
/// inverse-depth points.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PtzInverseDepth {
    /// The camera.
    pub camera: PtzCamera,
}

impl PtzInverseDepth {
    /// The camera `camera` over inverse-depth points.
    pub fn new(camera: PtzCamera) -> Self {
        Self { camera }
    }

    /// The camera centre in the world at `robot` with `setting`, and its Jacobian with
    /// respect to the robot pose (3×3).
    pub fn camera_centre(
        &self,
        setting: PanTilt,
        robot: &Pose2,
    ) -> (Vector3<f64>, SMatrix<f64, 3, 3>) {
        let c = self.camera.mount.robot_from_camera(setting).translation();
        let (s, co) = robot.theta.sin_cos();
        let centre = Vector3::new(
            robot.x + co * c.x - s * c.y,
            robot.y + s * c.x + co * c.y,
            c.z,
        );
        let mut d = SMatrix::<f64, 3, 3>::zeros();
        d[(0, 0)] = 1.0;
        d[(1, 1)] = 1.0;
        d[(0, 2)] = -s * c.x - co * c.y;
        d[(1, 2)] = co * c.x - s * c.y;
        (centre, d)
    }
}

/// The ray direction u(θ, φ) and its derivatives with respect to θ and φ.
fn direction(theta: f64, phi: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    (
        Vector3::new(cp * ct, cp * st, sp),
        Vector3::new(-cp * st, cp * ct, 0.0),
        Vector3::new(-sp * ct, -sp * st, cp),
    )
}

/// The point p(m) and ∂p/∂m; `BehindFirstView` unless ρ > 0, `NonFinite` on bad input.
fn point(m: &Vector6<f64>) -> Result<(Vector3<f64>, SMatrix<f64, 3, 6>), SensorError> {
    crate::error::finite_slice("inverse-depth landmark", m.as_slice())?;
    let rho = m[5];
    if !(rho > 0.0) {
        return Err(SensorError::BehindFirstView { inverse_depth: rho });
    }
    let (u, du_dtheta, du_dphi) = direction(m[3], m[4]);
    let p = Vector3::new(m[0], m[1], m[2]) + u / rho;
    let mut j = SMatrix::<f64, 3, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).fill_with_identity();
    j.set_column(3, &(du_dtheta / rho));
    j.set_column(4, &(du_dphi / rho));
    j.set_column(5, &(-u / (rho * rho)));
    Ok((p, j))
}

impl ObservationModel<2, 6> for PtzInverseDepth {
    type Setting = PanTilt;

    /// θ and φ.
    fn landmark_angles(&self) -> &[usize] {
        &[3, 4]
    }

    /// p = c₀ + u(θ, φ)/ρ; `None` unless ρ > 0.
    fn landmark_point(
        &self,
        landmark: &Vector6<f64>,
    ) -> Option<(Vector3<f64>, SMatrix<f64, 3, 6>)> {
        point(landmark).ok()
    }

    /// [`PtzCamera::validate`].
    fn validate(&self) -> Result<(), SensorError> {
        self.camera.validate()
    }

    fn linearize(
        &self,
        setting: &PanTilt,
        robot: &Pose2,
        landmark: &Vector6<f64>,
    ) -> Result<ObservationLinearization<2, 6>, SensorError> {
        let (p, dp) = point(landmark)?;
        let lin = self.camera.linearize(setting, robot, &p)?;
        Ok(ObservationLinearization {
            z: lin.z,
            d_robot: lin.d_robot,
            d_landmark: lin.d_landmark * dp,
        })
    }

    fn observe(
        &self,
        setting: &PanTilt,
        robot: &Pose2,
        landmark: &Vector6<f64>,
    ) -> Result<Vector2<f64>, SensorError> {
        let (p, _) = point(landmark)?;
        self.camera.observe(setting, robot, &p)
    }

    fn validate_setting(&self, setting: &PanTilt) -> Result<(), SensorError> {
        self.camera.validate_setting(setting)
    }

    fn validate_measurement(&self, z: &Vector2<f64>) -> Result<(), SensorError> {
        self.camera.validate_measurement(z)
    }

    fn noise(&self) -> Matrix2<f64> {
        self.camera.noise()
    }
}

impl InverseModel<2, 6> for PtzInverseDepth {
    const MIN_VIEWS: usize = 2;

    fn parallax(&self, views: &[View<PanTilt, 2>]) -> Option<f64> {
        self.camera.parallax(views)
    }

    /// The Euclidean camera's two-view triangulation p (with its checks), expressed from
    /// the first view's camera centre c₀: d = p − c₀, θ = atan2(d_y, d_x),
    /// φ = atan2(d_z, ‖d_xy‖), ρ = 1/‖d‖.
    fn initialize(&self, views: &[View<PanTilt, 2>]) -> Result<Initialization<2, 6>, SensorError> {
        let e = self.camera.initialize(views)?;
        let first = &views[0];
        let (c0, dc0) = self.camera_centre(first.setting, &first.pose);
        let d = e.landmark - c0;
        let (r2, h2) = (d.norm_squared(), d.x * d.x + d.y * d.y);
        let (r, h) = (r2.sqrt(), h2.sqrt());
        // A point on the vertical through c₀ has no azimuth (no camera looks straight up).
        if !(h > 0.0 && r > 0.0) {
            return Err(SensorError::IllConditioned {
                ratio: 0.0,
                min: f64::EPSILON,
            });
        }
        let landmark = Vector6::new(c0.x, c0.y, c0.z, d.y.atan2(d.x), d.z.atan2(h), 1.0 / r);
        // ∂(θ, φ, ρ)/∂d.
        let mut da = SMatrix::<f64, 3, 3>::zeros();
        da[(0, 0)] = -d.y / h2;
        da[(0, 1)] = d.x / h2;
        da[(1, 0)] = -d.x * d.z / (r2 * h);
        da[(1, 1)] = -d.y * d.z / (r2 * h);
        da[(1, 2)] = h / r2;
        for k in 0..3 {
            da[(2, k)] = -d[k] / (r2 * r);
        }
        // m = (c₀, a(p − c₀)): ∂m/∂x = [∂c₀/∂x; ∂a/∂d (∂p/∂x − ∂c₀/∂x)].
        let stack = |dc: SMatrix<f64, 3, 3>, dp: SMatrix<f64, 3, 3>| {
            let mut out = SMatrix::<f64, 6, 3>::zeros();
            out.fixed_view_mut::<3, 3>(0, 0).copy_from(&dc);
            out.fixed_view_mut::<3, 3>(3, 0)
                .copy_from(&(da * (dp - dc)));
            out
        };
        let zero = SMatrix::<f64, 3, 3>::zeros();
        let d_poses = vec![stack(dc0, e.d_poses[0]), stack(zero, e.d_poses[1])];
        let d_measurements = e
            .d_measurements
            .iter()
            .map(|dz| {
                let mut out = SMatrix::<f64, 6, 2>::zeros();
                out.fixed_view_mut::<3, 2>(3, 0).copy_from(&(da * dz));
                out
            })
            .collect();
        Ok(Initialization {
            landmark,
            d_poses,
            d_measurements,
        })
    }
}
