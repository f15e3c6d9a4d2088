//! Bearing-only sensors with inverse-depth landmarks (Civera, Davison & Montiel, IEEE
//! T-RO 2008, in the plane), with two ways in: [`InverseDepthBearing`] enters a landmark
//! at its first sighting, its depth from a prior, and every later sighting refines it;
//! [`TwoViewInverseDepth`] waits, like the Euclidean [`BearingOnly`](crate::BearingOnly),
//! for a second view with enough parallax, and takes the depth from the two rays. Both
//! observe the same way.
//!
//! A landmark is m = (x₀, y₀, φ, ρ): the robot position (x₀, y₀) it was first seen from,
//! the world direction φ of that ray, and the inverse depth ρ along it, so the point is
//! p = (x₀, y₀) + (cos φ, sin φ) / ρ. The bearing from a robot pose (x, y, θ) is
//!
//! b = wrap(atan2(ρ (y₀ − y) + sin φ, ρ (x₀ − x) + cos φ) − θ),
//!
//! which is the direction of ρ (p − robot) and stays smooth as ρ → 0 (a point at
//! infinity). A single bearing fixes (x₀, y₀, φ); in the one-view model ρ starts from a
//! prior ρ₀ ± σ_ρ wide enough to hold every depth the sensor can see. A second view fixes
//! ρ too, and ρ is nearly linear in the two bearings, so the two-view model needs far less
//! parallax than a Euclidean triangulation.

use nalgebra::{SMatrix, SVector, Vector1, Vector2};
use vslam_geometry::{Pose2, wrap_angle};

use crate::error::{finite_pose, finite_slice, non_negative, positive};
use crate::planar::{
    bearing_noise, bearing_residual, check_bearing_pair, in_fov, ray_parallax, validate_bearing,
};
use crate::{
    Initialization, InverseModel, ObservationLinearization, ObservationModel, PlanarFov,
    SensorError, View,
};

/// An inverse-depth landmark (x₀, y₀, φ, ρ).
pub type InverseDepthLandmark = SVector<f64, 4>;

/// Bearing-only sensor over inverse-depth landmarks: z = b with noise σ_b²,
/// initialized from one view.
///
/// ```
/// use vslam_sensors::{InverseDepthBearing, InverseModel, ObservationModel, View};
/// use vslam_geometry::Pose2;
/// use nalgebra::{Vector2, Vector4};
/// let s = InverseDepthBearing::new(0.01, 0.4, 0.3); // σ_b, ρ₀, σ_ρ
/// let robot = Pose2::new(1.0, 0.0, 0.3);
/// // The point (3, 2), seen from (1, 0) at depth √8, as an inverse-depth landmark:
/// let phi = 1f64.atan2(1.0);
/// let m = Vector4::new(1.0, 0.0, phi, 1.0 / 8f64.sqrt());
/// let (p, _) = InverseDepthBearing::point(&m).unwrap();
/// assert!((p - Vector2::new(3.0, 2.0)).norm() < 1e-12);
/// // A first sighting fixes the ray; the depth starts at the prior.
/// let z = s.observe(&(), &robot, &m).unwrap();
/// let init = s.initialize(&[View { pose: robot, setting: (), z }]).unwrap();
/// assert!((init.landmark[2] - phi).abs() < 1e-12);
/// assert_eq!(init.landmark[3], 0.4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseDepthBearing {
    /// σ_b \[rad\].
    pub sigma_bearing: f64,
    /// Prior inverse depth ρ₀ of a new landmark \[1/m\].
    pub rho_prior: f64,
    /// Prior σ of the inverse depth \[1/m\].
    pub sigma_rho: f64,
    /// Field of view (the range limits apply to simulated observations only).
    pub fov: PlanarFov,
}

impl InverseDepthBearing {
    /// A sensor with the given bearing noise and inverse-depth prior ρ₀ ± σ_ρ, unlimited
    /// field of view.
    pub fn new(sigma_bearing: f64, rho_prior: f64, sigma_rho: f64) -> Self {
        Self {
            sigma_bearing,
            rho_prior,
            sigma_rho,
            fov: PlanarFov::default(),
        }
    }

    /// The Euclidean point of an inverse-depth landmark, with its 2×4 Jacobian (to carry
    /// a covariance over: Σ_p = J Σ_m Jᵀ).
    ///
    /// # Errors
    /// [`SensorError::NonFinite`] on non-finite input, and [`SensorError::BehindFirstView`]
    /// when ρ ≤ 0: the point is at infinity or behind its first view, and has no
    /// Euclidean position.
    pub fn point(
        m: &InverseDepthLandmark,
    ) -> Result<(Vector2<f64>, SMatrix<f64, 2, 4>), SensorError> {
        finite_slice("inverse-depth landmark", m.as_slice())?;
        let (x0, y0, phi, rho) = (m[0], m[1], m[2], m[3]);
        if !(rho > 0.0) {
            return Err(SensorError::BehindFirstView { inverse_depth: rho });
        }
        let (s, c) = phi.sin_cos();
        let d = 1.0 / rho;
        let p = Vector2::new(x0 + c * d, y0 + s * d);
        #[rustfmt::skip]
        let j = SMatrix::<f64, 2, 4>::new(
            1.0, 0.0, -s * d, -c * d * d,
            0.0, 1.0,  c * d, -s * d * d,
        );
        Ok((p, j))
    }
}

/// The Euclidean point of an inverse-depth landmark in 3-D (z = 0) with its 3×4 Jacobian.
fn point_3d(m: &InverseDepthLandmark) -> Option<(nalgebra::Vector3<f64>, SMatrix<f64, 3, 4>)> {
    let (p, j) = InverseDepthBearing::point(m).ok()?;
    let mut j3 = SMatrix::<f64, 3, 4>::zeros();
    j3.fixed_view_mut::<2, 4>(0, 0).copy_from(&j);
    Some((nalgebra::Vector3::new(p.x, p.y, 0.0), j3))
}

/// The unnormalized direction (u, w) = ρ (p − robot) and its squared norm.
fn direction(robot: &Pose2, m: &InverseDepthLandmark) -> Result<(f64, f64, f64), SensorError> {
    finite_pose(robot)?;
    finite_slice("inverse-depth landmark", m.as_slice())?;
    let (s, c) = m[2].sin_cos();
    let u = m[3] * (m[0] - robot.x) + c;
    let w = m[3] * (m[1] - robot.y) + s;
    let q = u * u + w * w;
    if !(q > 1e-18) {
        // |(cos φ, sin φ)| = 1, so the direction only vanishes for ρ ≠ 0, where
        // |p − robot| = √q / |ρ|.
        return Err(SensorError::ZeroRange {
            range: q.sqrt() / m[3].abs(),
        });
    }
    Ok((u, w, q))
}

/// The bearing of an inverse-depth landmark and its Jacobians (both inverse-depth models).
fn linearize_bearing(
    robot: &Pose2,
    m: &InverseDepthLandmark,
) -> Result<ObservationLinearization<1, 4>, SensorError> {
    let (u, w, q) = direction(robot, m)?;
    let (s, c) = m[2].sin_cos();
    let rho = m[3];
    let (dx0, dy0) = (m[0] - robot.x, m[1] - robot.y);
    Ok(ObservationLinearization {
        z: Vector1::new(wrap_angle(w.atan2(u) - robot.theta)),
        d_robot: SMatrix::<f64, 1, 3>::new(w * rho / q, -u * rho / q, -1.0),
        d_landmark: SMatrix::<f64, 1, 4>::new(
            -w * rho / q,
            u * rho / q,
            (u * c + w * s) / q,
            (u * dy0 - w * dx0) / q,
        ),
    })
}

/// The bearing with the field of view enforced (both inverse-depth models); ρ ≤ 0 is at
/// infinite range.
fn observe_bearing(
    fov: &PlanarFov,
    robot: &Pose2,
    m: &InverseDepthLandmark,
) -> Result<Vector1<f64>, SensorError> {
    let z = linearize_bearing(robot, m)?.z;
    let range = match InverseDepthBearing::point(m) {
        Ok((p, _)) => ((p.x - robot.x).powi(2) + (p.y - robot.y).powi(2)).sqrt(),
        Err(_) => f64::INFINITY,
    };
    in_fov(fov, range, z[0])?;
    Ok(z)
}

impl ObservationModel<1, 4> for InverseDepthBearing {
    type Setting = ();

    /// φ, the direction of the first view's ray.
    fn landmark_angles(&self) -> &[usize] {
        &[2]
    }

    /// The point on the ray at depth 1/ρ, with z = 0 (none for ρ ≤ 0): see
    /// [`InverseDepthBearing::point`].
    fn landmark_point(
        &self,
        m: &InverseDepthLandmark,
    ) -> Option<(nalgebra::Vector3<f64>, SMatrix<f64, 3, 4>)> {
        point_3d(m)
    }

    /// σ_bearing and σ_ρ finite and > 0, ρ₀ finite and > 0, a valid field of view.
    fn validate(&self) -> Result<(), SensorError> {
        positive("sigma_bearing", self.sigma_bearing)?;
        positive("rho_prior", self.rho_prior)?;
        positive("sigma_rho", self.sigma_rho)?;
        self.fov.validate()
    }

    /// Defined for every ρ (the formula is smooth through ρ = 0); errors only when the
    /// direction vanishes (the robot at the point) or on non-finite input.
    fn linearize(
        &self,
        _: &(),
        robot: &Pose2,
        m: &InverseDepthLandmark,
    ) -> Result<ObservationLinearization<1, 4>, SensorError> {
        linearize_bearing(robot, m)
    }

    /// The bearing, with the field of view enforced; a landmark with ρ ≤ 0 (at infinity or
    /// behind its first view) is at infinite range.
    fn observe(
        &self,
        _: &(),
        robot: &Pose2,
        m: &InverseDepthLandmark,
    ) -> Result<Vector1<f64>, SensorError> {
        observe_bearing(&self.fov, robot, m)
    }

    fn noise(&self) -> SMatrix<f64, 1, 1> {
        bearing_noise(self.sigma_bearing)
    }

    fn residual(&self, a: &Vector1<f64>, b: &Vector1<f64>) -> Vector1<f64> {
        bearing_residual(a, b)
    }

    fn validate_measurement(&self, z: &Vector1<f64>) -> Result<(), SensorError> {
        validate_bearing(z)
    }
}

impl InverseModel<1, 4> for InverseDepthBearing {
    const MIN_VIEWS: usize = 1;

    fn parallax(&self, _views: &[View<(), 1>]) -> Option<f64> {
        None
    }

    /// m = (x, y, θ + b, ρ₀) from the last view (earlier ones get zero Jacobians, as for
    /// [`RangeBearing`](crate::RangeBearing)). φ is not wrapped, so that m is smooth in
    /// the view; the observation model only uses sin φ and cos φ.
    fn initialize(&self, views: &[View<(), 1>]) -> Result<Initialization<1, 4>, SensorError> {
        let Some(v) = views.last() else {
            return Err(SensorError::NotEnoughViews { needed: 1, got: 0 });
        };
        finite_pose(&v.pose)?;
        self.validate_measurement(&v.z)?;
        #[rustfmt::skip]
        let d_pose = SMatrix::<f64, 4, 3>::new(
            1.0, 0.0, 0.0,
            0.0, 1.0, 0.0,
            0.0, 0.0, 1.0,
            0.0, 0.0, 0.0,
        );
        let n = views.len();
        let mut d_poses = vec![SMatrix::<f64, 4, 3>::zeros(); n];
        let mut d_measurements = vec![SMatrix::<f64, 4, 1>::zeros(); n];
        d_poses[n - 1] = d_pose;
        d_measurements[n - 1] = SMatrix::<f64, 4, 1>::new(0.0, 0.0, 1.0, 0.0);
        Ok(Initialization {
            landmark: SVector::<f64, 4>::new(
                v.pose.x,
                v.pose.y,
                v.pose.theta + v.z[0],
                self.rho_prior,
            ),
            d_poses,
            d_measurements,
        })
    }

    /// diag(0, 0, 0, σ_ρ²): the depth no single bearing holds.
    fn prior_covariance(&self) -> SMatrix<f64, 4, 4> {
        let mut p = SMatrix::<f64, 4, 4>::zeros();
        p[(3, 3)] = self.sigma_rho.powi(2);
        p
    }
}

/// Bearing-only sensor over inverse-depth landmarks, initialized from **two views**
/// (delayed, like [`BearingOnly`](crate::BearingOnly)): z = b with noise σ_b².
///
/// The landmark is anchored at the first view: (x₀, y₀) is its position, φ = θ₁ + b₁ its
/// ray, and ρ the inverse of the depth along that ray where the second view's ray crosses
/// it. With cᵢ the view positions and uᵢ = (cos φᵢ, sin φᵢ),
///
/// ρ = (u₁ × u₂) / ((c₂ − c₁) × u₂) = sin(φ₂ − φ₁) / ((x₂ − x₁) sin φ₂ − (y₂ − y₁) cos φ₂),
///
/// which is nearly linear in the bearings when the parallax is small. So the pair needs
/// far less parallax than a Euclidean triangulation before its Gaussian is a fair
/// description: the depth may be poorly known, its inverse is not badly linearized.
/// The observation model is [`InverseDepthBearing`]'s.
///
/// ```
/// use vslam_sensors::{InverseDepthBearing, InverseModel, ObservationModel, TwoViewInverseDepth, View};
/// use vslam_geometry::Pose2;
/// use nalgebra::{Vector2, Vector4};
/// let s = TwoViewInverseDepth::new(0.01);
/// // The point (4, 3) seen from (0, 0) and from (2, 0):
/// let m = Vector4::new(0.0, 0.0, 3f64.atan2(4.0), 0.2);
/// let views: Vec<View<(), 1>> = [Pose2::new(0.0, 0.0, 0.1), Pose2::new(2.0, 0.0, 0.4)]
///     .iter()
///     .map(|&pose| View { pose, setting: (), z: s.observe(&(), &pose, &m).unwrap() })
///     .collect();
/// let init = s.initialize(&views).unwrap();
/// let (p, _) = InverseDepthBearing::point(&init.landmark).unwrap();
/// assert!((p - Vector2::new(4.0, 3.0)).norm() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoViewInverseDepth {
    /// σ_b \[rad\].
    pub sigma_bearing: f64,
    /// Field of view (the range limits apply to simulated observations only).
    pub fov: PlanarFov,
    /// The smallest parallax \[rad\] [`InverseModel::initialize`] accepts (the map manager's
    /// own threshold decides when to try).
    pub min_parallax_rad: f64,
    /// The smallest depth \[m\] along either view's ray; a crossing nearer than this (or
    /// behind or at a view) is refused.
    pub min_range: f64,
}

impl TwoViewInverseDepth {
    /// A sensor with the given bearing noise, unlimited field of view, 0.5° minimum
    /// parallax and 0.05 m minimum depth.
    pub fn new(sigma_bearing: f64) -> Self {
        Self {
            sigma_bearing,
            fov: PlanarFov::default(),
            min_parallax_rad: 0.5f64.to_radians(),
            min_range: 0.05,
        }
    }
}

impl ObservationModel<1, 4> for TwoViewInverseDepth {
    type Setting = ();

    /// φ, the direction of the first view's ray.
    fn landmark_angles(&self) -> &[usize] {
        &[2]
    }

    /// The point on the ray at depth 1/ρ, with z = 0 (none for ρ ≤ 0): see
    /// [`InverseDepthBearing::point`].
    fn landmark_point(
        &self,
        m: &InverseDepthLandmark,
    ) -> Option<(nalgebra::Vector3<f64>, SMatrix<f64, 3, 4>)> {
        point_3d(m)
    }

    /// σ_bearing finite and > 0, the thresholds finite and ≥ 0, a valid field of view.
    fn validate(&self) -> Result<(), SensorError> {
        positive("sigma_bearing", self.sigma_bearing)?;
        non_negative("min_parallax_rad", self.min_parallax_rad)?;
        non_negative("min_range", self.min_range)?;
        self.fov.validate()
    }

    /// As [`InverseDepthBearing`]'s.
    fn linearize(
        &self,
        _: &(),
        robot: &Pose2,
        m: &InverseDepthLandmark,
    ) -> Result<ObservationLinearization<1, 4>, SensorError> {
        linearize_bearing(robot, m)
    }

    /// As [`InverseDepthBearing`]'s.
    fn observe(
        &self,
        _: &(),
        robot: &Pose2,
        m: &InverseDepthLandmark,
    ) -> Result<Vector1<f64>, SensorError> {
        observe_bearing(&self.fov, robot, m)
    }

    fn noise(&self) -> SMatrix<f64, 1, 1> {
        bearing_noise(self.sigma_bearing)
    }

    fn residual(&self, a: &Vector1<f64>, b: &Vector1<f64>) -> Vector1<f64> {
        bearing_residual(a, b)
    }

    fn validate_measurement(&self, z: &Vector1<f64>) -> Result<(), SensorError> {
        validate_bearing(z)
    }
}

impl InverseModel<1, 4> for TwoViewInverseDepth {
    const MIN_VIEWS: usize = 2;

    /// The angle between the two world rays θᵢ + bᵢ.
    fn parallax(&self, views: &[View<(), 1>]) -> Option<f64> {
        ray_parallax(views)
    }

    /// m = (x₁, y₁, θ₁ + b₁, ρ) from views \[first, second\] (see the type's docs), with
    /// the Jacobians of ρ = N / D by the quotient rule.
    ///
    /// # Errors
    /// [`SensorError::NotEnoughViews`] unless exactly two views, [`SensorError::NonFinite`],
    /// [`SensorError::InsufficientParallax`] below `min_parallax_rad` (or rays within it
    /// of anti-parallel) and for parallel rays, and [`SensorError::TriangulatedBehind`]
    /// when the rays cross behind a view, at one, or nearer than `min_range`.
    fn initialize(&self, views: &[View<(), 1>]) -> Result<Initialization<1, 4>, SensorError> {
        let (v1, v2) = check_bearing_pair(views, self.min_parallax_rad)?;
        let phi1 = v1.pose.theta + v1.z[0];
        let phi2 = v2.pose.theta + v2.z[0];
        let (s1, c1) = phi1.sin_cos();
        let (s2, c2) = phi2.sin_cos();
        let (dx, dy) = (v2.pose.x - v1.pose.x, v2.pose.y - v1.pose.y);
        // u₁ × u₂, (c₂ − c₁) × u₂ and (c₂ − c₁) × u₁: the depths along the two rays are
        // d₁ = D / N and d₂ = D₂ / N.
        let n = c1 * s2 - s1 * c2;
        let d = dx * s2 - dy * c2;
        let d2 = dx * s1 - dy * c1;
        // A crossing at a view has no inverse depth, even with `min_range = 0`: depths
        // within 1e-9 of the baseline (rounding of a crossing at 0) are refused too.
        let at_view = 1e-9 * dx.hypot(dy);
        for (view, num) in [(0, d), (1, d2)] {
            let depth = num / n;
            if !(depth.is_finite() && depth > at_view && depth > 0.0 && depth >= self.min_range) {
                return Err(SensorError::TriangulatedBehind { view, depth });
            }
        }
        let rho = n / d;
        // ∂N/∂φ₁ = −cos(φ₂ − φ₁), ∂N/∂φ₂ = cos(φ₂ − φ₁); D depends on x₁, y₁, x₂, y₂, φ₂.
        let cn = c1 * c2 + s1 * s2;
        let dd_dphi2 = dx * c2 + dy * s2;
        let quot = |dn: f64, dd: f64| (dn * d - n * dd) / (d * d);
        let d_rho_dx1 = quot(0.0, -s2);
        let d_rho_dy1 = quot(0.0, c2);
        let d_rho_dphi1 = quot(-cn, 0.0);
        let d_rho_dx2 = quot(0.0, s2);
        let d_rho_dy2 = quot(0.0, -c2);
        let d_rho_dphi2 = quot(cn, dd_dphi2);
        #[rustfmt::skip]
        let d_pose1 = SMatrix::<f64, 4, 3>::new(
            1.0, 0.0, 0.0,
            0.0, 1.0, 0.0,
            0.0, 0.0, 1.0,
            d_rho_dx1, d_rho_dy1, d_rho_dphi1,
        );
        #[rustfmt::skip]
        let d_pose2 = SMatrix::<f64, 4, 3>::new(
            0.0, 0.0, 0.0,
            0.0, 0.0, 0.0,
            0.0, 0.0, 0.0,
            d_rho_dx2, d_rho_dy2, d_rho_dphi2,
        );
        Ok(Initialization {
            landmark: SVector::<f64, 4>::new(v1.pose.x, v1.pose.y, phi1, rho),
            d_poses: vec![d_pose1, d_pose2],
            d_measurements: vec![
                SMatrix::<f64, 4, 1>::new(0.0, 0.0, 1.0, d_rho_dphi1),
                SMatrix::<f64, 4, 1>::new(0.0, 0.0, 0.0, d_rho_dphi2),
            ],
        })
    }
}
