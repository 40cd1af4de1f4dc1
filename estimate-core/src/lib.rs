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
mod config;
mod experiment;
mod factor;
mod key;
mod measurement;
pub mod metrics;
mod noise;
pub mod output;
pub mod outputs;
mod pipeline;
mod plugin;
mod residual;
mod robust;
mod stream;
pub mod testing;
mod timeline;
mod trajectory;
mod values;

pub use belief::Belief;
pub use config::{
    ConfigError, ConfigFormat, Location, MonteCarloConfig, PipelineConfig, ReferenceConfig,
    ReferenceFormat, VariantConfig, load_config, parse_config, suggest,
};
pub use experiment::{Experiment, ExperimentOutcome, Paired, RunRecord, Summary, VariantOutcome};
pub use factor::{Evaluation, Factor, FactorError, Linearization};
pub use key::Key;
pub use measurement::{Measurement, Origin, Payload};
pub use metrics::{Alignment, Delta, EvalOptions, EvalSummary, MetricsError, evaluate};
pub use noise::{Diagonal, Gaussian, Isotropic, NoiseConfig, NoiseError, NoiseModel};
pub use output::{OutputError, write_atomic};
pub use pipeline::{Progress, RunError, RunOutcome, Runner, run, run_str};
pub use plugin::{
    Artifact, BuildContext, Estimate, Estimator, EstimatorConfig, EstimatorError, MotionConfig,
    MotionModel, Output, OutputConfig, OutputReport, PluginDescriptor, PluginInfo, RegistryError,
    RegistryProblem, Role, RunResult, RunStats, Sensor, SensorConfig, SensorContext, SensorError,
    SensorOutput, Source, SourceConfig, SourceError, WithheldPosition, WriteError, check_plugins,
    check_registry, find, names, plugins,
};
pub use residual::{
    BetweenResidual, BinaryFactor, FactorBuildError, PriorResidual, Residual1, Residual2,
    UnaryFactor,
};
pub use robust::{
    Cauchy, Dcs, GemanMcClure, Huber, RobustConfig, RobustError, RobustKernel, RobustKind, Tukey,
    Welsch,
};
pub use stream::{OrderPolicy, Stream, StreamConfig, StreamError};
pub use timeline::{PastStamp, Timeline};
pub use trajectory::{KittiStamps, Trajectory, TrajectoryError};
pub use values::{KeyHasher, KeyMap, Values, ValuesError};

/// Re-exported so plugin crates can write `use estimate_core::typetag;` and
/// `#[typetag::serde(name = "...")]` without depending on typetag themselves.
pub use typetag;

/// Implementation details of [`submit_plugin!`]; not a stable API.
#[doc(hidden)]
pub mod __private {
    pub use crate::plugin::example_value;
    pub use inventory;
}
