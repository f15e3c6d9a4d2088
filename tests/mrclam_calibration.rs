//! MRCLAM Dataset 6 with the odometry calibration in the filter and no fitted scale
//! applied (`odometry.scale_v = scale_omega = 1`, the 0.2 s delay given explicitly): the
//! scales the filter learns from the range–bearing sightings agree with the offline fit of
//! the same data set (0.93 for v, 0.94 for ω, `OdometryCorrection::MRCLAM_DATASET6`) on
//! every robot, and each run stays well below its odometry's error.

use vslam::mrclam::{MrclamOptions, PlanarModel, run};
use vslam_datasets::Mrclam;

fn calibrated() -> MrclamOptions {
    let mut o = MrclamOptions::for_model(PlanarModel::RangeBearing);
    o.odometry.delay_s = 0.2;
    o.odometry.scale_v = 1.0;
    o.odometry.scale_omega = 1.0;
    o.calibration = Some(Default::default());
    o
}

/// On the committed 120 s slice: the run reports what it learned, with σ's below the
/// prior's 10 %, and s_ω (turning is frequent in the slice) below 1.
#[test]
fn a_calibrated_run_reports_what_it_learned() {
    let dir = vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s");
    let data = Mrclam::load(&dir, 1).unwrap();
    let r = run(&data, &calibrated()).unwrap();
    let c = r.info.calibration.expect("learned calibration");
    assert!(c.scale_v.sigma < 0.1 && c.scale_omega.sigma < 0.1, "{c:?}");
    assert!(c.scale_omega.estimate < 1.0, "{c:?}");
    assert_eq!(
        c.bias_omega.sigma, 0.0,
        "the default prior has no bias state"
    );
    // Without the option, no calibration is reported.
    let plain = run(&data, &MrclamOptions::default()).unwrap();
    assert!(plain.info.calibration.is_none());
}

/// The tolerances (0.06 for s_v, 0.05 for s_ω) are the spread measured on 2026-12-17
/// (s_v 0.930–0.983, s_ω 0.901–0.945), not a prediction: they pin that result. Before the
/// calibrated unicycle's noise floor was fixed, s_v ended at 0.42–0.89 and this failed.
#[test]
fn learned_scales_agree_with_the_offline_fit_on_every_robot() {
    let Some(dir) = vslam_testdata::shared_data("mrclam/MRCLAM_Dataset6", "the calibration runs")
    else {
        return;
    };
    for robot in 1..=5 {
        let data = Mrclam::load(&dir, robot).unwrap();
        let r = run(&data, &calibrated()).unwrap();
        let c = r.info.calibration.unwrap();
        let s = &r.result.summary;
        assert!(
            (c.scale_v.estimate - 0.93).abs() <= 0.06,
            "robot {robot}: s_v {:.4} ± {:.4}",
            c.scale_v.estimate,
            c.scale_v.sigma
        );
        assert!(
            (c.scale_omega.estimate - 0.94).abs() <= 0.05,
            "robot {robot}: s_ω {:.4} ± {:.4}",
            c.scale_omega.estimate,
            c.scale_omega.sigma
        );
        assert!(
            s.ate_estimate_m <= 0.35 * s.ate_odometry_m,
            "robot {robot}: ATE {:.3} vs odometry {:.3}",
            s.ate_estimate_m,
            s.ate_odometry_m
        );
    }
}
