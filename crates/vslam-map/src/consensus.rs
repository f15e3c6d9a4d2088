//! Options of the consensus test on a step's matched observations: one-point RANSAC
//! (Civera, Grasa, Davison & Montiel, "1-Point RANSAC for Extended Kalman Filtering",
//! JFR 27(5), 2010), a rejection of outliers beyond each observation's own gate.
//!
//! The gate judges each observation alone against the prior, whose uncertainty is large
//! enough to let a wrong match through when the pose is uncertain. Every matched
//! observation is instead tried as a hypothesis: the filter updated by it alone (its mean
//! only, O(dim²) in the matched blocks), every other observation's residual there,
//! linearized, whitened by its measurement noise alone. The hypothesis with the most
//! observations within the χ² bound of [`ConsensusConfig::inlier_probability`] wins; its
//! inliers make the step's update, and each other observation gets a second chance after
//! it — linearized at the updated estimate and gated there as usual (Civera's "rescue" of
//! high-innovation inliers).
//!
//! ```
//! use vslam_map::{ConsensusConfig, SlamConfig};
//!
//! let config = SlamConfig { consensus: Some(ConsensusConfig::default()), ..SlamConfig::default() };
//! config.validate()?;
//! let bad = ConsensusConfig { inlier_probability: 1.0, ..ConsensusConfig::default() };
//! let config = SlamConfig { consensus: Some(bad), ..SlamConfig::default() };
//! assert!(config.validate().is_err());
//! # Ok::<(), vslam_map::MapError>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::MapError;

/// The consensus test's options (off unless given: `SlamConfig::consensus`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsensusConfig {
    /// Fewest matched observations in a step for the test to run (≥ 3; with fewer, no
    /// hypothesis can be outvoted).
    pub min_matches: usize,
    /// Most hypotheses tried (≥ 1): every matched observation when there are no more,
    /// otherwise this many spread evenly over them (deterministic, no random draw).
    pub max_hypotheses: usize,
    /// Probability of the inlier bound, in (0, 1): an observation is an inlier of a
    /// hypothesis when its whitened residual there is within the χ² quantile of its
    /// dimension (0.99 in two dimensions: 3.0 σ of the measurement noise).
    pub inlier_probability: f64,
}

impl Default for ConsensusConfig {
    /// 5 matches, 100 hypotheses, 0.99.
    fn default() -> Self {
        Self {
            min_matches: 5,
            max_hypotheses: 100,
            inlier_probability: 0.99,
        }
    }
}

impl ConsensusConfig {
    /// Checks every option; the error names the dotted key.
    ///
    /// # Errors
    /// [`MapError::InvalidConfig`].
    pub fn validate(&self) -> Result<(), MapError> {
        let invalid = |name, value: usize, reason| {
            Err(MapError::InvalidConfig {
                name,
                value: value as f64,
                reason,
            })
        };
        if self.min_matches < 3 {
            return invalid("consensus.min_matches", self.min_matches, "must be ≥ 3");
        }
        if self.max_hypotheses == 0 {
            return invalid("consensus.max_hypotheses", 0, "must be ≥ 1");
        }
        let p = self.inlier_probability;
        if !(p > 0.0 && p < 1.0) {
            return Err(MapError::InvalidConfig {
                name: "consensus.inlier_probability",
                value: p,
                reason: "must be in (0, 1)",
            });
        }
        Ok(())
    }
}
