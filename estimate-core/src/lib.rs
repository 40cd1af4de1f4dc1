//! The spine of `estimate`: everything the sensors and the backends share.
//!
//! Here live the vocabulary types (variable [`Key`]s and [`Values`], Gaussian beliefs on
//! manifolds, time-stamped measurements), the [`Factor`] abstraction with its noise models and
//! robust kernels, the plugin traits and their registry (every config-facing role is
//! `#[typetag::serde]` and registers a descriptor with `inventory`), pipeline config loading, the
//! runner, trajectory metrics and outputs. No concrete sensor model and no concrete backend lives
//! here: those are in `estimate-sensors`, `estimate-fusion` and `estimate-graph`, which depend on
//! this crate, and the runner finds them only through the registry.

mod belief;
mod factor;
mod noise;
mod residual;
mod robust;
pub mod testing;
mod key;
mod values;
pub mod metrics;
pub mod output;
mod trajectory;

pub use belief::Belief;
pub use factor::{Evaluation, Factor, FactorError, Linearization};
pub use noise::{Diagonal, Gaussian, Isotropic, NoiseConfig, NoiseError, NoiseModel};
pub use residual::{
    BetweenResidual, BinaryFactor, FactorBuildError, PriorResidual, Residual1, Residual2,
    UnaryFactor,
};
pub use robust::{
    Cauchy, Dcs, GemanMcClure, Huber, RobustConfig, RobustError, RobustKernel, RobustKind, Tukey,
    Welsch,
};
pub use key::Key;
pub use values::{Values, ValuesError};
pub use metrics::{Alignment, Delta, EvalOptions, EvalSummary, MetricsError, evaluate};
pub use output::{OutputError, write_atomic};
pub use trajectory::{KittiStamps, Trajectory, TrajectoryError};
