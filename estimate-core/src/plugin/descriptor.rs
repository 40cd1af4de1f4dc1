//! [`PluginDescriptor`]: what each plugin registers with `inventory` — its [`Role`], a one-line
//! summary, the module that registered it and a function producing an example config.

use serde::{Deserialize, Serialize};

use super::traits::{EstimatorConfig, MotionConfig, OutputConfig, SensorConfig, SourceConfig};

/// The role a plugin plays in a pipeline (the config section it goes in).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// A data source (`[source]` / `[[sources]]`): yields measurements.
    Source,
    /// A sensor model (`[[sensors]]`): turns measurements into factors.
    Sensor,
    /// A motion model (`[motion]`): factors between consecutive states.
    Motion,
    /// An estimator backend (`[estimator]`).
    Estimator,
    /// An output (`[[outputs]]`): writes the result.
    Output,
}

impl Role {
    /// Every role, in listing order.
    pub const ALL: [Role; 5] = [
        Role::Source,
        Role::Sensor,
        Role::Motion,
        Role::Estimator,
        Role::Output,
    ];

    /// The snake-case name (`"sensor"`), as in serde.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Role::Source => "source",
            Role::Sensor => "sensor",
            Role::Motion => "motion",
            Role::Estimator => "estimator",
            Role::Output => "output",
        }
    }
}

impl core::fmt::Display for Role {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The `inventory` item every plugin submits (through [`submit_plugin!`](crate::submit_plugin)).
///
/// The plugin's *name* is not stored: it is read from the `type` field of the serialised
/// example, so the `#[typetag::serde(name = "...")]` attribute stays the single source of it.
/// Constructors are `const fn` because `inventory::submit!` stores its value in a `static`; the
/// example is a plain `fn` pointer (a non-capturing closure) for the same reason.
#[derive(Debug, Clone, Copy)]
pub struct PluginDescriptor {
    /// The role (config section).
    pub role: Role,
    /// One line saying what the plugin does.
    pub summary: &'static str,
    /// `module_path!()` of the registering code, to name both sides of a duplicate.
    pub module: &'static str,
    /// The Rust type name of the config type.
    pub config_type: fn() -> &'static str,
    /// An example config, serialised through the role's trait object (so it carries `type`).
    pub example: fn() -> serde_json::Value,
}

inventory::collect!(PluginDescriptor);

macro_rules! role_constructor {
    ($(#[$doc:meta])* $fn:ident, $role:ident, $trait:ident) => {
        $(#[$doc])*
        #[must_use]
        pub const fn $fn<C: $trait + 'static>(
            summary: &'static str,
            module: &'static str,
            example: fn() -> serde_json::Value,
        ) -> Self {
            Self {
                role: Role::$role,
                summary,
                module,
                config_type: core::any::type_name::<C>,
                example,
            }
        }
    };
}

impl PluginDescriptor {
    /// A descriptor with no type check on the config type (for synthetic registries in tests;
    /// plugins use the per-role constructors).
    #[must_use]
    pub const fn new(
        role: Role,
        summary: &'static str,
        module: &'static str,
        config_type: fn() -> &'static str,
        example: fn() -> serde_json::Value,
    ) -> Self {
        Self {
            role,
            summary,
            module,
            config_type,
            example,
        }
    }

    role_constructor!(
        /// The descriptor of a [`SourceConfig`] plugin.
        source, Source, SourceConfig
    );
    role_constructor!(
        /// The descriptor of a [`SensorConfig`] plugin.
        sensor, Sensor, SensorConfig
    );
    role_constructor!(
        /// The descriptor of a [`MotionConfig`] plugin.
        motion, Motion, MotionConfig
    );
    role_constructor!(
        /// The descriptor of an [`EstimatorConfig`] plugin.
        estimator, Estimator, EstimatorConfig
    );
    role_constructor!(
        /// The descriptor of an [`OutputConfig`] plugin.
        output, Output, OutputConfig
    );
}

/// Serialises an example config (as a role's trait object, so typetag writes `type` first) to
/// JSON; a serialisation failure becomes `{"__error": message}`, which
/// [`check_registry`](crate::check_registry) reports. Used by `submit_plugin!`.
#[doc(hidden)]
pub fn example_value<T: Serialize + ?Sized>(config: &T) -> serde_json::Value {
    serde_json::to_value(config).unwrap_or_else(|e| {
        let mut map = serde_json::Map::new();
        map.insert("__error".into(), serde_json::Value::String(e.to_string()));
        serde_json::Value::Object(map)
    })
}
