//! Correspondence limit cycles of the re-association loop.
//!
//! ICP alternates a correspondence search at the running pose `Xₖ` with the minimiser of the
//! cost over those fixed correspondences. When the minimiser of set `A` lands where set `B` is
//! selected and the minimiser of `B` lands back where `A` is selected, the iterates repeat,
//! `Xₖ₊ₚ ≈ Xₖ`, with steps that never fall below the tolerances: the loop neither converges nor
//! diverges. The cost `fₖ` at each iterate (the mean squared residual of its own correspondence
//! set) is then periodic too.
//!
//! [`CycleDetector`] records every iterate `(Xₖ, fₖ, D_max)` and reports a cycle when either
//!
//! - a new iterate revisits an earlier one within the tolerances (scaled distance
//!   `max(‖Δt‖ / tol_t, |Δθ| / tol_θ) ≤ 1`, the convergence test's measure): the members are the
//!   iterates since that visit (period `p ≥ 2`), or
//! - the iteration cap is reached and the lowest cost of the last [`CYCLE_WINDOW`] iterates is no
//!   lower than the lowest before them (the cost stopped decreasing): the members are that window.
//!
//! The matcher then continues from the member with the lowest cost, which is the best estimate
//! the loop produced, provided the members lie within [`IcpConfig::max_cycle_spread`] of it;
//! a wider cycle is [`MatchError::NotConverged`](super::MatchError::NotConverged), a typed
//! failure, never a pose picked from an ambiguous set. The spread of the members about the best
//! is an uncertainty the Hessian at one correspondence set does not see:
//! [`LimitCycle::scatter`] is added to the reported covariance.

use estimate_manifold::{LieGroup, Manifold, SE2};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::IcpConfig;

/// Iterates of the cost-stagnation window (see the [module docs](self)).
pub const CYCLE_WINDOW: usize = 10;

/// How a run that ended on a limit cycle chose its pose (reported in
/// [`Alignment::limit_cycle`](super::Alignment::limit_cycle)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LimitCycle {
    /// Number of iterates in the cycle (the period for a revisit, [`CYCLE_WINDOW`] for a
    /// stagnating cost).
    pub period: usize,
    /// Largest scaled distance (in units of the tolerances, as the convergence test) of a member
    /// from the chosen lowest-cost one.
    pub spread: f64,
    /// `1/p Σ (Xᵢ ⊖ X_best)(Xᵢ ⊖ X_best)ᵀ` over the `p` members, in the `(x, y, θ)` right tangent:
    /// added to the covariance of the result.
    pub scatter: Matrix3<f64>,
}

/// One recorded iterate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Visit {
    /// The pose the correspondences were searched at.
    pub pose: SE2,
    /// Mean squared (weighted) residual of those correspondences at `pose`.
    pub cost: f64,
    /// The gate the pass used.
    pub dmax: f64,
}

/// What a detected cycle resolves to.
#[derive(Debug, Clone, Copy)]
pub(crate) enum CycleOutcome {
    /// Continue from this visit (the lowest cost of the cycle).
    Best(Visit, LimitCycle),
    /// The members are too far apart for any of them to be trusted: the scaled spread.
    TooWide(f64),
}

/// The iterates of one re-association loop (see the [module docs](self)).
#[derive(Debug, Default)]
pub(crate) struct CycleDetector {
    visits: Vec<Visit>,
}

/// Scaled distance of two poses: `max(‖Δt‖ / tol_t, |Δθ| / tol_θ)` of `a⁻¹ b`.
fn scaled_distance(config: &IcpConfig, a: &SE2, b: &SE2) -> f64 {
    let d = a.between(b);
    (d.translation().norm() / config.translation_tolerance)
        .max(d.theta().abs() / config.rotation_tolerance)
}

impl CycleDetector {
    /// Record the iterate a pass was run at.
    pub fn record(&mut self, visit: Visit) {
        self.visits.push(visit);
    }

    /// After the step to `next`: a cycle when `next` revisits an earlier iterate (other than the
    /// last, whose distance is the step itself) within the tolerances.
    pub fn revisit(&self, config: &IcpConfig, next: &SE2) -> Option<CycleOutcome> {
        let n = self.visits.len();
        let j = (0..n.saturating_sub(1))
            .rev()
            .find(|j| scaled_distance(config, &self.visits[*j].pose, next) <= 1.0)?;
        Some(self.resolve(config, j))
    }

    /// At the iteration cap: a cycle when the cost of the last [`CYCLE_WINDOW`] iterates stopped
    /// decreasing.
    pub fn stagnation(&self, config: &IcpConfig) -> Option<CycleOutcome> {
        let n = self.visits.len();
        if n < 2 * CYCLE_WINDOW {
            return None;
        }
        let best = |v: &[Visit]| v.iter().map(|v| v.cost).fold(f64::INFINITY, f64::min);
        let (before, window) = self.visits.split_at(n - CYCLE_WINDOW);
        (best(window) >= best(before) * (1.0 - 1e-9))
            .then(|| self.resolve(config, n - CYCLE_WINDOW))
    }

    /// The members `visits[first..]`: their lowest-cost one when all lie within the allowed
    /// spread of it.
    fn resolve(&self, config: &IcpConfig, first: usize) -> CycleOutcome {
        let members = &self.visits[first..];
        let best = members
            .iter()
            .copied()
            .min_by(|a, b| a.cost.total_cmp(&b.cost))
            .unwrap_or(members[0]);
        let spread = members
            .iter()
            .map(|m| scaled_distance(config, &best.pose, &m.pose))
            .fold(0.0, f64::max);
        if spread > config.max_cycle_spread {
            return CycleOutcome::TooWide(spread);
        }
        let scatter = members
            .iter()
            .map(|m| {
                let e = m.pose.minus(&best.pose);
                e * e.transpose()
            })
            .sum::<Matrix3<f64>>()
            / members.len() as f64;
        CycleOutcome::Best(
            best,
            LimitCycle {
                period: members.len(),
                spread,
                scatter,
            },
        )
    }
}
