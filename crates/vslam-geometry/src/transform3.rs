//! Rigid 4×4 homogeneous transforms, elements of SE(3).

use std::ops::Mul;

use nalgebra::{Matrix3, Matrix4, Vector3};

use crate::GeometryError;

/// A rigid transform as a 4×4 homogeneous matrix `[R t; 0 1]` with R a rotation
/// (orthonormal, determinant +1). Named `a_from_b` by convention.
///
/// ```
/// use vslam_geometry::Transform3;
/// use nalgebra::Vector3;
/// let a_from_b = Transform3::from_rz_translation(0.5, Vector3::new(1.0, 2.0, 3.0));
/// let b_from_a = a_from_b.inverse();
/// let p = Vector3::new(0.3, -0.2, 0.1);
/// assert!(((b_from_a * a_from_b).transform_point(&p) - p).norm() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform3 {
    matrix: Matrix4<f64>,
}

impl Transform3 {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            matrix: Matrix4::identity(),
        }
    }

    /// A transform from a rotation and translation (the rotation is trusted to be proper;
    /// use [`Transform3::try_from_matrix`] to validate).
    pub fn from_parts(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotation);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&translation);
        Self { matrix: m }
    }

    /// Validates a 4×4 matrix: rotation orthonormal to `1e-9` with determinant +1, and
    /// last row (0, 0, 0, 1).
    pub fn try_from_matrix(matrix: Matrix4<f64>) -> Result<Self, GeometryError> {
        if matrix.iter().any(|v| !v.is_finite()) {
            return Err(GeometryError::NotRigid {
                reason: "non-finite entry".into(),
            });
        }
        let r: Matrix3<f64> = matrix.fixed_view::<3, 3>(0, 0).into_owned();
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        if ortho > 1e-9 {
            return Err(GeometryError::NotRigid {
                reason: format!("|RᵀR − I| = {ortho:e}"),
            });
        }
        let det = r.determinant();
        if (det - 1.0).abs() > 1e-9 {
            return Err(GeometryError::NotRigid {
                reason: format!("det R = {det}"),
            });
        }
        let last = matrix.fixed_view::<1, 4>(3, 0).into_owned();
        if (last - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0))
            .abs()
            .max()
            > 0.0
        {
            return Err(GeometryError::NotRigid {
                reason: format!("last row {last}"),
            });
        }
        Ok(Self { matrix })
    }

    /// Rotation by `angle` about z, then translation.
    pub fn from_rz_translation(angle: f64, translation: Vector3<f64>) -> Self {
        Self::from_parts(rot_z(angle), translation)
    }

    /// The 4×4 matrix.
    pub fn matrix(&self) -> &Matrix4<f64> {
        &self.matrix
    }

    /// The rotation block R.
    pub fn rotation(&self) -> Matrix3<f64> {
        self.matrix.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// The translation t (the origin of frame b expressed in frame a).
    pub fn translation(&self) -> Vector3<f64> {
        self.matrix.fixed_view::<3, 1>(0, 3).into_owned()
    }

    /// The inverse `[Rᵀ −Rᵀt; 0 1]`, computed in closed form (no general inversion).
    pub fn inverse(&self) -> Self {
        let rt = self.rotation().transpose();
        Self::from_parts(rt, -(rt * self.translation()))
    }

    /// Maps a point: `R p + t`.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation() * p + self.translation()
    }

    /// Maps a direction (no translation): `R d`.
    pub fn transform_vector(&self, d: &Vector3<f64>) -> Vector3<f64> {
        self.rotation() * d
    }
}

impl Mul for Transform3 {
    type Output = Transform3;
    /// Composition `a_from_b * b_from_c = a_from_c`.
    fn mul(self, rhs: Transform3) -> Transform3 {
        Transform3 {
            matrix: self.matrix * rhs.matrix,
        }
    }
}

/// Rotation by `angle` about the z axis (counter-clockwise seen from +z).
pub fn rot_z(angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Rotation by `angle` about the y axis.
pub fn rot_y(angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn inverse_is_exact(a in -3.0f64..3.0, b in -1.5f64..1.5, tx in -5.0f64..5.0, tz in -5.0f64..5.0) {
            let t = Transform3::from_parts(rot_z(a) * rot_y(b), Vector3::new(tx, 1.0, tz));
            let i = t * t.inverse();
            prop_assert!((i.matrix() - Matrix4::identity()).abs().max() < 1e-12);
            prop_assert!((t.inverse().matrix() - t.matrix().try_inverse().unwrap()).abs().max() < 1e-9);
        }
    }

    #[test]
    fn validation_rejects_reflection() {
        let mut m = Matrix4::identity();
        m[(0, 0)] = -1.0;
        assert!(matches!(
            Transform3::try_from_matrix(m),
            Err(GeometryError::NotRigid { .. })
        ));
        assert!(Transform3::try_from_matrix(Matrix4::identity()).is_ok());
    }
}
