//! A small simulated world for the pipeline tests: landmarks on a ring around a circular
//! trajectory, a PTZ camera looking outward to the robot's right, and planar variants.

#![allow(dead_code)]

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::{FeatureId, Measurement};
use vslam_sensors::{ObservationModel, Odometry, Unicycle, UnicycleNoise};

/// Deterministic landmark ring: `n` landmarks at `radius`, heights in [0, 1.2].
pub fn ring3(n: usize, radius: f64) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Vector3::new(
                radius * a.cos(),
                radius * a.sin(),
                0.2 + 1.0 * ((k * 7 % 11) as f64 / 10.0),
            )
        })
        .collect()
}

/// Planar ring.
pub fn ring2(n: usize, radius: f64) -> Vec<Vector2<f64>> {
    ring3(n, radius)
        .into_iter()
        .map(|p| Vector2::new(p.x, p.y))
        .collect()
}

/// One simulated step: true pose after it, measured control, dt.
pub struct TruthStep {
    pub truth: Pose2,
    pub control: Vector2<f64>,
    pub dt: f64,
}

/// A circle of radius `r` driven counter-clockwise at `v` for `steps` steps of `dt`,
/// starting at (r, 0) heading +y... expressed so the robot starts at the origin:
/// the circle's centre is (0, r). Odometry noise with σ = `noise` (0 for noise-free).
pub fn circle(
    steps: usize,
    dt: f64,
    v: f64,
    r: f64,
    noise: UnicycleNoise,
    seed: u64,
) -> Vec<TruthStep> {
    let model = Unicycle::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nv = Normal::new(0.0, noise.sigma_v.max(1e-300)).unwrap();
    let nw = Normal::new(0.0, noise.sigma_omega.max(1e-300)).unwrap();
    let mut pose = Pose2::identity();
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let true_u = Vector2::new(v, v / r);
        pose = model
            .propagate_pose(&pose, &Odometry::new(true_u[0], true_u[1]), dt)
            .unwrap();
        let measured = if noise.sigma_v > 0.0 || noise.sigma_omega > 0.0 {
            Vector2::new(
                true_u[0] + nv.sample(&mut rng),
                true_u[1] + nw.sample(&mut rng),
            )
        } else {
            true_u
        };
        out.push(TruthStep {
            truth: pose,
            control: measured,
            dt,
        });
    }
    out
}

/// Observations of every visible landmark with Gaussian noise σ (0 for none).
pub fn observe<O, const Z: usize, const L: usize>(
    sensor: &O,
    setting: O::Setting,
    truth: &Pose2,
    world: &[nalgebra::SVector<f64, L>],
    sigma: &[f64; Z],
    rng: &mut ChaCha8Rng,
) -> Vec<Measurement<O::Setting, Z>>
where
    O: ObservationModel<Z, L>,
{
    let mut out = Vec::new();
    for (k, l) in world.iter().enumerate() {
        if let Ok(mut z) = sensor.observe(&setting, truth, l) {
            for i in 0..Z {
                if sigma[i] > 0.0 {
                    z[i] += Normal::new(0.0, sigma[i]).unwrap().sample(rng);
                }
            }
            out.push(Measurement {
                feature: Some(FeatureId(k as u64)),
                setting,
                z,
            });
        }
    }
    out
}

/// The camera looks to the robot's right (outward on a counter-clockwise circle).
pub const RIGHT: PanTilt = PanTilt {
    pan: std::f64::consts::FRAC_PI_2,
    tilt: 0.1,
};

/// A pipeline at the origin with zero pose covariance (the paper's start) and unicycle
/// odometry with this noise.
pub fn slam_at_origin<O, const Z: usize, const L: usize>(
    noise: UnicycleNoise,
    sensor: O,
    config: vslam_map::SlamConfig,
) -> vslam_map::Slam<Unicycle, O, 3, 2, Z, L>
where
    O: vslam_sensors::InverseModel<Z, L>,
{
    vslam_map::Slam::new(
        Unicycle::new(noise).unwrap(),
        sensor,
        config,
        Pose2::identity(),
        nalgebra::Matrix3::zeros(),
    )
    .unwrap()
}

/// Odometry noise with these σ per step (no velocity-proportional part, no density).
pub fn per_step_noise(sigma_v: f64, sigma_omega: f64) -> UnicycleNoise {
    UnicycleNoise {
        sigma_v,
        sigma_omega,
        k_v: 0.0,
        k_omega: 0.0,
        reference_dt: None,
    }
}

pub fn filter_noise() -> UnicycleNoise {
    per_step_noise(0.02, 0.02)
}
