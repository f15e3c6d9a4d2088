//! Planar robot pose R = (x, y, θ), an element of SE(2).

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::error::{GeometryError, finite};
use crate::{Transform3, wrap_angle};

/// A planar pose (x, y, θ): position in metres and heading in radians, counter-clockwise
/// from the world x axis. As a transform it is `world_from_robot`.
///
/// ```
/// use vslam_geometry::Pose2;
/// use nalgebra::Vector2;
/// let a = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
/// let b = Pose2::new(1.0, 0.0, 0.0);
/// let ab = a.compose(&b);
/// assert!((ab.x - 1.0).abs() < 1e-12 && (ab.y - 1.0).abs() < 1e-12);
/// let p = a.inverse().compose(&a);
/// assert!(p.x.abs() < 1e-12 && p.y.abs() < 1e-12 && p.theta.abs() < 1e-12);
/// assert!((a.transform_point(&Vector2::new(2.0, 0.0)) - Vector2::new(1.0, 2.0)).norm() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// Position x \[m\].
    pub x: f64,
    /// Position y \[m\].
    pub y: f64,
    /// Heading θ \[rad\].
    pub theta: f64,
}

/// The pose as the vector (x, y, θ): the robot state of a pose-only robot.
impl From<Pose2> for Vector3<f64> {
    fn from(p: Pose2) -> Self {
        p.to_vector()
    }
}

impl Pose2 {
    /// A pose from its parts (θ is stored as given; see [`Pose2::normalized`]).
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// A pose from its parts, rejecting NaN or infinite values with an error naming the part.
    pub fn try_new(x: f64, y: f64, theta: f64) -> Result<Self, GeometryError> {
        Ok(Self::new(
            finite("pose x", x)?,
            finite("pose y", y)?,
            finite("pose theta", theta)?,
        ))
    }

    /// The identity pose (origin, heading 0).
    pub const fn identity() -> Self {
        Self::new(0.0, 0.0, 0.0)
    }

    /// The pose as the vector (x, y, θ).
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.theta)
    }

    /// A pose from the vector (x, y, θ).
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Self::new(v[0], v[1], v[2])
    }

    /// Checks every part is finite; the error names the first one that is not.
    pub fn validate(&self) -> Result<(), GeometryError> {
        Self::try_new(self.x, self.y, self.theta).map(|_| ())
    }

    /// The same pose with θ wrapped to (−π, π].
    pub fn normalized(&self) -> Self {
        Self::new(self.x, self.y, wrap_angle(self.theta))
    }

    /// Composition `self ⊕ other` (`world_from_a * a_from_b`).
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
        )
    }

    /// The inverse pose (`robot_from_world` when `self` is `world_from_robot`).
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            wrap_angle(-self.theta),
        )
    }

    /// Maps a point from the pose's frame into the parent frame.
    pub fn transform_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (s, c) = self.theta.sin_cos();
        Vector2::new(self.x + c * p.x - s * p.y, self.y + s * p.x + c * p.y)
    }

    /// The 3×3 homogeneous matrix of this SE(2) element.
    pub fn to_matrix3(&self) -> Matrix3<f64> {
        let (s, c) = self.theta.sin_cos();
        Matrix3::new(c, -s, self.x, s, c, self.y, 0.0, 0.0, 1.0)
    }

    /// The 4×4 SE(3) transform of this planar pose (rotation about z, z = 0):
    /// `world_from_robot` in the paper's eq. 6.
    pub fn to_transform3(&self) -> Transform3 {
        Transform3::from_rz_translation(self.theta, nalgebra::Vector3::new(self.x, self.y, 0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pose() -> impl Strategy<Value = Pose2> {
        (-10.0f64..10.0, -10.0f64..10.0, -3.1f64..3.1).prop_map(|(x, y, t)| Pose2::new(x, y, t))
    }

    proptest! {
        #[test]
        fn inverse_composes_to_identity(a in pose()) {
            let i = a.compose(&a.inverse());
            prop_assert!(i.x.abs() < 1e-9 && i.y.abs() < 1e-9 && i.theta.abs() < 1e-12);
        }

        #[test]
        fn compose_matches_matrices(a in pose(), b in pose()) {
            let m = a.to_matrix3() * b.to_matrix3();
            let ab = a.compose(&b).to_matrix3();
            prop_assert!((m - ab).abs().max() < 1e-9);
        }

        #[test]
        fn se3_embedding_matches(a in pose(), px in -5.0f64..5.0, py in -5.0f64..5.0) {
            let p2 = a.transform_point(&Vector2::new(px, py));
            let p3 = a.to_transform3().transform_point(&Vector3::new(px, py, 0.0));
            prop_assert!((p3 - Vector3::new(p2.x, p2.y, 0.0)).norm() < 1e-9);
        }
    }

    #[test]
    fn try_new_names_the_bad_part() {
        let e = Pose2::try_new(0.0, f64::NAN, 0.0).unwrap_err();
        assert!(matches!(e, GeometryError::NonFinite { what: "pose y", .. }));
    }
}
