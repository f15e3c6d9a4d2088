//! The iterated update's cost check on the real data: the Gauss–Newton overshoot it was
//! added for does not happen.

use vslam::mrclam::{MrclamOptions, PlanarModel, run};
use vslam_datasets::Mrclam;
use vslam_map::UpdateConfig;

/// The full MRCLAM Dataset 6 directory, or `None` (after one skip line) when it is absent.
fn dataset6(what: &str) -> Option<std::path::PathBuf> {
    vslam_testdata::shared_data("mrclam/MRCLAM_Dataset6", what)
}

/// Robot 5, two-view inverse-depth bearing-only with bearing σ 0.03 rad, 4° parallax and 3
/// iterations. At 298.1 s a bearing is taken while the position σ is about the range to
/// its landmark. Iterated without the cost check, the update turned the heading from
/// 0.18 rad off to 1.5 rad off (NIS 1106 after it) and the run ended at 2.79 m ATE. With
/// the check, no iterate that raises the cost is kept, and the heading stays within
/// 0.32 rad of the truth over the first 310 s.
#[test]
fn iterated_updates_do_not_overshoot_on_robot_5() {
    let Some(data) = dataset6("mrclam_iterated::iterated_updates_do_not_overshoot_on_robot_5")
    else {
        return;
    };
    let robot = Mrclam::load(&data, 5).unwrap();
    let mut options = MrclamOptions {
        sigma_bearing: 0.03,
        duration_s: Some(310.0),
        ..MrclamOptions::for_model(PlanarModel::BearingTwoViewInverseDepth)
    };
    options.slam.init.min_parallax_deg = 4.0;
    options.slam.update = UpdateConfig::block(3);
    let r = run(&robot, &options).unwrap().result;
    let t0 = r.records[0].t;
    assert!(r.records.last().unwrap().t - t0 > 305.0);
    let worst = r
        .records
        .iter()
        .map(|rec| vslam_geometry::angle_diff(rec.estimate.theta, rec.truth.theta).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.5, "worst heading error {worst:.3} rad");
}
