//! # vslam-ekf
//!
//! A generic extended Kalman filter over a robot block and any number of added blocks
//! (landmarks, clones of past poses), with one dense symmetric [faer] covariance, for
//! EKF-SLAM and any other filtering problem. It knows no sensor: models live in the
//! caller's crate and feed the filter with linearized observations over any list of
//! blocks ([`Observations`]).
//!
//! - [`Ekf::predict`] touches only the robot rows and columns: O(n).
//! - [`Ekf::update`] gathers P Hᵀ from the column blocks each observation lists,
//!   factorizes the small S by Cholesky, and applies P ← P − K S Kᵀ as one symmetric
//!   rank-k pass over P, with no n×n temporary and — once its buffers have grown — no
//!   allocation. The Joseph form is an option ([`UpdateOptions`]). P stays exactly
//!   (bit-for-bit) symmetric, and an update f64 cannot resolve is refused (see the
//!   covariance guarantee below). [`Ekf::update_iterated`] is the guarded iterated update
//!   (Gauss–Newton on the step's MAP cost), relinearizing through a callback.
//! - [`Ekf::nis`], [`Ekf::joint_nis`], [`Ekf::innovation_covariance`] and
//!   [`Ekf::marginal_covariance`] read only the small blocks of P they need.
//! - [`Ekf::insert_landmark`] adds a block with cross-covariances from an inverse model's
//!   Jacobians, [`Ekf::clone_block`] copies part of a block (a pose clone),
//!   [`Ekf::inflate`] adds covariance to one block, and [`Ekf::marginalize`] removes a
//!   block exactly, in place (amortized O(n) growth, O(n²) removal at worst).
//! - [`chi2_quantile`] and [`Gate`] gate innovations by their NIS.
//!
//! Every mutating call validates its input first and leaves the filter unchanged when it
//! returns an [`EkfError`].
//!
//! # The covariance guarantee
//!
//! After every accepted operation P is finite, exactly (bit-for-bit) symmetric and has no
//! negative variance; an operation that f64 cannot carry out to that standard is refused
//! with [`EkfError::PrecisionLoss`] (naming the state index, the variance it would have
//! computed, its rounding bound and the tolerance), and the filter is left unchanged.
//!
//! The mechanism is a *checked* operation, a precision guard: every variance that predict,
//! an update (plain, stacked, iterated; standard or Joseph) or an insertion computes by
//! cancellation gets a rounding-error bound — γ_m (Higham's m·u/(1 − m·u)) times an O(n·k)
//! envelope of the magnitudes it is computed from, for an update including the first-order
//! effect of the rounding of P Hᵀ, S and its factor through the gain — and the operation is
//! refused when a bound exceeds a tolerance times its variance
//! ([`Ekf::set_variance_accuracy`], default [`DEFAULT_VARIANCE_ACCURACY`] = 1e-6; any
//! tolerance up to 0.5 keeps every variance positive). Inflation (a sum of non-negative
//! terms), cloning and marginalization (exact copies) need no guard. The fuzzer's case —
//! five predicts inflating P to ~1e13, then one precise update over a block, which used to
//! leave a variance of −0.0013 — is refused: no f64 computation on P can bring a variance
//! of 1e13 down to 1e-6.
//!
//! Positive semidefiniteness beyond the diagonal: an accepted operation computes each
//! entry (i, j) to within about the tolerance times √(Pᵢᵢ Pⱼⱼ) of its result, but errors
//! already in P can be amplified by later updates that shrink correlated variances, which
//! no O(n·k) check bounds (a square-root or UDU form of P would). Over 10⁵ random
//! operations with variances from 1e-6 to 1e13 (`tests/psd.rs`), the strict tolerance 1e-9
//! kept the smallest eigenvalue above −1e-6 of the largest (worst −1.8e-7 standard,
//! −1.1e-9 Joseph); the default 1e-6 did not (−0.6): it is chosen so that the pipeline's
//! updates are never refused (their largest ratio is ~7e-9; at 1e-9 two of vslam-map's
//! pipeline tests fail). The strict guard refuses updates that shrink a variance by more
//! than ~10⁴–10⁶ at once (the envelope is pessimistic).
//!
//! # Example: a constant-velocity tracker (no SLAM)
//!
//! A target on a line with state (position, velocity), position fixes, checked against
//! the textbook Kalman filter written out with dense matrices:
//!
//! ```
//! use faer::{mat, Mat};
//! use vslam_ekf::{Block, Ekf, Observations};
//!
//! # fn main() -> Result<(), vslam_ekf::EkfError> {
//! let dt = 0.1_f64;
//! let f = mat![[1.0, dt], [0.0, 1.0]];
//! let q = mat![[dt.powi(3) / 3.0, dt.powi(2) / 2.0], [dt.powi(2) / 2.0, dt]] * faer::Scale(0.5);
//! let h = mat![[1.0, 0.0]];
//! let r = mat![[0.04]];
//! let (x0, p0) = ([0.0, 1.0], mat![[1.0, 0.0], [0.0, 0.25]]);
//!
//! let mut ekf = Ekf::new(&x0, p0.as_ref(), &[])?;
//! let mut obs = Observations::new();
//! // The textbook filter.
//! let (mut x, mut p) = (Mat::from_fn(2, 1, |i, _| x0[i]), p0.clone());
//! for k in 1..=50 {
//!     let z = 0.1 * k as f64 + 0.05 * (k as f64).sin();
//!     // Predict: x ← F x, P ← F P Fᵀ + Q.
//!     let predicted = &f * Mat::from_fn(2, 1, |i, _| ekf.mean()[i]);
//!     ekf.predict(&[predicted[(0, 0)], predicted[(1, 0)]], f.as_ref(), q.as_ref())?;
//!     x = &f * &x;
//!     p = &f * &p * f.transpose() + &q;
//!     // Update with z = H x + v.
//!     obs.clear();
//!     obs.push(&[z - ekf.mean()[0]], &[(Block::Robot, h.as_ref())], r.as_ref())?;
//!     ekf.update(&obs)?;
//!     let s = &h * &p * h.transpose() + &r;
//!     let k_gain = &p * h.transpose() * faer::Scale(1.0 / s[(0, 0)]);
//!     x = &x + &k_gain * faer::Scale(z - (&h * &x)[(0, 0)]);
//!     p = (Mat::<f64>::identity(2, 2) - &k_gain * &h) * &p;
//! }
//! for i in 0..2 {
//!     assert!((ekf.mean()[i] - x[(i, 0)]).abs() < 1e-12);
//!     for j in 0..2 {
//!         assert!((ekf.covariance()[(i, j)] - p[(i, j)]).abs() < 1e-12);
//!     }
//! }
//! # Ok(())
//! # }
//! ```
//!
//! # Example: a robot mapping a landmark
//!
//! A planar robot (x, y, θ) that maps a point landmark with a range–bearing sensor, clones
//! its pose, and marginalizes both again:
//!
//! ```
//! use faer::{mat, Mat};
//! use vslam_ekf::{Block, Ekf, Gate, Observations};
//!
//! # fn main() -> Result<(), vslam_ekf::EkfError> {
//! // Robot at the origin, heading along x, known exactly; θ (index 2) is an angle.
//! let mut ekf = Ekf::new(&[0.0, 0.0, 0.0], Mat::<f64>::zeros(3, 3).as_ref(), &[2])?;
//!
//! // Drive 1 m forward: x' = x + v cos θ T, … (unicycle, seed eq. 3–5).
//! let (v, t, th) = (1.0, 1.0, 0.0_f64);
//! let g = mat![[1.0, 0.0, -v * t * th.sin()], [0.0, 1.0, v * t * th.cos()], [0.0, 0.0, 1.0]];
//! let q = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.01 } else { 0.0 });
//! ekf.predict(&[1.0, 0.0, 0.0], g.as_ref(), q.as_ref())?;
//!
//! // A landmark seen at range 2, bearing 0 enters at (3, 0): L = g(R, z), with
//! // ∂g/∂R and the measurement part G_z R G_zᵀ.
//! let g_r = mat![[1.0, 0.0, 0.0], [0.0, 1.0, 2.0]];
//! let added = mat![[0.01, 0.0], [0.0, 4.0 * 1e-4]];
//! let id = ekf.insert_landmark(&[3.0, 0.0], &[], &[(Block::Robot, g_r.as_ref())], added.as_ref())?;
//!
//! // A clone of the pose, fully correlated with it.
//! let clone = ekf.clone_block(Block::Robot, 0..3)?;
//! assert_eq!(ekf.cov_block(clone, Block::Robot)?, ekf.cov_block(Block::Robot, Block::Robot)?);
//!
//! // Observe the landmark again: z − h(x̂) and the Jacobians of h at the estimate.
//! let mut obs = Observations::new();
//! obs.push(
//!     &[0.05, -0.01],
//!     &[
//!         (Block::Robot, mat![[-1.0, 0.0, 0.0], [0.0, -0.5, -1.0]].as_ref()),
//!         (Block::Id(id), mat![[1.0, 0.0], [0.0, 0.5]].as_ref()),
//!     ],
//!     mat![[0.01, 0.0], [0.0, 1e-4]].as_ref(),
//! )?;
//! let gate = Gate::new(0.99)?;
//! assert!(gate.accepts(ekf.nis(&obs, 0)?, obs.dim())?);
//! let report = ekf.update(&obs)?;
//! assert_eq!(report.step_dof, 2);
//!
//! // The covariance stays symmetric; the clone and the landmark can be marginalized out.
//! let p = ekf.covariance();
//! assert_eq!(p[(0, 3)], p[(3, 0)]);
//! ekf.marginalize(clone)?;
//! ekf.marginalize(id)?;
//! assert_eq!(ekf.dim(), 3);
//! # Ok(())
//! # }
//! ```

mod area;
mod compressed;
mod consider;
mod covariance;
mod error;
mod filter;
mod gating;
mod innovation;
mod kernel;
mod observations;
mod precision;
mod small;
mod storage;
#[cfg(test)]
mod test_rng;
mod types;
mod update;
#[cfg(test)]
mod upper_tests;
mod validate;

pub use area::{Area, BlockEstimate};
pub use compressed::LocalArea;
pub use consider::Held;
pub use covariance::Covariance;
pub use error::{EkfError, Result};
pub use filter::Ekf;
pub use gating::{Gate, chi2_cdf, chi2_quantile};
pub use observations::Observations;
pub use precision::DEFAULT_VARIANCE_ACCURACY;
pub use types::{
    Block, BlockId, BlockKind, IteratedReport, IterationStop, UpdateOptions, UpdateReport,
};
pub use validate::wrap_angle;

pub use faer;
