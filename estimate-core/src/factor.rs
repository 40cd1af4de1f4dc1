//! [`Factor`]: a residual over one or more variables, its Jacobians and its noise model — the one
//! thing every sensor model produces and every backend consumes.
//!
//! A factor with residual `r(x₁..x_k)`, noise covariance `Σ = (Rᵀ R)⁻¹` (so `R` is the square-root
//! information) and robust kernel `ρ` has the cost `½ ρ(‖R r‖²)` (`½ ‖R r‖²` without a kernel,
//! the convention GTSAM's `graph.error` reports and half of g2o's χ²).
//!
//! Backends use it in three ways:
//! - the graph optimisers call [`Factor::linearize`] for the whitened, robust-reweighted
//!   system `A δ ≈ −b`;
//! - the EKF calls [`Factor::evaluate`] for the raw residual and Jacobians and reads the
//!   covariance from [`Factor::noise`];
//! - everyone calls [`Factor::error`] for the cost.

use nalgebra::{DMatrix, DVector};

use crate::{Key, NoiseModel, RobustKernel, Values, ValuesError};

/// The raw (unwhitened) residual of a factor and, if requested, one Jacobian per key
/// (`residual dim × variable dof`, with respect to a right perturbation of that variable).
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `r(x)`.
    pub residual: DVector<f64>,
    /// `∂r/∂δ_k` for each key `k`, in the factor's key order; empty when not requested.
    pub jacobians: Vec<DMatrix<f64>>,
}

/// The whitened, robust-reweighted linearisation of a factor: `√w · R · r` and `√w · R · J_k`
/// (w the robust weight at the current residual), ready to be stacked into a least-squares system.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearization {
    /// The whitened residual `b`.
    pub residual: DVector<f64>,
    /// The whitened Jacobians `A_k`, one per key.
    pub jacobians: Vec<DMatrix<f64>>,
}

/// Why a factor could not be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FactorError {
    /// A variable the factor reads is missing or has another type.
    #[error(transparent)]
    Values(#[from] ValuesError),
    /// The residual or a Jacobian is NaN or infinite at these values.
    #[error("factor {factor} on {keys:?}: non-finite {what} at the current values")]
    NonFinite {
        /// The factor's name.
        factor: String,
        /// The keys it touches.
        keys: Vec<Key>,
        /// "residual" or "jacobian".
        what: &'static str,
    },
    /// The residual length does not match the noise model.
    #[error("factor {factor}: residual has dimension {residual} but the noise model {noise}")]
    Dimension {
        /// The factor's name.
        factor: String,
        /// Residual dimension.
        residual: usize,
        /// Noise-model dimension.
        noise: usize,
    },
}

/// A residual over variables in [`Values`], with a noise model and an optional robust kernel.
///
/// Object-safe, so graphs hold `Box<dyn Factor>` of any mix of types. Most factors are written
/// through the typed [`Residual1`](crate::Residual1) / [`Residual2`](crate::Residual2) traits and
/// wrapped in [`UnaryFactor`](crate::UnaryFactor) / [`BinaryFactor`](crate::BinaryFactor), which
/// implement this trait (with a finite-difference fallback when no analytic Jacobian is given).
pub trait Factor: core::fmt::Debug + Send + Sync {
    /// A short name for messages ("between_se2", "gnss_position", ...).
    fn name(&self) -> &str;

    /// The variables this factor reads, in the order of [`Evaluation::jacobians`].
    fn keys(&self) -> &[Key];

    /// The residual dimension.
    fn dim(&self) -> usize;

    /// The noise model (whitening and covariance).
    fn noise(&self) -> &dyn NoiseModel;

    /// The robust kernel, if any.
    fn robust(&self) -> Option<&dyn RobustKernel> {
        None
    }

    /// The raw residual and, if `jacobians` is true, its Jacobians at `values`.
    ///
    /// # Errors
    /// [`FactorError::Values`] when a key is missing or mistyped.
    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError>;

    /// The cost `½ ρ(‖R r‖²)` at `values`.
    ///
    /// # Errors
    /// As [`evaluate`](Self::evaluate), plus [`FactorError::NonFinite`].
    fn error(&self, values: &Values) -> Result<f64, FactorError> {
        let eval = self.evaluate(values, false)?;
        let d2 = self.noise().squared_mahalanobis(&eval.residual);
        if !d2.is_finite() {
            return Err(FactorError::NonFinite {
                factor: self.name().to_owned(),
                keys: self.keys().to_vec(),
                what: "residual",
            });
        }
        Ok(0.5 * self.robust().map_or(d2, |k| k.loss(d2)))
    }

    /// The whitened and robust-reweighted residual and Jacobians at `values`.
    ///
    /// # Errors
    /// As [`evaluate`](Self::evaluate), plus [`FactorError::NonFinite`] and
    /// [`FactorError::Dimension`].
    fn linearize(&self, values: &Values) -> Result<Linearization, FactorError> {
        let Evaluation {
            mut residual,
            mut jacobians,
        } = self.evaluate(values, true)?;
        let noise = self.noise();
        if residual.len() != noise.dim() {
            return Err(FactorError::Dimension {
                factor: self.name().to_owned(),
                residual: residual.len(),
                noise: noise.dim(),
            });
        }
        noise.whiten(&mut residual);
        for j in &mut jacobians {
            noise.whiten_jacobian(j);
        }
        if let Some(kernel) = self.robust() {
            let w = kernel.weight(residual.norm_squared()).sqrt();
            residual *= w;
            for j in &mut jacobians {
                *j *= w;
            }
        }
        let finite = residual.iter().all(|v| v.is_finite());
        if !finite {
            return Err(FactorError::NonFinite {
                factor: self.name().to_owned(),
                keys: self.keys().to_vec(),
                what: "residual",
            });
        }
        if !jacobians.iter().all(|j| j.iter().all(|v| v.is_finite())) {
            return Err(FactorError::NonFinite {
                factor: self.name().to_owned(),
                keys: self.keys().to_vec(),
                what: "jacobian",
            });
        }
        Ok(Linearization {
            residual,
            jacobians,
        })
    }
}
