//! Public proptest strategies (feature `proptest`): poses, angles, points in front of a
//! camera, and symmetric positive-definite covariances — for testing your own models.
//!
//! ```
//! use proptest::prelude::*;
//! use vslam_geometry::strategies;
//! proptest!(|(p in strategies::pose2(10.0), c in strategies::spd_matrix::<3>(0.1, 2.0))| {
//!     prop_assert!(p.theta.abs() <= std::f64::consts::PI);
//!     prop_assert!(c.clone().cholesky().is_some());
//! });
//! ```

use std::f64::consts::PI;

use nalgebra::{SMatrix, Vector3};
use proptest::prelude::*;

use crate::{PanTilt, Pose2};

/// An angle uniformly in (−π, π].
pub fn angle() -> impl Strategy<Value = f64> {
    (-PI..PI).prop_map(crate::wrap_angle)
}

/// A pose with |x|, |y| ≤ `extent` and any heading.
pub fn pose2(extent: f64) -> impl Strategy<Value = Pose2> {
    (-extent..extent, -extent..extent, angle()).prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

/// Pan and tilt within ±`max_pan` and ±`max_tilt`.
pub fn pan_tilt(max_pan: f64, max_tilt: f64) -> impl Strategy<Value = PanTilt> {
    (-max_pan..max_pan, -max_tilt..max_tilt).prop_map(|(p, t)| PanTilt::new(p, t))
}

/// A point in a camera frame (x right, y down, z forward) in front of the camera:
/// depth in `[min_depth, max_depth]`, inside the cone |x/z|, |y/z| ≤ `half_tan`.
pub fn point_in_front(
    min_depth: f64,
    max_depth: f64,
    half_tan: f64,
) -> impl Strategy<Value = Vector3<f64>> {
    (
        min_depth..max_depth,
        -half_tan..half_tan,
        -half_tan..half_tan,
    )
        .prop_map(|(z, a, b)| Vector3::new(a * z, b * z, z))
}

/// A symmetric positive-definite N×N matrix with eigenvalues in about
/// `[min_eig, min_eig + max_scale²·N]`: A Aᵀ + min_eig·I with A's entries in ±`max_scale`.
pub fn spd_matrix<const N: usize>(
    min_eig: f64,
    max_scale: f64,
) -> impl Strategy<Value = SMatrix<f64, N, N>> {
    proptest::collection::vec(-max_scale..max_scale, N * N).prop_map(move |v| {
        let a = SMatrix::<f64, N, N>::from_column_slice(&v);
        let s = a * a.transpose() + SMatrix::<f64, N, N>::identity() * min_eig;
        (s + s.transpose()) * 0.5
    })
}
