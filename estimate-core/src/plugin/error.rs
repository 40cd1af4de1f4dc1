//! The errors of the runtime plugin traits. Each says whether it is bad input (exit code 2) or a
//! failed estimation (exit code 1) through `is_input_error`.

use std::path::PathBuf;

use crate::{FactorError, Origin, ValuesError};

/// A data source could not produce its next measurement.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SourceError {
    /// The file could not be opened or read.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A record could not be parsed.
    #[error("{origin}: {message}")]
    Parse {
        /// The file and line of the record.
        origin: Origin,
        /// What was wrong and what was expected.
        message: String,
    },
}

impl SourceError {
    /// A parse error at `origin`.
    #[must_use]
    pub fn parse(origin: Origin, message: impl Into<String>) -> Self {
        Self::Parse {
            origin,
            message: message.into(),
        }
    }

    /// Always true: a source error is bad input.
    #[must_use]
    pub fn is_input_error(&self) -> bool {
        true
    }
}

/// A sensor model could not process a measurement.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SensorError {
    /// The measurement's data is unusable (wrong payload type, NaN reading, ...): bad input.
    #[error("{origin}: {message}")]
    Data {
        /// Where the measurement came from.
        origin: Origin,
        /// What was wrong.
        message: String,
    },
    /// A variable the sensor needed is missing or of another type.
    #[error(transparent)]
    Values(#[from] ValuesError),
    /// A factor could not be evaluated.
    #[error(transparent)]
    Factor(#[from] FactorError),
    /// Any other failure of the model.
    #[error("{0}")]
    Failed(String),
}

impl SensorError {
    /// A bad-data error at the measurement's origin.
    #[must_use]
    pub fn data(origin: &Origin, message: impl Into<String>) -> Self {
        Self::Data {
            origin: origin.clone(),
            message: message.into(),
        }
    }

    /// Whether this is bad input (exit code 2) rather than a failure (exit code 1).
    #[must_use]
    pub fn is_input_error(&self) -> bool {
        matches!(self, Self::Data { .. })
    }
}

/// An estimator backend failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EstimatorError {
    /// The solve did not converge (a status, reported with its reason).
    #[error("did not converge: {reason}")]
    NotConverged {
        /// Why (e.g. "max iterations 100 reached with gradient norm 3e-2 > 1e-6").
        reason: String,
    },
    /// The added factors or values were not usable (dimension mismatch, wrong state type).
    #[error("invalid problem: {0}")]
    InvalidProblem(String),
    /// A factor could not be evaluated.
    #[error(transparent)]
    Factor(#[from] FactorError),
    /// A variable is missing or of another type.
    #[error(transparent)]
    Values(#[from] ValuesError),
    /// Any other failure (a singular system, a non-PD covariance, ...).
    #[error("{0}")]
    Failed(String),
}

impl EstimatorError {
    /// Always false: an estimator failure is exit code 1.
    #[must_use]
    pub fn is_input_error(&self) -> bool {
        false
    }
}

/// An [`Output`](crate::Output) could not write the result.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// The file could not be written (bad path, permissions; see
    /// [`write_atomic`](crate::write_atomic)): bad input.
    #[error(transparent)]
    File(#[from] crate::output::OutputError),
    /// The result lacks what the output needs (e.g. a reference trajectory for metrics): bad
    /// input.
    #[error("{0}")]
    Missing(String),
    /// Any other failure.
    #[error("{0}")]
    Failed(String),
}

impl WriteError {
    /// Whether this is bad input (exit code 2) rather than a failure (exit code 1).
    #[must_use]
    pub fn is_input_error(&self) -> bool {
        matches!(self, Self::File(_) | Self::Missing(_))
    }
}
