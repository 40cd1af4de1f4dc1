//! The plugin registry: sorted listing, every example parses and builds, and the consistency
//! check (duplicates naming both modules, examples without `type` or with `type` not first).
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/pipeline_plugins.rs"]
mod plugins;

use estimate_core::{
    BuildContext, EstimatorConfig, MotionConfig, OutputConfig, PluginDescriptor, PluginInfo,
    RegistryProblem, Role, SensorConfig, SourceConfig, check_plugins, check_registry, find, names,
};
use serde_json::json;

#[test]
fn registry_is_sorted_and_consistent() {
    let all = estimate_core::plugins();
    assert!(all.len() >= 6, "{all:#?}");
    assert!(
        all.windows(2)
            .all(|w| (w[0].role, &w[0].name) <= (w[1].role, &w[1].name))
    );
    check_registry().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(names(Role::Source), ["test_lines", "test_memory"]);
    let info = find(Role::Sensor, "test_position").unwrap();
    assert!(info.module.ends_with("plugins"), "{}", info.module);
    assert!(info.config_type.ends_with("PositionSensor"));
    assert_eq!(
        info.example.as_object().unwrap().keys().next().unwrap(),
        "type"
    );
    assert!(find(Role::Estimator, "test_position").is_none());
}

#[test]
fn every_example_parses_and_builds() {
    let dir = std::env::temp_dir().join(format!("estimate-registry-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("data")).unwrap();
    std::fs::write(dir.join("data/positions.txt"), "0.0,1.0\n").unwrap();
    let ctx = BuildContext::in_dir(&dir, "example");
    for p in estimate_core::plugins() {
        // Through TOML text, as a user would write it.
        let text = toml::to_string(&p.example).unwrap();
        let value: serde_json::Value = toml::from_str(&text).unwrap();
        let built = match p.role {
            Role::Source => serde_json::from_value::<Box<dyn SourceConfig>>(value)
                .map(|c| c.build(&ctx).map(drop)),
            Role::Sensor => serde_json::from_value::<Box<dyn SensorConfig>>(value)
                .map(|c| c.build(&ctx).map(drop)),
            Role::Motion => serde_json::from_value::<Box<dyn MotionConfig>>(value)
                .map(|c| c.build(&ctx).map(drop)),
            Role::Estimator => serde_json::from_value::<Box<dyn EstimatorConfig>>(value)
                .map(|c| c.build(&ctx).map(drop)),
            Role::Output => serde_json::from_value::<Box<dyn OutputConfig>>(value)
                .map(|c| c.build(&ctx).map(drop)),
        };
        built
            .unwrap_or_else(|e| {
                panic!("{} {}: example does not parse: {e}\n{text}", p.role, p.name)
            })
            .unwrap_or_else(|e| panic!("{} {}: example does not build: {e}", p.role, p.name));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn name() -> &'static str {
    "Synthetic"
}
fn example_a() -> serde_json::Value {
    json!({ "type": "same", "x": 1 })
}
fn example_b() -> serde_json::Value {
    json!({ "type": "same", "y": 2 })
}
fn example_untyped() -> serde_json::Value {
    json!({ "x": 1 })
}
fn example_late_type() -> serde_json::Value {
    json!({ "x": 1, "type": "late" })
}
fn example_failed() -> serde_json::Value {
    estimate_core::__private::example_value(&f64::NAN).pipe_nan()
}

trait PipeNan {
    fn pipe_nan(self) -> serde_json::Value;
}
impl PipeNan for serde_json::Value {
    /// serde_json serialises NaN as null; model a serialisation failure explicitly.
    fn pipe_nan(self) -> serde_json::Value {
        json!({ "__error": "NaN is not a number" })
    }
}

fn info(role: Role, module: &'static str, example: fn() -> serde_json::Value) -> PluginInfo {
    PluginInfo::from_descriptor(&PluginDescriptor::new(
        role,
        "synthetic",
        module,
        name,
        example,
    ))
}

#[test]
fn duplicate_names_are_reported_with_both_modules() {
    let list = [
        info(Role::Sensor, "crate_b::sensors", example_b),
        info(Role::Sensor, "crate_a::gnss", example_a),
        // The same name in another role is fine.
        info(Role::Output, "crate_c::out", example_a),
    ];
    let err = check_plugins(&list).unwrap_err();
    assert_eq!(
        err.problems,
        [RegistryProblem::Duplicate {
            role: Role::Sensor,
            name: "same".into(),
            first: "crate_a::gnss".into(),
            second: "crate_b::sensors".into(),
        }]
    );
    let msg = err.to_string();
    assert!(
        msg.contains("crate_a::gnss") && msg.contains("crate_b::sensors"),
        "{msg}"
    );
}

#[test]
fn examples_without_type_or_with_type_late_are_reported() {
    let list = [
        info(Role::Source, "m::untyped", example_untyped),
        info(Role::Source, "m::late", example_late_type),
        info(Role::Source, "m::failed", example_failed),
    ];
    let err = check_plugins(&list).unwrap_err();
    assert_eq!(err.problems.len(), 3, "{err}");
    assert!(
        err.problems
            .iter()
            .any(|p| matches!(p, RegistryProblem::TypeNotFirst { name, .. } if name == "late"))
    );
    let msg = err.to_string();
    assert!(
        msg.contains("m::untyped") && msg.contains("no string `type`"),
        "{msg}"
    );
    assert!(
        msg.contains("serialising it failed: NaN is not a number"),
        "{msg}"
    );
    assert!(check_plugins(&[info(Role::Motion, "m::ok", example_a)]).is_ok());
}

#[test]
fn roles_display_and_serialize_snake_case() {
    assert_eq!(Role::Estimator.to_string(), "estimator");
    assert_eq!(serde_json::to_value(Role::Motion).unwrap(), json!("motion"));
    assert_eq!(Role::ALL.len(), 5);
}
