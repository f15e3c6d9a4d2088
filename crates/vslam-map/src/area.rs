//! The compressed EKF in the pipeline (Guivant & Nebot, IEEE T-RA 2001): with
//! [`SlamConfig::compressed`](crate::SlamConfig::compressed) set, the pipeline's stages
//! run on a local filter over the robot, every pose clone and the landmarks near the
//! robot ([`vslam_ekf::Ekf::open_area`]), so that a step costs O(n_a²) in the area's size
//! whatever the map's; the full filter is parked, and brought up to date exactly (the
//! global update, one pass over P) when the robot leaves the area, before a landmark
//! outside it is removed, and on request ([`Slam::synchronize`](crate::Slam::synchronize)).
//!
//! Inside an area the filter is exactly the full EKF's restricted to the area: the only
//! difference from running without it is what the area leaves out. Observations of
//! mapped landmarks outside the open area are not used (they are counted in
//! [`StepReport::outside_area`](crate::StepReport::outside_area), neither matched nor
//! buffered); with an area larger than the sensor's range plus `leave_m` there are none,
//! and the run equals the full filter's to rounding (`tests/compressed.rs`).

use serde::{Deserialize, Serialize};
use vslam_ekf::{Area, BlockEstimate, BlockKind, Ekf};

use crate::state::MapState;
use crate::{LandmarkId, MapError};

/// The compressed mode's options (off unless given: `SlamConfig::compressed`).
///
/// An area opens only where it can pay: when it holds less than half of the state (its
/// local filter carries a tracker as large as itself, so one of half the state or more
/// costs at least the full filter's step); until then the steps run on the full filter.
///
/// Keep `radius_m` above the sensor's range plus `leave_m`: a landmark outside the area
/// that comes into view is not used until the next area, and a front end that does not
/// label its features (images) then maps it again. The default room from rendered images
/// with `radius_m = 4, leave_m = 1` (the camera sees 9 m) ended with 82 duplicate
/// landmarks of 180 instead of 4 (2026-12-18; 91 before areas of half the state stopped
/// opening).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompressedConfig {
    /// An area holds the landmarks whose point lies within this distance \[m\] of the
    /// robot (in the plane) when it opens, and those without a point (an inverse depth
    /// through zero); finite, > `leave_m`.
    pub radius_m: f64,
    /// The area is closed (the global update) and a new one opened at the first step
    /// that starts this far \[m\] from where it opened; finite, > 0.
    pub leave_m: f64,
}

impl Default for CompressedConfig {
    /// 10 m and 1 m (not tuned).
    fn default() -> Self {
        Self {
            radius_m: 10.0,
            leave_m: 1.0,
        }
    }
}

impl CompressedConfig {
    /// Checks both distances; the error names the dotted key.
    ///
    /// # Errors
    /// [`MapError::InvalidConfig`].
    pub fn validate(&self) -> Result<(), MapError> {
        let invalid = |name, value, reason| {
            Err(MapError::InvalidConfig {
                name,
                value,
                reason,
            })
        };
        if !(self.leave_m.is_finite() && self.leave_m > 0.0) {
            return invalid("compressed.leave_m", self.leave_m, "must be finite and > 0");
        }
        if !(self.radius_m.is_finite() && self.radius_m > self.leave_m) {
            return invalid(
                "compressed.radius_m",
                self.radius_m,
                "must be finite and larger than compressed.leave_m",
            );
        }
        Ok(())
    }
}

/// The full filter while an area is open, with the area and where it opened.
#[derive(Debug, Clone)]
pub(crate) struct Parked {
    pub(crate) full: Ekf,
    pub(crate) area: Area,
    centre: [f64; 2],
}

impl<const R: usize> MapState<R> {
    /// Closes the open area, if any (the global update): the full filter, brought up to
    /// date, becomes the filter again. Returns whether one was open.
    ///
    /// # Errors
    /// The estimator's refusal ([`vslam_ekf::EkfError::PrecisionLoss`] and the like); the
    /// area stays open and nothing changes.
    pub(crate) fn close_area(&mut self) -> Result<bool, MapError> {
        let Some(mut parked) = self.parked.take() else {
            return Ok(false);
        };
        match parked.full.close_area(&self.ekf, &parked.area) {
            Ok(()) => {
                self.ekf = parked.full;
                Ok(true)
            }
            Err(e) => {
                self.parked = Some(parked);
                Err(e.into())
            }
        }
    }

    /// At the start of a step in compressed mode: closes the open area if the robot has
    /// gone `leave_m` from where it opened, and opens one if none is open, over every
    /// clone and the landmarks within `radius_m` (`point`: a landmark's position in the
    /// plane from its block's mean, `None` without one). Returns whether an area closed.
    ///
    /// # Errors
    /// Those of [`close_area`](Self::close_area) (nothing changes) and of opening one (an
    /// area closed just before stays closed: the same estimate, the full filter).
    pub(crate) fn sync_area(
        &mut self,
        config: Option<&CompressedConfig>,
        point: impl Fn(&[f64]) -> Option<[f64; 2]>,
    ) -> Result<bool, MapError> {
        let Some(c) = config else {
            return Ok(false);
        };
        let here = {
            let r = self.ekf.robot_mean();
            [r[0], r[1]]
        };
        let dist = |a: [f64; 2]| (a[0] - here[0]).hypot(a[1] - here[1]);
        let leaving = self
            .parked
            .as_ref()
            .is_some_and(|p| dist(p.centre) > c.leave_m);
        let closed = leaving && self.close_area()?;
        if self.parked.is_none() {
            let mut blocks = Vec::new();
            let mut area_dim = self.ekf.robot_dim();
            for (id, kind) in self.ekf.blocks() {
                let near = match kind {
                    BlockKind::Clone => true,
                    BlockKind::Landmark => {
                        let mean = self.ekf.block_mean(id)?;
                        point(mean).is_none_or(|p| dist(p) <= c.radius_m)
                    }
                };
                if near {
                    blocks.push(id);
                    area_dim += self.ekf.block_dim(id)?;
                }
            }
            // The local filter carries a tracker as large as the area (`Ekf::open_area`):
            // its step costs ∝ (2 n_a)², the full filter's ∝ n². An area of half the
            // state or more cannot be cheaper (nor can one that leaves nothing out):
            // this step runs on the full filter, and the next one tries again.
            if 2 * area_dim >= self.ekf.dim() {
                return Ok(closed);
            }
            let (local, area) = self.ekf.open_area(&blocks)?;
            let full = std::mem::replace(&mut self.ekf, local);
            self.parked = Some(Box::new(Parked {
                full,
                area,
                centre: here,
            }));
        }
        Ok(closed)
    }

    /// The means and covariances of landmarks outside the open area, read exactly from
    /// the parked full filter and the area (ψ once); empty without an open area.
    pub(crate) fn passive_estimates(
        &self,
        ids: &[LandmarkId],
    ) -> Result<Vec<BlockEstimate>, MapError> {
        match &self.parked {
            Some(p) if !ids.is_empty() => Ok(p.area.passive_blocks(&p.full, &self.ekf, ids)?),
            _ => Ok(Vec::new()),
        }
    }

    /// The mean and covariance of a mapped landmark: from the filter, or — outside an
    /// open area — read exactly from the parked full filter and the area.
    pub(crate) fn landmark_estimate(&self, id: LandmarkId) -> Result<BlockEstimate, MapError> {
        if let (false, Some(p)) = (self.ekf.contains(id), &self.parked) {
            return Ok(p.area.passive_block(&p.full, &self.ekf, id)?);
        }
        let cov = self.ekf.marginal_covariance(&[vslam_ekf::Block::Id(id)])?;
        let mean = self.ekf.block_mean(id)?.to_vec();
        Ok(BlockEstimate { mean, cov })
    }
}
