//! The README's MRCLAM Dataset 6 results, re-measured: full runs of all five robots with the
//! default options (0.2–0.6 s per robot in release mode). These pin the targets
//! for range–bearing with known association, bearing-only's per-robot target (two-view
//! triangulation), the one-view inverse-depth model's per-robot and aligned targets, every
//! bearing-only target for the two-view inverse-depth model, and the nearest-neighbour
//! run's "no duplicate landmarks".

use std::path::{Path, PathBuf};

use std::num::NonZeroU32;

use vslam::eval::Summary;
use vslam::mrclam::{MrclamOptions, PlanarModel, run};
use vslam_datasets::Mrclam;
use vslam_map::{Association, PastPose};

/// The full MRCLAM Dataset 6 directory, or `None` (after one skip line) when it is absent.
fn dataset6(what: &str) -> Option<PathBuf> {
    vslam_testdata::shared_data("mrclam/MRCLAM_Dataset6", what)
}

fn summary(dir: &Path, robot: u8, options: &MrclamOptions) -> Summary {
    let data = Mrclam::load(dir, robot).unwrap();
    run(&data, options).unwrap().result.summary
}

/// (odometry ATE, estimate ATE) of a summary.
fn ates(s: &Summary) -> (f64, f64) {
    (s.ate_odometry_m, s.ate_estimate_m)
}

/// The summaries of robots 1–5 (robot k at index k − 1), each asserted to have an estimate
/// ATE of at most `max_ratio` × its odometry ATE.
fn five_robots(dir: &Path, options: &MrclamOptions, max_ratio: f64) -> Vec<Summary> {
    (1..=5)
        .map(|robot| {
            let s = summary(dir, robot, options);
            let (odo, est) = ates(&s);
            assert!(
                est <= max_ratio * odo,
                "robot {robot}: estimate ATE {est:.3} m vs odometry {odo:.3} m"
            );
            s
        })
        .collect()
}

/// The estimate's aligned ATE of a summary (defined for every full run).
fn aligned_ate(s: &Summary) -> f64 {
    s.ate_aligned_estimate_m.expect("an aligned ATE")
}

/// The median of a summary figure over the robots.
fn median_of(summaries: &[Summary], figure: fn(&Summary) -> f64) -> (f64, Vec<f64>) {
    let v: Vec<f64> = summaries.iter().map(figure).collect();
    (median(v.clone()), v)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn range_bearing_meets_the_dataset_targets_on_all_five_robots() {
    let options = MrclamOptions::default();
    assert_eq!(options.model, PlanarModel::RangeBearing);
    let Some(dir) =
        dataset6("mrclam_results::range_bearing_meets_the_dataset_targets_on_all_five_robots")
    else {
        return;
    };
    let runs = five_robots(&dir, &options, 0.5);
    for (k, s) in runs.iter().enumerate() {
        assert_eq!(s.landmarks_mapped, 15, "robot {}", k + 1);
    }
    let (m, ate) = median_of(&runs, |s| s.ate_estimate_m);
    let (ma, aligned) = median_of(&runs, aligned_ate);
    assert!(m <= 0.35, "median ATE {m:.3} m over {ate:?}");
    assert!(ma <= 0.25, "median aligned ATE {ma:.3} m over {aligned:?}");
}

/// Bearing-only meets only its per-robot target (≤ 0.75 × odometry); its median targets are
/// missed (see the README), so they are not asserted.
#[test]
fn bearing_only_beats_three_quarters_of_odometry_on_all_five_robots() {
    let options = MrclamOptions::for_model(PlanarModel::Bearing);
    let Some(dir) = dataset6(
        "mrclam_results::bearing_only_beats_three_quarters_of_odometry_on_all_five_robots",
    ) else {
        return;
    };
    for (k, s) in five_robots(&dir, &options, 0.75).iter().enumerate() {
        assert!(s.landmarks_mapped > 0, "robot {}", k + 1);
    }
}

/// Bearing-only over inverse-depth landmarks (one-view initialization) meets the per-robot
/// target and the aligned median (≤ 0.3 m) at the default settings; its median ATE is
/// missed (0.56 m against ≤ 0.5 m; see the README), so that one is not asserted. Every
/// landmark is mapped: none waits for parallax.
///
/// Fragile by nature, and the README says so: robot 1's ATE swings from 0.56 to 2.5 m
/// with the gate moved from 0.99999 to 0.99998 (ratio 0.21 → 0.94). A numerical change
/// that fails this test has changed a reported result; re-measure the README rows.
#[test]
fn inverse_depth_bearing_meets_the_per_robot_and_aligned_targets() {
    let options = MrclamOptions::for_model(PlanarModel::BearingInverseDepth);
    assert_eq!(options.slam.retire.drop_after_gated, NonZeroU32::new(5));
    let Some(dir) =
        dataset6("mrclam_results::inverse_depth_bearing_meets_the_per_robot_and_aligned_targets")
    else {
        return;
    };
    let runs = five_robots(&dir, &options, 0.75);
    for (k, s) in runs.iter().enumerate() {
        assert_eq!(s.landmarks_mapped, 15, "robot {}", k + 1);
    }
    let (ma, aligned) = median_of(&runs, aligned_ate);
    assert!(ma <= 0.3, "median aligned ATE {ma:.3} m over {aligned:?}");
}

/// Bearing-only with two-view initialization over inverse-depth landmarks meets every
/// bearing-only target: ≤ 0.75 × odometry on each robot (worst 0.37), median ATE ≤ 0.5 m
/// (0.38) and aligned median ≤ 0.3 m (0.22).
///
/// Less fragile than the one-view model, but not robust either (docs/mrclam-notes.md lists
/// the grid and the variants): 7 of 10 variants of the settings still meet every target,
/// and robot 4 misses "≤ 0.75 × odometry" at 3–4° of parallax. A numerical change that
/// fails this test has changed a reported result; re-measure the README rows.
#[test]
fn two_view_inverse_depth_bearing_meets_every_bearing_only_target() {
    let options = MrclamOptions::for_model(PlanarModel::BearingTwoViewInverseDepth);
    assert_eq!(
        (
            options.slam.init.min_parallax_deg,
            options.slam.update.iterations(),
            options.slam.init.past_pose
        ),
        (5.0, 3, PastPose::Cloned { replay_views: 16 })
    );
    let Some(dir) =
        dataset6("mrclam_results::two_view_inverse_depth_bearing_meets_every_bearing_only_target")
    else {
        return;
    };
    let runs = five_robots(&dir, &options, 0.75);
    let (m, ate) = median_of(&runs, |s| s.ate_estimate_m);
    let (ma, aligned) = median_of(&runs, aligned_ate);
    assert!(m <= 0.5, "median ATE {m:.3} m over {ate:?}");
    assert!(ma <= 0.3, "median aligned ATE {ma:.3} m over {aligned:?}");
}

#[test]
fn nearest_neighbour_maps_each_landmark_once() {
    // Barcodes are ignored for matching (they still pair the two views of a new landmark);
    // a duplicate would show as more mapped landmarks than the 15 there are.
    let mut options = MrclamOptions::default();
    options.slam.association = Association::NearestNeighbour;
    let Some(dir) = dataset6("mrclam_results::nearest_neighbour_maps_each_landmark_once") else {
        return;
    };
    let s = summary(&dir, 1, &options);
    // At most one landmark per barcode: no duplicates. (Robot 1 maps 14: the landmarks stand
    // in pairs 0.18 m apart, and every sighting of one of them matched its twin.)
    let mapped = s.landmarks_mapped;
    assert!((14..=15).contains(&mapped), "{s:?}");
    assert!(
        s.observations.wrong_matches > 0,
        "the twins cannot be told apart"
    );
    let (odo, est) = ates(&s);
    assert!(est < 0.5 * odo, "nearest: {est} vs odometry {odo}");
}
