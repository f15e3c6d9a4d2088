//! The update of the filter: the stacked update of a batch of observations (one
//! symmetric rank-k pass over P, no allocation once warm) and the guarded iterated update.

use core::ops::Range;
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};

use faer::{Accum, MatRef, Par};

use crate::area::tracker_range;
use crate::error::{EkfError, Result};
use crate::filter::{Ekf, Workspace, check_finite_mat, panel};
use crate::kernel::{PAR_MIN_DIM, sym_rank_update};
use crate::observations::Observations;
use crate::precision::{check_bound, gamma};
use crate::small::{
    backward_solve_in_place, cholesky_reusing, forward_solve_into, quadratic_form_inverse,
};
use crate::types::{IteratedReport, IterationStop, UpdateReport};
use crate::validate::{check_finite_slice, wrap_angle};

/// The precision guard of an update (see `precision.rs`), before P ← P − U diag(s) Uᵀ.
///
/// The computed posterior is, to first order, the exact Schur complement of the augmented
/// matrix [[S, Cᵀ], [C, P]] perturbed by the rounding of C, S, its factor and the final
/// pass; a perturbation bounded entrywise by γ fₐ f_b maps to posterior entry (i, j) as at
/// most γ gᵢ gⱼ with g = [|K| I] f. Here f is √Pᵢᵢ + ‖Uᵢ‖ on a state row (bounding |P| and
/// |U||U|ᵀ) and Σ_l |H_sl| √P_ll + √R_ss on a measurement row s (bounding |C|, |H P Hᵀ|
/// and |R|). With four such stages and m the longest chain of rounded operations of one,
/// bᵢ = 4 γ_m gᵢ² bounds the error of entry (i, i), and of entry (i, j) in the
/// posterior's correlation coordinates by √(bᵢ bⱼ / dᵢ dⱼ). Refused: a posterior variance
/// dᵢ = Pᵢᵢ − Σₖ sₖ uᵢₖ² with bᵢ > `tolerance` · dᵢ (≤ 0.5) (bᵢ also covers the rigorous
/// 2 γ_{K+1} (Pᵢᵢ + ‖Uᵢ‖²) between this preview and the kernel's result, so every stored
/// variance is positive or an exact zero).
/// O(n·k) besides K.
///
/// `kf` gives |K| f: exactly from K, or bounded from above without K (see [`KTerm`]).
#[allow(clippy::too_many_arguments)]
fn check_posterior_variances(
    obs: &Observations,
    ranges: &[(usize, usize)],
    p: MatRef<'_, f64>,
    u: MatRef<'_, f64>,
    signs: &[f64],
    kf: KTerm<'_>,
    fs: &mut Vec<f64>,
    post: &mut Vec<f64>,
    g: &mut Vec<f64>,
    tolerance: f64,
    skip: Range<usize>,
) -> Result<()> {
    let (n, k) = (u.nrows(), obs.dim());
    // The measurement rows' envelope.
    fs.clear();
    fs.resize(k, 0.0);
    let mut e = 0;
    // The longest sum of one entry of C or S: one observation's block dimensions.
    let mut dims = 0;
    for i in 0..obs.len() {
        let rows = obs.rows(i);
        let mut obs_dims = 0;
        for (q, (_, h)) in obs.jacobians(i).enumerate() {
            let (start, len) = ranges[e + q];
            obs_dims += len;
            for (r, f) in fs[rows.clone()].iter_mut().enumerate() {
                *f += (0..len)
                    .map(|l| h[(r, l)].abs() * p[(start + l, start + l)].max(0.0).sqrt())
                    .sum::<f64>();
            }
        }
        e += obs.jacobians(i).len();
        dims = dims.max(obs_dims);
        let noise = obs.noise(i);
        for (r, f) in fs[rows].iter_mut().enumerate() {
            *f += noise[(r, r)].sqrt();
        }
    }
    post.clear();
    post.extend((0..n).map(|i| p[(i, i)]));
    // ‖Uᵢ‖², then fᵢ and gᵢ.
    g.clear();
    g.resize(n, 0.0);
    for (kk, &sk) in signs.iter().enumerate() {
        let col = u.col(kk);
        for i in 0..n {
            let sq = col[i] * col[i];
            post[i] -= sk * sq;
            g[i] += sq;
        }
    }
    for (i, gi) in g.iter_mut().enumerate() {
        *gi = p[(i, i)].max(0.0).sqrt() + gi.sqrt();
    }
    add_k_term(kf, fs, g);
    // C or S, the Cholesky factor and the solves (k each), the final pass (K + 1).
    let gm = 4.0 * gamma(dims + 2 * k + signs.len() + 2);
    for i in (0..n).filter(|i| !skip.contains(i)) {
        let bound = gm * g[i] * g[i];
        check_bound("updated covariance", i, post[i], bound, tolerance)?;
    }
    Ok(())
}

/// The parallelism of the update's n×k triangular solve (W = C L⁻ᵀ, n·k² flops): faer's
/// on rayon's pool with `threads` > 1 and n ≥ [`PAR_MIN_DIM`], as the kernel. Each of the
/// n right-hand sides is solved by the same operations whoever computes it (faer splits
/// the work over them and over the blocks of its products), so the result is the same
/// bit for bit (`tests/threads.rs`, k = 400).
fn solve_par(n: usize, threads: usize) -> Par {
    if threads > 1 && n >= PAR_MIN_DIM {
        Par::rayon(threads)
    } else {
        Par::Seq
    }
}

/// g += |K| f (exactly or bounded from above, as `kf` says); `f` has k entries, `g` n.
fn add_k_term(kf: KTerm<'_>, f: &[f64], g: &mut [f64]) {
    let add = |g: &mut [f64], col: faer::ColRef<'_, f64>, c: f64| {
        for (gi, x) in g.iter_mut().zip(col.iter()) {
            *gi += x.abs() * c;
        }
    };
    match kf {
        KTerm::Exact(kg) => {
            for (s, &fs) in f.iter().enumerate() {
                add(g, kg.col(s), fs);
            }
        }
        KTerm::Bound { w, l_inv, z } => {
            // z = 2 |L⁻¹| f (L⁻¹ lower triangular), then g += |W| z.
            z.clear();
            z.extend(
                (0..f.len())
                    .map(|t| 2.0 * (0..=t).map(|s| l_inv[(t, s)].abs() * f[s]).sum::<f64>()),
            );
            for (t, &zt) in z.iter().enumerate() {
                add(g, w.col(t), zt);
            }
        }
    }
}

/// The guard's |K| f term (f ≥ 0, the measurement rows' envelope).
enum KTerm<'a> {
    /// From the gain K = C S⁻¹ itself (n × k).
    Exact(MatRef<'a, f64>),
    /// From above without K: K = W L⁻¹ (W = C L⁻ᵀ, S = L Lᵀ), so |K| f ≤ |W| (|L⁻¹| f)
    /// entrywise; doubled, so that the rounding of the computed L⁻¹ cannot bring it
    /// below the exact term. O(k² + n·k) against K's n·k² solve: a guard that passes
    /// with it passes with K, and only one that fails needs K (`z`: scratch, k).
    Bound {
        w: MatRef<'a, f64>,
        l_inv: MatRef<'a, f64>,
        z: &'a mut Vec<f64>,
    },
}

impl Ekf {
    /// Checks every Jacobian of `obs` against the state (known block, as many columns as
    /// the block's dimension) and records the blocks' ranges in the workspace.
    fn check_batch(&mut self, obs: &Observations) -> Result<()> {
        let mut ranges = core::mem::take(&mut self.ws.ranges);
        ranges.clear();
        let mut result = Ok(());
        for (i, block, cols) in obs.all_entries() {
            // (Error messages are built only on failure: this runs on every update.)
            let checked = self.block_range(block).and_then(|r| {
                if r.len() != cols {
                    return Err(EkfError::DimensionMismatch {
                        what: format!("jacobian of {block} columns"),
                        expected: r.len(),
                        got: cols,
                    });
                }
                Ok((r.start, r.len()))
            });
            match checked {
                Ok(r) => ranges.push(r),
                Err(e) => {
                    result = Err(e.in_context(|| format!("observation {i}")));
                    break;
                }
            }
        }
        self.ws.ranges = ranges;
        result
    }

    /// The stacked update of every observation in the batch at once (several of the same
    /// block are allowed): one rank-k update of P with k = Σ mᵢ, one pass over P instead
    /// of one per observation. Equal, on linear problems, to the sequential updates.
    ///
    /// With C = P Hᵀ (n×k, gathered from each observation's listed column blocks),
    /// S = H C + R = L Lᵀ, W = C L⁻ᵀ and v = L⁻¹ y: x ← x + W v, P ← P − W Wᵀ
    /// (= P − K S Kᵀ with K = C S⁻¹), and NIS = vᵀ v. The Joseph form is an option
    /// ([`UpdateOptions`](crate::UpdateOptions)). The updated mean is checked to be finite
    /// and every updated variance to be resolvable in f64 (the precision guard of the crate
    /// documentation, O(n·k) and for the standard form one more n×k triangular solve for K)
    /// before anything is committed. Once its buffers have grown to the largest problem
    /// seen, the update allocates nothing.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`], [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`]
    /// (an intermediate result, or an updated mean that overflows),
    /// [`EkfError::NotPositiveDefinite`] (S), [`EkfError::PrecisionLoss`] (an updated
    /// variance below what f64 resolves after its rounding: for example a variance of 1e13
    /// brought down to 1e-6 by one precise measurement); the filter is unchanged on error.
    pub fn update(&mut self, obs: &Observations) -> Result<UpdateReport> {
        if obs.is_empty() {
            return Ok(UpdateReport::default());
        }
        self.check_batch(obs)?;
        let (n, k) = (self.dim(), obs.dim());
        let (joseph, threads) = (self.options.joseph, self.options.threads);
        // The observed blocks' columns are read from the lower triangle alone
        // (`SymStorage::mul_columns`): nothing is written above the diagonal, whose pages
        // stay uncommitted.
        let p = &self.p;
        let Workspace {
            c: cbuf,
            w: wbuf,
            k: kbuf,
            u: ubuf,
            s: sbuf,
            l: lbuf,
            ks: ksbuf,
            a: abuf,
            v,
            dx,
            signs,
            gp,
            ranges,
            kernel,
            l_inv: l_inv_buf,
            z,
            chol,
            ..
        } = &mut self.ws;
        // C = P Hᵀ from the non-zero column blocks of each observation's H.
        let mut c = panel(cbuf, n, k);
        let mut e = 0;
        for i in 0..obs.len() {
            let rows = obs.rows(i);
            let mut cm = c.as_mut().subcols_mut(rows.start, rows.len());
            for (q, (_, h)) in obs.jacobians(i).enumerate() {
                let (start, len) = ranges[e + q];
                p.mul_columns(
                    start,
                    len,
                    h.transpose(),
                    cm.as_mut(),
                    if q == 0 { Accum::Replace } else { Accum::Add },
                );
            }
            e += obs.jacobians(i).len();
        }
        let c = MatRef::from_column_major_slice(cbuf, n, k);
        check_finite_mat("P Hᵀ", c)?;
        // S = H C + R, symmetrized.
        let mut s = panel(sbuf, k, k);
        let mut e = 0;
        for i in 0..obs.len() {
            let rows = obs.rows(i);
            let m = rows.len();
            let mut sm = s.as_mut().subrows_mut(rows.start, m);
            for (q, (_, h)) in obs.jacobians(i).enumerate() {
                let (start, len) = ranges[e + q];
                matmul(
                    sm.as_mut(),
                    if q == 0 { Accum::Replace } else { Accum::Add },
                    h,
                    c.subrows(start, len),
                    1.0,
                    Par::Seq,
                );
            }
            e += obs.jacobians(i).len();
            let r = obs.noise(i);
            for j in 0..m {
                for ii in 0..m {
                    s[(rows.start + ii, rows.start + j)] += r[(ii, j)];
                }
            }
        }
        for j in 0..k {
            for i in 0..=j {
                let m = 0.5 * (s[(i, j)] + s[(j, i)]);
                s[(i, j)] = m;
                s[(j, i)] = m;
            }
        }
        let s = MatRef::from_column_major_slice(sbuf, k, k);
        check_finite_mat("innovation covariance S", s)?;
        cholesky_reusing(s, lbuf, chol).map_err(|pivot| EkfError::NotPositiveDefinite {
            what: "innovation covariance S".into(),
            pivot,
        })?;
        let l = MatRef::from_column_major_slice(lbuf, k, k);
        let y = obs.stacked_innovation();
        forward_solve_into(lbuf, k, y, v);
        let step_nis = v.iter().map(|x| x * x).sum::<f64>();
        // W = C L⁻ᵀ, i.e. Wᵀ = L⁻¹ Cᵀ.
        let mut w = panel(wbuf, n, k);
        w.copy_from(c);
        solve_lower_triangular_in_place(l, w.as_mut().transpose_mut(), solve_par(n, threads));
        let w = MatRef::from_column_major_slice(wbuf, n, k);
        dx.clear();
        dx.resize(n, 0.0);
        signs.clear();
        if !joseph {
            for (kk, &vk) in v.iter().enumerate() {
                let col = w.col(kk);
                for (i, d) in dx.iter_mut().enumerate() {
                    *d += col[i] * vk;
                }
            }
            check_finite_mat("update factor W", w)?;
            signs.resize(k, 1.0);
        } else {
            // K = C S⁻¹: Kᵀ = L⁻ᵀ Wᵀ.
            let mut kg = panel(kbuf, n, k);
            kg.copy_from(w);
            solve_upper_triangular_in_place(l.transpose(), kg.as_mut().transpose_mut(), Par::Seq);
            let kg = MatRef::from_column_major_slice(kbuf, n, k);
            for (kk, &yk) in y.iter().enumerate() {
                let col = kg.col(kk);
                for (i, d) in dx.iter_mut().enumerate() {
                    *d += col[i] * yk;
                }
            }
            // A = C − ½ K S; P⁺ = P − (A Kᵀ + K Aᵀ) = P − X Xᵀ + Y Yᵀ with, per column,
            // X = (αK + A/α)/√2, Y = (αK − A/α)/√2 and α balancing the two norms.
            let mut ks = panel(ksbuf, n, k);
            matmul(ks.as_mut(), Accum::Replace, kg, s, 1.0, Par::Seq);
            let ks = MatRef::from_column_major_slice(ksbuf, n, k);
            let mut u = panel(ubuf, n, 2 * k);
            let h = core::f64::consts::FRAC_1_SQRT_2;
            for kk in 0..k {
                let (kc, cc, ksc) = (kg.col(kk), c.col(kk), ks.col(kk));
                abuf.clear();
                abuf.extend((0..n).map(|i| cc[i] - 0.5 * ksc[i]));
                let na = abuf.iter().map(|x| x * x).sum::<f64>().sqrt();
                let nk = (0..n).map(|i| kc[i] * kc[i]).sum::<f64>().sqrt();
                let alpha = if na > 0.0 && nk > 0.0 {
                    (na / nk).sqrt()
                } else {
                    1.0
                };
                for (i, &ai) in abuf.iter().enumerate() {
                    let (p1, p2) = (alpha * kc[i], ai / alpha);
                    u[(i, kk)] = h * (p1 + p2);
                    u[(i, k + kk)] = h * (p1 - p2);
                }
            }
            let u = MatRef::from_column_major_slice(ubuf, n, 2 * k);
            check_finite_mat("Joseph update factor", u)?;
            signs.extend((0..2 * k).map(|kk| if kk < k { 1.0 } else { -1.0 }));
        }
        check_finite_slice("state correction", dx)?;
        // The new mean, x + dx, in place of dx (same rounding as x += dx).
        for (d, x) in dx.iter_mut().zip(&self.x) {
            *d += *x;
        }
        check_finite_slice("updated mean", dx)?;
        // The standard form's factor is W itself; the Joseph form's is its 2k columns.
        let u = if joseph {
            MatRef::from_column_major_slice(ubuf, n, signs.len())
        } else {
            w
        };
        // (`gp` is predict's scratch, free here.)
        let tol = self.variance_accuracy;
        let skip = tracker_range(&self.slots, self.tracker);
        let (pl, a) = (p.lower(), abuf);
        if joseph {
            let kg = MatRef::from_column_major_slice(kbuf, n, k);
            let kf = KTerm::Exact(kg);
            check_posterior_variances(obs, ranges, pl, u, signs, kf, gp, a, ksbuf, tol, skip)?;
        } else {
            // The guard's bound without K first (O(k³ + n·k)); K = C S⁻¹ (Kᵀ = L⁻ᵀ Wᵀ, an
            // n·k² solve) only if that does not pass, and then its verdict is the guard's.
            let mut l_inv = panel(l_inv_buf, k, k);
            invert_lower_triangular(l_inv.as_mut(), l, Par::Seq);
            let l_inv = MatRef::from_column_major_slice(l_inv_buf, k, k);
            let kf = KTerm::Bound { w, l_inv, z };
            let cheap = check_posterior_variances(
                obs,
                ranges,
                pl,
                u,
                signs,
                kf,
                gp,
                a,
                ksbuf,
                tol,
                skip.clone(),
            );
            if cheap.is_err() {
                let mut kg = panel(kbuf, n, k);
                kg.copy_from(w);
                solve_upper_triangular_in_place(
                    l.transpose(),
                    kg.as_mut().transpose_mut(),
                    Par::Seq,
                );
                let kf = KTerm::Exact(kg.as_ref());
                check_posterior_variances(obs, ranges, pl, u, signs, kf, gp, a, ksbuf, tol, skip)?;
            }
        }
        // Validation is over: mutate.
        let (data, ld, np) = self.p.raw_mut();
        sym_rank_update(data, ld, np, u, signs, threads, kernel);
        self.x.copy_from_slice(dx);
        self.wrap_angles();
        self.touch();
        Ok(UpdateReport {
            step_nis,
            step_dof: k,
        })
    }

    /// After [`update`](Self::update) of `obs` (nothing in between): the prior term of the
    /// MAP cost at the updated estimate, ‖x⁺ − x₀‖²_{P₀⁻¹} = wᵀ H P₀ Hᵀ w = wᵀ (S − R) w
    /// with w = S⁻¹ y, from the update's own S factor: no P⁻¹ is formed.
    fn last_prior_term(&self, obs: &Observations) -> f64 {
        let k = obs.dim();
        let mut w = self.ws.v.clone();
        backward_solve_in_place(&self.ws.l, k, &mut w);
        let s = MatRef::from_column_major_slice(&self.ws.s, k, k);
        // (S − R) w, then wᵀ of it; R is block diagonal.
        let mut total = 0.0;
        for i in 0..obs.len() {
            let rows = obs.rows(i);
            let r = obs.noise(i);
            for (ii, row) in rows.clone().enumerate() {
                let mut t = 0.0;
                for (j, wj) in w.iter().enumerate() {
                    let rij = if rows.contains(&j) {
                        r[(ii, j - rows.start)]
                    } else {
                        0.0
                    };
                    t += (s[(row, j)] - rij) * wj;
                }
                total += w[row] * t;
            }
        }
        total
    }

    /// The measurement term of the MAP cost: Σ eᵢᵀ Rᵢ⁻¹ eᵢ over a linearization whose
    /// innovations are the residuals eᵢ = zᵢ ⊖ hᵢ(x) at the iterate.
    fn residual_cost(lin: &Observations) -> Option<f64> {
        (0..lin.len())
            .map(|i| quadratic_form_inverse(lin.noise(i), lin.innovation(i)))
            .sum()
    }

    /// The iterated EKF's innovations for an update from this (prior) state that lands on
    /// the next Gauss–Newton iterate: yᵢ = eᵢ − Σ_b H_b (x₀_b ⊟ x_b), with eᵢ and H at the
    /// iterate `at` (angle differences wrapped).
    fn iterated_innovations(&self, at: &Ekf, lin: &Observations, out: &mut Observations) {
        out.clear();
        for i in 0..lin.len() {
            out.push_from(lin, i);
        }
        let rows_total = out.dim();
        let mut y = out.stacked_innovation().to_vec();
        debug_assert_eq!(y.len(), rows_total);
        for i in 0..lin.len() {
            let rows = lin.rows(i);
            let mut t = vec![0.0; rows.len()];
            let mut first = true;
            for (block, h) in lin.jacobians(i) {
                // (Blocks were checked by the update that produced `at`.)
                let Ok(range) = self.block_range(block) else {
                    continue;
                };
                let d: Vec<f64> = range
                    .clone()
                    .map(|idx| {
                        let diff = self.x[idx] - at.x[idx];
                        if self.is_angle(idx) {
                            wrap_angle(diff)
                        } else {
                            diff
                        }
                    })
                    .collect();
                for (r, tr) in t.iter_mut().enumerate() {
                    let mut acc = h[(r, 0)] * d[0];
                    for (j, dj) in d.iter().enumerate().skip(1) {
                        acc += h[(r, j)] * dj;
                    }
                    *tr = if first { acc } else { *tr + acc };
                }
                first = false;
            }
            for (r, tr) in t.iter().enumerate() {
                y[rows.start + r] -= tr;
            }
        }
        out.innovation_mut().copy_from_slice(&y);
    }

    /// The guarded iterated update (Gauss–Newton on the step's MAP cost
    /// J(x) = ‖x − x₀‖²_{P₀⁻¹} + Σ ‖zᵢ ⊖ hᵢ(x)‖²_{Rᵢ⁻¹}, x₀ and P₀ this filter's state).
    ///
    /// `obs` is the batch linearized at the current state; the first update with it is the
    /// plain EKF step. After each update, `relinearize(at, out)` is asked to push into
    /// `out` (empty) the same observations — the same blocks, in the same order —
    /// linearized at the new estimate `at`, with innovations that are the plain residuals
    /// zᵢ ⊖ hᵢ(at); it returns `false` if it cannot (the iterations stop). Those residuals
    /// give the cost J at `at`, and their linearization the iterated EKF's innovations of
    /// the next update from the prior — up to `max_linearizations` updates in all, so the
    /// callback is called at most `max_linearizations` times. A new iterate is kept only
    /// if it lowers J; the first that does not ends the iterations. The kept iterate's
    /// filter becomes the state. With `max_linearizations ≤ 1`, or an empty batch, this is
    /// [`update`](Self::update) and the callback is not called.
    ///
    /// J needs no P⁻¹: an iterate is x₀ + P₀ Hᵀ w with w = S⁻¹ y, so its prior term is
    /// wᵀ (S − R) w, from the small blocks of the update. Each relinearization costs a copy
    /// of the filter and one update (O(n²)), kept or not.
    ///
    /// # Errors
    /// The first update's errors ([`update`](Self::update)); the filter is unchanged then.
    /// Later failures only end the iterations ([`IteratedReport::stop`]).
    pub fn update_iterated<F>(
        &mut self,
        obs: &Observations,
        max_linearizations: usize,
        mut relinearize: F,
    ) -> Result<IteratedReport>
    where
        F: FnMut(&Ekf, &mut Observations) -> bool,
    {
        if max_linearizations <= 1 || obs.is_empty() {
            let first = self.update(obs)?;
            return Ok(IteratedReport {
                first,
                last: first,
                kept: 0,
                cost: None,
                stop: IterationStop::Limit,
            });
        }
        let mut kept = self.clone();
        let first = kept.update(obs)?;
        let mut report = IteratedReport {
            first,
            last: first,
            kept: 0,
            cost: None,
            stop: IterationStop::Limit,
        };
        let mut lin = Observations::new();
        let plain = if relinearize(&kept, &mut lin) && lin.same_structure(obs) {
            Self::residual_cost(&lin).map(|m| kept.last_prior_term(obs) + m)
        } else {
            None
        };
        let Some(plain) = plain else {
            report.stop = IterationStop::Unlinearizable;
            *self = kept;
            return Ok(report);
        };
        let mut cost = plain;
        let mut next = Observations::new();
        let mut lin_next = Observations::new();
        for _ in 1..max_linearizations {
            self.iterated_innovations(&kept, &lin, &mut next);
            let mut candidate = self.clone();
            let Ok(candidate_report) = candidate.update(&next) else {
                report.stop = IterationStop::UpdateRefused;
                break;
            };
            lin_next.clear();
            let c = if relinearize(&candidate, &mut lin_next) && lin_next.same_structure(obs) {
                Self::residual_cost(&lin_next).map(|m| candidate.last_prior_term(&next) + m)
            } else {
                None
            };
            match c {
                Some(c) if c < cost => {
                    kept = candidate;
                    cost = c;
                    core::mem::swap(&mut lin, &mut lin_next);
                    report.kept += 1;
                    report.last = candidate_report;
                }
                Some(_) => {
                    report.stop = IterationStop::CostRose;
                    break;
                }
                None => {
                    report.stop = IterationStop::Unlinearizable;
                    break;
                }
            }
        }
        report.cost = Some((plain, cost));
        *self = kept;
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::small::cholesky_into;
    use faer::Mat;

    /// The guard's bound on |K| f without K is never below the exact term computed from K
    /// (and the exact term is |K| f as written), on random gains with S's scales over six
    /// orders of magnitude and ill-conditioned S.
    #[test]
    fn k_term_bound_is_above_the_exact_term() {
        let mut next = crate::test_rng::lcg(5);
        for (n, k, ridge) in [(7, 1, 1.0), (30, 6, 1e-3), (50, 20, 1e-8), (40, 40, 1e-6)] {
            let c = Mat::from_fn(n, k, |_, _| next());
            let s = crate::test_rng::scaled_spd(k, ridge, &mut next);
            let mut lbuf = Vec::new();
            cholesky_into(s.as_ref(), &mut lbuf).unwrap();
            let l = MatRef::from_column_major_slice(&lbuf, k, k);
            let mut w = c.clone();
            solve_lower_triangular_in_place(l, w.as_mut().transpose_mut(), Par::Seq);
            let mut kg = w.clone();
            solve_upper_triangular_in_place(l.transpose(), kg.as_mut().transpose_mut(), Par::Seq);
            let mut l_inv = Mat::zeros(k, k);
            invert_lower_triangular(l_inv.as_mut(), l, Par::Seq);
            let f: Vec<f64> = (0..k).map(|_| next().abs() + 0.1).collect();
            let (mut exact, mut bound, mut z) = (vec![0.0; n], vec![0.0; n], Vec::new());
            add_k_term(KTerm::Exact(kg.as_ref()), &f, &mut exact);
            let kf = KTerm::Bound {
                w: w.as_ref(),
                l_inv: l_inv.as_ref(),
                z: &mut z,
            };
            add_k_term(kf, &f, &mut bound);
            for i in 0..n {
                let naive: f64 = (0..k).map(|s| kg[(i, s)].abs() * f[s]).sum();
                assert!((exact[i] - naive).abs() <= 1e-12 * naive, "n = {n} row {i}");
                assert!(
                    bound[i] >= exact[i],
                    "n = {n}, k = {k}, row {i}: {} < {}",
                    bound[i],
                    exact[i]
                );
            }
        }
    }
}
