//! Graduated non-convexity (GNC) for outlier-robust pose-graph optimisation: Yang, Antonante,
//! Tzoumas & Carlone 2020, "Graduated Non-Convexity for Robust Spatial Perception: From
//! Non-Minimal Solvers to Global Outlier Rejection" (IEEE RA-L), with the Geman-McClure and
//! truncated-least-squares (TLS) surrogates.
//!
//! GNC minimises `Σ wₖ ½ sₖ(x)` (`sₖ = ‖Rₖ rₖ‖²` the squared whitened residual) by alternating
//! a weighted least-squares solve (here: [`levenberg_marquardt`], warm-started) with a closed-form
//! weight update at the current residuals (Black-Rangarajan duality), while the control
//! parameter `μ` moves the surrogate from convex to the actual robust loss. With `uₖ = sₖ / c̄²`
//! (`c̄²` the inlier threshold on the squared whitened residual, by default the χ² 0.99
//! quantile of the factor's dimension):
//!
//! | loss | surrogate | weight update | `μ₀` | schedule | ends at |
//! |---|---|---|---|---|---|
//! | Geman-McClure | `μc̄² s / (μc̄² + s)` | `wₖ = (μ / (μ + uₖ))²` | `2 max uₖ` | `μ ← μ / κ` | `μ = 1` |
//! | TLS | see paper | `1` if `uₖ ≤ μ/(μ+1)`, `0` if `uₖ ≥ (μ+1)/μ`, else `√(μ(μ+1)/uₖ) − μ` | `1 / (2 max uₖ − 1)` | `μ ← κ μ` | binary weights |
//!
//! with `κ = 1.4` (the paper's and GTSAM's `GncOptimizer` defaults). The weight formulas are the
//! paper's closed-form solutions of the weight subproblem for GM and TLS, written here on the
//! normalised residual `uₖ`; the initial `μ` and the stopping
//! rules follow GTSAM's `GncOptimizer`, which implements the paper. Factors outside
//! [`GncParams::scope`] (by default the odometry edges) are known inliers with `wₖ = 1`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use estimate_core::{
    Evaluation, Factor, FactorError, Key, Linearization, NoiseModel, RobustKernel, Values,
};
use serde::{Deserialize, Serialize};

use crate::graph::FactorGraph;
use crate::optimizer::{LmParams, OptimizeError, ParamsError, levenberg_marquardt};
use crate::robust::{RobustScope, is_loop_closure};

/// The robust loss GNC graduates towards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GncLoss {
    /// Geman-McClure `c̄² s / (c̄² + s)`: outliers keep a small weight.
    GemanMcClure,
    /// Truncated least squares `min(s, c̄²)`: outliers end with weight exactly 0.
    #[default]
    TruncatedLeastSquares,
}

/// GNC parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GncParams {
    /// The loss.
    pub loss: GncLoss,
    /// The inlier threshold `c̄²` on the squared whitened residual `‖R r‖²`; `None` uses the χ²
    /// 0.99 quantile of each factor's dimension (11.34 for SE(2) edges, 16.81 for SE(3)).
    pub threshold: Option<f64>,
    /// The factor `κ` by which `μ` changes per outer iteration (> 1).
    pub mu_step: f64,
    /// Maximum outer iterations (weight updates).
    pub max_iterations: usize,
    /// Which factors may be outliers; the others are known inliers.
    pub scope: RobustScope,
    /// Stop when the weighted cost changes by less than this fraction between outer iterations
    /// (with the schedule finished for GM).
    pub cost_tolerance: f64,
    /// TLS: weights within this of 0 or 1 count as converged.
    pub weight_tolerance: f64,
    /// The inner Levenberg-Marquardt.
    pub lm: LmParams,
}

impl Default for GncParams {
    fn default() -> Self {
        Self {
            loss: GncLoss::default(),
            threshold: None,
            mu_step: 1.4,
            max_iterations: 100,
            scope: RobustScope::LoopClosures,
            cost_tolerance: 1e-8,
            weight_tolerance: 1e-8,
            lm: LmParams::default(),
        }
    }
}

impl GncParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// The first field out of range.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let bad = |field, value, expected| {
            Err(ParamsError {
                field,
                value,
                expected,
            })
        };
        if !(self.mu_step > 1.0 && self.mu_step.is_finite()) {
            return bad("mu_step", self.mu_step, "a finite number > 1");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "at least 1");
        }
        if let Some(t) = self.threshold {
            if !(t > 0.0 && t.is_finite()) {
                return bad("threshold", t, "a positive finite number");
            }
        }
        if self.cost_tolerance.is_nan() || self.cost_tolerance < 0.0 {
            return bad(
                "cost_tolerance",
                self.cost_tolerance,
                "a non-negative number",
            );
        }
        if self.weight_tolerance.is_nan() || self.weight_tolerance < 0.0 {
            return bad(
                "weight_tolerance",
                self.weight_tolerance,
                "a non-negative number",
            );
        }
        self.lm.validate()
    }
}

/// The outcome of [`gnc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GncReport {
    /// The final weight of every factor (1 for known inliers).
    pub weights: Vec<f64>,
    /// Indices of the factors classified as outliers (final weight < 0.5).
    pub outliers: Vec<usize>,
    /// Outer iterations (weight updates) run.
    pub iterations: usize,
    /// Levenberg-Marquardt iterations summed over all solves.
    pub lm_iterations: usize,
    /// The final control parameter.
    pub mu: f64,
    /// The weighted cost `Σ wₖ ½ sₖ` at the returned values.
    pub weighted_cost: f64,
    /// The unweighted cost of the factors classified as inliers.
    pub inlier_cost: f64,
    /// Whether a stopping rule (not the iteration limit) ended the run.
    pub converged: bool,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// The χ² 0.99 quantile for `dim` degrees of freedom (1 to 6), `None` beyond.
#[must_use]
pub fn chi2_99(dim: usize) -> Option<f64> {
    [6.635, 9.210, 11.345, 13.277, 15.086, 16.812]
        .get(dim.wrapping_sub(1))
        .copied()
}

/// Runs GNC on `graph`, updating `graph.values`. The factors are left as they were (unweighted);
/// the final weights are in the report.
///
/// # Errors
/// [`OptimizeError`] from the inner solves or invalid parameters; a factor outside the χ² table
/// with no `threshold` given is a [`ParamsError`] on `threshold`.
pub fn gnc(graph: &mut FactorGraph, params: &GncParams) -> Result<GncReport, OptimizeError> {
    params.validate()?;
    let start = Instant::now();
    let n = graph.factors.len();
    let mut thresholds = Vec::with_capacity(n);
    let mut candidate = Vec::with_capacity(n);
    for f in &graph.factors {
        let t = match params.threshold {
            Some(t) => t,
            None => chi2_99(f.dim()).ok_or(ParamsError {
                field: "threshold",
                value: f.dim() as f64,
                expected: "a threshold for factors of more than 6 dimensions",
            })?,
        };
        thresholds.push(t);
        candidate.push(match params.scope {
            RobustScope::All => true,
            RobustScope::LoopClosures => is_loop_closure(f.as_ref()),
        });
    }
    let shared: Vec<Arc<dyn Factor>> = core::mem::take(&mut graph.factors)
        .into_iter()
        .map(Arc::from)
        .collect();
    let weights: Vec<SharedWeight> = (0..n).map(|_| SharedWeight::new(1.0)).collect();
    let mut work = FactorGraph {
        factors: shared
            .iter()
            .zip(&weights)
            .map(|(f, w)| {
                Box::new(WeightedFactor::new(Arc::clone(f), w.clone())) as Box<dyn Factor>
            })
            .collect(),
        values: core::mem::take(&mut graph.values),
        fixed: graph.fixed.clone(),
    };
    let result = run(
        &mut work,
        &shared,
        &weights,
        &thresholds,
        &candidate,
        params,
    );
    graph.values = core::mem::take(&mut work.values);
    drop(work);
    graph.factors = shared
        .into_iter()
        .map(|f| Box::new(SharedFactor(f)) as Box<dyn Factor>)
        .collect();
    let (iterations, lm_iterations, mu, converged) = result?;
    let w: Vec<f64> = weights.iter().map(SharedWeight::get).collect();
    let mut weighted_cost = 0.0;
    let mut inlier_cost = 0.0;
    for (k, f) in graph.factors.iter().enumerate() {
        let c = f.error(&graph.values)?;
        weighted_cost += w[k] * c;
        if w[k] >= 0.5 {
            inlier_cost += c;
        }
    }
    Ok(GncReport {
        outliers: (0..n).filter(|&k| w[k] < 0.5).collect(),
        weights: w,
        iterations,
        lm_iterations,
        mu,
        weighted_cost,
        inlier_cost,
        converged,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The GNC loop; returns (outer iterations, LM iterations, final μ, converged).
fn run(
    work: &mut FactorGraph,
    factors: &[Arc<dyn Factor>],
    weights: &[SharedWeight],
    thresholds: &[f64],
    candidate: &[bool],
    params: &GncParams,
) -> Result<(usize, usize, f64, bool), OptimizeError> {
    let set = |k: usize, w: f64| weights[k].set(w);
    let get = |k: usize| weights[k].get();
    // normalised residuals u = s / c̄² (s = 2 × the factor's cost)
    let normalised = |values: &Values| -> Result<Vec<f64>, OptimizeError> {
        factors
            .iter()
            .zip(thresholds)
            .map(|(f, t)| Ok(2.0 * f.error(values)? / t))
            .collect()
    };
    let weighted_cost = |values: &Values| -> Result<f64, OptimizeError> {
        let mut c = 0.0;
        for (k, f) in factors.iter().enumerate() {
            c += get(k) * f.error(values)?;
        }
        Ok(c)
    };
    let mut lm_iterations = levenberg_marquardt(work, &params.lm)?.iterations;
    let u = normalised(&work.values)?;
    let u_max = u
        .iter()
        .zip(candidate)
        .filter(|(_, c)| **c)
        .map(|(u, _)| *u)
        .fold(0.0, f64::max);
    if u_max <= 1.0 {
        // every candidate is already an inlier of the final loss
        return Ok((0, lm_iterations, 1.0, true));
    }
    let mut mu = match params.loss {
        GncLoss::GemanMcClure => 2.0 * u_max,
        GncLoss::TruncatedLeastSquares => 1.0 / (2.0 * u_max - 1.0),
    };
    let mut previous = weighted_cost(&work.values)?;
    let mut converged = false;
    let mut iterations = 0;
    let mut u = u;
    while iterations < params.max_iterations {
        iterations += 1;
        for (k, &uk) in u.iter().enumerate() {
            if !candidate[k] {
                continue;
            }
            let w = match params.loss {
                GncLoss::GemanMcClure => (mu / (mu + uk)).powi(2),
                GncLoss::TruncatedLeastSquares => {
                    if uk >= (mu + 1.0) / mu {
                        0.0
                    } else if uk <= mu / (mu + 1.0) {
                        1.0
                    } else {
                        ((mu * (mu + 1.0) / uk).sqrt() - mu).clamp(0.0, 1.0)
                    }
                }
            };
            set(k, w);
        }
        lm_iterations += levenberg_marquardt(work, &params.lm)?.iterations;
        u = normalised(&work.values)?;
        let cost = weighted_cost(&work.values)?;
        let change = (previous - cost).abs() / previous.max(f64::MIN_POSITIVE);
        previous = cost;
        let done = match params.loss {
            GncLoss::GemanMcClure => mu <= 1.0 && change < params.cost_tolerance.max(1e-12),
            GncLoss::TruncatedLeastSquares => {
                let binary = (0..factors.len()).all(|k| {
                    let w = get(k);
                    w <= params.weight_tolerance || w >= 1.0 - params.weight_tolerance
                });
                binary || change < params.cost_tolerance
            }
        };
        if done {
            converged = true;
            break;
        }
        mu = match params.loss {
            GncLoss::GemanMcClure => (mu / params.mu_step).max(1.0),
            GncLoss::TruncatedLeastSquares => mu * params.mu_step,
        };
    }
    Ok((iterations, lm_iterations, mu, converged))
}

/// A weight shared between the factors it scales and whoever decides it (the bits of an `f64`
/// in an atomic, so a [`Factor`] holding it stays `Send + Sync`). Clones share the value.
#[derive(Debug, Clone)]
pub struct SharedWeight(Arc<AtomicU64>);

impl SharedWeight {
    /// A weight starting at `w`.
    #[must_use]
    pub fn new(w: f64) -> Self {
        Self(Arc::new(AtomicU64::new(w.to_bits())))
    }

    /// The current value.
    #[must_use]
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }

    /// Sets the value (seen by every clone).
    pub fn set(&self, w: f64) {
        self.0.store(w.to_bits(), Ordering::Relaxed);
    }
}

/// A factor scaled by a [`SharedWeight`] `w`: cost `w · inner cost`, linearisation `√w ·` the
/// inner one (how [`gnc`] weights its factors, and how the `laser_slam` sensor hands the
/// backend loop closures whose inlier decision may change after they were emitted).
///
/// ```
/// use estimate_core::{Factor, Key, Values};
/// use estimate_graph::gnc::{SharedWeight, WeightedFactor};
/// use estimate_graph::BetweenSE2;
/// use estimate_manifold::SE2;
/// use nalgebra::DMatrix;
///
/// let f = BetweenSE2::new(Key::new('x', 0), Key::new('x', 5), SE2::new(1.0, 0.0, 0.0),
///     &DMatrix::identity(3, 3)).unwrap();
/// let w = SharedWeight::new(1.0);
/// let weighted = WeightedFactor::new(std::sync::Arc::new(f), w.clone());
/// let mut v = Values::new();
/// v.insert(Key::new('x', 0), SE2::new(0.0, 0.0, 0.0));
/// v.insert(Key::new('x', 5), SE2::new(0.0, 0.0, 0.0));
/// assert!((weighted.error(&v).unwrap() - 0.5).abs() < 1e-12);
/// w.set(0.0); // rejected: no cost, no pull
/// assert_eq!(weighted.error(&v).unwrap(), 0.0);
/// ```
#[derive(Debug, Clone)]
pub struct WeightedFactor {
    inner: Arc<dyn Factor>,
    weight: SharedWeight,
}

impl WeightedFactor {
    /// `inner` scaled by `weight`.
    #[must_use]
    pub fn new(inner: Arc<dyn Factor>, weight: SharedWeight) -> Self {
        Self { inner, weight }
    }

    /// The weight.
    #[must_use]
    pub fn weight(&self) -> &SharedWeight {
        &self.weight
    }

    /// The unweighted factor.
    #[must_use]
    pub fn inner(&self) -> &dyn Factor {
        self.inner.as_ref()
    }
}

impl Factor for WeightedFactor {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn keys(&self) -> &[Key] {
        self.inner.keys()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn noise(&self) -> &dyn NoiseModel {
        self.inner.noise()
    }
    fn weight(&self) -> f64 {
        self.weight.get() * self.inner.weight()
    }
    fn robust(&self) -> Option<&dyn RobustKernel> {
        self.inner.robust()
    }
    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        self.inner.evaluate(values, jacobians)
    }
    fn error(&self, values: &Values) -> Result<f64, FactorError> {
        Ok(self.weight.get() * self.inner.error(values)?)
    }
    fn linearize(&self, values: &Values) -> Result<Linearization, FactorError> {
        let mut lin = self.inner.linearize(values)?;
        let s = self.weight.get().sqrt();
        if s != 1.0 {
            lin.residual *= s;
            for j in &mut lin.jacobians {
                *j *= s;
            }
        }
        Ok(lin)
    }
}

/// A factor behind an [`Arc`], delegating every method (how [`gnc`] hands the factors back).
#[derive(Debug)]
pub struct SharedFactor(pub Arc<dyn Factor>);

impl Factor for SharedFactor {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn keys(&self) -> &[Key] {
        self.0.keys()
    }
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn noise(&self) -> &dyn NoiseModel {
        self.0.noise()
    }
    fn robust(&self) -> Option<&dyn RobustKernel> {
        self.0.robust()
    }
    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        self.0.evaluate(values, jacobians)
    }
    fn error(&self, values: &Values) -> Result<f64, FactorError> {
        self.0.error(values)
    }
    fn linearize(&self, values: &Values) -> Result<Linearization, FactorError> {
        self.0.linearize(values)
    }
}
