//! The `[slam.recovery]` table: recovery from odometry failures (slips, lifts) — what
//! triggers it, how much the pose is inflated, how long a fault stays open — and its
//! validation. The stage that applies it is `stages::recover`.

use serde::{Deserialize, Serialize};

use super::invalid;
use crate::MapError;

/// Recovery from odometry failures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", from = "RawRecovery")]
pub enum Recovery {
    /// No recovery: after a lift the gate may reject every observation for good.
    Off,
    /// Inflate the pose covariance when most observations of established landmarks fail
    /// the gate (or the [`NisAlarm`] fires), and associate again.
    InflatePose(FaultRecovery),
}

/// What [`Recovery`] is read from (see `RawAssociation` in the parent module).
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum RawRecovery {
    Off {},
    InflatePose {
        #[serde(default = "default_min_observations")]
        min_observations: usize,
        #[serde(default = "default_min_times_seen")]
        min_times_seen: u64,
        #[serde(default = "default_gated_fraction")]
        gated_fraction: f64,
        #[serde(default = "default_sigma_xy")]
        sigma_xy: f64,
        #[serde(default = "default_sigma_theta")]
        sigma_theta: f64,
        #[serde(default = "default_relocalize")]
        relocalize: bool,
        #[serde(default = "default_min_inlier_fraction")]
        min_inlier_fraction: f64,
        #[serde(default = "default_linearize_beyond")]
        linearize_beyond: f64,
        #[serde(default = "default_hold_s")]
        hold_s: f64,
        #[serde(default = "default_calibration_hold_s")]
        calibration_hold_s: f64,
        #[serde(default)]
        nis_alarm: Option<NisAlarm>,
    },
}

fn default_min_observations() -> usize {
    FaultRecovery::default().min_observations
}
fn default_min_times_seen() -> u64 {
    FaultRecovery::default().min_times_seen
}
fn default_gated_fraction() -> f64 {
    FaultRecovery::default().gated_fraction
}
fn default_sigma_xy() -> f64 {
    FaultRecovery::default().sigma_xy
}
fn default_sigma_theta() -> f64 {
    FaultRecovery::default().sigma_theta
}
fn default_relocalize() -> bool {
    FaultRecovery::default().relocalize
}
fn default_min_inlier_fraction() -> f64 {
    FaultRecovery::default().min_inlier_fraction
}
fn default_linearize_beyond() -> f64 {
    FaultRecovery::default().linearize_beyond
}
fn default_hold_s() -> f64 {
    FaultRecovery::default().hold_s
}
fn default_calibration_hold_s() -> f64 {
    FaultRecovery::default().calibration_hold_s
}

impl From<RawRecovery> for Recovery {
    fn from(raw: RawRecovery) -> Self {
        match raw {
            RawRecovery::Off {} => Recovery::Off,
            RawRecovery::InflatePose {
                min_observations,
                min_times_seen,
                gated_fraction,
                sigma_xy,
                sigma_theta,
                relocalize,
                min_inlier_fraction,
                linearize_beyond,
                hold_s,
                calibration_hold_s,
                nis_alarm,
            } => Recovery::InflatePose(FaultRecovery {
                min_observations,
                min_times_seen,
                gated_fraction,
                sigma_xy,
                sigma_theta,
                relocalize,
                min_inlier_fraction,
                linearize_beyond,
                hold_s,
                calibration_hold_s,
                nis_alarm,
            }),
        }
    }
}

impl Recovery {
    /// The recovery's settings, if it is on.
    pub fn settings(&self) -> Option<&FaultRecovery> {
        match self {
            Recovery::Off => None,
            Recovery::InflatePose(f) => Some(f),
        }
    }
}

/// Recovery from odometry failures: when most observations of mapped landmarks in a step
/// fail the gate, the odometry (not the map) is the likely culprit — the wheels slipped or
/// the robot was lifted. The robot pose's covariance is then inflated, which lets the
/// sensor pull the pose back, and the step's association is redone. In a sparse world a
/// step may hold fewer than `min_observations` established landmarks: consecutive steps in
/// which every one of them fails the gate add up, and reaching `min_observations` together
/// triggers the recovery too. With `nis_alarm`, so does a joint NIS of the step's matched
/// observations beyond its χ² quantile ([`NisAlarm`]).
///
/// A fault stays open after the step that triggered it, until a step has at least
/// `min_observations` observations of established landmarks and does not trigger it, or
/// `hold_s` after its last inflation. While it is open, a step with too few observations
/// to decide, some of them gated, inflates again (the robot may still be carried, unseen),
/// and no landmark is initialized (the unmatched observations are not used: a landmark
/// triangulated from a pose the fault makes suspect would anchor the map to the error).
/// Without it a lift along a corridor seen by two landmarks at a time went on unnoticed
/// once fewer than `min_observations` were in view, and the landmarks mapped next held
/// the error (20 seeds of the `corridor` family: worst estimate/odometry ATE 4.0 → 0.17).
///
/// With `relocalize`, the pose alone is first fitted to the step's observations of
/// established landmarks (their means held fixed, each residual weighted by its noise plus
/// its landmark's covariance; Levenberg–Marquardt from the predicted pose, then the
/// observations outside the gate at the fit are dropped and the fit redone). If the fit
/// explains at least `min_inlier_fraction` of them (and at least `min_observations`), let
/// δ be the fitted pose minus the predicted one:
/// - if δ is within `linearize_beyond` σ of the fixed inflation
///   (δᵀ(P_pose + diag(σ_xy², σ_xy², σ_θ²))⁻¹δ ≤ `linearize_beyond`²), the fixed
///   inflation is used and the filter linearizes at its prediction as usual — a slip's
///   few centimetres; moving the linearization point there (or iterating the update)
///   made the default scenario's slip recover in up to 25 s instead of ≤ 0.3 s over
///   seeds 0–9;
/// - otherwise the fault is sized from the data: the inflation is
///   diag(σ_xy², σ_xy², σ_θ²) + δδᵀ (the displacement a one-σ event of the fault noise),
///   and the step's observations are associated and applied linearized at the fitted
///   pose (the iterated EKF's innovations about the prior), not metres away at the
///   prediction. Over seeds 0–9 of the default scenario with a 3 m instantaneous lift
///   this recovered within 0.6 s with the error ≤ 1.4 × 2σ per axis throughout; the fixed
///   inflation alone took up to 33 s with errors up to 29 × 2σ, and δδᵀ without moving
///   the linearization point recovered within 3.3 s but with errors up to 29 × 2σ.
///
/// Otherwise (no fit, or `relocalize` off) the inflation is the fixed
/// diag(σ_xy², σ_xy², σ_θ²), and a later step that still fails the gate inflates again.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultRecovery {
    /// At least this many observations of established landmarks must be in the step.
    pub min_observations: usize,
    /// Only landmarks that have updated the filter at least this often count: young
    /// landmarks may be the wrong ones, and inflating the pose against them would let a
    /// few bad initializations drag the robot.
    pub min_times_seen: u64,
    /// Fraction of them failing the gate that triggers the recovery, in (0, 1].
    pub gated_fraction: f64,
    /// Position inflation σ \[m\].
    pub sigma_xy: f64,
    /// Heading inflation σ \[rad\].
    pub sigma_theta: f64,
    /// Relocalize the pose on the step's observations and size the inflation from the
    /// implied displacement (see above); `false` inflates by the fixed σ's only.
    pub relocalize: bool,
    /// Fraction of the step's observations of established landmarks that the relocalized
    /// pose must explain (NIS within the gate, landmark covariance included), in (0, 1].
    /// The default 0.5 mirrors `gated_fraction`'s "at least half"; it was not tuned.
    pub min_inlier_fraction: f64,
    /// The Mahalanobis distance of the relocalized displacement under the fixed inflation
    /// beyond which the inflation is sized from it and the observations are linearized at
    /// the fitted pose (≥ 0; see above). The default 1 (δ outside the fixed inflation's
    /// one-σ ellipsoid) was chosen on the default scenario, between its slip's
    /// displacements (≤ 0.25) and a 2 m lift's (≈ 4); values in between were not tried.
    pub linearize_beyond: f64,
    /// How long a fault stays open after its last inflation without the evidence that
    /// closes it \[s\] (≥ 0; see above). The default 3 s (a lift or a slip of a few
    /// seconds) was not tuned.
    pub hold_s: f64,
    /// How long after each suspected fault the motion model's odometry parameters
    /// ([`MotionModel::odometry_parameters`](vslam_sensors::MotionModel::odometry_parameters):
    /// scale factors, a bias) are held \[s\] (≥ 0; 0 never holds them). While held, the
    /// prediction does not couple them to the pose, and the updates leave their means and
    /// covariance unchanged while updating everything else as usual (the Schmidt–Kalman
    /// update, [`vslam_ekf::Held`]): a slip's or a lift's readings say nothing about the
    /// wheels' scale, but a filter that learns the scale takes a slip that the camera
    /// corrects for a scale error. Default room, odometry scale errors 5 % (v) and 3 % (ω),
    /// the slip and the lift, seeds 0–19: s_v within 2σ of the truth in 12 → 15 of 20 runs
    /// (encoder-like noise) and 5 → 14 (the default noise), the median ATE ratio to the
    /// odometry 0.079 → 0.051 and 0.164 → 0.100. The default 3 s is `hold_s`'s, not tuned.
    /// Nothing changes for a model without odometry parameters.
    pub calibration_hold_s: f64,
    /// A test of the innovations that triggers the recovery too (absent: off): see
    /// [`NisAlarm`].
    pub nis_alarm: Option<NisAlarm>,
}

impl Default for FaultRecovery {
    fn default() -> Self {
        Self {
            min_observations: 3,
            min_times_seen: 10,
            gated_fraction: 0.5,
            sigma_xy: 0.5,
            sigma_theta: 0.3,
            relocalize: true,
            min_inlier_fraction: 0.5,
            linearize_beyond: 1.0,
            hold_s: 3.0,
            calibration_hold_s: 3.0,
            nis_alarm: None,
        }
    }
}

/// The innovation test of [`FaultRecovery::nis_alarm`]: the joint NIS of each step's
/// matched observations at its prior (yᵀ S⁻¹ y with the full S of the batch, before the
/// update), summed over the last `steps` steps that matched any, against the χ² quantile
/// at `probability` of their summed degrees of freedom. A consistent filter's innovations
/// are white, so the sum is χ²-distributed and the alarm is a false one with probability
/// 1 − `probability` per test; an odometry fault that the per-observation gate lets
/// through (each observation a little off, all of them the same way: a slip along a
/// corridor, whose landmarks ahead show little parallax) makes the joint NIS large. An
/// alarm triggers the recovery in the same step, before the update that the fault would
/// have corrupted, and starts the window afresh. It costs one joint NIS per step
/// (O(k³) in the step's k matched rows, O(1) in the map; it runs before
/// [`SlamConfig::max_updates`](crate::SlamConfig::max_updates) leaves rows out, so that
/// budget does not bound it). With JCBB association (which accepts only a batch whose
/// joint NIS is within the `gate_probability` quantile) one step at a probability of
/// `gate_probability` or more cannot fire.
///
/// Off by default. Measured on the scenario families with inverse-depth landmarks
/// (`docs/simulation-notes.md`), where it helps (one step at 0.999: the corridor's steps
/// in the NEES band 25.5 → 68.9 %); with Euclidean points, whose two-view
/// initializations are themselves over-confident, it misfires (an earlier form judging the
/// applied update: the corridor 46.1 % without it, 59.0 % with one step at 0.999, 3.9 %
/// with two at 0.9999). Too low a probability is worse than none: each false alarm
/// inflates a well-localized pose (0.99: the default room 6.3 %); below 0.5 nearly every
/// step alarms.
///
/// ```
/// use vslam_map::SlamConfig;
/// let config: SlamConfig = toml::from_str(
///     "[recovery]\nkind = \"inflate_pose\"\nnis_alarm = { steps = 1, probability = 0.999 }",
/// )?;
/// let alarm = config.recovery.settings().unwrap().nis_alarm.unwrap();
/// assert_eq!((alarm.steps, alarm.probability), (1, 0.999));
/// # Ok::<(), toml::de::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NisAlarm {
    /// Steps that matched observations in the window, in 1..=[`NisAlarm::MAX_STEPS`].
    pub steps: usize,
    /// The test's probability, in (0, 1): 1 − the false-alarm rate per test.
    pub probability: f64,
}

impl NisAlarm {
    /// The longest window (1 000 s of steps at 0.1 s): a longer one would hardly ever be
    /// full, and the alarm would be off in all but name.
    pub const MAX_STEPS: usize = 10_000;

    /// Whether the NIS sum over `window` ((NIS, degrees of freedom) per step, the last
    /// `steps` of them) exceeds the quantile; `false` until the window is full.
    pub(crate) fn alarms<'a>(
        &self,
        window: impl ExactSizeIterator<Item = &'a (f64, usize)>,
    ) -> bool {
        if window.len() < self.steps.max(1) {
            return false;
        }
        let (nis, dof) = window.fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        vslam_ekf::chi2_quantile(dof, self.probability).is_ok_and(|q| nis > q)
    }
}

impl Recovery {
    /// Checks the settings; the error names the `recovery.…` key.
    pub(crate) fn validate(&self) -> Result<(), MapError> {
        let Some(f) = self.settings() else {
            return Ok(());
        };
        if !(f.gated_fraction > 0.0 && f.gated_fraction <= 1.0) {
            return invalid(
                "recovery.gated_fraction",
                f.gated_fraction,
                "must be in (0, 1]",
            );
        }
        if !(f.min_inlier_fraction > 0.0 && f.min_inlier_fraction <= 1.0) {
            return invalid(
                "recovery.min_inlier_fraction",
                f.min_inlier_fraction,
                "must be in (0, 1]",
            );
        }
        for (name, v) in [
            ("recovery.sigma_xy", f.sigma_xy),
            ("recovery.sigma_theta", f.sigma_theta),
            ("recovery.linearize_beyond", f.linearize_beyond),
            ("recovery.hold_s", f.hold_s),
            ("recovery.calibration_hold_s", f.calibration_hold_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(name, v, "must be finite and ≥ 0");
            }
        }
        if let Some(a) = f.nis_alarm {
            if !(1..=NisAlarm::MAX_STEPS).contains(&a.steps) {
                return invalid(
                    "recovery.nis_alarm.steps",
                    a.steps as f64,
                    "must be in 1..=10000 (NisAlarm::MAX_STEPS)",
                );
            }
            if !(a.probability > 0.0 && a.probability < 1.0) {
                return invalid(
                    "recovery.nis_alarm.probability",
                    a.probability,
                    "must be in (0, 1)",
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_alarm_sums_its_window_against_the_quantile_of_its_degrees_of_freedom() {
        let alarm = NisAlarm {
            steps: 2,
            probability: 0.999,
        };
        // χ²(6) at 0.999 is 22.458: a window of 4 + 2 degrees of freedom.
        let q = vslam_ekf::chi2_quantile(6, 0.999).unwrap();
        assert!((q - 22.458).abs() < 1e-3, "{q}");
        let window = |a: f64, b: f64| [(a, 4), (b, 2)];
        assert!(alarm.alarms(window(20.0, 2.5).iter()));
        assert!(!alarm.alarms(window(20.0, 2.4).iter()));
        // Not until the window is full, however large the one step's NIS.
        assert!(!alarm.alarms([(1e9, 2)].iter()));
    }
}
