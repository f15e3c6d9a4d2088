//! The sensor crate's error type.

use vslam_geometry::GeometryError;

/// What went wrong evaluating or inverting a sensor model. Every variant names the
/// offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensorError {
    /// An input was NaN or infinite.
    #[error("{what} is not finite: {value}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A model parameter is out of its valid range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// The point is behind the camera (or closer than its minimum depth).
    #[error("point is behind the camera: depth {depth} m (minimum {min_depth} m)")]
    BehindCamera {
        /// Depth Z of the point in the camera frame.
        depth: f64,
        /// The model's minimum depth.
        min_depth: f64,
    },
    /// The point projects outside the image.
    #[error("pixel ({u}, {v}) is outside the {width}×{height} image")]
    OutsideImage {
        /// Column.
        u: f64,
        /// Row.
        v: f64,
        /// Image width in pixels.
        width: u32,
        /// Image height in pixels.
        height: u32,
    },
    /// The landmark coincides with the sensor (zero range): bearing undefined.
    #[error("landmark at range {range} m from the sensor: bearing undefined")]
    ZeroRange {
        /// The range.
        range: f64,
    },
    /// Not enough views were given to an inverse model.
    #[error("{needed} views needed, {got} given")]
    NotEnoughViews {
        /// How many the model needs.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// The views' rays are too close to parallel to triangulate.
    #[error("parallax {parallax_rad} rad is below the minimum {min_rad} rad")]
    InsufficientParallax {
        /// Angle between the viewing rays.
        parallax_rad: f64,
        /// The configured minimum.
        min_rad: f64,
    },
    /// The triangulation system is ill-conditioned.
    #[error("triangulation is ill-conditioned: σ_min/σ_max = {ratio:e} (minimum {min:e})")]
    IllConditioned {
        /// Ratio of the smallest to the largest singular value.
        ratio: f64,
        /// The configured minimum.
        min: f64,
    },
    /// A triangulated point lies behind one of the views.
    #[error("triangulated point is behind view {view}: depth {depth} m")]
    TriangulatedBehind {
        /// Index of the view.
        view: usize,
        /// Its depth along the view's ray.
        depth: f64,
    },
    /// An inverse-depth landmark whose inverse depth is not > 0: a point at infinity, or
    /// on the backward extension of its first ray, with no Euclidean position in front of
    /// the view it was first seen from.
    #[error(
        "inverse depth {inverse_depth} 1/m is not > 0: the point is not in front of its first view"
    )]
    BehindFirstView {
        /// The inverse depth ρ.
        inverse_depth: f64,
    },
    /// A geometric check (e.g. a Jacobian check) failed.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
}

/// `Err(NonFinite)` naming `what` if `value` is not finite.
pub(crate) fn finite(what: &'static str, value: f64) -> Result<f64, SensorError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SensorError::NonFinite { what, value })
    }
}

/// Checks a parameter is finite and > 0; the error names it.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<(), SensorError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SensorError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// Checks a parameter is finite and ≥ 0; the error names it.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<(), SensorError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SensorError::InvalidParameter {
            name,
            value,
            reason: "must be finite and ≥ 0",
        })
    }
}

/// Checks a pose's parts are finite.
pub(crate) fn finite_pose(pose: &vslam_geometry::Pose2) -> Result<(), SensorError> {
    finite("robot x", pose.x)?;
    finite("robot y", pose.y)?;
    finite("robot theta", pose.theta)?;
    Ok(())
}

/// Checks every entry of a vector is finite.
pub(crate) fn finite_slice(what: &'static str, v: &[f64]) -> Result<(), SensorError> {
    for &x in v {
        finite(what, x)?;
    }
    Ok(())
}
