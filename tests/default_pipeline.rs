//! The embedded default pipeline of `estimate run` (Victoria Park odometry + GPS through the EKF):
//! it parses and builds from the repository root, runs end to end on the whole log with a 30 s
//! artificial GPS outage, and the binary runs it with exit code 0 and one JSON object on stdout.
//!
//! No ground truth exists for Victoria Park; the accuracy assertion is the position error at the
//! withheld GPS fixes (see `examples/victoria_park_outages.rs` for the full evaluation).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use estimate::cli::run::{DEFAULT_PIPELINE, DEFAULT_PIPELINE_ORIGIN, default_pipeline};
use estimate::core::{BuildContext, PipelineConfig, Runner};
use estimate::manifold::SE2;
use estimate::sensors::gnss::PositionEnu;
use estimate::sensors::odometry::ackermann::AckermannReading;
use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn ctx() -> BuildContext {
    BuildContext::in_dir(root(), DEFAULT_PIPELINE_ORIGIN)
}

/// The 30 s outage of the test: GPS is dense for the 10 s before and back after; a typical
/// window of the outage example (its errors at this one are below its 30 s RMS).
const OUTAGE: [f64; 2] = [OUTAGE_START, OUTAGE_START + 30.0];
const OUTAGE_START: f64 = 610.0;

/// `config` with its source changed through JSON (`f` edits the source table) and its outputs
/// writing into `dir`.
fn variant(config: &PipelineConfig, dir: &Path, f: impl Fn(&mut Value)) -> PipelineConfig {
    let mut v = serde_json::to_value(config).unwrap();
    f(&mut v["source"]);
    for o in v["outputs"].as_array_mut().unwrap() {
        let name = Path::new(o["path"].as_str().unwrap())
            .file_name()
            .unwrap()
            .to_owned();
        o["path"] = dir.join(name).display().to_string().into();
    }
    serde_json::from_value(v).unwrap()
}

#[test]
fn embedded_default_parses_and_builds_from_the_repo_root() {
    let config = default_pipeline().unwrap();
    assert!(DEFAULT_PIPELINE.contains("type = \"victoria_park\""));
    let ctx = ctx();
    for (section, s) in config.all_sources() {
        s.build(&ctx.section(section)).unwrap();
    }
    assert_eq!(config.sensors.len(), 2);
    for s in &config.sensors {
        s.build(&ctx).unwrap();
    }
    config.estimator.build(&ctx).unwrap();
    let types: Vec<String> = config
        .outputs
        .iter()
        .map(|o| {
            serde_json::to_value(o).unwrap()["type"]
                .as_str()
                .unwrap()
                .to_owned()
        })
        .collect();
    assert_eq!(types, ["tum", "metrics_json", "plot"]);
    for o in &config.outputs {
        o.build(&ctx).unwrap();
        let path = serde_json::to_value(o).unwrap()["path"]
            .as_str()
            .unwrap()
            .to_owned();
        assert!(path.starts_with("out/"), "{path}");
    }
    // The example pipeline is the same pipeline with paths relative to its own file.
    let example =
        PipelineConfig::load(root().join("examples/pipelines/victoria_park_ekf.toml")).unwrap();
    let strip = |c: &PipelineConfig| {
        serde_json::to_string(c)
            .unwrap()
            .replace("../../data/", "data/")
            .replace("../../out/", "out/")
    };
    assert_eq!(strip(&example), strip(&config));
}

#[test]
fn runs_end_to_end_with_a_withheld_30_s_outage() {
    let dir = std::env::temp_dir().join(format!("estimate-default-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = variant(&default_pipeline().unwrap(), &dir, |s| {
        s["withhold"] = serde_json::json!([OUTAGE]);
    });
    let start = std::time::Instant::now();
    let outcome = Runner::new(config.clone(), ctx()).run().unwrap();
    let seconds = start.elapsed().as_secs_f64();
    assert!(seconds < 60.0, "the run took {seconds} s");

    // Finite poses on every state.
    let values = &outcome.result.estimate.values;
    let mut poses = Vec::new();
    for (_, key) in outcome.result.timeline.states() {
        let x: &SE2 = values.get(key).unwrap();
        assert!(x.x().is_finite() && x.y().is_finite() && x.theta().is_finite());
        poses.push(x.translation());
    }
    assert!(poses.len() > 61_945, "{}", poses.len());

    // The gate rejected the logged jumps (the fix 141 m off at t = 1223.3 s, after a 2.2 s gap, among them), and
    // not much more.
    let metrics = &outcome.result.estimate.metrics;
    let rejected = metrics["rejected"].as_u64().unwrap();
    assert!((1..=200).contains(&rejected), "rejected {rejected}");
    let list = metrics["rejected_list"].as_array().unwrap();
    assert!(
        list.iter().any(|r| {
            let t = r["stamp"].as_f64().unwrap_or(0.0);
            (1222.0..1226.0).contains(&t)
        }),
        "the 141 m jump at 1223 s was not rejected: {list:?}"
    );

    // Position error at the withheld fixes (the 30 s artificial outage).
    let mut source = config
        .source
        .as_ref()
        .unwrap()
        .build(&ctx().section("source"))
        .unwrap();
    let all: Vec<_> = std::iter::from_fn(|| source.next_measurement())
        .map(Result::unwrap)
        .collect();
    let withheld: Vec<_> = all.iter().filter(|m| m.channel == "gps_withheld").collect();
    // The trajectory's length against the distance the odometry reports (~3.6 km): GPS
    // corrections add some zig-zag, a diverged filter would add far more.
    let odometry: f64 = all
        .iter()
        .filter_map(|m| m.payload_as::<AckermannReading>())
        .map(|r| r.speed.abs() * r.dt)
        .sum();
    let length: f64 = poses.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    eprintln!("trajectory {length:.0} m, odometry {odometry:.0} m");
    assert!(
        odometry > 3000.0 && odometry < 4500.0,
        "odometry {odometry} m"
    );
    assert!(
        length > 0.95 * odometry && length < 1.4 * odometry,
        "length {length} m vs odometry {odometry} m"
    );
    assert!(withheld.len() > 75, "{} withheld fixes", withheld.len());
    let errors: Vec<f64> = withheld
        .iter()
        .map(|m| {
            let key = outcome.result.timeline.find(m.stamp).unwrap();
            let x: &SE2 = values.get(key).unwrap();
            (x.translation() - m.payload_as::<PositionEnu>().unwrap().enu.xy()).norm()
        })
        .collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    eprintln!(
        "30 s outage at {OUTAGE:?}: RMS {rms:.2} m over {} fixes",
        errors.len()
    );
    assert!(rms < RMS_BOUND, "RMS {rms} m at the withheld fixes");

    // Every output wrote its file.
    for r in &outcome.reports {
        let p = r.path.as_ref().unwrap();
        assert!(p.is_file(), "{}", p.display());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The bound on the RMS error at the withheld fixes of [`OUTAGE`] [m] (observed: 2.95 m over 135
/// fixes; the 30 s outages of the example average 11 m RMS, driven by two bad windows).
const RMS_BOUND: f64 = 6.0;

#[test]
fn the_binary_runs_the_default_with_exit_0_and_one_json_object() {
    let dir = std::env::temp_dir().join(format!("estimate-cli-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("data")).unwrap();
    // A fresh "clone": the data directory and nothing else; outputs land in dir/out.
    let link = dir.join("data/victoria_park");
    if !link.exists() {
        copy_dir(&root().join("data/victoria_park"), &link);
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_estimate"))
        .args(["run", "--json"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1);
    assert_eq!(v["pipeline"], DEFAULT_PIPELINE_ORIGIN);
    assert_eq!(v["estimator"]["name"], "ekf");
    assert!(v["estimator"]["metrics"]["rejected"].as_u64().unwrap() >= 1);
    let written = v["written"].as_array().unwrap();
    assert_eq!(written.len(), 3);
    for p in written {
        assert!(dir.join(p.as_str().unwrap()).is_file(), "{p}");
    }
    assert_eq!(v["outputs"][0]["type"], "tum");
    assert!(v["stats"]["states"].as_u64().unwrap() > 61_945);
    // A missing data file is bad input: exit 2 naming the field.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_estimate"))
        .args(["run"])
        .current_dir(&empty)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("source.dr"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}
