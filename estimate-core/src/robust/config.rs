//! [`RobustConfig`]: a robust kernel chosen by name and parameter.

use core::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{Cauchy, Dcs, GemanMcClure, Huber, RobustError, RobustKernel, Tukey, Welsch};

/// The kinds of robust kernel, by their config names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustKind {
    /// [`Huber`], parameter `k`.
    Huber,
    /// [`Cauchy`], parameter `c`.
    Cauchy,
    /// [`GemanMcClure`], parameter `c`.
    #[serde(rename = "geman_mcclure")]
    GemanMcClure,
    /// [`Tukey`], parameter `c`.
    Tukey,
    /// [`Welsch`], parameter `c`.
    Welsch,
    /// [`Dcs`], parameter `φ`.
    Dcs,
}

impl RobustKind {
    /// Every kind, in the order of [`NAMES`](Self::NAMES).
    pub const ALL: [Self; 6] = [
        Self::Huber,
        Self::Cauchy,
        Self::GemanMcClure,
        Self::Tukey,
        Self::Welsch,
        Self::Dcs,
    ];

    /// The config names of every kind.
    pub const NAMES: [&'static str; 6] =
        ["huber", "cauchy", "geman_mcclure", "tukey", "welsch", "dcs"];

    /// The config name ("huber", "geman_mcclure", ...).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Huber => "huber",
            Self::Cauchy => "cauchy",
            Self::GemanMcClure => "geman_mcclure",
            Self::Tukey => "tukey",
            Self::Welsch => "welsch",
            Self::Dcs => "dcs",
        }
    }
}

impl core::fmt::Display for RobustKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RobustKind {
    type Err = RobustError;

    /// Case-insensitive, with `-` accepted for `_` (`geman-mcclure`).
    fn from_str(s: &str) -> Result<Self, RobustError> {
        let normalised = s.trim().to_ascii_lowercase().replace('-', "_");
        Self::ALL
            .into_iter()
            .find(|k| k.name() == normalised)
            .ok_or_else(|| RobustError::UnknownKind {
                found: s.to_owned(),
            })
    }
}

/// A robust kernel as chosen in config (`{ kind = "huber", param = 1.345 }`) or on the command
/// line (`--robust huber:1.345`); [`build`](Self::build) validates it and makes the kernel.
///
/// # Example
/// ```
/// use estimate_core::{RobustConfig, RobustKind};
/// let cli: RobustConfig = "huber:1.345".parse()?;
/// assert_eq!(cli.kind, RobustKind::Huber);
/// assert_eq!(cli.to_string(), "huber:1.345");
/// let kernel = cli.build()?;
/// assert_eq!(kernel.name(), "huber");
/// assert!("hubber:1".parse::<RobustConfig>().is_err());
/// # Ok::<(), estimate_core::RobustError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustConfig {
    /// Which kernel.
    pub kind: RobustKind,
    /// Its parameter (`k` for Huber, `c` for Cauchy, Geman-McClure, Tukey and Welsch, `φ` for
    /// DCS).
    pub param: f64,
}

impl RobustConfig {
    /// Validates the parameter and builds the kernel.
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless the parameter is positive and finite.
    pub fn build(&self) -> Result<Box<dyn RobustKernel>, RobustError> {
        let p = self.param;
        Ok(match self.kind {
            RobustKind::Huber => Box::new(Huber::new(p)?),
            RobustKind::Cauchy => Box::new(Cauchy::new(p)?),
            RobustKind::GemanMcClure => Box::new(GemanMcClure::new(p)?),
            RobustKind::Tukey => Box::new(Tukey::new(p)?),
            RobustKind::Welsch => Box::new(Welsch::new(p)?),
            RobustKind::Dcs => Box::new(Dcs::new(p)?),
        })
    }
}

impl core::fmt::Display for RobustConfig {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}:{}", self.kind, self.param)
    }
}

impl FromStr for RobustConfig {
    type Err = RobustError;

    /// Parses `KIND:PARAM` (`huber:1.345`); the parameter is validated here too.
    fn from_str(s: &str) -> Result<Self, RobustError> {
        let syntax = |reason: &str| RobustError::Syntax {
            input: s.to_owned(),
            reason: reason.to_owned(),
        };
        let (kind, param) = s
            .split_once(':')
            .ok_or_else(|| syntax("missing `:PARAM`"))?;
        let kind: RobustKind = kind.parse()?;
        let param: f64 = param
            .trim()
            .parse()
            .map_err(|_| syntax(&format!("parameter `{}` is not a number", param.trim())))?;
        let config = Self { kind, param };
        config.build()?;
        Ok(config)
    }
}
