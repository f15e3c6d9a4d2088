//! The pipeline in compressed mode (`SlamConfig::compressed`) against the full filter: a
//! robot drives a 75 m lap between two rings of 120 range–bearing landmarks, seeing
//! those within 4 m. With areas larger than the sensor's range plus the distance that
//! closes them, every step, the pose, its covariance and the final map equal the plain
//! pipeline's (1e-8), with dozens of global updates and most of the map outside each
//! area. With smaller areas some observations fall outside; the run then equals the
//! plain pipeline fed the same observations without those. Bad options are refused by
//! name.

mod common;

use common::{circle, filter_noise, per_step_noise, slam_at_origin};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use vslam_map::{CompressedConfig, FeatureId, Jacobians, Measurement, Slam, SlamConfig};
use vslam_sensors::{RangeBearing, Unicycle};

type RbSlam = Slam<Unicycle, RangeBearing, 3, 2, 2, 2>;

const RANGE_M: f64 = 4.0;

/// Two rings (radius 9 and 15 m) around the lap's centre (0, 12).
fn world() -> Vec<Vector2<f64>> {
    let mut w = Vec::new();
    for (n, r) in [(50, 9.0), (70, 15.0)] {
        for k in 0..n {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            w.push(Vector2::new(r * a.cos(), 12.0 + r * a.sin()));
        }
    }
    w
}

/// Each step's control, dt and noisy readings of the landmarks within range.
fn steps() -> Vec<(Vector2<f64>, f64, Vec<Measurement<(), 2>>)> {
    let world = world();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (nr, nb) = (
        Normal::new(0.0, 0.05).unwrap(),
        Normal::new(0.0, 0.01).unwrap(),
    );
    circle(750, 0.1, 1.0, 12.0, per_step_noise(0.01, 0.01), 2)
        .into_iter()
        .map(|s| {
            let seen = world
                .iter()
                .enumerate()
                .filter_map(|(k, l)| {
                    let d = l - Vector2::new(s.truth.x, s.truth.y);
                    (d.norm() <= RANGE_M).then(|| Measurement {
                        feature: Some(FeatureId(k as u64)),
                        setting: (),
                        z: Vector2::new(
                            d.norm() + nr.sample(&mut rng),
                            vslam_geometry::wrap_angle(
                                d.y.atan2(d.x) - s.truth.theta + nb.sample(&mut rng),
                            ),
                        ),
                    })
                })
                .collect();
            (s.control, s.dt, seen)
        })
        .collect()
}

fn slam(compressed: Option<CompressedConfig>) -> RbSlam {
    let config = SlamConfig {
        compressed,
        ..SlamConfig::default()
    };
    slam_at_origin(filter_noise(), RangeBearing::new(0.05, 0.01), config)
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-8 * scale
}

/// What a compressed run did beside the plain one.
struct Comparison {
    /// Global updates (areas closed) during the run.
    globals: usize,
    /// Observations of mapped landmarks outside the open area.
    outside: usize,
    /// Landmarks in the filter at the end (the last area's, or the map's without one).
    in_filter: usize,
    /// Landmarks mapped.
    mapped: usize,
    /// Whether an area was open at the end.
    open_at_end: bool,
}

/// Runs `area` and a plain pipeline side by side, the plain one without the
/// observations the compressed one found outside its area; checks every step and the
/// final map.
fn compare(area: CompressedConfig) -> Comparison {
    let (mut compressed, mut plain) = (slam(Some(area)), slam(None));
    let (mut globals, mut outside) = (0, 0);
    for (t, (u, dt, z)) in steps().iter().enumerate() {
        let a = compressed.step(u, *dt, z).unwrap();
        let used: Vec<_> = (0..z.len())
            .filter(|i| !a.outside_area.contains(i))
            .map(|i| z[i])
            .collect();
        let b = plain.step(u, *dt, &used).unwrap();
        assert_eq!(a.matched.len(), b.matched.len(), "step {t}: matched");
        assert_eq!(a.initialized.len(), b.initialized.len(), "step {t}");
        globals += usize::from(a.global_update);
        outside += a.outside_area.len();
        let (pa, pb) = (compressed.pose(), plain.pose());
        let (ca, cb) = (compressed.pose_covariance(), plain.pose_covariance());
        for (x, y) in [(pa.x, pb.x), (pa.y, pb.y), (pa.theta, pb.theta)] {
            assert!(close(x, y, 1.0 + y.abs()), "step {t}: pose {x} vs {y}");
        }
        for i in 0..3 {
            for j in 0..3 {
                let s = (cb[(i, i)] * cb[(j, j)]).sqrt();
                assert!(close(ca[(i, j)], cb[(i, j)], s), "step {t}: P({i},{j})");
            }
        }
    }
    let (in_filter, mapped) = (compressed.ekf().num_landmarks(), compressed.num_landmarks());
    // The map, read exactly inside and outside the last area, then after closing it.
    let mut open_at_end = false;
    for synchronized in [false, true] {
        if synchronized {
            open_at_end = compressed.synchronize().unwrap();
            assert!(!compressed.synchronize().unwrap(), "closed twice");
        }
        let (la, lb) = (compressed.landmarks(), plain.landmarks());
        assert_eq!(la.len(), lb.len());
        for (x, y) in la.iter().zip(&lb) {
            assert_eq!(x.info.feature, y.info.feature);
            for i in 0..2 {
                assert!(close(x.mean[i], y.mean[i], 1.0 + y.mean[i].abs()));
                for j in 0..2 {
                    let s = (y.cov[(i, i)] * y.cov[(j, j)]).sqrt();
                    assert!(close(x.cov[(i, j)], y.cov[(i, j)], s), "map P({i},{j})");
                }
            }
        }
    }
    assert_eq!(compressed.ekf().dim(), plain.ekf().dim());
    Comparison {
        globals,
        outside,
        in_filter,
        mapped,
        open_at_end,
    }
}

#[test]
fn areas_wider_than_the_sensor_equal_the_full_filter() {
    let area = CompressedConfig {
        radius_m: 6.0,
        leave_m: 1.5,
    };
    let c = compare(area);
    assert_eq!(c.outside, 0);
    assert!(c.open_at_end, "no area open at the end");
    assert!(c.globals >= 40, "{} global updates", c.globals);
    assert!(
        c.mapped >= 100 && c.in_filter * 3 < c.mapped,
        "an area of {} in a map of {}",
        c.in_filter,
        c.mapped
    );
}

/// An area of half the state or more cannot be cheaper than the full filter (its local
/// filter carries a tracker as large as itself): with a radius covering the whole map
/// no area ever opens, and every step is the full filter's own.
#[test]
fn areas_of_half_the_state_or_more_do_not_open() {
    let area = CompressedConfig {
        radius_m: 100.0,
        leave_m: 1.0,
    };
    let c = compare(area);
    assert_eq!((c.globals, c.outside, c.open_at_end), (0, 0, false));
    assert!(
        c.mapped >= 100 && c.in_filter == c.mapped,
        "{} of {} landmarks in the filter",
        c.in_filter,
        c.mapped
    );
}

#[test]
fn smaller_areas_equal_the_full_filter_without_what_they_leave_out() {
    let area = CompressedConfig {
        radius_m: 3.0,
        leave_m: 1.0,
    };
    let c = compare(area);
    assert!(c.open_at_end, "no area open at the end");
    assert!(c.outside > 100, "{} observations outside", c.outside);
    assert!(c.globals >= 60, "{} global updates", c.globals);
}

#[test]
fn bad_options_are_refused_by_name() {
    let refused = |c: SlamConfig| c.validate().unwrap_err().to_string();
    let with = |radius_m, leave_m| SlamConfig {
        compressed: Some(CompressedConfig { radius_m, leave_m }),
        ..SlamConfig::default()
    };
    assert!(refused(with(5.0, 0.0)).contains("compressed.leave_m"));
    assert!(refused(with(1.0, 2.0)).contains("compressed.radius_m"));
    assert!(refused(with(f64::NAN, 1.0)).contains("compressed.radius_m"));
    let oc = SlamConfig {
        jacobians: Jacobians::ObservabilityConstrained,
        ..with(5.0, 1.0)
    };
    assert!(refused(oc).contains("compressed"));
    let parsed: SlamConfig = toml::from_str("[compressed]\nradius_m = 8.0\nleave_m = 2.0").unwrap();
    assert_eq!(
        parsed.compressed,
        Some(CompressedConfig {
            radius_m: 8.0,
            leave_m: 2.0
        })
    );
    assert!(toml::from_str::<SlamConfig>("[compressed]\nradius = 8.0").is_err());
}
