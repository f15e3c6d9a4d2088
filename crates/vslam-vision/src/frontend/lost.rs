//! The front end's wide search for the landmarks not found inside their ellipses when
//! most of them are not: the odometry has probably failed, and the predictions are off.

use std::collections::HashSet;

use crate::VisionError;
use crate::harris::Corner;
use crate::matching::{Match, MatchOptions, Prediction, match_predictions};
use crate::patch::Patch;

/// When most searched landmarks are not found inside their ellipses, the odometry has
/// probably failed (a slip, a lift) and the predictions are off: the ones not found are
/// then looked for by appearance alone in a wide disc, and the pipeline's gate and fault
/// recovery judge the matches (they fail the gate, the recovery inflates the pose, the
/// association accepts those that agree).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LostSearch {
    /// At least this many landmarks must have been searched.
    pub min_searched: usize,
    /// Lost when fewer than this fraction of them were found, in (0, 1].
    pub found_fraction: f64,
    /// Radius of the wide search \[px\].
    pub radius_px: f64,
    /// Minimum NCC of a wide-search match (above the ellipse search's: appearance alone
    /// decides here).
    pub min_score: f32,
}

impl Default for LostSearch {
    fn default() -> Self {
        Self {
            min_searched: 4,
            found_fraction: 0.34,
            radius_px: 150.0,
            min_score: 0.95,
        }
    }
}

impl LostSearch {
    /// Checks the values; errors name the field.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] naming the field.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |name, value: f64, reason| VisionError::InvalidOption {
            name,
            value,
            reason,
        };
        if !(self.found_fraction > 0.0 && self.found_fraction <= 1.0) {
            return Err(bad(
                "lost.found_fraction",
                self.found_fraction,
                "must be in (0, 1]",
            ));
        }
        if !(self.radius_px > 0.0 && self.radius_px <= 10_000.0) {
            return Err(bad(
                "lost.radius_px",
                self.radius_px,
                "must be in (0, 10000]",
            ));
        }
        if !(self.min_score > -1.0 && self.min_score <= 1.0) {
            return Err(bad(
                "lost.min_score",
                f64::from(self.min_score),
                "must be in (-1, 1]",
            ));
        }
        Ok(())
    }
}

/// The wide search of [`LostSearch`] for the predictions `matches` did not find, over the
/// corners it did not take; indices as `matches`'.
pub(super) fn wide_search(
    searched: &[Prediction],
    templates: &[&Patch],
    corners: &[Corner],
    patches: &[Option<Patch>],
    matches: &[Match],
    options: &MatchOptions,
    lost: &LostSearch,
) -> Result<Vec<Match>, VisionError> {
    let found: HashSet<usize> = matches.iter().map(|m| m.prediction).collect();
    let taken: HashSet<usize> = matches.iter().map(|m| m.corner).collect();
    let missing: Vec<usize> = (0..searched.len()).filter(|i| !found.contains(i)).collect();
    let free: Vec<usize> = (0..corners.len()).filter(|i| !taken.contains(i)).collect();
    // A disc of the radius as the χ² ellipse of an isotropic S.
    let wide = MatchOptions {
        min_score: lost.min_score,
        max_search_px: lost.radius_px,
        ..*options
    };
    let s = nalgebra::Matrix2::identity() * (lost.radius_px.powi(2) / wide.chi2_gate);
    let predictions: Vec<Prediction> = missing
        .iter()
        .map(|&i| Prediction { s, ..searched[i] })
        .collect();
    let their_templates: Vec<&Patch> = missing.iter().map(|&i| templates[i]).collect();
    let free_corners: Vec<Corner> = free.iter().map(|&i| corners[i]).collect();
    let free_patches: Vec<Option<Patch>> = free.iter().map(|&i| patches[i].clone()).collect();
    let wide_matches = match_predictions(
        &predictions,
        &their_templates,
        &free_corners,
        &free_patches,
        &wide,
    )?;
    Ok(wide_matches
        .into_iter()
        .map(|m| Match {
            prediction: missing[m.prediction],
            corner: free[m.corner],
            ..m
        })
        .collect())
}
