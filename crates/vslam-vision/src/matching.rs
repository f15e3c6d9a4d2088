//! Active search: each mapped landmark's predicted pixel and innovation covariance (from
//! the filter) bound where its corner may be, and only the corners inside that χ²
//! ellipse are compared with the landmark's stored appearance.
//!
//! Rules, in order:
//! 1. A prediction whose `z` is not finite, or whose `S` is not finite or not positive
//!    definite, is skipped (no match, no error).
//! 2. Its candidates are the corners with a patch whose squared Mahalanobis distance
//!    `d² = (c − z)ᵀ S⁻¹ (c − z)` is at most `chi2_gate` and whose Euclidean distance
//!    from `z` is at most `max_search_px` (the ellipse, clipped to a disc when the
//!    filter is very uncertain). Nothing outside is ever chosen, however similar.
//! 3. The best candidate by NCC must score at least `min_score` and pass the ratio
//!    test against the second-best candidate of the same ellipse (see
//!    [`MatchOptions::ratio`]).
//! 4. One-to-one: a corner that is the accepted best of several predictions goes to the
//!    highest score (ties: the smaller `d²`, then the lower prediction index); the other
//!    predictions get **no match** this frame. Their next candidate is not tried: the
//!    ratio test has just said that it is clearly worse than a corner now known to
//!    belong to another landmark, so it is more likely wrong than right.
//!
//! Corners are indexed by their column, so each prediction visits only the corners in
//! its ellipse's column range.

use crate::assign::{Proposal, Ranking, XIndex, check_len, check_radii, check_score_ratio};
use crate::error::VisionError;
use crate::harris::Corner;
use crate::patch::{Patch, ncc};
use nalgebra::{Matrix2, Vector2};

/// A landmark's predicted measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// The landmark's id (carried for the caller; not used by the search).
    pub id: u64,
    /// The predicted pixel, in the crate's pixel convention.
    pub z: Vector2<f64>,
    /// The innovation covariance `S = H P Hᵀ + R`, in px².
    pub s: Matrix2<f64>,
}

/// Options of [`match_predictions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchOptions {
    /// The gate on `d²`, > 0. Default 9.21 (χ² with 2 degrees of freedom, 99 %).
    pub chi2_gate: f64,
    /// Smallest NCC of an accepted match, in [−1, 1]. Default 0.8.
    pub min_score: f32,
    /// The ratio test, in (0, 1]: the best candidate (score `s₁`) is accepted only if its
    /// patch distance `d = √(2(1 − ncc))` is below `ratio` times the second-best's,
    /// i.e. `1 − s₁ < ratio² · (1 − s₂)`. A lone candidate passes. Default 0.9: for
    /// example `s₁ = 0.95` needs `s₂ < 0.938`, `s₁ = 0.9` needs `s₂ < 0.877`; two equal
    /// scores never pass. (A ratio of the raw scores would mean little for NCC, which
    /// crowds near 1 and may be negative.)
    pub ratio: f32,
    /// Largest distance in pixels from the prediction searched, > 0: the ellipse is
    /// clipped to this disc, so a very uncertain landmark does not search the whole
    /// image. Default 60.
    pub max_search_px: f64,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self {
            chi2_gate: 9.21,
            min_score: 0.8,
            ratio: 0.9,
            max_search_px: 60.0,
        }
    }
}

impl MatchOptions {
    /// Checks every option; the error names the first invalid one and its value.
    pub fn validate(&self) -> Result<(), VisionError> {
        if !(self.chi2_gate > 0.0 && self.chi2_gate.is_finite()) {
            return Err(VisionError::InvalidOption {
                name: "matching.chi2_gate",
                value: self.chi2_gate,
                reason: "must be a finite gate > 0",
            });
        }
        if !(self.max_search_px > 0.0 && self.max_search_px.is_finite()) {
            return Err(VisionError::InvalidOption {
                name: "matching.max_search_px",
                value: self.max_search_px,
                reason: "must be a finite distance > 0",
            });
        }
        check_score_ratio(
            "matching.min_score",
            self.min_score,
            "matching.ratio",
            self.ratio,
        )
    }
}

/// A prediction matched to a corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Index into the predictions.
    pub prediction: usize,
    /// Index into the corners.
    pub corner: usize,
    /// The NCC of the corner's patch with the landmark's template.
    pub score: f32,
    /// The corner's squared Mahalanobis distance from the prediction.
    pub mahalanobis2: f64,
}

/// The gate of one prediction: `S⁻¹` and the search box's half-widths.
struct Gate {
    z: Vector2<f64>,
    s_inv: Matrix2<f64>,
    half: Vector2<f64>,
}

impl Gate {
    /// `None` if `z` or `S` is not finite or `S` (symmetrized) is not positive definite.
    fn new(p: &Prediction, opts: &MatchOptions) -> Option<Gate> {
        if !(p.z.iter().all(|v| v.is_finite()) && p.s.iter().all(|v| v.is_finite())) {
            return None;
        }
        let s = (p.s + p.s.transpose()) * 0.5;
        let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(0, 1)];
        if !(s[(0, 0)] > 0.0 && det > 0.0) {
            return None;
        }
        let s_inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(0, 1)], s[(0, 0)]) / det;
        if !s_inv.iter().all(|v| v.is_finite()) {
            return None;
        }
        // The ellipse's extent along each axis is √(gate · S_ii).
        let half = Vector2::new(
            (opts.chi2_gate * s[(0, 0)]).sqrt().min(opts.max_search_px),
            (opts.chi2_gate * s[(1, 1)]).sqrt().min(opts.max_search_px),
        );
        Some(Gate {
            z: p.z,
            s_inv,
            half,
        })
    }

    /// `d²` of a corner inside the gate, `None` outside.
    fn d2(&self, c: &Corner, opts: &MatchOptions) -> Option<f64> {
        let d = Vector2::new(c.x, c.y) - self.z;
        if d.y.abs() > self.half.y || d.norm_squared() > opts.max_search_px.powi(2) {
            return None;
        }
        let d2 = (d.transpose() * self.s_inv * d)[(0, 0)];
        (d2 <= opts.chi2_gate).then_some(d2)
    }
}

/// Matches each prediction to at most one corner by active search (see the module
/// documentation for the rules). `templates[i]` is prediction `i`'s stored appearance;
/// `patches[j]` is corner `j`'s (from [`crate::describe`]). The matches are returned by
/// increasing prediction index.
///
/// Errors: invalid options; `templates` or `patches` of the wrong length; a template or
/// a corner patch whose radius differs from the first template's.
pub fn match_predictions(
    predictions: &[Prediction],
    templates: &[&Patch],
    corners: &[Corner],
    patches: &[Option<Patch>],
    opts: &MatchOptions,
) -> Result<Vec<Match>, VisionError> {
    opts.validate()?;
    check_len(
        "templates",
        templates.len(),
        predictions.len(),
        "prediction",
    )?;
    check_len("patches", patches.len(), corners.len(), "corner")?;
    let Some(radius) = templates.first().map(|t| t.radius()) else {
        return Ok(Vec::new());
    };
    for (i, t) in templates.iter().enumerate() {
        if t.radius() != radius {
            return Err(VisionError::PatchRadiusMismatch {
                what: format!("template {i}"),
                found: t.radius(),
                expected: radius,
            });
        }
    }
    check_radii(patches, radius)?;
    let index = XIndex::new(corners, patches, |_| true);
    let mut proposals = Vec::new();
    for (i, (p, template)) in predictions.iter().zip(templates).enumerate() {
        let Some(gate) = Gate::new(p, opts) else {
            continue;
        };
        let mut ranking = Ranking::default();
        for j in index.in_columns(gate.z.x - gate.half.x, gate.z.x + gate.half.x) {
            let (Some(d2), Some(patch)) = (gate.d2(&corners[j], opts), &patches[j]) else {
                continue;
            };
            ranking.offer(j, ncc(template, patch), d2);
        }
        if let Some((corner, score, distance)) = ranking.accepted(opts.min_score, opts.ratio) {
            proposals.push(Proposal {
                searcher: i,
                corner,
                score,
                distance,
            });
        }
    }
    Ok(crate::assign::one_to_one(proposals, corners.len())
        .into_iter()
        .map(|p| Match {
            prediction: p.searcher,
            corner: p.corner,
            score: p.score,
            mahalanobis2: p.distance,
        })
        .collect())
}
