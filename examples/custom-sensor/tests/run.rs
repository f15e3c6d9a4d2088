//! The example sensor end to end: the default scenario's world, trajectory, odometry noise,
//! slip and lift, seen by the range–bearing–elevation sensor through the simulator, the
//! pipeline and the runner — every output written, and the estimate at least ten times
//! better than dead reckoning.

#[test]
fn beats_dead_reckoning_tenfold_and_writes_every_output() {
    let scenario = vslam_sim::Scenario::default_scenario();
    let out = std::env::temp_dir().join(format!("vslam-custom-sensor-{}", std::process::id()));
    let r = custom_sensor::run(&scenario, Some(&out)).unwrap();
    let s = &r.summary;
    assert!(
        s.ate_estimate_m * 10.0 <= s.ate_odometry_m,
        "ATE estimate {} m vs dead reckoning {} m",
        s.ate_estimate_m,
        s.ate_odometry_m
    );
    assert_eq!(
        s.landmarks_mapped, s.landmarks_true,
        "every landmark of the room is seen"
    );
    assert!(
        s.landmark_rmse_m.is_some_and(|e| e < 0.1),
        "{:?}",
        s.landmark_rmse_m
    );
    for f in [
        "summary.json",
        "steps.csv",
        "map.csv",
        "truth.tum",
        "odometry.tum",
        "estimate.tum",
        "map.svg",
        "paths.svg",
        "error_odometry.svg",
        "error_estimate.svg",
    ] {
        let p = out.join(f);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{} missing or empty", p.display());
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["sensor"], "range-bearing-elevation");
    assert_eq!(summary["faults"].as_array().map(Vec::len), Some(2));
    let _ = std::fs::remove_dir_all(&out);
}
