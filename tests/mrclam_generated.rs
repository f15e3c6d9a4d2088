//! A large MRCLAM-format loop made by the project's own generator (`vslam::mrclam_gen`,
//! `crates/vslam-sim/scenarios/mrclam_loop.toml`: 1 200 landmarks, four laps ≈ 300 m,
//! odometry noise without scale error, bias or delay) runs through the MRCLAM reader
//! and runner with their defaults — MRCLAM's own corrections (0.2 s delay, scales 0.93 and
//! 0.94) applied to odometry that needs none — and the estimate's ATE is ≤ 0.2 × the raw
//! odometry's (seed 0, measured 2026-12-18: 0.055 m against 2.40 m; without the
//! corrections 0.060 m).

use vslam::mrclam::{MrclamOptions, run};
use vslam::mrclam_gen::{GeneratorSensor, generate};
use vslam::sim::Scenario;
use vslam_datasets::Mrclam;

#[test]
fn the_generated_loop_runs_with_the_mrclam_defaults_at_a_fifth_of_the_odometry_error() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/crates/vslam-sim/scenarios/mrclam_loop.toml"
    );
    let scenario = Scenario::load(std::path::Path::new(path)).unwrap();
    let dir = std::env::temp_dir().join(format!("vslam-generated-mrclam-{}", std::process::id()));
    let made = generate(&scenario, &GeneratorSensor::default(), &dir).unwrap();
    assert!(made.landmarks >= 1000, "{made:?}");
    assert!(made.path_length_m >= 300.0, "{made:?}");
    assert!(made.measurements > 100_000, "{made:?}");
    let robot = Mrclam::load(&dir, 1).unwrap();
    assert_eq!(
        robot.dropped.measurements_dropped(),
        0,
        "{:?}",
        robot.dropped
    );
    let r = run(&robot, &MrclamOptions::default()).unwrap();
    let s = &r.result.summary;
    assert!(
        s.ate_estimate_m <= 0.2 * s.ate_odometry_m,
        "ATE estimate {} m against odometry {} m",
        s.ate_estimate_m,
        s.ate_odometry_m
    );
    assert!(s.landmarks_mapped >= 500, "{} mapped", s.landmarks_mapped);
    let _ = std::fs::remove_dir_all(&dir);
}
