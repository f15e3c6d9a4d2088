//! 2-D models for planar landmarks (lx, ly): range–bearing (with its single-view inverse)
//! and bearing-only (with two-view triangulation, the monocular problem in the plane).
//!
//! bearing = wrap(atan2(ly − y, lx − x) − θ), counter-clockwise positive, measured from the
//! robot centre (optionally from a sensor offset ahead of it).

use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, Vector1, Vector2};
use vslam_geometry::{Pose2, angle_diff, wrap_angle};

use crate::error::{finite, finite_pose, finite_slice, non_negative, positive};
use crate::{
    Initialization, InverseModel, ObservationLinearization, ObservationModel, SensorError, View,
    lsq,
};

/// A planar landmark as a point at z = 0, with its 3×2 Jacobian.
fn planar_point(l: &Vector2<f64>) -> (nalgebra::Vector3<f64>, nalgebra::SMatrix<f64, 3, 2>) {
    (
        nalgebra::Vector3::new(l.x, l.y, 0.0),
        nalgebra::SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0),
    )
}

/// Field of view shared by the planar sensors.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanarFov {
    /// Maximum |bearing| \[rad\].
    pub max_bearing: f64,
    /// Minimum range \[m\].
    pub min_range: f64,
    /// Maximum range \[m\].
    pub max_range: f64,
}

impl Default for PlanarFov {
    fn default() -> Self {
        Self {
            max_bearing: std::f64::consts::PI,
            min_range: 0.0,
            max_range: f64::INFINITY,
        }
    }
}

impl PlanarFov {
    /// Checks the limits: 0 < `max_bearing` ≤ π, 0 ≤ `min_range` < `max_range` (which may be
    /// infinite); the error names the field.
    pub fn validate(&self) -> Result<(), SensorError> {
        if !(self.max_bearing > 0.0 && self.max_bearing <= std::f64::consts::PI) {
            return Err(SensorError::InvalidParameter {
                name: "fov.max_bearing",
                value: self.max_bearing,
                reason: "must be in (0, π]",
            });
        }
        non_negative("fov.min_range", self.min_range)?;
        if !(self.max_range > self.min_range) {
            return Err(SensorError::InvalidParameter {
                name: "fov.max_range",
                value: self.max_range,
                reason: "must be > fov.min_range",
            });
        }
        Ok(())
    }
}

/// Offset, range and bearing of a landmark relative to the robot; errors on zero range.
fn relative(robot: &Pose2, landmark: &Vector2<f64>) -> Result<(f64, f64, f64, f64), SensorError> {
    finite_pose(robot)?;
    finite_slice("landmark", landmark.as_slice())?;
    let dx = landmark.x - robot.x;
    let dy = landmark.y - robot.y;
    let q = dx * dx + dy * dy;
    let r = q.sqrt();
    if !(r > 1e-9) {
        return Err(SensorError::ZeroRange { range: r });
    }
    Ok((dx, dy, q, r))
}

/// bearing = wrap(atan2(dy, dx) − θ) with its Jacobians, from the landmark's offset
/// (dx, dy) and squared range q: the row both planar models share.
fn bearing(robot: &Pose2, dx: f64, dy: f64, q: f64) -> ObservationLinearization<1, 2> {
    ObservationLinearization {
        z: Vector1::new(wrap_angle(dy.atan2(dx) - robot.theta)),
        d_robot: SMatrix::<f64, 1, 3>::new(dy / q, -dx / q, -1.0),
        d_landmark: SMatrix::<f64, 1, 2>::new(-dy / q, dx / q),
    }
}

/// The bearing sensors' R = σ_b².
pub(crate) fn bearing_noise(sigma_bearing: f64) -> SMatrix<f64, 1, 1> {
    SMatrix::<f64, 1, 1>::new(sigma_bearing.powi(2))
}

/// The bearing sensors' residual a ⊖ b (wrapped).
pub(crate) fn bearing_residual(a: &Vector1<f64>, b: &Vector1<f64>) -> Vector1<f64> {
    Vector1::new(angle_diff(a[0], b[0]))
}

/// The bearing sensors' measurement check: a finite bearing.
pub(crate) fn validate_bearing(z: &Vector1<f64>) -> Result<(), SensorError> {
    finite("bearing", z[0]).map(|_| ())
}

/// Errors when a bearing or range lies outside the field of view.
pub(crate) fn in_fov(fov: &PlanarFov, range: f64, bearing: f64) -> Result<(), SensorError> {
    if bearing.abs() > fov.max_bearing {
        return Err(SensorError::InvalidParameter {
            name: "bearing",
            value: bearing,
            reason: "outside the field of view",
        });
    }
    if range < fov.min_range || range > fov.max_range {
        return Err(SensorError::InvalidParameter {
            name: "range",
            value: range,
            reason: "outside the sensor's range",
        });
    }
    Ok(())
}

/// The angle between the world rays θᵢ + bᵢ of two bearing views; `None` unless exactly
/// two (both two-view bearing models' [`InverseModel::parallax`]).
pub(crate) fn ray_parallax(views: &[View<(), 1>]) -> Option<f64> {
    let [a, b] = views else { return None };
    Some(angle_diff(a.pose.theta + a.z[0], b.pose.theta + b.z[0]).abs())
}

/// The checks both two-view bearing models make before triangulating: exactly two views,
/// finite poses and bearings, and rays at least `min_rad` (and more than 0) away from
/// parallel or anti-parallel. Returns the two views.
pub(crate) fn check_bearing_pair(
    views: &[View<(), 1>],
    min_rad: f64,
) -> Result<(&View<(), 1>, &View<(), 1>), SensorError> {
    let [v1, v2] = views else {
        return Err(SensorError::NotEnoughViews {
            needed: 2,
            got: views.len(),
        });
    };
    for v in views {
        finite_pose(&v.pose)?;
        validate_bearing(&v.z)?;
    }
    let parallax = ray_parallax(views).unwrap_or(0.0);
    let par = parallax.min(std::f64::consts::PI - parallax);
    // (Parallel rays never cross, whatever `min_rad` allows.)
    if !(par > 0.0 && par >= min_rad) {
        return Err(SensorError::InsufficientParallax {
            parallax_rad: par,
            min_rad,
        });
    }
    Ok((v1, v2))
}

/// Range–bearing sensor: z = (r, b) with noise diag(σ_r², σ_b²).
///
/// ```
/// use vslam_sensors::{RangeBearing, ObservationModel, InverseModel, View};
/// use vslam_geometry::Pose2;
/// use nalgebra::Vector2;
/// let s = RangeBearing::new(0.1, 0.02);
/// let robot = Pose2::new(1.0, 1.0, 0.5);
/// let z = s.observe(&(), &robot, &Vector2::new(3.0, 2.0)).unwrap();
/// let init = s.initialize(&[View { pose: robot, setting: (), z }]).unwrap();
/// assert!((init.landmark - Vector2::new(3.0, 2.0)).norm() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBearing {
    /// σ_r \[m\] (the range-independent part).
    pub sigma_range: f64,
    /// The part of σ_r that grows with range: σ_r(r)² = `sigma_range`² + (`range_fraction`·r)²
    /// for a measured range r (0: constant σ_r). A camera that measures range from an
    /// object's apparent size is less precise far away.
    pub range_fraction: f64,
    /// σ_b \[rad\].
    pub sigma_bearing: f64,
    /// Field of view.
    pub fov: PlanarFov,
}

impl RangeBearing {
    /// A sensor with the given noise and an unlimited field of view.
    pub fn new(sigma_range: f64, sigma_bearing: f64) -> Self {
        Self {
            sigma_range,
            range_fraction: 0.0,
            sigma_bearing,
            fov: PlanarFov::default(),
        }
    }
}

impl ObservationModel<2, 2> for RangeBearing {
    type Setting = ();

    /// (x, y, 0).
    fn landmark_point(
        &self,
        l: &Vector2<f64>,
    ) -> Option<(nalgebra::Vector3<f64>, nalgebra::SMatrix<f64, 3, 2>)> {
        Some(planar_point(l))
    }

    /// σ_range and σ_bearing finite and > 0, `range_fraction` finite and ≥ 0, a valid
    /// field of view.
    fn validate(&self) -> Result<(), SensorError> {
        // (The filter's measurement covariance must be positive definite.)
        positive("sigma_range", self.sigma_range)?;
        positive("sigma_bearing", self.sigma_bearing)?;
        non_negative("range_fraction", self.range_fraction)?;
        self.fov.validate()
    }

    fn linearize(
        &self,
        _: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<ObservationLinearization<2, 2>, SensorError> {
        let (dx, dy, q, r) = relative(robot, landmark)?;
        // The range row, then the bearing row shared with the bearing-only model.
        let b = bearing(robot, dx, dy, q);
        Ok(ObservationLinearization {
            z: Vector2::new(r, b.z[0]),
            d_robot: SMatrix::<f64, 2, 3>::from_rows(&[
                nalgebra::RowVector3::new(-dx / r, -dy / r, 0.0),
                b.d_robot.row(0).into_owned(),
            ]),
            d_landmark: Matrix2::from_rows(&[
                nalgebra::RowVector2::new(dx / r, dy / r),
                b.d_landmark.row(0).into_owned(),
            ]),
        })
    }

    fn observe(
        &self,
        s: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<Vector2<f64>, SensorError> {
        let z = self.linearize(s, robot, landmark)?.z;
        in_fov(&self.fov, z[0], z[1])?;
        Ok(z)
    }

    fn noise(&self) -> Matrix2<f64> {
        Matrix2::new(
            self.sigma_range.powi(2),
            0.0,
            0.0,
            self.sigma_bearing.powi(2),
        )
    }

    /// σ_r grows with the measured range: σ_r² = `sigma_range`² + (`range_fraction`·r)².
    fn noise_for(&self, z: &Vector2<f64>) -> Matrix2<f64> {
        let mut r = self.noise();
        r[(0, 0)] += (self.range_fraction * z[0]).powi(2);
        r
    }

    fn residual(&self, a: &Vector2<f64>, b: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(a[0] - b[0], angle_diff(a[1], b[1]))
    }

    fn validate_measurement(&self, z: &Vector2<f64>) -> Result<(), SensorError> {
        finite("range", z[0])?;
        finite("bearing", z[1])?;
        if z[0] <= 0.0 {
            return Err(SensorError::InvalidParameter {
                name: "range",
                value: z[0],
                reason: "must be > 0",
            });
        }
        Ok(())
    }
}

impl InverseModel<2, 2> for RangeBearing {
    const MIN_VIEWS: usize = 1;

    fn parallax(&self, _views: &[View<(), 2>]) -> Option<f64> {
        None
    }

    /// L = (x + r cos(θ + b), y + r sin(θ + b)).
    fn initialize(&self, views: &[View<(), 2>]) -> Result<Initialization<2, 2>, SensorError> {
        let Some(v) = views.last() else {
            return Err(SensorError::NotEnoughViews { needed: 1, got: 0 });
        };
        finite_pose(&v.pose)?;
        self.validate_measurement(&v.z)?;
        let (r, b) = (v.z[0], v.z[1]);
        let phi = v.pose.theta + b;
        let (s, c) = phi.sin_cos();
        let landmark = Vector2::new(v.pose.x + r * c, v.pose.y + r * s);
        let d_pose = SMatrix::<f64, 2, 3>::new(1.0, 0.0, -r * s, 0.0, 1.0, r * c);
        let d_z = Matrix2::new(c, -r * s, s, r * c);
        let n = views.len();
        let mut d_poses = vec![SMatrix::<f64, 2, 3>::zeros(); n];
        let mut d_measurements = vec![Matrix2::zeros(); n];
        d_poses[n - 1] = d_pose;
        d_measurements[n - 1] = d_z;
        Ok(Initialization {
            landmark,
            d_poses,
            d_measurements,
        })
    }
}

/// Bearing-only sensor: z = b with noise σ_b², two-view initialization.
///
/// ```
/// use vslam_sensors::{BearingOnly, ObservationModel, InverseModel, View};
/// use vslam_geometry::Pose2;
/// use nalgebra::Vector2;
/// let s = BearingOnly::new(0.01);
/// let l = Vector2::new(4.0, 2.0);
/// let views: Vec<_> = [Pose2::new(0.0, 0.0, 0.0), Pose2::new(1.0, -1.0, 0.3)]
///     .into_iter()
///     .map(|p| View { pose: p, setting: (), z: s.observe(&(), &p, &l).unwrap() })
///     .collect();
/// assert!((s.initialize(&views).unwrap().landmark - l).norm() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingOnly {
    /// σ_b \[rad\].
    pub sigma_bearing: f64,
    /// Field of view (the range limits apply to simulated observations only).
    pub fov: PlanarFov,
    /// Minimum angle between the two rays \[rad\].
    pub min_parallax_rad: f64,
    /// Minimum σ_min/σ_max of the stacked system.
    pub min_condition: f64,
    /// Minimum distance of a triangulated point along each ray \[m\].
    pub min_range: f64,
}

impl BearingOnly {
    /// A sensor with the given noise, unlimited field of view, 2° minimum parallax.
    pub fn new(sigma_bearing: f64) -> Self {
        Self {
            sigma_bearing,
            fov: PlanarFov::default(),
            min_parallax_rad: 2f64.to_radians(),
            min_condition: 1e-6,
            min_range: 0.05,
        }
    }
}

impl ObservationModel<1, 2> for BearingOnly {
    type Setting = ();

    /// (x, y, 0).
    fn landmark_point(
        &self,
        l: &Vector2<f64>,
    ) -> Option<(nalgebra::Vector3<f64>, nalgebra::SMatrix<f64, 3, 2>)> {
        Some(planar_point(l))
    }

    /// σ_bearing finite and > 0, the triangulation thresholds finite and ≥ 0, a valid
    /// field of view.
    fn validate(&self) -> Result<(), SensorError> {
        positive("sigma_bearing", self.sigma_bearing)?;
        non_negative("min_parallax_rad", self.min_parallax_rad)?;
        non_negative("min_condition", self.min_condition)?;
        non_negative("min_range", self.min_range)?;
        self.fov.validate()
    }

    fn linearize(
        &self,
        _: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<ObservationLinearization<1, 2>, SensorError> {
        let (dx, dy, q, _) = relative(robot, landmark)?;
        Ok(bearing(robot, dx, dy, q))
    }

    fn observe(
        &self,
        s: &(),
        robot: &Pose2,
        landmark: &Vector2<f64>,
    ) -> Result<Vector1<f64>, SensorError> {
        let z = self.linearize(s, robot, landmark)?.z;
        let (_, _, _, r) = relative(robot, landmark)?;
        in_fov(&self.fov, r, z[0])?;
        Ok(z)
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

impl InverseModel<1, 2> for BearingOnly {
    const MIN_VIEWS: usize = 2;

    fn parallax(&self, views: &[View<(), 1>]) -> Option<f64> {
        ray_parallax(views)
    }

    /// Intersects the two rays by least squares: each view gives nᵢ·L = nᵢ·pᵢ with
    /// nᵢ = (−sin φᵢ, cos φᵢ), φᵢ = θᵢ + bᵢ.
    fn initialize(&self, views: &[View<(), 1>]) -> Result<Initialization<1, 2>, SensorError> {
        check_bearing_pair(views, self.min_parallax_rad)?;
        let mut e = DMatrix::zeros(2, 2);
        let mut b = DVector::zeros(2);
        // Parameters: (x1, y1, θ1, x2, y2, θ2, b1, b2).
        let mut de = vec![DMatrix::zeros(2, 2); 8];
        let mut db = vec![DVector::zeros(2); 8];
        for (i, v) in views.iter().enumerate() {
            let phi = v.pose.theta + v.z[0];
            let (s, c) = phi.sin_cos();
            e[(i, 0)] = -s;
            e[(i, 1)] = c;
            b[i] = -s * v.pose.x + c * v.pose.y;
            // ∂/∂x, ∂/∂y
            db[3 * i][i] = -s;
            db[3 * i + 1][i] = c;
            // ∂/∂φ (θ and b alike)
            for param in [3 * i + 2, 6 + i] {
                de[param][(i, 0)] = -c;
                de[param][(i, 1)] = -s;
                db[param][i] = -c * v.pose.x - s * v.pose.y;
            }
        }
        let sol = lsq::solve(&e, &b, &de, &db, self.min_condition)?;
        let landmark = Vector2::new(sol.x[0], sol.x[1]);
        for (i, v) in views.iter().enumerate() {
            let phi = v.pose.theta + v.z[0];
            let depth = (landmark.x - v.pose.x) * phi.cos() + (landmark.y - v.pose.y) * phi.sin();
            if !(depth >= self.min_range) {
                return Err(SensorError::TriangulatedBehind { view: i, depth });
            }
        }
        let cols = |c0: usize, nc: usize| sol.dx.columns(c0, nc).into_owned();
        Ok(Initialization {
            landmark,
            d_poses: vec![
                SMatrix::<f64, 2, 3>::from_column_slice(cols(0, 3).as_slice()),
                SMatrix::<f64, 2, 3>::from_column_slice(cols(3, 3).as_slice()),
            ],
            d_measurements: vec![
                SMatrix::<f64, 2, 1>::from_column_slice(cols(6, 1).as_slice()),
                SMatrix::<f64, 2, 1>::from_column_slice(cols(7, 1).as_slice()),
            ],
        })
    }
}
