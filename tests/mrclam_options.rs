//! MRCLAM run options out of range are refused by name before any work, odd but finite
//! options (a huge odometry delay) never panic, and the start pose follows the delay.

use vslam::Error;
use vslam::mrclam::{MrclamOptions, MrclamRun, PlanarModel, run};
use vslam_datasets::{DatasetError, Mrclam, OdometryCorrection};
use vslam_map::MapError;

/// Robot 1's first 125 s, committed (see testdata/README.md): enough for the checks that
/// need only the start of a run.
fn slice() -> std::path::PathBuf {
    vslam_testdata::fixture("mrclam/MRCLAM_Dataset6_robot1_120s")
}

/// The full MRCLAM Dataset 6 directory, or `None` (after one skip line) when it is absent.
fn dataset6(what: &str) -> Option<std::path::PathBuf> {
    vslam_testdata::shared_data("mrclam/MRCLAM_Dataset6", what)
}

/// The dotted key of the option a run refused. `MrclamOptions::validate` checks every
/// option before any work, the pipeline's under `slam.`; the source's own check
/// (`DatasetError::InvalidOption`) and the pipeline's (`MapError::InvalidConfig`) are
/// accepted too, for options that reach them.
fn refused_option(r: &Result<MrclamRun, Error>) -> Option<String> {
    match r {
        Err(Error::InvalidOption { name, .. }) => Some(name.clone()),
        Err(
            Error::Dataset(DatasetError::InvalidOption { name, .. })
            | Error::Map(MapError::InvalidConfig { name, .. }),
        ) => Some((*name).to_owned()),
        _ => None,
    }
}

#[test]
fn out_of_range_options_are_refused_by_name() {
    // Every case is refused, and the base run would stop after 5 s: the committed slice
    // of robot 1 serves as well as the full data, so this test always runs.
    let robot = Mrclam::load(&slice(), 1).unwrap();
    let base = MrclamOptions {
        duration_s: Some(5.0),
        ..MrclamOptions::for_model(PlanarModel::Bearing)
    };
    assert!(base.validate().is_ok());
    let cases: Vec<(MrclamOptions, &str)> = vec![
        (
            MrclamOptions {
                duration_s: Some(-2.0),
                ..base.clone()
            },
            "duration_s",
        ),
        (
            MrclamOptions {
                duration_s: Some(f64::NAN),
                ..base.clone()
            },
            "duration_s",
        ),
        (
            MrclamOptions {
                odometry: OdometryCorrection {
                    delay_s: f64::INFINITY,
                    ..base.odometry
                },
                ..base.clone()
            },
            "odometry.delay_s",
        ),
        (
            MrclamOptions {
                odometry: OdometryCorrection {
                    scale_v: 0.0,
                    ..base.odometry
                },
                ..base.clone()
            },
            "odometry.scale_v",
        ),
        (
            MrclamOptions {
                odometry: OdometryCorrection {
                    scale_omega: f64::NAN,
                    ..base.odometry
                },
                ..base.clone()
            },
            "odometry.scale_omega",
        ),
        (
            MrclamOptions {
                record_every_s: -1.0,
                ..base.clone()
            },
            "record_every_s",
        ),
        (
            {
                let mut o = base.clone();
                o.slam.init.min_parallax_deg = f64::NAN;
                o
            },
            "slam.init.min_parallax_deg",
        ),
    ];
    for (options, field) in cases {
        let r = run(&robot, &options);
        match refused_option(&r) {
            Some(name) => assert_eq!(name, field),
            None => panic!(
                "{field}: expected an invalid option, got {:?}",
                r.map(|r| r.result.summary.steps)
            ),
        }
    }
    // The models refuse their own parameters (here a zero bearing σ, which would make the
    // measurement covariance singular).
    let zero = MrclamOptions {
        sigma_bearing: 0.0,
        ..base.clone()
    };
    assert!(matches!(
        run(&robot, &zero),
        Err(Error::Map(_) | Error::Sensor(_))
    ));
    // The inverse-depth prior is checked for every model (so that a bad value never
    // reaches summary.json), and again by the model itself.
    for model in [PlanarModel::BearingInverseDepth, PlanarModel::RangeBearing] {
        for (rho_prior, sigma_rho, field) in [(0.0, 0.4, "rho_prior"), (0.4, f64::NAN, "sigma_rho")]
        {
            let bad = MrclamOptions {
                rho_prior,
                sigma_rho,
                duration_s: Some(5.0),
                ..MrclamOptions::for_model(model)
            };
            match run(&robot, &bad) {
                Err(Error::InvalidOption { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {:?}", other.map(|r| r.result.summary.steps)),
            }
        }
    }
    let sensor = vslam_sensors::InverseDepthBearing::new(0.02, -1.0, 0.4);
    let e = vslam_sensors::ObservationModel::validate(&sensor).unwrap_err();
    assert!(e.to_string().contains("rho_prior"), "{e}");
}

/// Odometry delayed back (a negative delay) so that every step ends before the first raw
/// odometry time, while ground truth (which starts 12 s earlier) still covers them: the
/// raw dead-reckoning baseline then has no sample yet and stays at its start pose (this
/// indexed an empty list before). Delayed back past the start of ground truth, there is
/// no true pose to start from, and the run says so.
#[test]
fn a_delay_past_the_whole_run_keeps_the_baseline_at_the_start() {
    let Some(data) =
        dataset6("mrclam_options::a_delay_past_the_whole_run_keeps_the_baseline_at_the_start")
    else {
        return;
    };
    let robot = Mrclam::load(&data, 1).unwrap();
    let t0 = robot.first_odometry_time().unwrap();
    // A 1 ms run: no sighting falls in it, so every step is a shifted odometry row.
    let options = MrclamOptions {
        odometry: OdometryCorrection {
            delay_s: -5.0,
            ..OdometryCorrection::MRCLAM_DATASET6
        },
        duration_s: Some(1e-3),
        ..MrclamOptions::default()
    };
    let start = robot.start_pose().unwrap();
    let r = run(&robot, &options).unwrap().result;
    assert!(!r.records.is_empty());
    assert!(
        r.records
            .iter()
            .all(|rec| rec.odometry == start && rec.t < t0)
    );
    let t_last = robot.odometry.last().unwrap().t;
    let before_truth = MrclamOptions {
        odometry: OdometryCorrection {
            delay_s: -(t_last - t0) - 2.0,
            ..options.odometry
        },
        ..options
    };
    assert!(matches!(
        run(&robot, &before_truth),
        Err(Error::Dataset(DatasetError::NoStartPose))
    ));
}

/// The estimate starts from the true pose at the first odometry time of the odometry it
/// runs on, which the delay shifts: its first record (at the first stamp + delay) is the
/// truth there. Robot 2 starts turning at 0.4 rad/s, so starting from the pose at the raw
/// first stamp would leave the estimate 0.06 rad off before any motion.
#[test]
fn the_estimate_starts_at_the_truth_of_the_delayed_first_odometry_time() {
    let Some(data) = dataset6(
        "mrclam_options::the_estimate_starts_at_the_truth_of_the_delayed_first_odometry_time",
    ) else {
        return;
    };
    let robot = Mrclam::load(&data, 2).unwrap();
    let first = robot.first_odometry_time().unwrap();
    for delay in [0.0, 0.2, 0.35] {
        let options = MrclamOptions {
            odometry: OdometryCorrection {
                delay_s: delay,
                ..OdometryCorrection::MRCLAM_DATASET6
            },
            duration_s: Some(3.0),
            ..MrclamOptions::default()
        };
        let r = run(&robot, &options).unwrap().result;
        let rec = &r.records[0];
        assert!(
            (rec.t - (first + delay)).abs() < 1e-9,
            "delay {delay}: t {}",
            rec.t
        );
        let (e, t) = (rec.estimate, rec.truth);
        assert!(
            (e.x - t.x).abs() < 1e-9
                && (e.y - t.y).abs() < 1e-9
                && (e.theta - t.theta).abs() < 1e-9,
            "delay {delay}: estimate {e:?} vs truth {t:?}"
        );
    }
}

const MODELS: [PlanarModel; 4] = [
    PlanarModel::RangeBearing,
    PlanarModel::Bearing,
    PlanarModel::BearingInverseDepth,
    PlanarModel::BearingTwoViewInverseDepth,
];

#[test]
fn deserializing_starts_from_the_named_models_defaults() {
    for model in MODELS {
        let want = MrclamOptions::for_model(model);
        // Only the model named: exactly its defaults, from TOML, JSON and the file reader.
        let text = format!("model = \"{}\"", model.name());
        let from_toml: MrclamOptions = toml::from_str(&text).unwrap();
        assert_eq!(from_toml, want, "{}", model.name());
        let json = format!("{{\"model\": \"{}\"}}", model.name());
        let from_json: MrclamOptions = serde_json::from_str(&json).unwrap();
        assert_eq!(from_json, want, "{}", model.name());
        let from_file = MrclamOptions::from_toml_str(&text, "o.toml", None).unwrap();
        assert_eq!(from_file, want, "{}", model.name());
        // The flag's model overrides the file's.
        let other = MrclamOptions::from_toml_str("model = \"bearing\"", "o.toml", Some(model));
        assert_eq!(other.unwrap(), want, "{}", model.name());
        // A full serialization reads back as itself.
        let back: MrclamOptions = toml::from_str(&toml::to_string(&want).unwrap()).unwrap();
        assert_eq!(back, want, "{}", model.name());
    }
    // No model named: range–bearing's defaults.
    let empty: MrclamOptions = toml::from_str("").unwrap();
    assert_eq!(empty, MrclamOptions::for_model(PlanarModel::RangeBearing));
}

#[test]
fn a_file_changes_only_the_keys_it_names() {
    let text = "model = \"bearing\"\nsigma_bearing = 0.03\n[slam.retire]\ndrop_after_gated = 0\n";
    let o = MrclamOptions::from_toml_str(text, "o.toml", None).unwrap();
    let mut want = MrclamOptions::for_model(PlanarModel::Bearing);
    assert_eq!(
        want.slam.retire.drop_after_gated.map(|n| n.get()),
        Some(5),
        "the default this test switches off"
    );
    want.sigma_bearing = 0.03;
    want.slam.retire.drop_after_gated = None; // 0 means never
    assert_eq!(o, want);
}

#[test]
fn an_unknown_or_mistyped_key_is_refused_with_its_line() {
    let unknown =
        MrclamOptions::from_toml_str("model = \"bearing\"\nsigma_bearng = 0.03\n", "o.toml", None);
    match unknown {
        Err(Error::OptionsFile {
            path,
            line,
            message,
        }) => {
            assert_eq!(path, "o.toml");
            assert_eq!(line, Some(2), "{message}");
            assert!(message.contains("sigma_bearng"), "{message}");
        }
        other => panic!("expected an options-file error, got {other:?}"),
    }
    let bad_model = MrclamOptions::from_toml_str("model = \"sonar\"\n", "o.toml", None);
    match bad_model {
        Err(Error::OptionsFile { message, .. }) => assert!(message.contains("sonar"), "{message}"),
        other => panic!("expected an options-file error, got {other:?}"),
    }
    let json: Result<MrclamOptions, _> = serde_json::from_str("{\"sigma_bearing\": \"wide\"}");
    assert!(json.is_err());
}
