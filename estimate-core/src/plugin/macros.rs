//! [`submit_plugin!`](crate::submit_plugin): the one line that registers a plugin's descriptor.

/// Registers a plugin's [`PluginDescriptor`](crate::PluginDescriptor) with `inventory`.
///
/// `submit_plugin!(ROLE, ConfigType, "one-line summary", example = EXPR);` where `ROLE` is one of
/// `source`, `sensor`, `motion`, `estimator`, `output` and `EXPR` builds an example
/// `ConfigType`. The plugin's name is read from the example's serialised `type` field, i.e. from
/// the `#[typetag::serde(name = "...")]` on the trait impl. Place it at module level (not in a
/// function body): like `inventory::submit!` it is a registration, not a statement.
///
/// # Example
/// ```
/// use estimate_core::{
///     submit_plugin, BuildContext, ConfigError, Estimate, Output, OutputConfig, WriteError,
///     OutputReport, RunResult,
/// };
/// use estimate_core::typetag;
/// use serde::{Deserialize, Serialize};
///
/// /// Writes nothing; reports the number of states.
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// #[serde(deny_unknown_fields)]
/// pub struct CountStates {}
///
/// #[typetag::serde(name = "doc_count_states")]
/// impl OutputConfig for CountStates {
///     fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
///         Ok(Box::new(self.clone()))
///     }
///     fn clone_box(&self) -> Box<dyn OutputConfig> { Box::new(self.clone()) }
/// }
///
/// impl Output for CountStates {
///     fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
///         let mut report = OutputReport::default();
///         report.metrics.insert("states".into(), result.timeline.len().into());
///         Ok(report)
///     }
/// }
///
/// submit_plugin!(output, CountStates, "Counts the states (documentation example)",
///     example = CountStates {});
///
/// fn main() {
///     let info = estimate_core::find(estimate_core::Role::Output, "doc_count_states")
///         .expect("registered");
///     assert_eq!(info.summary, "Counts the states (documentation example)");
///     assert_eq!(info.example, serde_json::json!({ "type": "doc_count_states" }));
/// }
/// ```
#[macro_export]
macro_rules! submit_plugin {
    (source, $config:ty, $summary:expr, example = $example:expr $(,)?) => {
        $crate::__submit_plugin!(source, SourceConfig, $config, $summary, $example);
    };
    (sensor, $config:ty, $summary:expr, example = $example:expr $(,)?) => {
        $crate::__submit_plugin!(sensor, SensorConfig, $config, $summary, $example);
    };
    (motion, $config:ty, $summary:expr, example = $example:expr $(,)?) => {
        $crate::__submit_plugin!(motion, MotionConfig, $config, $summary, $example);
    };
    (estimator, $config:ty, $summary:expr, example = $example:expr $(,)?) => {
        $crate::__submit_plugin!(estimator, EstimatorConfig, $config, $summary, $example);
    };
    (output, $config:ty, $summary:expr, example = $example:expr $(,)?) => {
        $crate::__submit_plugin!(output, OutputConfig, $config, $summary, $example);
    };
}

/// The shared expansion of [`submit_plugin!`](crate::submit_plugin).
#[doc(hidden)]
#[macro_export]
macro_rules! __submit_plugin {
    ($ctor:ident, $trait:ident, $config:ty, $summary:expr, $example:expr) => {
        $crate::__private::inventory::submit! {
            $crate::PluginDescriptor::$ctor::<$config>($summary, ::core::module_path!(), || {
                let config: $config = $example;
                $crate::__private::example_value(&config as &dyn $crate::$trait)
            })
        }
    };
}
