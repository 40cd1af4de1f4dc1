//! [`PoseBetween`]: the pose-graph relative-pose factor with analytic Jacobians, specialised for
//! speed (fixed-size, no allocation in [`PoseBetween::cost`] and [`PoseBetween::linearize_fixed`]).
//!
//! For a measurement `Z` of `Xi⁻¹ Xj` with information `Ω = RᵀR` (DESIGN.md):
//!
//! ```text
//! E = Z⁻¹ · Xi⁻¹ · Xj,     r = Log(E),     cost = ½ rᵀ Ω r = ½ ‖R r‖²
//! ∂r/∂δj = J_r⁻¹(r)
//! ∂r/∂δi = −J_r⁻¹(r) · Ad(Xj⁻¹ · Xi)
//! ```
//!
//! The second line is `Log(E · Exp(δ)) ≈ r + J_r⁻¹(r) δ` (Solà et al. 2018, eq. 76); the third
//! follows from `Exp(−δ) · Xi⁻¹Xj = Xi⁻¹Xj · Exp(−Ad(Xj⁻¹Xi) δ)`, i.e. perturbing `Xi` on the right
//! perturbs `E` on the right by `−Ad(E⁻¹Z⁻¹) δ = −Ad(Xj⁻¹Xi) δ`. The tests check both against
//! central differences.

use estimate_core::{
    Evaluation, Factor, FactorError, Gaussian, Key, Linearization, NoiseError, NoiseModel, Values,
};
use estimate_manifold::LieGroup;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// A relative-pose factor between two poses of the Lie group `G` (SE(2) with `D = 3`, SE(3)
/// with `D = 6`), cost `½ ‖R Log(Z⁻¹ Xi⁻¹ Xj)‖²`.
#[derive(Debug, Clone)]
pub struct PoseBetween<G: LieGroup<D>, const D: usize> {
    keys: [Key; 2],
    measurement: G,
    measurement_inv: G,
    sqrt_information: SMatrix<f64, D, D>,
    noise: Gaussian,
    name: &'static str,
}

/// The SE(2) pose-graph edge.
pub type BetweenSE2 = PoseBetween<estimate_manifold::SE2, 3>;
/// The SE(3) pose-graph edge.
pub type BetweenSE3 = PoseBetween<estimate_manifold::SE3, 6>;

impl<G: LieGroup<D>, const D: usize> PoseBetween<G, D> {
    /// The factor for measurement `measurement ≈ Xi⁻¹ Xj` from key `i` to key `j` with
    /// information matrix `information` (`D × D`, symmetric positive definite, tangent order of
    /// the group).
    ///
    /// # Errors
    /// [`NoiseError`] when the information matrix is not `D × D`, not finite, not symmetric or
    /// not positive definite.
    pub fn new(
        i: Key,
        j: Key,
        measurement: G,
        information: &DMatrix<f64>,
    ) -> Result<Self, NoiseError> {
        let noise = Gaussian::from_information(&information.clone())?;
        if noise.dim() != D {
            return Err(NoiseError::Dimension {
                what: "information rows".to_owned(),
                expected: D,
                found: noise.dim(),
            });
        }
        // R with RᵀR = Ω: the noise model's square-root information (upper triangular).
        let r = noise.as_sqrt_information();
        let sqrt_information = SMatrix::<f64, D, D>::from_fn(|a, b| r[(a, b)]);
        Ok(Self {
            keys: [i, j],
            measurement,
            measurement_inv: measurement.inverse(),
            sqrt_information,
            noise,
            name: match D {
                3 => "between_se2",
                6 => "between_se3",
                _ => "between",
            },
        })
    }

    /// The measurement `Z`.
    #[must_use]
    pub fn measurement(&self) -> &G {
        &self.measurement
    }

    /// The square-root information `R` (`RᵀR = Ω`).
    #[must_use]
    pub fn sqrt_information(&self) -> &SMatrix<f64, D, D> {
        &self.sqrt_information
    }

    /// The raw residual `Log(Z⁻¹ Xi⁻¹ Xj)`.
    #[must_use]
    pub fn residual(&self, xi: &G, xj: &G) -> SVector<f64, D> {
        self.measurement_inv.compose(&xi.between(xj)).log()
    }

    /// The raw residual and its analytic Jacobians `(r, ∂r/∂δi, ∂r/∂δj)`.
    #[must_use]
    pub fn residual_jacobians(
        &self,
        xi: &G,
        xj: &G,
    ) -> (SVector<f64, D>, SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
        let r = self.residual(xi, xj);
        let jr_inv = G::right_jacobian_inv(&r);
        let ji = -(jr_inv * xj.between(xi).adjoint());
        (r, ji, jr_inv)
    }

    /// `½ ‖R r‖²` at the two poses.
    #[must_use]
    pub fn cost(&self, xi: &G, xj: &G) -> f64 {
        0.5 * (self.sqrt_information * self.residual(xi, xj)).norm_squared()
    }

    /// The whitened residual and Jacobians `(R r, R ∂r/∂δi, R ∂r/∂δj)`.
    #[must_use]
    pub fn linearize_fixed(
        &self,
        xi: &G,
        xj: &G,
    ) -> (SVector<f64, D>, SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
        let (r, ji, jj) = self.residual_jacobians(xi, xj);
        let s = &self.sqrt_information;
        (s * r, s * ji, s * jj)
    }

    fn poses<'v>(&self, values: &'v Values) -> Result<(&'v G, &'v G), FactorError> {
        Ok((
            values.get::<G, D>(self.keys[0])?,
            values.get::<G, D>(self.keys[1])?,
        ))
    }

    fn non_finite(&self, what: &'static str) -> FactorError {
        FactorError::NonFinite {
            factor: self.name.to_owned(),
            keys: self.keys.to_vec(),
            what,
        }
    }
}

fn to_dvector<const D: usize>(v: &SVector<f64, D>) -> DVector<f64> {
    DVector::from_column_slice(v.as_slice())
}

fn to_dmatrix<const D: usize>(m: &SMatrix<f64, D, D>) -> DMatrix<f64> {
    DMatrix::from_column_slice(D, D, m.as_slice())
}

impl<G: LieGroup<D>, const D: usize> Factor for PoseBetween<G, D> {
    fn name(&self) -> &str {
        self.name
    }

    fn keys(&self) -> &[Key] {
        &self.keys
    }

    fn dim(&self) -> usize {
        D
    }

    fn noise(&self) -> &dyn NoiseModel {
        &self.noise
    }

    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        let (xi, xj) = self.poses(values)?;
        if jacobians {
            let (r, ji, jj) = self.residual_jacobians(xi, xj);
            Ok(Evaluation {
                residual: to_dvector(&r),
                jacobians: vec![to_dmatrix(&ji), to_dmatrix(&jj)],
            })
        } else {
            Ok(Evaluation {
                residual: to_dvector(&self.residual(xi, xj)),
                jacobians: Vec::new(),
            })
        }
    }

    fn error(&self, values: &Values) -> Result<f64, FactorError> {
        let (xi, xj) = self.poses(values)?;
        let c = self.cost(xi, xj);
        if c.is_finite() {
            Ok(c)
        } else {
            Err(self.non_finite("residual"))
        }
    }

    fn linearize(&self, values: &Values) -> Result<Linearization, FactorError> {
        let (xi, xj) = self.poses(values)?;
        let (b, ai, aj) = self.linearize_fixed(xi, xj);
        if !b.iter().all(|v| v.is_finite()) {
            return Err(self.non_finite("residual"));
        }
        if !ai.iter().chain(aj.iter()).all(|v| v.is_finite()) {
            return Err(self.non_finite("jacobian"));
        }
        Ok(Linearization {
            residual: to_dvector(&b),
            jacobians: vec![to_dmatrix(&ai), to_dmatrix(&aj)],
        })
    }
}
