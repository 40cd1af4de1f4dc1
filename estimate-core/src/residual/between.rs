//! [`BetweenResidual`]: a measured relative value of two variables (odometry, loop closures).

use estimate_manifold::LieGroup;
use nalgebra::{SMatrix, SVector};

use super::Residual2;

/// A relative measurement `Z ≈ Xa⁻¹ Xb`: `r = Log(Z⁻¹ Xa⁻¹ Xb)`, the DESIGN pose-graph residual
/// (GTSAM's `BetweenFactor`, g2o's `EDGE_SE2`/`EDGE_SE3:QUAT` error).
///
/// Analytic right Jacobians, with `E = Z⁻¹ Xa⁻¹ Xb` and `r = Log(E)`:
/// - perturbing `Xb ← Xb Exp(δ)` gives `E Exp(δ)`, so `∂r/∂δb = J_r⁻¹(r)`;
/// - perturbing `Xa ← Xa Exp(δ)` gives `Z⁻¹ Exp(−δ) Xa⁻¹ Xb = E · Exp(−Ad(Xb⁻¹ Xa) δ)`, so
///   `∂r/∂δa = −J_r⁻¹(r) · Ad(Xb⁻¹ Xa)`.
///
/// (Solà et al. 2018, eqs. 160, 165-166 and 181 chained.) Both are verified against central
/// differences in the tests.
#[derive(Debug, Clone, PartialEq)]
pub struct BetweenResidual<G, const D: usize> {
    measured: G,
    name: String,
}

impl<G: LieGroup<D>, const D: usize> BetweenResidual<G, D> {
    /// A relative measurement `measured = Z`, named `between_<group>` ("between_se2").
    #[must_use]
    pub fn new(measured: G) -> Self {
        Self {
            measured,
            name: format!("between_{}", G::NAME.to_ascii_lowercase()),
        }
    }

    /// The same residual with another name for messages.
    #[must_use]
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The measured relative value `Z`.
    #[must_use]
    pub fn measured(&self) -> &G {
        &self.measured
    }
}

impl<G: LieGroup<D>, const D: usize> Residual2<D, D, D> for BetweenResidual<G, D> {
    type A = G;
    type B = G;

    fn name(&self) -> &str {
        &self.name
    }

    fn residual(&self, a: &G, b: &G) -> SVector<f64, D> {
        self.measured.between(&a.between(b)).log()
    }

    fn jacobians(&self, a: &G, b: &G) -> Option<(SMatrix<f64, D, D>, SMatrix<f64, D, D>)> {
        let r = self.residual(a, b);
        let jr_inv = G::right_jacobian_inv(&r);
        let j_a = -jr_inv * b.between(a).adjoint();
        Some((j_a, jr_inv))
    }
}
