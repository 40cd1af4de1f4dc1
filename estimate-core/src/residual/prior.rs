//! [`PriorResidual`]: a measured value of one variable.

use estimate_manifold::LieGroup;
use nalgebra::{SMatrix, SVector};

use super::Residual1;

/// A prior (direct measurement) `Z` on a group-valued variable: `r = Log(Z⁻¹ X) = X ⊖ Z`, with
/// the analytic right Jacobian `∂r/∂δ = J_r⁻¹(r)` (Solà et al. 2018, eq. 181).
///
/// Its noise model is a covariance in the tangent space at `Z` (GTSAM's `PriorFactor`).
#[derive(Debug, Clone, PartialEq)]
pub struct PriorResidual<G, const D: usize> {
    measured: G,
    name: String,
}

impl<G: LieGroup<D>, const D: usize> PriorResidual<G, D> {
    /// A prior at `measured`, named `prior_<group>` ("prior_se2").
    #[must_use]
    pub fn new(measured: G) -> Self {
        Self {
            measured,
            name: format!("prior_{}", G::NAME.to_ascii_lowercase()),
        }
    }

    /// The same prior with another name for messages.
    #[must_use]
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The measured value `Z`.
    #[must_use]
    pub fn measured(&self) -> &G {
        &self.measured
    }
}

impl<G: LieGroup<D>, const D: usize> Residual1<D, D> for PriorResidual<G, D> {
    type A = G;

    fn name(&self) -> &str {
        &self.name
    }

    fn residual(&self, x: &G) -> SVector<f64, D> {
        self.measured.between(x).log()
    }

    fn jacobian(&self, x: &G) -> Option<SMatrix<f64, D, D>> {
        Some(G::right_jacobian_inv(&self.residual(x)))
    }
}
