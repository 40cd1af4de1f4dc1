//! Gauss-Newton on the manifold: `H δ = −g`, `X ← X ⊕ δ`, until a stopping criterion holds.

use std::time::Instant;

use super::{
    Damping, GnParams, OptimizeError, OptimizeReport, Problem, StepInfo, TerminationReason,
};
use crate::graph::FactorGraph;

/// Runs Gauss-Newton on `graph`, updating `graph.values` in place.
///
/// A step that increases the cost is undone and ends the run with
/// [`TerminationReason::CostIncreased`] (Gauss-Newton has no globalisation; use
/// [`levenberg_marquardt`](crate::levenberg_marquardt) for hard problems).
///
/// # Errors
/// [`OptimizeError`] for invalid parameters, unevaluable factors, an unanchored or
/// rank-deficient graph.
pub fn gauss_newton(
    graph: &mut FactorGraph,
    params: &GnParams,
) -> Result<OptimizeReport, OptimizeError> {
    params.validate()?;
    let start = Instant::now();
    let mut problem = Problem::new(graph)?;
    let mut cost = problem.linearize(graph, &graph.values)?;
    let initial_cost = cost;
    let mut steps = Vec::new();
    let mut termination = TerminationReason::MaxIterations {
        measured: params.max_iterations,
        threshold: params.max_iterations,
    };
    if cost < params.absolute_cost_tolerance {
        termination = TerminationReason::AbsoluteCost {
            measured: cost,
            threshold: params.absolute_cost_tolerance,
        };
    } else {
        for iteration in 1..=params.max_iterations {
            problem.solve(0.0, Damping::Identity)?;
            let step_norm = problem.step_norm();
            let mut trial = graph.values.clone();
            problem.retract(&mut trial)?;
            let new_cost = problem.linearize(graph, &trial)?;
            let accepted = new_cost <= cost;
            steps.push(StepInfo {
                iteration,
                cost_before: cost,
                cost_after: if accepted { new_cost } else { cost },
                lambda: 0.0,
                step_norm,
                gain_ratio: f64::NAN,
                accepted,
            });
            if !accepted {
                termination = TerminationReason::CostIncreased {
                    measured: new_cost,
                    threshold: cost,
                };
                break;
            }
            graph.values = trial;
            let relative = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
            cost = new_cost;
            if new_cost < params.absolute_cost_tolerance {
                termination = TerminationReason::AbsoluteCost {
                    measured: new_cost,
                    threshold: params.absolute_cost_tolerance,
                };
                break;
            }
            if relative < params.relative_cost_tolerance {
                termination = TerminationReason::RelativeCostDecrease {
                    measured: relative,
                    threshold: params.relative_cost_tolerance,
                };
                break;
            }
            if step_norm < params.step_tolerance {
                termination = TerminationReason::StepNorm {
                    measured: step_norm,
                    threshold: params.step_tolerance,
                };
                break;
            }
        }
    }
    Ok(OptimizeReport {
        solver: "gn".to_owned(),
        initial_cost,
        final_cost: cost,
        iterations: steps.len(),
        converged: termination.is_converged(),
        termination,
        steps,
        seconds: start.elapsed().as_secs_f64(),
    })
}
