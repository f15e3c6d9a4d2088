//! Stage 3b: which matched observations the update uses. First the step's budget
//! ([`SlamConfig::max_updates`]): over it, the observations with the largest innovation
//! covariance (trace of S) are kept; then the consensus test ([`consensus::screen`]) on
//! what is left.

use vslam_ekf::{Ekf, Observations};

use crate::SlamConfig;
use crate::stages::associate::{Matched, Matches};
use crate::stages::consensus;

/// Applies the budget, then the consensus test (unless `fault_suspected`), to `matches`
/// (their linearizations are `lin`, same order); returns what the consensus test held out.
pub(crate) fn run(
    config: &SlamConfig,
    ekf: &Ekf,
    matches: &mut Matches,
    lin: &mut Observations,
    fault_suspected: bool,
) -> Vec<Matched> {
    if let Some(max) = config.max_updates {
        budget(max.get(), ekf, matches, lin);
    }
    consensus::screen(
        config.consensus.as_ref(),
        ekf,
        matches,
        lin,
        fault_suspected,
    )
}

/// Keeps the `max` matched observations with the largest trace of S (ties: the earlier
/// observation), moving the others to [`Matches::over_budget`]. An observation whose S
/// the filter cannot form ranks last (the update would refuse it anyway). A batch that
/// does not line up with `matches` is left whole.
fn budget(max: usize, ekf: &Ekf, matches: &mut Matches, lin: &mut Observations) {
    let n = matches.matched.len();
    if n <= max || lin.len() != n {
        return;
    }
    // An S the filter cannot form ranks last.
    let trace = |i: usize| {
        ekf.observation_covariance(lin, i)
            .ok()
            .map(|s| (0..s.nrows()).map(|d| s[(d, d)]).sum::<f64>())
            .filter(|t| t.is_finite())
            .unwrap_or(f64::NEG_INFINITY)
    };
    let traces: Vec<f64> = (0..n).map(trace).collect();
    let mut order: Vec<usize> = (0..n).collect();
    // Descending trace; the sort is stable, so ties keep their order.
    order.sort_by(|&a, &b| traces[b].total_cmp(&traces[a]));
    let mut keep = vec![false; n];
    for &i in &order[..max] {
        keep[i] = true;
    }
    matches.leave_over_budget(lin, &keep);
}

#[cfg(test)]
mod tests {
    use faer::Mat;
    use vslam_ekf::Block;

    use super::*;

    /// A filter with landmarks of variances 0.1, 0.4, 0.2, 0.4 and one observation of
    /// each (robot and landmark), so that S grows with the landmark's variance.
    fn setup() -> (Ekf, Matches, Observations) {
        let p0 = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.01 } else { 0.0 });
        let mut ekf = Ekf::new(&[0.0; 3], p0.as_ref(), &[2]).unwrap();
        let mut matches = Matches::default();
        let mut lin = Observations::new();
        let none = Mat::<f64>::zeros(3, 3);
        for (k, var) in [0.1, 0.4, 0.2, 0.4].into_iter().enumerate() {
            let added = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { var } else { 0.0 });
            let id = ekf
                .insert_landmark(
                    &[1.0, k as f64, 0.0],
                    &[],
                    &[(Block::Robot, none.as_ref())],
                    added.as_ref(),
                )
                .unwrap();
            let h = Mat::<f64>::from_fn(2, 3, |i, j| if i == j { 1.0 } else { 0.0 });
            let r = Mat::<f64>::from_fn(2, 2, |i, j| if i == j { 0.01 } else { 0.0 });
            lin.push(
                &[0.0, 0.0],
                &[(Block::Robot, h.as_ref()), (Block::Id(id), h.as_ref())],
                r.as_ref(),
            )
            .unwrap();
            matches.matched.push(Matched {
                index: 10 + k,
                landmark: id,
                nis: 0.0,
            });
        }
        (ekf, matches, lin)
    }

    #[test]
    fn the_budget_keeps_the_largest_innovation_covariances_in_their_order() {
        let (ekf, mut matches, mut lin) = setup();
        budget(2, &ekf, &mut matches, &mut lin);
        let kept: Vec<usize> = matches.matched.iter().map(|m| m.index).collect();
        assert_eq!(kept, vec![11, 13]);
        assert_eq!(matches.over_budget, vec![10, 12]);
        assert_eq!(lin.len(), 2);
        // The batch's rows follow the kept observations.
        for (i, m) in matches.matched.iter().enumerate() {
            let s = ekf.observation_covariance(&lin, i).unwrap();
            assert!(
                (s[(0, 0)] - (0.01 + 0.4 + 0.01)).abs() < 1e-12,
                "{}",
                m.index
            );
        }
        // The unmatched observations (for the buffer) leave the over-budget ones out.
        let usable: Vec<usize> = (0..16).collect();
        let unmatched = matches.unmatched(&usable, 16);
        assert!(
            !unmatched.iter().any(|i| (10..14).contains(i)),
            "{unmatched:?}"
        );
    }

    #[test]
    fn a_budget_at_or_above_the_matches_changes_nothing() {
        for max in [4, 5, 100] {
            let (ekf, mut matches, mut lin) = setup();
            let before = matches.clone();
            budget(max, &ekf, &mut matches, &mut lin);
            assert_eq!(matches, before);
            assert_eq!(lin.len(), 4);
        }
    }
}
