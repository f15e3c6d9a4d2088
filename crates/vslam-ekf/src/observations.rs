//! A reusable batch of linearized observations, each over any list of state blocks.
//!
//! One observation is z ≈ h(x̂) + Σ_b H_b δx_b + v, v ~ N(0, R): its innovation
//! y = z − h(x̂) (m), its noise R (m×m) and one Jacobian H_b (m × dim b) for each block b
//! it depends on — the robot, a pose clone, one or several landmarks. Blocks it does not
//! list have a zero Jacobian, which is what keeps the update's gathering O(n · Σ dim b).
//!
//! Everything is stored in flat buffers that [`Observations::clear`] keeps, so a batch
//! refilled every step allocates nothing once it has reached its largest size.

use core::ops::Range;

use faer::MatRef;

use crate::error::{EkfError, Result};
use crate::types::Block;
use crate::validate::{check_covariance, check_finite_slice, check_matrix};

#[derive(Debug, Clone, Copy, PartialEq)]
struct Meta {
    /// First row of this observation in the stacked innovation.
    row: usize,
    /// Its dimension m.
    dim: usize,
    /// Offset of its noise (m×m, column-major) in `noise`.
    noise_at: usize,
    /// Its Jacobian entries in `entries`.
    entries: (usize, usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    block: Block,
    cols: usize,
    /// Offset of the m×cols column-major Jacobian in `jac` (leading dimension
    /// [`padded`]`(m)`).
    at: usize,
}

/// The leading dimension of an m-row Jacobian in the batch: m rounded up to 8 (64 bytes),
/// the layout of a faer `Mat`, so that the update's matrix products take the same kernel
/// paths (and give the same bits) as with owned faer matrices.
fn padded(m: usize) -> usize {
    m.next_multiple_of(8)
}

/// A batch of linearized observations for [`Ekf::update`](crate::Ekf::update),
/// [`Ekf::nis`](crate::Ekf::nis) and [`Ekf::joint_nis`](crate::Ekf::joint_nis).
///
/// Each [`push`](Self::push) checks the observation on its own (sizes, finiteness, a
/// symmetric noise with a positive diagonal and correlations of at most 1); the filter
/// checks the blocks against its state when the batch is used.
///
/// ```
/// use faer::mat;
/// use vslam_ekf::{Block, Observations};
/// let mut obs = Observations::new();
/// // A position fix of a robot (x, y, θ): z = (x, y) + v.
/// let h = mat![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let r = mat![[0.01, 0.0], [0.0, 0.01]];
/// obs.push(&[0.1, -0.2], &[(Block::Robot, h.as_ref())], r.as_ref())?;
/// assert_eq!((obs.len(), obs.dim()), (1, 2));
/// assert_eq!(obs.innovation(0), &[0.1, -0.2]);
/// obs.clear(); // keeps its buffers for the next step
/// assert!(obs.is_empty());
/// # Ok::<(), vslam_ekf::EkfError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Observations {
    meta: Vec<Meta>,
    entries: Vec<Entry>,
    innovation: Vec<f64>,
    noise: Vec<f64>,
    jac: Vec<f64>,
}

impl Observations {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Removes every observation, keeping the buffers.
    pub fn clear(&mut self) {
        self.meta.clear();
        self.entries.clear();
        self.innovation.clear();
        self.noise.clear();
        self.jac.clear();
    }

    /// The number of observations.
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// The stacked measurement dimension Σ mᵢ.
    pub fn dim(&self) -> usize {
        self.innovation.len()
    }

    /// Appends one observation: its innovation y (m ≥ 1, already wrapped where components
    /// are angles), the Jacobian of each block it depends on (each m × that block's
    /// dimension, at least one, no block twice), and its noise R (m×m).
    ///
    /// # Errors
    /// [`EkfError::EmptyBlock`] (no innovation, no Jacobian, or a Jacobian without a
    /// column), [`EkfError::DimensionMismatch`] (a Jacobian with the wrong number of rows,
    /// a block listed twice),
    /// [`EkfError::NonFinite`], and for R [`EkfError::NotSymmetric`],
    /// [`EkfError::NegativeVariance`] (a zero or negative variance),
    /// [`EkfError::CorrelationAboveOne`]. The batch is unchanged on error.
    pub fn push(
        &mut self,
        innovation: &[f64],
        jacobians: &[(Block, MatRef<'_, f64>)],
        noise: MatRef<'_, f64>,
    ) -> Result<()> {
        let index = self.len();
        check_one(innovation, jacobians, noise)
            .map_err(|e| e.in_context(|| format!("observation {index}")))?;
        let m = innovation.len();
        let first_entry = self.entries.len();
        let ld = padded(m);
        for (block, h) in jacobians {
            self.entries.push(Entry {
                block: *block,
                cols: h.ncols(),
                at: self.jac.len(),
            });
            for j in 0..h.ncols() {
                for i in 0..ld {
                    self.jac.push(if i < m { h[(i, j)] } else { 0.0 });
                }
            }
        }
        let noise_at = self.noise.len();
        for j in 0..m {
            for i in 0..m {
                self.noise.push(noise[(i, j)]);
            }
        }
        self.meta.push(Meta {
            row: self.innovation.len(),
            dim: m,
            noise_at,
            entries: (first_entry, jacobians.len()),
        });
        self.innovation.extend_from_slice(innovation);
        Ok(())
    }

    /// Appends a copy of observation `i` of `other`.
    ///
    /// # Panics
    /// If `i ≥ other.len()`.
    pub fn push_from(&mut self, other: &Observations, i: usize) {
        let m = other.meta[i];
        let first_entry = self.entries.len();
        for e in other.entry_slice(i) {
            let len = padded(m.dim) * e.cols;
            self.entries.push(Entry {
                at: self.jac.len(),
                ..*e
            });
            self.jac.extend_from_slice(&other.jac[e.at..e.at + len]);
        }
        let noise_at = self.noise.len();
        self.noise
            .extend_from_slice(&other.noise[m.noise_at..m.noise_at + m.dim * m.dim]);
        self.meta.push(Meta {
            row: self.innovation.len(),
            noise_at,
            entries: (first_entry, m.entries.1),
            ..m
        });
        self.innovation.extend_from_slice(other.innovation(i));
    }

    /// Keeps the first `len` observations.
    pub fn truncate(&mut self, len: usize) {
        if len >= self.len() {
            return;
        }
        let m = self.meta[len];
        // Every observation has at least one Jacobian entry (checked by `push`).
        let first = self.entries[m.entries.0];
        self.jac.truncate(first.at);
        self.entries.truncate(m.entries.0);
        self.noise.truncate(m.noise_at);
        self.innovation.truncate(m.row);
        self.meta.truncate(len);
    }

    /// Observation `i`'s dimension m.
    ///
    /// # Panics
    /// If `i ≥ len()` (as for the other per-observation accessors).
    pub fn obs_dim(&self, i: usize) -> usize {
        self.meta[i].dim
    }

    /// Observation `i`'s rows in the stacked innovation.
    pub fn rows(&self, i: usize) -> Range<usize> {
        let m = self.meta[i];
        m.row..m.row + m.dim
    }

    /// Observation `i`'s innovation.
    pub fn innovation(&self, i: usize) -> &[f64] {
        &self.innovation[self.rows(i)]
    }

    /// The stacked innovation.
    pub fn stacked_innovation(&self) -> &[f64] {
        &self.innovation
    }

    /// Observation `i`'s noise R.
    pub fn noise(&self, i: usize) -> MatRef<'_, f64> {
        let m = self.meta[i];
        MatRef::from_column_major_slice(
            &self.noise[m.noise_at..m.noise_at + m.dim * m.dim],
            m.dim,
            m.dim,
        )
    }

    /// Observation `i`'s blocks and Jacobians, in the order they were pushed.
    pub fn jacobians(&self, i: usize) -> impl ExactSizeIterator<Item = (Block, MatRef<'_, f64>)> {
        let m = self.meta[i].dim;
        let ld = padded(m);
        self.entry_slice(i).iter().map(move |e| {
            (
                e.block,
                MatRef::from_column_major_slice_with_stride(
                    &self.jac[e.at..e.at + ld * e.cols],
                    m,
                    e.cols,
                    ld,
                ),
            )
        })
    }

    /// Observation `i`'s Jacobian with respect to `block`, if it lists it.
    pub fn jacobian(&self, i: usize, block: Block) -> Option<MatRef<'_, f64>> {
        self.jacobians(i).find(|(b, _)| *b == block).map(|(_, h)| h)
    }

    fn entry_slice(&self, i: usize) -> &[Entry] {
        let (start, count) = self.meta[i].entries;
        &self.entries[start..start + count]
    }

    /// Every Jacobian entry of the batch: (observation, block, columns).
    pub(crate) fn all_entries(&self) -> impl Iterator<Item = (usize, Block, usize)> + '_ {
        (0..self.len()).flat_map(move |i| {
            self.entry_slice(i)
                .iter()
                .map(move |e| (i, e.block, e.cols))
        })
    }

    /// Whether `other` lists the same blocks with the same sizes, observation by
    /// observation (what a relinearization must keep).
    pub(crate) fn same_structure(&self, other: &Observations) -> bool {
        self.len() == other.len()
            && (0..self.len()).all(|i| {
                self.meta[i].dim == other.meta[i].dim
                    && self.entry_slice(i).len() == other.entry_slice(i).len()
                    && self
                        .entry_slice(i)
                        .iter()
                        .zip(other.entry_slice(i))
                        .all(|(a, b)| a.block == b.block && a.cols == b.cols)
            })
    }

    /// The stacked innovation, writable (for the iterated update's innovations).
    pub(crate) fn innovation_mut(&mut self) -> &mut [f64] {
        &mut self.innovation
    }
}

fn check_one(
    innovation: &[f64],
    jacobians: &[(Block, MatRef<'_, f64>)],
    noise: MatRef<'_, f64>,
) -> Result<()> {
    let m = innovation.len();
    if m == 0 {
        return Err(EkfError::EmptyBlock("innovation".into()));
    }
    check_finite_slice("innovation", innovation)?;
    if jacobians.is_empty() {
        return Err(EkfError::EmptyBlock(
            "jacobians (an observation of no block)".into(),
        ));
    }
    for (k, (block, h)) in jacobians.iter().enumerate() {
        if h.ncols() == 0 {
            return Err(EkfError::EmptyBlock(format!("jacobian of {block}")));
        }
        // (The name is built only on failure: this runs for every observation.)
        check_matrix("jacobian", *h, m, h.ncols())
            .map_err(|e| e.in_context(|| block.to_string()))?;
        if jacobians[..k].iter().any(|(b, _)| b == block) {
            return Err(EkfError::DimensionMismatch {
                what: format!("jacobians: block {block} listed twice"),
                expected: 1,
                got: 2,
            });
        }
    }
    check_covariance("noise", noise, m, true)
}
