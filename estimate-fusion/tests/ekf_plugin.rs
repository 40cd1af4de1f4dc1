//! The `ekf` estimator plugin: registered, its example parses (type first) and builds, bad
//! settings are refused with the field named.
#![allow(clippy::unwrap_used)]

use estimate_core::{BuildContext, ConfigFormat, EstimatorConfig, Role, find, parse_config};

#[test]
fn the_example_config_parses_and_builds() {
    // Link the crate (its registration) into this test binary.
    let _ = estimate_fusion::ekf::example_config();
    let info = find(Role::Estimator, "ekf").expect("ekf is registered");
    let keys: Vec<&String> = info.example.as_object().unwrap().keys().collect();
    assert_eq!(keys[0], "type");
    assert_eq!(info.example["type"], "ekf");
    let config: Box<dyn EstimatorConfig> = serde_json::from_value(info.example.clone()).unwrap();
    let estimator = config.build(&BuildContext::default()).unwrap();
    assert_eq!(estimator.name(), "ekf");
}

#[test]
fn a_toml_config_parses_and_bad_fields_are_named() {
    let _ = estimate_fusion::ekf::example_config();
    let text = r#"
type = "ekf"
gate = { chi2 = 9.21 }
gates = { odometry = { enabled = false }, gnss_position = { probability = 0.999 } }
max_lag = 0.5
smoother = true
iterations = 3
process_noise = [0.01]
initial_sigma = [1.0, 1.0, 0.1]
"#;
    let config: Box<dyn EstimatorConfig> =
        parse_config(text, ConfigFormat::Toml, "t.toml").unwrap();
    config
        .build(&BuildContext::default().section("estimator"))
        .unwrap();

    let bad: Box<dyn EstimatorConfig> = parse_config(
        "type = \"ekf\"\ngate = { probability = 1.5 }\n",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    let err = bad
        .build(&BuildContext::default().section("estimator"))
        .err()
        .unwrap();
    assert!(err.to_string().contains("estimator.gate"), "{err}");

    let unknown = parse_config::<Box<dyn EstimatorConfig>>(
        "type = \"ekf\"\nlag = 1.0\n",
        ConfigFormat::Toml,
        "t.toml",
    );
    assert!(unknown.is_err());
    let zero: Box<dyn EstimatorConfig> = parse_config(
        "type = \"ekf\"\niterations = 0\n",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    assert!(
        zero.build(&BuildContext::default())
            .err()
            .unwrap()
            .to_string()
            .contains("iterations")
    );
}
