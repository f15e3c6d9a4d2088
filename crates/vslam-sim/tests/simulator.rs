//! The simulator against its contract: deterministic for a seed, truth and odometry
//! exactly consistent with the unicycle model outside faults, faults applied at their
//! steps, observations inside the image and within range, noise statistics matching σ,
//! and the trajectory within its limits.

use vslam_geometry::{PanTilt, Pose2, angle_diff};
use vslam_sensors::{MotionModel, ObservationModel};
use vslam_sim::scenario::{FixedPanTiltConfig, PanTiltConfig, RandomFieldConfig, WorldConfig};
use vslam_sim::{DeadReckoning, FaultKind, PtzSensing, Scenario, SimStep, Simulator};

/// The simulator with the scenario's pan–tilt camera, and its steps.
type PtzSim = Simulator<PtzSensing, 2>;
type PtzStep = SimStep<PanTilt, 2>;

fn run(s: &Scenario) -> (PtzSim, Vec<PtzStep>) {
    let mut sim = Simulator::ptz(s).unwrap();
    let mut steps = Vec::new();
    while let Some(step) = sim.next_step() {
        steps.push(step);
    }
    (sim, steps)
}

fn default_steps() -> (PtzSim, Vec<PtzStep>) {
    run(&Scenario::default_scenario())
}

#[test]
fn same_seed_same_run_other_seed_other_run() {
    let s = Scenario::default_scenario();
    let a: Vec<PtzStep> = Simulator::ptz(&s).unwrap().collect();
    let b: Vec<PtzStep> = Simulator::ptz(&s).unwrap().collect();
    assert_eq!(a, b);
    let c: Vec<PtzStep> = Simulator::ptz(&Scenario { seed: 1, ..s })
        .unwrap()
        .collect();
    assert_ne!(a, c);
    assert_eq!(a.len(), 1201);
}

#[test]
fn steps_are_numbered_and_timed() {
    let (sim, steps) = default_steps();
    assert_eq!(sim.total_steps(), steps.len() as u64);
    assert_eq!(sim.len(), 0, "none left");
    assert_eq!(
        Simulator::ptz(&Scenario::default_scenario()).unwrap().len(),
        1201
    );
    for (k, s) in steps.iter().enumerate() {
        assert_eq!(s.index, k as u64);
        assert!((s.t - k as f64 * 0.1).abs() < 1e-9);
        assert_eq!(s.dt, if k == 0 { 0.0 } else { 0.1 });
    }
    let first = &steps[0];
    assert_eq!(first.true_pose, sim.start_pose());
    assert_eq!(first.odometry.v, 0.0);
    assert_eq!(first.fault, None);
}

#[test]
fn truth_integrates_the_true_velocities_and_odometry_reports_them_outside_faults() {
    let (sim, steps) = default_steps();
    let model = sim.motion_model();
    let still = sim.scenario().start.still_seconds;
    for w in steps.windows(2) {
        let (prev, s) = (&w[0], &w[1]);
        if s.fault == Some(FaultKind::Lift) {
            continue;
        }
        let p = model
            .propagate_pose(&prev.true_pose, &s.true_velocity, s.dt)
            .unwrap();
        assert_eq!(p, s.true_pose, "step {}", s.index);
        if s.t - s.dt < still - 1e-9 {
            // Still phase: no true motion, odometry is noise around zero.
            assert_eq!(s.true_velocity.v, 0.0);
            assert_eq!(s.true_velocity.omega, 0.0);
            assert_eq!(s.true_pose, sim.start_pose());
        }
    }
    // The robot moves after the still phase and completes its laps near the start.
    let last = steps.last().unwrap().true_pose;
    assert!(last.x.hypot(last.y) < 1.0, "{last:?}");
    assert!(
        steps
            .iter()
            .any(|s| s.true_pose.x > 5.0 && s.true_pose.y > 3.0)
    );
}

#[test]
fn faults_happen_at_their_steps() {
    let (sim, steps) = default_steps();
    let slip: Vec<u64> = steps
        .iter()
        .filter(|s| s.fault == Some(FaultKind::Slip))
        .map(|s| s.index)
        .collect();
    let lift: Vec<u64> = steps
        .iter()
        .filter(|s| s.fault == Some(FaultKind::Lift))
        .map(|s| s.index)
        .collect();
    // Slip at 30 s for 2 s: motion steps 300..320 are step indices 301..=320.
    assert_eq!(slip, (301..=320).collect::<Vec<_>>());
    // Lift at 75 s for 1 s: motion steps 750..760.
    assert_eq!(lift, (751..=760).collect::<Vec<_>>());
    assert_eq!(sim.faults().len(), 2);

    // The lift moves the truth by (0.3, −0.25, 15°) while the odometry reports only noise.
    let before = steps[750].true_pose;
    let after = steps[760].true_pose;
    assert!((after.x - before.x - 0.3).abs() < 1e-9);
    assert!((after.y - before.y + 0.25).abs() < 1e-9);
    assert!((angle_diff(after.theta, before.theta) - 15f64.to_radians()).abs() < 1e-9);
    let mut dr = DeadReckoning::new(before);
    for s in &steps[751..=760] {
        assert_eq!(s.true_velocity.v, 0.0);
        assert!(s.odometry.v.abs() < 0.2, "wheels still: {:?}", s.odometry);
        dr.update(&s.odometry, s.dt).unwrap();
    }
    let moved = dr.pose();
    assert!((moved.x - before.x).hypot(moved.y - before.y) < 0.05);

    // The slip: the wheels report ~0.4 m/s for 2 s, the truth moves a tenth of it.
    let reported: f64 = steps[301..=320].iter().map(|s| s.odometry.v * s.dt).sum();
    let a = steps[300].true_pose;
    let b = steps[320].true_pose;
    let true_distance = (b.x - a.x).hypot(b.y - a.y);
    assert!(
        reported > 0.5,
        "the robot is driving during the slip: {reported}"
    );
    assert!(
        true_distance < 0.15 * reported,
        "{true_distance} vs {reported}"
    );
    for s in &steps[301..=320] {
        assert!(s.true_velocity.v.abs() <= 0.1 * sim.scenario().trajectory.max_v + 1e-12);
    }
}

#[test]
fn observations_are_visible_landmarks_inside_the_image() {
    let (sim, steps) = default_steps();
    let cam = sim.camera();
    let (w, h) = (f64::from(cam.image.width), f64::from(cam.image.height));
    let max_range = sim.scenario().camera.max_range;
    let mut total = 0;
    for s in &steps {
        let mut ids: Vec<u64> = s.observations.iter().map(|o| o.feature_id).collect();
        ids.dedup();
        assert_eq!(
            ids.len(),
            s.observations.len(),
            "one observation per landmark"
        );
        for o in &s.observations {
            assert!((0.0..=w).contains(&o.z.x) && (0.0..=h).contains(&o.z.y));
            let l = sim.world().get(o.feature_id).unwrap().position;
            let p = cam
                .project_with_jacobians(s.setting, &s.true_pose, &l)
                .unwrap();
            assert!(p.point_in_camera.z >= cam.min_depth);
            let centre = cam
                .mount
                .world_from_camera(&s.true_pose, s.setting)
                .translation();
            assert!((l - centre).norm() <= max_range);
            assert!((p.pixel - o.z).norm() < 8.0, "noise is about 1 px");
            total += 1;
        }
        // Conversely: every landmark that projects well inside the image is observed.
        for l in &sim.world().landmarks {
            let centre = cam
                .mount
                .world_from_camera(&s.true_pose, s.setting)
                .translation();
            if (l.position - centre).norm() > max_range {
                continue;
            }
            if let Ok(px) = cam.project(s.setting, &s.true_pose, &l.position)
                && px.x > 10.0
                && px.x < w - 10.0
                && px.y > 10.0
                && px.y < h - 10.0
            {
                assert!(s.observations.iter().any(|o| o.feature_id == l.id));
            }
        }
    }
    assert!(
        total as f64 / steps.len() as f64 > 8.0,
        "about a dozen per image"
    );
}

#[test]
fn noise_statistics_match_sigma() {
    let mut s = Scenario::default_scenario();
    s.faults.clear();
    s.camera.sigma_u = 1.0;
    s.camera.sigma_v = 2.0;
    let (sim, steps) = run(&s);
    // Pixel noise: observed − noise-free projection.
    let (mut su, mut su2, mut sv, mut sv2, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for st in &steps {
        for o in &st.observations {
            let l = sim.world().get(o.feature_id).unwrap().position;
            let p = sim.camera().project(st.setting, &st.true_pose, &l);
            let Ok(p) = p else { continue };
            let d = o.z - p;
            su += d.x;
            su2 += d.x * d.x;
            sv += d.y;
            sv2 += d.y * d.y;
            n += 1.0;
        }
    }
    assert!(n > 10_000.0, "{n}");
    let (mu, mv) = (su / n, sv / n);
    let (sdu, sdv) = ((su2 / n - mu * mu).sqrt(), (sv2 / n - mv * mv).sqrt());
    assert!(mu.abs() < 0.05 && mv.abs() < 0.1, "{mu} {mv}");
    assert!((sdu - 1.0).abs() < 0.05, "σ_u = {sdu}");
    assert!((sdv - 2.0).abs() < 0.1, "σ_v = {sdv}");

    // Odometry noise, normalized by eq. 5's σ at the true velocity.
    let model = sim.motion_model();
    let (mut zv, mut zv2, mut zw, mut zw2, mut m) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for st in steps.iter().skip(1) {
        let n = model.control_noise_for(&st.true_velocity.to_vector(), st.dt);
        let a = (st.odometry.v - st.true_velocity.v) / n[(0, 0)].sqrt();
        let b = (st.odometry.omega - st.true_velocity.omega) / n[(1, 1)].sqrt();
        zv += a;
        zv2 += a * a;
        zw += b;
        zw2 += b * b;
        m += 1.0;
    }
    let (mzv, mzw) = (zv / m, zw / m);
    assert!(mzv.abs() < 0.1 && mzw.abs() < 0.1, "{mzv} {mzw}");
    let (sv, sw) = ((zv2 / m - mzv * mzv).sqrt(), (zw2 / m - mzw * mzw).sqrt());
    assert!(
        (sv - 1.0).abs() < 0.07 && (sw - 1.0).abs() < 0.07,
        "{sv} {sw}"
    );
}

#[test]
fn trajectory_respects_its_limits() {
    let mut s = Scenario::default_scenario();
    s.faults.clear();
    let (_, steps) = run(&s);
    let t = &s.trajectory;
    let (max_v, max_w) = (t.max_v, t.max_omega_deg_s.to_radians());
    let (max_a, max_alpha) = (
        t.max_accel.unwrap(),
        t.max_angular_accel_deg_s2.unwrap().to_radians(),
    );
    let mut peak_v: f64 = 0.0;
    for w in steps.windows(2) {
        let (a, b) = (w[0].true_velocity, w[1].true_velocity);
        assert!(b.v.abs() <= max_v + 1e-12 && b.omega.abs() <= max_w + 1e-12);
        assert!((b.v - a.v).abs() <= max_a * s.dt + 1e-12);
        assert!((b.omega - a.omega).abs() <= max_alpha * s.dt + 1e-12);
        peak_v = peak_v.max(b.v);
    }
    assert!(
        peak_v > 0.9 * max_v,
        "the robot reaches its cruise speed: {peak_v}"
    );
}

#[test]
fn still_phase_sweeps_the_pan_both_ways() {
    let (sim, steps) = default_steps();
    let still = sim.scenario().start.still_seconds;
    let pans: Vec<f64> = steps
        .iter()
        .filter(|s| s.t < still)
        .map(|s| s.setting.pan)
        .collect();
    let amp = sim.scenario().start.sweep_pan_deg.to_radians();
    assert!(pans.iter().any(|&p| p > 0.9 * amp) && pans.iter().any(|&p| p < -0.9 * amp));
}

#[test]
fn given_pan_tilt_is_used_and_other_worlds_run() {
    let mut s = Scenario::default_scenario().cut_to(3.0);
    s.world = WorldConfig::Random(RandomFieldConfig {
        count: 300,
        x: [-5.0, 10.0],
        y: [-5.0, 10.0],
        z: [0.0, 2.0],
    });
    s.pan_tilt = PanTiltConfig::Fixed(FixedPanTiltConfig {
        pan_deg: 30.0,
        tilt_deg: 5.0,
    });
    s.start.still_seconds = 0.0;
    let mut sim = Simulator::ptz(&s).unwrap();
    let a = sim.next_step().unwrap();
    assert!((a.setting.pan - 30f64.to_radians()).abs() < 1e-12);
    let chosen = PanTilt::new(-0.5, 0.2);
    let b = sim.step_with(Some(chosen)).unwrap().unwrap();
    assert_eq!(b.setting, chosen);
    for o in &b.observations {
        let l = sim.world().get(o.feature_id).unwrap().position;
        assert!(sim.camera().observe(&chosen, &b.true_pose, &l).is_ok());
    }
    assert_eq!(sim.total_steps(), 31);
    assert_eq!(sim.len(), 29);
    assert_eq!(sim.by_ref().count(), 29);
    assert!(sim.next_step().is_none());
}

#[test]
fn dead_reckoning_drifts_by_metres_on_the_default_scenario() {
    let (_, steps) = default_steps();
    let mut dr = DeadReckoning::new(Pose2::identity());
    let mut sq = 0.0;
    for s in &steps {
        let p = dr.update(&s.odometry, s.dt).unwrap();
        sq += (p.x - s.true_pose.x).powi(2) + (p.y - s.true_pose.y).powi(2);
    }
    let ate = (sq / steps.len() as f64).sqrt();
    let last = steps.last().unwrap().true_pose;
    let fin = (dr.pose().x - last.x).hypot(dr.pose().y - last.y);
    assert!(ate > 0.5 && fin > 1.0, "ATE {ate}, final {fin}");
}

#[test]
fn noise_density_form_scales_the_odometry_variance() {
    // σ's as densities at 0.025 s over steps of 0.1 s: a quarter of the per-step variance.
    let mut s = Scenario::default_scenario();
    s.faults.clear();
    s.odometry.k_v = 0.0;
    s.odometry.k_omega = 0.0;
    s.odometry.reference_dt = Some(0.025);
    let (_, steps) = run(&s);
    let var = steps
        .iter()
        .skip(1)
        .map(|st| (st.odometry.v - st.true_velocity.v).powi(2))
        .sum::<f64>()
        / (steps.len() - 1) as f64;
    let want = s.odometry.sigma_v.powi(2) / 4.0;
    assert!((var / want - 1.0).abs() < 0.1, "{var} vs {want}");
}

/// `DeadReckoning::update` refuses bad readings with the unicycle's error, naming the
/// value, and leaves the pose unchanged; `dt = 0` is not an error.
#[test]
fn dead_reckoning_refuses_bad_readings_unchanged() {
    use vslam_sensors::{Odometry, SensorError};
    let mut dr = DeadReckoning::new(Pose2::identity());
    let moved = dr.update(&Odometry::new(1.0, 0.5), 0.5).unwrap();
    for (odometry, dt, what) in [
        (Odometry::new(f64::NAN, 0.0), 0.1, "odometry v"),
        (Odometry::new(1.0, f64::INFINITY), 0.1, "odometry omega"),
        (Odometry::new(1.0, 0.0), -0.1, "dt"),
        (Odometry::new(1.0, 0.0), f64::NAN, "dt"),
    ] {
        let e = dr.update(&odometry, dt).unwrap_err();
        let named = match &e {
            SensorError::NonFinite { what, .. } => *what,
            SensorError::InvalidParameter { name, .. } => *name,
            other => panic!("{other:?}"),
        };
        assert_eq!(named, what, "{e}");
        assert_eq!(dr.pose(), moved);
    }
    assert_eq!(dr.update(&Odometry::new(1.0, 0.0), 0.0), Ok(moved));
}

/// A non-finite pan–tilt is refused, naming the angle, and the step is not taken: the
/// next step is the same as without the bad call.
#[test]
fn non_finite_pan_tilt_is_refused_and_takes_no_step() {
    let mut sim = Simulator::ptz(&Scenario::default_scenario()).unwrap();
    let mut reference = Simulator::ptz(&Scenario::default_scenario()).unwrap();
    for (pt, what) in [
        (PanTilt::new(f64::NAN, 0.0), "pan"),
        (PanTilt::new(0.0, f64::INFINITY), "tilt"),
    ] {
        match sim.step_with(Some(pt)) {
            Err(vslam_sim::SimError::Sensor(vslam_sensors::SensorError::NonFinite {
                what: w,
                ..
            })) => assert_eq!(w, what),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(sim.next_step(), reference.next_step());
}
