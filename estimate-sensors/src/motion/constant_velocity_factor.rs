//! The constant-velocity prior on three consecutive SE(2) poses, with the velocity marginalised.
//!
//! With the body twist `ξ₁ = Log(X₀⁻¹ X₁)` over `dt₁` and `ξ₂ = Log(X₁⁻¹ X₂)` over `dt₂`, a
//! constant velocity means `ξ₂ = (dt₂/dt₁) ξ₁`, so the residual is `r = ξ₂ − (dt₂/dt₁) ξ₁`.
//! Noise (*derived*): under white acceleration of PSD `q` the velocity is a Wiener process and
//! `ξ/dt` is its average over each interval; for adjacent intervals
//! `var(v̄₂ − v̄₁) = q (dt₁ + dt₂)/3`, so `cov[r] = diag(q) dt₂² (dt₁ + dt₂)/3` (first order in
//! the rotation over the window; tested by Monte Carlo against
//! [`ConstantVelocity::sample`](super::ConstantVelocity::sample)).

use estimate_core::{Evaluation, Factor, FactorError, Gaussian, Key, NoiseModel, Values};
use estimate_manifold::{LieGroup, SE2};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::odometry::OdometryError;

/// The covariance of the constant-velocity residual for acceleration PSD `q` and intervals
/// `dt1`, `dt2` (see the module documentation).
pub fn constant_velocity_covariance(q: &Vector3<f64>, dt1: f64, dt2: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(q) * (dt2 * dt2 * (dt1 + dt2) / 3.0)
}

/// The three-pose constant-velocity factor.
#[derive(Debug)]
pub struct ConstantVelocityFactor {
    keys: [Key; 3],
    ratio: f64,
    noise: Gaussian,
}

impl ConstantVelocityFactor {
    /// The factor on `(X₀, X₁, X₂)` at stamps with intervals `dt1 = t₁ − t₀`, `dt2 = t₂ − t₁`.
    pub fn new(
        keys: [Key; 3],
        dt1: f64,
        dt2: f64,
        accel_psd: &Vector3<f64>,
    ) -> Result<Self, OdometryError> {
        crate::odometry::check_positive("dt1", dt1)?;
        crate::odometry::check_positive("dt2", dt2)?;
        let cov = constant_velocity_covariance(accel_psd, dt1, dt2);
        let noise = Gaussian::from_covariance_fixed(cov)
            .map_err(|e| OdometryError::Factor(e.to_string()))?;
        Ok(Self {
            keys,
            ratio: dt2 / dt1,
            noise,
        })
    }

    /// The extrapolated pose `X₁ · Exp((dt₂/dt₁) Log(X₀⁻¹ X₁))`: the initial guess for `X₂`.
    pub fn extrapolate(x0: &SE2, x1: &SE2, dt1: f64, dt2: f64) -> SE2 {
        x1.compose(&SE2::exp(&(x0.between(x1).log() * (dt2 / dt1))))
    }
}

impl Factor for ConstantVelocityFactor {
    fn name(&self) -> &str {
        "constant_velocity_se2"
    }

    fn keys(&self) -> &[Key] {
        &self.keys
    }

    fn dim(&self) -> usize {
        3
    }

    fn noise(&self) -> &dyn NoiseModel {
        &self.noise
    }

    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        let x0 = values.get::<SE2, 3>(self.keys[0])?;
        let x1 = values.get::<SE2, 3>(self.keys[1])?;
        let x2 = values.get::<SE2, 3>(self.keys[2])?;
        let (a, ja0, ja1) = x0.between_jac(x1);
        let (b, jb1, jb2) = x1.between_jac(x2);
        let (xa, jla) = a.log_jac();
        let (xb, jlb) = b.log_jac();
        let s = self.ratio;
        let r = xb - xa * s;
        let residual = DVector::from_column_slice(r.as_slice());
        let jacobians = if jacobians {
            let j0 = -(jla * ja0) * s;
            let j1 = jlb * jb1 - (jla * ja1) * s;
            let j2 = jlb * jb2;
            [j0, j1, j2]
                .iter()
                .map(|j| DMatrix::from_column_slice(3, 3, j.as_slice()))
                .collect()
        } else {
            Vec::new()
        };
        Ok(Evaluation {
            residual,
            jacobians,
        })
    }
}
