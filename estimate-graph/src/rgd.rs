//! RPGO (Knuth & Barooah, seed 002, Sec. III): Riemannian gradient descent on the product
//! manifold `(SO(3) × R³)ⁿ` (SE(2) graphs embedded, see [`crate::product_graph`]) for the cost
//! `f = Σ_e g_e` (eq. 2) with the pose-edge cost of eq. 4.
//!
//! One step is eq. 7: `R_i ← R_i Exp(−α ω_i)`, `t_i ← t_i − α grad_{t_i} f`, where `ω_i` is the
//! vector of the skew part of `R_iᵀ ∂f/∂R_i` (the Riemannian gradient for the bi-invariant
//! metric). The step size `α` comes from an Armijo backtracking line search
//! `f(x_α) ≤ f(x) − c α ‖grad‖²` (c = 10⁻⁴, halving); the first trial step of each search is
//! the Barzilai-Borwein step `sᵀs / |sᵀy|` of the previous iteration (gradients compared
//! without parallel transport, a heuristic — the Armijo test alone guarantees the decrease), so
//! descent does not crawl on badly scaled graphs. The iteration stops when `‖grad f‖ ≤ tol`
//! (the paper's criterion), or after `max_iterations`.

use std::time::Instant;

use estimate_manifold::{LieGroup, SO3};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::optimizer::{OptimizeReport, ParamsError, StepInfo, TerminationReason};
use crate::product_graph::{ProductGraph, Weighting};

/// Parameters of [`riemannian_gradient_descent`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RgdParams {
    /// Maximum number of gradient steps.
    pub max_iterations: usize,
    /// Stop when the gradient norm is at most this (seed 002, Sec. III).
    pub gradient_tolerance: f64,
    /// Also stop when an accepted step decreases `f` by less than this fraction (0, the
    /// default, disables it: the paper stops on the gradient norm only).
    pub relative_cost_tolerance: f64,
    /// The Armijo sufficient-decrease constant `c`.
    pub armijo: f64,
    /// The weighting of the eq. 4 costs ("unweighted" = the paper).
    pub weighting: Weighting,
}

impl Default for RgdParams {
    fn default() -> Self {
        Self {
            max_iterations: 20_000,
            gradient_tolerance: 1e-6,
            relative_cost_tolerance: 0.0,
            armijo: 1e-4,
            weighting: Weighting::Information,
        }
    }
}

impl RgdParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// The first field out of range.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let bad = |field, value, expected| ParamsError {
            field,
            value,
            expected,
        };
        if self.max_iterations == 0 {
            return Err(bad("max_iterations", 0.0, "at least 1"));
        }
        if self.gradient_tolerance.is_nan() || self.gradient_tolerance < 0.0 {
            return Err(bad(
                "gradient_tolerance",
                self.gradient_tolerance,
                "a non-negative number",
            ));
        }
        if self.relative_cost_tolerance.is_nan() || self.relative_cost_tolerance < 0.0 {
            return Err(bad(
                "relative_cost_tolerance",
                self.relative_cost_tolerance,
                "a non-negative number",
            ));
        }
        if !(self.armijo > 0.0 && self.armijo < 1.0) {
            return Err(bad("armijo", self.armijo, "in (0, 1)"));
        }
        Ok(())
    }
}

/// The outcome of [`riemannian_gradient_descent`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RgdReport {
    /// The common report; `initial_cost`/`final_cost` are the SE-Log cost of the LM solver
    /// (DESIGN.md's `final_cost`), for comparability across solvers.
    pub report: OptimizeReport,
    /// `f = Σ g_e` (seed 002, eqs. 2 and 4) at the initial poses.
    pub product_initial_cost: f64,
    /// `f` at the returned poses.
    pub product_final_cost: f64,
    /// `‖grad f‖` at the returned poses.
    pub gradient_norm: f64,
    /// The weighting used.
    pub weighting: Weighting,
}

/// The result of a generic descent.
pub(crate) struct Descent {
    pub iterations: usize,
    pub cost: f64,
    pub gradient_norm: f64,
    pub termination: TerminationReason,
    pub steps: Vec<StepInfo>,
}

/// Armijo-backtracking gradient descent with Barzilai-Borwein trial steps on a manifold:
/// `eval(x)` returns `(f, grad)`, `cost(x)` returns `f`, `retract(x, g, α)` moves `x` by
/// `−α g`. Shared by RPGO and the SE-Sync rotation refinement of [`crate::certification`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn descend<S>(
    x: &mut S,
    eval: impl Fn(&S) -> (f64, Vec<f64>),
    cost: impl Fn(&S) -> f64,
    retract: impl Fn(&S, &[f64], f64) -> S,
    max_iterations: usize,
    gradient_tolerance: f64,
    relative_cost_tolerance: f64,
    armijo: f64,
) -> Descent {
    let (mut f, mut g) = eval(x);
    let norm2 = |g: &[f64]| g.iter().map(|v| v * v).sum::<f64>();
    let mut gn2 = norm2(&g);
    let mut alpha = 1.0 / gn2.sqrt().max(1.0);
    let mut steps = Vec::new();
    let mut termination = TerminationReason::MaxIterations {
        measured: max_iterations,
        threshold: max_iterations,
    };
    let mut iterations = 0;
    for it in 1..=max_iterations {
        if gn2.sqrt() <= gradient_tolerance {
            termination = TerminationReason::GradientNorm {
                measured: gn2.sqrt(),
                threshold: gradient_tolerance,
            };
            break;
        }
        iterations = it;
        let mut a = alpha;
        let mut accepted = None;
        for _ in 0..60 {
            let cand = retract(x, &g, a);
            let fc = cost(&cand);
            if fc.is_finite() && fc <= f - armijo * a * gn2 {
                accepted = Some((cand, fc));
                break;
            }
            a *= 0.5;
        }
        let Some((cand, fc)) = accepted else {
            steps.push(StepInfo {
                iteration: it,
                cost_before: f,
                cost_after: f,
                lambda: a,
                step_norm: 0.0,
                gain_ratio: f64::NAN,
                accepted: false,
            });
            termination = TerminationReason::LineSearchFailed {
                measured: a,
                threshold: gn2.sqrt(),
            };
            break;
        };
        let (fn_, gn) = eval(&cand);
        // Barzilai-Borwein: s = −a g, y = g_new − g.
        let sy: f64 = g.iter().zip(&gn).map(|(o, n)| -a * o * (n - o)).sum();
        let ss = a * a * gn2;
        alpha = if sy.abs() > 1e-300 {
            (ss / sy.abs()).clamp(1e-12, 1e6)
        } else {
            a * 2.0
        };
        steps.push(StepInfo {
            iteration: it,
            cost_before: f,
            cost_after: fc,
            lambda: a,
            step_norm: a * gn2.sqrt(),
            gain_ratio: f64::NAN,
            accepted: true,
        });
        *x = cand;
        let rel = (f - fn_) / f.abs().max(1e-300);
        f = fn_;
        g = gn;
        gn2 = norm2(&g);
        if rel < relative_cost_tolerance {
            termination = TerminationReason::RelativeCostDecrease {
                measured: rel,
                threshold: relative_cost_tolerance,
            };
            break;
        }
        if f <= 0.0 {
            termination = TerminationReason::AbsoluteCost {
                measured: f,
                threshold: 0.0,
            };
            break;
        }
    }
    if gn2.sqrt() <= gradient_tolerance {
        termination = TerminationReason::GradientNorm {
            measured: gn2.sqrt(),
            threshold: gradient_tolerance,
        };
    }
    Descent {
        iterations,
        cost: f,
        gradient_norm: gn2.sqrt(),
        termination,
        steps,
    }
}

type Poses = (Vec<SO3>, Vec<Vector3<f64>>);

/// Runs RPGO (seed 002, eq. 7) on `graph` from its current poses and leaves the result there.
///
/// The report's `termination` is [`TerminationReason::GradientNorm`] when the gradient
/// criterion is met.
///
/// # Errors
/// [`ParamsError`] for parameters out of range.
pub fn riemannian_gradient_descent(
    graph: &mut ProductGraph,
    params: &RgdParams,
) -> Result<RgdReport, ParamsError> {
    params.validate()?;
    let start = Instant::now();
    let w = params.weighting;
    let initial_se = graph.se_log_cost();
    let product_initial_cost = graph.product_cost(w);
    let n = graph.len();
    let mut x: Poses = (graph.rotations.clone(), graph.translations.clone());
    let g_ref = &*graph;
    let eval = |x: &Poses| {
        let (f, gr, gt) = g_ref.gradient_at(&x.0, &x.1, w);
        let mut flat = Vec::with_capacity(6 * n);
        for i in 0..n {
            flat.extend_from_slice(gr[i].as_slice());
            flat.extend_from_slice(gt[i].as_slice());
        }
        (f, flat)
    };
    let cost = |x: &Poses| g_ref.product_cost_at(&x.0, &x.1, w);
    let retract = |x: &Poses, g: &[f64], a: f64| {
        let mut r = x.0.clone();
        let mut t = x.1.clone();
        for i in 0..n {
            let o = 6 * i;
            let wr = Vector3::new(g[o], g[o + 1], g[o + 2]);
            let wt = Vector3::new(g[o + 3], g[o + 4], g[o + 5]);
            r[i] = r[i].compose(&SO3::exp(&(-a * wr))).normalized();
            t[i] -= a * wt;
        }
        (r, t)
    };
    let d = descend(
        &mut x,
        eval,
        cost,
        retract,
        params.max_iterations,
        params.gradient_tolerance,
        params.relative_cost_tolerance,
        params.armijo,
    );
    graph.rotations = x.0;
    graph.translations = x.1;
    let final_se = graph.se_log_cost();
    Ok(RgdReport {
        report: OptimizeReport {
            solver: "rgd".to_owned(),
            initial_cost: initial_se,
            final_cost: final_se,
            iterations: d.iterations,
            converged: d.termination.is_converged(),
            termination: d.termination,
            steps: d.steps,
            seconds: start.elapsed().as_secs_f64(),
        },
        product_initial_cost,
        product_final_cost: d.cost,
        gradient_norm: d.gradient_norm,
        weighting: w,
    })
}
