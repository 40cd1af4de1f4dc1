//! Parameters of the optimisers: plain serde structs with `#[serde(default, deny_unknown_fields)]`,
//! one `Default`, and `validate()`.

use serde::{Deserialize, Serialize};

/// A field users cannot name, so the parameter structs can grow without breaking
/// `Params { field: value, ..Default::default() }` (faer's `NonExhaustive` pattern).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NonExhaustive(());

/// An out-of-range parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter `{field}` = {value}: expected {expected}")]
pub struct ParamsError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What is allowed.
    pub expected: &'static str,
}

/// What Levenberg-Marquardt adds to `H` before solving.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    /// `H + λ I` (Levenberg 1944); GTSAM's default (`diagonalDamping = false`).
    #[default]
    Identity,
    /// `H + λ diag(H)` (Marquardt 1963): scale-invariant, GTSAM's `diagonalDamping = true`.
    Diagonal,
}

/// Levenberg-Marquardt parameters.
///
/// The defaults damp like GTSAM (`λ₀ = 1e-5`, `H + λI`) but update `λ` with Nielsen's rule and
/// stop on tighter tolerances than GTSAM's `1e-5`, so that the standard benchmarks reach their
/// reference costs to about `1e-8` relative.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmParams {
    /// Maximum number of accepted-or-rejected iterations.
    pub max_iterations: usize,
    /// Stop when an accepted step decreases the cost by less than this fraction of it.
    pub relative_cost_tolerance: f64,
    /// Stop when the cost falls below this.
    pub absolute_cost_tolerance: f64,
    /// Stop when the step's Euclidean norm is below this.
    pub step_tolerance: f64,
    /// Stop (converged) when the gradient's largest component `‖g‖∞ = ‖Aᵀb‖∞` at the current
    /// values is below this; `0` (the default) disables the test.
    pub gradient_tolerance: f64,
    /// The initial damping `λ₀`.
    pub initial_lambda: f64,
    /// Give up (not converged) when `λ` exceeds this.
    pub max_lambda: f64,
    /// `λ` is never decreased below this.
    pub min_lambda: f64,
    /// The strongest decrease of `λ` after an accepted step: Nielsen's update
    /// `λ ← λ · max(lambda_decrease, 1 − (2ϱ − 1)³)`. Nielsen's own value is `1/3`; the default
    /// `0.1` matches GTSAM's `lambdaFactor = 10` for steps the model predicts well (`ϱ ≈ 1`),
    /// which halves the iterations on problems whose Hessian has eigenvalues near `λ₀`
    /// (parking-garage: 12 → 8).
    pub lambda_decrease: f64,
    /// `H + λI` or `H + λ diag(H)`.
    pub damping: Damping,
    /// Reserved for future fields.
    #[doc(hidden)]
    #[serde(skip)]
    pub non_exhaustive: NonExhaustive,
}

impl Default for LmParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_cost_tolerance: 1e-9,
            absolute_cost_tolerance: 1e-12,
            step_tolerance: 1e-10,
            gradient_tolerance: 0.0,
            initial_lambda: 1e-5,
            max_lambda: 1e10,
            min_lambda: 1e-12,
            lambda_decrease: 0.1,
            damping: Damping::Identity,
            non_exhaustive: NonExhaustive(()),
        }
    }
}

fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), ParamsError> {
    if ok && !value.is_nan() {
        Ok(())
    } else {
        Err(ParamsError {
            field,
            value,
            expected,
        })
    }
}

/// The stopping criteria GN and LM share: at least one iteration, non-negative tolerances.
fn check_stopping(
    max_iterations: usize,
    relative_cost_tolerance: f64,
    absolute_cost_tolerance: f64,
    step_tolerance: f64,
) -> Result<(), ParamsError> {
    check(
        "max_iterations",
        max_iterations as f64,
        max_iterations > 0,
        "at least 1",
    )?;
    check(
        "relative_cost_tolerance",
        relative_cost_tolerance,
        relative_cost_tolerance >= 0.0,
        "a non-negative number",
    )?;
    check(
        "absolute_cost_tolerance",
        absolute_cost_tolerance,
        absolute_cost_tolerance >= 0.0,
        "a non-negative number",
    )?;
    check(
        "step_tolerance",
        step_tolerance,
        step_tolerance >= 0.0,
        "a non-negative number",
    )
}

impl LmParams {
    /// Checks every field's range.
    ///
    /// # Errors
    /// The first field out of range.
    pub fn validate(&self) -> Result<(), ParamsError> {
        check_stopping(
            self.max_iterations,
            self.relative_cost_tolerance,
            self.absolute_cost_tolerance,
            self.step_tolerance,
        )?;
        check(
            "gradient_tolerance",
            self.gradient_tolerance,
            self.gradient_tolerance >= 0.0,
            "a non-negative number",
        )?;
        check(
            "initial_lambda",
            self.initial_lambda,
            self.initial_lambda > 0.0 && self.initial_lambda.is_finite(),
            "a positive finite number",
        )?;
        check(
            "min_lambda",
            self.min_lambda,
            self.min_lambda >= 0.0 && self.min_lambda <= self.initial_lambda,
            "between 0 and initial_lambda",
        )?;
        check(
            "lambda_decrease",
            self.lambda_decrease,
            self.lambda_decrease > 0.0 && self.lambda_decrease <= 1.0,
            "a factor in (0, 1]",
        )?;
        check(
            "max_lambda",
            self.max_lambda,
            self.max_lambda >= self.initial_lambda,
            "at least initial_lambda",
        )
    }
}

/// Gauss-Newton parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnParams {
    /// Maximum number of iterations.
    pub max_iterations: usize,
    /// Stop when a step decreases the cost by less than this fraction of it.
    pub relative_cost_tolerance: f64,
    /// Stop when the cost falls below this.
    pub absolute_cost_tolerance: f64,
    /// Stop when the step's Euclidean norm is below this.
    pub step_tolerance: f64,
    /// Reserved for future fields.
    #[doc(hidden)]
    #[serde(skip)]
    pub non_exhaustive: NonExhaustive,
}

impl Default for GnParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_cost_tolerance: 1e-9,
            absolute_cost_tolerance: 1e-12,
            step_tolerance: 1e-10,
            non_exhaustive: NonExhaustive(()),
        }
    }
}

impl GnParams {
    /// Checks every field's range.
    ///
    /// # Errors
    /// The first field out of range.
    pub fn validate(&self) -> Result<(), ParamsError> {
        check_stopping(
            self.max_iterations,
            self.relative_cost_tolerance,
            self.absolute_cost_tolerance,
            self.step_tolerance,
        )
    }
}
