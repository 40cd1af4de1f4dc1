//! Robust kernels (M-estimators): the [`RobustKernel`] trait on the squared whitened distance and
//! its implementations, with [`RobustConfig`] to pick one from the CLI (`huber:1.345`) or config
//! (`{ kind = "huber", param = 1.345 }`).
//!
//! The table of kernels and their relation to GTSAM is on [`RobustKernel`].

mod config;
mod kernels;

pub use config::{RobustConfig, RobustKind};
pub use kernels::{Cauchy, Dcs, GemanMcClure, Huber, Tukey, Welsch};

/// A robust kernel on the squared whitened distance `s = d²`.
///
/// A kernel is written on `s = d² = ‖R r‖²`, the squared whitened residual norm. A factor's cost
/// is `½ ρ(s)`, and its linearisation is scaled by `√w` with the IRLS weight `w = ρ'(s)`, so that
/// the Gauss-Newton step of the scaled system is the IRLS step. Every kernel has `ρ(s) ≈ s` and
/// `w ≈ 1` near `s = 0`, so inliers cost the same `½ d²` as without a kernel.
///
/// | kernel | loss `ρ(s)` | weight `w(s) = ρ'(s)` |
/// |---|---|---|
/// | [`Huber`] `k` | `s` if `s ≤ k²`, else `2k√s − k²` | `1` if `s ≤ k²`, else `k/√s` |
/// | [`Cauchy`] `c` | `c² ln(1 + s/c²)` | `1 / (1 + s/c²)` |
/// | [`GemanMcClure`] `c` | `c² s / (c² + s)` | `c⁴ / (c² + s)²` |
/// | [`Tukey`] `c` | `(c²/3)(1 − (1 − s/c²)³)` if `s ≤ c²`, else `c²/3` | `(1 − s/c²)²` if `s ≤ c²`, else `0` |
/// | [`Welsch`] `c` | `c² (1 − exp(−s/c²))` | `exp(−s/c²)` |
/// | [`Dcs`] `φ` | `s` if `s ≤ φ`, else `3φ − 4φ²/(φ + s)` | `1` if `s ≤ φ`, else `(2φ/(φ + s))²` |
///
/// **Relation to GTSAM.** GTSAM's `noiseModel::mEstimator` writes `ρ_G(e)` and `w_G(e)` on the
/// whitened *norm* `e = √s`, and a robust factor's error is `ρ_G(e)`. Ours are related by
/// `ρ(e²) = 2 ρ_G(e)` and `w(e²) = w_G(e)`, so our factor cost `½ ρ(s)` is exactly GTSAM's robust
/// factor error and the weights agree. For example Huber: `ρ_G(e) = e²/2` for `|e| ≤ k`, else
/// `k|e| − k²/2`. The parameters `k`, `c` are GTSAM's. DCS (Agarwal et al. 2013, "Robust map
/// optimization using dynamic covariance scaling", eq. 9: scaling `min(1, 2Φ/(Φ + χ²))`) takes its
/// `φ` on the squared scale, as in the paper; its loss here is the integral of the weight.
///
/// Object-safe: factors hold an `Option<Box<dyn RobustKernel>>`.
pub trait RobustKernel: core::fmt::Debug + Send + Sync {
    /// The kernel's name as in [`RobustConfig`] ("huber", "cauchy", ...).
    fn name(&self) -> &'static str;

    /// The loss `ρ(s)`, with `ρ(s) ≈ s` near 0 (a factor's cost is `½ ρ(s)`).
    fn loss(&self, d2: f64) -> f64;

    /// The IRLS weight `w(s) = dρ/ds`, equal to `ψ(d)/d` of the kernel on the norm `d`.
    fn weight(&self, d2: f64) -> f64;
}

/// A robust kernel that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RobustError {
    /// The kernel parameter is not a positive finite number.
    #[error("{kind}: parameter {name} = {value} must be a positive finite number")]
    InvalidParameter {
        /// The kernel ("huber", ...).
        kind: &'static str,
        /// The parameter's name ("k", "c", "phi").
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The kernel name is not known.
    #[error("unknown robust kernel `{found}`; expected one of: {}", RobustKind::NAMES.join(", "))]
    UnknownKind {
        /// The name given.
        found: String,
    },
    /// The CLI form is malformed.
    #[error("robust kernel `{input}`: {reason}; expected KIND:PARAM such as `huber:1.345`, KIND one of: {}", RobustKind::NAMES.join(", "))]
    Syntax {
        /// The string given.
        input: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// Checks a kernel parameter.
pub(crate) fn check_param(
    kind: &'static str,
    name: &'static str,
    value: f64,
) -> Result<f64, RobustError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RobustError::InvalidParameter { kind, name, value })
    }
}
