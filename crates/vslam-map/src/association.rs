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
///
/// The depth-first search keeps its own stack on the heap (one frame per observation on
/// the current branch), so a step with tens of thousands of observations cannot overflow
/// the thread's stack; it visits the same nodes in the same order as the textbook
/// recursion (which the tests keep as the reference).
pub fn jcbb(
    candidates: &[Vec<Candidate>],
    config: &JcbbConfig,
    mut joint_ok: impl FnMut(&[(usize, usize)]) -> Option<f64>,
) -> Vec<Option<usize>> {
    /// One observation on the current branch.
    struct Frame {
        /// The observation.
        i: usize,
        /// Joint NIS of the pairings above it.
        nis: f64,
        /// Its candidates, lowest NIS first.
        order: Vec<Candidate>,
        /// The next candidate to try.
        next: usize,
        /// A pairing of this frame is on `pairs` for the child being explored.
        paired: bool,
        /// The "leave it unpaired" branch was taken.
        skipped: bool,
    }
    let n = candidates.len();
    let mut best: Vec<(usize, usize)> = Vec::new();
    let mut best_nis = f64::INFINITY;
    let mut nodes = 0usize;
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    let mut stack: Vec<Frame> = Vec::new();
    // Visiting node (i, nis): count it, record a leaf, or open a frame.
    let mut visit = |i: usize,
                     nis: f64,
                     pairs: &Vec<(usize, usize)>,
                     stack: &mut Vec<Frame>,
                     best: &mut Vec<(usize, usize)>,
                     best_nis: &mut f64| {
        nodes += 1;
        if nodes > config.max_nodes {
            return;
        }
        if i == n {
            if pairs.len() > best.len() || (pairs.len() == best.len() && nis < *best_nis) {
                best.clone_from(pairs);
                *best_nis = nis;
            }
            return;
        }
        let mut order = candidates[i].clone();
        order.sort_by(|a, b| a.nis.total_cmp(&b.nis));
        stack.push(Frame {
            i,
            nis,
            order,
            next: 0,
            paired: false,
            skipped: false,
        });
    };
    visit(0, 0.0, &pairs, &mut stack, &mut best, &mut best_nis);
    while let Some(top) = stack.last_mut() {
        if top.paired {
            pairs.pop();
            top.paired = false;
        }
        if let Some(&c) = top.order.get(top.next) {
            top.next += 1;
            if pairs.iter().any(|&(_, l)| l == c.landmark) {
                continue;
            }
            let i = top.i;
            pairs.push((i, c.landmark));
            match joint_ok(&pairs) {
                Some(j) => {
                    top.paired = true;
                    visit(i + 1, j, &pairs, &mut stack, &mut best, &mut best_nis);
                }
                None => {
                    pairs.pop();
                }
            }
            continue;
        }
        if !top.skipped {
            top.skipped = true;
            // Leave observation i unpaired only if that can still beat the best.
            let (i, nis) = (top.i, top.nis);
            if pairs.len() + (n - i - 1) >= best.len() {
                visit(i + 1, nis, &pairs, &mut stack, &mut best, &mut best_nis);
            }
            continue;
        }
        stack.pop();
    }
    let mut out = vec![None; n];
    for (i, l) in best {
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

    /// The textbook recursion, kept as the reference of the iterative search.
    fn jcbb_recursive(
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

    /// A deterministic pseudo-random instance: `n` observations, `m` landmarks, each
    /// observation compatible with a few of them; the joint NIS is the sum of the
    /// individual ones plus a penalty for each pair of pairings whose landmarks are
    /// "incompatible" (a fixed random relation), gated at `gate`.
    fn instance(seed: u64, n: usize, m: usize) -> (Vec<Vec<Candidate>>, Vec<Vec<bool>>) {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let candidates = (0..n)
            .map(|_| {
                let k = (next() % 4) as usize;
                (0..k)
                    .map(|_| Candidate {
                        landmark: (next() % m as u64) as usize,
                        nis: (next() % 1000) as f64 / 100.0,
                    })
                    .collect()
            })
            .collect();
        let clash = (0..m)
            .map(|_| (0..m).map(|_| next() % 5 == 0).collect())
            .collect();
        (candidates, clash)
    }

    #[test]
    fn iterative_jcbb_matches_the_recursion() {
        for seed in 0..400u64 {
            let n = 1 + (seed % 9) as usize;
            let m = 1 + (seed % 7) as usize;
            let (c, clash) = instance(seed, n, m);
            let gate = 5.0 + (seed % 5) as f64 * 4.0;
            let joint = |calls: &mut Vec<Vec<(usize, usize)>>, p: &[(usize, usize)]| {
                calls.push(p.to_vec());
                let mut sum: f64 = p
                    .iter()
                    .map(|&(i, l)| c[i].iter().find(|x| x.landmark == l).unwrap().nis)
                    .sum();
                for (a, &(_, la)) in p.iter().enumerate() {
                    for &(_, lb) in &p[a + 1..] {
                        if clash[la][lb] {
                            sum += 7.0;
                        }
                    }
                }
                (sum <= gate * p.len() as f64).then_some(sum)
            };
            for max_nodes in [3, 17, 20_000] {
                let config = JcbbConfig { max_nodes };
                let (mut a_calls, mut b_calls) = (Vec::new(), Vec::new());
                let a = jcbb(&c, &config, |p| joint(&mut a_calls, p));
                let b = jcbb_recursive(&c, &config, |p| joint(&mut b_calls, p));
                assert_eq!(a, b, "seed {seed}, max_nodes {max_nodes}");
                // The same nodes in the same order: the oracle sees the same calls.
                assert_eq!(a_calls, b_calls, "seed {seed}, max_nodes {max_nodes}");
            }
        }
    }

    /// 20 000 observations on a 64 KiB thread: the recursion needed one stack frame per
    /// observation; the search now keeps its frames on the heap.
    #[test]
    fn jcbb_with_many_observations_does_not_overflow_the_stack() {
        let n = 20_000;
        let c: Vec<Vec<Candidate>> = (0..n)
            .map(|i| {
                vec![Candidate {
                    landmark: i,
                    nis: 1.0,
                }]
            })
            .collect();
        let out = std::thread::Builder::new()
            .stack_size(64 * 1024)
            .spawn(move || {
                jcbb(
                    &c,
                    &JcbbConfig {
                        max_nodes: 2 * n + 1,
                    },
                    |p| Some(p.len() as f64),
                )
            })
            .unwrap()
            .join()
            .unwrap();
        assert_eq!(out.len(), n);
        assert!(out.iter().enumerate().all(|(i, l)| *l == Some(i)));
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
