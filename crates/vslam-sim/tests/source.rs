//! The simulator as a step source ([`SimSource`]): each step is the simulator's (the
//! reported odometry as the control, every observation labelled with its landmark, the
//! true pose as the truth), its events are the configured faults, and an active pan–tilt
//! schedule asks for the estimate and is steered by it.

use nalgebra::Vector3;
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::{FeatureId, Feedback, StepSource};
use vslam_sim::scenario::{ActiveConfig, PanTiltConfig};
use vslam_sim::{Scenario, Sensing, SimSource, Simulator};

fn short(duration: f64) -> Scenario {
    Scenario::default_scenario().cut_to(duration)
}

#[test]
fn each_step_is_the_simulators() {
    let s = short(20.0);
    let mut source = SimSource::new(Simulator::ptz(&s).unwrap());
    assert_eq!(source.start(), Simulator::ptz(&s).unwrap().start_pose());
    assert_eq!(source.steps_hint(), Some(201));
    assert!(!source.wants_feedback(), "a sweep needs no estimate");
    assert_eq!(source.world(), *Simulator::ptz(&s).unwrap().world());
    let mut n = 0;
    for sim_step in Simulator::ptz(&s).unwrap() {
        let step = source.next_step(None).unwrap().unwrap();
        assert_eq!((step.t, step.dt), (sim_step.t, sim_step.dt));
        assert_eq!(step.control, sim_step.odometry.to_vector());
        assert_eq!(step.truth, Some(sim_step.true_pose));
        assert_eq!(step.baseline, None);
        assert_eq!(step.measurements.len(), sim_step.observations.len());
        for (m, o) in step.measurements.iter().zip(&sim_step.observations) {
            assert_eq!(m.feature, Some(FeatureId(o.feature_id)));
            assert_eq!(m.setting, sim_step.setting);
            assert_eq!(m.z, o.z);
        }
        let labels: Vec<Option<u64>> = sim_step
            .observations
            .iter()
            .map(|o| Some(o.feature_id))
            .collect();
        assert_eq!(step.measurement_truth, labels);
        n += 1;
    }
    assert_eq!(n, 201);
    assert_eq!(source.next_step(None).unwrap(), None);
}

#[test]
fn events_are_the_configured_faults() {
    let source = SimSource::new(Simulator::ptz(&Scenario::default_scenario()).unwrap());
    let events = source.events();
    let got: Vec<(&str, f64, f64)> = events
        .iter()
        .map(|e| (e.label.as_str(), e.start, e.end))
        .collect();
    assert_eq!(got.len(), 2);
    // Slip at 30 s for 2 s, lift at 75 s for 1 s.
    for ((label, start, end), want) in got.iter().zip([("slip", 30.0, 32.0), ("lift", 75.0, 76.0)])
    {
        assert_eq!(*label, want.0);
        assert!((start - want.1).abs() < 1e-9 && (end - want.2).abs() < 1e-9);
    }
}

#[test]
fn an_active_schedule_is_steered_by_the_feedback() {
    let mut s = short(10.0);
    s.start.still_seconds = 0.0;
    s.pan_tilt = PanTiltConfig::Active(ActiveConfig {
        max_pan_deg: 120.0,
        max_tilt_deg: 30.0,
        tilt_deg: 10.0,
        amplitude_deg: 60.0,
        period: 12.0,
    });
    let mut source = SimSource::new(Simulator::ptz(&s).unwrap());
    assert!(source.wants_feedback());
    // Without feedback: the open-loop setting.
    let open_loop = source.simulator().sensing().open_loop(0.0);
    let first = source.next_step(None).unwrap().unwrap();
    assert!(!first.measurements.is_empty());
    assert!(first.measurements.iter().all(|m| m.setting == open_loop));
    // With it: the schedule's choice for the estimate, at the next frame's time.
    let feedback = Feedback {
        pose: Pose2::identity(),
        landmarks: vec![
            (Vector3::new(0.0, 3.0, 1.0), 0.5),
            (Vector3::new(4.0, 0.0, 1.0), 0.1),
        ],
    };
    let sim = source.simulator();
    assert_eq!(sim.next_time(), 0.1);
    let want: PanTilt = sim.sensing().choose(0.1, &feedback);
    let open_loop = sim.sensing().open_loop(0.1);
    assert_ne!(want, open_loop, "the estimate matters");
    let second = source.next_step(Some(&feedback)).unwrap().unwrap();
    assert!(!second.measurements.is_empty());
    assert!(second.measurements.iter().all(|m| m.setting == want));
}

/// A run's events are the faults that happen in it: a 40 s run of the default scenario
/// has the slip at 30 s, not the lift at 75 s (which no step of the run moves).
#[test]
fn events_are_the_faults_of_the_run() {
    let source = SimSource::new(Simulator::ptz(&short(40.0)).unwrap());
    let labels: Vec<String> = source.events().into_iter().map(|e| e.label).collect();
    assert_eq!(labels, ["slip"]);
}
