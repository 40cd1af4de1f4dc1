//! The registry: every linked plugin's [`PluginInfo`], sorted by (role, name), with lookup and
//! the consistency check (unique names per role, examples that carry `type` first).

use std::sync::OnceLock;

use super::descriptor::{PluginDescriptor, Role};

/// A registered plugin, as listed by `estimate plugins`.
#[derive(Debug, Clone, PartialEq)]
pub struct PluginInfo {
    /// The role (config section).
    pub role: Role,
    /// The `type = "..."` name, read from the example (empty if the example has none, which
    /// [`check_registry`] reports).
    pub name: String,
    /// One line saying what it does.
    pub summary: &'static str,
    /// The module that registered it.
    pub module: &'static str,
    /// The Rust type name of its config.
    pub config_type: &'static str,
    /// The example config, `type` first.
    pub example: serde_json::Value,
}

impl PluginInfo {
    /// Evaluates a descriptor (runs its example function).
    #[must_use]
    pub fn from_descriptor(d: &PluginDescriptor) -> Self {
        let example = (d.example)();
        let name = example
            .get("type")
            .and_then(serde_json::Value::as_str)
            .unwrap_or_default()
            .to_owned();
        Self {
            role: d.role,
            name,
            summary: d.summary,
            module: d.module,
            config_type: (d.config_type)(),
            example,
        }
    }
}

/// Every linked plugin, sorted by (role, name, module). Computed once.
pub fn plugins() -> &'static [PluginInfo] {
    static PLUGINS: OnceLock<Vec<PluginInfo>> = OnceLock::new();
    PLUGINS.get_or_init(|| {
        let mut all: Vec<PluginInfo> = inventory::iter::<PluginDescriptor>
            .into_iter()
            .map(PluginInfo::from_descriptor)
            .collect();
        all.sort_by(|a, b| (a.role, &a.name, a.module).cmp(&(b.role, &b.name, b.module)));
        all
    })
}

/// The plugin of `role` named `name`.
#[must_use]
pub fn find(role: Role, name: &str) -> Option<&'static PluginInfo> {
    plugins().iter().find(|p| p.role == role && p.name == name)
}

/// The sorted, de-duplicated names of every plugin of `role`.
#[must_use]
pub fn names(role: Role) -> Vec<&'static str> {
    let mut names: Vec<&'static str> = plugins()
        .iter()
        .filter(|p| p.role == role && !p.name.is_empty())
        .map(|p| p.name.as_str())
        .collect();
    names.dedup();
    names
}

/// One inconsistency in the registry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RegistryProblem {
    /// Two plugins of one role share a name (typetag would then refuse to deserialise it with
    /// "non-unique tag").
    #[error("two {role} plugins are named \"{name}\": one registered in {first}, one in {second}")]
    Duplicate {
        /// The role.
        role: Role,
        /// The shared name.
        name: String,
        /// The first registering module.
        first: String,
        /// The second registering module.
        second: String,
    },
    /// The example did not serialise to a table with a string `type`.
    #[error(
        "{role} plugin {config_type} (registered in {module}): example has no string `type` \
         field{detail}"
    )]
    MissingType {
        /// The role.
        role: Role,
        /// The config type.
        config_type: String,
        /// The registering module.
        module: String,
        /// Extra detail (a serialisation error), starting with "; " when present.
        detail: String,
    },
    /// `type` is not the first key of the example (typetag then buffers the table, and config
    /// error positions degrade).
    #[error(
        "{role} plugin \"{name}\" (registered in {module}): `type` is not the first key of its \
         example"
    )]
    TypeNotFirst {
        /// The role.
        role: Role,
        /// The name.
        name: String,
        /// The registering module.
        module: String,
    },
}

/// Everything wrong with the registry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("plugin registry is inconsistent:\n  {}", .problems.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n  "))]
pub struct RegistryError {
    /// The problems, in registry order.
    pub problems: Vec<RegistryProblem>,
}

/// Checks the linked registry (see [`check_plugins`]).
///
/// # Errors
/// [`RegistryError`] listing every duplicate name (with both modules) and every bad example.
pub fn check_registry() -> Result<(), RegistryError> {
    check_plugins(plugins())
}

/// Checks a list of plugins: names unique per role, and every example a JSON object whose first
/// key is a string `type`. The list need not be sorted.
///
/// # Errors
/// [`RegistryError`] with every problem found.
pub fn check_plugins(plugins: &[PluginInfo]) -> Result<(), RegistryError> {
    let mut problems = Vec::new();
    let mut sorted: Vec<&PluginInfo> = plugins.iter().collect();
    sorted.sort_by(|a, b| (a.role, &a.name, a.module).cmp(&(b.role, &b.name, b.module)));
    for p in &sorted {
        let first_key = p.example.as_object().and_then(|m| m.keys().next());
        if p.name.is_empty() {
            let detail = p
                .example
                .get("__error")
                .and_then(serde_json::Value::as_str)
                .map(|e| format!("; serialising it failed: {e}"))
                .unwrap_or_default();
            problems.push(RegistryProblem::MissingType {
                role: p.role,
                config_type: p.config_type.to_owned(),
                module: p.module.to_owned(),
                detail,
            });
        } else if first_key.map(String::as_str) != Some("type") {
            problems.push(RegistryProblem::TypeNotFirst {
                role: p.role,
                name: p.name.clone(),
                module: p.module.to_owned(),
            });
        }
    }
    for pair in sorted.windows(2) {
        let [a, b] = pair else { continue };
        if a.role == b.role && !a.name.is_empty() && a.name == b.name {
            problems.push(RegistryProblem::Duplicate {
                role: a.role,
                name: a.name.clone(),
                first: a.module.to_owned(),
                second: b.module.to_owned(),
            });
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(RegistryError { problems })
    }
}
