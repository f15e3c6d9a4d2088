//! Data association without identities (paper §IV.A step 3): greedy nearest neighbour
//! under the Mahalanobis gate, and joint compatibility branch and bound (JCBB, Neira and
//! Tardós 2001) for ambiguous cases.
//!
//! Both work on *individual compatibility* lists (for each observation, the landmarks it
//! passes the gate with, and the NIS); JCBB also asks an oracle for the joint NIS of a set
//! of pairings, so it can reject hypotheses whose pairings are individually plausible but
//! jointly inconsistent.

/// A landmark an observation is individually compatible with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Index of the landmark in the caller's list.
    pub landmark: usize,
    /// The individual NIS.
    pub nis: f64,
}

/// Greedy nearest neighbour: pairs are taken in increasing NIS, each observation and each
/// landmark at most once. `candidates[i]` lists observation i's compatible landmarks.
pub fn nearest_neighbour(candidates: &[Vec<Candidate>]) -> Vec<Option<usize>> {
    let mut all: Vec<(f64, usize, usize)> = candidates
        .iter()
        .enumerate()
        .flat_map(|(i, cs)| cs.iter().map(move |c| (c.nis, i, c.landmark)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = vec![None; candidates.len()];
    let mut used = std::collections::HashSet::new();
    for (_, i, l) in all {
        if out[i].is_none() && !used.contains(&l) {
            out[i] = Some(l);
            used.insert(l);
        }
    }
    out
}

/// Limits of the JCBB search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JcbbConfig {
    /// Maximum number of search nodes before the best hypothesis so far is returned.
    pub max_nodes: usize,
}

impl Default for JcbbConfig {
    fn default() -> Self {
        Self { max_nodes: 20_000 }
    }
}

/// Joint compatibility branch and bound: the hypothesis with the most pairings whose
/// stacked innovation passes the joint χ² gate (ties: the lower joint NIS).
///
/// `joint_ok(pairs)` returns the joint NIS of the pairings `(observation, landmark)` if it
/// passes the joint gate at their total dimension, else `None`.
pub fn jcbb(
    candidates: &[Vec<Candidate>],
    config: &JcbbConfig,
    mut joint_ok: impl FnMut(&[(usize, usize)]) -> Option<f64>,
) -> Vec<Option<usize>> {
    struct Search<'a, F> {
        candidates: &'a [Vec<Candidate>],
        joint_ok: F,
        best: Vec<(usize, usize)>,
        best_nis: f64,
        nodes: usize,
        max_nodes: usize,
    }
    impl<F: FnMut(&[(usize, usize)]) -> Option<f64>> Search<'_, F> {
        fn run(&mut self, i: usize, pairs: &mut Vec<(usize, usize)>, nis: f64) {
            self.nodes += 1;
            if self.nodes > self.max_nodes {
                return;
            }
            let n = self.candidates.len();
            if i == n {
                if pairs.len() > self.best.len()
                    || (pairs.len() == self.best.len() && nis < self.best_nis)
                {
                    self.best = pairs.clone();
                    self.best_nis = nis;
                }
                return;
            }
            let mut order = self.candidates[i].clone();
            order.sort_by(|a, b| a.nis.total_cmp(&b.nis));
            for c in order {
                if pairs.iter().any(|&(_, l)| l == c.landmark) {
                    continue;
                }
                pairs.push((i, c.landmark));
                if let Some(j) = (self.joint_ok)(pairs) {
                    self.run(i + 1, pairs, j);
                }
                pairs.pop();
            }
            // Leave observation i unpaired only if that can still beat the best.
            if pairs.len() + (n - i - 1) >= self.best.len() {
                self.run(i + 1, pairs, nis);
            }
        }
    }
    let mut s = Search {
        candidates,
        joint_ok: &mut joint_ok,
        best: Vec::new(),
        best_nis: f64::INFINITY,
        nodes: 0,
        max_nodes: config.max_nodes,
    };
    s.run(0, &mut Vec::new(), 0.0);
    let mut out = vec![None; candidates.len()];
    for (i, l) in s.best {
        out[i] = Some(l);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nn_takes_lowest_nis_first() {
        let c = vec![
            vec![
                Candidate {
                    landmark: 0,
                    nis: 1.0,
                },
                Candidate {
                    landmark: 1,
                    nis: 2.0,
                },
            ],
            vec![Candidate {
                landmark: 0,
                nis: 0.5,
            }],
        ];
        assert_eq!(nearest_neighbour(&c), vec![Some(1), Some(0)]);
    }

    #[test]
    fn jcbb_prefers_more_pairings_then_lower_nis() {
        let c = vec![
            vec![
                Candidate {
                    landmark: 0,
                    nis: 0.1,
                },
                Candidate {
                    landmark: 1,
                    nis: 0.2,
                },
            ],
            vec![Candidate {
                landmark: 0,
                nis: 0.3,
            }],
        ];
        // Joint NIS = sum; everything passes.
        let nis = |p: &[(usize, usize)]| {
            Some(
                p.iter()
                    .map(|&(i, l)| c[i].iter().find(|x| x.landmark == l).unwrap().nis)
                    .sum(),
            )
        };
        assert_eq!(
            jcbb(&c, &JcbbConfig::default(), nis),
            vec![Some(1), Some(0)]
        );
    }
}
