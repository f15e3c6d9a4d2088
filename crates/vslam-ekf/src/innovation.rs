//! The innovation side of the filter, read-only and O(1) in n: the innovation covariance
//! of one observation or a batch from the small blocks of P, the NIS of one observation
//! (with an allocation-free fast path for the common small case) and the joint NIS.

use faer::{Mat, MatRef};

use crate::error::{EkfError, Result};
use crate::filter::Ekf;
use crate::observations::Observations;
use crate::small::{cholesky_into, quadratic_form_inverse};
use crate::validate::check_len;

/// Most rows of an observation the allocation-free NIS handles.
const SMALL_ROWS: usize = 8;
/// Most state components (over all its blocks) of an observation it handles.
const SMALL_STATE: usize = 16;

impl Ekf {
    /// The innovation covariance S = H P Hᵀ + R of observations `which` of `obs`, stacked
    /// in that order, from the covariance blocks they touch: O(1) in n.
    fn small_innovation_covariance(&self, obs: &Observations, which: &[usize]) -> Result<Mat<f64>> {
        let p = self.p.sym();
        let mut ranges = Vec::new();
        for &i in which {
            let mut rs = Vec::new();
            for (block, h) in obs.jacobians(i) {
                let r = self
                    .block_range(block)
                    .map_err(|e| e.in_context(|| format!("observation {i}")))?;
                check_len(&format!("jacobian of {block} columns"), r.len(), h.ncols())
                    .map_err(|e| e.in_context(|| format!("observation {i}")))?;
                rs.push(r);
            }
            ranges.push(rs);
        }
        let k: usize = which.iter().map(|&i| obs.obs_dim(i)).sum();
        let mut s = Mat::<f64>::zeros(k, k);
        let mut row = 0;
        for (a, &ia) in which.iter().enumerate() {
            let ma = obs.obs_dim(ia);
            let mut col = 0;
            for (b, &ib) in which.iter().enumerate() {
                let mb = obs.obs_dim(ib);
                // S_ab = Σ_q (Σ_p H_ap P_pq) H_bqᵀ (+ R_a when a = b).
                let mut sab: Option<Mat<f64>> = None;
                for ((_, hq), rq) in obs.jacobians(ib).zip(&ranges[b]) {
                    let mut t: Option<Mat<f64>> = None;
                    for ((_, hp), rp) in obs.jacobians(ia).zip(&ranges[a]) {
                        let prod = hp * p.submatrix(rp.start, rq.start, rp.len(), rq.len());
                        t = Some(match t {
                            None => prod,
                            Some(t) => t + prod,
                        });
                    }
                    let Some(t) = t else { continue };
                    let prod = &t * hq.transpose();
                    sab = Some(match sab {
                        None => prod,
                        Some(s) => s + prod,
                    });
                }
                let mut sab = sab.unwrap_or_else(|| Mat::zeros(ma, mb));
                if a == b {
                    sab += obs.noise(ia);
                }
                s.as_mut().submatrix_mut(row, col, ma, mb).copy_from(&sab);
                col += mb;
            }
            row += ma;
        }
        Ok(Mat::from_fn(k, k, |i, j| 0.5 * (s[(i, j)] + s[(j, i)])))
    }

    /// The innovation covariance S = H P Hᵀ + R of the whole batch (Σ mᵢ square, with the
    /// cross terms between observations), from the covariance blocks it touches: O(1) in n.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DimensionMismatch`] (a Jacobian's columns
    /// against its block).
    pub fn innovation_covariance(&self, obs: &Observations) -> Result<Mat<f64>> {
        let all: Vec<usize> = (0..obs.len()).collect();
        self.small_innovation_covariance(obs, &all)
    }

    /// The innovation covariance Sᵢ = Hᵢ P Hᵢᵀ + Rᵢ of observation `i` alone (mᵢ square;
    /// the diagonal block of [`innovation_covariance`](Self::innovation_covariance)):
    /// O(1) in n. A pipeline that measures only some of what it sees picks by it (the
    /// observations it can predict least well tell it most).
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DimensionMismatch`] (a Jacobian's columns
    /// against its block, or `i` not below the batch's length).
    pub fn observation_covariance(&self, obs: &Observations, i: usize) -> Result<Mat<f64>> {
        if i >= obs.len() {
            return Err(EkfError::DimensionMismatch {
                what: format!("observation {i}: observations in the batch, more than"),
                expected: i + 1,
                got: obs.len(),
            });
        }
        self.small_innovation_covariance(obs, &[i])
    }

    /// The normalized innovation squared yᵢᵀ Sᵢ⁻¹ yᵢ of observation `i` alone, without
    /// changing anything (for gating against [`crate::chi2_quantile`] with mᵢ degrees of
    /// freedom). O(1) in n.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DimensionMismatch`],
    /// [`EkfError::NotPositiveDefinite`] (S).
    ///
    /// # Panics
    /// If `i ≥ obs.len()`.
    pub fn nis(&self, obs: &Observations, i: usize) -> Result<f64> {
        if let Some(nis) = self.nis_small(obs, i) {
            return nis;
        }
        let s = self.small_innovation_covariance(obs, &[i])?;
        quadratic_form_inverse(s.as_ref(), obs.innovation(i)).ok_or_else(|| not_pd(&s))
    }

    /// The fast path of [`nis`](Self::nis), for an observation of at most
    /// [`SMALL_ROWS`] rows over blocks of at most [`SMALL_STATE`] components in all (a
    /// camera or range–bearing observation of a robot and a landmark): S = H P Hᵀ + R on
    /// stack arrays, no allocation. `None` when the observation is larger.
    fn nis_small(&self, obs: &Observations, i: usize) -> Option<Result<f64>> {
        let m = obs.obs_dim(i);
        if m > SMALL_ROWS {
            return None;
        }
        // The state indices the observation touches, and H over them (m × d, row-major).
        let (mut idx, mut d) = ([0usize; SMALL_STATE], 0);
        let mut h = [0.0; SMALL_ROWS * SMALL_STATE];
        for (block, hb) in obs.jacobians(i) {
            let r = match self.block_range(block) {
                Ok(r) if r.len() == hb.ncols() => r,
                Ok(r) => {
                    return Some(Err(EkfError::DimensionMismatch {
                        what: format!("observation {i}: jacobian of {block} columns"),
                        expected: r.len(),
                        got: hb.ncols(),
                    }));
                }
                Err(e) => return Some(Err(e.in_context(|| format!("observation {i}")))),
            };
            if d + r.len() > SMALL_STATE {
                return None;
            }
            for (c, k) in r.enumerate() {
                idx[d + c] = k;
                for row in 0..m {
                    h[row * SMALL_STATE + d + c] = hb[(row, c)];
                }
            }
            d += hb.ncols();
        }
        let p = self.p.sym();
        // T = H P (m × d), then S = T Hᵀ + R, symmetrized.
        let mut t = [0.0; SMALL_ROWS * SMALL_STATE];
        for row in 0..m {
            for j in 0..d {
                let mut acc = 0.0;
                for k in 0..d {
                    acc += h[row * SMALL_STATE + k] * p[(idx[k], idx[j])];
                }
                t[row * SMALL_STATE + j] = acc;
            }
        }
        let r = obs.noise(i);
        let mut sv = [0.0; SMALL_ROWS * SMALL_ROWS];
        for a in 0..m {
            for b in 0..m {
                let mut acc = r[(a, b)];
                for j in 0..d {
                    acc += t[a * SMALL_STATE + j] * h[b * SMALL_STATE + j];
                }
                sv[b * SMALL_ROWS + a] = acc;
            }
        }
        let s = MatRef::from_column_major_slice_with_stride(&sv, m, m, SMALL_ROWS);
        let sym = |a: usize, b: usize| 0.5 * (s[(a, b)] + s[(b, a)]);
        // Cholesky and ‖L⁻¹ y‖² in place, on the stack.
        let mut l = [0.0; SMALL_ROWS * SMALL_ROWS];
        for j in 0..m {
            let mut dj = sym(j, j);
            for q in 0..j {
                dj -= l[j * SMALL_ROWS + q] * l[j * SMALL_ROWS + q];
            }
            if !(dj > 0.0 && dj.is_finite()) {
                return Some(Err(EkfError::NotPositiveDefinite {
                    what: "innovation covariance S".into(),
                    pivot: j,
                }));
            }
            let ljj = dj.sqrt();
            l[j * SMALL_ROWS + j] = ljj;
            for a in j + 1..m {
                let mut v = sym(a, j);
                for q in 0..j {
                    v -= l[a * SMALL_ROWS + q] * l[j * SMALL_ROWS + q];
                }
                l[a * SMALL_ROWS + j] = v / ljj;
            }
        }
        let y = obs.innovation(i);
        let mut v = [0.0; SMALL_ROWS];
        let mut nis = 0.0;
        for a in 0..m {
            let mut x = y[a];
            for q in 0..a {
                x -= l[a * SMALL_ROWS + q] * v[q];
            }
            v[a] = x / l[a * SMALL_ROWS + a];
            nis += v[a] * v[a];
        }
        Some(Ok(nis))
    }

    /// The joint NIS yᵀ S⁻¹ y of the whole batch with the full, correlated S (its χ²
    /// degrees of freedom are [`Observations::dim`]): what joint-compatibility data
    /// association tests. O(1) in n.
    ///
    /// # Errors
    /// As [`nis`](Self::nis).
    pub fn joint_nis(&self, obs: &Observations) -> Result<f64> {
        let s = self.innovation_covariance(obs)?;
        quadratic_form_inverse(s.as_ref(), obs.stacked_innovation()).ok_or_else(|| not_pd(&s))
    }
}

fn not_pd(s: &Mat<f64>) -> EkfError {
    let mut l = Vec::new();
    let pivot = cholesky_into(s.as_ref(), &mut l).err().unwrap_or(0);
    EkfError::NotPositiveDefinite {
        what: "innovation covariance S".into(),
        pivot,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Block;
    use faer::Mat;

    /// Pushes an observation of `m` rows over `blocks` with random Jacobians and
    /// innovation (from `rnd`) and noise 0.3 I; its innovation and its Jacobian's columns.
    fn push_random(
        ekf: &Ekf,
        obs: &mut Observations,
        blocks: &[Block],
        m: usize,
        rnd: &mut impl FnMut() -> f64,
    ) -> (Vec<f64>, usize) {
        let hs: Vec<Mat<f64>> = blocks
            .iter()
            .map(|b| Mat::from_fn(m, ekf.block_dim(*b).unwrap(), |_, _| rnd()))
            .collect();
        let jac: Vec<(Block, faer::MatRef<'_, f64>)> = blocks
            .iter()
            .zip(&hs)
            .map(|(b, h)| (*b, h.as_ref()))
            .collect();
        let r = Mat::<f64>::from_fn(m, m, |i, k| if i == k { 0.3 } else { 0.0 });
        let y: Vec<f64> = (0..m).map(|_| rnd()).collect();
        obs.push(&y, &jac, r.as_ref()).unwrap();
        (y, hs.iter().map(|h| h.ncols()).sum())
    }

    /// The allocation-free NIS equals the general one (from the faer products) on random
    /// observations over one to three blocks, and is not taken beyond its limits.
    #[test]
    fn the_small_nis_equals_the_general_one() {
        let mut rnd = crate::test_rng::lcg(7);
        let p0 = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.2 } else { 0.01 });
        let mut ekf = Ekf::new(&[0.1, 0.2, 0.3], p0.as_ref(), &[2]).unwrap();
        let mut ids = Vec::new();
        for d in [2usize, 3, 4, 3, 2] {
            let j = Mat::<f64>::from_fn(d, 3, |_, _| rnd());
            let added = Mat::<f64>::from_fn(d, d, |i, k| if i == k { 0.5 } else { 0.0 });
            let mean: Vec<f64> = (0..d).map(|_| rnd()).collect();
            ids.push(
                ekf.insert_landmark(&mean, &[], &[(Block::Robot, j.as_ref())], added.as_ref())
                    .unwrap(),
            );
        }
        let mut obs = Observations::new();
        for (m, blocks) in [
            (1usize, vec![Block::Robot]),
            (2, vec![Block::Robot, Block::Id(ids[0])]),
            (3, vec![Block::Robot, Block::Id(ids[1]), Block::Id(ids[2])]),
            (8, vec![Block::Id(ids[2]), Block::Id(ids[3])]),
            // Beyond the fast path: 9 rows; then the robot and all five landmarks,
            // 3 + 2 + 3 + 4 + 3 + 2 = 17 columns.
            (9, vec![Block::Robot, Block::Id(ids[1])]),
            (
                2,
                vec![
                    Block::Robot,
                    Block::Id(ids[0]),
                    Block::Id(ids[1]),
                    Block::Id(ids[2]),
                    Block::Id(ids[3]),
                    Block::Id(ids[4]),
                ],
            ),
        ] {
            obs.clear();
            let (y, cols) = push_random(&ekf, &mut obs, &blocks, m, &mut rnd);
            let fast = ekf.nis_small(&obs, 0).map(|f| f.unwrap());
            assert_eq!(
                fast.is_some(),
                m <= SMALL_ROWS && cols <= SMALL_STATE,
                "m {m}, cols {cols}"
            );
            let s = ekf.small_innovation_covariance(&obs, &[0]).unwrap();
            let general = quadratic_form_inverse(s.as_ref(), &y).unwrap();
            if let Some(fast) = fast {
                assert!(
                    (fast - general).abs() <= 1e-12 * general.max(1.0),
                    "m {m}: {fast} vs {general}"
                );
            }
            assert_eq!(
                ekf.nis(&obs, 0).unwrap().to_bits(),
                fast.unwrap_or(general).to_bits()
            );
        }
    }

    /// One observation's S is the diagonal block of the batch's stacked S, and an index
    /// past the batch is an error.
    #[test]
    fn one_observations_covariance_is_the_batchs_diagonal_block() {
        let mut rnd = crate::test_rng::lcg(11);
        let p0 = crate::test_rng::scaled_spd(3, 1.0, &mut rnd);
        let mut ekf = Ekf::new(&[0.1, 0.2, 0.3], p0.as_ref(), &[2]).unwrap();
        let j = Mat::<f64>::from_fn(3, 3, |_, _| rnd());
        let added = Mat::<f64>::from_fn(3, 3, |i, k| if i == k { 0.5 } else { 0.0 });
        let id = ekf
            .insert_landmark(
                &[1.0, 2.0, 0.5],
                &[],
                &[(Block::Robot, j.as_ref())],
                added.as_ref(),
            )
            .unwrap();
        let mut obs = Observations::new();
        for blocks in [
            vec![Block::Robot, Block::Id(id)],
            vec![Block::Id(id)],
            vec![Block::Robot],
        ] {
            push_random(&ekf, &mut obs, &blocks, 2, &mut rnd);
        }
        let all = ekf.innovation_covariance(&obs).unwrap();
        for i in 0..obs.len() {
            let s = ekf.observation_covariance(&obs, i).unwrap();
            for (a, b) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                assert_eq!(
                    s[(a, b)],
                    all[(2 * i + a, 2 * i + b)],
                    "observation {i} ({a}, {b})"
                );
            }
        }
        let err = ekf.observation_covariance(&obs, 3).unwrap_err();
        assert!(
            matches!(
                err,
                EkfError::DimensionMismatch {
                    expected: 4,
                    got: 3,
                    ..
                }
            ),
            "{err}"
        );
    }
}
