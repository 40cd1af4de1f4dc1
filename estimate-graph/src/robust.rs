//! Robust kernels on graph edges: [`Robustified`] wraps any factor with a kernel from
//! `estimate-core` ([`RobustConfig`], e.g. `huber:1.345` from the CLI), and
//! [`attach_robust`] applies one to every factor or only to the loop closures
//! ([`RobustScope`]).
//!
//! The wrapped factor's cost is `½ ρ(‖R r‖²)` and its linearisation is scaled by `√ρ'`
//! (IRLS), exactly as the defaults of [`Factor`] compute them; see
//! [`RobustKernel`](estimate_core::RobustKernel) for the kernels.

use estimate_core::{
    Evaluation, Factor, FactorError, Key, NoiseModel, RobustConfig, RobustError, RobustKernel,
    Values,
};
use serde::{Deserialize, Serialize};

use crate::graph::FactorGraph;

/// Which factors [`attach_robust`] gives the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustScope {
    /// Every factor.
    #[default]
    All,
    /// Only loop closures: factors between two keys that are not consecutive (different
    /// symbols, or indices differing by more than one). Odometry (`i → i ± 1`) and unary
    /// factors keep their plain quadratic cost.
    LoopClosures,
}

impl core::str::FromStr for RobustScope {
    type Err = String;

    /// `all` or `loop_closures` (also `loop-closures`).
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().replace('-', "_").as_str() {
            "all" => Ok(Self::All),
            "loop_closures" => Ok(Self::LoopClosures),
            other => Err(format!(
                "unknown robust scope `{other}`; expected `all` or `loop_closures`"
            )),
        }
    }
}

/// Whether a factor is a loop closure in the sense of [`RobustScope::LoopClosures`]: exactly two
/// keys that are not consecutive ids of one symbol.
#[must_use]
pub fn is_loop_closure(factor: &dyn Factor) -> bool {
    match factor.keys() {
        [a, b] => a.symbol() != b.symbol() || a.index().abs_diff(b.index()) != 1,
        _ => false,
    }
}

/// A factor with a robust kernel (replacing any kernel the inner factor had).
#[derive(Debug)]
pub struct Robustified {
    inner: Box<dyn Factor>,
    kernel: Box<dyn RobustKernel>,
}

impl Robustified {
    /// `inner` with `kernel`.
    #[must_use]
    pub fn new(inner: Box<dyn Factor>, kernel: Box<dyn RobustKernel>) -> Self {
        Self { inner, kernel }
    }

    /// The wrapped factor.
    #[must_use]
    pub fn inner(&self) -> &dyn Factor {
        self.inner.as_ref()
    }
}

impl Factor for Robustified {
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

    fn robust(&self) -> Option<&dyn RobustKernel> {
        Some(self.kernel.as_ref())
    }

    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        self.inner.evaluate(values, jacobians)
    }
}

/// Wraps the factors of `graph` selected by `scope` with the kernel `config`; returns how many
/// were wrapped.
///
/// # Errors
/// [`RobustError`] when the kernel's parameter is invalid (nothing is changed then).
pub fn attach_robust(
    graph: &mut FactorGraph,
    config: &RobustConfig,
    scope: RobustScope,
) -> Result<usize, RobustError> {
    config.build()?;
    let mut count = 0;
    let factors = core::mem::take(&mut graph.factors);
    let mut out: Vec<Box<dyn Factor>> = Vec::with_capacity(factors.len());
    for f in factors {
        let selected = match scope {
            RobustScope::All => true,
            RobustScope::LoopClosures => is_loop_closure(f.as_ref()),
        };
        match (selected, config.build()) {
            (true, Ok(kernel)) => {
                out.push(Box::new(Robustified::new(f, kernel)));
                count += 1;
            }
            _ => out.push(f),
        }
    }
    graph.factors = out;
    Ok(count)
}
