//! Innovation χ² gating: reject a measurement whose squared Mahalanobis distance
//! `d² = rᵀ S⁻¹ r` (r the residual, `S = H P Hᵀ + R` its innovation covariance) exceeds a
//! threshold, either given directly or as a χ² quantile for the residual dimension.
//!
//! The threshold can be global or per factor name (the factor name is the channel a backend
//! sees: `gnss_position`, `range_bearing`, ...). Without configuration the gate is the 99%
//! quantile `χ²_m(0.99)` of the residual dimension `m`.

use std::collections::BTreeMap;

use estimate_core::metrics::chi2::chi2_quantile;
use serde::{Deserialize, Serialize};

/// The probability of the default gate: the 99% χ² quantile.
pub const DEFAULT_GATE_PROBABILITY: f64 = 0.99;

/// The residual dimensions whose quantiles are precomputed (larger ones are computed on use).
const CACHED_DIMS: usize = 12;

/// One gate as written in config: `{ chi2 = 11.34 }`, `{ probability = 0.999 }` or
/// `{ enabled = false }`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateConfig {
    /// A fixed threshold on `d²` (whatever the residual dimension).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chi2: Option<f64>,
    /// A probability `p` in (0, 1): the threshold is `χ²_m(p)` for residual dimension `m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    /// `false` disables the gate (every finite measurement with a PD `S` is applied).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub enabled: bool,
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// A validated gate.
#[derive(Debug, Clone, PartialEq)]
pub enum Threshold {
    /// No gating.
    Off,
    /// `d² > value` is rejected.
    Chi2(f64),
    /// `d² > χ²_m(p)` is rejected; the quantiles for `m ≤ 12` are cached.
    Probability {
        /// The probability.
        p: f64,
        /// `χ²_m(p)` for `m = 1..=12` (index `m − 1`).
        cached: Vec<f64>,
    },
}

impl Threshold {
    /// The probability gate `χ²_m(p)`.
    #[must_use]
    pub fn probability(p: f64) -> Self {
        let cached = (1..=CACHED_DIMS)
            .map(|m| chi2_quantile(m as f64, p))
            .collect();
        Self::Probability { p, cached }
    }

    /// Validates a [`GateConfig`]; the error names what was expected.
    ///
    /// # Errors
    /// A message when both or neither of `chi2`/`probability` are set on an enabled gate, or a
    /// value is out of range.
    pub fn from_config(config: &GateConfig) -> Result<Self, String> {
        if !config.enabled {
            return Ok(Self::Off);
        }
        match (config.chi2, config.probability) {
            (Some(c), None) if c.is_finite() && c > 0.0 => Ok(Self::Chi2(c)),
            (Some(c), None) => Err(format!("a positive finite chi2 threshold, not {c}")),
            (None, Some(p)) if p > 0.0 && p < 1.0 => Ok(Self::probability(p)),
            (None, Some(p)) => Err(format!("a probability strictly between 0 and 1, not {p}")),
            _ => Err("exactly one of `chi2` or `probability` (or `enabled = false`)".to_owned()),
        }
    }

    /// The threshold on `d²` for a residual of dimension `dim`, `None` when gating is off.
    #[must_use]
    pub fn value(&self, dim: usize) -> Option<f64> {
        match self {
            Self::Off => None,
            Self::Chi2(c) => Some(*c),
            Self::Probability { p, cached } => Some(
                dim.checked_sub(1)
                    .and_then(|i| cached.get(i).copied())
                    .unwrap_or_else(|| chi2_quantile(dim as f64, *p)),
            ),
        }
    }
}

/// The gates of a filter: a default and per-factor-name overrides.
///
/// # Example
/// ```
/// use estimate_fusion::{Gate, Threshold};
/// let gate = Gate::default();
/// // The 99% quantile of χ² with 2 degrees of freedom is 9.21.
/// let t = gate.threshold("gnss_position", 2).unwrap_or(f64::NAN);
/// assert!((t - 9.2103).abs() < 1e-3);
/// let gate = gate.with("odometry", Threshold::Off);
/// assert_eq!(gate.threshold("odometry", 3), None);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Gate {
    default: Threshold,
    per_factor: BTreeMap<String, Threshold>,
}

impl Default for Gate {
    /// The 99% χ² quantile for every factor.
    fn default() -> Self {
        Self::new(Threshold::probability(DEFAULT_GATE_PROBABILITY))
    }
}

impl Gate {
    /// A gate applying `default` to every factor.
    #[must_use]
    pub fn new(default: Threshold) -> Self {
        Self {
            default,
            per_factor: BTreeMap::new(),
        }
    }

    /// The same gate with `threshold` for factors named `factor`.
    #[must_use]
    pub fn with(mut self, factor: impl Into<String>, threshold: Threshold) -> Self {
        self.per_factor.insert(factor.into(), threshold);
        self
    }

    /// The threshold on `d²` for a factor named `factor` with residual dimension `dim`
    /// (`None`: not gated).
    #[must_use]
    pub fn threshold(&self, factor: &str, dim: usize) -> Option<f64> {
        self.per_factor
            .get(factor)
            .unwrap_or(&self.default)
            .value(dim)
    }
}
