//! The geometry crate's error type.

/// What went wrong in a geometric computation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A value that must be finite was NaN or infinite.
    #[error("{what} is not finite: {value}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A 4×4 matrix is not a rigid transform (rotation not orthonormal with det +1, or the
    /// last row is not (0, 0, 0, 1)).
    #[error("not a rigid transform: {reason}")]
    NotRigid {
        /// What check failed, with the measured value.
        reason: String,
    },
    /// An analytic Jacobian disagrees with central differences (see
    /// [`check_jacobian`](crate::check_jacobian)).
    #[error(
        "Jacobian {name} mismatch at ({row}, {col}): analytic {analytic:e}, numeric {numeric:e}, \
         relative error {relative_error:e} > tolerance {tolerance:e}"
    )]
    JacobianMismatch {
        /// The Jacobian's name as given to the checker.
        name: String,
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// The analytic value there.
        analytic: f64,
        /// The central-difference value there.
        numeric: f64,
        /// max |A − N| / max(max |N|, 1e-8).
        relative_error: f64,
        /// The tolerance it exceeded.
        tolerance: f64,
    },
}

/// Returns `Err(NonFinite)` naming `what` if `value` is NaN or infinite.
pub(crate) fn finite(what: &'static str, value: f64) -> Result<f64, GeometryError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(GeometryError::NonFinite { what, value })
    }
}
