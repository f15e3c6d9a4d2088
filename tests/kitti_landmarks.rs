//! KITTI excerpts with inverse-depth points against Euclidean ones (`vslam kitti` and
//! `--euclidean`), both sequences, odometry seeds 0–2: the default (inverse depth, 2°
//! minimum parallax) must beat the Euclidean points (5°) in the sum of the six ATEs and
//! in the share of matches within 2 px of the truth on every run, as the README reports.
//! Skipped (one line) without `../shared/data/kitti-excerpt`.

use vslam::images::{KittiLandmarks, kitti_front_end, run_kitti_with};

#[test]
fn inverse_depth_points_beat_euclidean_ones_on_both_sequences() {
    let mut sums = [0.0; 2];
    for seq in ["sequence_1", "sequence_2"] {
        let what = "tests/kitti_landmarks.rs";
        let Some(dir) = vslam_testdata::shared_data(&format!("kitti-excerpt/{seq}"), what) else {
            return;
        };
        for seed in 0..3 {
            let mut shares = [0.0; 2];
            for (k, landmarks) in [KittiLandmarks::InverseDepth, KittiLandmarks::Euclidean]
                .into_iter()
                .enumerate()
            {
                let run = run_kitti_with(&dir, seed, kitti_front_end(), landmarks, |_| {}).unwrap();
                let ate = run.result.summary.ate_estimate_m;
                assert!(ate.is_finite(), "{seq} seed {seed} {landmarks:?}");
                sums[k] += ate;
                shares[k] = run.report.matches_within_2px_fraction.unwrap();
            }
            assert!(
                shares[0] > shares[1] && shares[0] >= 0.6,
                "{seq} seed {seed}: 2-px share {shares:?} (inverse depth, Euclidean)"
            );
        }
    }
    assert!(
        sums[0] < 0.8 * sums[1],
        "sum of ATEs {sums:?} (inverse depth, Euclidean)"
    );
}
