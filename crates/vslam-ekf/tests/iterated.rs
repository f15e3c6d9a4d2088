//! The guarded iterated update, `Ekf::update_iterated`: on a linear problem it is the plain
//! update; on nonlinear problems its reported MAP cost is the dense J(x) (computed with
//! P₀⁻¹), its kept iterates are a dense Gauss–Newton's and lower J until the gradient has
//! shrunk by more than 1000×; an iterate that raises the cost is not kept; a callback
//! that declines (or relinearizes into another structure) ends the iterations and keeps
//! the last state; a refused relinearized update does too.

mod common;
mod reference;

use common::{Rng, assert_mat_bits, assert_mat_close, max_abs, random_obs_over};
use faer::{Mat, mat};
use proptest::prelude::*;
use reference::{NaiveEkf, RefObs, batch, inverse};
use vslam_ekf::{Block, BlockId, Ekf, IterationStop, Observations, UpdateOptions};

/// Observations linearized at a state mean: residuals z − h(x) and Jacobians at x.
type Linearize = Box<dyn Fn(&[f64]) -> Vec<RefObs>>;

/// A problem: the prior filter, a reference with the same layout (for dense H), and its
/// observation model.
struct Problem {
    ekf: Ekf,
    naive: NaiveEkf,
    lin: Linearize,
}

impl Problem {
    /// The relinearization callback of `update_iterated` for this model, counting calls.
    fn relinearize<'a>(
        &'a self,
        calls: &'a mut usize,
    ) -> impl FnMut(&Ekf, &mut Observations) -> bool + 'a {
        move |at, out| {
            *calls += 1;
            for o in (self.lin)(at.mean()) {
                o.push_to(out).unwrap();
            }
            true
        }
    }

    /// The batch linearized at the prior.
    fn first(&self) -> Observations {
        batch(&(self.lin)(self.ekf.mean()))
    }

    /// The plain EKF update of the prior.
    fn plain(&self) -> Ekf {
        let mut e = self.ekf.clone();
        e.update(&self.first()).unwrap();
        e
    }

    fn dx(&self, x: &[f64]) -> Mat<f64> {
        let x0 = self.ekf.mean();
        Mat::from_fn(x.len(), 1, |i, _| x[i] - x0[i])
    }

    /// The MAP cost J(x) = ‖x − x₀‖²_{P₀⁻¹} + Σ ‖z − h(x)‖²_{R⁻¹}, dense, with P₀⁻¹.
    fn cost(&self, x: &[f64]) -> f64 {
        let p0inv = inverse(self.ekf.covariance().to_mat().as_ref());
        let d = self.dx(x);
        let mut j = (d.transpose() * &p0inv * &d)[(0, 0)];
        for o in (self.lin)(x) {
            let e = Mat::from_fn(o.dim(), 1, |i, _| o.innovation[i]);
            j += (e.transpose() * inverse(o.noise.as_ref()) * &e)[(0, 0)];
        }
        j
    }

    /// ½ ∇J(x) = P₀⁻¹ (x − x₀) − Σ Hᵀ R⁻¹ (z − h(x)), dense.
    fn gradient(&self, x: &[f64]) -> Mat<f64> {
        let mut g = inverse(self.ekf.covariance().to_mat().as_ref()) * self.dx(x);
        for o in (self.lin)(x) {
            let h = self.naive.dense_h(&o);
            let e = Mat::from_fn(o.dim(), 1, |i, _| o.innovation[i]);
            g -= h.transpose() * inverse(o.noise.as_ref()) * &e;
        }
        g
    }

    /// The information-form posterior covariance (P₀⁻¹ + Hᵀ R⁻¹ H)⁻¹ with H at x.
    fn posterior_at(&self, x: &[f64]) -> Mat<f64> {
        let mut info = inverse(self.ekf.covariance().to_mat().as_ref());
        for o in (self.lin)(x) {
            let h = self.naive.dense_h(&o);
            info += h.transpose() * inverse(o.noise.as_ref()) * &h;
        }
        inverse(info.as_ref())
    }

    /// The NIS of the iterated EKF's innovation y = (z − h(x)) − H (x₀ − x) with H at x,
    /// S = H P₀ Hᵀ + R: what the update that lands on the next iterate reports.
    fn iterated_nis(&self, x: &[f64]) -> f64 {
        let obs = (self.lin)(x);
        let (h, e, rr) = self.naive.stack(&obs);
        // −H (x₀ − x) = H (x − x₀).
        let y = Mat::from_fn(e.len(), 1, |i, _| e[i]) + &h * self.dx(x);
        let s = &h * self.ekf.covariance().to_mat().as_ref() * h.transpose() + &rr;
        (y.transpose() * inverse(s.as_ref()) * &y)[(0, 0)]
    }

    /// A dense Gauss–Newton step on J: x − (P₀⁻¹ + Hᵀ R⁻¹ H)⁻¹ ½∇J(x).
    fn gauss_newton_step(&self, x: &[f64]) -> Vec<f64> {
        let step = self.posterior_at(x) * self.gradient(x);
        (0..x.len()).map(|i| x[i] - step[(i, 0)]).collect()
    }

    /// Gauss–Newton's iterates x₀, x₁, …, x_k.
    fn gauss_newton(&self, k: usize) -> Vec<Vec<f64>> {
        let mut xs = vec![self.ekf.mean().to_vec()];
        for _ in 0..k {
            let next = self.gauss_newton_step(xs.last().unwrap());
            xs.push(next);
        }
        xs
    }
}

fn norm(m: &Mat<f64>) -> f64 {
    (0..m.nrows())
        .map(|i| m[(i, 0)].powi(2))
        .sum::<f64>()
        .sqrt()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn assert_vec_close(a: &[f64], b: &[f64], tol: f64, ctx: &str) {
    let scale = b.iter().fold(1.0f64, |s, v| s.max(v.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{ctx}: x[{i}] = {x} vs {y}");
    }
}

/// Asserts two filters are bit-for-bit equal in mean and covariance.
fn assert_same_state(a: &Ekf, b: &Ekf, ctx: &str) {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a.mean()), bits(b.mean()), "{ctx}: mean");
    assert_mat_bits(
        a.covariance().to_mat().as_ref(),
        b.covariance().to_mat().as_ref(),
        ctx,
    );
}

/// One range measurement ‖p − b‖ from the position p = x[at..at+2].
fn range(x: &[f64], at: usize, beacon: [f64; 2]) -> (f64, Mat<f64>) {
    let (dx, dy) = (x[at] - beacon[0], x[at + 1] - beacon[1]);
    let rho = dx.hypot(dy);
    (rho, mat![[dx / rho, dy / rho]])
}

/// A robot at a 2-D position (no angle), with a correlated prior, and a range
/// measurement to a beacon at the origin: the scalar nonlinear problem.
fn range_to_beacon() -> Problem {
    let (x0, p0) = ([2.0, 1.0], mat![[1.0, 0.3], [0.3, 0.5]]);
    let (z, r) = (1.0, 0.01);
    Problem {
        ekf: Ekf::new(&x0, p0.as_ref(), &[]).unwrap(),
        naive: NaiveEkf::new(&x0, p0.as_ref(), &[]),
        lin: Box::new(move |x| {
            let (rho, h) = range(x, 0, [0.0, 0.0]);
            vec![RefObs::new(
                vec![z - rho],
                vec![(Block::Robot, h)],
                mat![[r]],
            )]
        }),
    }
}

/// A 2-D robot and a 2-D landmark (correlated with it), a range measurement `z1` between
/// them (over two blocks) and one, `z2`, from the robot to a beacon: a batch of two
/// nonlinear observations over a 4-D state. The prior predicts 2.12 and 2.24.
fn robot_and_landmark_ranges(z1: f64, z2: f64) -> Problem {
    let (x0, p0) = ([2.0, 1.0], mat![[1.0, 0.3], [0.3, 0.5]]);
    let mut ekf = Ekf::new(&x0, p0.as_ref(), &[]).unwrap();
    let mut naive = NaiveEkf::new(&x0, p0.as_ref(), &[]);
    let (mean, j, added) = (
        [0.5, 2.5],
        mat![[1.0, 0.0], [0.0, 1.0]],
        mat![[0.5, -0.1], [-0.1, 0.8]],
    );
    let src = [(Block::Robot, j.as_ref())];
    let id = ekf
        .insert_landmark(&mean, &[], &src, added.as_ref())
        .unwrap();
    assert_eq!(naive.insert(&mean, &[], &src, added.as_ref()), id);
    Problem {
        ekf,
        naive,
        lin: Box::new(move |x| {
            // ‖l − p‖: ∂/∂p = −uᵀ, ∂/∂l = uᵀ with u = (l − p)/‖l − p‖.
            let (rho, u) = range(x, 2, [x[0], x[1]]);
            let mu = Mat::from_fn(1, 2, |_, j| -u[(0, j)]);
            let (rho_b, hb) = range(x, 0, [3.0, -1.0]);
            vec![
                RefObs::new(
                    vec![z1 - rho],
                    vec![(Block::Robot, mu), (Block::Id(id), u)],
                    mat![[0.01]],
                ),
                RefObs::new(vec![z2 - rho_b], vec![(Block::Robot, hb)], mat![[0.02]]),
            ]
        }),
    }
}

/// On nonlinear problems, for every number of linearizations 1..=25: the reported costs
/// are the dense J at the plain and at the kept iterate (1e-9 relative), the state is
/// dense Gauss–Newton's iterate number 1 + kept with the covariance of the information
/// form at the last linearization, every kept iterate lowers J, all are kept while J
/// drops by more than rounding, and the gradient ends ≥ 1000× smaller than at the plain
/// update.
#[test]
fn nonlinear_iterates_are_gauss_newton_on_the_map_cost() {
    for (name, problem) in [
        ("range to a beacon", range_to_beacon()),
        (
            "robot and landmark ranges",
            robot_and_landmark_ranges(1.9, 2.0),
        ),
    ] {
        const MAX: usize = 25;
        let gn = problem.gauss_newton(MAX);
        let plain = problem.plain();
        // Gauss–Newton's first step from the prior is the plain EKF update.
        assert_vec_close(plain.mean(), &gn[1], 1e-9, &format!("{name}: first step"));
        let mut last_cost = f64::INFINITY;
        let mut last_kept = 0;
        let mut final_state = None;
        for l in 1..=MAX {
            let ctx = format!("{name}, {l} linearizations");
            let mut e = problem.ekf.clone();
            let mut calls = 0;
            let first = problem.first();
            let rep = e
                .update_iterated(&first, l, problem.relinearize(&mut calls))
                .unwrap();
            // One call per relinearized update, and one for the cost of the last iterate.
            assert!(calls <= l, "{ctx}: {calls} calls");
            if l >= 2 && rep.stop == IterationStop::Limit {
                assert_eq!(calls, l, "{ctx}");
            }
            assert_eq!(rep.first, problem.ekf.clone().update(&first).unwrap());
            let j = problem.cost(e.mean());
            if l == 1 {
                assert_eq!(
                    (rep.kept, rep.cost, rep.stop),
                    (0, None, IterationStop::Limit)
                );
                assert_same_state(&e, &plain, &ctx);
            } else {
                let (c_plain, c_kept) = rep.cost.expect("linearizable");
                assert!(
                    rel(c_plain, problem.cost(plain.mean())) <= 1e-9,
                    "{ctx}: plain cost {c_plain}"
                );
                assert!(
                    rel(c_kept, j) <= 1e-9,
                    "{ctx}: kept cost {c_kept} vs dense {j}"
                );
                assert!(c_kept <= c_plain);
                assert!(rep.kept < l);
                match rep.stop {
                    IterationStop::Limit => assert_eq!(rep.kept, l - 1, "{ctx}"),
                    IterationStop::CostRose => {}
                    other => panic!("{ctx}: stopped by {other:?}"),
                }
            }
            // The report of the kept iterate's update.
            if rep.kept == 0 {
                assert_eq!(rep.last, rep.first, "{ctx}");
            } else {
                let want = problem.iterated_nis(&gn[rep.kept]);
                assert!(
                    rel(rep.last.step_nis, want) <= 1e-9,
                    "{ctx}: last NIS {} vs {want}",
                    rep.last.step_nis
                );
                assert_eq!(rep.last.step_dof, rep.first.step_dof);
            }
            // The state is Gauss–Newton's iterate 1 + kept, with H of the last linearization.
            assert_vec_close(e.mean(), &gn[1 + rep.kept], 1e-9, &ctx);
            assert_mat_close(
                e.covariance().to_mat().as_ref(),
                problem.posterior_at(&gn[rep.kept]).as_ref(),
                1e-9,
                &format!("{ctx}: covariance"),
            );
            // One more linearization keeps at most one more iterate, which lowers J.
            assert!(rep.kept == last_kept || rep.kept == last_kept + 1, "{ctx}");
            if rep.kept > last_kept {
                assert!(
                    j < last_cost + 1e-12 * last_cost,
                    "{ctx}: J rose to {j} from {last_cost}"
                );
            }
            // While Gauss–Newton's J still drops by more than rounding, the iterate is kept.
            if l >= 2 && problem.cost(&gn[l - 1]) - problem.cost(&gn[l]) > 1e-10 * last_cost {
                assert_eq!(rep.kept, l - 1, "{ctx}: an iterate lowering J was not kept");
            }
            last_kept = rep.kept;
            last_cost = j;
            final_state = Some(e);
        }
        let e = final_state.unwrap();
        let (g_plain, g_final) = (
            norm(&problem.gradient(plain.mean())),
            norm(&problem.gradient(e.mean())),
        );
        assert!(
            g_final * 1000.0 <= g_plain,
            "{name}: gradient {g_final} after {last_kept} kept iterates, {g_plain} at the plain update"
        );
        assert!(last_kept >= 3, "{name}: only {last_kept} iterates kept");
    }
}

/// An iterate that raises the cost is not kept, over a batch of two observations of two
/// blocks: ranges far from what the prior predicts (1.2 and 1.0 for 2.12 and 2.24), where
/// Gauss–Newton's second iterate already raises J (and Gauss–Newton then oscillates).
#[test]
fn a_multi_block_iterate_raising_the_cost_is_not_kept() {
    let problem = robot_and_landmark_ranges(1.2, 1.0);
    let plain = problem.plain();
    let gn = problem.gauss_newton(2);
    let (j1, j2) = (problem.cost(&gn[1]), problem.cost(&gn[2]));
    assert!(j2 > 1.01 * j1, "J(x₂) = {j2}, J(x₁) = {j1}");
    let mut e = problem.ekf.clone();
    let mut calls = 0;
    let rep = e
        .update_iterated(&problem.first(), 10, problem.relinearize(&mut calls))
        .unwrap();
    assert_eq!((rep.kept, rep.stop, calls), (0, IterationStop::CostRose, 2));
    let (c_plain, c_kept) = rep.cost.unwrap();
    assert_eq!(c_plain, c_kept);
    assert!(rel(c_plain, j1) <= 1e-9, "{c_plain} vs {j1}");
    assert_eq!(rep.last, rep.first);
    assert_same_state(&e, &plain, "two ranges");
}

/// An iterate that raises the cost is not kept. h(x) = sin x of a scalar state with a wide
/// prior (P₀ = 30 ≫ R / H², so that J is nearly the measurement term; a prior of 1e6, shrunk
/// to ~3e-3 in one step, is refused by the precision guard) at x₀ = 1.4, near the top of the
/// sine: the plain update jumps to x₁ = x₀ − tan x₀ ≈ −4.40, where Gauss–Newton's next
/// step (≈ −1.33) has a higher J. The state stays the plain update's, bit for bit.
#[test]
fn an_iterate_raising_the_cost_is_not_kept() {
    let (x0, p0, r, z) = (1.4, 30.0, 1e-4, 0.0);
    let problem = Problem {
        ekf: Ekf::new(&[x0], mat![[p0]].as_ref(), &[]).unwrap(),
        naive: NaiveEkf::new(&[x0], mat![[p0]].as_ref(), &[]),
        lin: Box::new(move |x: &[f64]| {
            vec![RefObs::new(
                vec![z - x[0].sin()],
                vec![(Block::Robot, mat![[x[0].cos()]])],
                mat![[r]],
            )]
        }),
    };
    let plain = problem.plain();
    let gn = problem.gauss_newton(2);
    // The constructed case is what it claims: the second Gauss–Newton iterate raises J.
    assert!(
        (plain.mean()[0] - (x0 - x0.tan())).abs() < 1e-3,
        "{}",
        plain.mean()[0]
    );
    let (j1, j2) = (problem.cost(&gn[1]), problem.cost(&gn[2]));
    assert!(j2 > 1.01 * j1, "J(x₂) = {j2}, J(x₁) = {j1}");
    for max in [2, 3, 10] {
        let mut e = problem.ekf.clone();
        let mut calls = 0;
        let rep = e
            .update_iterated(&problem.first(), max, problem.relinearize(&mut calls))
            .unwrap();
        assert_eq!(rep.stop, IterationStop::CostRose);
        assert_eq!(rep.kept, 0);
        assert_eq!(calls, 2, "the plain update's cost and the candidate's");
        let (c_plain, c_kept) = rep.cost.unwrap();
        assert_eq!(c_plain, c_kept);
        assert!(rel(c_plain, j1) <= 1e-9, "{c_plain} vs {j1}");
        assert_same_state(&e, &plain, &format!("max {max}"));
    }
}

/// The callback can end the iterations: declining at the plain update (no cost known),
/// declining at a candidate (not kept), declining after kept iterates (the last kept one
/// stays), or relinearizing into another structure (treated as declining). A relinearized
/// update that is refused ends them too. No linearization is asked for when only one is
/// allowed.
#[test]
fn callbacks_and_refusals_end_the_iterations() {
    let problem = range_to_beacon();
    let plain = problem.plain();
    let first = problem.first();
    let lin = &problem.lin;
    let run = |max: usize, decline_at: usize| {
        let mut e = problem.ekf.clone();
        let mut calls = 0;
        let rep = e
            .update_iterated(&first, max, |at, out| {
                calls += 1;
                if calls == decline_at {
                    return false;
                }
                for o in lin(at.mean()) {
                    o.push_to(out).unwrap();
                }
                true
            })
            .unwrap();
        (e, rep, calls)
    };
    // At most one linearization, or none: the plain update, and no call.
    for max in [0, 1] {
        let (e, rep, calls) = run(max, usize::MAX);
        assert_eq!(
            (rep.kept, rep.cost, rep.stop, calls),
            (0, None, IterationStop::Limit, 0)
        );
        assert_same_state(&e, &plain, "max ≤ 1");
    }
    // Declining at the plain update's estimate: its cost is unknown.
    let (e, rep, calls) = run(5, 1);
    assert_eq!(
        (rep.kept, rep.cost, rep.stop, calls),
        (0, None, IterationStop::Unlinearizable, 1)
    );
    assert_same_state(&e, &plain, "declined at once");
    // Declining at the first candidate: it is not kept.
    let (e, rep, _) = run(5, 2);
    assert_eq!((rep.kept, rep.stop), (0, IterationStop::Unlinearizable));
    let (c_plain, c_kept) = rep.cost.unwrap();
    assert_eq!(c_plain, c_kept);
    assert_same_state(&e, &plain, "declined at the candidate");
    // Declining at call 4: the two iterates kept before stay, exactly as when only three
    // linearizations are allowed.
    let (e, rep, _) = run(8, 4);
    assert_eq!((rep.kept, rep.stop), (2, IterationStop::Unlinearizable));
    let (three, rep3, _) = run(3, usize::MAX);
    assert_eq!((rep3.kept, rep3.stop), (2, IterationStop::Limit));
    assert_eq!(rep.cost, rep3.cost);
    assert_same_state(&e, &three, "declined after two kept");
    // A relinearization with another structure (another block, a different dimension,
    // one observation more) counts as declining.
    let mut other = problem.ekf.clone();
    let lm = other
        .insert_landmark(&[0.0, 0.0], &[], &[], Mat::<f64>::identity(2, 2).as_ref())
        .unwrap();
    let mut plain_other = other.clone();
    plain_other.update(&first).unwrap();
    for variant in 0..3 {
        let mut e = other.clone();
        let rep = e
            .update_iterated(&first, 5, |at, out| {
                let mut obs = lin(&at.mean()[..2]);
                match variant {
                    0 => obs[0].jacobians[0].0 = Block::Id(lm),
                    1 => {
                        obs[0].innovation.push(0.0);
                        obs[0].jacobians[0].1 = Mat::zeros(2, 2);
                        obs[0].noise = Mat::identity(2, 2);
                    }
                    _ => obs.push(obs[0].clone()),
                }
                for o in obs {
                    o.push_to(out).unwrap();
                }
                true
            })
            .unwrap();
        assert_eq!(
            (rep.kept, rep.cost, rep.stop),
            (0, None, IterationStop::Unlinearizable),
            "variant {variant}"
        );
        assert_same_state(&e, &plain_other, &format!("variant {variant}"));
    }
    // A relinearized update that is refused (an S that overflows) keeps the plain update.
    let mut e = problem.ekf.clone();
    let rep = e
        .update_iterated(&first, 5, |at, out| {
            let mut obs = lin(at.mean());
            obs[0].jacobians[0].1 = mat![[1e200, 1e200]];
            obs[0].push_to(out).unwrap();
            true
        })
        .unwrap();
    assert_eq!((rep.kept, rep.stop), (0, IterationStop::UpdateRefused));
    let (c_plain, c_kept) = rep.cost.unwrap();
    assert_eq!(c_plain, c_kept);
    assert_same_state(&e, &plain, "refused");
}

/// A linear problem over a robot, landmarks and (sometimes) a pose clone: observations
/// z = Σ H_b x_b + v over one or two blocks, relinearized exactly.
fn linear_problem(rng: &mut Rng, n_lm: usize, m: usize, clone: bool, joseph: bool) -> Problem {
    let r = 3;
    let x = rng.vec(r, 2.0);
    let p = rng.spd(r, 0.5, 0.05);
    let mut ekf = Ekf::new(&x, p.as_ref(), &[])
        .unwrap()
        .with_options(UpdateOptions {
            joseph,
            ..Default::default()
        });
    let mut naive = NaiveEkf::new(&x, p.as_ref(), &[]);
    let mut blocks = vec![(Block::Robot, r)];
    for _ in 0..n_lm {
        let d = 2 + rng.below(2);
        let mean = rng.vec(d, 5.0);
        let j = rng.jac(d, r);
        let added = rng.spd(d, 0.4, 0.02);
        let src = [(Block::Robot, j.as_ref())];
        let id = ekf
            .insert_landmark(&mean, &[], &src, added.as_ref())
            .unwrap();
        assert_eq!(naive.insert(&mean, &[], &src, added.as_ref()), id);
        blocks.push((Block::Id(id), d));
    }
    if clone {
        let id: BlockId = ekf.clone_block(Block::Robot, 0..r).unwrap();
        assert_eq!(naive.clone_block(Block::Robot, 0..r), id);
        blocks.push((Block::Id(id), r));
    }
    // The measurements: random H over one or two distinct blocks, z = measured values.
    let meas: Vec<RefObs> = (0..m)
        .map(|_| {
            let a = blocks[rng.below(blocks.len())];
            let b = blocks[rng.below(blocks.len())];
            let over = if a.0 == b.0 || rng.below(3) == 0 {
                vec![a]
            } else {
                vec![a, b]
            };
            let dim = 1 + rng.below(3);
            let mut o = random_obs_over(rng, &over, dim);
            o.innovation = rng.vec(o.dim(), 3.0); // z
            o
        })
        .collect();
    let layout = naive.clone();
    let lin: Linearize = Box::new(move |x: &[f64]| {
        meas.iter()
            .map(|o| {
                let h = layout.dense_h(o);
                let mut e = o.clone();
                for (i, yi) in e.innovation.iter_mut().enumerate() {
                    *yi -= (0..x.len()).map(|j| h[(i, j)] * x[j]).sum::<f64>();
                }
                e
            })
            .collect()
    });
    Problem { ekf, naive, lin }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// On a linear problem the relinearization changes nothing: the cost does not drop
    /// (beyond rounding), and either no iterate is kept (the state is the plain update's,
    /// bit for bit) or the states agree to 1e-12. The plain cost is the dense J (without a
    /// clone, whose P₀ is singular) and, the problem being linear, min J = the step NIS.
    #[test]
    fn linear_iterated_update_is_the_plain_update(
        seed in any::<u64>(),
        n_lm in 1usize..6,
        m in 1usize..6,
        clone in any::<bool>(),
        joseph in any::<bool>(),
    ) {
        let mut rng = Rng(seed);
        let problem = linear_problem(&mut rng, n_lm, m, clone, joseph);
        let plain = problem.plain();
        let mut e = problem.ekf.clone();
        let mut calls = 0;
        let rep = e.update_iterated(&problem.first(), 4, problem.relinearize(&mut calls)).unwrap();
        prop_assert!(matches!(rep.stop, IterationStop::CostRose | IterationStop::Limit), "{:?}", rep.stop);
        let (c_plain, c_kept) = rep.cost.unwrap();
        prop_assert!(c_kept <= c_plain && c_plain - c_kept <= 1e-12 * c_plain, "{} → {}", c_plain, c_kept);
        prop_assert!(rel(c_plain, rep.first.step_nis) <= 1e-9, "{} vs NIS {}", c_plain, rep.first.step_nis);
        if !clone {
            let j = problem.cost(plain.mean());
            prop_assert!(rel(c_plain, j) <= 1e-9, "{} vs dense {}", c_plain, j);
        }
        if rep.kept == 0 {
            assert_same_state(&e, &plain, "nothing kept");
        } else {
            assert_vec_close(e.mean(), plain.mean(), 1e-12, "kept");
            let scale = max_abs(plain.covariance().to_mat().as_ref()).max(1.0);
            let (a, b) = (e.covariance().to_mat(), plain.covariance().to_mat());
    let (a, b) = (a.as_ref(), b.as_ref());
            for j in 0..a.ncols() {
                for i in 0..a.nrows() {
                    prop_assert!((a[(i, j)] - b[(i, j)]).abs() <= 1e-12 * scale);
                }
            }
        }
    }
}
