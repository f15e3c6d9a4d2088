//! How the pipeline keeps its map and buffer: a bounded map, landmarks that keep failing
//! the gate dropped and remapped, replayed views, the clone bookkeeping of an
//! observability-constrained run, and observations without a feature id.

mod common;

use common::*;
use std::num::{NonZeroU32, NonZeroUsize};

use nalgebra::{Matrix3, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::Pose2;
use vslam_map::{
    Association, FeatureId, InitConfig, LandmarkId, MapError, MapLimit, Measurement, PastPose,
    Recovery, RemovalRule, RetireConfig, Slam, SlamConfig,
};
use vslam_sensors::{BearingOnly, ObservationModel, RangeBearing, Unicycle, UnicycleNoise};

#[test]
fn bounded_map_keeps_its_limit() {
    for rule in [
        RemovalRule::LeastRecentlySeen,
        RemovalRule::LeastInformative,
    ] {
        let world = ring2(40, 5.0);
        let rb = RangeBearing::new(0.05, 0.01);
        let config = SlamConfig {
            retire: RetireConfig {
                map_limit: Some(MapLimit {
                    max_landmarks: NonZeroUsize::new(8).unwrap(),
                    rule,
                }),
                ..RetireConfig::default()
            },
            ..SlamConfig::default()
        };
        let mut slam = slam_at_origin(filter_noise(), rb, config);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut removed = 0;
        for s in &circle(400, 0.1, 0.5, 2.0, filter_noise(), 11) {
            let mut obs = observe(&rb, (), &s.truth, &world, &[0.05, 0.01], &mut rng);
            obs.retain(|o| o.z[1].abs() < 0.5 && o.z[0] < 5.0);
            let r = slam.step(&s.control, s.dt, &obs).unwrap();
            removed += r.removed.len();
            assert!(slam.num_landmarks() <= 8);
            assert_eq!(slam.ekf().num_landmarks(), slam.num_landmarks());
            assert_eq!(slam.ekf().num_clones(), 0, "range–bearing needs no clones");
        }
        assert!(removed > 10, "{rule:?}: the limit never acted ({removed})");
        let c = slam.ekf().covariance().to_mat();
        let c = c.as_ref();
        let n = c.nrows();
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| c[(i, j)]);
        assert!((&m - m.transpose()).abs().max() < 1e-9);
        assert!(m.symmetric_eigenvalues().min() > -1e-9);
    }
}

/// A landmark that moves after it was mapped fails the gate at every sighting. With
/// `drop_after_gated = K` it is removed after exactly K such steps, then mapped again near its
/// new place; without the option it stays wrong for good.
#[test]
fn landmark_failing_the_gate_is_dropped_and_remapped() {
    let world0 = ring2(12, 4.0);
    let rb = RangeBearing::new(0.02, 0.005);
    let moved = Vector2::new(world0[3].x + 1.0, world0[3].y - 0.8);
    let run = |drop_after_gated: Option<u32>| {
        let mut world = world0.clone();
        let config = SlamConfig {
            retire: RetireConfig {
                drop_after_gated: drop_after_gated.map(|n| NonZeroU32::new(n).unwrap()),
                ..RetireConfig::default()
            },
            recovery: Recovery::Off,
            ..SlamConfig::default()
        };
        let mut slam = slam_at_origin(filter_noise(), rb, config);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let original = world[3];
        let (mut gated_steps, mut removed_at) = (0, None);
        for (k, s) in circle(600, 0.1, 0.5, 2.0, filter_noise(), 5)
            .iter()
            .enumerate()
        {
            world[3] = if k < 200 { original } else { moved };
            let obs = observe(&rb, (), &s.truth, &world, &[0.02, 0.005], &mut rng);
            let r = slam.step(&s.control, s.dt, &obs).unwrap();
            if removed_at.is_none() && r.gated_out.iter().any(|g| g.0 == 3) {
                gated_steps += 1;
            }
            if !r.removed.is_empty() {
                assert_eq!(r.removed.len(), 1);
                assert!(removed_at.is_none(), "removed twice");
                removed_at = Some(gated_steps);
            }
        }
        let id = slam.landmark_of(FeatureId(3));
        (removed_at, id.map(|id| slam.landmark(id).unwrap().mean))
    };
    let (removed_at, remapped) = run(Some(4));
    assert_eq!(removed_at, Some(4), "removed after exactly 4 gated steps");
    let remapped = remapped.expect("the feature is mapped again");
    assert!((remapped - moved).norm() < 0.1, "{remapped} vs {moved}");
    let (removed_at, kept) = run(None);
    assert_eq!(removed_at, None);
    let kept = kept.unwrap();
    assert!(
        (kept - moved).norm() > 0.5,
        "without the option it stays wrong: {kept} vs {moved}"
    );
}

/// The name of the configuration field a bearing-only pipeline refuses, if any.
fn refused_field(config: SlamConfig) -> Option<&'static str> {
    match Slam::new(
        Unicycle::new(filter_noise()).unwrap(),
        BearingOnly::new(0.01),
        config,
        Pose2::identity(),
        Matrix3::zeros(),
    ) {
        Err(MapError::InvalidConfig { name, .. }) => Some(name),
        _ => None,
    }
}

/// `drop_after_gated = 0` is "never" (so that a file can switch off a default that is on,
/// as the MRCLAM bearing-only defaults are), a negative count cannot be written, and 1 is
/// one strike.
#[test]
fn drop_after_gated_of_zero_is_never() {
    let never: SlamConfig = toml::from_str("[retire]\ndrop_after_gated = 0").unwrap();
    assert_eq!(never.retire.drop_after_gated, None);
    assert_eq!(never, SlamConfig::default());
    let err = toml::from_str::<SlamConfig>("[retire]\ndrop_after_gated = -1")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("drop_after_gated") || err.contains("-1"),
        "{err}"
    );
    let one: SlamConfig = toml::from_str("[retire]\ndrop_after_gated = 1").unwrap();
    assert_eq!(one.retire.drop_after_gated, NonZeroU32::new(1));
    assert_eq!(refused_field(one), None);
}

/// Bearing-only on a noisy circle, with or without replaying the buffered later views;
/// returns, over seeded runs, the mean error and NEES of landmarks as they enter the map,
/// how many entered and how many views were replayed, after checking the clone
/// bookkeeping at every step.
fn bearing_only_with_replay(replay_views: usize) -> (f64, usize, usize, f64) {
    let world = ring2(16, 5.0);
    let noise = per_step_noise(0.01, 0.01);
    let bo = BearingOnly::new(0.01);
    let config = SlamConfig {
        init: InitConfig {
            past_pose: PastPose::Cloned { replay_views },
            min_parallax_deg: 8.0,
            ..InitConfig::default()
        },
        ..SlamConfig::default()
    };
    let (mut err, mut nees, mut mapped, mut replayed) = (0.0, 0.0, 0usize, 0usize);
    for seed in 0..8 {
        let mut slam = slam_at_origin(noise, bo, config.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(300 + seed);
        for s in &circle(300, 0.1, 0.5, 2.0, noise, seed) {
            let obs = observe(&bo, (), &s.truth, &world, &[0.01], &mut rng);
            let report = slam.step(&s.control, s.dt, &obs).unwrap();
            replayed += report.replayed;
            // The landmark as it enters the map (after the replay).
            for (_, id) in &report.initialized {
                let l = slam.landmark(*id).unwrap();
                let e = l.mean - world[l.info.feature.unwrap().0 as usize];
                err += e.norm();
                nees += e.dot(&(l.cov.try_inverse().unwrap() * e));
                mapped += 1;
            }
            // Every block besides the landmarks is a clone some buffer entry still uses,
            // and no entry keeps more later views than allowed.
            let mut clones: Vec<LandmarkId> =
                slam.buffer().iter().flat_map(|e| e.clones()).collect();
            clones.sort();
            clones.dedup();
            assert_eq!(slam.ekf().num_landmarks(), slam.num_landmarks());
            assert_eq!(
                slam.ekf().num_clones(),
                clones.len(),
                "step {}",
                report.step
            );
            assert!(slam.buffer().iter().all(|e| e.later.len() <= replay_views));
        }
    }
    (err / mapped as f64, mapped, replayed, nees / mapped as f64)
}

/// The sightings taken while a feature waits for parallax are applied once its landmark
/// exists: they are counted, their clones leave the state with the buffer entry, and the
/// map is more accurate than with the first view alone and still consistent.
#[test]
fn replayed_views_sharpen_the_map() {
    let (plain_err, plain_mapped, plain_replayed, plain_nees) = bearing_only_with_replay(0);
    let (err, mapped, replayed, nees) = bearing_only_with_replay(8);
    assert_eq!(plain_replayed, 0);
    assert!(
        replayed >= mapped,
        "replayed {replayed} for {mapped} landmarks"
    );
    assert!(
        mapped >= plain_mapped * 9 / 10,
        "{mapped} vs {plain_mapped}"
    );
    assert!(
        err < 0.8 * plain_err,
        "mean landmark error at entry {err:.4} with replay vs {plain_err:.4} without"
    );
    // 2-dof NEES: mean 2 when consistent.
    assert!(
        nees < 4.0,
        "mean NEES {nees:.2} (without replay {plain_nees:.2})"
    );
}

#[test]
fn replay_needs_the_cloned_form() {
    // Replayed views with the seed form cannot be written (it was refused by `validate`,
    // naming `replay_views`; they are now a field of the cloned form only).
    let err =
        toml::from_str::<SlamConfig>("[init]\npast_pose = { kind = \"seed\", replay_views = 4 }")
            .unwrap_err()
            .to_string();
    assert!(err.contains("replay_views"), "{err}");
    // Either alone is fine.
    for (text, past_pose) in [
        (
            "[init]\npast_pose = { kind = \"cloned\", replay_views = 4 }",
            PastPose::Cloned { replay_views: 4 },
        ),
        ("[init]\npast_pose = { kind = \"seed\" }", PastPose::Seed),
    ] {
        let config: SlamConfig = toml::from_str(text).unwrap();
        assert_eq!(config.init.past_pose, past_pose);
        assert_eq!(refused_field(config), None);
    }
}

/// With observability-constrained Jacobians a long bearing-only run (pose clones for
/// every buffered view) maps every landmark, and the filter's blocks are exactly the
/// landmarks plus the clones the buffer still uses: none leaks, so the state stays
/// bounded.
///
/// (It checked the private gauge had one entry per filter block; the gauge cannot be seen
/// from outside, so its bookkeeping is now a unit test of the state's operations in
/// `src/gauge.rs`, and this checks the filter side of it.)
#[test]
fn gauge_tracks_every_block_through_a_bearing_only_run() {
    let config = SlamConfig {
        jacobians: vslam_map::Jacobians::ObservabilityConstrained,
        ..SlamConfig::default()
    };
    let sensor = BearingOnly::new(0.005);
    let mut slam: Slam<Unicycle, BearingOnly, 3, 2, 1, 2> = Slam::new(
        Unicycle::new(UnicycleNoise::default()).unwrap(),
        sensor,
        config,
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let world: Vec<Vector2<f64>> = (0..12)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 12.0;
            Vector2::new(4.0 * a.cos(), 2.0 + 4.0 * a.sin())
        })
        .collect();
    let motion = Unicycle::default();
    let mut truth = Pose2::identity();
    let u = vslam_sensors::Odometry::new(0.5, 0.25);
    let mut max_clones = 0;
    for _ in 0..300 {
        truth = motion.propagate_pose(&truth, &u, 0.1).unwrap();
        let obs: Vec<Measurement<(), 1>> = world
            .iter()
            .enumerate()
            .filter_map(|(k, l)| {
                let z = sensor.observe(&(), &truth, l).ok()?;
                Some(Measurement {
                    feature: Some(FeatureId(k as u64)),
                    setting: (),
                    z,
                })
            })
            .collect();
        let report = slam.step(&u.to_vector(), 0.1, &obs).unwrap();
        assert!(report.rejected.is_empty(), "{:?}", report.rejected);
        let mut clones: Vec<LandmarkId> = slam.buffer().iter().flat_map(|e| e.clones()).collect();
        clones.sort();
        clones.dedup();
        let in_filter: Vec<LandmarkId> = slam
            .ekf()
            .blocks()
            .filter(|b| b.1 == vslam_ekf::BlockKind::Clone)
            .map(|b| b.0)
            .collect();
        assert_eq!(in_filter, clones, "step {}", report.step);
        assert_eq!(slam.ekf().num_landmarks(), slam.num_landmarks());
        assert!(slam.ekf().num_clones() <= slam.buffer().len());
        max_clones = max_clones.max(slam.ekf().num_clones());
    }
    assert!(max_clones > 0, "the run used clones");
    assert_eq!(slam.num_landmarks(), 12);
    assert_eq!(slam.ekf().num_clones(), 0, "every buffered view was used");
    assert_eq!(slam.ekf().dim(), 3 + 2 * 12);
}

/// With known association an observation without a feature id has nothing to be matched
/// by: it is rejected with `NoFeatureId` at every step and never becomes a landmark
/// (before the restructuring it silently became a new landmark each time).
#[test]
fn known_association_rejects_an_observation_without_a_feature_id() {
    let rb = RangeBearing::new(0.05, 0.01);
    let mut slam = slam_at_origin(filter_noise(), rb, SlamConfig::default());
    let (a, b) = (Vector2::new(3.0, 1.0), Vector2::new(2.0, -2.0));
    let mut truth = Pose2::identity();
    for _ in 0..5 {
        truth = Pose2::new(truth.x + 0.1, truth.y, 0.0);
        let obs = [
            Measurement {
                feature: Some(FeatureId(0)),
                setting: (),
                z: rb.observe(&(), &truth, &a).unwrap(),
            },
            Measurement {
                feature: None,
                setting: (),
                z: rb.observe(&(), &truth, &b).unwrap(),
            },
        ];
        let r = slam.step(&Vector2::new(1.0, 0.0), 0.1, &obs).unwrap();
        assert_eq!(
            r.rejected,
            vec![vslam_map::Rejection {
                index: 1,
                error: MapError::NoFeatureId { index: 1 }
            }]
        );
        assert!(r.initialized.iter().all(|&(i, _)| i == 0));
        assert!(r.matched.iter().all(|&(i, _)| i == 0));
        assert_eq!(slam.num_landmarks(), 1);
    }
}

/// A two-view model pairs a feature's views by its id: a feature-less observation that no
/// landmark takes is rejected with `NoFeatureId` and not buffered (before: silently
/// ignored). A single-view model under nearest-neighbour association needs no id: the
/// feature-less landmark is mapped once and then matched.
#[test]
fn a_feature_less_observation_is_refused_where_an_id_is_needed() {
    let bo = BearingOnly::new(0.01);
    let config = SlamConfig {
        association: Association::NearestNeighbour,
        ..SlamConfig::default()
    };
    let mut slam = slam_at_origin(filter_noise(), bo, config.clone());
    let l = Vector2::new(3.0, 1.0);
    let mut truth = Pose2::identity();
    for _ in 0..20 {
        truth = Pose2::new(truth.x + 0.1, truth.y, 0.0);
        let obs = [Measurement {
            feature: None,
            setting: (),
            z: bo.observe(&(), &truth, &l).unwrap(),
        }];
        let r = slam.step(&Vector2::new(1.0, 0.0), 0.1, &obs).unwrap();
        assert_eq!(
            r.rejected,
            vec![vslam_map::Rejection {
                index: 0,
                error: MapError::NoFeatureId { index: 0 }
            }]
        );
        assert!(r.buffered.is_empty() && r.initialized.is_empty());
        assert_eq!(slam.buffer().len(), 0);
        assert_eq!(slam.num_landmarks(), 0);
    }
    let rb = RangeBearing::new(0.05, 0.01);
    let mut slam = slam_at_origin(filter_noise(), rb, config);
    let mut truth = Pose2::identity();
    for k in 0..20 {
        truth = Pose2::new(truth.x + 0.1, truth.y, 0.0);
        let obs = [Measurement {
            feature: None,
            setting: (),
            z: rb.observe(&(), &truth, &l).unwrap(),
        }];
        let r = slam.step(&Vector2::new(1.0, 0.0), 0.1, &obs).unwrap();
        assert!(r.rejected.is_empty(), "{:?}", r.rejected);
        if k == 0 {
            assert_eq!(r.initialized.len(), 1);
        } else {
            assert_eq!(r.matched.len(), 1, "step {k}: {r:?}");
        }
        assert_eq!(slam.num_landmarks(), 1);
    }
}
