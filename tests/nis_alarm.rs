//! `[slam.recovery] nis_alarm`: the joint NIS of a step's matched observations at the
//! prior, beyond its χ² quantile, triggers the fault recovery before the update. The
//! corridor family with inverse-depth landmarks, seed 17 (README, "Consistency on every
//! kind of world"): the slip at 30 s, along the corridor, moves every landmark ahead by a
//! little in the image, so no observation fails its own gate and the per-observation
//! trigger never fires; the error peaks at 0.69 m and stays near 0.35 m with σ_x about
//! 0.05 m. The joint NIS of the first slip step's matched observations (77 for 20 degrees
//! of freedom) sees it.

use vslam::map::NisAlarm;
use vslam::sim::Scenario;
use vslam::sim::scenario::LandmarkModel;
use vslam::simulation::run;

fn corridor(alarm: Option<NisAlarm>) -> Scenario {
    let mut s = Scenario::family("corridor").unwrap();
    s.landmark_model = LandmarkModel::InverseDepth;
    s.seed = 17;
    let vslam::map::Recovery::InflatePose(f) = &mut s.slam.recovery else {
        panic!("the corridor family recovers from faults");
    };
    f.nis_alarm = alarm;
    s
}

#[test]
fn the_nis_alarm_catches_the_slip_that_no_single_observation_shows() {
    let alarm = NisAlarm {
        steps: 1,
        probability: 0.999,
    };
    let slip_peak = |s: &Scenario| {
        let r = run(s, |_| {}).unwrap();
        let slip = r.summary.faults.iter().find(|f| f.kind == "slip").unwrap();
        (slip.peak_error_m, r.summary.mean_nees.unwrap())
    };
    let (without, nees_without) = slip_peak(&corridor(None));
    let (with, nees_with) = slip_peak(&corridor(Some(alarm)));
    // Measured: 0.69 m and a mean NEES of 16.8 without, 0.18 m and 5.4 with.
    assert!(without > 0.5, "without the alarm: {without} m");
    assert!(with < 0.3, "with the alarm: {with} m");
    assert!(
        nees_with < nees_without / 2.0,
        "{nees_with} against {nees_without}"
    );
}

#[test]
fn the_alarm_is_read_and_checked_with_the_scenario() {
    let with = |alarm: &str| {
        Scenario::default_toml().replace(
            "[slam.recovery]\n",
            &format!("[slam.recovery]\nnis_alarm = {alarm}\n"),
        )
    };
    let s = Scenario::from_toml_str(&with("{ steps = 2, probability = 0.9999 }")).unwrap();
    let f = s.slam.recovery.settings().unwrap();
    assert_eq!(f.nis_alarm.unwrap().steps, 2);
    for (bad, key) in [
        ("{ steps = 1, probability = 1.0 }", "nis_alarm.probability"),
        ("{ steps = 0, probability = 0.99 }", "nis_alarm.steps"),
        ("{ steps = 20000, probability = 0.99 }", "nis_alarm.steps"),
        ("{ steps = 1 }", "probability"),
        ("{ steps = 1, probability = 0.99, window = 3 }", "window"),
    ] {
        let e = Scenario::from_toml_str(&with(bad)).unwrap_err().to_string();
        assert!(e.contains(key), "{bad}: {e}");
    }
}
