//! The runner end to end with the test plugins: config file → sources → stream → sensors →
//! estimator → outputs, plus the exit codes of data and estimation failures.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/pipeline_plugins.rs"]
mod plugins;

use std::path::{Path, PathBuf};

use estimate_core::{Progress, RunError, Runner, Timeline};
use plugins::Pos1;

struct TempDir(PathBuf);
impl TempDir {
    fn new(tag: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("estimate-pipeline-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        Self(dir)
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const PIPELINE: &str = r#"
[[sources]]
type = "test_lines"
path = "logs/a.txt"

[[sources]]
type = "test_lines"
path = "logs/b.txt"
channel = "second"

[[sensors]]
type = "test_position"
id = "a"
sigma = 1.0

[[sensors]]
type = "test_position"
id = "b"
channel = "second"
sigma = 0.5

[motion]
type = "test_hold"

[estimator]
type = "test_mean"

[[outputs]]
type = "test_text"
path = "out.txt"

[reference]
path = "logs/gt.tum"
"#;

#[test]
fn runs_end_to_end_from_a_file() {
    let dir = TempDir::new("e2e");
    dir.write(
        "logs/a.txt",
        "# stamp,position\n0.0,1.0\n1.0,2.0\n2.0,3.0\n",
    );
    dir.write("logs/b.txt", "1.0,2.6\n1.5,9.0\n");
    let path = dir.write("pipeline.toml", PIPELINE);

    let mut events = Vec::new();
    let outcome = Runner::from_file(&path)
        .unwrap()
        .on_progress(|p| events.push(p))
        .run()
        .unwrap();
    let r = &outcome.result;

    // States at 0, 1, 1.5, 2 (1.0 from both files shares one state).
    let stamps: Vec<f64> = r.timeline.states().map(|(t, _)| t).collect();
    assert_eq!(stamps, [0.0, 1.0, 1.5, 2.0]);
    let x = |t: f64| {
        r.estimate
            .values
            .get::<Pos1, 1>(r.timeline.find(t).unwrap())
            .unwrap()
            .0
    };
    assert_eq!(x(0.0), 1.0);
    // Information-weighted mean of 2.0 (σ = 1) and 2.6 (σ = 0.5): (2 + 4·2.6) / 5.
    assert!((x(1.0) - 2.48).abs() < 1e-12, "{}", x(1.0));
    assert_eq!(x(1.5), 9.0);
    assert_eq!(r.stats.measurements, 5);
    assert_eq!(r.stats.unused, 0);
    assert_eq!(r.stats.factors, 5);
    assert_eq!(r.stats.per_channel["second"], 2);
    assert_eq!(r.estimate.metrics["states"], 4);
    assert_eq!(
        r.reference.as_ref().unwrap().path,
        dir.0.join("logs/gt.tum")
    );

    // The output wrote relative to the config file and reported it.
    assert_eq!(outcome.reports.len(), 1);
    assert_eq!(
        outcome.reports[0].path.as_deref(),
        Some(dir.0.join("out.txt").as_path())
    );
    assert_eq!(outcome.reports[0].metrics["rows"], 4);
    let written = std::fs::read_to_string(dir.0.join("out.txt")).unwrap();
    assert_eq!(written.lines().count(), 4);
    assert!(written.starts_with("0 1\n1 2.48"), "{written}");

    assert_eq!(events.first(), Some(&Progress::Started { sources: 2 }));
    assert_eq!(
        events
            .iter()
            .filter(|e| matches!(e, Progress::Measurement { .. }))
            .count(),
        5
    );
    assert_eq!(events.last(), Some(&Progress::Writing));
}

#[test]
fn unaccepted_measurements_are_counted() {
    let text = r#"
[source]
type = "test_memory"
channel = "nobody"
readings = [[0.0, 1.0]]
[estimator]
type = "test_mean"
"#;
    let outcome = estimate_core::run_str(text, estimate_core::ConfigFormat::Toml).unwrap();
    assert_eq!(outcome.result.stats.unused, 1);
    assert!(outcome.result.timeline.is_empty());
}

fn run_err(dir: &TempDir, a: &str) -> RunError {
    dir.write("logs/a.txt", a);
    dir.write("logs/b.txt", "");
    let path = dir.write("pipeline.toml", PIPELINE);
    Runner::from_file(&path).unwrap().run().unwrap_err()
}

#[test]
fn unsorted_data_fails_with_exit_code_2_and_file_line() {
    let dir = TempDir::new("unsorted");
    let err = run_err(&dir, "0.0,1.0\n2.0,1.0\n1.0,1.0\n");
    assert_eq!(err.exit_code(), 2);
    assert!(
        err.to_string()
            .starts_with("logs/a.txt:3: source logs/a.txt: time stamp 1 is before"),
        "{err}"
    );
}

#[test]
fn nan_stamp_fails_with_exit_code_2_and_file_line() {
    let dir = TempDir::new("nan");
    let err = run_err(&dir, "0.0,1.0\nNaN,1.0\n");
    assert_eq!(err.exit_code(), 2);
    assert!(
        err.to_string()
            .starts_with("logs/a.txt:2: source logs/a.txt: time stamp is NaN"),
        "{err}"
    );
}

#[test]
fn bad_record_and_bad_value_fail_with_exit_code_2() {
    let dir = TempDir::new("record");
    let err = run_err(&dir, "0.0,1.0\nzero,1.0\n");
    assert_eq!(err.exit_code(), 2);
    assert!(
        err.to_string()
            .starts_with("logs/a.txt:2: expected `stamp,value`"),
        "{err}"
    );

    let err = run_err(&dir, "0.0,inf\n");
    assert_eq!(err.exit_code(), 2);
    assert!(
        err.to_string().contains("logs/a.txt:1: position is inf"),
        "{err}"
    );
}

#[test]
fn missing_data_file_is_a_config_error() {
    let dir = TempDir::new("missing");
    let path = dir.write("pipeline.toml", PIPELINE);
    let err = Runner::from_file(&path).unwrap().run().unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(err.to_string().contains("logs/a.txt"), "{err}");
}

#[test]
fn estimator_failure_is_exit_code_1() {
    let dir = TempDir::new("fail");
    dir.write("logs/a.txt", "0.0,1.0\n");
    dir.write("logs/b.txt", "");
    let path = dir.write(
        "pipeline.toml",
        &PIPELINE.replace("type = \"test_mean\"", "type = \"test_mean\"\nfail = true"),
    );
    let err = Runner::from_file(&path).unwrap().run().unwrap_err();
    assert_eq!(err.exit_code(), 1);
    assert_eq!(
        err.to_string(),
        "estimator \"test_mean\" failed finishing: did not converge: asked to fail"
    );
    assert!(
        !Path::new(&dir.0.join("out.txt")).exists(),
        "no output after a failed estimate"
    );
}

#[test]
fn timeline_refuses_the_past_unless_asked() {
    let mut t = Timeline::new();
    t.state_at(1.0).unwrap();
    let err = t.state_at(0.5).unwrap_err();
    assert!(err.to_string().contains("insert_past"));
    let k = t.insert_past(0.5);
    assert_eq!(t.states().next(), Some((0.5, k)));
    assert_eq!(t.before(1.0), Some((0.5, k)));
    assert_eq!(t.before(0.5), None);
    assert_eq!(t.find(1.0 + 5e-10), t.find(1.0));
}
