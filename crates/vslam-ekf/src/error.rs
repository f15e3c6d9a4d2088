//! The estimator's error type: every variant says what was wrong and with which value.

use crate::BlockId;

/// Everything that can go wrong in a call on the filter.
///
/// Every mutating call validates its whole input before it changes anything: when it
/// returns one of these, the filter is exactly as it was before the call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EkfError {
    /// A vector or matrix has the wrong size.
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which input (and which of its dimensions).
        what: String,
        /// The size the filter needs.
        expected: usize,
        /// The size it was given.
        got: usize,
    },
    /// The block id is not (or no longer) in the state.
    #[error("unknown block {0}")]
    UnknownBlock(BlockId),
    /// The same block given twice where each block may appear once.
    #[error("block {0} given twice")]
    DuplicateBlock(BlockId),
    /// A local area applied to a filter that changed since the area (re)started, or to
    /// another filter: its Φ, ψ, η describe a state the filter no longer has.
    #[error("the local area is stale: the filter changed since it was opened or last applied")]
    StaleArea,
    /// Components held with [`Ekf::hold`](crate::Ekf::hold) released into a filter whose
    /// block no longer sits where it did (the block was removed, or a block before it was
    /// removed in between). A release into another filter of the same layout is not
    /// detected.
    #[error("the held components are stale: their block moved since they were held")]
    StaleHold,
    /// A component index outside its block (or given twice).
    #[error("{what}: component {index} is outside a block of dimension {dim} or repeated")]
    InvalidComponent {
        /// Which block.
        what: String,
        /// The offending index.
        index: usize,
        /// The block's dimension.
        dim: usize,
    },
    /// An input (or a result computed from it) is NaN or infinite.
    #[error("{what}: non-finite value {value} at index {index}")]
    NonFinite {
        /// Which input.
        what: String,
        /// Index of the offending entry (column-major for matrices).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A matrix that must be symmetric is not (beyond a relative 1e-9).
    #[error("{what}: not symmetric at ({row}, {col}): {upper} vs {lower}")]
    NotSymmetric {
        /// Which input.
        what: String,
        /// Row of the upper-triangle entry.
        row: usize,
        /// Column of the upper-triangle entry.
        col: usize,
        /// The entry at (row, col).
        upper: f64,
        /// The entry at (col, row).
        lower: f64,
    },
    /// A covariance has a negative variance on its diagonal.
    #[error("{what}: negative variance {value} at diagonal index {index}")]
    NegativeVariance {
        /// Which input.
        what: String,
        /// Diagonal index.
        index: usize,
        /// The offending variance.
        value: f64,
    },
    /// A covariance's correlation exceeds 1 in magnitude: |Pᵢⱼ| > √(Pᵢᵢ Pⱼⱼ) (beyond a
    /// relative 1e-9), so it is not positive semidefinite.
    #[error(
        "{what}: entry ({row}, {col}) = {value} exceeds √(variances) = {bound}: correlation above 1, not a covariance"
    )]
    CorrelationAboveOne {
        /// Which input.
        what: String,
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The entry.
        value: f64,
        /// √(Pᵢᵢ Pⱼⱼ), the largest magnitude a covariance allows there.
        bound: f64,
    },
    /// A covariance has a negative eigenvalue (below −1e-9 × its largest one), so it is
    /// not positive semidefinite.
    #[error("{what}: negative eigenvalue {eigenvalue} (largest {largest}): not a covariance")]
    NotPositiveSemidefinite {
        /// Which input.
        what: String,
        /// Its smallest eigenvalue (NaN if the eigenvalues could not be computed).
        eigenvalue: f64,
        /// Its largest eigenvalue.
        largest: f64,
    },
    /// A matrix that must be positive definite (for example the innovation covariance S)
    /// failed its Cholesky factorization.
    #[error("{what}: not positive definite (Cholesky pivot {pivot} is not positive)")]
    NotPositiveDefinite {
        /// Which matrix.
        what: String,
        /// Index of the first non-positive pivot.
        pivot: usize,
    },
    /// An operation would compute a covariance that f64 cannot resolve: the rounding-error
    /// bound of its result (γ times an envelope of the magnitudes it is computed from)
    /// exceeds `tolerance` times the variance `value` at state index `index` — for
    /// example an update that would bring a variance of 1e13 down to 1e-6, or a result that
    /// rounds to a negative variance. The operation is refused so that P stays a covariance.
    #[error(
        "{what}: rounding-error bound {bound} exceeds {tolerance} × the variance {value} at index {index}: beyond f64 precision"
    )]
    PrecisionLoss {
        /// Which result (the predicted, updated or inserted covariance).
        what: String,
        /// The state index of the variance.
        index: usize,
        /// The variance as computed.
        value: f64,
        /// The rounding-error bound.
        bound: f64,
        /// The largest fraction of `value` the bound may be.
        tolerance: f64,
    },
    /// An index that should name an angle component is outside its block.
    #[error("{what}: angle index {index} is outside a block of dimension {dim}")]
    InvalidAngleIndex {
        /// Which block.
        what: String,
        /// The offending index.
        index: usize,
        /// The block's dimension.
        dim: usize,
    },
    /// A block of dimension zero was given where at least one component is needed.
    #[error("{0}: a block needs at least one component")]
    EmptyBlock(String),
    /// The covariance storage would not fit in memory addressable by this machine.
    #[error("covariance storage for state dimension {requested} overflows the address space")]
    CapacityOverflow {
        /// The state dimension that was asked for.
        requested: usize,
    },
    /// The operating system refused the memory for the covariance storage.
    #[error(
        "could not allocate {bytes} bytes of covariance storage for state dimension {requested}"
    )]
    AllocationFailed {
        /// The state dimension the storage was asked for.
        requested: usize,
        /// The number of bytes that could not be allocated.
        bytes: usize,
    },
    /// A precision-guard tolerance outside (0, 0.5].
    #[error("variance accuracy {0} is not in (0, 0.5]")]
    InvalidTolerance(f64),
    /// A probability outside the open interval (0, 1).
    #[error("probability {0} is not in (0, 1)")]
    InvalidProbability(f64),
    /// A χ² distribution needs at least one degree of freedom.
    #[error("a chi-square distribution needs at least one degree of freedom")]
    ZeroDegreesOfFreedom,
}

impl EkfError {
    /// The same error with `context` prefixed to the name of the offending input.
    pub(crate) fn in_context(mut self, context: impl FnOnce() -> String) -> Self {
        match &mut self {
            EkfError::DimensionMismatch { what, .. }
            | EkfError::NonFinite { what, .. }
            | EkfError::NotSymmetric { what, .. }
            | EkfError::NegativeVariance { what, .. }
            | EkfError::NotPositiveDefinite { what, .. }
            | EkfError::CorrelationAboveOne { what, .. }
            | EkfError::NotPositiveSemidefinite { what, .. }
            | EkfError::PrecisionLoss { what, .. }
            | EkfError::InvalidAngleIndex { what, .. }
            | EkfError::InvalidComponent { what, .. }
            | EkfError::EmptyBlock(what) => *what = format!("{}: {what}", context()),
            _ => {}
        }
        self
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = EkfError> = core::result::Result<T, E>;
