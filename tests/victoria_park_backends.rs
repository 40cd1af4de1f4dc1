//! Victoria Park through the EKF and through correlated fusion (Mirats Tur & Albores Borja 2007)
//! on the same sensors: the position error at GPS fixes withheld from both over artificial 30 s
//! outages (`cargo test --test victoria_park_backends -- --nocapture` prints the figures). No
//! ground truth exists; the withheld fixes carry their own metre-level error.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate::core::{BuildContext, PipelineConfig, Runner};
use estimate::manifold::SE2;
use estimate::sensors::gnss::PositionEnu;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Outages where GPS is otherwise dense (from the default pipeline's test and the outage example).
const OUTAGES: [[f64; 2]; 3] = [[610.0, 640.0], [300.0, 330.0], [900.0, 930.0]];

/// RMS position error [m] at the fixes withheld over `OUTAGES` and the number of fixes.
fn withheld_rms(backend: &str) -> (f64, usize) {
    let file = root().join(format!("examples/pipelines/victoria_park_{backend}.toml"));
    let config = PipelineConfig::load(&file).unwrap();
    let mut v = serde_json::to_value(&config).unwrap();
    v["outputs"] = serde_json::json!([]);
    v["source"]["withhold"] = serde_json::json!(OUTAGES);
    let config: PipelineConfig = serde_json::from_value(v).unwrap();
    let ctx = BuildContext::for_file(&file);
    let outcome = Runner::new(config.clone(), ctx.clone()).run().unwrap();
    let metrics = &outcome.result.estimate.metrics;
    {
        // The NIS per factor name, over the fixes used (outside the outages): the EKF counts
        // its updates, correlated fusion its GNSS fixes (the only updates here).
        let nis = &metrics["nis"]["gnss_position"];
        eprintln!(
            "Victoria Park {backend}: GPS NIS mean {:.3} (95 % interval of the mean {}), {:.1} % of the fixes inside the per-fix χ²₂ 95 % interval, over {} fixes",
            nis["mean"].as_f64().unwrap(),
            nis["mean_bounds"],
            100.0 * nis["fraction_inside"].as_f64().unwrap(),
            nis["n"]
        );
        let applied = metrics
            .get("updates")
            .or_else(|| metrics.get("gnss_fixes"))
            .unwrap();
        assert_eq!(nis["n"], *applied, "every applied update is counted");
        // The fixes the gate rejected are listed, as many as counted.
        let gated = metrics
            .get("rejected")
            .or_else(|| metrics.get("gated"))
            .unwrap();
        assert_eq!(
            metrics["rejected_list"].as_array().unwrap().len() as u64,
            gated.as_u64().unwrap()
        );
    }

    let mut source = config
        .source
        .as_ref()
        .unwrap()
        .build(&ctx.section("source"))
        .unwrap();
    let withheld: Vec<_> = std::iter::from_fn(|| source.next_measurement())
        .map(Result::unwrap)
        .filter(|m| m.channel == "gps_withheld")
        .collect();
    let values = &outcome.result.estimate.values;
    let sq: f64 = withheld
        .iter()
        .map(|m| {
            let key = outcome.result.timeline.find(m.stamp).unwrap();
            let x: &SE2 = values.get(key).unwrap();
            (x.translation() - m.payload_as::<PositionEnu>().unwrap().enu.xy()).norm_squared()
        })
        .sum();
    ((sq / withheld.len() as f64).sqrt(), withheld.len())
}

#[test]
fn both_backends_dead_reckon_through_30_s_outages() {
    let (ekf, n) = withheld_rms("ekf");
    let (correlated, m) = withheld_rms("correlated");
    assert_eq!(n, m);
    assert!(n > 300, "{n} withheld fixes");
    eprintln!(
        "Victoria Park, three 30 s outages ({n} withheld fixes): RMS EKF {ekf:.2} m, correlated fusion {correlated:.2} m"
    );
    // The EKF's bound of the default pipeline's test; correlated fusion in the same class.
    assert!(ekf < 8.0, "EKF RMS {ekf} m");
    assert!(correlated < 8.0, "correlated RMS {correlated} m");
}
