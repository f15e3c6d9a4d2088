//! The runner against small hand-written sources driving a range–bearing pipeline: what is
//! recorded and when, the baseline, the observation counters (wrong matches included),
//! errors naming the step, feedback only on demand, and the fault outcomes.

mod script;

use nalgebra::{Vector2, Vector3};
use script::*;
use vslam_eval::{EvalError, RunOptions, StepRecord, recovery};
use vslam_geometry::Pose2;
use vslam_map::{Association, Event, Feedback, MapError, RetireConfig, SlamConfig, StepReport};
use vslam_sensors::{Odometry, SensorError, Unicycle};

#[test]
fn records_only_where_truth_exists_spaced_by_record_every_s() {
    let start = Pose2::new(0.5, -0.25, 0.1);
    let mut steps = drive(
        41,
        start,
        |k| Vector2::new(0.4, 0.05 * (k as f64).sin()),
        &four_landmarks(),
    );
    // No truth at steps 9–12 and 37–40 (the end).
    for k in (9..=12).chain(37..=40) {
        steps[k].truth = None;
    }
    let with_truth: Vec<usize> = (0..=8).chain(13..=36).collect();

    // Every step with a truth, each the pipeline's state after that step.
    let mut hand = slam(SlamConfig::default(), start);
    let mut hand_records = Vec::new();
    for s in &steps {
        let report = hand.step(&s.control, s.dt, &s.measurements).unwrap();
        hand_records.push((
            hand.pose(),
            hand.pose_covariance(),
            report,
            hand.num_landmarks(),
        ));
    }
    let mut source = Script::new(start, steps.clone());
    let r = run(
        &mut slam(SlamConfig::default(), start),
        &mut source,
        &RunOptions::default(),
    );
    let ks: Vec<usize> = r.records.iter().map(|x| (x.t / DT) as usize).collect();
    assert_eq!(ks, with_truth);
    for (rec, &k) in r.records.iter().zip(&with_truth) {
        let (pose, cov, report, n) = &hand_records[k];
        assert_eq!(rec.t, k as f64 * DT);
        assert_eq!(Some(rec.truth), steps[k].truth);
        assert_eq!((rec.estimate, rec.estimate_cov), (*pose, *cov), "step {k}");
        assert_eq!(rec.nis, report.step_nis.map(|n| n.0));
        assert_eq!(rec.nis_dof, report.step_nis.map_or(0, |n| n.1));
        assert_eq!(rec.landmarks_mapped, *n);
        assert!(rec.step_seconds >= 0.0 && rec.step_seconds.is_finite());
    }
    assert_eq!(r.summary.steps, 41);
    assert_eq!(r.summary.evaluated_records, with_truth.len());
    assert_eq!(r.summary.duration_s, 36.0 * DT);

    // At least 2 steps (0.25 s) since the last record: 0, 2, 4, 6, 8; none in the gap;
    // 13, the first with a truth after it, then every other one to 35 (36 is 1 after).
    let mut source = Script::new(start, steps);
    let r = run(
        &mut slam(SlamConfig::default(), start),
        &mut source,
        &RunOptions {
            record_every_s: 2.0 * DT,
        },
    );
    let ks: Vec<usize> = r.records.iter().map(|x| (x.t / DT) as usize).collect();
    let want: Vec<usize> = (0..=8).step_by(2).chain((13..=35).step_by(2)).collect();
    assert_eq!(ks, want);
    for (rec, &k) in r.records.iter().zip(&want) {
        assert_eq!(rec.estimate, hand_records[k].0, "step {k}");
    }
    assert_eq!(r.summary.steps, 41, "every step runs, recorded or not");
    assert_eq!(r.summary.evaluated_records, want.len());
}

#[test]
fn no_truth_at_all_is_an_error() {
    let mut steps = drive(5, Pose2::identity(), |_| Vector2::new(0.1, 0.0), &[]);
    for s in &mut steps {
        s.truth = None;
    }
    let mut source = Script::new(Pose2::identity(), steps);
    let err = vslam_eval::run(
        &mut slam(SlamConfig::default(), Pose2::identity()),
        &mut source,
        &RunOptions::default(),
        |_| {},
    )
    .unwrap_err();
    assert!(matches!(err, EvalError::InvalidInput { .. }), "{err:?}");
}

#[test]
fn the_baseline_is_the_sources_else_dead_reckoning_with_the_pipelines_model() {
    let start = Pose2::new(1.0, 2.0, 0.5);
    let control = |k: usize| Vector2::new(0.3 + 0.01 * k as f64, 0.4 * (0.3 * k as f64).sin());
    let mut steps = drive(60, start, control, &four_landmarks());
    // The controls the pipeline gets are not the truth's: dead reckoning drifts from it.
    for s in steps.iter_mut().skip(1) {
        s.control += Vector2::new(0.02, -0.03);
    }
    // A gap in the truth: dead reckoning goes on through it.
    for s in &mut steps[20..30] {
        s.truth = None;
    }

    // Without a baseline: the controls integrated from the start with the unicycle model.
    let model = Unicycle::default();
    let mut pose = start;
    let mut dead_reckoning = Vec::new();
    for s in &steps {
        pose = model
            .propagate_pose(&pose, &Odometry::new(s.control[0], s.control[1]), s.dt)
            .unwrap();
        dead_reckoning.push(pose);
    }
    let mut source = Script::new(start, steps.clone());
    let r = run(
        &mut slam(SlamConfig::default(), start),
        &mut source,
        &RunOptions::default(),
    );
    assert_eq!(r.records.len(), 50);
    for rec in &r.records {
        let k = (rec.t / DT) as usize;
        assert_eq!(rec.odometry, dead_reckoning[k], "step {k}");
    }
    let last = r.records.last().unwrap();
    assert!((last.odometry.x - last.truth.x).hypot(last.odometry.y - last.truth.y) > 0.1);

    // With one: the source's, as given.
    let given = |k: usize| Pose2::new(k as f64, -0.5 * k as f64, 0.01 * k as f64);
    for (k, s) in steps.iter_mut().enumerate() {
        s.baseline = Some(given(k));
    }
    let mut source = Script::new(start, steps);
    let r = run(
        &mut slam(SlamConfig::default(), start),
        &mut source,
        &RunOptions::default(),
    );
    assert_eq!(r.records.len(), 50);
    for rec in &r.records {
        assert_eq!(rec.odometry, given((rec.t / DT) as usize));
    }
}

/// Known association, noise-free, the robot still: A, B and C are matched at every step
/// after their first. The truth labels say otherwise at some of them.
#[test]
fn wrong_matches_compare_with_the_truth_of_the_initializing_measurement() {
    let landmarks = [
        (0, Vector2::new(3.0, 1.0)),
        (1, Vector2::new(2.0, -2.0)),
        (2, Vector2::new(5.0, 0.5)),
    ];
    let mut steps = drive(10, Pose2::identity(), |_| Vector2::zeros(), &landmarks);
    // Step 3: A's measurement labelled as B's: wrong. Step 5: A's unknown (not counted),
    // B's labelled A: wrong. Step 7: no labels at all (not counted).
    steps[3].measurement_truth[0] = Some(1);
    steps[5].measurement_truth[0] = None;
    steps[5].measurement_truth[1] = Some(0);
    steps[7].measurement_truth.clear();
    // C's landmark is initialized from a measurement labelled 7: its later matches,
    // labelled 2, are all wrong (steps 1–9 but 7: 8).
    steps[0].measurement_truth[2] = Some(7);
    let mut source = Script::new(Pose2::identity(), steps);
    source.world = world_of(&landmarks);
    let r = run(
        &mut slam(SlamConfig::default(), Pose2::identity()),
        &mut source,
        &RunOptions::default(),
    );
    let o = r.summary.observations;
    assert_eq!((o.total, o.matched, o.landmarks_initialized), (30, 27, 3));
    assert_eq!(o.wrong_matches, 2 + 8);
    // The map names each landmark by the truth of its initializing measurement.
    let ids: Vec<u64> = r.landmarks.iter().map(|l| l.feature_id).collect();
    assert_eq!(ids, [0, 1, 7]);
}

/// Nearest-neighbour association ignores the ids: B, 2 cm from the mapped A and never
/// seen before, is matched to A's landmark every time.
#[test]
fn nearest_neighbour_matches_to_a_close_landmark_are_wrong_matches() {
    let a = [(0, Vector2::new(3.0, 1.0))];
    let b = [(1, Vector2::new(3.02, 1.0))];
    let mut steps = drive(1, Pose2::identity(), |_| Vector2::zeros(), &a);
    let mut later = drive(4, Pose2::identity(), |_| Vector2::zeros(), &b);
    for (k, s) in later.iter_mut().enumerate().skip(1) {
        s.t = k as f64 * DT;
        steps.push(s.clone());
    }
    let config = SlamConfig {
        association: Association::NearestNeighbour,
        ..SlamConfig::default()
    };
    let mut source = Script::new(Pose2::identity(), steps);
    let r = run(
        &mut slam(config, Pose2::identity()),
        &mut source,
        &RunOptions::default(),
    );
    let o = r.summary.observations;
    assert_eq!((o.total, o.matched, o.landmarks_initialized), (4, 3, 1));
    assert_eq!(o.wrong_matches, 3);
    assert_eq!(r.landmarks.len(), 1);
    assert_eq!(r.landmarks[0].feature_id, 0);
}

#[test]
fn observation_counters_sum_the_step_reports() {
    let landmarks = four_landmarks();
    let mut steps = drive(
        30,
        Pose2::identity(),
        |_| Vector2::new(0.2, 0.1),
        &landmarks,
    );
    // A NaN measurement and one without a feature id (refused under known association).
    steps[4].measurements[1].z[0] = f64::NAN;
    steps[6].measurements[2].feature = None;
    // An outlier of a mapped landmark: gated out and, with drop_after_gated = 1, removed;
    // its next sighting maps it again.
    steps[8].measurements[0].z[0] += 2.0;
    let config = SlamConfig {
        retire: RetireConfig {
            drop_after_gated: std::num::NonZeroU32::new(1),
            map_limit: None,
        },
        ..SlamConfig::default()
    };
    let mut hand = slam(config.clone(), Pose2::identity());
    let reports = hand_loop(&mut hand, &steps);
    let sum = |f: fn(&StepReport) -> usize| reports.iter().map(f).sum::<usize>();

    let mut source = Script::new(Pose2::identity(), steps.clone());
    let r = run(
        &mut slam(config, Pose2::identity()),
        &mut source,
        &RunOptions::default(),
    );
    let o = r.summary.observations;
    assert_eq!(
        o.total,
        steps.iter().map(|s| s.measurements.len()).sum::<usize>()
    );
    assert_eq!(o.matched, sum(|r| r.matched.len()));
    assert_eq!(o.gated_out, sum(|r| r.gated_out.len()));
    assert_eq!(o.rejected, sum(|r| r.rejected.len()));
    assert_eq!(o.replayed, sum(|r| r.replayed));
    assert_eq!(o.replay_gated, sum(|r| r.replay_gated));
    assert_eq!(o.landmarks_initialized, sum(|r| r.initialized.len()));
    assert_eq!(o.landmarks_removed, sum(|r| r.removed.len()));
    assert_eq!(o.wrong_matches, 0);
    assert_eq!(r.summary.landmarks_mapped, hand.num_landmarks());
    // Each counter was exercised.
    assert_eq!((o.total, o.rejected, o.gated_out), (120, 2, 1));
    assert_eq!((o.landmarks_initialized, o.landmarks_removed), (5, 1));
    assert!(o.matched > 100, "{o:?}");
    let fault_steps: Vec<f64> = steps
        .iter()
        .zip(&reports)
        .filter(|(_, r)| r.fault_suspected)
        .map(|(s, _)| s.t)
        .collect();
    assert_eq!(r.summary.fault_detections_s, fault_steps);
}

#[test]
fn a_source_error_ends_the_run_naming_the_steps_before() {
    let steps = drive(
        5,
        Pose2::identity(),
        |_| Vector2::new(0.1, 0.0),
        &four_landmarks(),
    );
    let mut source = Script::new(Pose2::identity(), steps);
    source.steps[3] = Err(ScriptError("a record ends mid-line".into()));
    let mut done = Vec::new();
    let err = vslam_eval::run(
        &mut slam(SlamConfig::default(), Pose2::identity()),
        &mut source,
        &RunOptions::default(),
        |n| done.push(n),
    )
    .unwrap_err();
    let EvalError::Source { step, source: e } = &err else {
        panic!("{err:?}")
    };
    assert_eq!(*step, 3);
    assert_eq!(
        e.downcast_ref::<ScriptError>(),
        Some(&ScriptError("a record ends mid-line".into()))
    );
    assert_eq!(err.to_string(), "source, after step 3");
    assert_eq!(done, [1, 2, 3], "progress after every step");
}

#[test]
fn a_refused_step_is_an_error_naming_it() {
    let base = drive(
        6,
        Pose2::identity(),
        |_| Vector2::new(0.1, 0.0),
        &four_landmarks(),
    );
    for (k, dt, control, what) in [
        (2, -0.1, None, "dt"),
        (4, f64::NAN, None, "dt"),
        (3, DT, Some(Vector2::new(f64::INFINITY, 0.0)), "control"),
    ] {
        let mut steps = base.clone();
        steps[k].dt = dt;
        if let Some(u) = control {
            steps[k].control = u;
        }
        let mut source = Script::new(Pose2::identity(), steps);
        let err = vslam_eval::run(
            &mut slam(SlamConfig::default(), Pose2::identity()),
            &mut source,
            &RunOptions::default(),
            |_| {},
        )
        .unwrap_err();
        let EvalError::Step { step, t, source } = &err else {
            panic!("{err:?}")
        };
        assert_eq!((*step, *t), (k as u64, k as f64 * DT), "{err}");
        let named = match source {
            MapError::Sensor(SensorError::InvalidParameter { name, .. }) => *name,
            MapError::Sensor(SensorError::NonFinite { what, .. }) => *what,
            other => panic!("{other:?}"),
        };
        assert_eq!(named, what);
        assert!(err.to_string().starts_with(&format!("step {k} ")), "{err}");
    }
}

#[test]
fn feedback_is_computed_only_for_a_source_that_wants_it() {
    let start = Pose2::new(0.0, 0.0, 0.2);
    let steps = drive(12, start, |_| Vector2::new(0.3, 0.1), &four_landmarks());

    let mut quiet = Script::new(start, steps.clone());
    run(
        &mut slam(SlamConfig::default(), start),
        &mut quiet,
        &RunOptions::default(),
    );
    assert_eq!(quiet.got.len(), 13, "one call per step and the last");
    assert!(quiet.got.iter().all(Option::is_none));

    let mut hand = slam(SlamConfig::default(), start);
    let mut want = Vec::new();
    let state = |s: &RbSlam| Feedback {
        pose: s.pose(),
        landmarks: s
            .landmarks()
            .iter()
            .map(|l| (Vector3::new(l.mean.x, l.mean.y, 0.0), l.cov.trace()))
            .collect(),
    };
    want.push(state(&hand));
    for s in &steps {
        hand.step(&s.control, s.dt, &s.measurements).unwrap();
        want.push(state(&hand));
    }
    let mut active = Script::new(start, steps);
    active.wants = true;
    run(
        &mut slam(SlamConfig::default(), start),
        &mut active,
        &RunOptions::default(),
    );
    // Before each step, the estimate after the previous one (the start before the first).
    let got: Vec<Feedback> = active.got.into_iter().map(Option::unwrap).collect();
    assert_eq!(got, want);
    assert!(got[0].landmarks.is_empty() && got[1].landmarks.len() == 4);
}

/// A robot that stands still at the origin seeing four landmarks without noise: the
/// estimate stays at the origin. The truth says it was 0.3 m off during the slip
/// (back at its end) and from the lift's start on (never back).
#[test]
fn fault_events_give_their_outcomes() {
    let landmarks = four_landmarks();
    let mut steps = drive(81, Pose2::identity(), |_| Vector2::zeros(), &landmarks);
    let off = |t: f64| (t > 2.0 && t < 3.0) || t > 6.0;
    for s in &mut steps {
        if off(s.t) {
            s.truth = Some(Pose2::new(0.3, 0.0, 0.0));
        }
    }
    let events = vec![
        Event {
            start: 2.0,
            end: 3.0,
            label: "slip".into(),
        },
        Event {
            start: 6.0,
            end: 6.5,
            label: "lift".into(),
        },
    ];
    let mut source = Script::new(Pose2::identity(), steps);
    source.world = world_of(&landmarks);
    source.events = events.clone();
    let r = run(
        &mut slam(SlamConfig::default(), Pose2::identity()),
        &mut source,
        &RunOptions::default(),
    );
    // (Up to rounding: the landmarks are triangulated back from their measurements.)
    assert!(
        r.records.iter().all(|x| x
            .estimate
            .x
            .abs()
            .max(x.estimate.y.abs())
            .max(x.estimate.theta.abs())
            < 1e-12),
        "the estimate stays put"
    );
    assert!(r.records.iter().all(|x| x.estimate_cov[(0, 0)] < 0.01));
    assert_eq!(r.events, events);
    let f = &r.summary.faults;
    assert_eq!(f.len(), 2);
    assert_eq!(
        (f[0].kind.as_str(), f[0].start_s, f[0].end_s),
        ("slip", 2.0, 3.0)
    );
    assert!((f[0].peak_error_m - 0.3).abs() < 1e-9, "{:?}", f[0]);
    // Back at t = 3.0 and within 2σ for the next second.
    assert_eq!(f[0].recovered_after_s, Some(0.0));
    assert_eq!(
        (f[1].kind.as_str(), f[1].start_s, f[1].end_s),
        ("lift", 6.0, 6.5)
    );
    assert!((f[1].peak_error_m - 0.3).abs() < 1e-9, "{:?}", f[1]);
    assert_eq!(f[1].recovered_after_s, None);
    for (outcome, e) in f.iter().zip(&events) {
        assert_eq!(outcome, &recovery(&r.records, e));
    }
    let json = serde_json::to_value(&r.summary).unwrap();
    assert_eq!(json["faults"][0]["kind"], "slip");
    assert_eq!(
        json["faults"][1]["recovered_after_s"],
        serde_json::Value::Null
    );
}

/// The records a run keeps match `StepRecord`'s documented meaning on a trivial run.
#[test]
fn a_run_without_measurements_is_dead_reckoning() {
    let steps = drive(9, Pose2::identity(), |_| Vector2::new(1.0, 0.0), &[]);
    let mut source = Script::new(Pose2::identity(), steps);
    let r = run(
        &mut slam(SlamConfig::default(), Pose2::identity()),
        &mut source,
        &RunOptions::default(),
    );
    let last: &StepRecord = r.records.last().unwrap();
    assert_eq!(last.estimate, last.odometry);
    assert_eq!(last.truth.x, 1.0);
    assert_eq!(
        (last.nis, last.nis_dof, last.landmarks_mapped),
        (None, 0, 0)
    );
    assert!(r.landmarks.is_empty() && r.summary.landmark_rmse_m.is_none());
}

#[test]
fn dead_reckoning_is_whole_where_the_baseline_is_given_on_some_steps_only() {
    let start = Pose2::new(-1.0, 0.5, 0.2);
    let control = |k: usize| Vector2::new(0.25, 0.3 * (0.2 * k as f64).cos());
    let mut steps = drive(40, start, control, &four_landmarks());
    for s in steps.iter_mut().skip(1) {
        s.control += Vector2::new(-0.01, 0.02);
    }
    // The source gives its own baseline on every third step.
    let given = |k: usize| Pose2::new(100.0 + k as f64, 0.0, 0.0);
    for (k, s) in steps.iter_mut().enumerate() {
        if k.is_multiple_of(3) {
            s.baseline = Some(given(k));
        }
    }
    // Elsewhere: the controls integrated from the start over every step, the steps with a
    // baseline included (not restarted from the source's poses).
    let model = Unicycle::default();
    let mut pose = start;
    let mut dead_reckoning = Vec::new();
    for s in &steps {
        pose = model
            .propagate_pose(&pose, &Odometry::new(s.control[0], s.control[1]), s.dt)
            .unwrap();
        dead_reckoning.push(pose);
    }
    let mut source = Script::new(start, steps);
    let r = run(
        &mut slam(SlamConfig::default(), start),
        &mut source,
        &RunOptions::default(),
    );
    assert_eq!(r.records.len(), 40);
    for rec in &r.records {
        let k = (rec.t / DT) as usize;
        let want = if k.is_multiple_of(3) {
            given(k)
        } else {
            dead_reckoning[k]
        };
        assert_eq!(rec.odometry, want, "step {k}");
    }
}

#[test]
fn landmarks_without_truth_or_feature_id_are_counted_not_reported() {
    // Nearest-neighbour association needs no feature ids: the measurements of the second
    // landmark carry neither an id nor a truth label, so the landmark they create has no
    // identity to compare with the world.
    let landmarks = [(0, Vector2::new(3.0, 1.0)), (1, Vector2::new(1.0, -3.0))];
    let mut steps = drive(6, Pose2::identity(), |_| Vector2::zeros(), &landmarks);
    for s in &mut steps {
        s.measurements[1].feature = None;
        s.measurement_truth[1] = None;
    }
    let config = SlamConfig {
        association: Association::NearestNeighbour,
        ..SlamConfig::default()
    };
    let mut source = Script::new(Pose2::identity(), steps);
    source.world = world_of(&landmarks);
    let r = run(
        &mut slam(config, Pose2::identity()),
        &mut source,
        &RunOptions::default(),
    );
    assert_eq!(r.summary.landmarks_mapped, 2);
    assert_eq!(r.summary.landmarks_unidentified, 1);
    assert_eq!(r.landmarks.len(), 1);
    assert_eq!(r.landmarks[0].feature_id, 0);
}

/// Spins for 20 ms of wall-clock time.
fn twenty_ms_of_choosing() {
    let t = std::time::Instant::now();
    while t.elapsed() < std::time::Duration::from_millis(20) {
        std::hint::spin_loop();
    }
}

/// An active source chooses its sensor's setting from the estimate inside `next_step`:
/// that time is inside the step's timed span (wall clock and process CPU time); a
/// passive source's `next_step` (reading or simulating its data) is not.
#[test]
fn an_active_sources_choice_is_timed_with_the_step_and_a_passive_read_is_not() {
    let start = Pose2::identity();
    let steps = drive(6, start, |_| Vector2::new(0.3, 0.1), &four_landmarks());
    let timed = |wants: bool| {
        let mut source = Script::new(start, steps.clone());
        source.wants = wants;
        source.chore = twenty_ms_of_choosing;
        run(
            &mut slam(SlamConfig::default(), start),
            &mut source,
            &RunOptions::default(),
        )
        .summary
    };
    let (active, passive) = (timed(true), timed(false));
    assert!(active.ms_per_step >= 20.0, "{}", active.ms_per_step);
    assert!(passive.ms_per_step < 20.0, "{}", passive.ms_per_step);
    assert!((active.total_seconds - 6.0 * active.ms_per_step / 1e3).abs() < 1e-12);
    if cfg!(target_os = "linux") {
        let (a, p) = (
            active.cpu_ms_per_step.expect("a CPU clock on Linux"),
            passive.cpu_ms_per_step.expect("a CPU clock on Linux"),
        );
        // The spin is CPU work (less where the machine preempts it), the pipeline's step
        // a fraction of a millisecond.
        assert!(a > p + 2.0, "active {a} ms, passive {p} ms of CPU per step");
        assert!(active.cpu_seconds.is_some());
        assert!(!active.undefined.contains_key("cpu_ms_per_step"));
    } else {
        assert!(active.cpu_ms_per_step.is_none());
        assert!(active.undefined["cpu_ms_per_step"].contains("no process CPU time"));
    }
}
