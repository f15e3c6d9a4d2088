//! Odometry self-calibration in the simulation: the default room with scale errors of
//! 5 % (v) and 3 % (ω) and encoder-like noise (proportional to the motion, a floor of
//! 0.002), no faults. With `[calibration]` the filter learns most of each scale error and
//! its ATE drops well below the uncalibrated filter's (seeds 0–19: median ratio to the
//! odometry 0.107 against 0.289; README). The figures were not tuned on these seeds: the
//! prior (10 %) and the walk (1e-4 /√s) are the defaults.

use vslam::sim::Scenario;
use vslam::simulation::{run_calibrated, setup};

/// The default scenario without its faults, with encoder-like noise and scale errors;
/// `calibrated` adds the `[calibration]` table.
fn scenario(seed: u64, calibrated: bool) -> Scenario {
    let text = Scenario::default_toml()
        .replace("sigma_v = 0.03", "sigma_v = 0.002")
        .replace("sigma_omega = 0.03", "sigma_omega = 0.002")
        .replace("scale_v = 1.0", "scale_v = 1.05")
        .replace("scale_omega = 1.0", "scale_omega = 1.03");
    let mut s = Scenario::from_toml_str(&text).unwrap();
    s.faults.clear();
    s.seed = seed;
    if calibrated {
        s.calibration = Some(Default::default());
    }
    s
}

#[test]
fn the_filter_learns_the_odometry_scales_and_beats_its_uncalibrated_self() {
    let mut ratios = Vec::new();
    for seed in 0..5 {
        let with = run_calibrated(&scenario(seed, true), |_| {}).unwrap();
        let without = run_calibrated(&scenario(seed, false), |_| {}).unwrap();
        assert!(without.calibration.is_none());
        // The pose-only pipeline refuses a calibrated scenario rather than ignore it.
        let e = setup(&scenario(seed, true)).err().unwrap();
        assert!(e.to_string().contains("[calibration]"), "{e}");
        let c = with.calibration.unwrap();
        assert_eq!((c.scale_v.truth, c.scale_omega.truth), (1.05, 1.03));
        // Most of each error is learned: what is left is under 30 % of it.
        for (name, v, error) in [("s_v", c.scale_v, 0.05), ("s_ω", c.scale_omega, 0.03)] {
            assert!(
                (v.estimate - v.truth).abs() <= 0.3 * error,
                "seed {seed}: {name} {} ± {} for {}",
                v.estimate,
                v.sigma,
                v.truth
            );
            assert!(v.sigma > 0.0 && v.sigma < 0.1, "{name}: σ {}", v.sigma);
        }
        // No bias in the scenario, none in the prior: the bias state stays exactly 0.
        assert_eq!((c.bias_omega.estimate, c.bias_omega.sigma), (0.0, 0.0));
        let (a, b) = (&with.result.summary, &without.result.summary);
        ratios.push(a.ate_estimate_m / b.ate_estimate_m);
    }
    ratios.sort_by(f64::total_cmp);
    assert!(
        ratios[2] < 0.6,
        "ATE with / without calibration: {ratios:?}"
    );
}

#[test]
fn calibration_keys_are_checked_and_named() {
    let base = Scenario::default_toml();
    for (edit, key) in [
        ("scale_v = 1.0", "odometry.scale_v"),
        ("scale_omega = 1.0", "odometry.scale_omega"),
        ("bias_omega = 0.0", "odometry.bias_omega"),
    ] {
        let name = edit.split(" = ").next().unwrap();
        let bad = base.replace(edit, &format!("{name} = 3.0"));
        let e = Scenario::from_toml_str(&bad).unwrap_err();
        assert!(e.to_string().contains(key), "{e}");
    }
    let bad = format!("{base}\n[calibration]\nprior = {{ sigma_scale_v = -0.1 }}\n");
    let e = Scenario::from_toml_str(&bad).unwrap_err();
    assert!(
        e.to_string().contains("calibration.prior.sigma_scale_v"),
        "{e}"
    );
    let bad = format!("{base}\n[calibration]\nwalk = {{ scale_v = 1e-4, spin = 1 }}\n");
    let e = Scenario::from_toml_str(&bad).unwrap_err();
    assert!(e.to_string().contains("spin"), "{e}");
}

/// The default scenario with its slip and lift and its own noise (a floor of 0.03), the
/// scale errors, calibration on; `calibration_hold_s` as given.
fn faulty(seed: u64, hold_s: f64) -> Scenario {
    let text = Scenario::default_toml()
        .replace("scale_v = 1.0", "scale_v = 1.05")
        .replace("scale_omega = 1.0", "scale_omega = 1.03")
        .replace(
            "calibration_hold_s = 3.0",
            &format!("calibration_hold_s = {hold_s}"),
        );
    let mut s = Scenario::from_toml_str(&text).unwrap();
    s.seed = seed;
    s.calibration = Some(Default::default());
    s
}

/// While a fault is suspected the calibration states are held: a held step leaves s_v's
/// mean bit for bit and does not shrink its variance, and the slip is no longer learned
/// as a scale error — over seeds 0–4 the learned s_v ends nearer the truth and the ATE is
/// lower than with the hold off (seeds 0–19 in the README: s_v within 2σ 5 → 14 of 20).
#[test]
fn a_suspected_fault_holds_the_calibration_states() {
    use vslam::map::{Slam, StepSource};
    use vslam_sensors::{CalibratedUnicycle, SCALE_V};
    let mut s_v_errors = [0.0; 2];
    let mut ates = [Vec::new(), Vec::new()];
    for seed in 0..5 {
        for (k, hold_s) in [0.0, 3.0].into_iter().enumerate() {
            let run = run_calibrated(&faulty(seed, hold_s), |_| {}).unwrap();
            let v = run.calibration.unwrap().scale_v;
            s_v_errors[k] += (v.estimate - v.truth).abs();
            ates[k].push(run.result.summary.ate_estimate_m);
        }
        // Step by step: what a held step does to s_v.
        let scenario = faulty(seed, 3.0);
        let mut source = vslam::sim::SimSource::new(vslam::sim::Simulator::ptz(&scenario).unwrap());
        let sim = source.simulator();
        let c = scenario.calibration.unwrap();
        let model = CalibratedUnicycle::new(*sim.motion_model(), c.walk).unwrap();
        let (x0, p0) = c.prior.start(&source.start()).unwrap();
        let camera = *sim.camera();
        let mut slam = Slam::new(model, camera, scenario.slam.clone(), x0, p0).unwrap();
        let mut held = 0;
        while let Some(step) = source.next_step(None).unwrap() {
            let before = (
                slam.robot_state()[SCALE_V],
                slam.robot_covariance()[(SCALE_V, SCALE_V)],
            );
            let r = slam
                .step(&step.control, step.dt, &step.measurements)
                .unwrap();
            assert!(
                r.update_error.is_none(),
                "seed {seed} at {}: {:?}",
                step.t,
                r.update_error
            );
            if r.parameters_held {
                held += 1;
                assert_eq!(slam.robot_state()[SCALE_V].to_bits(), before.0.to_bits());
                assert!(slam.robot_covariance()[(SCALE_V, SCALE_V)] >= before.1);
            }
        }
        assert!(held > 0, "seed {seed}: the faults held nothing");
    }
    assert!(
        s_v_errors[1] < s_v_errors[0],
        "Σ|s_v − truth| with the hold {} against {} without",
        s_v_errors[1],
        s_v_errors[0]
    );
    let sum = |v: &[f64]| v.iter().sum::<f64>();
    assert!(
        sum(&ates[1]) < sum(&ates[0]),
        "ATE with the hold {:?} against {:?} without",
        ates[1],
        ates[0]
    );
}
