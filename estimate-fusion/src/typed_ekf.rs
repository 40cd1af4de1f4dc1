//! [`TypedEkf`]: the error-state EKF on one state of a known Lie group, statically typed — the
//! state `X ∈ M` and its covariance `P` an `SMatrix<D, D>` in the right-perturbation tangent
//! (`X = X̂ ⊕ δ = X̂ · Exp(δ)`, `δ ~ N(0, P)`) — for library users who write their own estimator
//! in Rust (the way manif or `kalman` crate users do) and want the dynamic [`Ekf`](crate::Ekf)'s
//! equations without its `Box<dyn Factor>`, [`Values`](estimate_core::Values) and dynamic layout.
//!
//! It consumes the sensors' typed residuals directly — [`Residual2`] for the motion,
//! [`Residual1`] for the measurement, the traits the [`BinaryFactor`](estimate_core::BinaryFactor)
//! and [`UnaryFactor`](estimate_core::UnaryFactor) wrappers turn into factors — with the noise
//! covariance of the residual as a fixed-size matrix, and runs the dynamic filter's fixed-size
//! Kalman kernel (`ekf/kalman.rs`). On the same model it gives the dynamic filter's estimate and
//! covariance (`tests/typed_ekf.rs`, to 1e-12) with nothing on the heap.
//!
//! **Prediction from a motion residual** `r(X, X')` (an odometry [`BetweenResidual`]
//! `r = Log(Z⁻¹ X⁻¹ X')`, any motion model): as the dynamic filter predicts from a factor, `X'` is
//! refined by Gauss-Newton on `r(X̂, ·)` from the current estimate (or a given guess; at most
//! [`PREDICTION_ITERATIONS`] steps) until `r ≈ 0` — for the between residual the first step
//! lands on `X̂ · Z` —, then with `J = ∂r/∂δ`, `J' = ∂r/∂δ'` (square, invertible) and `Σ` the
//! residual's noise covariance, `0 ≈ J δ + J' δ' + w` gives the transition `F = −J'⁻¹ J` and
//! `P' = F P Fᵀ + J'⁻¹ Σ J'⁻ᵀ`. [`TypedEkf::predict_between`] is the same for odometry in
//! closed form (`X' = X̂ · Z`, `F = Ad(Z⁻¹)`). [`TypedEkf::predict_with`] takes a user's own motion model as
//! the new mean, its transition Jacobian `F = ∂δ'/∂δ` and process noise `Q`: `P' = F P Fᵀ + Q`.
//!
//! **Update from a measurement residual** `r(X)` with noise covariance `R`: `H = ∂r/∂δ`,
//! `S = H P Hᵀ + R`, `d² = rᵀ S⁻¹ r` compared with the [`Gate`] (default: the 99 % χ² quantile
//! of the residual dimension; per residual name configurable), `K = P Hᵀ S⁻¹`, `δ = −K r`
//! (Bakirci et al., eqs. 30-31 with `μ − a x⁻ = −r`), `X ← X ⊕ δ`, the Joseph form
//! `P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ` (Bakirci et al., eq. 32), then the covariance reset
//! `P ← J_r(δ) P J_r(δ)ᵀ` that re-expresses the error at the moved estimate (see
//! [`ekf::transport`](crate::ekf::transport)), symmetrised.
//!
//! A residual without an analytic Jacobian is differentiated by central differences, as the
//! factor wrappers do. Covariances are given as [`Covariance`]s, validated once when built
//! (finite, symmetric, positive definite), as the dynamic filter's noise models are. A non-finite
//! residual or Jacobian, a singular `J'` or a step that would make the state non-finite is a
//! [`TypedEkfError`]; a gated measurement is [`UpdateOutcome::Gated`]. In every case but
//! [`UpdateOutcome::Accepted`] the filter is left as it was.

mod covariance;

use estimate_core::{BetweenResidual, Residual1, Residual2};
use estimate_manifold::LieGroup;
use estimate_manifold::numerical::{DEFAULT_STEP, jacobian_to_vector};
use nalgebra::SMatrix;

use crate::ekf::PREDICTION_ITERATIONS;
use crate::ekf::kalman::FixedGain;
use crate::gating::Gate;

pub use covariance::Covariance;

/// The prediction's Gauss-Newton stops when `max |r| ≤ PREDICTION_TOLERANCE · (1 + max |r|)`
/// (the dynamic filter's test).
const PREDICTION_TOLERANCE: f64 = 1e-14;

/// The error-state EKF on one state `X ∈ M` of a Lie group with tangent dimension `D`. See the
/// [module documentation](self) for the equations.
///
/// # Example
/// ```
/// use estimate_core::{BetweenResidual, PriorResidual};
/// use estimate_fusion::typed_ekf::Covariance;
/// use estimate_fusion::{TypedEkf, UpdateOutcome};
/// use estimate_manifold::{LieGroup, SE2};
///
/// let mut ekf = TypedEkf::new(SE2::identity(), Covariance::from_sigmas([0.1, 0.1, 0.01])?)?;
/// // Odometry: one metre forward.
/// let odometry = BetweenResidual::new(SE2::new(1.0, 0.0, 0.0));
/// let q = Covariance::from_sigmas([0.05, 0.05, 0.01])?;
/// ekf.predict_between(&odometry, &q)?;
/// assert!((ekf.state().x() - 1.0).abs() < 1e-12);
/// // A pose fix.
/// let fix = PriorResidual::new(SE2::new(1.1, 0.0, 0.0));
/// let outcome = ekf.update(&fix, &Covariance::from_sigmas([0.1; 3])?)?;
/// assert!(matches!(outcome, UpdateOutcome::Accepted { .. }));
/// assert!(ekf.state().x() > 1.0 && ekf.state().x() < 1.1);
/// assert!(ekf.covariance()[(0, 0)] < 0.01);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct TypedEkf<M: LieGroup<D>, const D: usize> {
    x: M,
    p: SMatrix<f64, D, D>,
    gate: Gate,
}

/// What [`TypedEkf::update`] did with a measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use]
pub enum UpdateOutcome {
    /// Applied; `d2` the innovation distance `rᵀ S⁻¹ r`.
    Accepted {
        /// The squared Mahalanobis distance of the innovation.
        d2: f64,
    },
    /// Not applied: `d2` above the gate's `threshold` (the filter is unchanged).
    Gated {
        /// The squared Mahalanobis distance of the innovation.
        d2: f64,
        /// The gate it exceeded.
        threshold: f64,
    },
}

/// Why a [`TypedEkf`] step was not applied (the filter is unchanged).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TypedEkfError {
    /// An input or intermediate value is NaN or infinite.
    #[error("typed EKF: {input}: {what} is not finite")]
    NonFinite {
        /// The residual's name, or the constructor argument.
        input: String,
        /// What is not finite.
        what: &'static str,
    },
    /// A covariance (a [`Covariance`], or `S = H P Hᵀ + R`) is not symmetric positive definite.
    #[error("typed EKF: {input}: {what} is not symmetric positive definite")]
    NotPositiveDefinite {
        /// The residual's name, or the constructor argument.
        input: String,
        /// Which covariance.
        what: &'static str,
    },
    /// The motion residual's Jacobian on the new state, `J' = ∂r/∂δ'`, is singular.
    #[error(
        "typed EKF: {input}: the Jacobian on the new state is singular, so the motion residual does not determine the predicted state"
    )]
    Singular {
        /// The motion residual's name.
        input: String,
    },
}

impl<M: LieGroup<D>, const D: usize> TypedEkf<M, D> {
    /// A filter at `x` with covariance `p` (in the right-perturbation tangent at `x`) and the
    /// default gate (the 99 % χ² quantile of each residual's dimension).
    ///
    /// # Errors
    /// [`TypedEkfError::NonFinite`] when `x` (its `Log`) is not finite.
    pub fn new(x: M, p: Covariance<D>) -> Result<Self, TypedEkfError> {
        if !finite(x.log().as_slice()) {
            return Err(TypedEkfError::NonFinite {
                input: "initial state".into(),
                what: "the state's Log",
            });
        }
        Ok(Self {
            x,
            p: *p.matrix(),
            gate: Gate::default(),
        })
    }

    /// The same filter with another gate.
    #[must_use]
    pub fn with_gate(mut self, gate: Gate) -> Self {
        self.gate = gate;
        self
    }

    /// The estimate `X̂`.
    #[must_use]
    pub fn state(&self) -> &M {
        &self.x
    }

    /// The covariance of the error `δ` in the tangent at `X̂`.
    #[must_use]
    pub fn covariance(&self) -> &SMatrix<f64, D, D> {
        &self.p
    }

    /// The gate.
    #[must_use]
    pub fn gate(&self) -> &Gate {
        &self.gate
    }

    /// Predicts from the motion residual `r(X, X')` with noise covariance `noise`, Gauss-Newton
    /// on `X'` starting from the current estimate (see the [module documentation](self)).
    ///
    /// # Errors
    /// As [`predict_from`](Self::predict_from).
    pub fn predict<Z>(&mut self, motion: &Z, noise: &Covariance<D>) -> Result<(), TypedEkfError>
    where
        Z: Residual2<D, D, D, A = M, B = M>,
    {
        self.predict_from(motion, noise, self.x)
    }

    /// Predicts from odometry, the [`BetweenResidual`] `r = Log(Z⁻¹ X⁻¹ X')` with noise
    /// covariance `noise`, in closed form: the solution of `r(X̂, X') = 0` is `X' = X̂ · Z`, where
    /// `r = 0` makes the residual's Jacobians `J' = J_r⁻¹(0) = I` and `J = −Ad(X'⁻¹ X̂) = −Ad(Z⁻¹)`,
    /// so `F = Ad(Z⁻¹)` and `P' = F P Fᵀ + Σ` — what [`predict`](Self::predict) (and the dynamic
    /// filter) reach by Gauss-Newton, to rounding, at the cost of one composition
    /// ([`LieGroup::compose_jac`], Solà et al. 2018, eqs. 165-166).
    ///
    /// # Errors
    /// [`TypedEkfError::NonFinite`] for a non-finite odometry or predicted covariance.
    pub fn predict_between(
        &mut self,
        odometry: &BetweenResidual<M, D>,
        noise: &Covariance<D>,
    ) -> Result<(), TypedEkfError> {
        let non_finite = |what| TypedEkfError::NonFinite {
            input: odometry.name().to_owned(),
            what,
        };
        if !finite(odometry.measured().log().as_slice()) {
            return Err(non_finite("the measured odometry"));
        }
        let (next, f, _) = self.x.compose_jac(odometry.measured());
        let p = symmetrised(f * self.p * f.transpose() + noise.matrix());
        if !finite(p.as_slice()) {
            return Err(non_finite("the predicted covariance"));
        }
        self.x = next;
        self.p = p;
        Ok(())
    }

    /// As [`predict`](Self::predict), the Gauss-Newton on `X'` starting from `guess` (as the
    /// dynamic filter starts from a sensor's initial guess).
    ///
    /// # Errors
    /// [`TypedEkfError::NonFinite`] for a non-finite residual, Jacobian or predicted covariance,
    /// [`TypedEkfError::Singular`] when `∂r/∂δ'` cannot be inverted.
    pub fn predict_from<Z>(
        &mut self,
        motion: &Z,
        noise: &Covariance<D>,
        guess: M,
    ) -> Result<(), TypedEkfError>
    where
        Z: Residual2<D, D, D, A = M, B = M>,
    {
        let name = || motion.name().to_owned();
        let mut next = guess;
        let mut iterations = 0;
        let (j_prev, j_new_inv) = loop {
            let r = motion.residual(&self.x, &next);
            let (j_prev, j_new) = motion.jacobians(&self.x, &next).unwrap_or_else(|| {
                (
                    jacobian_to_vector(|a: &M| motion.residual(a, &next), &self.x, DEFAULT_STEP),
                    jacobian_to_vector(|b: &M| motion.residual(&self.x, b), &next, DEFAULT_STEP),
                )
            });
            if !(finite(r.as_slice()) && finite(j_prev.as_slice()) && finite(j_new.as_slice())) {
                return Err(TypedEkfError::NonFinite {
                    input: name(),
                    what: "the motion residual or its Jacobians",
                });
            }
            let Some(j_new_inv) = j_new.try_inverse().filter(|m| finite(m.as_slice())) else {
                return Err(TypedEkfError::Singular { input: name() });
            };
            let size = r.amax();
            if size <= PREDICTION_TOLERANCE * (1.0 + size) || iterations == PREDICTION_ITERATIONS {
                break (j_prev, j_new_inv);
            }
            next = next.plus(&(-(j_new_inv * r)));
            iterations += 1;
        };
        let f = -(j_new_inv * j_prev);
        let p = symmetrised(
            f * (self.p * f.transpose()) + j_new_inv * noise.matrix() * j_new_inv.transpose(),
        );
        if !finite(p.as_slice()) {
            return Err(TypedEkfError::NonFinite {
                input: name(),
                what: "the predicted covariance",
            });
        }
        self.x = next;
        self.p = p;
        Ok(())
    }

    /// Predicts with a user's own motion model: the new estimate `x_new = f(X̂)`, the transition
    /// Jacobian `f_jac = ∂δ'/∂δ` and the process noise `q` in the tangent at `x_new`:
    /// `P' = F P Fᵀ + Q`.
    ///
    /// # Errors
    /// [`TypedEkfError::NonFinite`] for a non-finite `x_new` (its `Log`), `f_jac` or predicted
    /// covariance.
    pub fn predict_with(
        &mut self,
        x_new: M,
        f_jac: &SMatrix<f64, D, D>,
        q: &Covariance<D>,
    ) -> Result<(), TypedEkfError> {
        const INPUT: &str = "predict_with";
        if !(finite(x_new.log().as_slice()) && finite(f_jac.as_slice())) {
            return Err(TypedEkfError::NonFinite {
                input: INPUT.into(),
                what: "the new state or the transition Jacobian",
            });
        }
        let p = symmetrised(f_jac * self.p * f_jac.transpose() + q.matrix());
        if !finite(p.as_slice()) {
            return Err(TypedEkfError::NonFinite {
                input: INPUT.into(),
                what: "the predicted covariance",
            });
        }
        self.x = x_new;
        self.p = p;
        Ok(())
    }

    /// Updates with the measurement residual `r(X)` of noise covariance `noise`: gate, Joseph
    /// form, `X ← X ⊕ δ` and the covariance reset (see the [module documentation](self)).
    ///
    /// # Errors
    /// [`TypedEkfError::NonFinite`] for a non-finite residual, Jacobian, innovation distance or
    /// update, [`TypedEkfError::NotPositiveDefinite`] when `S = H P Hᵀ + R` is not positive
    /// definite.
    pub fn update<Z, const R: usize>(
        &mut self,
        measurement: &Z,
        noise: &Covariance<R>,
    ) -> Result<UpdateOutcome, TypedEkfError>
    where
        Z: Residual1<D, R, A = M>,
    {
        let name = measurement.name();
        let non_finite = |what| TypedEkfError::NonFinite {
            input: name.to_owned(),
            what,
        };
        let r = measurement.residual(&self.x);
        if !finite(r.as_slice()) {
            return Err(non_finite("the residual (a NaN measurement?)"));
        }
        let h = measurement.jacobian(&self.x).unwrap_or_else(|| {
            jacobian_to_vector(|x: &M| measurement.residual(x), &self.x, DEFAULT_STEP)
        });
        if !finite(h.as_slice()) {
            return Err(non_finite("the Jacobian"));
        }
        let gain =
            FixedGain::<D, R>::from_fixed(self.p, h, *noise.matrix(), r).ok_or_else(|| {
                TypedEkfError::NotPositiveDefinite {
                    input: name.to_owned(),
                    what: "the innovation covariance S = H P Hᵀ + R",
                }
            })?;
        let d2 = gain.d2();
        if !d2.is_finite() {
            return Err(non_finite("the innovation distance"));
        }
        if let Some(threshold) = self.gate.threshold(name, R)
            && d2 > threshold
        {
            return Ok(UpdateOutcome::Gated { d2, threshold });
        }
        let delta = gain.step();
        let mut p = gain.joseph();
        if !(finite(delta.as_slice()) && finite(p.as_slice())) {
            return Err(non_finite("the update"));
        }
        let x = self.x.plus(&delta);
        if delta.iter().any(|v| *v != 0.0) {
            let j = M::right_jacobian(&delta);
            p = symmetrised(j * p * j.transpose());
        }
        self.x = x;
        self.p = p;
        Ok(UpdateOutcome::Accepted { d2 })
    }
}

/// Whether every value is finite.
pub(crate) fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// `(C + Cᵀ) / 2`.
fn symmetrised<const N: usize>(c: SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (c + c.transpose()) * 0.5
}
