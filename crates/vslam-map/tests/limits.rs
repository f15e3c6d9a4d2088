//! Property test: over long random runs the buffer and the bounded map stay within their
//! limits, clones never leak, and P stays symmetric positive semi-definite.

mod common;

use common::*;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::num::NonZeroUsize;

use vslam_map::{
    BufferConfig, InitConfig, MapLimit, PastPose, RemovalRule, RetireConfig, SlamConfig,
};
use vslam_sensors::{BearingOnly, UnicycleNoise};

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn buffer_and_map_stay_bounded(seed in 0u64..1000, max_entries in 4usize..16, max_landmarks in 1usize..10,
                                   max_age in 2.0f64..8.0, lru in any::<bool>(), cloned in any::<bool>()) {
        let world = ring2(40, 5.0);
        let bo = BearingOnly::new(0.01);
        let noise = UnicycleNoise { sigma_v: 0.02, sigma_omega: 0.02, k_v: 0.0, k_omega: 0.0, reference_dt: None };
        let config = SlamConfig {
            init: InitConfig {
                buffer: BufferConfig { max_age_s: max_age, max_entries },
                past_pose: if cloned { PastPose::Cloned { replay_views: 0 } } else { PastPose::Seed },
                ..InitConfig::default()
            },
            retire: RetireConfig {
                map_limit: Some(MapLimit {
                    max_landmarks: NonZeroUsize::new(max_landmarks).unwrap(),
                    rule: if lru { RemovalRule::LeastRecentlySeen } else { RemovalRule::LeastInformative },
                }),
                ..RetireConfig::default()
            },
            ..SlamConfig::default()
        };
        let mut slam = slam_at_origin(noise, bo, config);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut initialized, mut max_buffer) = (0, 0);
        for s in &circle(250, 0.1, 0.5, 2.0, noise, seed) {
            let mut obs = observe(&bo, (), &s.truth, &world, &[0.01], &mut rng);
            obs.retain(|o| o.z[0].abs() < 0.6);
            let r = slam.step(&s.control, s.dt, &obs).unwrap();
            initialized += r.initialized.len();
            max_buffer = max_buffer.max(slam.buffer().len());
            prop_assert!(slam.buffer().len() <= max_entries);
            prop_assert!(slam.num_landmarks() <= max_landmarks);
            prop_assert!(slam.buffer().iter().all(|e| slam.time() - e.time <= max_age + 1e-9));
            prop_assert_eq!(slam.ekf().num_landmarks(), slam.num_landmarks());
            prop_assert!(slam.ekf().num_clones() <= slam.buffer().len());
        }
        // The run exercised both limits.
        // (That the map limit actually removes landmarks is shown in tests/pipeline.rs.)
        prop_assert!(initialized > 0, "no landmark initialized");
        prop_assert!(max_buffer > 0);
        let c = slam.ekf().covariance().to_mat();
    let c = c.as_ref();
        let n = c.nrows();
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| c[(i, j)]);
        prop_assert!((&m - m.transpose()).abs().max() < 1e-9);
        prop_assert!(m.symmetric_eigenvalues().min() > -1e-9);
    }
}
