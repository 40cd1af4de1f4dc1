//! [`EkfConfig`]: the `type = "ekf"` estimator plugin, and its validated form [`EkfSettings`].

use std::collections::BTreeMap;

use estimate_core::typetag;
use estimate_core::{BuildContext, ConfigError, Estimator, EstimatorConfig, submit_plugin};
use serde::{Deserialize, Serialize};

use super::Ekf;
use super::augment::{self, AugmentConfig, AugmentedState};
use super::robust_update::{RobustUpdate, RobustUpdateConfig};
use crate::gating::{Gate, GateConfig, Threshold};
use crate::sigma_points::{SigmaPointConfig, SigmaPoints};

/// The config of the error-state EKF (`[estimator] type = "ekf"`).
///
/// ```toml
/// [estimator]
/// type = "ekf"
/// gate = { probability = 0.99 }            # default; or { chi2 = 9.21 }, or { enabled = false }
/// gates = { odometry = { enabled = false } } # per factor name
/// max_lag = 1.0                            # seconds of replay buffer for delayed measurements
/// smoother = true                          # RTS pass in finish
/// iterations = 1                           # > 1: iterated EKF update
/// process_noise = [0.01, 0.01, 0.001]      # variance per second per tangent component
/// initial_sigma = [1.0, 1.0, 0.1]          # prior σ of a variable nothing else introduces
/// # Robust update per factor name (Student-t variational reweighting, see `robust_update`):
/// robust_update = { gnss_position = { student_t = { dof = 4.0 } } }
/// # Augmented states (see `augment`): estimated vector states with their prior, referred to
/// # by name from the sensors; `random_walk` (σ per √s) makes one drift instead of constant,
/// # `gauss_markov` (correlation time τ [s]) a stationary coloured error.
/// augment = [
///   { name = "odom_scale", dim = 1, prior = [1.0], sigma = [0.05], random_walk = [0.001] },
///   { name = "gnss_bias", dim = 2, prior = [0.0, 0.0], sigma = [0.4], gauss_markov = { tau = 30.0 } },
/// ]
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfConfig {
    /// The global innovation gate (default: the 99% χ² quantile of the residual dimension).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate: Option<GateConfig>,
    /// Gates per factor name, overriding [`gate`](Self::gate).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub gates: BTreeMap<String, GateConfig>,
    /// How far back (seconds) a delayed measurement is still applied by replay (0: none).
    #[serde(default)]
    pub max_lag: f64,
    /// Whether `finish` runs the RTS smoother.
    #[serde(default)]
    pub smoother: bool,
    /// Update iterations (1: EKF; more: iterated EKF, relinearising the update).
    #[serde(default = "one")]
    pub iterations: usize,
    /// The random-walk process noise for a new state with no motion factor: variance per second
    /// of each tangent component (one value: the same for every component).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process_noise: Option<Vec<f64>>,
    /// The prior standard deviations of a new variable nothing else introduces (the first state,
    /// an augmented bias without a prior factor), around its initial guess (one value: every
    /// component).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_sigma: Option<Vec<f64>>,
    /// Whether to apply the covariance reset `P ← J_r(δ) P J_r(δ)ᵀ` after each update.
    #[serde(default = "yes")]
    pub covariance_reset: bool,
    /// Robust updates per factor name (see [`RobustUpdateConfig`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub robust_update: BTreeMap<String, RobustUpdateConfig>,
    /// Augmented states: estimated vector variables with their prior (see [`AugmentConfig`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub augment: Vec<AugmentConfig>,
    /// The unscented transform's sigma points: set, the filter is the UKF (the `ukf` plugin
    /// sets the defaults when absent; the `ekf` plugin rejects the field).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_points: Option<SigmaPointConfig>,
}

fn one() -> usize {
    1
}

fn yes() -> bool {
    true
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            gate: None,
            gates: BTreeMap::new(),
            max_lag: 0.0,
            smoother: false,
            iterations: 1,
            process_noise: None,
            initial_sigma: None,
            covariance_reset: true,
            robust_update: BTreeMap::new(),
            augment: Vec::new(),
            sigma_points: None,
        }
    }
}

/// An invalid [`EkfConfig`] field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SettingError {
    /// The field (`gate.chi2`, `max_lag`, ...).
    pub field: String,
    /// What was expected.
    pub expected: String,
}

impl core::fmt::Display for SettingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "ekf setting `{}`: expected {}",
            self.field, self.expected
        )
    }
}

impl std::error::Error for SettingError {}

/// The validated settings of an [`Ekf`].
#[derive(Debug, Clone, PartialEq)]
pub struct EkfSettings {
    /// The innovation gates.
    pub gate: Gate,
    /// The replay window in seconds (0: delayed measurements are rejected).
    pub max_lag: f64,
    /// Whether `finish` smooths.
    pub smoother: bool,
    /// Update iterations (≥ 1).
    pub iterations: usize,
    /// Random-walk variance per second per tangent component (one value broadcasts).
    pub process_noise: Option<Vec<f64>>,
    /// Prior σ per tangent component (one value broadcasts).
    pub initial_sigma: Option<Vec<f64>>,
    /// Whether the covariance reset is applied.
    pub covariance_reset: bool,
    /// Robust updates per factor name.
    pub robust_update: BTreeMap<String, RobustUpdate>,
    /// The declared augmented states.
    pub augment: Vec<AugmentedState>,
    /// The sigma points when the filter is the UKF (`None`: the EKF).
    pub unscented: Option<SigmaPoints>,
}

fn positive_list(field: &str, v: &Option<Vec<f64>>) -> Result<(), SettingError> {
    if let Some(v) = v
        && (v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x >= 0.0)))
    {
        return Err(SettingError {
            field: field.to_owned(),
            expected: format!("a non-empty list of finite non-negative numbers, not {v:?}"),
        });
    }
    Ok(())
}

impl EkfConfig {
    /// Validates the config.
    ///
    /// # Errors
    /// [`SettingError`] naming the bad field.
    pub fn settings(&self) -> Result<EkfSettings, SettingError> {
        let threshold = |field: String, g: &GateConfig| {
            Threshold::from_config(g).map_err(|expected| SettingError { field, expected })
        };
        let mut gate = match &self.gate {
            Some(g) => Gate::new(threshold("gate".to_owned(), g)?),
            None => Gate::default(),
        };
        for (name, g) in &self.gates {
            gate = gate.with(name.clone(), threshold(format!("gates.{name}"), g)?);
        }
        if !(self.max_lag.is_finite() && self.max_lag >= 0.0) {
            return Err(SettingError {
                field: "max_lag".into(),
                expected: format!("a non-negative number of seconds, not {}", self.max_lag),
            });
        }
        if self.iterations == 0 {
            return Err(SettingError {
                field: "iterations".into(),
                expected: "at least 1".into(),
            });
        }
        positive_list("process_noise", &self.process_noise)?;
        positive_list("initial_sigma", &self.initial_sigma)?;
        if let Some(s) = &self.initial_sigma
            && s.iter().any(|x| *x <= 0.0)
        {
            return Err(SettingError {
                field: "initial_sigma".into(),
                expected: "positive standard deviations".into(),
            });
        }
        let mut robust_update = BTreeMap::new();
        for (name, c) in &self.robust_update {
            let rule = RobustUpdate::from_config(c).map_err(|expected| SettingError {
                field: format!("robust_update.{name}"),
                expected,
            })?;
            robust_update.insert(name.clone(), rule);
        }
        let augment = augment::validate(&self.augment)?;
        let unscented = match &self.sigma_points {
            Some(c) => Some(
                SigmaPoints::from_config(c).map_err(|expected| SettingError {
                    field: "sigma_points".into(),
                    expected,
                })?,
            ),
            None => None,
        };
        if unscented.is_some() && self.iterations != 1 {
            return Err(SettingError {
                field: "iterations".into(),
                expected: "1 for the unscented filter (it has no iterated update)".into(),
            });
        }
        Ok(EkfSettings {
            gate,
            max_lag: self.max_lag,
            smoother: self.smoother,
            iterations: self.iterations,
            process_noise: self.process_noise.clone(),
            initial_sigma: self.initial_sigma.clone(),
            covariance_reset: self.covariance_reset,
            robust_update,
            augment,
            unscented,
        })
    }
}

#[typetag::serde(name = "ekf")]
impl EstimatorConfig for EkfConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Estimator>, ConfigError> {
        if self.sigma_points.is_some() {
            return Err(ctx.invalid(
                "sigma_points",
                "no sigma points for `type = \"ekf\"` (the unscented filter is `type = \"ukf\"`)",
            ));
        }
        let settings = self
            .settings()
            .map_err(|e| ctx.invalid(&e.field, e.expected))?;
        Ok(Box::new(Ekf::with_settings(settings)))
    }
    fn clone_box(&self) -> Box<dyn EstimatorConfig> {
        Box::new(self.clone())
    }
}

/// The example registered with the plugin (and listed by `estimate plugins`).
#[must_use]
pub fn example() -> EkfConfig {
    EkfConfig {
        gate: Some(GateConfig {
            chi2: None,
            probability: Some(0.99),
            enabled: true,
        }),
        max_lag: 1.0,
        smoother: true,
        process_noise: Some(vec![0.01, 0.01, 0.001]),
        initial_sigma: Some(vec![1.0, 1.0, 0.1]),
        ..EkfConfig::default()
    }
}

submit_plugin!(
    estimator,
    EkfConfig,
    "Error-state EKF on manifold states: prediction from any between factor, update from any \
     factor (Joseph form), χ² gating, delayed-measurement replay, RTS smoother",
    example = example()
);
