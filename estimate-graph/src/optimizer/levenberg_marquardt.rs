//! Levenberg-Marquardt on the manifold with Nielsen's damping update.
//!
//! Each iteration solves `(H + λD) δ = −g` (`D = I`, GTSAM's default, or `diag(H)`), tries
//! `X ⊕ δ`, and compares the actual decrease with the model's, `ϱ = (F(X) − F(X ⊕ δ)) /
//! (½ δᵀ(λDδ − g))`. A step with `ϱ > 0` is accepted and the damping relaxed by
//! `λ ← λ · max(β, 1 − (2ϱ − 1)³)`, `ν ← 2` (Nielsen's `β = 1/3`; ours defaults to `β = 0.1`,
//! [`LmParams::lambda_decrease`]); otherwise it is rejected and `λ ← λν`, `ν ← 2ν`
//! (Nielsen 1999, "Damping parameter in Marquardt's method", IMM-REP-1999-05; Madsen, Nielsen &
//! Tingleff 2004, "Methods for non-linear least squares problems", Algorithm 3.16). A damped
//! matrix that is not positive definite counts as a rejected step.
//!
//! Stopping: an accepted step whose relative decrease is below
//! [`LmParams::relative_cost_tolerance`], a step below [`LmParams::step_tolerance`], or — before
//! a step is tried, while `λ ≤ λ₀` — a *predicted* decrease `½ δᵀ(λDδ − g)` below the same
//! relative tolerance ([`TerminationReason::PredictedDecrease`]): the model says the remaining
//! decrease is below the tolerance, so the step is not evaluated (one cost evaluation saved at
//! convergence; and no run of rejected steps when the cost has reached its rounding floor, where
//! actual decreases are noise).

use std::time::Instant;

use super::{LmParams, OptimizeError, OptimizeReport, Problem, StepInfo, TerminationReason};
use crate::graph::FactorGraph;

/// Runs Levenberg-Marquardt on `graph`, updating `graph.values` in place.
///
/// # Errors
/// [`OptimizeError`] for invalid parameters, unevaluable factors or an unanchored graph. Not
/// converging is not an error: see [`OptimizeReport::termination`].
pub fn levenberg_marquardt(
    graph: &mut FactorGraph,
    params: &LmParams,
) -> Result<OptimizeReport, OptimizeError> {
    params.validate()?;
    let start = Instant::now();
    let mut problem = Problem::new(graph)?;
    let mut cost = problem.linearize(graph, &graph.values)?;
    let initial_cost = cost;
    let mut lambda = params.initial_lambda;
    let mut nu = 2.0;
    let mut steps = Vec::new();
    let mut termination = TerminationReason::MaxIterations {
        measured: params.max_iterations,
        threshold: params.max_iterations,
    };
    let mut trial = graph.values.clone();
    if cost < params.absolute_cost_tolerance {
        termination = TerminationReason::AbsoluteCost {
            measured: cost,
            threshold: params.absolute_cost_tolerance,
        };
    } else {
        for iteration in 1..=params.max_iterations {
            if params.gradient_tolerance > 0.0 {
                let g = problem
                    .gradient()
                    .iter()
                    .fold(0.0_f64, |m, v| m.max(v.abs()));
                if g < params.gradient_tolerance {
                    termination = TerminationReason::GradientNorm {
                        measured: g,
                        threshold: params.gradient_tolerance,
                    };
                    break;
                }
            }
            let solved = match problem.solve(lambda, params.damping) {
                Ok(_) => true,
                Err(OptimizeError::RankDeficient { .. }) if lambda > 0.0 => false,
                Err(e) => return Err(e),
            };
            let mut info = StepInfo {
                iteration,
                cost_before: cost,
                cost_after: cost,
                lambda,
                step_norm: 0.0,
                gain_ratio: f64::NAN,
                accepted: false,
            };
            if solved {
                info.step_norm = problem.step_norm();
                if info.step_norm < params.step_tolerance {
                    steps.push(info);
                    termination = TerminationReason::StepNorm {
                        measured: info.step_norm,
                        threshold: params.step_tolerance,
                    };
                    break;
                }
                let predicted = problem.predicted_decrease(lambda, params.damping);
                // With λ ≤ λ₀ the damped model's decrease is close to the undamped one, which
                // estimates how far the cost is above the local minimum: when even that is below
                // the relative tolerance, the step could not pass the relative-decrease test.
                // Stopping here saves trying it — and, at the rounding floor of the cost, the
                // chain of rejected steps with growing λ that would follow.
                if lambda <= params.initial_lambda
                    && predicted.is_finite()
                    && predicted <= params.relative_cost_tolerance * cost
                {
                    steps.push(info);
                    termination = TerminationReason::PredictedDecrease {
                        measured: predicted / cost.max(f64::MIN_POSITIVE),
                        threshold: params.relative_cost_tolerance,
                    };
                    break;
                }
                trial.clone_from(&graph.values);
                problem.retract(&mut trial)?;
                let new_cost = graph.cost_at(&trial).unwrap_or(f64::INFINITY);
                let rho = (cost - new_cost) / predicted;
                info.gain_ratio = rho;
                if rho > 0.0 && new_cost.is_finite() {
                    info.accepted = true;
                    info.cost_after = new_cost;
                    core::mem::swap(&mut graph.values, &mut trial);
                    let relative = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
                    let factor = 1.0 - (2.0 * rho - 1.0).powi(3);
                    lambda = (lambda * factor.max(params.lambda_decrease)).max(params.min_lambda);
                    nu = 2.0;
                    steps.push(info);
                    if new_cost < params.absolute_cost_tolerance {
                        termination = TerminationReason::AbsoluteCost {
                            measured: new_cost,
                            threshold: params.absolute_cost_tolerance,
                        };
                        cost = new_cost;
                        break;
                    }
                    if relative < params.relative_cost_tolerance {
                        termination = TerminationReason::RelativeCostDecrease {
                            measured: relative,
                            threshold: params.relative_cost_tolerance,
                        };
                        cost = new_cost;
                        break;
                    }
                    cost = problem.linearize(graph, &graph.values)?;
                    continue;
                }
            }
            steps.push(info);
            lambda *= nu;
            nu *= 2.0;
            if lambda > params.max_lambda {
                termination = TerminationReason::LambdaTooLarge {
                    measured: lambda,
                    threshold: params.max_lambda,
                };
                break;
            }
        }
    }
    Ok(OptimizeReport {
        solver: "lm".to_owned(),
        initial_cost,
        final_cost: cost,
        iterations: steps.len(),
        converged: termination.is_converged(),
        termination,
        steps,
        seconds: start.elapsed().as_secs_f64(),
    })
}
