//! `estimate`: a generic robot state-estimation framework.
//!
//! This facade re-exports the five crates of the workspace under short names and owns the
//! `estimate` command-line tool ([`cli`]):
//!
//! | module | crate | what lives there |
//! |---|---|---|
//! | [`manifold`] | `estimate-manifold` | Lie groups SO2, SE2, SO3, SE3, Rn, products; exp/log, Jacobians |
//! | [`core`] | `estimate-core` | keys, values, factors, noise models, plugin traits and registry, config, runner, metrics |
//! | [`sensors`] | `estimate-sensors` | sensor and motion models, data readers, simulators |
//! | [`fusion`] | `estimate-fusion` | online backends: EKF, correlated probabilistic fusion |
//! | [`graph`] | `estimate-graph` | batch backends: pose-graph optimisation |
//!
//! A downstream crate that adds plugins depends on `estimate`, registers its types, and calls
//! [`cli::main`] from its own `fn main` to get the whole command line with its plugins linked.

pub mod cli;

pub use estimate_core as core;
pub use estimate_fusion as fusion;
pub use estimate_graph as graph;
pub use estimate_manifold as manifold;
pub use estimate_sensors as sensors;

/// The README's code blocks, compiled and run as doctests so the front page stays true.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
