//! Gauss-Markov (coloured) GNSS noise and the EKF. The `gnss` sensor with `noise.kind =
//! "gauss_markov"` whitens the AR(1) errors exactly with factors that link the states of two
//! consecutive fixes; a filter has marginalised the older of them by the time the newer fix
//! arrives. This file runs the seed-000 P-path scenario (wheel odometry + DGPS with Gauss-Markov
//! errors, σ 0.4 m, τ 30 s) through the EKF with such a config, without and with the `max_lag`
//! replay, and records what the filter does with the chained factors: it cannot use them (the
//! EKF's own answer to coloured DGPS noise is `kind = "white"` with the same σ, as
//! examples/pipelines/mirats_tur_2007.toml does, or the `correlated_fusion` estimator).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate_core::{BuildContext, ConfigFormat, RunOutcome, Runner};

fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/scenarios/mirats_tur_2007.toml")
}

fn pipeline(noise: &str, estimator: &str) -> String {
    format!(
        r#"
[source]
type = "simulated"
scenario = "{}"

[[sensors]]
type = "diff_drive_odometry"
id = "wheels"
channel = "wheels"
wheel_base = 0.4
noise = {{ per_metre = 5e-5, floor = 1e-4 }}

[[sensors]]
type = "gnss"
id = "dgps"
channel = "dgps"
noise = {noise}

[estimator]
{estimator}

[[outputs]]
type = "metrics_json"
path = "{}"
align = "none"
"#,
        scenario().display(),
        std::env::temp_dir()
            .join(format!("gm-ekf-{}.json", std::process::id()))
            .display()
    )
}

fn context() -> BuildContext {
    // Link both plugin crates (a crate nothing names is not linked, nor its registrations).
    let _ = estimate_fusion::EkfConfig::default();
    let _ = estimate_sensors::augmented::state_key("");
    BuildContext::in_dir(std::env::temp_dir(), "<gm-ekf>").with_seed(3)
}

fn run(text: &str) -> RunOutcome {
    Runner::from_str(text, ConfigFormat::Toml, context())
        .unwrap()
        .run()
        .unwrap()
}

const WHITE: &str = r#"{ kind = "white", sigma = 0.4 }"#;
const GAUSS_MARKOV: &str = r#"{ kind = "gauss_markov", sigma = 0.4, tau = 30.0 }"#;
const EKF: &str = "type = \"ekf\"\ninitial_sigma = [0.01, 0.01, 0.01]";

fn reasons(outcome: &RunOutcome) -> Vec<(String, String)> {
    outcome.result.estimate.metrics["rejected_list"]
        .as_array()
        .map(|l| {
            l.iter()
                .map(|r| {
                    (
                        r["factor"].as_str().unwrap_or_default().to_owned(),
                        r["reason"].as_str().unwrap_or_default().to_owned(),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// What the EKF does today with the chained factors (the gap this documents; see the module
/// docs): without `max_lag` each one is rejected as `beyond_max_lag` (a warning, the run goes
/// on with the first fix only); with `max_lag` the replay inserts the factor at the older
/// state's stamp, before its newer state exists, and the run stops with an estimator error
/// (`Values(Missing(x…))`) that does not say why. A filter-side check turning both into one
/// typed error naming the sensor config (`noise.kind = "gauss_markov"` needs a graph backend or
/// the `correlated_fusion` estimator) belongs to `estimate-fusion/src/ekf`; when it exists, this
/// test asserts it instead.
#[test]
fn the_ekf_does_not_apply_gauss_markov_gnss_chains() {
    let white = run(&pipeline(WHITE, EKF));
    let m = &white.result.estimate.metrics;
    let fixes = m["updates"].as_u64().unwrap();
    println!("white: {fixes} updates, rejected {}", m["rejected"]);
    assert!(fixes > 100, "the 1 Hz DGPS updates the filter");
    assert_eq!(m["rejected"], 0);
    // No max_lag: only the first fix (a unary factor) is applied, every chained one dropped.
    let gm = run(&pipeline(GAUSS_MARKOV, EKF));
    let m = &gm.result.estimate.metrics;
    let r = reasons(&gm);
    println!(
        "gauss_markov: {} updates, {} rejected: {:?}",
        m["updates"],
        m["rejected"],
        r.first()
    );
    assert_eq!(m["updates"].as_u64().unwrap(), 1);
    assert_eq!(r.len() as u64, fixes - 1);
    assert!(
        r.iter()
            .all(|(f, why)| f == "gnss_gauss_markov" && why == "beyond_max_lag"),
        "{r:?}"
    );
    // With the replay buffer: an estimator error at the second fix.
    let text = pipeline(GAUSS_MARKOV, &format!("{EKF}\nmax_lag = 2.0"));
    let err = Runner::from_str(&text, ConfigFormat::Toml, context())
        .unwrap()
        .run()
        .expect_err("the replay cannot place the chained factor");
    println!("gauss_markov, max_lag = 2: {err}");
    assert!(
        matches!(err, estimate_core::RunError::Estimator { .. }),
        "{err:?}"
    );
}
