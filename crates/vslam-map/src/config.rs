//! The pipeline's one configuration: [`SlamConfig`], made of one small type per stage.
//!
//! Every type derives serde, so a scenario file's `[slam]` table and a data-set runner's
//! options are this type. Combinations that cannot work are not representable: iterations
//! exist only for the block update, replayed views only with cloned past poses, a JCBB
//! node limit only with JCBB, and counts that must be at least 1 are non-zero integers.
//! What the types cannot say, [`SlamConfig::validate`] checks, naming the dotted key.
//!
//! ```
//! use vslam_map::{Association, Jacobians, PastPose, SlamConfig, UpdateConfig};
//! // A bearing-only setup in TOML (every key is optional; absent ones take the defaults).
//! let config: SlamConfig = toml::from_str(r#"
//!     gate_probability = 0.999
//!     jacobians = "observability_constrained"
//!     [association]
//!     method = "known"
//!     [update]
//!     mode = "block"
//!     iterations = 3
//!     [init]
//!     min_parallax_deg = 5.0
//!     past_pose = { kind = "cloned", replay_views = 16 }
//! "#).unwrap();
//! config.validate().unwrap();
//! assert_eq!(config.jacobians, Jacobians::ObservabilityConstrained);
//! assert_eq!(config.update.iterations(), 3);
//! assert_eq!(config.init.past_pose, PastPose::Cloned { replay_views: 16 });
//! assert_eq!(config.association, Association::Known);
//! // Iterations of a sequential update cannot be written:
//! assert!(toml::from_str::<UpdateConfig>("mode = \"sequential\"\niterations = 3").is_err());
//! ```

use std::num::{NonZeroU32, NonZeroUsize};

use serde::{Deserialize, Serialize};

use crate::MapError;

mod recovery;
pub use recovery::{FaultRecovery, NisAlarm, Recovery};

/// Configuration of the pipeline ([`Slam`](crate::Slam)), one field per stage.
///
/// ```
/// use vslam_map::{Jacobians, PastPose, SlamConfig, UpdateConfig};
/// // A bearing-only setup: constrained Jacobians, iterated updates, 16 replayed views.
/// let mut config = SlamConfig {
///     jacobians: Jacobians::ObservabilityConstrained,
///     update: UpdateConfig::block(3),
///     ..SlamConfig::default()
/// };
/// config.init.past_pose = PastPose::Cloned { replay_views: 16 };
/// config.validate()?;
/// // A value the types cannot refuse is refused by name.
/// config.init.min_parallax_deg = f64::NAN;
/// assert!(config.validate().unwrap_err().to_string().contains("init.min_parallax_deg"));
/// # Ok::<(), vslam_map::MapError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamConfig {
    /// Probability of the χ² gate on an observation's NIS, in (0, 1): used by the
    /// association, by the sequential update's re-gating and by replayed views.
    pub gate_probability: f64,
    /// Which observation Jacobians every stage uses.
    pub jacobians: Jacobians,
    /// How observations are matched to mapped landmarks.
    pub association: Association,
    /// Recovery from odometry failures (slip, lift).
    pub recovery: Recovery,
    /// How the matched observations update the filter.
    pub update: UpdateConfig,
    /// The most matched observations one step's update may use (`None`, the default: all
    /// of them). Over it, the step keeps those with the largest innovation covariance
    /// (trace of S: the landmarks it predicts least well, whose measurement tells it most,
    /// as MonoSLAM picks the features to measure — Davison et al., IEEE T-PAMI 2007); the
    /// others are neither applied nor gated nor buffered (the step's report lists them in
    /// [`over_budget`](crate::StepReport::over_budget)). An update costs O(n² k) in its
    /// k rows: in a dense world, where a camera sees hundreds of mapped landmarks, this
    /// bounds k.
    pub max_updates: Option<NonZeroUsize>,
    /// When landmarks leave the map.
    pub retire: RetireConfig,
    /// How new landmarks enter the map.
    pub init: InitConfig,
    /// Pieces of work each update's O(n²) covariance kernel is split into, run by rayon's
    /// global pool (0 and 1: the calling thread; at most [`MAX_THREADS`]). It pays from
    /// a few hundred landmarks on; the estimate is bit-for-bit the same for any value
    /// (see [`vslam_ekf::UpdateOptions::threads`]).
    pub threads: usize,
    /// The consensus test on each step's matched observations (one-point RANSAC); off
    /// (`None`) by default.
    pub consensus: Option<crate::ConsensusConfig>,
    /// The compressed EKF's local areas (see [`CompressedConfig`](crate::CompressedConfig));
    /// off (`None`, every step on the full filter) by default.
    pub compressed: Option<crate::CompressedConfig>,
}

/// The largest [`SlamConfig::threads`] accepted.
pub const MAX_THREADS: usize = 1024;

impl Default for SlamConfig {
    fn default() -> Self {
        Self {
            gate_probability: 0.999,
            jacobians: Jacobians::Standard,
            association: Association::Known,
            recovery: Recovery::InflatePose(FaultRecovery::default()),
            update: UpdateConfig::default(),
            max_updates: None,
            retire: RetireConfig::default(),
            init: InitConfig::default(),
            threads: 1,
            consensus: None,
            compressed: None,
        }
    }
}

/// Which observation Jacobians the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Jacobians {
    /// The plain EKF's, at the current estimate.
    #[default]
    Standard,
    /// Observability-constrained (the OC-EKF of Huang, Mourikis & Roumeliotis, IJRR
    /// 2010). Relative measurements cannot tell where the whole map sits: a planar
    /// translation or rotation of the world (robot and landmarks together) leaves every
    /// measurement unchanged. A standard EKF loses that: its Jacobians are evaluated at
    /// estimates that move between steps, and it gains information about the global
    /// heading that no measurement holds, becomes overconfident and then refuses the
    /// loop closures that would correct it. With this, the state carries the three
    /// unobservable directions through every prediction, clone and initialization, and
    /// each observation Jacobian is projected so that it is blind to them.
    ObservabilityConstrained,
}

/// How observations are matched to mapped landmarks (paper §IV.A step 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(
    tag = "method",
    rename_all = "snake_case",
    deny_unknown_fields,
    from = "RawAssociation"
)]
pub enum Association {
    /// By [`FeatureId`](crate::FeatureId), then gated. An observation without a feature
    /// id is rejected ([`MapError::NoFeatureId`]).
    #[default]
    Known,
    /// Greedy nearest neighbour under the Mahalanobis gate, identities ignored for
    /// matching (they still pair the two views of a new landmark).
    NearestNeighbour,
    /// Joint compatibility branch and bound (Neira & Tardós 2001), identities ignored.
    Jcbb {
        /// Search nodes before the best hypothesis so far is taken (≥ 1).
        #[serde(default = "default_jcbb_nodes")]
        max_nodes: NonZeroUsize,
    },
}

/// What [`Association`] is read from: its unit variants written with braces, so that serde
/// refuses a key given with them (a unit variant of an internally tagged enum ignores
/// extra keys, even with `deny_unknown_fields`).
#[derive(Deserialize)]
#[serde(tag = "method", rename_all = "snake_case", deny_unknown_fields)]
enum RawAssociation {
    Known {},
    NearestNeighbour {},
    Jcbb {
        #[serde(default = "default_jcbb_nodes")]
        max_nodes: NonZeroUsize,
    },
}

impl From<RawAssociation> for Association {
    fn from(raw: RawAssociation) -> Self {
        match raw {
            RawAssociation::Known {} => Association::Known,
            RawAssociation::NearestNeighbour {} => Association::NearestNeighbour,
            RawAssociation::Jcbb { max_nodes } => Association::Jcbb { max_nodes },
        }
    }
}

fn default_jcbb_nodes() -> NonZeroUsize {
    NonZeroUsize::new(20_000).unwrap_or(NonZeroUsize::MIN)
}

impl Association {
    /// JCBB with its default node limit (20 000).
    pub fn jcbb() -> Self {
        Association::Jcbb {
            max_nodes: default_jcbb_nodes(),
        }
    }
}

/// How the matched observations of a step update the filter.
///
/// A block the estimator's precision guard refuses whole (hundreds of observations
/// shrinking an inflated pose variance by more than f64 can carry in one update, as after
/// a fault in a dense world) is applied in halves, recursively, each later half
/// relinearized and re-gated at the estimate the earlier ones left;
/// [`StepReport::update_parts`](crate::StepReport::update_parts) counts the parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum UpdateConfig {
    /// All in one stacked update.
    Block {
        /// Linearizations: 1 is the plain EKF; more relinearize at the updated estimate
        /// (the iterated EKF, Gauss–Newton on the step's MAP cost; an iterate is kept only
        /// if it lowers that cost — see [`vslam_ekf::Ekf::update_iterated`]). It helps
        /// when the prior is far off (a long stretch without observations); on MRCLAM a
        /// bearing seen while the position σ was about the range turned the heading
        /// 1.7 rad without the guard.
        #[serde(default = "one")]
        iterations: NonZeroUsize,
        /// Joseph-form covariance update.
        #[serde(default)]
        joseph: bool,
    },
    /// One observation at a time, relinearizing and re-gating between them.
    Sequential {
        /// Joseph-form covariance update.
        #[serde(default)]
        joseph: bool,
    },
}

fn one() -> NonZeroUsize {
    NonZeroUsize::MIN
}

impl Default for UpdateConfig {
    fn default() -> Self {
        UpdateConfig::Block {
            iterations: one(),
            joseph: false,
        }
    }
}

impl UpdateConfig {
    /// A block update with this many linearizations (0 is taken as 1).
    pub fn block(iterations: usize) -> Self {
        UpdateConfig::Block {
            iterations: NonZeroUsize::new(iterations).unwrap_or(NonZeroUsize::MIN),
            joseph: false,
        }
    }

    /// The linearizations per update (1 for the sequential update).
    pub fn iterations(&self) -> usize {
        match self {
            UpdateConfig::Block { iterations, .. } => iterations.get(),
            UpdateConfig::Sequential { .. } => 1,
        }
    }

    /// Whether the Joseph form is used.
    pub fn joseph(&self) -> bool {
        match self {
            UpdateConfig::Block { joseph, .. } | UpdateConfig::Sequential { joseph } => *joseph,
        }
    }
}

/// When landmarks leave the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetireConfig {
    /// Remove a landmark after this many consecutive steps in which it was observed and
    /// failed the gate, so that its feature is mapped again from fresh views (`None`,
    /// written `0` or left out: keep every landmark). Bearing-only landmarks triangulated
    /// from a poor pair of views otherwise stay wrong for good. A lost robot fails every
    /// gate at once; that is the recovery's case, and dropping there would delete the map
    /// it needs.
    #[serde(
        skip_serializing_if = "Option::is_none",
        deserialize_with = "zero_is_never"
    )]
    pub drop_after_gated: Option<NonZeroU32>,
    /// An upper bound on the number of landmarks (absent: unbounded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_limit: Option<MapLimit>,
}

/// `drop_after_gated` from a count: 0 is "never" (so that a file can switch off a default
/// that is on).
fn zero_is_never<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<NonZeroU32>, D::Error> {
    Ok(NonZeroU32::new(u32::deserialize(d)?))
}

/// An upper bound on the number of landmarks in the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapLimit {
    /// Maximum number of landmarks.
    pub max_landmarks: NonZeroUsize,
    /// Which one to remove when a new one enters a full map.
    #[serde(default)]
    pub rule: RemovalRule,
}

/// Which landmark leaves a full map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RemovalRule {
    /// The one seen longest ago.
    #[default]
    LeastRecentlySeen,
    /// The one whose point has the largest covariance trace (the least information lost;
    /// the point's J P Jᵀ, so that a parameterization mixing units, as inverse depth does,
    /// is ranked by metres).
    LeastInformative,
}

/// How new landmarks enter the map (delayed initialization, paper §IV.A step 4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitConfig {
    /// Minimum parallax between a buffered and a new view to initialize from the pair
    /// \[deg\], in [0, 180).
    pub min_parallax_deg: f64,
    /// Where the past pose of a two-view initialization comes from.
    pub past_pose: PastPose,
    /// Limits of the buffer of views waiting for a second one.
    pub buffer: crate::BufferConfig,
}

impl Default for InitConfig {
    fn default() -> Self {
        Self {
            min_parallax_deg: 5.0,
            past_pose: PastPose::default(),
            buffer: crate::BufferConfig::default(),
        }
    }
}

impl InitConfig {
    /// The minimum parallax in radians.
    pub fn min_parallax_rad(&self) -> f64 {
        self.min_parallax_deg.to_radians()
    }

    /// Later views kept per buffered feature (0 unless cloned with replay).
    pub fn replay_views(&self) -> usize {
        match self.past_pose {
            PastPose::Seed => 0,
            PastPose::Cloned { replay_views } => replay_views,
        }
    }
}

/// Where the past pose of a two-view initialization comes from (DESIGN.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(
    tag = "kind",
    rename_all = "snake_case",
    deny_unknown_fields,
    from = "RawPastPose"
)]
pub enum PastPose {
    /// The paper's: the pose *estimate* stored with the buffered view, treated as
    /// uncorrelated with the present state (its covariance is added as noise).
    Seed,
    /// Consistent: the pose is cloned into the state at first sighting, the landmark is
    /// initialized from clone + current pose, then the clone is marginalized.
    Cloned {
        /// Keep up to this many of a buffered feature's later views, each with a clone of
        /// the pose it was taken from, and apply them as gated updates once the landmark
        /// is initialized: the sightings taken while the parallax grew then inform the map
        /// and, through the clones' correlations, the robot. 0 keeps only the first view
        /// (the paper's delayed initialization). Each kept view holds a 3-dim clone in the
        /// state (shared by the features seen in the same step).
        #[serde(default)]
        replay_views: usize,
    },
}

/// What [`PastPose`] is read from (see [`RawAssociation`]).
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum RawPastPose {
    Seed {},
    Cloned {
        #[serde(default)]
        replay_views: usize,
    },
}

impl From<RawPastPose> for PastPose {
    fn from(raw: RawPastPose) -> Self {
        match raw {
            RawPastPose::Seed {} => PastPose::Seed,
            RawPastPose::Cloned { replay_views } => PastPose::Cloned { replay_views },
        }
    }
}

impl Default for PastPose {
    fn default() -> Self {
        PastPose::Cloned { replay_views: 0 }
    }
}

pub(crate) fn invalid(
    name: &'static str,
    value: f64,
    reason: &'static str,
) -> Result<(), MapError> {
    Err(MapError::InvalidConfig {
        name,
        value,
        reason,
    })
}

impl SlamConfig {
    /// Checks what the types cannot: probabilities, angles, noise levels, the buffer; the
    /// error names the dotted key (`init.min_parallax_deg`).
    ///
    /// # Errors
    /// [`MapError::InvalidConfig`].
    pub fn validate(&self) -> Result<(), MapError> {
        if self.threads > MAX_THREADS {
            return invalid(
                "threads",
                self.threads as f64,
                "must be at most 1024 (MAX_THREADS)",
            );
        }
        if !(self.gate_probability > 0.0 && self.gate_probability < 1.0) {
            return invalid(
                "gate_probability",
                self.gate_probability,
                "must be in (0, 1)",
            );
        }
        self.recovery.validate()?;
        if let Some(c) = &self.consensus {
            c.validate()?;
        }
        if let Some(c) = &self.compressed {
            c.validate()?;
            if self.jacobians == Jacobians::ObservabilityConstrained {
                return invalid("compressed", 1.0, "needs jacobians = \"standard\"");
            }
        }
        let p = self.init.min_parallax_deg;
        if !(0.0..180.0).contains(&p) {
            return invalid("init.min_parallax_deg", p, "must be in [0, 180)");
        }
        self.init.buffer.validate()
    }
}
