//! Gauss-Markov (coloured) GNSS noise and the EKF. The `gnss` sensor with `noise.kind =
//! "gauss_markov"` whitens the AR(1) errors exactly with factors that link the states of two
//! consecutive fixes; a filter has marginalised the older of them by the time the newer fix
//! arrives. This file runs the seed-000 P-path scenario (wheel odometry + DGPS with Gauss-Markov
//! errors, σ 0.4 m, τ 30 s) through the EKF with such a config, without and with the `max_lag`
//! replay, and checks what the filter does with the chained factors: it cannot use them, and
//! stops with a typed error that says so and names the backends that can (the
//! EKF's own answers to coloured DGPS noise are `kind = "white"` with the same σ, as
//! examples/pipelines/mirats_tur_2007.toml's `ekf` does, and the shaping filter, a Gauss-Markov
//! augmented state named by the sensor's `bias_state` (tests/gauss_markov_state.rs); or the
//! `correlated_fusion` estimator).
#![allow(clippy::unwrap_used)]

#[path = "common/p_path.rs"]
mod p_path;

use estimate_core::{ConfigFormat, RunOutcome, Runner};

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
        p_path::scenario().display(),
        std::env::temp_dir()
            .join(format!("gm-ekf-{}.json", std::process::id()))
            .display()
    )
}

/// The run seed of every run here.
const SEED: u64 = 3;

fn run(text: &str) -> RunOutcome {
    p_path::run(text, SEED).unwrap()
}

const WHITE: &str = r#"{ kind = "white", sigma = 0.4 }"#;
const GAUSS_MARKOV: &str = r#"{ kind = "gauss_markov", sigma = 0.4, tau = 30.0 }"#;
const EKF: &str = "type = \"ekf\"\ninitial_sigma = [0.01, 0.01, 0.01]";

/// The EKF cannot apply the chained factors of Gauss-Markov GNSS (each links the previous fix's
/// state, already marginalised, with the current one). Without `max_lag` each is rejected as a
/// late factor (`beyond_max_lag`, the run goes on with the first fix only) and the rejection
/// says why and what to use; with `max_lag` the replay cannot place it (its newer state does not
/// exist at the older stamp) and the run stops with a typed estimator error saying the same,
/// not on a missing variable.
#[test]
fn the_ekf_refuses_gauss_markov_gnss_chains_with_a_reason() {
    let white = run(&pipeline(WHITE, EKF));
    let m = &white.result.estimate.metrics;
    let fixes = m["updates"].as_u64().unwrap();
    println!("white: {fixes} updates, rejected {}", m["rejected"]);
    assert!(fixes > 100, "the 1 Hz DGPS updates the filter");
    assert_eq!(m["rejected"], 0);
    let advice = [
        "correlated_fusion",
        "fixed_lag",
        "white",
        "bias_state",
        "gauss_markov = {",
    ];
    // No max_lag: only the first fix (a unary factor) is applied, every chained one rejected
    // with the reason.
    let gm = run(&pipeline(GAUSS_MARKOV, EKF));
    let m = &gm.result.estimate.metrics;
    assert_eq!(m["updates"].as_u64().unwrap(), 1);
    let list = m["rejected_list"].as_array().unwrap();
    assert_eq!(list.len() as u64, fixes - 1);
    for r in list {
        assert_eq!(r["factor"], "gnss_gauss_markov", "{r}");
        assert_eq!(r["reason"], "beyond_max_lag", "{r}");
        let detail = r["detail"].as_str().unwrap();
        assert!(advice.iter().all(|a| detail.contains(a)), "{detail}");
    }
    // With the replay buffer: a typed estimator error at the second fix.
    let text = pipeline(GAUSS_MARKOV, &format!("{EKF}\nmax_lag = 2.0"));
    let err = Runner::from_str(&text, ConfigFormat::Toml, p_path::context(SEED))
        .unwrap()
        .run()
        .expect_err("the replay cannot place the chained factor");
    println!("gauss_markov, max_lag = 2: {err}");
    let estimate_core::RunError::Estimator { .. } = &err else {
        panic!("{err:?}");
    };
    let text = err.to_string();
    assert!(text.contains("gnss_gauss_markov"), "{text}");
    assert!(advice.iter().all(|a| text.contains(a)), "{text}");
}
