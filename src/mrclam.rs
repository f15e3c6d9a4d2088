//! SLAM on the UTIAS MRCLAM dataset (Leung et al., IJRR 2011) with the planar
//! range–bearing or bearing-only models (two-view triangulation into Euclidean or
//! inverse-depth landmarks, or one-view inverse depth): the wiring of the data set's
//! source (`vslam_datasets::MrclamSource`), one sensor model, the pipeline
//! (`vslam_map::Slam`) and the runner (`vslam_eval::run`). Every setting is a field of
//! [`MrclamOptions`] (serde: a TOML file works), and what is specific to Dataset 6 is
//! named so: [`vslam_datasets::OdometryCorrection::MRCLAM_DATASET6`].
//!
//! The run starts from the ground-truth pose at the first odometry time of the corrected
//! odometry (so no alignment is needed) and is evaluated, every `record_every_s`,
//! wherever ground truth exists.
//!
//! Default noise parameters, chosen from the data (the data README's measured properties,
//! and residuals of the odometry and the measurements against the motion-capture truth,
//! pooled over the five robots; the derivation is in docs/mrclam-notes.md):
//! - bearing σ 0.02 rad (robust σ 0.006–0.018 rad plus a small per-robot bias);
//! - range σ 0.15 m (robust σ 0.05 m at 1–2 m growing to ≈ 0.2 m beyond 4 m; the
//!   optional `range_fraction` models that growth, and is off by default because it did
//!   not help here);
//! - odometry as a noise density at 1 s: σ_v = 0.005 m/s + 10 % of |v| and
//!   σ_ω = 0.015 rad/s + 10 % of |ω| (the 1 s heading residual has an RMS of 0.012 rad
//!   while driving straight and 0.03–0.04 rad while turning at 0.2–0.4 rad/s); its time
//!   stamps delayed by 0.2 s (its turn rates lead the truth by 0.20–0.25 s) and scaled by
//!   0.93 (v) and 0.94 (ω), the middle of the measured true/reported ratios
//!   ([`OdometryCorrection::MRCLAM_DATASET6`]; `OdometryCorrection::NONE` for MRCLAM-format
//!   data without those errors);
//! - a χ² gate at 0.99999: with barcodes the gate only guards against outliers, and the
//!   bearing tails (up to 0.09 rad, 4.5 σ) are real measurements, not misreads;
//! - observability-constrained Jacobians (`vslam_map::Jacobians::ObservabilityConstrained`).
//!   Without them the filter gains heading information that no relative measurement holds
//!   while the robot sees only landmarks it has just mapped after a blind stretch. It then
//!   holds a heading tens of degrees off with a σ of a few degrees and rejects or
//!   under-weights the loop closure that would correct it (robots 4 and 5 lose most);
//! - bearing-only only ([`MrclamOptions::for_model`]): a landmark whose observations fail
//!   the gate 5 times in a row is dropped and mapped again
//!   (`vslam_map::RetireConfig::drop_after_gated`). Landmarks triangulated from a poor pair
//!   of views otherwise stay wrong and are gated thousands of times. Range–bearing
//!   landmarks do not need it (it changes nothing there with known association), and with
//!   nearest-neighbour association it drops good landmarks;
//! - both two-view bearing-only models: up to 16 later sightings of a feature waiting for
//!   parallax are kept, each with a clone of its pose, and applied once the landmark is
//!   initialized (`vslam_map::PastPose::Cloned`). Without that, the sightings
//!   taken while the parallax grows (often tens of them) are thrown away.
//! - the one-view inverse-depth model ([`PlanarModel::BearingInverseDepth`]): a new landmark's
//!   inverse depth starts at ρ₀ = 0.4 ± 0.4 m⁻¹. Its 95 % region, −0.4 to 1.2 m⁻¹, holds
//!   every depth from 0.83 m to infinity; the nearest landmark sighting in the data is at
//!   0.94 m (0.5th percentile 1.14 m, median 3.6 m). This is the recipe of Civera et al.
//!   (a prior that holds infinity and the nearest depth), not a fit:
//!   docs/mrclam-notes.md gives what other priors do. Landmarks are dropped after 5 gated
//!   observations, as for the two-view models.
//! - the two-view inverse-depth model ([`PlanarModel::BearingTwoViewInverseDepth`]):
//!   initialization at 5° of parallax and 3 iterations per update, with the replay and
//!   dropping of the Euclidean two-view model. The inverse depth of a pair of views is
//!   nearly linear in its bearings, so it needs far less parallax than a Euclidean point;
//!   iterating deals with bearings taken while the position σ is as large as the range.
//!   Both were chosen on the five robots; docs/mrclam-notes.md gives the grid around them.
//!
//! The odometry baseline (`ate_odometry_m`) is dead reckoning of the *raw* odometry, as in
//! the data README.

use nalgebra::{Matrix3, SVector, Vector1, Vector2};
use serde::{Deserialize, Serialize};
use vslam_datasets::{DropCounts, MeasurementRow, MrclamRobot, MrclamSource, OdometryCorrection};
use vslam_eval::{RunOptions, RunResult};
use vslam_map::{
    Association, InitConfig, Jacobians, PastPose, Recovery, RetireConfig, Slam, SlamConfig,
    UpdateConfig,
};
use vslam_sensors::{
    BIAS_OMEGA, BearingOnly, CalibratedUnicycle, InverseDepthBearing, InverseModel, RangeBearing,
    SCALE_OMEGA, SCALE_V, TwoViewInverseDepth, Unicycle, UnicycleNoise,
};
use vslam_sim::scenario::CalibrationConfig;

use crate::Error;

/// Which planar sensor model to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanarModel {
    /// Range and bearing; a landmark is initialized from its first sighting.
    #[default]
    RangeBearing,
    /// Bearing only; a landmark is triangulated from two sightings with enough parallax.
    Bearing,
    /// Bearing only over inverse-depth landmarks (x₀, y₀, φ, ρ): a landmark enters the
    /// map at its first sighting with its inverse depth from a prior, and every later
    /// sighting refines it (`vslam_sensors::InverseDepthBearing`).
    BearingInverseDepth,
    /// Bearing only over inverse-depth landmarks anchored at the first of two views with
    /// enough parallax, the depth from where the second view's ray crosses the first
    /// (`vslam_sensors::TwoViewInverseDepth`): delayed two-view initialization, with a
    /// parametrization that stays near-linear at small parallax.
    BearingTwoViewInverseDepth,
}

impl PlanarModel {
    /// The name the CLI and `summary.json` use.
    pub fn name(self) -> &'static str {
        match self {
            PlanarModel::RangeBearing => "range-bearing",
            PlanarModel::Bearing => "bearing",
            PlanarModel::BearingInverseDepth => "bearing-inverse-depth",
            PlanarModel::BearingTwoViewInverseDepth => "bearing-two-view-inverse-depth",
        }
    }
}

/// Options of a MRCLAM run: the sensor model and its noise, the odometry's noise and
/// corrections, what to run and evaluate, and the pipeline's configuration.
///
/// Deserializing (from TOML, JSON, any serde format) starts from the defaults of the
/// `model` it names ([`MrclamOptions::for_model`]; range–bearing's when it names none)
/// and writes every key it has over them: keys it leaves out keep that model's defaults,
/// also inside `slam`. A table whose variant tag (`mode`, `kind`, `method`) differs from
/// the default's replaces it whole.
///
/// ```
/// use vslam::mrclam::{MrclamOptions, PlanarModel};
/// let o: MrclamOptions = toml::from_str(r#"
///     model = "bearing"
///     [slam.retire]
///     drop_after_gated = 0   # never; the bearing-only default is 5
/// "#).unwrap();
/// let mut want = MrclamOptions::for_model(PlanarModel::Bearing);
/// want.slam.retire.drop_after_gated = None;
/// assert_eq!(o, want);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct MrclamOptions {
    /// Sensor model.
    pub model: PlanarModel,
    /// Range σ \[m\].
    pub sigma_range: f64,
    /// The part of the range σ that grows with range (σ_r² = σ_range² + (fraction·r)²).
    pub range_fraction: f64,
    /// Bearing σ \[rad\].
    pub sigma_bearing: f64,
    /// Prior inverse depth of a new one-view inverse-depth landmark \[1/m\].
    pub rho_prior: f64,
    /// Prior σ of that inverse depth \[1/m\].
    pub sigma_rho: f64,
    /// The odometry's noise (a density at `reference_dt`).
    pub odometry_noise: UnicycleNoise,
    /// The corrections applied to the odometry before the pipeline sees it.
    pub odometry: OdometryCorrection,
    /// Only the first `duration_s` seconds, counted from the estimate's start at the first
    /// corrected odometry stamp (absent: the whole run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Shortest interval between evaluated records \[s\].
    pub record_every_s: f64,
    /// The pipeline's configuration.
    pub slam: SlamConfig,
    /// Odometry calibration in the state (absent: none): the robot state carries the
    /// scales s_v, s_ω and the turn-rate bias b_ω of the odometry the pipeline sees
    /// (after `odometry`'s corrections), from this prior and random walk
    /// (`vslam_sensors::CalibratedUnicycle`). With it, `odometry`'s scales can be 1: the
    /// filter learns them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationConfig>,
}

impl Default for MrclamOptions {
    fn default() -> Self {
        Self::for_model(PlanarModel::RangeBearing)
    }
}

impl Serialize for MrclamOptions {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // The derived serialization (`remote = "Self"` makes it an inherent function).
        MrclamOptions::serialize(self, s)
    }
}

impl<'de> Deserialize<'de> for MrclamOptions {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let given = toml::Table::deserialize(d)?;
        let merged = Self::over_defaults(given, None).map_err(D::Error::custom)?;
        // The derived deserialization of the complete table.
        MrclamOptions::deserialize(toml::Value::Table(merged)).map_err(D::Error::custom)
    }
}

impl MrclamOptions {
    /// The defaults for one model (chosen on MRCLAM Dataset 6, see the module docs): the
    /// noise above, [`OdometryCorrection::MRCLAM_DATASET6`], records every 0.1 s, and a
    /// pipeline with a χ² gate at 0.99999, observability-constrained Jacobians, known
    /// association, no fault recovery, a buffer of 64 views kept up to 120 s and 10° of
    /// parallax; for every bearing-only model landmarks dropped after 5 gated steps, for
    /// the two two-view ones 16 replayed views, and for the two-view inverse-depth one 5°
    /// of parallax and 3 linearizations per update.
    pub fn for_model(model: PlanarModel) -> Self {
        let two_view = matches!(
            model,
            PlanarModel::Bearing | PlanarModel::BearingTwoViewInverseDepth
        );
        let bearing_only = two_view || model == PlanarModel::BearingInverseDepth;
        let inverse_two_view = model == PlanarModel::BearingTwoViewInverseDepth;
        Self {
            model,
            sigma_range: 0.15,
            range_fraction: 0.0,
            sigma_bearing: 0.02,
            rho_prior: 0.4,
            sigma_rho: 0.4,
            odometry_noise: UnicycleNoise {
                sigma_v: 0.005,
                sigma_omega: 0.015,
                k_v: 0.1,
                k_omega: 0.1,
                reference_dt: Some(1.0),
            },
            odometry: OdometryCorrection::MRCLAM_DATASET6,
            duration_s: None,
            record_every_s: 0.1,
            slam: SlamConfig {
                gate_probability: 0.99999,
                jacobians: Jacobians::ObservabilityConstrained,
                association: Association::Known,
                recovery: Recovery::Off,
                update: UpdateConfig::block(if inverse_two_view { 3 } else { 1 }),
                max_updates: None,
                retire: RetireConfig {
                    drop_after_gated: bearing_only
                        .then_some(std::num::NonZeroU32::new(5))
                        .flatten(),
                    map_limit: None,
                },
                init: InitConfig {
                    min_parallax_deg: if inverse_two_view { 5.0 } else { 10.0 },
                    past_pose: PastPose::Cloned {
                        replay_views: if two_view { 16 } else { 0 },
                    },
                    buffer: vslam_map::BufferConfig {
                        max_age_s: 120.0,
                        max_entries: 64,
                    },
                },
                threads: 1,
                consensus: None,
                compressed: None,
            },
            calibration: None,
        }
    }

    /// Checks every option before any work: this runner's own (a finite evaluation
    /// interval ≥ 0 and an inverse-depth prior that is finite and > 0, for every model, so
    /// that a bad value never reaches `summary.json` unnoticed), the odometry corrections
    /// and the pipeline's configuration. The error names the option's dotted key.
    ///
    /// # Errors
    /// [`Error::InvalidOption`].
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |name: &str, value, reason| {
            Err(Error::InvalidOption {
                name: name.to_owned(),
                value,
                reason,
            })
        };
        if !(self.record_every_s.is_finite() && self.record_every_s >= 0.0) {
            return bad(
                "record_every_s",
                self.record_every_s,
                "must be finite and ≥ 0",
            );
        }
        for (name, v) in [("rho_prior", self.rho_prior), ("sigma_rho", self.sigma_rho)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be finite and > 0");
            }
        }
        if let Some(d) = self.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return bad("duration_s", d, "must be finite and > 0");
        }
        if let Err(vslam_datasets::DatasetError::InvalidOption {
            name,
            value,
            reason,
        }) = self.odometry.validate()
        {
            return bad(name, value, reason);
        }
        match self.slam.validate() {
            Err(vslam_map::MapError::InvalidConfig {
                name,
                value,
                reason,
            }) => bad(&format!("slam.{name}"), value, reason),
            Err(e) => Err(e.into()),
            Ok(()) => Ok(()),
        }
    }

    /// Options from a TOML text (the fields of this type; `path` names it in errors):
    /// `model` from the text (or `model`, which overrides it), then every key of the text
    /// over that model's defaults ([`MrclamOptions::for_model`]) — keys absent from the
    /// text keep the model's defaults, also inside `[slam]`. A table whose variant tag
    /// (`mode`, `kind`, `method`) differs from the default's replaces it whole.
    ///
    /// # Errors
    /// [`Error::OptionsFile`] naming the line and the unknown key or bad value.
    pub fn from_toml_str(
        text: &str,
        path: &str,
        model: Option<PlanarModel>,
    ) -> Result<Self, Error> {
        let file_error = |line: Option<usize>, message: String| Error::OptionsFile {
            path: path.to_owned(),
            line,
            message,
        };
        let given: toml::Table = toml::from_str(text).map_err(|e: toml::de::Error| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            file_error(line, e.message().trim().to_owned())
        })?;
        let merged = Self::over_defaults(given, model).map_err(|m| file_error(None, m))?;
        MrclamOptions::deserialize(toml::Value::Table(merged)).map_err(|e: toml::de::Error| {
            let message = e.message().trim().to_owned();
            // The merged table has no lines: find the offending key in the file.
            let key = message
                .split('`')
                .nth(1)
                .filter(|_| message.starts_with("unknown field"));
            let line = key.and_then(|k| {
                text.lines().position(|l| {
                    l.trim_start()
                        .strip_prefix(k)
                        .is_some_and(|rest| rest.trim_start().starts_with('='))
                })
            });
            file_error(line.map(|l| l + 1), message)
        })
    }

    /// The table of the options: the defaults of the model `given` names (or `model`,
    /// which overrides it) with every key of `given` written over them.
    fn over_defaults(
        given: toml::Table,
        model: Option<PlanarModel>,
    ) -> Result<toml::Table, String> {
        let model = match (model, given.get("model")) {
            (Some(m), _) => m,
            (None, Some(v)) => v
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| format!("model: {}", e.message().trim()))?,
            (None, None) => PlanarModel::default(),
        };
        let mut base = toml::Table::try_from(Self::for_model(model)).map_err(|e| e.to_string())?;
        merge(&mut base, given);
        base.insert(
            "model".into(),
            toml::Value::try_from(model).map_err(|e| e.to_string())?,
        );
        Ok(base)
    }
}

/// Writes `over` into `base`: tables key by key, everything else replaced; a table whose
/// variant tag differs from `base`'s replaces it whole (its other keys belong to another
/// variant).
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o))
                if !["mode", "kind", "method"]
                    .iter()
                    .any(|tag| o.get(*tag).is_some_and(|t| b.get(*tag) != Some(t))) =>
            {
                merge(b, o)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// What `summary.json` says about the run besides its [`vslam_eval::Summary`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MrclamInfo {
    /// The robot (1–5).
    pub robot: u8,
    /// The model's name.
    pub model: &'static str,
    /// The association's name.
    pub association: &'static str,
    /// What the loader left out: `robot_sightings` are barcodes of the other robots
    /// (subjects 1–5), not landmarks; `unknown_barcodes` are misread barcodes that are in
    /// no row of Barcodes.dat; `before_first_odometry` are sightings with no pose yet;
    /// `superseded_odometry_rows` are odometry rows followed by one with the same time
    /// stamp (0 s interval).
    pub dropped: DropCounts,
    /// Every option of the run.
    pub options: MrclamOptions,
    /// What the filter learned of the odometry (runs with `calibration`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<LearnedOdometry>,
}

/// The odometry calibration a run ended with: each state's estimate and σ (of the
/// odometry after `MrclamOptions::odometry`'s corrections; there is no truth to compare
/// with, only the offline fit of [`OdometryCorrection::MRCLAM_DATASET6`]). The
/// simulation's `LearnedCalibration` adds the simulated truth to these.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LearnedOdometry {
    /// s_v: true forward velocity over reported.
    pub scale_v: Estimate,
    /// s_ω: true turn rate over reported.
    pub scale_omega: Estimate,
    /// b_ω \[rad/s\].
    pub bias_omega: Estimate,
}

/// An estimate and its σ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// The filter's final mean.
    pub estimate: f64,
    /// Its final σ.
    pub sigma: f64,
}

impl LearnedOdometry {
    /// The calibration states of a calibrated unicycle's robot state and covariance.
    pub(crate) fn of(x: &SVector<f64, 6>, p: &nalgebra::SMatrix<f64, 6, 6>) -> Self {
        let value = |i: usize| Estimate {
            estimate: x[i],
            sigma: p[(i, i)].max(0.0).sqrt(),
        };
        Self {
            scale_v: value(SCALE_V),
            scale_omega: value(SCALE_OMEGA),
            bias_omega: value(BIAS_OMEGA),
        }
    }
}

/// What a MRCLAM run produced.
#[derive(Debug, Clone)]
pub struct MrclamRun {
    /// The run (records, map, world, summary).
    pub result: RunResult,
    /// What `summary.json` says besides the summary.
    pub info: MrclamInfo,
}

/// The name of an association method.
pub fn association_name(a: &Association) -> &'static str {
    match a {
        Association::Known => "known",
        Association::NearestNeighbour => "nearest",
        Association::Jcbb { .. } => "jcbb",
    }
}

/// Runs SLAM on one robot's data.
///
/// # Errors
/// [`Error::InvalidOption`] for options out of range, [`Error::Sensor`] and
/// [`Error::Map`] when a model or the pipeline refuses its parameters, [`Error::Dataset`]
/// without ground truth at the first odometry time (raw, or corrected), and
/// [`Error::Eval`] when no step has ground truth.
pub fn run(robot: &MrclamRobot, options: &MrclamOptions) -> Result<MrclamRun, Error> {
    options.validate()?;
    let o = options;
    let (result, calibration) = match o.model {
        PlanarModel::RangeBearing => {
            let sensor = RangeBearing {
                range_fraction: o.range_fraction,
                ..RangeBearing::new(o.sigma_range, o.sigma_bearing)
            };
            drive(robot, o, sensor, |m| Vector2::new(m.range, m.bearing))?
        }
        PlanarModel::Bearing => drive(robot, o, BearingOnly::new(o.sigma_bearing), bearing_of)?,
        PlanarModel::BearingTwoViewInverseDepth => drive(
            robot,
            o,
            TwoViewInverseDepth::new(o.sigma_bearing),
            bearing_of,
        )?,
        PlanarModel::BearingInverseDepth => drive(
            robot,
            o,
            InverseDepthBearing::new(o.sigma_bearing, o.rho_prior, o.sigma_rho),
            bearing_of,
        )?,
    };
    Ok(MrclamRun {
        result,
        info: MrclamInfo {
            robot: robot.robot,
            model: o.model.name(),
            association: association_name(&o.slam.association),
            dropped: robot.dropped,
            options: o.clone(),
            calibration,
        },
    })
}

/// The bearing of a measurement row, for the bearing-only models.
fn bearing_of(m: &MeasurementRow) -> Vector1<f64> {
    Vector1::new(m.bearing)
}

/// Runs the pipeline with `sensor` over the robot's source, and evaluates it; with
/// `calibration`, over the calibrated unicycle, and returns what it learned.
fn drive<O, const Z: usize, const L: usize>(
    robot: &MrclamRobot,
    options: &MrclamOptions,
    sensor: O,
    measure: fn(&MeasurementRow) -> SVector<f64, Z>,
) -> Result<(RunResult, Option<LearnedOdometry>), Error>
where
    O: InverseModel<Z, L, Setting = ()>,
{
    let mut source = MrclamSource::new(robot, &options.odometry, options.duration_s, measure)?;
    let motion = Unicycle::new(options.odometry_noise)?;
    let start = vslam_map::StepSource::start(&source);
    let run_options = RunOptions {
        record_every_s: options.record_every_s,
    };
    match &options.calibration {
        None => {
            let mut slam = Slam::new(
                motion,
                sensor,
                options.slam.clone(),
                start,
                Matrix3::zeros(),
            )?;
            let result = vslam_eval::run(&mut slam, &mut source, &run_options, |_| {})?;
            Ok((result, None))
        }
        Some(c) => {
            let model = CalibratedUnicycle::new(motion, c.walk)?;
            let (x0, p0) = c.prior.start(&start)?;
            let mut slam = Slam::new(model, sensor, options.slam.clone(), x0, p0)?;
            let result = vslam_eval::run(&mut slam, &mut source, &run_options, |_| {})?;
            let learned = LearnedOdometry::of(&slam.robot_state(), &slam.robot_covariance());
            Ok((result, Some(learned)))
        }
    }
}
