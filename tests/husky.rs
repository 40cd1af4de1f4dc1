//! The robot_localization Husky log (wheel odometry + GPS, 395 s; no ground truth) through
//! `examples/pipelines/husky_{ekf,correlated,ekf_imu}.toml` (the last with the IMU's yaw): the EKF keeps every GPS fix but the glitches,
//! and through artificial 30 s GPS outages (the fixes withheld from the filter, then compared with the
//! filtered estimate at their stamps) the dead-reckoned error stays at the metre level
//! (`cargo test --test husky -- --nocapture` prints the figures).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate::core::{BuildContext, PipelineConfig, Runner};
use estimate::manifold::SE2;
use estimate::sensors::geodesy::EnuFrame;
use estimate::sensors::readers::csv::{CsvGnssColumns, CsvOptions, CsvTable};
use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

const GPS: &str = "data/robot_localization/test1_husky_imu_odom_gps/gps_fix.csv";
/// The log's first stamp.
const T0: f64 = 1_432_235_497.99;

/// The pipeline `examples/pipelines/husky_{name}.toml` with its outputs dropped and `f` applied
/// to its GPS source.
fn pipeline(name: &str, f: impl Fn(&mut Value)) -> PipelineConfig {
    let file = format!("examples/pipelines/husky_{name}.toml");
    let config = PipelineConfig::load(root().join(file)).unwrap();
    let mut v = serde_json::to_value(&config).unwrap();
    v["outputs"] = serde_json::json!([]);
    f(&mut v["sources"][1]);
    serde_json::from_value(v).unwrap()
}

fn ctx() -> BuildContext {
    BuildContext::for_file(root().join("examples/pipelines/husky_ekf.toml"))
}

#[test]
fn every_fix_but_the_glitches_is_used() {
    let outcome = Runner::new(pipeline("ekf", |_| {}), ctx()).run().unwrap();
    let metrics = &outcome.result.estimate.metrics;
    assert!(metrics["updates"].as_u64().unwrap() >= 980, "{metrics:?}");
    assert!(metrics["rejected"].as_u64().unwrap() <= 5, "{metrics:?}");
    assert!(outcome.result.timeline.len() > 3900);
    // NIS of the GPS fixes used (the only updates: odometry is the prediction).
    let nis = &metrics["nis"]["gnss_position"];
    eprintln!(
        "Husky ekf: GPS NIS mean {:.3} (95 % interval of the mean {}), {:.1} % of the fixes inside the per-fix χ²₂ 95 % interval, over {} fixes",
        nis["mean"].as_f64().unwrap(),
        nis["mean_bounds"],
        100.0 * nis["fraction_inside"].as_f64().unwrap(),
        nis["n"]
    );
    assert_eq!(
        nis["n"], metrics["updates"],
        "every applied update is counted"
    );
}

/// RMS and maximum position error [m] at the fixes of `outage`, withheld from the filter.
fn outage_error(name: &str, outage: [f64; 2]) -> (f64, f64, usize) {
    let config = pipeline(name, |s| s["withhold"] = serde_json::json!([outage]));
    let outcome = Runner::new(config, ctx()).run().unwrap();
    let result = &outcome.result;

    // The withheld fixes in the datum the gnss sensor fixed (the first fix of the file).
    let mut table = CsvTable::read(root().join(GPS), &CsvOptions::default()).unwrap();
    let fixes = CsvGnssColumns::robot_localization()
        .read(&mut table)
        .unwrap();
    let frame = EnuFrame::new(fixes[0].value.geodetic());
    let withheld: Vec<_> = fixes
        .iter()
        .filter(|f| outage[0] <= f.stamp && f.stamp <= outage[1])
        .collect();
    assert!(withheld.len() > 60, "{} withheld fixes", withheld.len());

    let states: Vec<(f64, _)> = result.timeline.states().collect();
    let mut sq = 0.0;
    let mut worst: f64 = 0.0;
    for fix in &withheld {
        // The filtered state nearest the fix (odometry states are 0.1 s apart).
        let (stamp, key) = *states
            .iter()
            .min_by(|a, b| (a.0 - fix.stamp).abs().total_cmp(&(b.0 - fix.stamp).abs()))
            .unwrap();
        assert!((stamp - fix.stamp).abs() < 0.25);
        let x: &SE2 = result.estimate.values.get(key).unwrap();
        let enu = frame.to_enu(&fix.value.geodetic());
        let err = (x.translation() - enu.xy()).norm();
        sq += err * err;
        worst = worst.max(err);
    }
    ((sq / withheld.len() as f64).sqrt(), worst, withheld.len())
}

const OUTAGE_STARTS: [f64; 5] = [100.0, 150.0, 200.0, 250.0, 300.0];

/// The RMS at the withheld fixes of each of the five 30 s outages, printed.
fn outage_rms(name: &str) -> Vec<(f64, f64)> {
    OUTAGE_STARTS
        .iter()
        .map(|&start| {
            let (rms, worst, n) = outage_error(name, [T0 + start, T0 + start + 30.0]);
            eprintln!(
                "Husky {name}, 30 s GPS outage from {start:.0} s: RMS {rms:.2} m, max {worst:.2} m ({n} withheld fixes)"
            );
            (rms, worst)
        })
        .collect()
}

fn mean_rms(name: &str, errors: &[(f64, f64)]) -> f64 {
    let mean = errors.iter().map(|e| e.0).sum::<f64>() / errors.len() as f64;
    eprintln!("Husky {name}, 30 s GPS outages: mean RMS {mean:.2} m");
    mean
}

#[test]
fn thirty_second_outages_dead_reckon_to_metres() {
    for name in ["ekf", "correlated"] {
        let errors = outage_rms(name);
        for (&start, &(rms, worst)) in OUTAGE_STARTS.iter().zip(&errors) {
            // The withheld fixes carry their own metre-level SBAS error; dead reckoning for
            // 30 s at ~1 m/s must stay within a few metres of them.
            assert!(
                rms < 6.0 && worst < 10.0,
                "{name}, outage at {start} s: RMS {rms} m, max {worst} m"
            );
        }
        let mean = mean_rms(name, &errors);
        assert!(mean < 4.0, "{name}: mean RMS {mean} m");
    }
}

#[test]
fn the_imu_yaw_is_fused_with_its_offset_estimated() {
    // husky_ekf_imu.toml: the IMU orientation rotated by its mount into the body's yaw, with the
    // yaw reference's offset an augmented state.
    let outcome = Runner::new(pipeline("ekf_imu", |_| {}), ctx())
        .run()
        .unwrap();
    let m = &outcome.result.estimate.metrics;
    let offset = &m["augmented"]["imu_yaw_offset"];
    let (b, sigma) = (
        offset["value"][0].as_f64().unwrap(),
        offset["sigma"][0].as_f64().unwrap(),
    );
    let nis = &m["nis"]["heading_offset"];
    eprintln!(
        "Husky ekf_imu: IMU yaw offset {:.1}° ± {:.1}°; heading NIS mean {:.3} over {} updates",
        b.to_degrees(),
        sigma.to_degrees(),
        nis["mean"].as_f64().unwrap(),
        nis["n"]
    );
    // Every IMU sample is applied (none makes its own state: the odometry chain stays whole) and
    // the GPS is kept as without the IMU but for a few borderline fixes (d² 14-15 against the
    // 13.8 gate) once the offset may wander.
    assert_eq!(nis["n"], 11_865, "{m:?}");
    assert!(
        m["rejected"].as_u64().unwrap() <= 8,
        "{:?}",
        m["rejected_list"]
    );
    // The offset is identified, at the -113 deg ± 19 deg the IMU yaw shows against the GPS course
    // (PROVENANCE.md's comparison over 4 s GPS baselines).
    assert!(sigma < 5f64.to_radians(), "sigma {sigma}");
    assert!((b.to_degrees() + 113.0).abs() < 3.0 * 19.0, "offset {b}");
    // The effect on the outages (husky_ekf.toml, the same without the IMU: mean RMS 3.23 m).
    // The IMU's yaw wanders against the GPS course more than the wheel odometry's does (std
    // 18.7° against 12.5°). With a constant offset the filter trusted it and the outages grew to
    // 6.13 m; the offset's random walk (0.01 rad/√s) brings them to about 4.1 m.
    let with = mean_rms("ekf_imu", &outage_rms("ekf_imu"));
    assert!(with < 5.0, "mean RMS {with} m with the IMU yaw");
}

#[test]
fn the_fix_evaluation_output_reports_the_outage_error() {
    // The same 30 s outage, withheld by the gnss sensor (`withhold`) instead of the source and
    // evaluated by the `fix_evaluation` output: the same fixes, the same datum, the same states.
    let outage = [T0 + 100.0, T0 + 130.0];
    let (rms, worst, n) = outage_error("ekf", outage);
    let config = PipelineConfig::load(root().join("examples/pipelines/husky_ekf.toml")).unwrap();
    let mut v = serde_json::to_value(&config).unwrap();
    v["outputs"] = serde_json::json!([{ "type": "fix_evaluation" }]);
    assert_eq!(v["sensors"][1]["type"], "gnss");
    v["sensors"][1]["withhold"] = serde_json::json!([outage]);
    let config: PipelineConfig = serde_json::from_value(v).unwrap();
    let outcome = Runner::new(config, ctx()).run().unwrap();
    let m = &outcome.reports[0].metrics["withheld"];
    let outage = &m["by_length"]["30s"];
    eprintln!("Husky ekf, fix_evaluation of the 30 s outage from 100 s: {outage}");
    assert_eq!(outage["fixes"], n);
    assert_eq!(outage["outages"], 1);
    assert_eq!(m["unmatched"], 0);
    assert!(
        (outage["rms"].as_f64().unwrap() - rms).abs() < 1e-9,
        "{rms}"
    );
    assert!(
        (outage["max"].as_f64().unwrap() - worst).abs() < 1e-9,
        "{worst}"
    );
    // The gated fixes and the NIS of the used ones are reported for the page.
    let metrics = &outcome.result.estimate.metrics;
    let gated = &outcome.reports[0].metrics["gated"]["gnss_position"];
    assert_eq!(gated["count"], metrics["rejected"]);
    let nis = &outcome.reports[0].metrics["nis"]["gnss_position"];
    assert!(nis["lower"].as_f64().unwrap() < 2.0 && 2.0 < nis["upper"].as_f64().unwrap());
}
