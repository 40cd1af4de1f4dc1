//! What the EKF reports: rejected measurements, the last innovation, and counters.

use serde_json::{Map, Value, json};

/// Why a factor was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum RejectReason {
    /// `d² = rᵀ S⁻¹ r` exceeded the gate.
    Gated,
    /// The residual or a Jacobian was NaN or infinite.
    NonFinite,
    /// The innovation covariance `S` was not positive definite.
    NotPositiveDefinite,
    /// The factor could not be evaluated (wrong variable type, dimension mismatch).
    Invalid,
    /// The factor is on a past state older than `max_lag`.
    BeyondLag,
    /// The factor introduces a state older than the newest one (a filter needs states in time
    /// order).
    PastState,
    /// The robust kernel gave the measurement zero weight.
    ZeroWeight,
    /// The update produced a non-finite state or covariance (never applied).
    Diverged,
}

impl RejectReason {
    /// A short name for metrics ("gated", "non_finite", ...).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Gated => "gated",
            Self::NonFinite => "non_finite",
            Self::NotPositiveDefinite => "innovation_not_pd",
            Self::Invalid => "invalid",
            Self::BeyondLag => "beyond_max_lag",
            Self::PastState => "past_state",
            Self::ZeroWeight => "zero_weight",
            Self::Diverged => "diverged",
        }
    }
}

/// One factor the filter did not apply.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// The stamp of the `add` call (or of the delayed state).
    pub stamp: f64,
    /// The factor's name.
    pub factor: String,
    /// The squared Mahalanobis distance `d² = rᵀ S⁻¹ r`, when it was computed.
    pub d2: Option<f64>,
    /// Why.
    pub reason: RejectReason,
    /// Details for messages.
    pub detail: String,
}

impl Rejection {
    /// The rejection as a JSON object (`stamp`, `factor`, `d2`, `reason`, `detail`).
    #[must_use]
    pub fn to_json(&self) -> Value {
        json!({
            "stamp": self.stamp,
            "factor": self.factor,
            "d2": self.d2,
            "reason": self.reason.name(),
            "detail": self.detail,
        })
    }
}

/// The innovation of the last applied update (for NIS checks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// The stamp of the update.
    pub stamp: f64,
    /// `d² = rᵀ S⁻¹ r` at the prior (before reweighting).
    pub d2: f64,
    /// The residual dimension.
    pub dim: usize,
}

/// Counts of what the filter did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Updates applied.
    pub updates: usize,
    /// States predicted from a motion (between) factor.
    pub predictions: usize,
    /// States predicted by the random-walk process model.
    pub process_predictions: usize,
    /// Variables introduced from a prior (`initial_sigma`).
    pub priors: usize,
    /// Variables introduced from a unary factor with an invertible Jacobian.
    pub factor_initialisations: usize,
    /// Times the filter replayed its buffer for a delayed measurement.
    pub replays: usize,
    /// Delayed measurements applied by replay.
    pub delayed: usize,
}

impl Counters {
    /// Adds the counters to a metrics map.
    pub fn write(&self, metrics: &mut Map<String, Value>) {
        metrics.insert("updates".into(), self.updates.into());
        metrics.insert("predictions".into(), self.predictions.into());
        metrics.insert(
            "process_predictions".into(),
            self.process_predictions.into(),
        );
        metrics.insert("priors".into(), self.priors.into());
        metrics.insert(
            "factor_initialisations".into(),
            self.factor_initialisations.into(),
        );
        metrics.insert("replays".into(), self.replays.into());
        metrics.insert("delayed".into(), self.delayed.into());
    }
}
