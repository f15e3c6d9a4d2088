//! Stage 3b, second part (after the budget, see `select`): the consensus test on the
//! matched observations (one-point RANSAC; see [`crate::ConsensusConfig`] for the
//! method). Runs on the batch the association left, at
//! the prior, with the filter's joint covariance of the blocks the batch touches (a few
//! dozen rows: O(m · dim²) per hypothesis, nothing of size n). The observations outside
//! the winning consensus leave the batch; the update stage gives them their second chance.

use nalgebra::{DMatrix, DVector};
use vslam_ekf::{Block, Ekf, Observations};

use crate::ConsensusConfig;
use crate::stages::associate::{Matched, Matches};

/// One observation of the batch over the stacked blocks: innovation, Jacobian, the
/// Cholesky factor of its noise, and its inlier bound.
struct Row {
    y: DVector<f64>,
    h: DMatrix<f64>,
    r: DMatrix<f64>,
    noise_chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    bound: f64,
}

/// Runs the test on `matches` (their linearizations are `lin`, same order) unless `skip`
/// (a step the fault recovery took over) or there are too few; removes the outliers from
/// `matches` and `lin` (recording them as held out, and the hypotheses tried) and returns
/// them. A batch the test cannot read (a block or noise the filter refuses) is left whole.
pub(crate) fn screen(
    config: Option<&ConsensusConfig>,
    ekf: &Ekf,
    matches: &mut Matches,
    lin: &mut Observations,
    skip: bool,
) -> Vec<Matched> {
    let Some(config) = config else {
        return Vec::new();
    };
    if skip || matches.matched.len() < config.min_matches || lin.len() != matches.matched.len() {
        return Vec::new();
    }
    let Some((inliers, hypotheses)) = consensus(config, ekf, lin) else {
        return Vec::new();
    };
    matches.hypotheses = hypotheses;
    matches.hold_out(lin, &inliers)
}

/// Which observations of `lin` are inliers of the best hypothesis, and how many were
/// tried; `None` when the batch cannot be read.
fn consensus(
    config: &ConsensusConfig,
    ekf: &Ekf,
    lin: &Observations,
) -> Option<(Vec<bool>, usize)> {
    // The blocks the batch touches, stacked, with their offsets.
    let mut blocks: Vec<(Block, usize, usize)> = Vec::new();
    let mut dim = 0;
    for i in 0..lin.len() {
        for (b, h) in lin.jacobians(i) {
            if !blocks.iter().any(|x| x.0 == b) {
                blocks.push((b, dim, h.ncols()));
                dim += h.ncols();
            }
        }
    }
    let list: Vec<Block> = blocks.iter().map(|b| b.0).collect();
    let pm = ekf.marginal_covariance(&list).ok()?;
    let p = DMatrix::from_fn(dim, dim, |i, j| pm[(i, j)]);
    let mut rows = Vec::with_capacity(lin.len());
    for i in 0..lin.len() {
        let z = lin.obs_dim(i);
        let mut h = DMatrix::zeros(z, dim);
        for (b, hb) in lin.jacobians(i) {
            let &(_, at, w) = blocks.iter().find(|x| x.0 == b)?;
            for c in 0..w {
                for r in 0..z {
                    h[(r, at + c)] = hb[(r, c)];
                }
            }
        }
        let noise = lin.noise(i);
        let r = DMatrix::from_fn(z, z, |a, b| noise[(a, b)]);
        rows.push(Row {
            y: DVector::from_column_slice(lin.innovation(i)),
            h,
            noise_chol: r.clone().cholesky()?,
            r,
            bound: vslam_ekf::chi2_quantile(z, config.inlier_probability).ok()?,
        });
    }
    let m = rows.len();
    let tried: Vec<usize> = if m <= config.max_hypotheses {
        (0..m).collect()
    } else {
        (0..config.max_hypotheses)
            .map(|k| k * m / config.max_hypotheses)
            .collect()
    };
    // The best hypothesis: most inliers, then the smallest sum of their whitened squared
    // residuals, then the first.
    let mut best: Option<(usize, f64, Vec<bool>)> = None;
    for &i in &tried {
        let Some(delta) = one_point_update(&p, &rows[i]) else {
            continue;
        };
        let mut inliers = vec![false; m];
        let mut cost = 0.0;
        for (j, row) in rows.iter().enumerate() {
            let residual = &row.y - &row.h * &delta;
            let w = row.noise_chol.l().solve_lower_triangular(&residual)?;
            let d2 = w.norm_squared();
            if d2 <= row.bound {
                inliers[j] = true;
                cost += d2;
            }
        }
        let count = inliers.iter().filter(|x| **x).count();
        let better = best
            .as_ref()
            .is_none_or(|(c, s, _)| count > *c || (count == *c && cost < *s));
        if better {
            best = Some((count, cost, inliers));
        }
    }
    best.map(|(_, _, inliers)| (inliers, tried.len()))
}

/// The mean correction of an update by `row` alone: P Hᵀ S⁻¹ y with S = H P Hᵀ + R.
fn one_point_update(p: &DMatrix<f64>, row: &Row) -> Option<DVector<f64>> {
    let pht = p * row.h.transpose();
    let s = &row.h * &pht + &row.r;
    let gain_y = s.cholesky()?.solve(&row.y);
    let delta = pht * gain_y;
    delta.iter().all(|v| v.is_finite()).then_some(delta)
}
