//! Held components (`Ekf::hold` / `Ekf::release`) against the Schmidt–Kalman update
//! written out with dense matrices: the gain of the held components set to zero, the
//! covariance by the Joseph form (I − K H) P (I − K H)ᵀ + K R Kᵀ, valid for any gain.
//! Also: the refusals (a block that moved, a covariance that grew, a bad index) leave
//! the filter unchanged.

mod common;
mod reference;

use common::Rng;
use faer::Mat;
use proptest::prelude::*;
use reference::inverse;
use vslam_ekf::{Block, Ekf, EkfError, Observations};

fn dense(p: vslam_ekf::Covariance<'_>, n: usize) -> Mat<f64> {
    Mat::from_fn(n, n, |i, j| p[(i, j)])
}

/// A 4-D robot (x, y, θ, s) and two 3-D landmarks, all correlated.
fn filter(rng: &mut Rng) -> Ekf {
    let p = rng.spd(4, 1.0, 0.5);
    let mut ekf = Ekf::new(&[0.1, 0.2, 0.3, 1.0], p.as_ref(), &[2]).unwrap();
    for _ in 0..2 {
        let g = rng.mat(3, 4, 1.0);
        let added = rng.spd(3, 1.0, 0.3);
        ekf.insert_landmark(
            &rng.vec(3, 1.0),
            &[],
            &[(Block::Robot, g.as_ref())],
            added.as_ref(),
        )
        .unwrap();
    }
    ekf
}

fn snapshot(ekf: &Ekf) -> (Vec<u64>, Vec<u64>) {
    let n = ekf.dim();
    let p = ekf.covariance();
    (
        ekf.mean().iter().map(|v| v.to_bits()).collect(),
        (0..n * n).map(|k| p[(k / n, k % n)].to_bits()).collect(),
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// One or more updates between hold and release equal the dense Schmidt update
    /// (stacked into one, which is what a sequence of linear updates is).
    #[test]
    fn release_after_updates_is_the_schmidt_update(seed in any::<u64>(), held_s in any::<bool>()) {
        let mut rng = Rng(seed);
        let mut ekf = filter(&mut rng);
        let n = ekf.dim();
        let lm = ekf.landmark_ids().next().unwrap();
        let held: Vec<usize> = if held_s { vec![3] } else { vec![2, 3] };
        let (x0, p0) = (ekf.mean().to_vec(), dense(ekf.covariance(), n));
        // Two observations of 2 rows each over the robot and the first landmark.
        let (mut hs, mut ys, mut rs) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..2 {
            hs.push((rng.mat(2, 4, 1.0), rng.mat(2, 3, 1.0)));
            ys.push(vec![rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)]);
            rs.push(rng.spd(2, 1.0, 0.2));
        }
        let h = Mat::from_fn(4, n, |i, j| {
            let (hr, hl) = &hs[i / 2];
            match j { 0..4 => hr[(i % 2, j)], 4..7 => hl[(i % 2, j - 4)], _ => 0.0 }
        });
        let r = Mat::from_fn(4, 4, |i, j| if i / 2 == j / 2 { rs[i / 2][(i % 2, j % 2)] } else { 0.0 });
        let y = Mat::from_fn(4, 1, |i, _| ys[i / 2][i % 2]);
        // The filter: hold, two updates (one per observation), release.
        let h_ = ekf.hold(Block::Robot, &held).unwrap();
        for k in 0..2 {
            let mut obs = Observations::new();
            // Sequential: each innovation about the current mean, as a linear model.
            let shift = h.subrows(2 * k, 2) * Mat::from_fn(n, 1, |i, _| ekf.mean()[i] - x0[i]);
            let yk = [ys[k][0] - shift[(0, 0)], ys[k][1] - shift[(1, 0)]];
            obs.push(&yk, &[(Block::Robot, hs[k].0.as_ref()), (Block::Id(lm), hs[k].1.as_ref())], rs[k].as_ref()).unwrap();
            ekf.update(&obs).unwrap();
        }
        ekf.release(h_).unwrap();
        // Dense Schmidt: the optimal gain with the held rows zeroed, Joseph covariance.
        let s = &h * &p0 * h.transpose() + &r;
        let mut k = &p0 * h.transpose() * inverse(s.as_ref());
        for &c in &held { for j in 0..4 { k[(c, j)] = 0.0; } }
        let x = Mat::from_fn(n, 1, |i, _| x0[i]) + &k * &y;
        let a = Mat::<f64>::identity(n, n) - &k * &h;
        let p = &a * &p0 * a.transpose() + &k * &r * k.transpose();
        for i in 0..n {
            prop_assert!((ekf.mean()[i] - x[(i, 0)]).abs() < 1e-9, "x[{}]: {} vs {}", i, ekf.mean()[i], x[(i, 0)]);
            for j in 0..n {
                let (got, want) = (ekf.covariance()[(i, j)], p[(i, j)]);
                prop_assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "P[{},{}]: {} vs {}", i, j, got, want);
            }
        }
        for &c in &held {
            prop_assert_eq!(ekf.mean()[c].to_bits(), x0[c].to_bits());
        }
    }
}

#[test]
fn a_release_the_schmidt_update_does_not_cover_is_refused_and_changes_nothing() {
    let mut rng = Rng(7);
    let mut ekf = filter(&mut rng);
    // A bad index, and one given twice.
    for bad in [&[4][..], &[3, 3][..]] {
        let e = ekf.hold(Block::Robot, bad).unwrap_err();
        assert!(
            matches!(e, EkfError::InvalidComponent { dim: 4, .. }),
            "{e}"
        );
    }
    // The held component's variance grew (a prediction with noise on it).
    let held = ekf.hold(Block::Robot, &[3]).unwrap();
    let mut q = Mat::<f64>::zeros(4, 4);
    q[(3, 3)] = 0.1;
    let mean = ekf.robot_mean().to_vec();
    ekf.predict(&mean, Mat::<f64>::identity(4, 4).as_ref(), q.as_ref())
        .unwrap();
    let before = snapshot(&ekf);
    let e = ekf.release(held).unwrap_err();
    assert!(matches!(e, EkfError::NotPositiveSemidefinite { .. }), "{e}");
    assert_eq!(snapshot(&ekf), before);
    // The block moved: a landmark before it was removed.
    let first = ekf.landmark_ids().next().unwrap();
    let last = ekf.landmark_ids().last().unwrap();
    let held = ekf.hold(last, &[0]).unwrap();
    ekf.marginalize(first).unwrap();
    let before = snapshot(&ekf);
    assert_eq!(ekf.release(held).unwrap_err(), EkfError::StaleHold);
    assert_eq!(snapshot(&ekf), before);
    // Held and released with nothing in between: bit for bit unchanged.
    let before = snapshot(&ekf);
    let held = ekf.hold(Block::Robot, &[1, 3]).unwrap();
    ekf.release(held).unwrap();
    assert_eq!(snapshot(&ekf), before);
}
