//! Marginal covariances of chosen variables: blocks of `H⁻¹` at the current values, in each
//! variable's tangent space under the right perturbation `X ⊕ ξ = X · Exp(ξ)` (DESIGN.md).
//!
//! At a minimum of `½ Σ ‖Aₖ δ + bₖ‖²` the Laplace approximation of the posterior is
//! `N(0, H⁻¹)` with `H = AᵀA` the Gauss-Newton information (Dellaert & Kaess 2017, "Factor
//! graphs for robot perception"); the marginal of a set of variables is the
//! corresponding block of `H⁻¹`. We assemble `H` once at the current values with the
//! optimiser's assembly (robust factors contribute their IRLS-weighted information), factorise
//! it with the cached sparse Cholesky, and solve `H X = E` for the columns `E` of the requested
//! variables; the joint block is read off the rows of `X`. The cost is one triangular solve pair
//! per requested scalar dimension — meant for a handful of variables, not all of a big graph.
//!
//! **Gauge.** A pose graph's cost is invariant to moving all poses together, so `H` over all
//! poses is singular and the covariance only exists relative to a choice of gauge:
//! - with fixed variables ([`FactorGraph::fixed`]) the covariances are relative to them
//!   ([`Gauge::Fixed`]; the fixed variables have zero covariance);
//! - with priors (unary factors) anchoring every component and nothing fixed, they are absolute
//!   ([`Gauge::Anchored`]);
//! - when some component is anchored by nothing, we fix the first variable (in key order) of
//!   each such component and say so ([`Gauge::GaugeFixed`]): the covariances are then those of
//!   the other variables *relative to that variable*. (The alternative, the minimum-norm
//!   covariance from the pseudo-inverse of the singular `H`, depends on the tangent-space
//!   metric and is not what a user asking "how well is pose k known relative to the start"
//!   wants; we chose the explicit gauge.)
//!
//! A rank-deficient `H` in the chosen gauge (a variable constrained in some directions only)
//! is reported as [`OptimizeError::RankDeficient`] naming the variable and its factors, never
//! as a garbage covariance.

use std::collections::BTreeSet;

use estimate_core::Key;
use nalgebra::DMatrix;

use crate::graph::FactorGraph;
use crate::optimizer::{OptimizeError, Problem};

/// The gauge in which [`Marginals`] are expressed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Gauge {
    /// Relative to the graph's fixed variables (which have zero covariance).
    Fixed {
        /// The graph's fixed variables.
        variables: Vec<Key>,
    },
    /// Nothing is fixed and priors anchor every component: absolute covariances.
    Anchored,
    /// The graph left some component free; these variables (the first, in key order, of each
    /// free component) were held fixed to compute the covariances, which are therefore relative
    /// to them. They have zero covariance.
    GaugeFixed {
        /// The variables fixed by [`Marginals::compute`] (not by the graph).
        variables: Vec<Key>,
    },
}

/// Why marginals could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MarginalsError {
    /// A requested variable is not in the graph's values.
    #[error("variable {0} is not a variable of the graph")]
    UnknownVariable(Key),
    /// The information matrix could not be assembled or factorised (a factor that cannot be
    /// evaluated, or `H` rank deficient at a named variable).
    #[error(transparent)]
    Optimize(#[from] OptimizeError),
}

/// The joint marginal covariance of some variables (see the module doc for the gauge).
#[derive(Debug, Clone, PartialEq)]
pub struct Marginals {
    gauge: Gauge,
    keys: Vec<Key>,
    dims: Vec<usize>,
    offsets: Vec<usize>,
    joint: DMatrix<f64>,
}

impl Marginals {
    /// The joint marginal covariance of `keys` at `graph.values` (normally after optimising).
    ///
    /// # Errors
    /// [`MarginalsError::UnknownVariable`] for a key without a value; [`MarginalsError::Optimize`]
    /// when a factor cannot be linearised or `H` is rank deficient in the gauge (the error names
    /// the variable and the factors touching it).
    pub fn compute(graph: &FactorGraph, keys: &[Key]) -> Result<Self, MarginalsError> {
        let mut requested: Vec<Key> = Vec::with_capacity(keys.len());
        for &k in keys {
            if !graph.values.contains(k) {
                return Err(MarginalsError::UnknownVariable(k));
            }
            if !requested.contains(&k) {
                requested.push(k);
            }
        }
        let mut fixed: BTreeSet<Key> = graph.fixed.clone();
        let mut added = Vec::new();
        let mut problem = loop {
            match Problem::with_fixed(graph, &fixed) {
                Ok(p) => break p,
                Err(OptimizeError::Unconstrained { variables, .. }) => {
                    // fix the first free variable of (one) unanchored component and retry;
                    // each round anchors at least one component, so this terminates.
                    let Some(&first) = variables.iter().min() else {
                        return Err(MarginalsError::Optimize(OptimizeError::Unconstrained {
                            variables,
                            factors: Vec::new(),
                        }));
                    };
                    fixed.insert(first);
                    added.push(first);
                }
                Err(e) => return Err(e.into()),
            }
        };
        let gauge = if !added.is_empty() {
            Gauge::GaugeFixed { variables: added }
        } else if graph.fixed.is_empty() {
            Gauge::Anchored
        } else {
            Gauge::Fixed {
                variables: graph.fixed.iter().copied().collect(),
            }
        };
        problem.linearize(graph, &graph.values)?;
        problem.factorize_hessian()?;
        let layout = problem.layout().clone();
        let mut dims = Vec::with_capacity(requested.len());
        let mut offsets = Vec::with_capacity(requested.len());
        let mut total = 0;
        for &k in &requested {
            let d = graph
                .values
                .get_dyn(k)
                .map_or(0, estimate_manifold::DynManifold::dim);
            dims.push(d);
            offsets.push(total);
            total += d;
        }
        let mut joint = DMatrix::<f64>::zeros(total, total);
        let n = layout.total_dim();
        let mut rhs = vec![0.0; n];
        for (a, &ka) in requested.iter().enumerate() {
            // fixed (by the graph or the gauge): zero rows and columns
            let Some(va) = layout.index_of(ka) else {
                continue;
            };
            for c in 0..layout.dim(va) {
                rhs.fill(0.0);
                rhs[layout.offset(va) + c] = 1.0;
                problem.solve_factored(&mut rhs)?;
                for (b, &kb) in requested.iter().enumerate() {
                    let Some(vb) = layout.index_of(kb) else {
                        continue;
                    };
                    for r in 0..layout.dim(vb) {
                        joint[(offsets[b] + r, offsets[a] + c)] = rhs[layout.offset(vb) + r];
                    }
                }
            }
        }
        // symmetrise away round-off
        let joint = (&joint + joint.transpose()) * 0.5;
        Ok(Self {
            gauge,
            keys: requested,
            dims,
            offsets,
            joint,
        })
    }

    /// The gauge the covariances are expressed in.
    #[must_use]
    pub fn gauge(&self) -> &Gauge {
        &self.gauge
    }

    /// The variables, in the order of [`joint`](Self::joint)'s blocks.
    #[must_use]
    pub fn keys(&self) -> &[Key] {
        &self.keys
    }

    /// The joint covariance of all requested variables (blocks in [`keys`](Self::keys) order).
    #[must_use]
    pub fn joint(&self) -> &DMatrix<f64> {
        &self.joint
    }

    /// The marginal covariance of `key` (tangent order of its manifold), if it was requested.
    #[must_use]
    pub fn covariance(&self, key: Key) -> Option<DMatrix<f64>> {
        self.cross(key, key)
    }

    /// The cross-covariance block `E[ξ_a ξ_bᵀ]`, if both were requested.
    #[must_use]
    pub fn cross(&self, a: Key, b: Key) -> Option<DMatrix<f64>> {
        let i = self.keys.iter().position(|&k| k == a)?;
        let j = self.keys.iter().position(|&k| k == b)?;
        Some(
            self.joint
                .view(
                    (self.offsets[i], self.offsets[j]),
                    (self.dims[i], self.dims[j]),
                )
                .into_owned(),
        )
    }
}
