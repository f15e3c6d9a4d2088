//! The paper's setting (the embedded default scenario) over 10 seeds: the estimate's ATE
//! is at most a quarter of the odometry's on every seed, and after each slip and lift the
//! estimate's error returns within 2σ.

#[test]
fn estimate_beats_odometry_and_recovers_from_faults_on_ten_seeds() {
    let base = vslam::sim::Scenario::default_scenario();
    for seed in 0..10 {
        let mut s = base.clone();
        s.seed = seed;
        let r = vslam::simulation::run(&s, |_| {}).unwrap();
        let m = &r.summary;
        assert!(
            m.ate_estimate_m <= 0.25 * m.ate_odometry_m,
            "seed {seed}: ATE estimate {} vs odometry {}",
            m.ate_estimate_m,
            m.ate_odometry_m
        );
        assert_eq!(
            m.faults.len(),
            2,
            "seed {seed}: the default has a slip and a lift"
        );
        for f in &m.faults {
            assert!(
                f.recovered_after_s.is_some(),
                "seed {seed}: no recovery from {f:?}"
            );
        }
        assert_eq!(m.landmarks_mapped, m.landmarks_true, "seed {seed}");
    }
}
