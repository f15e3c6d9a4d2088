//! The precision guard: predict, update and insertion are refused, before anything
//! changes, when f64 cannot compute their result as a covariance.
//!
//! A quantity computed as a sum of terms t₁ + … + t_m carries a rounding error of at most
//! γ_m Σ|tₗ| with γ_m = m·u / (1 − m·u), u = 2⁻⁵³, whatever the summation order or
//! kernel. Each operation bounds the magnitudes by an envelope it computes in O(n·k)
//! (O(1) in n for predict and insertion) from quantities it has anyway, and every
//! variance it computes must be within a tolerance ([`Ekf::set_variance_accuracy`], by default 1e-6) of
//! itself. For an update the envelope also carries, to first order, the rounding of P Hᵀ,
//! S and its factor through the gain (see `update.rs`). An accepted operation then
//! computes every entry (i, j) of its result to within about 1e-9 √(Pᵢᵢ Pⱼⱼ), and every
//! variance is positive (or an exact zero). In practice an update may shrink a variance by
//! at most ~10⁵–10⁶ in one step, and a predict or insertion may cancel at most ~6 of the
//! 16 digits of a variance.
//!
//! Inflation adds non-negative variances and clone and marginalization copy entries: they
//! need no guard.

use core::ops::Range;

use faer::MatRef;

use crate::error::{EkfError, Result};
use crate::{Block, Ekf};

/// The default relative accuracy every computed variance must have: its rounding-error
/// bound may be at most this fraction of its value ([`Ekf::set_variance_accuracy`]).
pub const DEFAULT_VARIANCE_ACCURACY: f64 = 1e-6;

impl Ekf {
    /// The same filter with another variance accuracy (see
    /// [`set_variance_accuracy`](Self::set_variance_accuracy)).
    ///
    /// # Errors
    /// [`EkfError::InvalidTolerance`] outside (0, 0.5].
    pub fn with_variance_accuracy(mut self, tolerance: f64) -> Result<Self> {
        self.set_variance_accuracy(tolerance)?;
        Ok(self)
    }

    /// Sets the precision guard's tolerance: predict, update and insertion are refused
    /// ([`EkfError::PrecisionLoss`]) when the rounding-error bound of a variance they compute
    /// exceeds `tolerance` times it. The default, [`DEFAULT_VARIANCE_ACCURACY`] = 1e-6,
    /// does not bind on the pipeline's rooms and corridors (their largest ratio is ~7e-9)
    /// and refuses the updates f64 cannot carry out (such as 1e13 → 1e-6). It binds in a
    /// dense world after a fault: ~350 observations bringing an inflated pose variance of
    /// 0.25 m² to 2e-6 m² at once (a bound of 7e-6 of the variance); the pipeline then
    /// applies the block in parts (`vslam_map::UpdateConfig`). 1e-9 bounds each operation's
    /// rounding much more tightly (at the price of refusing updates that shrink a variance by
    /// more than ~10⁴–10⁶ at once); any value up to 0.5 keeps every variance positive.
    ///
    /// # Errors
    /// [`EkfError::InvalidTolerance`] outside (0, 0.5]; the filter is unchanged then.
    pub fn set_variance_accuracy(&mut self, tolerance: f64) -> Result<()> {
        if !(tolerance > 0.0 && tolerance <= 0.5) {
            return Err(EkfError::InvalidTolerance(tolerance));
        }
        self.variance_accuracy = tolerance;
        Ok(())
    }

    /// The precision guard's tolerance.
    pub fn variance_accuracy(&self) -> f64 {
        self.variance_accuracy
    }

    /// The guard of predict: P_RR' = G P_RR Gᵀ + Q (`prr`), before it is stored.
    pub(crate) fn guard_predict(
        &self,
        prr: MatRef<'_, f64>,
        g: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Result<()> {
        let parts = core::iter::once((g, 0..self.r));
        let tol = self.variance_accuracy;
        check_congruence(
            "predicted covariance",
            0,
            prr,
            parts,
            self.p.lower(),
            q,
            tol,
        )
    }

    /// The guard of an insertion: the new block's P_LL (`pll`), before it is stored.
    pub(crate) fn guard_insert(
        &self,
        pll: MatRef<'_, f64>,
        sources: &[(Block, MatRef<'_, f64>)],
        ranges: &[Range<usize>],
        added: MatRef<'_, f64>,
    ) -> Result<()> {
        let parts = sources.iter().map(|s| s.1).zip(ranges.iter().cloned());
        let (n, tol) = (self.dim(), self.variance_accuracy);
        check_congruence(
            "inserted covariance",
            n,
            pll,
            parts,
            self.p.lower(),
            added,
            tol,
        )
    }
}

/// γ_m = m·u / (1 − m·u): the relative error bound of a sum of m rounded products
/// (Higham, *Accuracy and Stability of Numerical Algorithms*, §3.1).
pub(crate) fn gamma(m: usize) -> f64 {
    let mu = m as f64 * (f64::EPSILON / 2.0);
    mu / (1.0 - mu)
}

/// Checks that `bound` ≤ `tolerance` × `value` for the variance `value` at state index
/// `index` (so any negative or NaN value is refused; a zero with a zero bound is kept).
#[inline]
pub(crate) fn check_bound(
    what: &str,
    index: usize,
    value: f64,
    bound: f64,
    tolerance: f64,
) -> Result<()> {
    if bound <= tolerance * value || (bound == 0.0 && value == 0.0) {
        Ok(())
    } else {
        Err(EkfError::PrecisionLoss {
            what: what.to_owned(),
            index,
            value,
            bound,
            tolerance,
        })
    }
}

/// Checks a computed variance `value` whose terms sum, in magnitude, to `magnitude` after
/// `ops` rounded operations: its bound γ_ops · magnitude may be at most `tolerance` of it.
#[inline]
pub(crate) fn check_variance(
    what: &str,
    index: usize,
    value: f64,
    magnitude: f64,
    ops: usize,
    tolerance: f64,
) -> Result<()> {
    check_bound(what, index, value, gamma(ops) * magnitude, tolerance)
}

/// (Σₗ |aₗ| √dₗ)²: a bound on |a| |P| |a|ᵀ for a row `a` over the diagonal entries `d` of a
/// positive semidefinite P (|Pₗₘ| ≤ √(Pₗₗ Pₘₘ)).
#[inline]
pub(crate) fn row_magnitude(a: impl Iterator<Item = (f64, f64)>) -> f64 {
    let s: f64 = a.map(|(al, dl)| al.abs() * dl.max(0.0).sqrt()).sum();
    s * s
}

/// The guard of a result J P Jᵀ + A (`value`, d×d) with J made of `parts` (a Jacobian over
/// the state indices of its range): predict (J = G on the robot block, A = Q) and
/// insertion (J over the sources, A the added covariance). Variance i is a sum of
/// 2 Σ dims + 1 rounded terms (J P, then (J P) Jᵀ, then + A) of magnitude
/// (Σ |Jᵢₗ| √Pₗₗ)² + Aᵢᵢ; errors name state index `first_index` + i.
pub(crate) fn check_congruence<'a>(
    what: &str,
    first_index: usize,
    value: MatRef<'_, f64>,
    parts: impl Iterator<Item = (MatRef<'a, f64>, Range<usize>)> + Clone,
    p: MatRef<'_, f64>,
    added: MatRef<'_, f64>,
    tolerance: f64,
) -> Result<()> {
    let ops = 2 * parts.clone().map(|(_, r)| r.len()).sum::<usize>() + 1;
    for i in 0..value.nrows() {
        let magnitude =
            row_magnitude(parts.clone().flat_map(|(j, range)| {
                range.enumerate().map(move |(l, s)| (j[(i, l)], p[(s, s)]))
            }));
        check_variance(
            what,
            first_index + i,
            value[(i, i)],
            magnitude + added[(i, i)],
            ops,
            tolerance,
        )?;
    }
    Ok(())
}
