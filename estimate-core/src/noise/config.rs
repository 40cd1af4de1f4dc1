//! [`NoiseConfig`]: the serde form of a noise model, for sensor configs.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::{Diagonal, Gaussian, Isotropic, NoiseError, NoiseModel};

/// A noise model as written in a config file; [`build`](Self::build) validates it and makes the
/// runtime [`NoiseModel`].
///
/// Exactly one form per table (unknown keys are rejected):
///
/// | TOML | model |
/// |---|---|
/// | `{ sigmas = [0.1, 0.1, 0.05] }` | [`Diagonal::from_sigmas`] |
/// | `{ variances = [0.01, 0.01] }` | [`Diagonal::from_variances`] |
/// | `{ sigma = 0.5, dim = 2 }` | [`Isotropic::from_sigma`] |
/// | `{ covariance = [[0.04, 0.01], [0.01, 0.09]] }` | [`Gaussian::from_covariance`] (rows) |
/// | `{ information = [[25.0, 0.0], [0.0, 11.1]] }` | [`Gaussian::from_information`] (rows) |
///
/// # Example
/// ```
/// use estimate_core::{NoiseConfig, NoiseModel};
/// #[derive(serde::Deserialize)]
/// struct Sensor { noise: NoiseConfig }
/// let s: Sensor = toml::from_str("noise = { sigma = 0.5, dim = 2 }")?;
/// let noise = s.noise.build()?;
/// assert_eq!(noise.dim(), 2);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawNoiseConfig", into = "RawNoiseConfig")]
pub enum NoiseConfig {
    /// Independent standard deviations.
    Sigmas(Vec<f64>),
    /// Independent variances.
    Variances(Vec<f64>),
    /// One standard deviation on `dim` components.
    Isotropic {
        /// The standard deviation.
        sigma: f64,
        /// The residual dimension.
        dim: usize,
    },
    /// A full covariance, as a list of rows.
    Covariance(Vec<Vec<f64>>),
    /// A full information matrix, as a list of rows.
    Information(Vec<Vec<f64>>),
}

impl NoiseConfig {
    /// Validates the config and builds the noise model.
    ///
    /// # Errors
    /// Any [`NoiseError`] of the matching constructor, and [`NoiseError::Dimension`] for a
    /// matrix whose rows are not all as long as the number of rows.
    pub fn build(&self) -> Result<Box<dyn NoiseModel>, NoiseError> {
        Ok(match self {
            Self::Sigmas(s) => Box::new(Diagonal::from_sigmas(s)?),
            Self::Variances(v) => Box::new(Diagonal::from_variances(v)?),
            Self::Isotropic { sigma, dim } => Box::new(Isotropic::from_sigma(*dim, *sigma)?),
            Self::Covariance(rows) => Box::new(Gaussian::from_covariance(&rows_to_matrix(
                rows,
                "covariance",
            )?)?),
            Self::Information(rows) => Box::new(Gaussian::from_information(&rows_to_matrix(
                rows,
                "information",
            )?)?),
        })
    }
}

/// A square matrix from its rows.
fn rows_to_matrix(rows: &[Vec<f64>], what: &'static str) -> Result<DMatrix<f64>, NoiseError> {
    let n = rows.len();
    if n == 0 {
        return Err(NoiseError::Empty { what });
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != n {
            return Err(NoiseError::Dimension {
                what: format!("{what} row {i} (a square matrix of {n} rows)"),
                expected: n,
                found: row.len(),
            });
        }
    }
    Ok(DMatrix::from_fn(n, n, |i, j| rows[i][j]))
}

/// The flat table serde sees; [`NoiseConfig`] converts from it, checking that exactly one form is
/// given.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoiseConfig {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sigmas: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    variances: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sigma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dim: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    covariance: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    information: Option<Vec<Vec<f64>>>,
}

const FORMS: &str = "give exactly one of `sigmas = [..]`, `variances = [..]`, \
                     `sigma = .., dim = ..`, `covariance = [[..], ..]`, `information = [[..], ..]`";

impl TryFrom<RawNoiseConfig> for NoiseConfig {
    type Error = String;

    fn try_from(raw: RawNoiseConfig) -> Result<Self, String> {
        let given: Vec<&str> = [
            ("sigmas", raw.sigmas.is_some()),
            ("variances", raw.variances.is_some()),
            ("sigma", raw.sigma.is_some()),
            ("covariance", raw.covariance.is_some()),
            ("information", raw.information.is_some()),
        ]
        .into_iter()
        .filter_map(|(name, present)| present.then_some(name))
        .collect();
        if given.len() != 1 {
            let found = if given.is_empty() {
                "none".to_owned()
            } else {
                given.join(" and ")
            };
            return Err(format!("noise: {FORMS}; found {found}"));
        }
        if raw.dim.is_some() && raw.sigma.is_none() {
            return Err(format!(
                "noise: `dim` goes only with `sigma` (the dimension of the other forms is their length); {FORMS}"
            ));
        }
        Ok(match raw {
            RawNoiseConfig {
                sigmas: Some(s), ..
            } => Self::Sigmas(s),
            RawNoiseConfig {
                variances: Some(v), ..
            } => Self::Variances(v),
            RawNoiseConfig {
                sigma: Some(sigma),
                dim,
                ..
            } => match dim {
                Some(dim) => Self::Isotropic { sigma, dim },
                None => return Err("noise: `sigma = ..` needs `dim = ..` as well".to_owned()),
            },
            RawNoiseConfig {
                covariance: Some(c),
                ..
            } => Self::Covariance(c),
            RawNoiseConfig {
                information: Some(i),
                ..
            } => Self::Information(i),
            RawNoiseConfig { .. } => return Err(format!("noise: {FORMS}")),
        })
    }
}

impl From<NoiseConfig> for RawNoiseConfig {
    fn from(config: NoiseConfig) -> Self {
        match config {
            NoiseConfig::Sigmas(s) => Self {
                sigmas: Some(s),
                ..Self::default()
            },
            NoiseConfig::Variances(v) => Self {
                variances: Some(v),
                ..Self::default()
            },
            NoiseConfig::Isotropic { sigma, dim } => Self {
                sigma: Some(sigma),
                dim: Some(dim),
                ..Self::default()
            },
            NoiseConfig::Covariance(c) => Self {
                covariance: Some(c),
                ..Self::default()
            },
            NoiseConfig::Information(i) => Self {
                information: Some(i),
                ..Self::default()
            },
        }
    }
}
