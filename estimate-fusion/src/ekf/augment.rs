//! State augmentation from config: sensor biases, an odometry scale, a GNSS lever arm as
//! estimated states of the filter.
//!
//! ```toml
//! [estimator]
//! type = "ekf"
//! augment = [
//!   { name = "odom_scale", dim = 1, prior = [1.0], sigma = [0.05] },
//!   { name = "gnss_lever_arm", dim = 2, prior = [0.0, 0.0], sigma = [0.5] },
//!   { name = "imu_yaw_offset", dim = 1, prior = [0.0], sigma = [3.14], random_walk = [0.01] },
//! ]
//! ```
//!
//! Each declared state is a vector variable `Rⁿ` (`dim` 1 to 9) under the key
//! [`augmented_key`]`(name)` — a key derived from the name alone, so a sensor configured with
//! the same name (the augmented factors of `estimate_sensors::augmented`: the scale-aware
//! odometry factor over `(pose_k, pose_k+1, scale)`, the GNSS factor over `(pose, lever_arm)`)
//! and the estimator agree on it without a shared registry. From the filter's construction the
//! state's prior mean is in [`current`](estimate_core::Estimator::current) (not yet in the
//! filter), so a sensor referring to it by name can read it, and a sensor naming a state nobody
//! declared finds none and says so (`estimate_sensors::augmented::StateRef`). The first `add`
//! that mentions the key introduces it from the prior `N(prior, diag(σ²))`, before any
//! prediction of that `add`, so a factor over a new state and the augmented one is a
//! prediction. It stays in the filter for the whole run
//! (augmented states are not `x*` states, so they are never marginalised), correlated with
//! the pose through every update. A state is constant (no process noise) unless it declares
//! `random_walk = [σ…]`: then every prediction of a new state, `Δt` seconds after the previous
//! one, adds `σ² Δt` to each component's variance (a random walk `a_{k+1} = a_k + w_k`,
//! `w_k ~ N(0, diag(σ²) Δt)`, the usual model of a slowly varying sensor error), so a
//! wandering bias is tracked instead of frozen. The final values and
//! standard deviations are reported by name in the metrics (`augmented`).
//!
//! A declared state that no factor or initial guess ever mentions (no sensor uses it: a typo in
//! a sensor's state name, a sensor left out of the pipeline) would otherwise pass unnoticed,
//! its prior reported nowhere. [`Ekf::unused_augmented`] lists such states; `finish` warns on
//! stderr for each and reports them in the `augmented_unused` metric (an empty list when every
//! declared state was used). It is a warning, not an error: the estimate of the states that
//! were used is valid, and whether a sensor mentions a state is only known at the end of the
//! run (a sensor may first use it late).

use estimate_core::{EstimatorError, Factor, Key};
use estimate_manifold::{DynManifold, Erased, Rn};
use nalgebra::{DMatrix, DVector, SVector};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use super::{Ekf, SettingError};

/// The symbol of augmented-state keys.
pub const AUGMENTED_SYMBOL: char = 'a';

/// The largest augmented-state dimension.
pub const MAX_DIM: usize = 9;

/// The key of the augmented state `name`: symbol `a`, index the 64-bit FNV-1a hash of the
/// name's UTF-8 bytes, truncated to the key's 56 index bits. `estimate_sensors::augmented`
/// computes the same key for the same name.
///
/// ```
/// use estimate_fusion::ekf::augmented_key;
/// assert_eq!(augmented_key("odom_scale"), augmented_key("odom_scale"));
/// assert_ne!(augmented_key("odom_scale"), augmented_key("gnss_lever_arm"));
/// assert_eq!(augmented_key("odom_scale").symbol(), 'a');
/// ```
#[must_use]
pub fn augmented_key(name: &str) -> Key {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0100_0000_01b3;
    let hash = name
        .bytes()
        .fold(OFFSET, |h, b| (h ^ u64::from(b)).wrapping_mul(PRIME));
    Key::new(AUGMENTED_SYMBOL, hash)
}

/// One augmented state as written in config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AugmentConfig {
    /// The name sensors refer to it by.
    pub name: String,
    /// Its dimension (1 to 9).
    pub dim: usize,
    /// The prior mean (`dim` values).
    pub prior: Vec<f64>,
    /// The prior standard deviations (`dim` values, or one for every component).
    pub sigma: Vec<f64>,
    /// Random-walk process noise: how far the state drifts, as a standard deviation per
    /// √second (`dim` values, or one for every component; the variance grows by `σ²` per
    /// second). Absent: a constant state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_walk: Option<Vec<f64>>,
}

/// A validated augmented state.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedState {
    /// The name.
    pub name: String,
    /// Its key ([`augmented_key`]).
    pub key: Key,
    /// The prior mean.
    pub prior: Vec<f64>,
    /// The prior standard deviations (one per component).
    pub sigma: Vec<f64>,
    /// The random walk's variance rate per component (`σ²` per second); empty for a constant
    /// state.
    pub random_walk: Vec<f64>,
}

/// Validates the `augment` list: names unique and non-empty, `dim` in 1..=9, `prior` of `dim`
/// finite values, `sigma` of `dim` (or 1) positive finite values.
///
/// # Errors
/// [`SettingError`] naming `augment[i].<field>`.
pub fn validate(list: &[AugmentConfig]) -> Result<Vec<AugmentedState>, SettingError> {
    let mut out: Vec<AugmentedState> = Vec::with_capacity(list.len());
    for (i, a) in list.iter().enumerate() {
        let err = |field: &str, expected: String| SettingError {
            field: format!("augment[{i}].{field}"),
            expected,
        };
        if a.name.is_empty() {
            return Err(err("name", "a non-empty name".into()));
        }
        let key = augmented_key(&a.name);
        if let Some(other) = out.iter().find(|o| o.name == a.name || o.key == key) {
            return Err(err(
                "name",
                format!("a name not already declared (`{}`)", other.name),
            ));
        }
        if !(1..=MAX_DIM).contains(&a.dim) {
            return Err(err("dim", format!("1 to {MAX_DIM}, not {}", a.dim)));
        }
        if a.prior.len() != a.dim || !a.prior.iter().all(|v| v.is_finite()) {
            return Err(err(
                "prior",
                format!("{} finite values, not {:?}", a.dim, a.prior),
            ));
        }
        let sigma = match a.sigma.len() {
            1 => vec![a.sigma[0]; a.dim],
            l if l == a.dim => a.sigma.clone(),
            _ => Vec::new(),
        };
        if sigma.is_empty() || !sigma.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(err(
                "sigma",
                format!(
                    "{} (or 1) positive finite standard deviations, not {:?}",
                    a.dim, a.sigma
                ),
            ));
        }
        let random_walk = match &a.random_walk {
            None => Vec::new(),
            Some(w) => {
                let w = match w.len() {
                    1 => vec![w[0]; a.dim],
                    l if l == a.dim => w.clone(),
                    _ => Vec::new(),
                };
                if w.is_empty() || !w.iter().all(|s| s.is_finite() && *s >= 0.0) {
                    return Err(err(
                        "random_walk",
                        format!(
                            "{} (or 1) non-negative finite standard deviations per √s, not {:?}",
                            a.dim,
                            a.random_walk.as_deref().unwrap_or_default()
                        ),
                    ));
                }
                w.iter().map(|s| s * s).collect()
            }
        };
        out.push(AugmentedState {
            name: a.name.clone(),
            key,
            prior: a.prior.clone(),
            sigma,
            random_walk,
        });
    }
    Ok(out)
}

/// The prior mean of `state` as an `Rⁿ` value.
fn vector_value(prior: &[f64]) -> Option<Box<dyn DynManifold>> {
    fn make<const N: usize>(v: &[f64]) -> Box<dyn DynManifold> {
        Box::new(Erased(Rn::<N>::new(SVector::<f64, N>::from_column_slice(
            v,
        ))))
    }
    Some(match prior.len() {
        1 => make::<1>(prior),
        2 => make::<2>(prior),
        3 => make::<3>(prior),
        4 => make::<4>(prior),
        5 => make::<5>(prior),
        6 => make::<6>(prior),
        7 => make::<7>(prior),
        8 => make::<8>(prior),
        9 => make::<9>(prior),
        _ => return None,
    })
}

impl Ekf {
    /// Puts the prior mean of every declared state that `current` lacks into it (at
    /// construction, and after a replay rewound past an introduction).
    pub(super) fn seed_declared(&mut self) {
        for a in &self.settings.augment {
            if !self.current.contains(a.key)
                && let Some(value) = vector_value(&a.prior)
            {
                self.current.insert_dyn(a.key, value);
            }
        }
    }

    /// Checks a sensor's initial guess for `key` against its declaration, if it is a declared
    /// state (the guess itself is not used: the state starts at its prior).
    pub(super) fn check_declared_guess(&self, key: Key, dim: usize) -> Result<(), EstimatorError> {
        match self.settings.augment.iter().find(|a| a.key == key) {
            Some(a) if a.prior.len() != dim => Err(EstimatorError::InvalidProblem(format!(
                "augmented state `{}` ({}) is declared with dim = {} but a sensor gave it a \
                 {dim}-dimensional initial guess",
                a.name,
                a.key,
                a.prior.len(),
            ))),
            _ => Ok(()),
        }
    }

    /// Introduces every declared augmented state that `factors` or `initial` mention for the
    /// first time, from its prior.
    pub(super) fn introduce_declared(
        &mut self,
        stamp: f64,
        factors: &[Box<dyn Factor>],
        initial_keys: &[Key],
    ) -> Result<(), EstimatorError> {
        if self.settings.augment.is_empty() {
            return Ok(());
        }
        let mentioned = |key: Key| {
            initial_keys.contains(&key) || factors.iter().any(|f| f.keys().contains(&key))
        };
        let declared: Vec<AugmentedState> = self
            .settings
            .augment
            .iter()
            .filter(|a| !self.known.contains_key(&a.key) && mentioned(a.key))
            .cloned()
            .collect();
        for a in declared {
            let value = vector_value(&a.prior).ok_or_else(|| {
                EstimatorError::InvalidProblem(format!("augmented state `{}`: bad dim", a.name))
            })?;
            self.current.insert_dyn(a.key, value);
            let block = DMatrix::from_diagonal(&DVector::from_iterator(
                a.sigma.len(),
                a.sigma.iter().map(|s| s * s),
            ));
            let cross = DMatrix::zeros(self.layout.dim(), a.sigma.len());
            self.grow(
                a.key,
                a.sigma.len(),
                &cross,
                &block,
                &mut DMatrix::zeros(0, 0),
            );
            self.counters.priors += 1;
            self.mark_known(a.key, stamp);
        }
        Ok(())
    }

    /// The random walk of the augmented states over the `dt` seconds to a new state: adds
    /// `σ² dt` to the variance of each component of every declared state with a `random_walk`
    /// that is in the filter and was introduced before `stamp`.
    pub(super) fn diffuse_augmented(&mut self, stamp: f64, dt: f64) {
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        for a in &self.settings.augment {
            if a.random_walk.is_empty()
                || self.known.get(&a.key).is_none_or(|&since| since >= stamp)
            {
                continue;
            }
            let Some(slot) = self.layout.find(a.key) else {
                continue;
            };
            for (i, q) in a.random_walk.iter().enumerate().take(slot.dim) {
                self.cov[(slot.offset + i, slot.offset + i)] += q * dt;
            }
        }
    }

    /// The names of the declared augmented states that no factor or initial guess has mentioned
    /// (none entered the filter), in declaration order.
    ///
    /// ```
    /// use estimate_fusion::{Ekf, EkfConfig};
    /// use estimate_fusion::ekf::AugmentConfig;
    ///
    /// let config = EkfConfig {
    ///     augment: vec![AugmentConfig {
    ///         name: "odom_scale".into(),
    ///         dim: 1,
    ///         prior: vec![1.0],
    ///         sigma: vec![0.05],
    ///         random_walk: None,
    ///     }],
    ///     ..EkfConfig::default()
    /// };
    /// let ekf = Ekf::new(&config)?;
    /// assert_eq!(ekf.unused_augmented(), ["odom_scale"]);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn unused_augmented(&self) -> Vec<&str> {
        self.settings
            .augment
            .iter()
            .filter(|a| !self.known.contains_key(&a.key))
            .map(|a| a.name.as_str())
            .collect()
    }

    /// Warns on stderr for every declared augmented state no sensor used, and returns their
    /// names for the `augmented_unused` metric.
    pub(super) fn warn_unused_augmented(&self) -> Vec<String> {
        let unused = self.unused_augmented();
        for name in &unused {
            eprintln!(
                "{}: warning: augmented state `{name}` is declared in `augment` but no factor used                  it (no sensor refers to it by this name); it was not estimated",
                self.kind()
            );
        }
        unused.into_iter().map(str::to_owned).collect()
    }

    /// The declared augmented states' current values and standard deviations, by name
    /// (`{"odom_scale": {"key": "a…", "value": [..], "sigma": [..]}}`; states no factor has
    /// mentioned yet are absent).
    #[must_use]
    pub fn augmented(&self) -> Map<String, Value> {
        let mut out = Map::new();
        for a in &self.settings.augment {
            let (Ok(v), Some(p)) = (self.current.get_dyn(a.key), self.marginal(a.key)) else {
                continue;
            };
            let origin = vector_value(&vec![0.0; v.dim()]);
            let mut x = vec![0.0; v.dim()];
            if origin.is_none_or(|o| v.minus_into(o.as_ref(), &mut x).is_err()) {
                continue;
            }
            let sigma: Vec<f64> = (0..p.nrows()).map(|i| p[(i, i)].sqrt()).collect();
            out.insert(
                a.name.clone(),
                json!({ "key": a.key.to_string(), "value": x, "sigma": sigma }),
            );
        }
        out
    }
}
