//! Stage 3: recovery from odometry failures. When at least a fraction of the observations
//! of established landmarks in a step fail the gate (or, with `nis_alarm`, when the joint
//! NIS of the step's matched observations is beyond its χ² quantile), the odometry is the
//! suspect (slip, lift), not the map: the pose covariance is inflated, and the caller
//! associates again.
//!
//! How much to inflate is read from the data when it can be: the pose alone is fitted to
//! the step's observations of established landmarks (their means fixed), and the
//! displacement δ from the predicted pose to the fitted one sizes the inflation
//! (diag(σ_xy², σ_xy², σ_θ²) + δδᵀ). The fitted pose is also where the caller linearizes
//! the step's observations: linearized at a prediction metres away, a single update pulls
//! the pose only part of the way, with a covariance computed for the wrong place.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use vslam_ekf::Observations;
use vslam_geometry::{Pose2, wrap_angle};
use vslam_sensors::ObservationModel;

use crate::LandmarkId;
use crate::report::Measurement;
use crate::stages::Context;
use crate::stages::associate::Matches;
use crate::state::MapState;

/// What the recovery did in a step that looked like an odometry failure.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Recovered<const R: usize> {
    /// The robot state with the relocalized pose, at which the step's observations are to
    /// be linearized; `None` when the fixed inflation was used.
    pub(crate) at: Option<SVector<f64, R>>,
    /// Observations of established landmarks outside the gate at the relocalized pose:
    /// (index, NIS there). The pose that explains the others does not explain them, so
    /// they are left out of the step's update (under the inflated covariance each alone
    /// passes the gate, and together they can drag the update metres away).
    pub(crate) outliers: Vec<(usize, f64)>,
}

/// Whether the step looks like an odometry failure; if so the pose covariance has been
/// inflated (`Some`) and the association must be redone (at the returned robot state, if
/// any).
pub(crate) fn run<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &mut MapState<R>,
    observations: &[Measurement<O::Setting, Z>],
    matches: &Matches,
    lin: &Observations,
) -> Option<Recovered<R>>
where
    O: ObservationModel<Z, L>,
{
    let f = ctx.config.recovery.settings()?;
    let established = |id: &LandmarkId| {
        state
            .landmarks
            .get(id)
            .is_some_and(|l| l.times_seen >= f.min_times_seen)
    };
    let gated: Vec<(usize, LandmarkId)> = matches
        .gated
        .iter()
        .filter(|g| established(&g.1))
        .map(|g| (g.0, g.1))
        .collect();
    let matched = matches
        .matched
        .iter()
        .filter(|m| established(&m.landmark))
        .map(|m| (m.index, m.landmark));
    let seen = gated.len() + matched.clone().count();
    let enough = seen >= f.min_observations.max(1);
    // Evidence over consecutive steps: in a sparse world a step may hold fewer than
    // `min_observations` established landmarks, every one of them gated.
    state.gated_streak = if gated.len() == seen && seen > 0 {
        state.gated_streak + seen
    } else {
        0
    };
    let streak = state.gated_streak >= f.min_observations.max(1);
    let base = Vector3::new(
        f.sigma_xy.powi(2),
        f.sigma_xy.powi(2),
        f.sigma_theta.powi(2),
    );
    // The innovations of the last steps and this one, jointly, at their priors
    // (`FaultRecovery::nis_alarm`): this step's before its update is applied. All its
    // matched observations, young landmarks' too: where few established landmarks are in
    // view they carry the fault's signal (established ones only: the corridor family with
    // inverse depth 68.9 → 49.8 % of steps in the NEES band, the sparse loop 32.8 → 24.8 %).
    let nis_alarm = f.nis_alarm.is_some_and(|a| {
        let nis = (!lin.is_empty()).then(|| state.ekf.joint_nis(lin).ok());
        if let Some(nis) = nis.flatten().filter(|n| n.is_finite()) {
            state.innovations.push_back((nis, lin.dim()));
            while state.innovations.len() > a.steps.max(1) {
                state.innovations.pop_front();
            }
        }
        a.alarms(state.innovations.iter())
    });
    let triggered =
        nis_alarm || streak || enough && gated.len() as f64 >= f.gated_fraction * seen as f64;
    if triggered {
        state.innovations.clear();
    }
    if !triggered {
        // Not a fault by this step's evidence. An open fault closes when enough
        // established landmarks agree with the pose, or `hold_s` after its last inflation;
        // until then a step with too few observations to decide, some of them gated,
        // inflates again (the robot may still be moving unseen): the fixed inflation.
        let last = state.fault_inflated_at?;
        if enough || state.time - last > f.hold_s {
            state.fault_inflated_at = None;
            return None;
        }
        if gated.is_empty() {
            return None;
        }
    }
    state.fault_inflated_at = Some(state.time);
    state.parameters_held_until = Some(state.time + f.calibration_hold_s);
    state.gated_streak = 0;
    // The displacements within `linearize_beyond` σ of the fixed inflation (a Mahalanobis
    // distance): there the prediction is near enough for the filter's own linearization.
    let covered_nis = f.linearize_beyond.powi(2);
    let mut outliers = Vec::new();
    if triggered && f.relocalize {
        let used: Vec<(usize, LandmarkId)> = matched.chain(gated.iter().copied()).collect();
        let fixes = fixed_landmarks::<_, R, Z, L>(state, observations, &used);
        let start = state.pose();
        if let Some(fit) = relocalize(ctx.sensor, &fixes, &start, ctx.gate)
            && fit.inliers >= f.min_observations.max(1)
            && fit.inliers as f64 >= f.min_inlier_fraction * seen as f64
        {
            let delta = Vector3::new(
                fit.pose.x - start.x,
                fit.pose.y - start.y,
                wrap_angle(fit.pose.theta - start.theta),
            );
            let fixed = state.pose_covariance() + Matrix3::from_diagonal(&base);
            let covered = fixed
                .cholesky()
                .is_some_and(|c| delta.dot(&c.solve(&delta)) <= covered_nis);
            let inflate = Matrix3::from_diagonal(&base) + delta * delta.transpose();
            if !covered && state.inflate_pose(&inflate).is_ok() {
                let mut at = state.robot();
                at[0] = fit.pose.x;
                at[1] = fit.pose.y;
                at[2] = fit.pose.theta;
                return Some(Recovered {
                    at: Some(at),
                    outliers: fit.outliers,
                });
            }
            outliers = fit.outliers;
        }
    }
    state
        .inflate_pose(&Matrix3::from_diagonal(&base))
        .is_ok()
        .then_some(Recovered { at: None, outliers })
}

/// One observation of a landmark whose estimate is held fixed in the relocalization.
#[derive(Debug, Clone)]
pub(crate) struct Fixed<'a, S, const Z: usize, const L: usize> {
    /// Its index in the step's observations.
    pub(crate) index: usize,
    pub(crate) setting: &'a S,
    pub(crate) z: SVector<f64, Z>,
    /// The landmark's mean and covariance.
    pub(crate) landmark: SVector<f64, L>,
    pub(crate) landmark_cov: SMatrix<f64, L, L>,
}

/// The observations `used` (index into `observations`, landmark) with their landmarks'
/// estimates; those whose landmark is not in the filter are left out.
fn fixed_landmarks<'a, S, const R: usize, const Z: usize, const L: usize>(
    state: &MapState<R>,
    observations: &'a [Measurement<S, Z>],
    used: &[(usize, LandmarkId)],
) -> Vec<Fixed<'a, S, Z, L>> {
    let cov = state.ekf.covariance();
    used.iter()
        .filter_map(|&(i, id)| {
            let m = observations.get(i)?;
            let mean = state.ekf.block_mean(id).ok()?;
            let range = state.ekf.block_range(id).ok()?;
            (mean.len() == L).then(|| Fixed {
                index: i,
                setting: &m.setting,
                z: m.z,
                landmark: SVector::from_column_slice(mean),
                landmark_cov: SMatrix::from_fn(|a, b| cov[(range.start + a, range.start + b)]),
            })
        })
        .collect()
}

/// A pose fitted to observations of fixed landmarks.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Relocalization {
    pub(crate) pose: Pose2,
    /// Observations within the gate at the pose.
    pub(crate) inliers: usize,
    /// The others: (index in the step's observations, NIS at the pose; infinite where
    /// the pose cannot predict it).
    pub(crate) outliers: Vec<(usize, f64)>,
}

/// Levenberg–Marquardt steps per fit, fits per relocalization (each drops the
/// observations outside the gate at the previous fit): numerical limits, not tuning.
const MAX_STEPS: usize = 100;
const MAX_FITS: usize = 4;

/// Fits the pose alone to `obs` (landmarks fixed), starting at `start`: robust (Cauchy)
/// least squares on the residuals weighted by S⁻¹ = (R + H_l P_l H_lᵀ)⁻¹, by
/// Levenberg–Marquardt; then the
/// observations outside `gate` at the fit are dropped and the fit redone (at most
/// [`MAX_FITS`] times). `None` if too few observations constrain the pose (fewer than
/// two, or a singular fit).
pub(crate) fn relocalize<O, const Z: usize, const L: usize>(
    sensor: &O,
    obs: &[Fixed<'_, O::Setting, Z, L>],
    start: &Pose2,
    gate: f64,
) -> Option<Relocalization>
where
    O: ObservationModel<Z, L>,
{
    // The observations the model can predict from the start.
    let mut active: Vec<usize> = (0..obs.len())
        .filter(|&i| weighted(sensor, &obs[i], start).is_some())
        .collect();
    let mut pose = *start;
    let (mut inliers, mut outliers) = (Vec::new(), Vec::new());
    for _ in 0..MAX_FITS {
        if active.len() < 2 {
            return None;
        }
        pose = fit(sensor, obs, &active, &pose, gate)?;
        (inliers, outliers) = (Vec::new(), Vec::new());
        for (i, o) in obs.iter().enumerate() {
            match weighted(sensor, o, &pose).map_or(f64::INFINITY, |w| w.nis) {
                nis if nis <= gate => inliers.push(i),
                nis => outliers.push((o.index, nis)),
            }
        }
        if inliers == active {
            break;
        }
        active.clone_from(&inliers);
    }
    Some(Relocalization {
        pose,
        inliers: inliers.len(),
        outliers,
    })
}

/// One observation's residual, pose Jacobian and weight at a pose.
struct Weighted<const Z: usize> {
    r: SVector<f64, Z>,
    j: SMatrix<f64, Z, 3>,
    w: SMatrix<f64, Z, Z>,
    nis: f64,
}

fn weighted<O, const Z: usize, const L: usize>(
    sensor: &O,
    o: &Fixed<'_, O::Setting, Z, L>,
    pose: &Pose2,
) -> Option<Weighted<Z>>
where
    O: ObservationModel<Z, L>,
{
    let lin = sensor.linearize(o.setting, pose, &o.landmark).ok()?;
    let r = sensor.residual(&o.z, &lin.z);
    let s = sensor.noise_for(&o.z) + lin.d_landmark * o.landmark_cov * lin.d_landmark.transpose();
    let w = s.cholesky()?.inverse();
    let nis = (r.transpose() * w * r)[(0, 0)];
    nis.is_finite().then_some(Weighted {
        r,
        j: lin.d_robot,
        w,
        nis,
    })
}

/// The Cauchy loss of a NIS `s` at scale `c2` (the gate): c² ln(1 + s/c²), quadratic
/// (s) for small residuals and logarithmic beyond the gate, so that a few gross outliers
/// (a landmark whose estimate is metres off) cannot pull the fit away from the pose the
/// others agree on; the weight of its normal equations is its derivative 1/(1 + s/c²).
fn cauchy(s: f64, c2: f64) -> f64 {
    c2 * (s / c2).ln_1p()
}

/// The robust cost (Σ [`cauchy`] of the NIS) of `active` at `pose`; `None` if one cannot
/// be predicted there.
fn cost<O, const Z: usize, const L: usize>(
    sensor: &O,
    obs: &[Fixed<'_, O::Setting, Z, L>],
    active: &[usize],
    pose: &Pose2,
    gate: f64,
) -> Option<f64>
where
    O: ObservationModel<Z, L>,
{
    active
        .iter()
        .map(|&i| weighted(sensor, &obs[i], pose).map(|w| cauchy(w.nis, gate)))
        .sum()
}

/// Levenberg–Marquardt (iteratively reweighted) on the pose from `start` over the
/// observations `active`, minimizing their robust cost at scale `gate`.
fn fit<O, const Z: usize, const L: usize>(
    sensor: &O,
    obs: &[Fixed<'_, O::Setting, Z, L>],
    active: &[usize],
    start: &Pose2,
    gate: f64,
) -> Option<Pose2>
where
    O: ObservationModel<Z, L>,
{
    let mut pose = *start;
    let mut current = cost(sensor, obs, active, &pose, gate)?;
    let mut lambda = 1e-3;
    for _ in 0..MAX_STEPS {
        let (mut a, mut b) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        for &i in active {
            let w = weighted(sensor, &obs[i], &pose)?;
            let jtw = w.j.transpose() * w.w / (1.0 + w.nis / gate);
            a += jtw * w.j;
            b += jtw * w.r;
        }
        if !(a[(0, 0)] > 0.0 && a[(1, 1)] > 0.0 && a[(2, 2)] > 0.0) {
            return None;
        }
        let mut improved = false;
        while lambda < 1e12 {
            let mut damped = a;
            for k in 0..3 {
                damped[(k, k)] *= 1.0 + lambda;
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&b)) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = Pose2::new(
                pose.x + step[0],
                pose.y + step[1],
                wrap_angle(pose.theta + step[2]),
            );
            match cost(sensor, obs, active, &candidate, gate) {
                Some(c) if c < current => {
                    let small = step.norm() < 1e-10 || current - c < 1e-12 * current.max(1.0);
                    pose = candidate;
                    current = c;
                    lambda = (lambda / 10.0).max(1e-12);
                    improved = !small;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    // A pose the observations do not pin down is no fix.
    let mut a = Matrix3::<f64>::zeros();
    for &i in active {
        let w = weighted(sensor, &obs[i], &pose)?;
        a += w.j.transpose() * w.w * w.j;
    }
    a.cholesky().map(|_| pose)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use vslam_sensors::RangeBearing;

    /// Twelve landmarks on an ellipse of semi-axes 4 m and 3 m.
    fn ellipse() -> Vec<Vector2<f64>> {
        (0..12)
            .map(|k| {
                let a = k as f64 * 0.5;
                Vector2::new(4.0 * a.cos(), 3.0 * a.sin())
            })
            .collect()
    }

    /// Noise-free observations of `world` from `truth`, each with its landmark held fixed
    /// at its true position (σ 1 mm).
    fn fixed_at(
        sensor: &RangeBearing,
        truth: &Pose2,
        world: &[Vector2<f64>],
    ) -> Vec<Fixed<'static, (), 2, 2>> {
        world
            .iter()
            .enumerate()
            .map(|(index, l)| Fixed {
                index,
                setting: &(),
                z: sensor.observe(&(), truth, l).unwrap(),
                landmark: *l,
                landmark_cov: SMatrix::identity() * 1e-6,
            })
            .collect()
    }

    /// A 3 m, 20° displacement is recovered from noise-free range–bearing observations of
    /// fixed landmarks, and a wrong one among them is left out.
    #[test]
    fn relocalization_recovers_a_known_displacement() {
        let sensor = RangeBearing::new(0.05, 0.01);
        let world = ellipse();
        let truth = Pose2::new(-1.5, 0.5, 0.3);
        let mut fixes = fixed_at(&sensor, &truth, &world);
        // One landmark's estimate is 2 m off.
        fixes[3].landmark += Vector2::new(2.0, 0.0);
        let start = Pose2::new(1.5, 0.5, 0.3 - 20f64.to_radians());
        let fit = relocalize(&sensor, &fixes, &start, 13.8).unwrap();
        assert!((fit.pose.x - truth.x).abs() < 1e-6, "{fit:?}");
        assert!((fit.pose.y - truth.y).abs() < 1e-6, "{fit:?}");
        assert!(wrap_angle(fit.pose.theta - truth.theta).abs() < 1e-6);
        assert_eq!(fit.inliers, world.len() - 1);
        assert_eq!(fit.outliers.len(), 1);
        assert_eq!(fit.outliers[0].0, 3);
        assert!(fit.outliers[0].1 > 13.8, "{:?}", fit.outliers);
    }

    /// A third of the landmarks metres off (estimates gone wrong) with a start near the
    /// truth: the robust cost keeps the fit on the pose the others agree on and names the
    /// wrong ones as outliers. With plain least squares the gross residuals pull the first
    /// fit to where almost nothing is inside the gate, and the relocalization fails (the
    /// fixed camera's failure after the default scenario's lift, seed 1).
    #[test]
    fn relocalization_ignores_a_third_of_gross_outliers() {
        let sensor = RangeBearing::new(0.05, 0.01);
        let world = ellipse();
        let truth = Pose2::new(0.5, 0.2, 0.1);
        let mut fixes = fixed_at(&sensor, &truth, &world);
        for (k, shift) in [(1, 3.0), (5, -4.0), (8, 3.5), (10, 2.5)] {
            fixes[k].landmark += Vector2::new(shift, 0.5 * shift);
        }
        let start = Pose2::new(0.3, 0.4, 0.0);
        let fit = relocalize(&sensor, &fixes, &start, 13.8).unwrap();
        assert!((fit.pose.x - truth.x).abs() < 1e-6, "{fit:?}");
        assert!((fit.pose.y - truth.y).abs() < 1e-6, "{fit:?}");
        assert!(wrap_angle(fit.pose.theta - truth.theta).abs() < 1e-6);
        let mut out: Vec<usize> = fit.outliers.iter().map(|o| o.0).collect();
        out.sort_unstable();
        assert_eq!(out, [1, 5, 8, 10]);
    }

    /// One observation cannot fix a pose.
    #[test]
    fn relocalization_needs_two_observations() {
        let sensor = RangeBearing::new(0.05, 0.01);
        let l = Vector2::new(2.0, 1.0);
        let z = sensor.observe(&(), &Pose2::identity(), &l).unwrap();
        let one = [Fixed {
            index: 0,
            setting: &(),
            z,
            landmark: l,
            landmark_cov: SMatrix::identity() * 1e-6,
        }];
        assert!(relocalize(&sensor, &one, &Pose2::new(1.0, 0.0, 0.0), 13.8).is_none());
    }
}
