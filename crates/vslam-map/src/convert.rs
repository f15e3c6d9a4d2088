//! Conversions between nalgebra's small fixed-size matrices (the models') and faer's
//! dense matrices (the estimator's).

use faer::Mat;
use nalgebra::SMatrix;

/// A faer copy of a nalgebra matrix.
pub(crate) fn mat_from<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Mat<f64> {
    Mat::from_fn(R, C, |i, j| m[(i, j)])
}
