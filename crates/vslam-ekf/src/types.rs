//! The small public types: landmark ids, state blocks, observations, options and reports.

use faer::Mat;

use crate::error::{EkfError, Result};
use crate::validate::{check_covariance, check_finite_slice, check_matrix};

/// A landmark's stable id: assigned by the filter at insertion, monotonically increasing,
/// never reused (also after removal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LandmarkId(pub u64);

impl core::fmt::Display for LandmarkId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "L{}", self.0)
    }
}

/// A block of the state vector: the robot, or one landmark (any dimension: a 2-D or 3-D
/// point, or a cloned robot pose).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Block {
    /// The robot block, at the start of the state.
    Robot,
    /// A landmark block.
    Landmark(LandmarkId),
}

impl From<LandmarkId> for Block {
    fn from(id: LandmarkId) -> Self {
        Block::Landmark(id)
    }
}

/// One linearized observation of one landmark: z ≈ h(x̂) + H_robot δx_robot +
/// H_landmark δx_landmark + v, v ~ N(0, noise).
///
/// H has non-zero columns only at the robot block and the observed landmark's block, which
/// is what makes the update O(n) in its gathering step.
///
/// The "robot" block is [`Block::Robot`] unless [`Observation::from_pose_block`] names
/// another block of the robot's dimension — a cloned past pose, for an observation taken
/// from it and applied later (delayed initialization replays its buffered views so).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The observed landmark.
    pub landmark: LandmarkId,
    /// The block `h_robot` applies to: [`Block::Robot`] (what [`Observation::new`] sets)
    /// or a block holding a past robot pose.
    pub pose_block: Block,
    /// The innovation y = z − h(x̂), already wrapped by the caller where components are angles (m).
    pub innovation: Vec<f64>,
    /// ∂h/∂robot (m × r).
    pub h_robot: Mat<f64>,
    /// ∂h/∂landmark (m × d).
    pub h_landmark: Mat<f64>,
    /// The measurement noise covariance R (m × m, symmetric positive definite).
    pub noise: Mat<f64>,
}

impl Observation {
    /// An observation, checked for internal consistency: m = innovation length ≥ 1, every
    /// matrix has m rows, everything is finite, the noise is symmetric with a positive
    /// diagonal and correlations of at most 1. (The block sizes are checked against the
    /// filter when it is used; an R that is still indefinite shows as an S that is not
    /// positive definite.)
    ///
    /// # Errors
    /// [`EkfError::DimensionMismatch`], [`EkfError::NonFinite`], [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`], [`EkfError::CorrelationAboveOne`],
    /// [`EkfError::EmptyBlock`].
    pub fn new(
        landmark: LandmarkId,
        innovation: Vec<f64>,
        h_robot: Mat<f64>,
        h_landmark: Mat<f64>,
        noise: Mat<f64>,
    ) -> Result<Self> {
        let obs = Self {
            landmark,
            pose_block: Block::Robot,
            innovation,
            h_robot,
            h_landmark,
            noise,
        };
        obs.check_self()
            .map_err(|e| e.in_context(|| "observation".into()))?;
        Ok(obs)
    }

    /// The same observation taken from the pose held in `block` instead of the robot's
    /// current pose (`h_robot` then applies to that block, which must have the robot's
    /// dimension and differ from the landmark's; the filter checks when it is used).
    ///
    /// ```
    /// use faer::Mat;
    /// use vslam_ekf::{Block, LandmarkId, Observation};
    /// let obs = Observation::new(
    ///     LandmarkId(1),
    ///     vec![0.1],
    ///     Mat::zeros(1, 3),
    ///     Mat::zeros(1, 2),
    ///     Mat::identity(1, 1),
    /// )?
    /// .from_pose_block(Block::Landmark(LandmarkId(0)));
    /// assert_eq!(obs.pose_block, Block::Landmark(LandmarkId(0)));
    /// # Ok::<(), vslam_ekf::EkfError>(())
    /// ```
    #[must_use]
    pub fn from_pose_block(mut self, block: Block) -> Self {
        self.pose_block = block;
        self
    }

    /// The measurement dimension m.
    pub fn dim(&self) -> usize {
        self.innovation.len()
    }

    /// Internal consistency (allocates nothing unless it fails).
    pub(crate) fn check_self(&self) -> Result<()> {
        let m = self.dim();
        if m == 0 {
            return Err(EkfError::EmptyBlock("innovation".into()));
        }
        check_finite_slice("innovation", &self.innovation)?;
        check_matrix("h_robot", self.h_robot.as_ref(), m, self.h_robot.ncols())?;
        check_matrix(
            "h_landmark",
            self.h_landmark.as_ref(),
            m,
            self.h_landmark.ncols(),
        )?;
        check_covariance("noise", self.noise.as_ref(), m, true)
    }
}

/// How an update writes the covariance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateOptions {
    /// Use the Joseph form P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ instead of P⁺ = P − K S Kᵀ.
    ///
    /// It is evaluated without n×n temporaries as the symmetric rank-2k update
    /// P − (A Kᵀ + K Aᵀ) with A = PHᵀ − ½ K S, which is algebraically the Joseph form for
    /// any gain K and, like it, insensitive to first-order errors in the computed K.
    /// It costs about twice the standard form's flops (same memory traffic).
    pub joseph: bool,
}

/// What an update measured, computed before the state changed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct UpdateReport {
    /// Per observation, in input order: its normalized innovation squared yᵢᵀ Sᵢᵢ⁻¹ yᵢ.
    pub nis: Vec<f64>,
    /// Per observation: its dimension (the χ² degrees of freedom of its NIS).
    pub dof: Vec<usize>,
    /// The NIS of the stacked innovation, yᵀ S⁻¹ y with the full (correlated) S.
    pub step_nis: f64,
    /// The stacked dimension Σ mᵢ.
    pub step_dof: usize,
}
