//! The outcome of an optimisation: [`OptimizeReport`] with its [`TerminationReason`] and one
//! [`StepInfo`] per iteration. Not converging is a status here, not an error.

use serde::{Deserialize, Serialize};

/// Why the iteration stopped, with the measured value and the threshold it was compared with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum TerminationReason {
    /// An accepted step decreased the cost by less than `threshold` relative (converged).
    RelativeCostDecrease {
        /// `(F_old − F_new) / F_old`.
        measured: f64,
        /// The tolerance.
        threshold: f64,
    },
    /// The decrease the quadratic model predicts for the next step is below `threshold`
    /// relative to the cost (converged; Levenberg-Marquardt with a damping no larger than its
    /// initial one): even the model's best step would not pass the relative-decrease test, so it
    /// is not tried.
    PredictedDecrease {
        /// `(L(0) − L(δ)) / F`.
        measured: f64,
        /// The tolerance (the relative cost tolerance).
        threshold: f64,
    },
    /// The cost fell below `threshold` (converged).
    AbsoluteCost {
        /// The cost.
        measured: f64,
        /// The tolerance.
        threshold: f64,
    },
    /// The step norm fell below `threshold` (converged).
    StepNorm {
        /// `‖δ‖`.
        measured: f64,
        /// The tolerance.
        threshold: f64,
    },
    /// The iteration limit was reached (not converged).
    MaxIterations {
        /// Iterations run.
        measured: usize,
        /// The limit.
        threshold: usize,
    },
    /// Levenberg-Marquardt's damping exceeded its limit without finding a decrease (not converged;
    /// usually the cost is already at a minimum to machine precision).
    LambdaTooLarge {
        /// The damping reached.
        measured: f64,
        /// The limit.
        threshold: f64,
    },
    /// A Gauss-Newton step increased the cost; the step was undone (not converged).
    CostIncreased {
        /// The cost after the step.
        measured: f64,
        /// The cost before it.
        threshold: f64,
    },
    /// The gradient norm fell below `threshold` (converged; gradient methods, seed 002).
    GradientNorm {
        /// `‖grad f‖`.
        measured: f64,
        /// The tolerance.
        threshold: f64,
    },
    /// The Armijo line search found no decrease down to a step of `measured` (not converged;
    /// usually the cost is at its rounding floor with the gradient just above the tolerance).
    LineSearchFailed {
        /// The last step length tried.
        measured: f64,
        /// The gradient norm there.
        threshold: f64,
    },
}

impl TerminationReason {
    /// Whether this reason counts as convergence.
    #[must_use]
    pub fn is_converged(&self) -> bool {
        matches!(
            self,
            TerminationReason::RelativeCostDecrease { .. }
                | TerminationReason::PredictedDecrease { .. }
                | TerminationReason::AbsoluteCost { .. }
                | TerminationReason::StepNorm { .. }
                | TerminationReason::GradientNorm { .. }
        )
    }
}

/// One iteration (one linear solve).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// 1-based iteration number.
    pub iteration: usize,
    /// Cost before the step.
    pub cost_before: f64,
    /// Cost after the step (before it, if the step was rejected or not computed).
    pub cost_after: f64,
    /// The damping used (0 for Gauss-Newton).
    pub lambda: f64,
    /// `‖δ‖` (0 when the damped system could not be factorised).
    pub step_norm: f64,
    /// Actual over predicted decrease (LM), NaN for Gauss-Newton.
    pub gain_ratio: f64,
    /// Whether the step was kept.
    pub accepted: bool,
}

/// The outcome of [`levenberg_marquardt`](crate::levenberg_marquardt) or
/// [`gauss_newton`](crate::gauss_newton).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimizeReport {
    /// "lm" or "gn".
    pub solver: String,
    /// The cost at the initial values.
    pub initial_cost: f64,
    /// The cost at the returned values.
    pub final_cost: f64,
    /// Iterations (linear solves) run.
    pub iterations: usize,
    /// Whether a convergence criterion was met.
    pub converged: bool,
    /// Why the iteration stopped.
    pub termination: TerminationReason,
    /// One entry per iteration.
    pub steps: Vec<StepInfo>,
    /// Wall-clock seconds of the solve (from the first linearisation to the end).
    pub seconds: f64,
}
