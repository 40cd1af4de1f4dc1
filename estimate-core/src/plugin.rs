//! The plugin system: the config-facing traits every pipeline role implements, the runtime traits
//! their `build` produces, the [`PluginDescriptor`] each plugin registers with `inventory`, the
//! sorted [`plugins`] registry and the [`submit_plugin!`](crate::submit_plugin) macro.
//!
//! The model (after Vector's `SourceConfig`): **the config is the plugin**. A plugin is a plain
//! serde struct implementing one of [`SourceConfig`], [`SensorConfig`], [`MotionConfig`],
//! [`EstimatorConfig`] or [`OutputConfig`] under `#[typetag::serde(name = "...")]`, so any linked
//! crate's type is found by the `type = "..."` key of its config table. Its `build(&ctx)` makes
//! the runtime object ([`Source`], [`Sensor`], [`MotionModel`], [`Estimator`], [`Output`]), which
//! may be as generic inside as it likes.
//!
//! # Writing a plugin in a downstream crate
//!
//! ```
//! use estimate_core::{
//!     submit_plugin, BuildContext, ConfigError, Key, Measurement, Sensor, SensorConfig,
//!     SensorContext, SensorError, SensorOutput,
//! };
//! use estimate_core::typetag; // or depend on typetag 0.2 directly
//! use serde::{Deserialize, Serialize};
//!
//! /// Counts the measurements on one channel (a do-nothing sensor, to show the glue).
//! #[derive(Debug, Clone, Serialize, Deserialize)]
//! #[serde(deny_unknown_fields)]
//! pub struct Counter {
//!     id: String,
//!     channel: String,
//! }
//!
//! #[typetag::serde(name = "doc_counter")]
//! impl SensorConfig for Counter {
//!     fn id(&self) -> &str { &self.id }
//!     fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
//!         Ok(Box::new(self.clone()))
//!     }
//!     fn clone_box(&self) -> Box<dyn SensorConfig> { Box::new(self.clone()) }
//! }
//!
//! impl Sensor for Counter {
//!     fn id(&self) -> &str { &self.id }
//!     fn accepts(&self, m: &Measurement) -> bool { m.channel == self.channel }
//!     fn process(&mut self, m: &Measurement, ctx: &mut SensorContext<'_>)
//!         -> Result<SensorOutput, SensorError> {
//!         let _state: Key = ctx.state_at(m.stamp);
//!         Ok(SensorOutput::default())
//!     }
//! }
//!
//! submit_plugin!(sensor, Counter, "Counts measurements (documentation example)",
//!     example = Counter { id: "count".into(), channel: "imu".into() });
//!
//! fn main() {
//!     let info = estimate_core::find(estimate_core::Role::Sensor, "doc_counter")
//!         .expect("registered");
//!     assert_eq!(info.example["type"], "doc_counter");
//! }
//! ```
//!
//! A crate that nobody references may not be linked, and then its registrations do not exist:
//! the binary that wants a plugin crate's types writes `use my_plugins as _;`.

mod context;
mod descriptor;
mod error;
mod macros;
mod registry;
mod result;
mod traits;

pub use context::{BuildContext, SensorContext};
pub use descriptor::{PluginDescriptor, Role};
pub use error::{EstimatorError, SensorError, SourceError, WriteError};
pub use registry::{
    PluginInfo, RegistryError, RegistryProblem, check_plugins, check_registry, find, names, plugins,
};
pub use result::{
    Artifact, Estimate, OutputReport, RunResult, RunStats, SensorOutput, WithheldPosition,
};
pub use traits::{
    Estimator, EstimatorConfig, MotionConfig, MotionModel, Output, OutputConfig, Sensor,
    SensorConfig, Source, SourceConfig,
};

#[doc(hidden)]
pub use descriptor::example_value;
