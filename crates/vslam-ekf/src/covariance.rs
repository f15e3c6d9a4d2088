//! [`Covariance`]: a read-only view of the filter's covariance P, which the filter stores
//! as its lower triangle (see `storage.rs`): entry (i, j) and entry (j, i) are the same
//! stored number, so P is exactly symmetric by construction.

use core::ops::Index;

use faer::{Mat, MatRef};

use crate::Ekf;
use crate::error::Result;
use crate::types::Block;

/// The covariance P of a filter ([`Ekf::covariance`](crate::Ekf::covariance)): n×n,
/// exactly symmetric, read from the lower triangle the filter keeps. Index it like a
/// matrix (`p[(i, j)]`), copy a block ([`submatrix`](Self::submatrix)) or all of it
/// ([`to_mat`](Self::to_mat)) for dense algebra.
///
/// ```
/// use vslam_ekf::{Ekf, faer::Mat};
/// let p0 = Mat::<f64>::from_fn(2, 2, |i, j| if i == j { 2.0 } else { 0.5 });
/// let ekf = Ekf::new(&[0.0, 0.0], p0.as_ref(), &[])?;
/// let p = ekf.covariance();
/// assert_eq!((p[(0, 1)], p[(1, 0)], p.nrows()), (0.5, 0.5, 2));
/// assert_eq!(p.to_mat(), p0);
/// # Ok::<(), vslam_ekf::EkfError>(())
/// ```
#[derive(Clone, Copy)]
pub struct Covariance<'a> {
    /// The stored matrix; only its lower triangle (i ≥ j) is read.
    lower: MatRef<'a, f64>,
}

impl<'a> Covariance<'a> {
    pub(crate) fn new(lower: MatRef<'a, f64>) -> Self {
        Self { lower }
    }

    /// n.
    pub fn nrows(&self) -> usize {
        self.lower.nrows()
    }

    /// n.
    pub fn ncols(&self) -> usize {
        self.lower.ncols()
    }

    /// Entry (i, j) (= entry (j, i)).
    ///
    /// # Panics
    /// If i or j is not below n, as indexing a matrix does.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self[(i, j)]
    }

    /// A copy of the block of `nrows` × `ncols` entries at (`row`, `col`).
    ///
    /// # Panics
    /// If the block is not inside P.
    pub fn submatrix(&self, row: usize, col: usize, nrows: usize, ncols: usize) -> Mat<f64> {
        assert!(row + nrows <= self.nrows() && col + ncols <= self.ncols());
        Mat::from_fn(nrows, ncols, |i, j| self[(row + i, col + j)])
    }

    /// A copy of all of P (n×n, O(n²) memory).
    pub fn to_mat(&self) -> Mat<f64> {
        let n = self.nrows();
        self.submatrix(0, 0, n, n)
    }

    /// The stored matrix: its lower triangle (entries (i, j) with i ≥ j) is P; its upper
    /// triangle is not kept up to date and must not be read.
    pub fn lower_triangle(&self) -> MatRef<'a, f64> {
        self.lower
    }
}

impl Index<(usize, usize)> for Covariance<'_> {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        if i >= j {
            &self.lower[(i, j)]
        } else {
            &self.lower[(j, i)]
        }
    }
}

impl PartialEq for Covariance<'_> {
    /// Equal dimensions and equal entries (as f64: a NaN entry is unequal to everything).
    fn eq(&self, other: &Self) -> bool {
        let n = self.nrows();
        n == other.nrows() && (0..n).all(|j| (j..n).all(|i| self[(i, j)] == other[(i, j)]))
    }
}

impl core::fmt::Debug for Covariance<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.nrows() <= 12 {
            f.debug_tuple("Covariance").field(&self.to_mat()).finish()
        } else {
            write!(f, "Covariance({}×{})", self.nrows(), self.ncols())
        }
    }
}

/// The filter's covariance, read.
impl Ekf {
    /// The covariance P (n×n, exactly symmetric: the filter stores one triangle). Index
    /// it, or copy a block or all of it ([`Covariance::to_mat`](crate::Covariance::to_mat)).
    pub fn covariance(&self) -> crate::Covariance<'_> {
        self.p.sym()
    }

    /// A copy of the covariance block P_ab.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn cov_block(&self, a: impl Into<Block>, b: impl Into<Block>) -> Result<Mat<f64>> {
        let (ra, rb) = (self.block_range(a)?, self.block_range(b)?);
        Ok(self
            .p
            .sym()
            .submatrix(ra.start, rb.start, ra.len(), rb.len()))
    }

    /// The marginal covariance of several blocks together: the rows and columns of P at
    /// `blocks`, in the order given (Σ dims square, symmetric). O(1) in n.
    ///
    /// # Errors
    /// [`EkfError::UnknownBlock`].
    pub fn marginal_covariance(&self, blocks: &[Block]) -> Result<Mat<f64>> {
        let mut idx = Vec::new();
        for &b in blocks {
            idx.extend(self.block_range(b)?);
        }
        let p = self.p.sym();
        Ok(Mat::from_fn(idx.len(), idx.len(), |i, j| {
            p[(idx[i], idx[j])]
        }))
    }
}
