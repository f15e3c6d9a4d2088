//! Scenario parsing and validation: the default parses and round-trips; unknown keys,
//! missing keys and out-of-range values are errors naming the dotted key.

use vslam_map::{
    Association, FaultRecovery, Jacobians, MapError, PastPose, Recovery, SlamConfig, UpdateConfig,
};
use vslam_sim::scenario::{FaultConfig, PanTiltConfig, WorldConfig};
use vslam_sim::{Scenario, SimError, Simulator};

mod common;

use common::{edited, parse_err, run};

fn default_text() -> &'static str {
    Scenario::default_toml()
}

#[test]
fn default_scenario_is_the_papers_setting() {
    let s = Scenario::from_toml_str(default_text()).unwrap();
    assert_eq!(s, Scenario::default_scenario());
    assert_eq!(s.dt, 0.1);
    assert_eq!(s.step_count(), 1200);
    let WorldConfig::Room(room) = &s.world else {
        panic!("the default world is a room")
    };
    assert_eq!((room.width, room.depth), (10.0, 8.0));
    assert_eq!((room.min_height, room.max_height), (0.3, 2.5));
    assert_eq!(s.trajectory.laps, 2);
    assert!(s.trajectory.max_v <= 0.7 && s.trajectory.max_omega_deg_s <= 100.0);
    assert_eq!((s.camera.width, s.camera.height), (640, 480));
    assert_eq!((s.camera.sigma_u, s.camera.sigma_v), (1.0, 1.0));
    assert!(matches!(s.pan_tilt, PanTiltConfig::Sweep(_)));
    assert!(matches!(s.faults[0], FaultConfig::Slip(_)));
    assert!(matches!(s.faults[1], FaultConfig::Lift(_)));
    // The `[slam]` table is the pipeline's `SlamConfig`: a block update, known
    // association, the cloned past pose without replay, 8° of parallax.
    assert_eq!(
        s.slam.update,
        UpdateConfig::Block {
            iterations: std::num::NonZeroUsize::MIN,
            joseph: false
        }
    );
    assert_eq!(s.slam.gate_probability, 0.999);
    assert_eq!(s.slam.jacobians, Jacobians::Standard);
    assert_eq!(s.slam.association, Association::Known);
    assert!(matches!(s.slam.recovery, Recovery::InflatePose(_)));
    assert_eq!(s.slam.init.min_parallax_deg, 8.0);
    assert_eq!(s.slam.init.past_pose, PastPose::Cloned { replay_views: 0 });
    assert_eq!(s.slam.retire, SlamConfig::default().retire);
}

#[test]
fn round_trips_through_toml() {
    let s = Scenario::default_scenario();
    let text = s.to_toml_string().unwrap();
    assert_eq!(Scenario::from_toml_str(&text).unwrap(), s);
}

#[test]
fn unknown_keys_are_named_with_their_table() {
    let cases = [
        ("seed = 0\n", "seed = 0\nsed = 1\n", "sed"),
        (
            "[camera]\n",
            "[camera]\nalpah_u = 500.0\n",
            "camera.alpah_u",
        ),
        (
            "[camera.mount]\n",
            "[camera.mount]\nx_rp = 0.1\n",
            "camera.mount.x_rp",
        ),
        (
            "kind = \"room\"\n",
            "kind = \"room\"\nwidht = 3.0\n",
            "world.widht",
        ),
        (
            "dtheta_deg = 15.0\n",
            "dtheta_deg = 15.0\ndz = 1.0\n",
            "faults[1].dz",
        ),
        (
            "kind = \"sweep\"\n",
            "kind = \"sweep\"\namplitude = 3.0\n",
            "pan_tilt.amplitude",
        ),
        ("[slam]\n", "[slam]\ngate = 0.9\n", "slam.gate"),
        // Every `[slam.*]` table names its dotted path.
        (
            "[slam.association]\n",
            "[slam.association]\nmax_node = 5\n",
            "slam.association.max_node",
        ),
        (
            "[slam.recovery]\n",
            "[slam.recovery]\nsigma_z = 0.1\n",
            "slam.recovery.sigma_z",
        ),
        (
            "[slam.update]\n",
            "[slam.update]\niteration = 2\n",
            "slam.update.iteration",
        ),
        (
            "[slam.retire]\n",
            "[slam.retire]\ndrop_after = 3\n",
            "slam.retire.drop_after",
        ),
        (
            "[slam.init]\n",
            "[slam.init]\nparallax_deg = 8.0\n",
            "slam.init.parallax_deg",
        ),
        ("[start]\n", "[start]\nz = 0.0\n", "start.z"),
    ];
    for (old, new, key) in cases {
        let err = parse_err(&edited(old, new));
        assert!(
            matches!(&err, SimError::UnknownKey { .. }),
            "{key}: expected UnknownKey, got {err:?}"
        );
        assert_eq!(err.key(), Some(key), "{err}");
        let message = err.to_string();
        assert!(message.contains(&format!("`{key}`")), "{message}");
        assert!(message.contains("line "), "{message}");
    }
}

#[test]
fn unknown_key_message_lists_the_expected_keys() {
    let err = parse_err(&edited("[camera]\n", "[camera]\nalpah_u = 500.0\n"));
    let SimError::UnknownKey { line, expected, .. } = &err else {
        panic!("{err:?}")
    };
    let want_line = edited("[camera]\n", "[camera]\nalpah_u = 500.0\n")
        .lines()
        .position(|l| l.starts_with("alpah_u"))
        .unwrap()
        + 1;
    assert_eq!(*line, Some(want_line));
    assert!(expected.contains("alpha_u"), "{expected}");
}

#[test]
fn missing_keys_are_named() {
    let err = parse_err(&edited("dt = 0.1\n", ""));
    assert_eq!(err.key(), Some("dt"), "{err:?}");
    let err = parse_err(&edited("alpha_v = 500.0\n", ""));
    assert!(matches!(err, SimError::MissingKey { .. }), "{err:?}");
    assert_eq!(err.key(), Some("camera.alpha_v"), "{err}");
    let err = parse_err(&edited("duration = 120.0\n", ""));
    assert_eq!(err.key(), Some("duration"), "{err}");
}

#[test]
fn out_of_range_values_are_named() {
    let cases = [
        (
            "alpha_u = 500.0\n",
            "alpha_u = -1.0\n",
            "camera.alpha_u",
            "must be > 0",
        ),
        (
            "sigma_v = 0.03\n",
            "sigma_v = -0.1\n",
            "odometry.sigma_v",
            "must be ≥ 0",
        ),
        ("dt = 0.1\n", "dt = 0.0\n", "dt", "must be > 0"),
        // The pixel noise is also the filter's measurement noise: zero would be singular.
        (
            "sigma_u = 1.0\n",
            "sigma_u = 0.0\n",
            "camera.sigma_u",
            "must be > 0",
        ),
        ("duration = 120.0\n", "steps = 0\n", "steps", "must be ≥ 1"),
        (
            "duration = 120.0\n",
            "duration = 120.0\nsteps = 10\n",
            "steps",
            "not both",
        ),
        (
            "max_height = 2.5\n",
            "max_height = 3.5\n",
            "world.max_height",
            "world.height",
        ),
        (
            "spacing = 0.5\n",
            "spacing = 0.0\n",
            "world.spacing",
            "must be > 0",
        ),
        ("jitter = 0.3\n", "jitter = 1.0\n", "world.jitter", "[0, 1)"),
        (
            "max_v = 0.4\n",
            "max_v = 5.0\n",
            "trajectory.max_v",
            "Pioneer",
        ),
        ("laps = 2\n", "laps = 0\n", "trajectory.laps", "must be ≥ 1"),
        (
            "period = 12.0\n",
            "period = 0.0\n",
            "pan_tilt.period",
            "must be > 0",
        ),
        (
            "tilt_deg = 15.0\n",
            "tilt_deg = 95.0\n",
            "pan_tilt.tilt_deg",
            "[-90, 90]",
        ),
        (
            "max_range = 9.0\n",
            "max_range = 0.05\n",
            "camera.max_range",
            "min_depth",
        ),
        (
            "gate_probability = 0.999\n",
            "gate_probability = 1.0\n",
            "slam.gate_probability",
            "(0, 1)",
        ),
        (
            "min_parallax_deg = 8.0\n",
            "min_parallax_deg = -2.0\n",
            "slam.init.min_parallax_deg",
            "[0, 180)",
        ),
        (
            "min_parallax_deg = 8.0\n",
            "min_parallax_deg = 180.0\n",
            "slam.init.min_parallax_deg",
            "[0, 180)",
        ),
        (
            "gated_fraction = 0.5\n",
            "gated_fraction = 0.0\n",
            "slam.recovery.gated_fraction",
            "(0, 1]",
        ),
        (
            "sigma_xy = 0.5\n",
            "sigma_xy = -0.5\n",
            "slam.recovery.sigma_xy",
            "≥ 0",
        ),
        (
            "sigma_theta = 0.3\n",
            "sigma_theta = inf\n",
            "slam.recovery.sigma_theta",
            "finite",
        ),
        (
            "max_age_s = 30.0,",
            "max_age_s = 0.0,",
            "slam.init.buffer.max_age_s",
            "must be > 0",
        ),
        (
            "max_entries = 200 }",
            "max_entries = 0 }",
            "slam.init.buffer.max_entries",
            "≥ 1",
        ),
        (
            "at = 75.0\n",
            "at = 31.0\n",
            "faults[1].at",
            "overlaps faults[0]",
        ),
        ("at = 30.0\n", "at = -1.0\n", "faults[0].at", "must be ≥ 0"),
        (
            "v_factor = 0.1\n",
            "v_factor = 9.0\n",
            "faults[0].v_factor",
            "[-2, 2]",
        ),
        (
            "still_seconds = 6.0\n",
            "still_seconds = -1.0\n",
            "start.still_seconds",
            "≥ 0",
        ),
    ];
    for (old, new, key, reason) in cases {
        let err = parse_err(&edited(old, new));
        assert!(
            matches!(&err, SimError::OutOfRange { .. }),
            "{key}: expected OutOfRange, got {err:?}"
        );
        assert_eq!(err.key(), Some(key), "{err}");
        let message = err.to_string();
        assert!(
            message.contains(key) && message.contains(reason),
            "{message}"
        );
    }
}

#[test]
fn wrong_types_and_unknown_kinds_are_reported() {
    let err = parse_err(&edited("kind = \"room\"\n", "kind = \"cave\"\n"));
    assert!(err.to_string().contains("cave"), "{err}");
    let err = parse_err(&edited("width = 640\n", "width = \"wide\"\n"));
    assert!(matches!(err, SimError::Syntax { .. }), "{err:?}");
    assert_eq!(err.key(), Some("camera.width"), "{err}");
    assert!(!err.to_string().contains('\n'), "one line: {err}");
    let err = parse_err("this is not toml = = =");
    assert!(matches!(err, SimError::Syntax { .. }), "{err:?}");
    assert!(err.to_string().contains("line 1"), "{err}");
}

#[test]
fn invalid_world_is_reported() {
    let err = parse_err(&edited("[6.0, 4.0], [0.0, 4.0]", "[6.0, 4.0], [0.0, 14.0]"));
    assert!(matches!(err, SimError::InvalidWorld { .. }), "{err:?}");
    assert!(err.to_string().contains("waypoints[3]"), "{err}");
}

#[test]
fn load_reads_a_file_and_names_a_missing_one() {
    let dir = std::env::temp_dir().join(format!("vslam-sim-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.toml");
    std::fs::write(&path, edited("seed = 0\n", "seed = 42\n")).unwrap();
    assert_eq!(Scenario::load(&path).unwrap().seed, 42);
    let missing = dir.join("missing.toml");
    let err = Scenario::load(&missing).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }));
    assert!(err.to_string().contains("missing.toml"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn other_worlds_and_schedules_parse() {
    let random = edited(
        "[world]\nkind = \"room\"\n",
        "[world]\nkind = \"random\"\ncount = 50\nx = [-2.0, 8.0]\ny = [-2.0, 6.0]\nz = [0.0, 2.0]\n[unused_room]\n",
    );
    // The room's keys now sit in an unknown table: named as such.
    let err = parse_err(&random);
    assert!(err.key().is_some_and(|k| k == "unused_room"), "{err}");

    let mut s = Scenario::default_scenario();
    s.world = WorldConfig::Random(vslam_sim::scenario::RandomFieldConfig {
        count: 50,
        x: [-2.0, 8.0],
        y: [-2.0, 6.0],
        z: [0.0, 2.0],
    });
    s.pan_tilt = PanTiltConfig::Fixed(vslam_sim::scenario::FixedPanTiltConfig {
        pan_deg: 0.0,
        tilt_deg: 10.0,
    });
    let text = s.to_toml_string().unwrap();
    assert_eq!(Scenario::from_toml_str(&text).unwrap(), s);
    assert!(text.contains("kind = \"random\"") && text.contains("kind = \"fixed\""));
}

/// Replaying later views needs the cloned form: the seed's form has no `replay_views`, so
/// writing one is refused as an unknown key.
#[test]
fn replay_with_the_seed_form_is_refused() {
    let old = "past_pose = { kind = \"cloned\", replay_views = 0 }\n";
    let text = edited(old, "past_pose = { kind = \"seed\", replay_views = 4 }\n");
    let err = parse_err(&text);
    assert!(matches!(err, SimError::UnknownKey { .. }), "{err:?}");
    assert!(
        err.key().is_some_and(|k| k.ends_with("replay_views")),
        "{err}"
    );
    // Either change alone is accepted.
    let s = Scenario::from_toml_str(&edited(
        old,
        "past_pose = { kind = \"cloned\", replay_views = 4 }\n",
    ))
    .unwrap();
    assert_eq!(s.slam.init.past_pose, PastPose::Cloned { replay_views: 4 });
    let s = Scenario::from_toml_str(&edited(old, "past_pose = { kind = \"seed\" }\n")).unwrap();
    assert_eq!(s.slam.init.past_pose, PastPose::Seed);
}

/// An unknown key in one of the inline tables of `[slam.init]` (as the default scenario
/// writes `past_pose` and `buffer`) is named with its whole dotted path and its line, as
/// in any other table.
#[test]
fn unknown_keys_in_inline_slam_tables_name_their_dotted_path() {
    for (old, new, key) in [
        (
            "past_pose = { kind = \"cloned\", replay_views = 0 }\n",
            "past_pose = { kind = \"seed\", replay_views = 4 }\n",
            "slam.init.past_pose.replay_views",
        ),
        (
            "past_pose = { kind = \"cloned\", replay_views = 0 }\n",
            "past_pose = { kind = \"cloned\", replay = 4 }\n",
            "slam.init.past_pose.replay",
        ),
        (
            "buffer = { max_age_s = 30.0, max_entries = 200 }\n",
            "buffer = { max_age = 30.0, max_entries = 200 }\n",
            "slam.init.buffer.max_age",
        ),
    ] {
        let text = edited(old, new);
        let err = parse_err(&text);
        let SimError::UnknownKey { line, .. } = &err else {
            panic!("{key}: expected UnknownKey, got {err:?}")
        };
        assert_eq!(err.key(), Some(key), "{err}");
        let prefix = old.split_once(' ').unwrap().0;
        let want_line = text.lines().position(|l| l.starts_with(prefix)).unwrap() + 1;
        assert_eq!(*line, Some(want_line), "{err}");
    }
}

/// Every validation error of the `[slam]` table (`SlamConfig::validate`) surfaces from
/// the scenario as `slam.<its dotted key>`, with its value and reason.
#[test]
fn every_slam_config_error_is_named_under_slam() {
    let mut broken: Vec<(SlamConfig, &str)> = Vec::new();
    let base = SlamConfig::default();
    for p in [0.0, 1.0, -0.5, f64::NAN] {
        broken.push((
            SlamConfig {
                gate_probability: p,
                ..base.clone()
            },
            "gate_probability",
        ));
    }
    type Break = fn(&mut FaultRecovery);
    let recovery: [(Break, &str); 3] = [
        (|r| r.gated_fraction = 1.5, "recovery.gated_fraction"),
        (|r| r.sigma_xy = f64::NAN, "recovery.sigma_xy"),
        (|r| r.sigma_theta = -1.0, "recovery.sigma_theta"),
    ];
    for (f, key) in recovery {
        let mut settings = FaultRecovery::default();
        f(&mut settings);
        broken.push((
            SlamConfig {
                recovery: Recovery::InflatePose(settings),
                ..base.clone()
            },
            key,
        ));
    }
    for p in [-1.0, 180.0, f64::INFINITY] {
        let mut c = base.clone();
        c.init.min_parallax_deg = p;
        broken.push((c, "init.min_parallax_deg"));
    }
    let mut c = base.clone();
    c.init.buffer.max_age_s = -1.0;
    broken.push((c, "init.buffer.max_age_s"));
    let mut c = base.clone();
    c.init.buffer.max_entries = 0;
    broken.push((c, "init.buffer.max_entries"));

    for (config, key) in broken {
        let Err(MapError::InvalidConfig {
            name,
            value,
            reason,
        }) = config.validate()
        else {
            panic!("{key}: SlamConfig::validate accepts {config:?}")
        };
        assert_eq!(name, key);
        let mut s = Scenario::default_scenario();
        s.slam = config;
        // Through `validate`, and through the TOML text of the same scenario.
        let text = s.to_toml_string().unwrap();
        for err in [s.validate().unwrap_err(), parse_err(&text)] {
            let SimError::OutOfRange {
                key: got,
                value: got_value,
                reason: got_reason,
            } = &err
            else {
                panic!("{key}: expected OutOfRange, got {err:?}")
            };
            assert_eq!(got, &format!("slam.{key}"));
            assert!(
                got_value == &value || (got_value.is_nan() && value.is_nan()),
                "{err}"
            );
            assert_eq!(got_reason, reason);
        }
    }
    // The recovery's settings are not checked when it is off.
    let mut s = Scenario::default_scenario();
    s.slam.recovery = Recovery::Off;
    s.validate().unwrap();
}

/// The default scenario, 3 s long, with one 0.5 s lift from `at`.
fn lift_from(at: f64) -> Scenario {
    let mut s = Scenario::default_scenario().cut_to(3.0);
    s.faults = vec![FaultConfig::Lift(vslam_sim::scenario::LiftConfig {
        at,
        duration: 0.5,
        dx: 0.1,
        dy: 0.0,
        dtheta_deg: 0.0,
    })];
    s.validate().unwrap();
    s
}

/// An event's span is the fault as configured, [at, at + duration], and the steps it
/// moves are the records inside (at, at + duration]. (It used to start and end one step
/// early, and for a fault at t = 0 its start `(first_step − 1)·dt` underflowed: a panic in
/// debug, a start of ~1.8·10¹⁸ s in release.)
#[test]
fn a_fault_span_is_the_configured_interval() {
    for at in [0.0, 1.0] {
        let s = lift_from(at);
        let lifted: Vec<(u64, f64)> = Simulator::ptz(&s)
            .unwrap()
            .filter(|step| step.fault.is_some())
            .map(|step| (step.index, step.t))
            .collect();
        let first = (at / s.dt).round() as u64 + 1;
        let indices: Vec<u64> = lifted.iter().map(|l| l.0).collect();
        assert_eq!(indices, (first..first + 5).collect::<Vec<_>>(), "at {at}");
        let r = run(&s);
        assert_eq!(r.events.len(), 1);
        let e = &r.events[0];
        assert!(
            (e.start - at).abs() < 1e-12 && (e.end - (at + 0.5)).abs() < 1e-12,
            "{e:?}"
        );
        assert_eq!(r.summary.faults.len(), 1);
        assert_eq!(r.summary.faults[0].start_s, e.start);
        assert!(
            lifted
                .iter()
                .all(|&(_, t)| t > e.start && t <= e.end + 1e-12),
            "{lifted:?} vs {e:?}"
        );
        assert_eq!(r.records.len(), 31);
    }
}

/// `at` or `duration` of 10³⁰ s made the fault window's `first + n` overflow inside
/// `validate` (a panic in debug; in release a wrapped window that passed). Both are bounded
/// by the longest run now, and the error names the field and its value.
#[test]
fn huge_fault_times_are_refused_naming_the_field() {
    for (old, new, key) in [
        ("at = 30.0\n", "at = 1e30\n", "faults[0].at"),
        (
            "duration = 2.0\n",
            "duration = 1e30\n",
            "faults[0].duration",
        ),
        ("at = 75.0\n", "at = 1.1e7\n", "faults[1].at"),
    ] {
        let err = parse_err(&edited(old, new));
        assert_eq!(err.key(), Some(key), "{err}");
        assert!(err.to_string().contains("steps of dt"), "{err}");
        let SimError::OutOfRange { value, .. } = err else {
            panic!("expected OutOfRange, got {err:?}")
        };
        assert_eq!(
            value,
            new[new.find('=').unwrap() + 2..]
                .trim()
                .parse::<f64>()
                .unwrap()
        );
    }
    // Within the bound but after this run's end: refused too (it could never happen).
    let err = parse_err(&edited("at = 75.0\n", "at = 9999.0\n"));
    assert_eq!(err.key(), Some("faults[1].at"), "{err}");
    assert!(
        err.to_string().contains("after the run's end at 120 s"),
        "{err}"
    );
}

/// Lift displacements are bounded like the world (10⁶ m): lifts of 10³⁰⁸ m each used to
/// pass and could add up to an infinite true pose.
#[test]
fn huge_lift_displacements_are_refused_naming_the_field() {
    for (old, new, key) in [
        ("dx = 0.3\n", "dx = 1e308\n", "faults[1].dx"),
        ("dy = -0.25\n", "dy = -2e6\n", "faults[1].dy"),
    ] {
        let err = parse_err(&edited(old, new));
        assert_eq!(err.key(), Some(key), "{err}");
    }
    // Within the bound, but it carries the robot 10⁶ m out of the room.
    let err = parse_err(&edited("dx = 0.3\n", "dx = -1e6\n"));
    assert!(matches!(err, SimError::InvalidWorld { .. }), "{err:?}");
    assert!(err.to_string().contains("faults[1] (lift)"), "{err}");
}

/// A random field of x = [−10³⁰⁸, 10³⁰⁸] passed validation and then panicked in uniform
/// sampling (hi − lo = ∞); a room of width 10³⁰⁸ overflowed its wall length to ∞ and
/// looped for `usize::MAX` landmarks. Extents are bounded (10⁶ m) now.
#[test]
fn worlds_with_infinite_or_huge_extents_are_refused() {
    let mut s = Scenario::default_scenario();
    s.world = WorldConfig::Random(vslam_sim::scenario::RandomFieldConfig {
        count: 10,
        x: [-1e308, 1e308],
        y: [-2.0, 6.0],
        z: [0.0, 2.0],
    });
    let err = s.validate().unwrap_err();
    assert_eq!(err.key(), Some("world.x"), "{err}");
    assert!(Simulator::ptz(&s).is_err());

    let text =
        edited("width = 10.0\n", "width = 1e308\n").replace("spacing = 0.5\n", "spacing = 1e303\n");
    let err = parse_err(&text);
    assert_eq!(err.key(), Some("world.width"), "{err}");
    assert!(err.to_string().contains("1000000"), "{err}");
}
