//! What the matcher and the tracker share: a spatial index of the corners, the best and
//! second-best candidate of a search with its ratio test, the one-to-one assignment, and
//! the checks of their inputs.

use crate::error::VisionError;
use crate::harris::Corner;
use crate::patch::Patch;

/// The corners that can be candidates (finite position, a patch, not excluded), sorted
/// by `x`, so that a search visits only those in its column range.
pub(crate) struct XIndex {
    /// `(x, corner index)`, sorted by `x`.
    entries: Vec<(f64, usize)>,
}

impl XIndex {
    /// Indexes the corners `i` with a patch, a finite position and `usable(i)`.
    pub(crate) fn new(
        corners: &[Corner],
        patches: &[Option<Patch>],
        usable: impl Fn(usize) -> bool,
    ) -> Self {
        let mut entries: Vec<(f64, usize)> = corners
            .iter()
            .zip(patches)
            .enumerate()
            .filter(|(i, (c, p))| p.is_some() && c.x.is_finite() && c.y.is_finite() && usable(*i))
            .map(|(i, (c, _))| (c.x, i))
            .collect();
        entries.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        Self { entries }
    }

    /// The indexed corners with `lo ≤ x ≤ hi`, by increasing `x`.
    pub(crate) fn in_columns(&self, lo: f64, hi: f64) -> impl Iterator<Item = usize> + '_ {
        let start = self.entries.partition_point(|e| e.0 < lo);
        self.entries[start..]
            .iter()
            .take_while(move |e| e.0 <= hi)
            .map(|e| e.1)
    }
}

/// The best and the second-best score of a search.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Ranking {
    /// The best candidate: `(corner, score, distance measure)`.
    pub best: Option<(usize, f32, f64)>,
    /// The second-best score.
    pub second: Option<f32>,
}

impl Ranking {
    /// Adds a candidate; equal scores keep the earlier candidate first.
    pub(crate) fn offer(&mut self, corner: usize, score: f32, distance: f64) {
        match self.best {
            Some((_, b, _)) if score <= b => {
                if self.second.is_none_or(|s| score > s) {
                    self.second = Some(score);
                }
            }
            _ => {
                self.second = self.best.map(|b| b.1);
                self.best = Some((corner, score, distance));
            }
        }
    }

    /// The best candidate if it passes `min_score` and the ratio test.
    pub(crate) fn accepted(&self, min_score: f32, ratio: f32) -> Option<(usize, f32, f64)> {
        let best = self.best?;
        (best.1 >= min_score && self.second.is_none_or(|s| passes_ratio(best.1, s, ratio)))
            .then_some(best)
    }
}

/// The ratio test on NCC scores: the distance between two normalized patches is
/// `d = √(2(1 − ncc))`, and the best candidate is distinct when `d₁ < ratio · d₂`, i.e.
/// `1 − s₁ < ratio² · (1 − s₂)`. Equal scores never pass (for `ratio ≤ 1`).
pub(crate) fn passes_ratio(best: f32, second: f32, ratio: f32) -> bool {
    (1.0 - best) < ratio * ratio * (1.0 - second)
}

/// One proposal of a search: the searcher, its best corner, its score and a secondary
/// key (smaller is better: the Mahalanobis or Euclidean distance).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Proposal {
    pub searcher: usize,
    pub corner: usize,
    pub score: f32,
    pub distance: f64,
}

/// Makes the proposals one-to-one: a corner proposed by several searchers goes to the
/// highest score (then the smaller distance, then the lower searcher index); the others
/// get nothing. Returns the kept proposals by increasing searcher index.
pub(crate) fn one_to_one(mut proposals: Vec<Proposal>, corners: usize) -> Vec<Proposal> {
    proposals.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.distance.total_cmp(&b.distance))
            .then(a.searcher.cmp(&b.searcher))
    });
    let mut claimed = vec![false; corners];
    proposals.retain(|p| !std::mem::replace(&mut claimed[p.corner], true));
    proposals.sort_by_key(|p| p.searcher);
    proposals
}

/// Checks that `found == expected` for a parallel argument.
pub(crate) fn check_len(
    name: &'static str,
    found: usize,
    expected: usize,
    per: &'static str,
) -> Result<(), VisionError> {
    if found == expected {
        Ok(())
    } else {
        Err(VisionError::LengthMismatch {
            name,
            found,
            expected,
            per,
        })
    }
}

/// Checks that every corner patch has the radius `radius` of the patches it is compared
/// with.
pub(crate) fn check_radii(patches: &[Option<Patch>], radius: u32) -> Result<(), VisionError> {
    for (i, p) in patches.iter().enumerate() {
        if let Some(p) = p
            && p.radius() != radius
        {
            return Err(VisionError::PatchRadiusMismatch {
                what: format!("corner {i}"),
                found: p.radius(),
                expected: radius,
            });
        }
    }
    Ok(())
}

/// Checks that a score threshold lies in [−1, 1] and a ratio in (0, 1].
pub(crate) fn check_score_ratio(
    score_name: &'static str,
    score: f32,
    ratio_name: &'static str,
    ratio: f32,
) -> Result<(), VisionError> {
    if !(-1.0..=1.0).contains(&score) {
        return Err(VisionError::InvalidOption {
            name: score_name,
            value: f64::from(score),
            reason: "must be an NCC score in [-1, 1]",
        });
    }
    if !(ratio > 0.0 && ratio <= 1.0) {
        return Err(VisionError::InvalidOption {
            name: ratio_name,
            value: f64::from(ratio),
            reason: "must be 0 < ratio <= 1",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ranking_keeps_the_best_two_scores() {
        let mut r = Ranking::default();
        for (c, s) in [(0, 0.5), (1, 0.9), (2, 0.7), (3, 0.9)] {
            r.offer(c, s, 0.0);
        }
        assert_eq!(r.best.map(|b| b.0), Some(1));
        assert_eq!(r.second, Some(0.9));
        assert_eq!(r.accepted(0.8, 0.9), None, "a tie is ambiguous");
        let mut r = Ranking::default();
        r.offer(4, 0.99, 0.0);
        r.offer(5, 0.6, 0.0);
        assert_eq!(r.accepted(0.8, 0.9).map(|b| b.0), Some(4));
        assert_eq!(r.accepted(0.995, 0.9), None, "below min_score");
    }

    #[test]
    fn the_ratio_test_is_on_patch_distances() {
        // d₁/d₂ = √(0.05/0.07) ≈ 0.845 < 0.9; √(0.05/0.06) ≈ 0.913 > 0.9.
        assert!(passes_ratio(0.95, 0.93, 0.9));
        assert!(!passes_ratio(0.95, 0.94, 0.9));
        assert!(passes_ratio(1.0, 0.99, 0.9));
        assert!(!passes_ratio(1.0, 1.0, 1.0));
    }

    #[test]
    fn one_to_one_gives_a_contested_corner_to_the_higher_score() {
        let p = |searcher, corner, score| Proposal {
            searcher,
            corner,
            score,
            distance: 0.0,
        };
        let kept = one_to_one(vec![p(0, 7, 0.85), p(1, 7, 0.95), p(2, 3, 0.9)], 8);
        let pairs: Vec<(usize, usize)> = kept.iter().map(|k| (k.searcher, k.corner)).collect();
        assert_eq!(pairs, vec![(1, 7), (2, 3)]);
    }
}
