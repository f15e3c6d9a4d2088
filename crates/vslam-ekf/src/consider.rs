//! Held ("consider") components: the Schmidt–Kalman filter's way of keeping some states
//! out of a sequence of updates without dropping their correlations.
//!
//! [`Ekf::hold`] takes a snapshot of some components of one block (their means and their
//! marginal covariance); the updates that follow are ordinary; [`Ekf::release`] puts the
//! held means back and adds back to their covariance what the updates took from it. The
//! result is exactly the Schmidt–Kalman update: every other component and every
//! cross-covariance is updated with the optimal gain, the held components with a zero
//! gain (x_c and P_cc unchanged). With K = [K_a; 0] the Joseph form gives
//! P⁺_aa = P_aa − K_a S K_aᵀ and P⁺_ac = P_ac − K_a (H P)_c, the optimal update's, and
//! P⁺_cc = P_cc; so the released covariance is the optimal one plus K_c S K_cᵀ in the held
//! block, positive semidefinite whenever the optimal one is.
//!
//! The pipeline holds the odometry's calibration states (scale factors, a bias) while a
//! fault is suspected: a slip's readings are not evidence about the wheels' scale.
//!
//! ```
//! use vslam_ekf::{Block, Ekf, Observations, faer::mat};
//! // A robot (x, s) whose second component is a parameter correlated with the first.
//! let mut ekf = Ekf::new(&[0.0, 1.0], mat![[1.0, 0.5], [0.5, 1.0]].as_ref(), &[])?;
//! let held = ekf.hold(Block::Robot, &[1])?;
//! // x is measured at 2 with unit noise: innovation 2, S = 2.
//! let mut obs = Observations::new();
//! obs.push(&[2.0], &[(Block::Robot, mat![[1.0, 0.0]].as_ref())], mat![[1.0]].as_ref())?;
//! ekf.update(&obs)?;
//! assert!((ekf.mean()[1] - 1.5).abs() < 1e-12); // the optimal gain moves s too
//! ekf.release(held)?;
//! // x is updated as usual (gain 1/2), s and its variance are not.
//! assert!((ekf.mean()[0] - 1.0).abs() < 1e-12);
//! assert_eq!(ekf.mean()[1], 1.0);
//! let p = ekf.covariance();
//! assert!((p[(0, 0)] - 0.5).abs() < 1e-12 && (p[(1, 0)] - 0.25).abs() < 1e-12);
//! assert!((p[(1, 1)] - 1.0).abs() < 1e-12);
//! # Ok::<(), vslam_ekf::EkfError>(())
//! ```

use faer::Mat;

use crate::error::{EkfError, Result};
use crate::validate::check_psd;
use crate::{Block, Ekf};

/// Relative size of a held variance below which a difference is rounding (64 ulps).
const ROUNDING: f64 = 64.0 * f64::EPSILON;

/// Components of one block held by [`Ekf::hold`], to be given back to
/// [`Ekf::release`].
#[derive(Debug, Clone, PartialEq)]
#[must_use = "held components change nothing until they are released"]
pub struct Held {
    block: Block,
    /// The block's range in the state when held.
    start: usize,
    len: usize,
    /// Component indices within the block.
    components: Vec<usize>,
    mean: Vec<f64>,
    /// Their marginal covariance, k×k.
    cov: Mat<f64>,
}

impl Held {
    /// The held components (indices within their block).
    pub fn components(&self) -> &[usize] {
        &self.components
    }
}

impl Ekf {
    /// Holds `components` of `block` (indices within the block) through the updates that
    /// follow, until [`Ekf::release`]: see the module documentation. O(k²); the filter is
    /// not changed.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`]; [`EkfError::InvalidComponent`] for an index outside
    /// the block or given twice.
    pub fn hold(&self, block: impl Into<Block>, components: &[usize]) -> Result<Held> {
        let block = block.into();
        let range = self.block_range(block)?;
        for (n, &c) in components.iter().enumerate() {
            if c >= range.len() || components[..n].contains(&c) {
                return Err(EkfError::InvalidComponent {
                    what: "held components".to_owned(),
                    index: c,
                    dim: range.len(),
                });
            }
        }
        let p = self.covariance();
        let at = |c: usize| range.start + c;
        Ok(Held {
            block,
            start: range.start,
            len: range.len(),
            components: components.to_vec(),
            mean: components.iter().map(|&c| self.x[at(c)]).collect(),
            cov: Mat::from_fn(components.len(), components.len(), |i, j| {
                p[(at(components[i]), at(components[j]))]
            }),
        })
    }

    /// Releases held components: their means become the held ones again and their
    /// covariance is raised back to the held one (what the updates since
    /// [`Ekf::hold`] took from it is added back). O(k²) and the block's mean.
    ///
    /// # Errors
    /// [`EkfError::StaleHold`] if the block no longer sits where it was held;
    /// [`EkfError::NotPositiveSemidefinite`] if the covariance to add back is not one —
    /// the held components' covariance grew since they were held (a prediction in
    /// between), which the Schmidt update does not cover. The filter is unchanged on error.
    pub fn release(&mut self, held: Held) -> Result<()> {
        let range = self
            .block_range(held.block)
            .map_err(|_| EkfError::StaleHold)?;
        if range.start != held.start || range.len() != held.len {
            return Err(EkfError::StaleHold);
        }
        let k = held.components.len();
        let p = self.covariance();
        let at = |c: usize| range.start + held.components[c];
        let mut back = Mat::from_fn(k, k, |i, j| held.cov[(i, j)] - p[(at(i), at(j))]);
        let what = "covariance added back to held components";
        // Within rounding of the held variance there is nothing to give back: a component
        // the updates did not reach may come back an ulp or two off either way.
        let rounding = |i: usize| ROUNDING * held.cov[(i, i)];
        if let Some(i) = (0..k).find(|&i| back[(i, i)] < -rounding(i)) {
            return Err(EkfError::NotPositiveSemidefinite {
                what: what.to_owned(),
                eigenvalue: back[(i, i)],
                largest: (0..k).map(|j| back[(j, j)]).fold(0.0, f64::max),
            });
        }
        let untouched: Vec<usize> = (0..k).filter(|&i| back[(i, i)] <= rounding(i)).collect();
        for i in untouched {
            for j in 0..k {
                back[(i, j)] = 0.0;
                back[(j, i)] = 0.0;
            }
        }
        check_psd(what, back.as_ref())?;
        let mut added = Mat::<f64>::zeros(held.len, held.len);
        for i in 0..k {
            for j in 0..k {
                added[(held.components[i], held.components[j])] = back[(i, j)];
            }
        }
        let mut mean = self.x[range.clone()].to_vec();
        for (i, &c) in held.components.iter().enumerate() {
            mean[c] = held.mean[i];
        }
        self.inflate(held.block, added.as_ref())?;
        // Cannot fail: same length, finite (the held values were the filter's own).
        self.set_block_mean(held.block, &mean)
    }
}
