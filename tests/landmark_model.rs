//! The scenario's `landmark_model`: the fixed camera's family without its faults, where
//! two-view Euclidean points are over-confident (README, "Consistency on every kind of
//! world": 19.1 % of steps with the Monte Carlo mean NEES in its 95 % band over seeds
//! 0–19) and inverse-depth points are not (94.0 %). Measured on the same seeds as the
//! README, with nothing chosen on them: the inverse-depth model runs with the pipeline's
//! defaults (the 8° parallax gate chosen for points on the default room).
//! Also the key's bookkeeping: read, printed, refused where the pose-only pipeline is
//! asked for, and the map-size limit counted in states.

use vslam::sim::Scenario;
use vslam::sim::scenario::{LandmarkModel, RandomFieldConfig, WorldConfig};
use vslam::simulation::{monte_carlo, run, setup};

/// The fixed family without its faults, with landmarks of `model`.
fn fixed_without_faults(model: LandmarkModel) -> Scenario {
    let mut s = Scenario::family("fixed").unwrap();
    s.faults.clear();
    s.landmark_model = model;
    s
}

/// Steps of seeds 0–19 whose mean robot NEES lies in its 95 % band, and the worst run's
/// mean NEES.
fn consistency(model: LandmarkModel) -> (f64, f64) {
    let mc = monte_carlo(&fixed_without_faults(model), 0, 20, |_| {}).unwrap();
    let worst = mc
        .summaries
        .iter()
        .filter_map(|s| s.mean_nees)
        .fold(0.0, f64::max);
    (mc.nees.fraction_inside.unwrap(), worst)
}

#[test]
fn inverse_depth_points_make_the_fixed_camera_consistent_where_points_are_not() {
    let (points, points_worst) = consistency(LandmarkModel::Point);
    let (inverse, inverse_worst) = consistency(LandmarkModel::InverseDepth);
    // README: 19.1 % (worst run 28.5) against 94.0 % (7.35).
    assert!(points < 0.5, "points: {points}");
    assert!(inverse >= 0.9, "inverse depth: {inverse}");
    assert!(
        inverse_worst < points_worst / 2.0,
        "worst runs: {inverse_worst} against {points_worst}"
    );
}

#[test]
fn the_inverse_depth_run_maps_the_room_as_accurately() {
    let mut s = fixed_without_faults(LandmarkModel::InverseDepth);
    s.seed = 3;
    let r = run(&s, |_| {}).unwrap();
    let summary = &r.summary;
    // Every landmark is judged as a Euclidean point (the inverse-depth estimate's point).
    assert!(
        summary.landmarks_mapped >= 40,
        "{}",
        summary.landmarks_mapped
    );
    let ratio = summary.ate_estimate_m / summary.ate_odometry_m;
    assert!(ratio < 0.1, "ATE ratio {ratio}");
    let rmse = summary.landmark_rmse_m.unwrap();
    assert!(rmse < 0.05, "landmark RMSE {rmse} m");
}

#[test]
fn the_key_is_read_printed_and_refused_where_it_cannot_apply() {
    let text = format!(
        "landmark_model = \"inverse_depth\"\n{}",
        Scenario::default_toml()
    );
    let s = Scenario::from_toml_str(&text).unwrap();
    assert_eq!(s.landmark_model, LandmarkModel::InverseDepth);
    let printed = s.to_toml_string().unwrap();
    assert!(
        printed.contains("landmark_model = \"inverse_depth\""),
        "{printed}"
    );
    assert_eq!(Scenario::from_toml_str(&printed).unwrap(), s);
    // The default is the point, and it is not printed.
    let default = Scenario::default_scenario();
    assert_eq!(default.landmark_model, LandmarkModel::Point);
    assert!(!default.to_toml_string().unwrap().contains("landmark_model"));
    // The pose-only Euclidean pipeline refuses it rather than ignore it.
    let e = setup(&s).err().unwrap();
    assert!(e.to_string().contains("inverse_depth"), "{e}");
    // An unknown model names the key.
    let bad = format!("landmark_model = \"plucker\"\n{}", Scenario::default_toml());
    let e = Scenario::from_toml_str(&bad).unwrap_err().to_string();
    assert!(e.contains("landmark_model"), "{e}");
}

#[test]
fn an_inverse_depth_map_may_hold_half_as_many_landmarks() {
    // 6 000 landmarks over the default room's floor, the map unbounded: points (three
    // states each) may all be mapped, inverse-depth points (six) may not, and the error
    // names the key and the limit.
    let field = |model: LandmarkModel| {
        let mut s = Scenario::default_scenario();
        s.world = WorldConfig::Random(RandomFieldConfig {
            count: 6_000,
            x: [-2.0, 8.0],
            y: [-2.0, 6.0],
            z: [0.3, 2.5],
        });
        s.landmark_model = model;
        s.validate()
    };
    assert_eq!(LandmarkModel::Point.max_mapped(), 10_000);
    field(LandmarkModel::Point).unwrap();
    let e = field(LandmarkModel::InverseDepth).unwrap_err().to_string();
    assert!(
        e.contains("slam.retire.map_limit") && e.contains("5000 inverse-depth"),
        "{e}"
    );
}

/// The active schedule points the camera at the landmark whose *point* is least certain.
/// It used to rank inverse-depth landmarks by the trace of their own covariance (metres,
/// radians and inverse metres added up); seeds 1, 9 and 11 of the active family then lost
/// a slip for good (mean NEES 124, 105, 110; ATE 0.12–0.18 × odometry).
#[test]
fn the_active_camera_ranks_inverse_depth_landmarks_by_their_points() {
    for seed in [1, 9, 11] {
        let mut s = Scenario::family("active").unwrap();
        s.landmark_model = LandmarkModel::InverseDepth;
        s.seed = seed;
        let summary = run(&s, |_| {}).unwrap().summary;
        let nees = summary.mean_nees.unwrap();
        let ratio = summary.ate_estimate_m / summary.ate_odometry_m;
        assert!(nees < 6.0, "seed {seed}: mean NEES {nees}");
        assert!(ratio < 0.05, "seed {seed}: ATE ratio {ratio}");
    }
}
