//! The small public types: block ids and kinds, options and reports.

/// A block's stable id: assigned by the filter when the block enters the state
/// ([`Ekf::insert_landmark`](crate::Ekf::insert_landmark),
/// [`Ekf::clone_block`](crate::Ekf::clone_block)), monotonically increasing, never reused
/// (also after the block is marginalized).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BlockId(pub u64);

impl core::fmt::Display for BlockId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "B{}", self.0)
    }
}

/// A block of the state vector: the robot block, or one added block (a landmark of any
/// dimension, or a clone of part of another block such as a past robot pose).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Block {
    /// The robot block, at the start of the state.
    Robot,
    /// An added block.
    Id(BlockId),
}

impl From<BlockId> for Block {
    fn from(id: BlockId) -> Self {
        Block::Id(id)
    }
}

impl core::fmt::Display for Block {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Block::Robot => f.write_str("robot"),
            Block::Id(id) => id.fmt(f),
        }
    }
}

/// What an added block holds: counted apart by [`Ekf::num_landmarks`](crate::Ekf::num_landmarks)
/// and [`Ekf::num_clones`](crate::Ekf::num_clones); the filter treats both alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BlockKind {
    /// A landmark, inserted with [`Ekf::insert_landmark`](crate::Ekf::insert_landmark).
    Landmark,
    /// A copy of part of another block (for example the robot pose when a view was
    /// taken), made with [`Ekf::clone_block`](crate::Ekf::clone_block).
    Clone,
}

/// How an update writes the covariance.
///
/// ```
/// use vslam_ekf::UpdateOptions;
/// let options = UpdateOptions { threads: 2, ..UpdateOptions::default() };
/// assert!(!options.joseph);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UpdateOptions {
    /// Use the Joseph form P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ instead of P⁺ = P − K S Kᵀ.
    ///
    /// It is evaluated without n×n temporaries as the symmetric rank-2k update
    /// P − (A Kᵀ + K Aᵀ) with A = PHᵀ − ½ K S, which is algebraically the Joseph form for
    /// any gain K and, like it, insensitive to first-order errors in the computed K.
    /// It costs about twice the standard form's flops (same memory traffic).
    pub joseph: bool,
    /// Pieces of work the O(n²) covariance kernel of an update is split into, run by
    /// rayon's global pool (its size is rayon's: the machine's cores unless
    /// `RAYON_NUM_THREADS` or the application sets it); the update's n×k triangular
    /// solve runs on that many of the pool's threads too. 0 and 1 both mean the calling
    /// thread alone. Below a state dimension of 512 both always run on the calling
    /// thread. The result is bit-for-bit the same for any value.
    pub threads: usize,
}

impl Default for UpdateOptions {
    /// The standard form, on the calling thread.
    fn default() -> Self {
        Self {
            joseph: false,
            threads: 1,
        }
    }
}

/// What an update measured, computed before the state changed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateReport {
    /// The NIS of the stacked innovation, yᵀ S⁻¹ y with the full (correlated) S.
    pub step_nis: f64,
    /// The stacked dimension Σ mᵢ (the χ² degrees of freedom of `step_nis`).
    pub step_dof: usize,
}

/// Why [`Ekf::update_iterated`](crate::Ekf::update_iterated) stopped relinearizing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IterationStop {
    /// It ran the number of linearizations it was allowed.
    Limit,
    /// The next iterate did not lower the cost, so the last one was kept.
    CostRose,
    /// The observations could not be linearized at the last iterate (the callback
    /// declined), so its cost is unknown and no further iterate was tried.
    Unlinearizable,
    /// An update from the prior with the relinearized observations was refused
    /// (for example S not positive definite there); the last iterate was kept.
    UpdateRefused,
}

/// What [`Ekf::update_iterated`](crate::Ekf::update_iterated) did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IteratedReport {
    /// The plain (first) update's report: its NIS is the one of the linearization at the
    /// prior, which is what a gate should look at.
    pub first: UpdateReport,
    /// The kept iterate's update report (the first one when no relinearization was kept):
    /// its NIS is that of the iterated EKF's innovation at the last linearization.
    pub last: UpdateReport,
    /// Relinearizations after the first update that lowered the cost and were kept.
    pub kept: usize,
    /// The MAP cost after the first update and after the last kept iterate; `None` when
    /// the observations could not be linearized at the first update's estimate.
    pub cost: Option<(f64, f64)>,
    /// Why the iterations ended.
    pub stop: IterationStop,
}
