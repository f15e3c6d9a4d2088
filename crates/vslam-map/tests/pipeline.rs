//! The SLAM pipeline end to end on synthetic worlds: noise-free convergence for every
//! sensor model and both initialization forms, consistency with noise, association
//! without identities (NN and JCBB), bad input, and a feature waiting for parallax.

mod common;

use common::*;

use nalgebra::{Matrix3, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_ekf::BlockId;
use vslam_geometry::Pose2;
use vslam_map::{
    Association, FeatureId, InitConfig, LandmarkId, MapError, Measurement, PastPose, Slam,
    SlamConfig, UpdateConfig,
};
use vslam_sensors::{
    BearingOnly, InverseDepthBearing, InverseModel, ObservationModel, PtzCamera, RangeBearing,
    SensorError, TwoViewInverseDepth, Unicycle,
};

fn noise_free_ptz(past_pose: PastPose) {
    let cam = PtzCamera::default();
    let world = ring3(24, 6.0);
    let config = SlamConfig {
        init: InitConfig {
            past_pose,
            ..InitConfig::default()
        },
        ..SlamConfig::default()
    };
    let mut slam = slam_at_origin(filter_noise(), cam, config);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let traj = circle(400, 0.1, 0.5, 3.0, per_step_noise(0.0, 0.0), 0);
    let mut initialized = std::collections::HashMap::<u64, usize>::new();
    let mut seen_with_parallax = std::collections::HashSet::new();
    for s in &traj {
        let obs = observe(&cam, RIGHT, &s.truth, &world, &[0.0, 0.0], &mut rng);
        let report = slam.step(&s.control, s.dt, &obs).unwrap();
        assert!(report.rejected.is_empty(), "{:?}", report.rejected);
        assert!(report.gated_out.is_empty(), "{:?}", report.gated_out);
        for &(i, _) in &report.initialized {
            *initialized.entry(obs[i].feature.unwrap().0).or_default() += 1;
        }
        for o in &obs {
            seen_with_parallax.insert(o.feature.unwrap().0);
        }
        let p = slam.pose();
        assert!(
            (p.x - s.truth.x).abs() < 1e-6 && (p.y - s.truth.y).abs() < 1e-6,
            "pose {p:?} vs {:?}",
            s.truth
        );
    }
    assert!(
        initialized.values().all(|&n| n == 1),
        "a feature was initialized twice: {initialized:?}"
    );
    assert!(
        initialized.len() >= 20,
        "only {} of {} landmarks initialized",
        initialized.len(),
        world.len()
    );
    for l in slam.landmarks() {
        let truth = world[l.info.feature.unwrap().0 as usize];
        assert!(
            (l.mean - truth).norm() <= 1e-6,
            "landmark {:?}: {:?} vs {truth:?}",
            l.info.feature,
            l.mean
        );
    }
    // Clones are all gone or still referenced by the buffer.
    assert_eq!(slam.ekf().num_landmarks(), slam.num_landmarks());
    assert!(slam.ekf().num_clones() <= slam.buffer().len());
}

#[test]
fn noise_free_ptz_cloned() {
    noise_free_ptz(PastPose::Cloned { replay_views: 0 });
}

#[test]
fn noise_free_ptz_seed_form() {
    noise_free_ptz(PastPose::Seed);
}

#[test]
fn noise_free_planar_models() {
    let world = ring2(16, 5.0);
    let zero = per_step_noise(0.0, 0.0);
    let traj = circle(300, 0.1, 0.5, 2.0, zero, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(1);

    let rb = RangeBearing::new(0.05, 0.01);
    let mut s1 = slam_at_origin(filter_noise(), rb, SlamConfig::default());
    let bo = BearingOnly::new(0.01);
    let mut s2 = slam_at_origin(filter_noise(), bo, SlamConfig::default());
    let mut s3 = slam_at_origin(
        filter_noise(),
        TwoViewInverseDepth::new(0.01),
        SlamConfig::default(),
    );
    for s in &traj {
        let o1 = observe(&rb, (), &s.truth, &world, &[0.0, 0.0], &mut rng);
        let o2 = observe(&bo, (), &s.truth, &world, &[0.0], &mut rng);
        s1.step(&s.control, s.dt, &o1).unwrap();
        s2.step(&s.control, s.dt, &o2).unwrap();
        s3.step(&s.control, s.dt, &o2).unwrap();
        for p in [s1.pose(), s2.pose(), s3.pose()] {
            assert!((p.x - s.truth.x).abs() < 1e-6 && (p.y - s.truth.y).abs() < 1e-6);
        }
    }
    assert_eq!(s1.num_landmarks(), world.len());
    assert!(
        s2.num_landmarks() >= world.len() - 2,
        "bearing-only mapped {}",
        s2.num_landmarks()
    );
    for l in s1.landmarks() {
        assert!((l.mean - world[l.info.feature.unwrap().0 as usize]).norm() <= 1e-6);
    }
    for l in s2.landmarks() {
        assert!((l.mean - world[l.info.feature.unwrap().0 as usize]).norm() <= 1e-6);
    }
    // The two-view inverse-depth model sees the same bearings and maps the same points.
    assert_eq!(s3.num_landmarks(), s2.num_landmarks());
    for l in s3.landmarks() {
        let (p, _) = InverseDepthBearing::point(&l.mean).unwrap();
        assert!((p - world[l.info.feature.unwrap().0 as usize]).norm() <= 1e-6);
    }
}

/// The inverse-depth model plugs in with no change to the pipeline: a landmark enters at
/// its first sighting with the prior's σ_ρ on its depth (and the bearing's and heading's
/// σ on its ray), and on a noise-free circle every landmark converges to its true point.
#[test]
fn inverse_depth_landmarks_enter_at_once_and_converge() {
    let world = ring2(16, 5.0);
    let traj = circle(300, 0.1, 0.5, 2.0, per_step_noise(0.0, 0.0), 1);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let s = InverseDepthBearing::new(0.01, 0.4, 0.4);
    let mut slam = slam_at_origin(filter_noise(), s, SlamConfig::default());
    let bo = BearingOnly::new(0.01); // simulates the bearings of the Euclidean points
    let mut first = true;
    for step in &traj {
        let obs = observe(&bo, (), &step.truth, &world, &[0.0], &mut rng);
        let report = slam.step(&step.control, step.dt, &obs).unwrap();
        assert!(
            report.buffered.is_empty(),
            "nothing waits for a second view"
        );
        if first {
            // Nothing was mapped before this step, so nothing updated the pose: each new
            // landmark's block is exactly the pose's (x₀, y₀, φ = θ + b) plus σ_b² on φ,
            // and σ_ρ² on an uncorrelated ρ.
            assert_eq!(report.initialized.len(), obs.len());
            let p = slam.pose_covariance();
            for &(_, id) in &report.initialized {
                let l = slam.landmark(id).unwrap();
                assert_eq!(l.mean[3], 0.4);
                let mut want = nalgebra::Matrix4::zeros();
                want.fixed_view_mut::<3, 3>(0, 0).copy_from(&p);
                want[(2, 2)] += 0.01f64.powi(2);
                want[(3, 3)] = 0.4f64.powi(2);
                assert!((l.cov - want).norm() < 1e-15, "{} vs {want}", l.cov);
                let cross = slam
                    .ekf()
                    .cov_block(vslam_ekf::Block::Robot, vslam_ekf::Block::Id(id))
                    .unwrap();
                for r in 0..3 {
                    for c in 0..3 {
                        assert!((cross[(r, c)] - p[(r, c)]).abs() < 1e-15);
                    }
                    assert_eq!(cross[(r, 3)], 0.0);
                }
            }
            first = false;
        }
        let p = slam.pose();
        assert!(
            (p.x - step.truth.x).hypot(p.y - step.truth.y) < 0.05,
            "pose {p:?} vs {:?}",
            step.truth
        );
    }
    assert_eq!(slam.num_landmarks(), world.len());
    for l in slam.landmarks() {
        let truth = world[l.info.feature.unwrap().0 as usize];
        let (p, _) = InverseDepthBearing::point(&l.mean).unwrap();
        assert!((p - truth).norm() < 1e-3, "{p:?} vs {truth:?}");
    }
}

/// With noise, landmarks seen many times are inside their 3σ ellipsoid (χ²₃ ≤ 14.16) in
/// at least 95 % of cases over a batch of seeded runs (cloned-pose initialization, 6°
/// parallax; odometry σ = 0.01 per step). The seed's form fails the same check badly.
///
/// Known limit, measured while writing this test: with σ = 0.02–0.03 per step the plain
/// EKF's heading linearization makes landmarks over-confident (80–90 % inside) even with
/// the cloned form — the classical EKF-SLAM inconsistency.
#[test]
fn noisy_landmarks_within_three_sigma() {
    let (cloned, _) = three_sigma_fraction(PastPose::Cloned { replay_views: 0 });
    assert!(cloned >= 0.95, "cloned form: {cloned:.3} inside 3σ");
    let (seed_form, _) = three_sigma_fraction(PastPose::Seed);
    assert!(
        seed_form < 0.6,
        "the seed's form is expected to be over-confident: {seed_form:.3}"
    );
}

fn three_sigma_fraction(past_pose: PastPose) -> (f64, usize) {
    let cam = PtzCamera::default();
    let world = ring3(24, 6.0);
    let noise = per_step_noise(0.01, 0.01);
    let config = SlamConfig {
        init: InitConfig {
            past_pose,
            min_parallax_deg: 6.0,
            ..InitConfig::default()
        },
        ..SlamConfig::default()
    };
    let (mut inside, mut total) = (0usize, 0usize);
    for seed in 0..6 {
        let mut slam = slam_at_origin(noise, cam, config.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        for s in &circle(380, 0.1, 0.5, 3.0, noise, seed) {
            let obs = observe(&cam, RIGHT, &s.truth, &world, &[1.0, 1.0], &mut rng);
            slam.step(&s.control, s.dt, &obs).unwrap();
        }
        for l in slam.landmarks().iter().filter(|l| l.info.times_seen >= 20) {
            let e = l.mean - world[l.info.feature.unwrap().0 as usize];
            let d2 = e.dot(&(l.cov.try_inverse().unwrap() * e));
            total += 1;
            inside += usize::from(d2 <= 14.16);
        }
    }
    assert!(total >= 60, "too few well-seen landmarks: {total}");
    (inside as f64 / total as f64, total)
}

/// Fraction of inverse-depth landmarks (seen ≥ 20 times) whose Euclidean point lies inside
/// its 3σ ellipse (χ²₂ ≤ 11.83), over seeded noisy runs (odometry σ = 0.01 per step,
/// bearings σ = 0.01 rad) of `sensor` under `config`; and their mean NEES.
fn inverse_depth_three_sigma_fraction<O>(sensor: O, config: SlamConfig) -> (f64, f64, usize)
where
    O: InverseModel<1, 4, Setting = ()> + Copy,
{
    let world = ring2(16, 5.0);
    let noise = per_step_noise(0.01, 0.01);
    let bo = BearingOnly::new(0.01);
    let (mut inside, mut total, mut nees) = (0usize, 0usize, 0.0);
    for seed in 0..8 {
        let mut slam = slam_at_origin(noise, sensor, config.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(200 + seed);
        for st in &circle(300, 0.1, 0.5, 2.0, noise, seed) {
            let obs = observe(&bo, (), &st.truth, &world, &[0.01], &mut rng);
            slam.step(&st.control, st.dt, &obs).unwrap();
        }
        for l in slam.landmarks().iter().filter(|l| l.info.times_seen >= 20) {
            let (p, j) = InverseDepthBearing::point(&l.mean).unwrap();
            let cov = j * l.cov * j.transpose();
            let e = p - world[l.info.feature.unwrap().0 as usize];
            total += 1;
            let d2 = e.dot(&(cov.try_inverse().unwrap() * e));
            nees += d2;
            inside += usize::from(d2 <= 11.83);
        }
    }
    assert!(total >= 60, "too few well-seen landmarks: {total}");
    (inside as f64 / total as f64, nees / total as f64, total)
}

/// With noise, inverse-depth landmarks are consistent: their points are inside the 3σ
/// ellipse in ≥ 95 % of cases, and their mean NEES is near its expected 2 (2.01 measured
/// over 128 landmarks). A prior that claims to know the depth (ρ₀ = 0.5 ± 0.01, i.e. 2 m,
/// for landmarks 3–7 m away) fails the same check.
#[test]
fn inverse_depth_landmarks_within_three_sigma() {
    let one_view = |rho, sigma_rho| {
        inverse_depth_three_sigma_fraction(
            InverseDepthBearing::new(0.01, rho, sigma_rho),
            SlamConfig::default(),
        )
    };
    let (wide, nees, n) = one_view(0.4, 0.4);
    assert!(wide >= 0.95, "ρ₀ = 0.4 ± 0.4: {wide:.3} of {n} inside 3σ");
    assert!((1.2..=3.0).contains(&nees), "mean NEES {nees:.2} over {n}");
    let (tight, _, n) = one_view(0.5, 0.01);
    assert!(
        tight < 0.6,
        "an over-confident prior is expected to fail: {tight:.3} of {n}"
    );
}

/// Two-view inverse-depth landmarks, initialized at only 4° of parallax (MRCLAM uses 5°)
/// from a cloned pose and the current one, with the sightings taken meanwhile replayed
/// and iterated updates as on MRCLAM, are as consistent: ≥ 95 % inside 3σ and a mean NEES near 2
/// (measured: 100 % and 1.79 over 128 landmarks).
#[test]
fn two_view_inverse_depth_landmarks_within_three_sigma() {
    let config = SlamConfig {
        init: InitConfig {
            min_parallax_deg: 4.0,
            past_pose: PastPose::Cloned { replay_views: 16 },
            ..InitConfig::default()
        },
        update: UpdateConfig::block(3),
        ..SlamConfig::default()
    };
    let (inside, nees, n) =
        inverse_depth_three_sigma_fraction(TwoViewInverseDepth::new(0.01), config);
    assert!(inside >= 0.95, "{inside:.3} of {n} inside 3σ");
    assert!((1.2..=3.0).contains(&nees), "mean NEES {nees:.2} over {n}");
}

/// Nearest neighbour without identities on a map of nearby landmarks: no wrong match.
#[test]
fn nearest_neighbour_makes_no_wrong_match() {
    // Landmarks 0.8 m apart on a ring; range–bearing with realistic noise.
    let world = ring2(30, 4.0);
    let rb = RangeBearing::new(0.03, 0.005);
    let noise = per_step_noise(0.01, 0.01);
    let config = SlamConfig {
        association: Association::NearestNeighbour,
        gate_probability: 0.99,
        ..SlamConfig::default()
    };
    let mut slam = slam_at_origin(noise, rb, config);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut matched, mut wrong) = (0, 0);
    for s in &circle(300, 0.1, 0.4, 1.5, noise, 7) {
        let mut obs = observe(&rb, (), &s.truth, &world, &[0.03, 0.005], &mut rng);
        obs.retain(|o| o.z[0] < 3.0 && o.z[1].abs() < 0.8);
        let report = slam.step(&s.control, s.dt, &obs).unwrap();
        for &(i, id) in &report.matched {
            matched += 1;
            let info = slam.landmark_infos().find(|l| l.id == id).unwrap();
            wrong += usize::from(info.feature != obs[i].feature);
        }
    }
    assert!(matched > 500, "only {matched} matches");
    assert_eq!(wrong, 0, "{wrong} wrong matches out of {matched}");
    // Never two landmarks for one feature.
    let mut features: Vec<_> = slam.landmark_infos().map(|l| l.feature).collect();
    let n = features.len();
    features.dedup();
    assert_eq!(features.len(), n);
}

/// Two landmarks at the same range, 0.2 rad apart; the robot's heading is off by 0.13 rad
/// and uncertain. Nearest neighbour pairs greedily and gets both wrong; JCBB sees that
/// only the hypothesis with a common heading error is jointly compatible.
#[test]
fn jcbb_beats_nearest_neighbour_on_an_ambiguous_case() {
    let a = Vector2::new(5.0, 0.0);
    let b = Vector2::new(5.0 * 0.2f64.cos(), 5.0 * 0.2f64.sin());
    let rb = RangeBearing::new(0.01, 0.005);
    let run = |association| {
        let motion = Unicycle::new(per_step_noise(0.001, 0.2)).unwrap();
        let config = SlamConfig {
            association,
            ..SlamConfig::default()
        };
        let mut slam = Slam::new(motion, rb, config, Pose2::identity(), Matrix3::zeros()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut at = |p: &Pose2| observe(&rb, (), p, &[a, b], &[0.0, 0.0], &mut rng);
        let first = slam
            .step(&Vector2::zeros(), 0.0, &at(&Pose2::identity()))
            .unwrap();
        assert_eq!(first.initialized.len(), 2);
        // The robot turned by 0.13 rad without the odometry noticing (σ_θ = 0.2 after 1 s).
        let report = slam
            .step(&Vector2::zeros(), 1.0, &at(&Pose2::new(0.0, 0.0, 0.13)))
            .unwrap();
        let ids: Vec<LandmarkId> = slam.landmark_infos().map(|l| l.id).collect();
        let mut assignment = [None, None];
        for &(i, id) in &report.matched {
            assignment[i] = Some(ids.iter().position(|&x| x == id).unwrap());
        }
        assignment
    };
    let nn = run(Association::NearestNeighbour);
    let jc = run(Association::jcbb());
    assert_eq!(
        jc,
        [Some(0), Some(1)],
        "JCBB must pair each observation with its own landmark"
    );
    assert_ne!(
        nn,
        [Some(0), Some(1)],
        "this case is built to fool nearest neighbour: {nn:?}"
    );
}

#[test]
fn bad_input_is_reported_and_changes_nothing_else() {
    let cam = PtzCamera::default();
    let world = ring3(24, 6.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let zero = per_step_noise(0.0, 0.0);
    let traj = circle(120, 0.1, 0.5, 3.0, zero, 3);
    let mk = || slam_at_origin(filter_noise(), cam, SlamConfig::default());
    let (mut good, mut bad) = (mk(), mk());
    for (k, s) in traj.iter().enumerate() {
        let obs = observe(&cam, RIGHT, &s.truth, &world, &[0.5, 0.5], &mut rng);
        let mut polluted = obs.clone();
        // A NaN pixel of a fresh feature, and a NaN pan.
        polluted.push(Measurement {
            feature: Some(FeatureId(900)),
            setting: RIGHT,
            z: Vector2::new(f64::NAN, 10.0),
        });
        let mut nan_pan = RIGHT;
        nan_pan.pan = f64::NAN;
        polluted.push(Measurement {
            feature: Some(FeatureId(901)),
            setting: nan_pan,
            z: Vector2::new(300.0, 200.0),
        });
        // An observation, claimed to be of a mapped landmark, taken with the camera turned
        // away so that the landmark is behind it.
        if let Some(f) = obs
            .first()
            .and_then(|o| o.feature)
            .filter(|f| good.landmark_of(*f).is_some())
        {
            let mut away = RIGHT;
            away.pan = -std::f64::consts::FRAC_PI_2;
            polluted.push(Measurement {
                feature: Some(f),
                setting: away,
                z: Vector2::new(320.0, 240.0),
            });
        }
        let n_extra = polluted.len() - obs.len();
        good.step(&s.control, s.dt, &obs).unwrap();
        let report = bad.step(&s.control, s.dt, &polluted).unwrap();
        assert_eq!(
            report.rejected.len(),
            n_extra,
            "step {k}: {:?}",
            report.rejected
        );
        assert!(report.rejected.iter().all(|r| r.index >= obs.len()));
        if n_extra == 3 {
            assert!(
                report
                    .rejected
                    .iter()
                    .any(|r| matches!(r.error, MapError::Sensor(SensorError::BehindCamera { .. })))
            );
        }
        assert!(report.rejected.iter().any(|r| matches!(
            r.error,
            MapError::Sensor(SensorError::NonFinite {
                what: "pixel u",
                ..
            })
        )));
        assert!(report.rejected.iter().any(|r| matches!(
            r.error,
            MapError::Sensor(SensorError::NonFinite { what: "pan", .. })
        )));
        assert_eq!(good.ekf().mean(), bad.ekf().mean(), "step {k}");
    }
    assert!(good.num_landmarks() > 5);
    // Unknown landmark ids are typed errors, nothing changes.
    let before = good.ekf().mean().to_vec();
    assert!(matches!(
        good.remove_landmark(BlockId(12345)),
        Err(MapError::UnknownLandmark(BlockId(12345)))
    ));
    assert!(matches!(
        good.landmark(BlockId(12345)),
        Err(MapError::UnknownLandmark(_))
    ));
    assert_eq!(before, good.ekf().mean());
    // A NaN control is an error and changes nothing.
    assert!(good.step(&Vector2::new(f64::NAN, 0.0), 0.1, &[]).is_err());
    assert_eq!(before, good.ekf().mean());
}

#[test]
fn zero_parallax_stays_buffered() {
    // The robot stands still: every second view has zero parallax.
    let bo = BearingOnly::new(0.01);
    let mut slam = Slam::new(
        Unicycle::default(),
        bo,
        SlamConfig::default(),
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let l = Vector2::new(3.0, 1.0);
    for _ in 0..10 {
        let z = bo.observe(&(), &Pose2::identity(), &l).unwrap();
        let r = slam
            .step(
                &Vector2::zeros(),
                0.1,
                &[Measurement {
                    feature: Some(FeatureId(1)),
                    setting: (),
                    z,
                }],
            )
            .unwrap();
        assert_eq!(r.buffered, vec![0]);
        assert!(r.initialized.is_empty());
    }
    assert_eq!(slam.num_landmarks(), 0);
    assert_eq!(slam.buffer().len(), 1);
}
