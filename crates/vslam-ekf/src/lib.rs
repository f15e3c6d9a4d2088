//! # vslam-ekf
//!
//! A generic extended Kalman filter over a robot block and landmark blocks, with one dense
//! symmetric [faer] covariance, for EKF-SLAM. It knows no sensor: models live in the
//! caller's crate and feed the filter with linearized blocks (innovation, Jacobian with
//! respect to the robot block, Jacobian with respect to one landmark block, noise).
//!
//! - [`Ekf::predict`] touches only the robot rows and columns: O(n).
//! - [`Ekf::update`] and [`Ekf::update_block`] gather P Hᵀ from the two non-zero column
//!   blocks of each observation, factorize the small S by Cholesky, and apply
//!   P ← P − K S Kᵀ as one symmetric rank-k pass over P, with no n×n temporary; the
//!   block form stacks all the observations of a step into one pass. The Joseph form is
//!   an option ([`UpdateOptions`]). P stays exactly (bit-for-bit) symmetric.
//! - [`Ekf::insert_landmark`] adds a block with cross-covariances from the inverse model's
//!   Jacobians (amortized O(n): geometric capacity growth); [`Ekf::remove_landmark`] is
//!   exact marginalization, in place.
//! - [`chi2_quantile`] and [`Gate`] gate innovations by their NIS.
//!
//! Every mutating call validates its input first and leaves the filter unchanged when it
//! returns an [`EkfError`].
//!
//! # Example
//!
//! A planar robot (x, y, θ) that maps a point landmark with a range–bearing sensor:
//!
//! ```
//! use faer::{mat, Mat};
//! use vslam_ekf::{Block, Ekf, Gate, Observation};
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
//! // Observe it again: z − h(x̂) and the Jacobians of h at the estimate.
//! let obs = Observation::new(
//!     id,
//!     vec![0.05, -0.01],
//!     mat![[-1.0, 0.0, 0.0], [0.0, -0.5, -1.0]],
//!     mat![[1.0, 0.0], [0.0, 0.5]],
//!     mat![[0.01, 0.0], [0.0, 1e-4]],
//! )?;
//! let gate = Gate::new(0.99)?;
//! assert!(gate.accepts(ekf.nis(&obs)?, obs.dim())?);
//! let report = ekf.update(&obs)?;
//! assert_eq!(report.nis.len(), 1);
//!
//! // The covariance stays symmetric, and the landmark can be marginalized out.
//! let p = ekf.covariance();
//! assert_eq!(p[(0, 3)], p[(3, 0)]);
//! ekf.remove_landmark(id)?;
//! assert_eq!(ekf.dim(), 3);
//! # Ok(())
//! # }
//! ```

mod error;
mod filter;
mod gating;
mod kernel;
mod storage;
mod types;
mod validate;

pub use error::{EkfError, Result};
pub use filter::Ekf;
pub use gating::{Gate, chi2_cdf, chi2_quantile};
pub use types::{Block, LandmarkId, Observation, UpdateOptions, UpdateReport};
pub use validate::wrap_angle;

pub use faer;
