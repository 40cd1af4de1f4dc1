//! Pipeline config loading: TOML/YAML/JSON round trips and every class of bad config, each with
//! exit code 2 and a message naming `file:line:column` and the key.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/pipeline_plugins.rs"]
mod plugins;

use estimate_core::{ConfigError, ConfigFormat, OrderPolicy, PipelineConfig, RunError, Runner};

const TOML: &str = r#"
[source]
type = "test_memory"
channel = "position"
readings = [[0.0, 1.0], [1.0, 2.0]]

[[sensors]]
type = "test_position"
id = "pos"
sigma = 0.5

[[sensors]]
type = "test_position"
id = "pos2"
channel = "other"
sigma = 1.0

[motion]
type = "test_hold"

[estimator]
type = "test_mean"

[[outputs]]
type = "test_text"
path = "out/x.txt"

[stream]
order = { reorder_window = 0.25 }

[reference]
path = "gt.tum"
format = "tum"
"#;

const YAML: &str = r#"
source:
  type: test_memory
  channel: position
  readings: [[0.0, 1.0], [1.0, 2.0]]
sensors:
  - type: test_position
    id: pos
    sigma: 0.5
  - type: test_position
    id: pos2
    channel: other
    sigma: 1.0
motion:
  type: test_hold
estimator:
  type: test_mean
outputs:
  - type: test_text
    path: out/x.txt
stream:
  order:
    reorder_window: 0.25
reference:
  path: gt.tum
  format: tum
"#;

const JSON: &str = r#"{
  "source": {"type": "test_memory", "channel": "position", "readings": [[0.0, 1.0], [1.0, 2.0]]},
  "sensors": [
    {"type": "test_position", "id": "pos", "sigma": 0.5},
    {"type": "test_position", "id": "pos2", "channel": "other", "sigma": 1.0}
  ],
  "motion": {"type": "test_hold"},
  "estimator": {"type": "test_mean"},
  "outputs": [{"type": "test_text", "path": "out/x.txt"}],
  "stream": {"order": {"reorder_window": 0.25}},
  "reference": {"path": "gt.tum", "format": "tum"}
}"#;

fn parse(text: &str, format: ConfigFormat) -> PipelineConfig {
    PipelineConfig::from_str(text, format, "pipeline").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn toml_yaml_json_give_equal_configs() {
    let t = parse(TOML, ConfigFormat::Toml);
    let y = parse(YAML, ConfigFormat::Yaml);
    let j = parse(JSON, ConfigFormat::Json);
    assert_eq!(t, y);
    assert_eq!(t, j);
    assert_eq!(t.sensors.len(), 2);
    assert_eq!(t.sensors[1].id(), "pos2");
    assert_eq!(t.stream.order, OrderPolicy::ReorderWindow(0.25));
    assert!(t.motion.is_some());
}

#[test]
fn serialize_then_parse_back_in_every_format() {
    let config = parse(TOML, ConfigFormat::Toml);
    for format in [ConfigFormat::Toml, ConfigFormat::Yaml, ConfigFormat::Json] {
        let text = config.to_text(format).unwrap();
        let back = PipelineConfig::from_str(&text, format, "roundtrip")
            .unwrap_or_else(|e| panic!("{format:?}: {e}\n{text}"));
        assert_eq!(back, config, "{format:?}:\n{text}");
    }
    // The serialised plugin tables keep `type` first.
    let toml = config.to_text(ConfigFormat::Toml).unwrap();
    let after_header = toml.split("[estimator]").nth(1).unwrap();
    assert!(after_header.trim_start().starts_with("type = \"test_mean\""), "{toml}");
}

#[test]
fn sources_array_and_default_stream_policy() {
    let text = r#"
[[sources]]
type = "test_memory"
readings = [[0.0, 1.0]]

[[sources]]
type = "test_memory"
channel = "b"
readings = [[0.5, 1.0]]

[estimator]
type = "test_mean"
"#;
    let c = parse(text, ConfigFormat::Toml);
    assert!(c.source.is_none());
    assert_eq!(c.sources.len(), 2);
    assert_eq!(c.all_sources().map(|(s, _)| s).collect::<Vec<_>>(), ["sources[0]", "sources[1]"]);
    assert_eq!(c.stream.order, OrderPolicy::Strict);
}

// ------------------------------------------------------------------------------------------
// Bad configs
// ------------------------------------------------------------------------------------------

fn toml_err(text: &str) -> ConfigError {
    let err = PipelineConfig::from_str(text, ConfigFormat::Toml, "pipeline.toml")
        .expect_err("the config should be refused");
    assert_eq!(err.exit_code(), 2);
    assert_eq!(RunError::from(err_clone(&err)).exit_code(), 2);
    err
}

/// ConfigError is not Clone (it holds io::Error); rebuild a comparable one for RunError.
fn err_clone(e: &ConfigError) -> ConfigError {
    ConfigError::Invalid { file: "x".into(), field: "y".into(), expected: e.to_string() }
}

const HEAD: &str = "[source]\ntype = \"test_memory\"\nreadings = []\n\n[estimator]\ntype = \"test_mean\"\n\n";

#[test]
fn toml_syntax_error_has_position() {
    let err = toml_err(&format!("{HEAD}[[sensors]]\ntype = \"test_position\"\nid = \"pos\nsigma = 0.1\n"));
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Syntax { .. }), "{msg}");
    assert!(msg.starts_with("pipeline.toml:10:10: syntax error"), "{msg}");
}

#[test]
fn unknown_type_suggests_the_closest_name() {
    let err = toml_err(&format!("{HEAD}[[sensors]]\ntype = \"test_positon\"\nid = \"pos\"\nsigma = 0.1\n"));
    let msg = err.to_string();
    let ConfigError::UnknownType { at, found, known, suggestion, .. } = &err else {
        panic!("{msg}")
    };
    assert_eq!(found, "test_positon");
    assert_eq!(suggestion.as_deref(), Some("test_position"));
    assert_eq!(known, &["test_position"]);
    assert_eq!((at.line, at.column), (9, 8));
    assert!(
        msg.starts_with(
            "pipeline.toml:9:8: sensors[0].type: unknown sensor type \"test_positon\"; did you mean \"test_position\"? known: test_position"
        ),
        "{msg}"
    );
    assert!(msg.contains("9 | type = \"test_positon\""), "{msg}");
}

#[test]
fn unknown_type_far_from_everything_lists_the_known_names() {
    let err = toml_err("[source]\ntype = \"zzz\"\n\n[estimator]\ntype = \"test_mean\"\n");
    let msg = err.to_string();
    assert!(
        msg.starts_with("pipeline.toml:2:8: source.type: unknown source type \"zzz\"; known: test_lines, test_memory"),
        "{msg}"
    );
}

#[test]
fn unknown_key_in_a_plugin_names_key_and_position() {
    let err = toml_err(&format!("{HEAD}[[sensors]]\ntype = \"test_position\"\nid = \"pos\"\nsigmaa = 0.1\n"));
    let msg = err.to_string();
    let ConfigError::UnknownKey { at, key, suggestion, .. } = &err else { panic!("{msg}") };
    assert_eq!(key, "sigmaa");
    assert_eq!(suggestion.as_deref(), Some("sigma"));
    assert_eq!(at.path, "sensors[0].sigmaa");
    assert!(msg.starts_with("pipeline.toml:11:1: sensors[0].sigmaa: unknown key \"sigmaa\"; did you mean \"sigma\"?"), "{msg}");
}

#[test]
fn unknown_top_level_key() {
    let err = toml_err(&format!("{HEAD}[[sensor]]\ntype = \"test_position\"\n"));
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::UnknownKey { .. }), "{msg}");
    assert!(msg.starts_with("pipeline.toml:8:3: sensor: unknown key \"sensor\"; did you mean \"sensors\"?"), "{msg}");
}

#[test]
fn wrong_value_type_names_field_and_position() {
    let err = toml_err(&format!("{HEAD}[[sensors]]\ntype = \"test_position\"\nid = \"pos\"\nsigma = \"small\"\n"));
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Schema { .. }), "{msg}");
    assert!(msg.starts_with("pipeline.toml:11:9: sensors[0].sigma: invalid type: string \"small\", expected f64"), "{msg}");
}

#[test]
fn wrong_value_type_in_a_builtin_section() {
    let err = toml_err(&format!("{HEAD}[stream]\norder = \"sorted\"\n"));
    let msg = err.to_string();
    assert!(msg.starts_with("pipeline.toml:9:9: stream.order: unknown variant `sorted`"), "{msg}");
}

#[test]
fn missing_estimator_and_missing_source() {
    let msg = toml_err("[source]\ntype = \"test_memory\"\nreadings = []\n").to_string();
    assert!(msg.contains("missing field `estimator`"), "{msg}");
    let msg = toml_err("[estimator]\ntype = \"test_mean\"\n").to_string();
    assert!(msg.contains("pipeline.toml: source: expected a [source] table"), "{msg}");
}

#[test]
fn duplicate_sensor_ids_are_refused() {
    let s = "[[sensors]]\ntype = \"test_position\"\nid = \"pos\"\nsigma = 0.1\n";
    let msg = toml_err(&format!("{HEAD}{s}{s}")).to_string();
    assert!(msg.contains("sensors[1].id: expected a unique sensor id"), "{msg}");
}

#[test]
fn yaml_and_json_errors_have_positions() {
    let yaml = "source:\n  type: test_memory\n  readings: []\nestimator:\n  type: test_mean\nsensors:\n  - type: test_position\n    id: pos\n    sigma: small\n";
    let err = PipelineConfig::from_str(yaml, ConfigFormat::Yaml, "p.yaml").unwrap_err();
    let msg = err.to_string();
    assert_eq!(err.exit_code(), 2);
    assert!(msg.starts_with("p.yaml:9:12: sensors[0].sigma: invalid type"), "{msg}");

    let json = "{\"source\": {\"type\": \"test_memory\", \"readings\": []},\n \"estimator\": {\"type\": \"test_meen\"}}";
    let err = PipelineConfig::from_str(json, ConfigFormat::Json, "p.json").unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with("p.json:2:"), "{msg}");
    assert!(msg.contains("estimator.type: unknown estimator type \"test_meen\"; did you mean \"test_mean\"?"), "{msg}");
}

#[test]
fn builder_errors_name_the_field() {
    let text = format!("{HEAD}[[sensors]]\ntype = \"test_position\"\nid = \"pos\"\nsigma = -1.0\n");
    let err = Runner::from_str(&text, ConfigFormat::Toml, estimate_core::BuildContext::in_dir(".", "pipeline.toml"))
        .unwrap()
        .run()
        .unwrap_err();
    assert_eq!(err.exit_code(), 2);
    let msg = err.to_string();
    assert_eq!(msg, "pipeline.toml: sensors[0].sigma: expected a positive standard deviation, not -1");
}

#[test]
fn missing_file_and_unknown_extension() {
    let err = PipelineConfig::load("no/such/pipeline.toml").unwrap_err();
    assert!(matches!(err, ConfigError::Io { .. }));
    assert_eq!(err.exit_code(), 2);
    assert!(err.to_string().starts_with("no/such/pipeline.toml: cannot read config"), "{err}");
    let err = PipelineConfig::load("pipeline.ini").unwrap_err();
    assert!(err.to_string().contains("unknown config format \"ini\""), "{err}");
}

#[test]
fn load_reads_files_by_extension() {
    let dir = std::env::temp_dir().join(format!("estimate-config-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, text) in [("p.toml", TOML), ("p.yaml", YAML), ("p.yml", YAML), ("p.json", JSON)] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let c = PipelineConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c, parse(TOML, ConfigFormat::Toml));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
