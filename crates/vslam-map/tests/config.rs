//! The pipeline's configuration as a file: `SlamConfig` round-trips through TOML and JSON,
//! every key is optional, unknown keys and keys of another variant are refused, and
//! `validate` names the dotted key of each value it refuses.

use std::num::{NonZeroU32, NonZeroUsize};

use nalgebra::Matrix3;
use vslam_geometry::Pose2;
use vslam_map::{
    Association, BufferConfig, ConsensusConfig, FaultRecovery, InitConfig, Jacobians, MapError,
    MapLimit, NisAlarm, PastPose, Recovery, RemovalRule, RetireConfig, Slam, SlamConfig,
    UpdateConfig,
};
use vslam_sensors::{BearingOnly, Unicycle};

/// A configuration with every field away from its default.
fn everything_changed() -> SlamConfig {
    SlamConfig {
        gate_probability: 0.95,
        jacobians: Jacobians::ObservabilityConstrained,
        association: Association::Jcbb {
            max_nodes: NonZeroUsize::new(77).unwrap(),
        },
        recovery: Recovery::InflatePose(FaultRecovery {
            min_observations: 5,
            min_times_seen: 4,
            gated_fraction: 0.75,
            sigma_xy: 0.25,
            sigma_theta: 0.125,
            relocalize: false,
            min_inlier_fraction: 0.75,
            linearize_beyond: 2.0,
            hold_s: 1.5,
            calibration_hold_s: 0.5,
            nis_alarm: Some(NisAlarm {
                steps: 3,
                probability: 0.99,
            }),
        }),
        update: UpdateConfig::Block {
            iterations: NonZeroUsize::new(5).unwrap(),
            joseph: true,
        },
        max_updates: NonZeroUsize::new(12),
        retire: RetireConfig {
            drop_after_gated: NonZeroU32::new(3),
            map_limit: Some(MapLimit {
                max_landmarks: NonZeroUsize::new(40).unwrap(),
                rule: RemovalRule::LeastInformative,
            }),
        },
        init: InitConfig {
            min_parallax_deg: 4.5,
            past_pose: PastPose::Cloned { replay_views: 16 },
            buffer: BufferConfig {
                max_age_s: 12.5,
                max_entries: 7,
            },
        },
        threads: 2,
        consensus: Some(ConsensusConfig {
            min_matches: 7,
            max_hypotheses: 30,
            inlier_probability: 0.95,
        }),
        // (With the observability-constrained Jacobians it is refused: see `variants`.)
        compressed: None,
    }
}

/// Configurations that between them take every variant of every enum.
fn variants() -> Vec<SlamConfig> {
    let base = everything_changed();
    vec![
        SlamConfig::default(),
        base.clone(),
        SlamConfig {
            jacobians: Jacobians::Standard,
            compressed: Some(vslam_map::CompressedConfig {
                radius_m: 7.5,
                leave_m: 0.5,
            }),
            ..base.clone()
        },
        SlamConfig {
            association: Association::NearestNeighbour,
            recovery: Recovery::Off,
            update: UpdateConfig::Sequential { joseph: true },
            init: InitConfig {
                past_pose: PastPose::Seed,
                ..base.init
            },
            ..base.clone()
        },
        SlamConfig {
            association: Association::Known,
            update: UpdateConfig::Sequential { joseph: false },
            retire: RetireConfig {
                drop_after_gated: None,
                map_limit: Some(MapLimit {
                    max_landmarks: NonZeroUsize::MIN,
                    rule: RemovalRule::LeastRecentlySeen,
                }),
            },
            init: InitConfig {
                past_pose: PastPose::Cloned { replay_views: 0 },
                buffer: BufferConfig {
                    max_age_s: f64::INFINITY,
                    max_entries: 1,
                },
                ..base.init
            },
            ..base
        },
    ]
}

#[test]
fn slam_config_round_trips_through_toml() {
    for config in variants() {
        let text = toml::to_string(&config).unwrap();
        let back: SlamConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, config, "{text}");
        back.validate().unwrap();
    }
}

#[test]
fn slam_config_round_trips_through_json() {
    for config in variants() {
        // JSON has no infinity: the never-expiring buffer is a TOML-only value.
        if config.init.buffer.max_age_s.is_infinite() {
            continue;
        }
        let text = serde_json::to_string(&config).unwrap();
        let back: SlamConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back, config, "{text}");
        let pretty = serde_json::to_string_pretty(&config).unwrap();
        assert_eq!(serde_json::from_str::<SlamConfig>(&pretty).unwrap(), config);
    }
}

#[test]
fn every_key_is_optional() {
    assert_eq!(
        toml::from_str::<SlamConfig>("").unwrap(),
        SlamConfig::default()
    );
    assert_eq!(
        serde_json::from_str::<SlamConfig>("{}").unwrap(),
        SlamConfig::default()
    );
    // Within a table too: the rest of it keeps its defaults.
    let config: SlamConfig = toml::from_str("[init]\nmin_parallax_deg = 7.0").unwrap();
    assert_eq!(config.init.min_parallax_deg, 7.0);
    assert_eq!(config.init.buffer, BufferConfig::default());
    assert_eq!(config.init.past_pose, PastPose::default());
    let config: SlamConfig =
        toml::from_str("[recovery]\nkind = \"inflate_pose\"\nsigma_xy = 0.1").unwrap();
    assert_eq!(
        config.recovery,
        Recovery::InflatePose(FaultRecovery {
            sigma_xy: 0.1,
            ..FaultRecovery::default()
        })
    );
    let config: SlamConfig = toml::from_str("[association]\nmethod = \"jcbb\"").unwrap();
    assert_eq!(config.association, Association::jcbb());
    let config: SlamConfig = toml::from_str("[update]\nmode = \"block\"").unwrap();
    assert_eq!(config.update, UpdateConfig::block(1));
    // The consensus test is off without its table, on with its defaults with an empty one.
    assert_eq!(SlamConfig::default().consensus, None);
    let config: SlamConfig = toml::from_str("[consensus]\nmin_matches = 9").unwrap();
    assert_eq!(
        config.consensus,
        Some(ConsensusConfig {
            min_matches: 9,
            ..ConsensusConfig::default()
        })
    );
}

/// Misspelt keys, keys in the wrong table and the names of the old flat configuration
/// (`min_parallax_rad`, `iterations`, `fault_recovery`, …) are all errors, not ignored.
#[test]
fn unknown_keys_are_refused() {
    let texts = [
        "gate_probabilty = 0.9",
        "observability_constrained = true",
        "iterations = 3",
        "joseph = true",
        "init_form = \"seed\"",
        "replay_views = 3",
        "min_parallax_rad = 0.1",
        "drop_after_gated = 2",
        "[map_limit]\nmax_landmarks = 5",
        "[buffer]\nmax_entries = 5",
        "[fault_recovery]\nsigma_xy = 0.1",
        "[jcbb]\nmax_nodes = 10",
        "[init]\nmin_parallax_rad = 0.1",
        "[init]\nreplay_views = 4",
        "[init]\npast_pose = { kind = \"cloned\", replay = 2 }",
        "[init.buffer]\nmax_age = 3.0",
        "[update]\nmode = \"block\"\niteration = 3",
        "[update]\nmode = \"iterated\"",
        "[update]\niterations = 3",
        "[association]\nmethod = \"jcbb\"\nmax_node = 5",
        "[association]\nmethod = \"nearest\"",
        "[recovery]\nkind = \"inflate_pose\"\nsigma = 1.0",
        "[recovery]\nkind = \"inflate\"",
        "[retire]\ndrop_after = 2",
        "[retire.map_limit]\nmax_landmarks = 5\nrules = \"least_informative\"",
        "[retire.map_limit]\nmax_landmarks = 5\nrule = \"most_recent\"",
        "jacobians = \"oc\"",
    ];
    let accepted: Vec<&str> = texts
        .iter()
        .copied()
        .filter(|t| toml::from_str::<SlamConfig>(t).is_ok())
        .collect();
    assert!(accepted.is_empty(), "accepted: {accepted:#?}");
    // JSON likewise.
    for text in [
        r#"{"gate_probabilty": 0.9}"#,
        r#"{"init": {"min_parallax_rad": 0.1}}"#,
        r#"{"update": {"mode": "block", "iteration": 3}}"#,
    ] {
        assert!(serde_json::from_str::<SlamConfig>(text).is_err(), "{text}");
    }
}

/// A key that belongs to another variant of the same table is refused: a JCBB node limit
/// with another association, recovery settings with the recovery off, replayed views
/// with the seed form (see also `replay_needs_the_cloned_form` in tests/pipeline.rs).
#[test]
fn keys_of_another_variant_are_refused() {
    let texts = [
        "[association]\nmethod = \"known\"\nmax_nodes = 5",
        "[association]\nmethod = \"nearest_neighbour\"\nmax_nodes = 5",
        "[recovery]\nkind = \"off\"\nsigma_xy = 0.1",
        "[init]\npast_pose = { kind = \"seed\", replay_views = 4 }",
        "[init]\npast_pose = { kind = \"seed\", replay_views = 0 }",
    ];
    let accepted: Vec<&str> = texts
        .iter()
        .copied()
        .filter(|t| toml::from_str::<SlamConfig>(t).is_ok())
        .collect();
    let jsons = [
        r#"{"association": {"method": "known", "max_nodes": 5}}"#,
        r#"{"recovery": {"kind": "off", "sigma_xy": 0.1}}"#,
        r#"{"init": {"past_pose": {"kind": "seed", "replay_views": 4}}}"#,
    ];
    let accepted_json: Vec<&str> = jsons
        .iter()
        .copied()
        .filter(|t| serde_json::from_str::<SlamConfig>(t).is_ok())
        .collect();
    assert!(
        accepted.is_empty() && accepted_json.is_empty(),
        "accepted: {accepted:#?} {accepted_json:#?}"
    );
    // The same keys with their own variant are fine.
    for text in [
        "[association]\nmethod = \"jcbb\"\nmax_nodes = 5",
        "[recovery]\nkind = \"inflate_pose\"\nsigma_xy = 0.1",
        "[init]\npast_pose = { kind = \"cloned\", replay_views = 4 }",
    ] {
        toml::from_str::<SlamConfig>(text).unwrap();
    }
}

#[test]
fn iterations_cannot_be_written_for_a_sequential_update() {
    let err = toml::from_str::<SlamConfig>("[update]\nmode = \"sequential\"\niterations = 3")
        .unwrap_err()
        .to_string();
    assert!(err.contains("iterations"), "{err}");
    assert!(
        serde_json::from_str::<SlamConfig>(
            r#"{"update": {"mode": "sequential", "iterations": 3}}"#
        )
        .is_err()
    );
    // The sequential update takes the Joseph form, the block update both.
    let config: SlamConfig =
        toml::from_str("[update]\nmode = \"sequential\"\njoseph = true").unwrap();
    assert_eq!(config.update, UpdateConfig::Sequential { joseph: true });
    assert_eq!(config.update.iterations(), 1);
    assert!(config.update.joseph());
    let config: SlamConfig =
        toml::from_str("[update]\nmode = \"block\"\niterations = 3\njoseph = true").unwrap();
    assert_eq!(config.update.iterations(), 3);
    assert!(config.update.joseph());
    // Zero linearizations cannot be written either.
    assert!(toml::from_str::<SlamConfig>("[update]\nmode = \"block\"\niterations = 0").is_err());
}

/// A bad value: how to set it on a configuration, and how to write it in TOML.
struct Bad {
    key: &'static str,
    value: f64,
    toml_value: &'static str,
    set: fn(&mut SlamConfig, f64),
}

fn recovery_mut(c: &mut SlamConfig) -> &mut FaultRecovery {
    if c.recovery == Recovery::Off {
        c.recovery = Recovery::InflatePose(FaultRecovery::default());
    }
    match &mut c.recovery {
        Recovery::InflatePose(f) => f,
        Recovery::Off => unreachable!(),
    }
}

fn consensus_mut(c: &mut SlamConfig) -> &mut ConsensusConfig {
    c.consensus.get_or_insert_with(ConsensusConfig::default)
}

fn bad_values() -> Vec<Bad> {
    let gate = |c: &mut SlamConfig, v| c.gate_probability = v;
    let parallax = |c: &mut SlamConfig, v| c.init.min_parallax_deg = v;
    let fraction = |c: &mut SlamConfig, v| recovery_mut(c).gated_fraction = v;
    let sigma_xy = |c: &mut SlamConfig, v| recovery_mut(c).sigma_xy = v;
    let sigma_theta = |c: &mut SlamConfig, v| recovery_mut(c).sigma_theta = v;
    let inliers = |c: &mut SlamConfig, v| recovery_mut(c).min_inlier_fraction = v;
    let beyond = |c: &mut SlamConfig, v| recovery_mut(c).linearize_beyond = v;
    let max_age = |c: &mut SlamConfig, v| c.init.buffer.max_age_s = v;
    let max_entries = |c: &mut SlamConfig, v: f64| c.init.buffer.max_entries = v as usize;
    let threads = |c: &mut SlamConfig, v: f64| c.threads = v as usize;
    let min_matches = |c: &mut SlamConfig, v: f64| consensus_mut(c).min_matches = v as usize;
    let hypotheses = |c: &mut SlamConfig, v: f64| consensus_mut(c).max_hypotheses = v as usize;
    let inlier = |c: &mut SlamConfig, v: f64| consensus_mut(c).inlier_probability = v;
    let bad = |key, value, toml_value, set| Bad {
        key,
        value,
        toml_value,
        set,
    };
    vec![
        bad("gate_probability", 0.0, "0.0", gate),
        bad("threads", 1025.0, "1025", threads),
        bad("gate_probability", 1.0, "1.0", gate),
        bad("gate_probability", f64::NAN, "nan", gate),
        bad("init.min_parallax_deg", -1.0, "-1.0", parallax),
        bad("init.min_parallax_deg", 180.0, "180.0", parallax),
        bad("init.min_parallax_deg", f64::NAN, "nan", parallax),
        bad("recovery.gated_fraction", 0.0, "0.0", fraction),
        bad("recovery.gated_fraction", 1.5, "1.5", fraction),
        bad("recovery.sigma_xy", f64::NAN, "nan", sigma_xy),
        bad("recovery.sigma_xy", -1.0, "-1.0", sigma_xy),
        bad("recovery.sigma_theta", f64::INFINITY, "inf", sigma_theta),
        bad("recovery.min_inlier_fraction", 0.0, "0.0", inliers),
        bad("recovery.min_inlier_fraction", f64::NAN, "nan", inliers),
        bad("recovery.linearize_beyond", -1.0, "-1.0", beyond),
        bad("init.buffer.max_age_s", 0.0, "0.0", max_age),
        bad("init.buffer.max_age_s", f64::NAN, "nan", max_age),
        bad("init.buffer.max_entries", 0.0, "0", max_entries),
        bad("consensus.min_matches", 2.0, "2", min_matches),
        bad("consensus.max_hypotheses", 0.0, "0", hypotheses),
        bad("consensus.inlier_probability", 1.0, "1.0", inlier),
        bad("consensus.inlier_probability", f64::NAN, "nan", inlier),
    ]
}

/// The key and value of a refusal.
fn refusal(result: Result<(), MapError>) -> Option<(&'static str, f64)> {
    match result {
        Err(MapError::InvalidConfig { name, value, .. }) => Some((name, value)),
        Err(e) => panic!("unexpected error {e}"),
        Ok(()) => None,
    }
}

fn same(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// Each bad value is refused by `validate` and by `Slam::new` under its dotted key, and
/// that key is the value's path in the TOML file: written there, it is refused the same
/// way.
#[test]
fn validate_names_the_dotted_key_of_each_bad_value() {
    SlamConfig::default().validate().unwrap();
    for bad in bad_values() {
        let mut config = SlamConfig::default();
        (bad.set)(&mut config, bad.value);
        let (name, value) = refusal(config.validate())
            .unwrap_or_else(|| panic!("{} = {} accepted", bad.key, bad.value));
        assert_eq!(name, bad.key);
        assert!(same(value, bad.value), "{name}: {value} vs {}", bad.value);
        let built = Slam::new(
            Unicycle::default(),
            BearingOnly::new(0.01),
            config,
            Pose2::identity(),
            Matrix3::zeros(),
        )
        .map(|_| ());
        assert_eq!(refusal(built).map(|r| r.0), Some(bad.key));
        // The same value written at its dotted key in a file.
        let (table, key) = match bad.key.rsplit_once('.') {
            Some((table, key)) => (Some(table), key),
            None => (None, bad.key),
        };
        let mut text = String::new();
        if let Some(table) = table {
            text += &format!("[{table}]\n");
            if table == "recovery" {
                text += "kind = \"inflate_pose\"\n";
            }
        }
        text += &format!("{key} = {}\n", bad.toml_value);
        let from_file: SlamConfig = toml::from_str(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
        let (name, value) = refusal(from_file.validate()).expect("refused");
        assert_eq!(name, bad.key, "{text}");
        assert!(same(value, bad.value));
    }
}

/// The ends of each range that are valid are accepted.
#[test]
fn validate_accepts_the_edges_of_each_range() {
    let mut config = SlamConfig {
        gate_probability: 1e-9,
        init: InitConfig {
            min_parallax_deg: 0.0,
            buffer: BufferConfig {
                max_age_s: f64::INFINITY,
                max_entries: 1,
            },
            ..InitConfig::default()
        },
        recovery: Recovery::InflatePose(FaultRecovery {
            gated_fraction: 1.0,
            sigma_xy: 0.0,
            sigma_theta: 0.0,
            ..FaultRecovery::default()
        }),
        ..SlamConfig::default()
    };
    config.validate().unwrap();
    config.threads = vslam_map::MAX_THREADS;
    config.validate().unwrap();
    config.threads = 0;
    config.validate().unwrap();
    config.init.min_parallax_deg = 179.9;
    config.gate_probability = 1.0 - 1e-9;
    config.validate().unwrap();
    // With the recovery off there is nothing of it to check.
    config.recovery = Recovery::Off;
    config.validate().unwrap();
}
