//! The built-in outputs (`tum`, `csv`, `metrics_json`, `plot`) through the runner with test
//! plugins producing pose states, plus the trajectory extraction they share.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/pose_plugins.rs"]
mod pose_plugins;

use std::path::{Path, PathBuf};

use estimate_core::metrics::{Alignment, EvalOptions, NeesDof, nees};
use estimate_core::outputs::{ExtractError, extract_trajectory, reference_trajectory};
use estimate_core::{
    BuildContext, OutputConfig, ReferenceConfig, ReferenceFormat, Role, RunOutcome, RunResult,
    Runner, Trajectory, evaluate, find,
};
use estimate_manifold::{LieGroup, R2, SE2, SE3};
use nalgebra::{DMatrix, Matrix3, Vector2};
use serde_json::Value;

struct TempDir(PathBuf);
impl TempDir {
    fn new(tag: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("estimate-outputs-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const N: usize = 24;
const SIGMAS: [f64; 3] = [0.2, 0.1, 0.05];

fn stamps() -> Vec<f64> {
    (0..N).map(|i| 0.5 * i as f64).collect()
}

/// An arc: the estimated poses `[x, y, θ]`.
fn poses() -> Vec<[f64; 3]> {
    (0..N)
        .map(|i| {
            let a = 0.25 * i as f64;
            [4.0 * a.sin(), 4.0 * (1.0 - a.cos()), a]
        })
        .collect()
}

/// The reference: the estimate perturbed deterministically.
fn reference_poses() -> Vec<SE2> {
    poses()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let k = i as f64;
            SE2::new(
                p[0] + 0.05 * (1.7 * k).sin(),
                p[1] + 0.04 * (2.3 * k).cos(),
                p[2] + 0.01 * k.sin(),
            )
        })
        .collect()
}

fn expected_planar(covariances: bool) -> Trajectory {
    let se2: Vec<SE2> = poses().iter().map(|p| SE2::new(p[0], p[1], p[2])).collect();
    let c = Matrix3::from_diagonal(&SIGMAS.map(|s| s * s).into());
    let covs = vec![c; N];
    Trajectory::from_se2(&stamps(), &se2, covariances.then_some(covs.as_slice())).unwrap()
}

struct Setup<'a> {
    sigmas: bool,
    spatial: bool,
    reference: bool,
    outputs: &'a str,
}

fn pipeline(s: &Setup<'_>) -> String {
    let fmt_list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let poses = poses()
        .iter()
        .map(|p| format!("[{}]", fmt_list(p)))
        .collect::<Vec<_>>()
        .join(", ");
    let mut text = format!(
        "[source]\ntype = \"test_ticks\"\nstamps = [{}]\n\n[[sensors]]\ntype = \"test_tick_states\"\nid = \"ticks\"\n\n[estimator]\ntype = \"test_fixed_poses\"\nposes = [{poses}]\nspatial = {}\n",
        fmt_list(&stamps()),
        s.spatial
    );
    if s.sigmas {
        let sig: Vec<f64> = if s.spatial {
            vec![0.2, 0.1, 0.3, 0.02, 0.03, 0.05]
        } else {
            SIGMAS.to_vec()
        };
        text += &format!("sigmas = [{}]\n", fmt_list(&sig));
    }
    text += "\n";
    text += s.outputs;
    if s.reference {
        text += "\n[reference]\npath = \"gt.tum\"\n";
    }
    text
}

fn write_reference(dir: &TempDir) -> Trajectory {
    let t = Trajectory::from_se2(&stamps(), &reference_poses(), None).unwrap();
    t.write_tum(dir.path("gt.tum")).unwrap();
    Trajectory::read_tum(dir.path("gt.tum")).unwrap()
}

fn run(dir: &TempDir, setup: &Setup<'_>) -> Result<RunOutcome, estimate_core::RunError> {
    let path = dir.path("pipeline.toml");
    std::fs::write(&path, pipeline(setup)).unwrap();
    Runner::from_file(&path).unwrap().run()
}

fn assert_poses_close(a: &Trajectory, b: &Trajectory, tol: f64) {
    assert_eq!(a.len(), b.len());
    for i in 0..a.len() {
        assert!((a.stamps[i] - b.stamps[i]).abs() <= tol);
        let (pa, pb) = (&a.poses[i], &b.poses[i]);
        assert!(
            (pa.translation() - pb.translation()).norm() <= tol,
            "pose {i}"
        );
        let (qa, qb) = (pa.rotation().quaternion(), pb.rotation().quaternion());
        // q and −q are the same rotation.
        let dq = (qa.coords - qb.coords)
            .norm()
            .min((qa.coords + qb.coords).norm());
        assert!(dq <= tol, "pose {i}");
    }
}

// ---------------------------------------------------------------------------------------------
// tum
// ---------------------------------------------------------------------------------------------

#[test]
fn tum_round_trips_with_covariances() {
    let dir = TempDir::new("tum");
    let outcome = run(
        &dir,
        &Setup {
            sigmas: true,
            spatial: false,
            reference: false,
            outputs: "[[outputs]]\ntype = \"tum\"\npath = \"est.tum\"\n\n[[outputs]]\ntype = \"tum\"\npath = \"nocov.tum\"\ncovariance = false\n",
        },
    )
    .unwrap();
    let expected = expected_planar(true);
    let read = Trajectory::read_tum_with_covariances(dir.path("est.tum")).unwrap();
    assert_poses_close(&read, &expected, 1e-12);
    let (rc, ec) = (
        read.covariances.as_ref().unwrap(),
        expected.covariances.as_ref().unwrap(),
    );
    for (a, b) in rc.iter().zip(ec) {
        assert!((a - b).abs().max() <= 1e-12);
    }
    let report = &outcome.reports[0];
    assert_eq!(report.path.as_deref(), Some(dir.path("est.tum").as_path()));
    assert_eq!(report.metrics["poses"], N);
    assert_eq!(report.metrics["planar"], true);
    assert_eq!(report.metrics["covariance_file"], true);

    assert!(dir.path("nocov.tum").exists());
    assert!(!dir.path("nocov.tum.cov").exists());
    assert_eq!(outcome.reports[1].metrics["covariance_file"], false);
    assert_poses_close(
        &Trajectory::read_tum(dir.path("nocov.tum")).unwrap(),
        &expected,
        1e-12,
    );
}

#[test]
fn tum_of_a_spatial_run() {
    let dir = TempDir::new("tum3d");
    run(
        &dir,
        &Setup {
            sigmas: false,
            spatial: true,
            reference: false,
            outputs: "[[outputs]]\ntype = \"tum\"\npath = \"est.tum\"\n",
        },
    )
    .unwrap();
    let read = Trajectory::read_tum(dir.path("est.tum")).unwrap();
    let expected = Trajectory {
        stamps: stamps(),
        poses: poses()
            .iter()
            .enumerate()
            .map(|(i, p)| pose_plugins::spatial_pose(*p, i))
            .collect(),
        covariances: None,
    };
    assert_poses_close(&read, &expected, 1e-12);
    assert!(!dir.path("est.tum.cov").exists());
}

// ---------------------------------------------------------------------------------------------
// csv
// ---------------------------------------------------------------------------------------------

fn parse_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn csv_planar_with_sigmas() {
    let dir = TempDir::new("csv");
    let outcome = run(
        &dir,
        &Setup {
            sigmas: true,
            spatial: false,
            reference: false,
            outputs: "[[outputs]]\ntype = \"csv\"\npath = \"est.csv\"\n",
        },
    )
    .unwrap();
    let (header, rows) = parse_csv(&dir.path("est.csv"));
    assert_eq!(
        header,
        [
            "t",
            "x",
            "y",
            "z",
            "qx",
            "qy",
            "qz",
            "qw",
            "theta",
            "sigma_x",
            "sigma_y",
            "sigma_theta"
        ]
    );
    assert_eq!(rows.len(), N);
    let expected = expected_planar(true);
    for (i, (row, p)) in rows.iter().zip(poses()).enumerate() {
        assert_eq!(row.len(), 12);
        assert_eq!(row[0], stamps()[i]);
        assert!((row[1] - p[0]).abs() < 1e-12 && (row[2] - p[1]).abs() < 1e-12);
        assert_eq!(row[3], 0.0);
        let q = expected.poses[i].rotation().quaternion();
        for (k, v) in [q.i, q.j, q.k, q.w].iter().enumerate() {
            assert!((row[4 + k] - v).abs() < 1e-15);
        }
        let wrapped =
            (p[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        assert!((row[8] - wrapped).abs() < 1e-12, "{} vs {wrapped}", row[8]);
        for k in 0..3 {
            assert!((row[9 + k] - SIGMAS[k]).abs() < 1e-15);
        }
    }
    assert_eq!(outcome.reports[0].metrics["covariances"], true);
}

#[test]
fn csv_spatial_without_covariances() {
    let dir = TempDir::new("csv3d");
    run(
        &dir,
        &Setup {
            sigmas: false,
            spatial: true,
            reference: false,
            outputs: "[[outputs]]\ntype = \"csv\"\npath = \"est.csv\"\n",
        },
    )
    .unwrap();
    let (header, rows) = parse_csv(&dir.path("est.csv"));
    assert_eq!(header, ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]);
    assert_eq!(rows.len(), N);
    assert!((rows[3][3] - 0.3).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// metrics_json
// ---------------------------------------------------------------------------------------------

fn assert_json_close(actual: &Value, expected: &Value, at: &str) {
    match (actual, expected) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{at}: {a} vs {b}"
            );
        }
        (Value::Object(a), Value::Object(b)) => {
            let ka: Vec<_> = a.keys().collect();
            let kb: Vec<_> = b.keys().collect();
            assert_eq!(ka, kb, "{at}");
            for (k, v) in b {
                assert_json_close(&a[k], v, &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(actual, expected, "{at}"),
    }
}

#[test]
fn metrics_json_matches_evaluate_and_nees() {
    let dir = TempDir::new("metrics");
    let reference = write_reference(&dir);
    let outcome = run(
        &dir,
        &Setup {
            sigmas: true,
            spatial: false,
            reference: true,
            outputs: "[[outputs]]\ntype = \"metrics_json\"\npath = \"metrics.json\"\n",
        },
    )
    .unwrap();
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path("metrics.json")).unwrap()).unwrap();
    let report = Value::Object(outcome.reports[0].metrics.clone());
    assert_json_close(&written, &report, "report");

    let estimate = expected_planar(true);
    // Planar run: SE(2) alignment by default.
    let options = EvalOptions {
        align: Alignment::Se2,
        ..EvalOptions::default()
    };
    let summary = evaluate(&reference, &estimate, &options).unwrap();
    assert_json_close(
        &written["eval"],
        &serde_json::to_value(&summary).unwrap(),
        "eval",
    );
    for key in [
        "ate_rmse",
        "ate_mean",
        "ate_max",
        "rpe_trans_rmse",
        "rpe_rot_rmse_deg",
        "poses_matched",
    ] {
        assert!(written["eval"].get(key).is_some(), "{key}");
    }
    assert_eq!(written["eval"]["poses_matched"], N);
    assert_eq!(written["eval"]["alignment"], "se2");
    assert!(summary.ate_rmse > 0.01 && summary.ate_rmse < 0.1);

    let n = nees(&reference, &estimate, NeesDof::Planar, 0.01).unwrap();
    let nj = &written["nees"];
    assert!((nj["mean"].as_f64().unwrap() - n.mean).abs() < 1e-12);
    assert!((nj["lower"].as_f64().unwrap() - n.bounds.0).abs() < 1e-12);
    assert!((nj["upper"].as_f64().unwrap() - n.bounds.1).abs() < 1e-12);
    assert_eq!(nj["dof"], 3);
    assert_eq!(nj["consistent"], n.consistent);
    assert_eq!(nj["poses"], N);

    // Final-pose error without alignment: the last poses directly.
    let last = N - 1;
    let (r, e) = (&reference.poses[last], &estimate.poses[last]);
    let dt = (r.translation() - e.translation()).norm();
    assert!((written["final_pose_error"]["translation"].as_f64().unwrap() - dt).abs() < 1e-12);

    assert_eq!(written["estimator"]["states"], N);
    assert_eq!(written["estimator"]["iterations"], 0);
    assert_eq!(written["run"]["measurements"], N);
    assert_eq!(written["run"]["per_channel"]["tick"], N);
    assert_eq!(written["trajectory"]["poses"], N);
    assert_eq!(written["reference"]["poses"], N);
    assert_eq!(written["reference"]["format"], "tum");
}

#[test]
fn metrics_json_without_reference_or_covariances() {
    let dir = TempDir::new("metrics-plain");
    let outcome = run(
        &dir,
        &Setup {
            sigmas: false,
            spatial: true,
            reference: false,
            outputs: "[[outputs]]\ntype = \"metrics_json\"\npath = \"m.json\"\nalign = \"sim3\"\n",
        },
    )
    .unwrap();
    let m = &outcome.reports[0].metrics;
    let keys: Vec<_> = m.keys().map(String::as_str).collect();
    assert_eq!(keys, ["estimator", "run", "trajectory"]);
    assert_eq!(m["trajectory"]["planar"], false);
}

#[test]
fn metrics_json_spatial_with_reference_uses_se3() {
    let dir = TempDir::new("metrics3d");
    // The reference: the spatial estimate itself, so every error is ~0.
    let est = Trajectory {
        stamps: stamps(),
        poses: poses()
            .iter()
            .enumerate()
            .map(|(i, p)| pose_plugins::spatial_pose(*p, i))
            .collect(),
        covariances: None,
    };
    est.write_tum(dir.path("gt.tum")).unwrap();
    let outcome = run(
        &dir,
        &Setup {
            sigmas: true,
            spatial: true,
            reference: true,
            outputs: "[[outputs]]\ntype = \"metrics_json\"\npath = \"m.json\"\n",
        },
    )
    .unwrap();
    let m = &outcome.reports[0].metrics;
    assert_eq!(m["eval"]["alignment"], "se3");
    assert!(m["eval"]["ate_rmse"].as_f64().unwrap() < 1e-6);
    assert_eq!(m["nees"]["dof"], 6);
}

// ---------------------------------------------------------------------------------------------
// plot
// ---------------------------------------------------------------------------------------------

#[test]
fn plot_writes_svg_and_png() {
    let dir = TempDir::new("plot");
    write_reference(&dir);
    let outcome = run(
        &dir,
        &Setup {
            sigmas: true,
            spatial: false,
            reference: true,
            outputs: "[[outputs]]\ntype = \"plot\"\npath = \"run.svg\"\nellipse_every = 4\n\n[[outputs]]\ntype = \"plot\"\npath = \"run.png\"\nellipse_every = 4\nwidth = 800\nheight = 700\ntitle = \"fixed poses vs reference\"\n",
        },
    )
    .unwrap();
    let svg = std::fs::read_to_string(dir.path("run.svg")).unwrap();
    assert!(svg.trim_start().starts_with("<svg"), "{}", &svg[..80]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.len() > 10_000, "{}", svg.len());
    assert!(svg.contains("x [m]"), "axis labels are drawn as text");
    let png = std::fs::read(dir.path("run.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 10_000, "{}", png.len());
    assert_eq!(outcome.reports[0].metrics["ellipses"], N.div_ceil(4));
    assert_eq!(outcome.reports[1].metrics["format"], "png");
    if let Some(keep) = std::env::var_os("ESTIMATE_PLOT_PREVIEW") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        std::fs::copy(dir.path("run.png"), keep.join("run.png")).unwrap();
        std::fs::copy(dir.path("run.svg"), keep.join("run.svg")).unwrap();
    }
}

#[test]
fn plot_without_reference_or_covariances() {
    let dir = TempDir::new("plot-plain");
    let outcome = run(
        &dir,
        &Setup {
            sigmas: false,
            spatial: true,
            reference: false,
            outputs: "[[outputs]]\ntype = \"plot\"\npath = \"run.png\"\nwidth = 400\nheight = 300\n",
        },
    )
    .unwrap();
    let png = std::fs::read(dir.path("run.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 2_000);
    assert_eq!(outcome.reports[0].metrics["ellipses"], 0);
}

#[test]
fn plot_rejects_other_extensions_and_sizes() {
    let ctx = BuildContext::for_file("dir/pipeline.toml").section("outputs[0]");
    let parse = |text: &str| -> Box<dyn OutputConfig> {
        let v: Value = toml::from_str(text).unwrap();
        serde_json::from_value(v).unwrap()
    };
    let err = parse("type = \"plot\"\npath = \"a.jpg\"")
        .build(&ctx)
        .err()
        .unwrap();
    assert!(err.to_string().contains("outputs[0].path"), "{err}");
    let err = parse("type = \"plot\"\npath = \"a.svg\"\nwidth = 10")
        .build(&ctx)
        .err()
        .unwrap();
    assert!(err.to_string().contains("outputs[0].width"), "{err}");
    assert!(
        parse("type = \"plot\"\npath = \"A.SVG\"")
            .build(&ctx)
            .is_ok()
    );
}

// ---------------------------------------------------------------------------------------------
// Failures keep what was there
// ---------------------------------------------------------------------------------------------

#[test]
fn a_failing_output_errors_and_keeps_the_existing_file() {
    for (ty, name) in [
        ("tum", "out.tum"),
        ("csv", "out.csv"),
        ("metrics_json", "out.json"),
        ("plot", "out.svg"),
    ] {
        let dir = TempDir::new(&format!("fail-{ty}"));
        let target = dir.path(name);
        std::fs::write(&target, "previous content").unwrap();
        // Block the temporary sibling `.name.tmp-<pid>` with a directory, so creating it fails
        // (works even as root, unlike a read-only directory).
        let blocker = dir.path(&format!(".{name}.tmp-{}", std::process::id()));
        std::fs::create_dir_all(blocker.join("x")).unwrap();
        let outputs = format!("[[outputs]]\ntype = \"{ty}\"\npath = \"{name}\"\n");
        let err = run(
            &dir,
            &Setup {
                sigmas: true,
                spatial: false,
                reference: false,
                outputs: &outputs,
            },
        )
        .err()
        .unwrap_or_else(|| panic!("{ty}: expected an error"));
        assert!(err.to_string().contains(name), "{ty}: {err}");
        assert_eq!(
            std::fs::read_to_string(&target).unwrap(),
            "previous content",
            "{ty}"
        );

        // A missing directory: an error, nothing created.
        let outputs = format!("[[outputs]]\ntype = \"{ty}\"\npath = \"no/such/dir/{name}\"\n");
        assert!(
            run(
                &dir,
                &Setup {
                    sigmas: true,
                    spatial: false,
                    reference: false,
                    outputs: &outputs,
                },
            )
            .is_err(),
            "{ty}"
        );
        assert!(!dir.path("no").exists());
    }
}

#[test]
fn a_missing_reference_is_an_input_error() {
    let dir = TempDir::new("noref");
    let err = run(
        &dir,
        &Setup {
            sigmas: false,
            spatial: false,
            reference: true,
            outputs: "[[outputs]]\ntype = \"metrics_json\"\npath = \"m.json\"\n",
        },
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("gt.tum"), "{err}");
    assert_eq!(err.exit_code(), 2, "{err}");
    assert!(!dir.path("m.json").exists());
}

// ---------------------------------------------------------------------------------------------
// Extraction
// ---------------------------------------------------------------------------------------------

#[test]
fn extraction_skips_non_poses_and_drops_partial_covariances() {
    let mut result = RunResult::default();
    let k0 = result.timeline.state_at(0.0).unwrap();
    let k1 = result.timeline.state_at(1.0).unwrap();
    let k2 = result.timeline.state_at(2.0).unwrap();
    let _k3 = result.timeline.state_at(3.0).unwrap(); // no value
    let v = &mut result.estimate.values;
    v.insert(k0, SE2::new(0.0, 0.0, 0.0));
    v.insert(k1, R2::new(Vector2::new(1.0, 2.0)));
    v.insert(k2, SE3::identity());
    result
        .estimate
        .covariances
        .insert(k0, DMatrix::identity(3, 3));
    let e = extract_trajectory(&result).unwrap();
    assert_eq!(e.trajectory.stamps, [0.0, 2.0]);
    assert!(!e.planar);
    assert_eq!(e.skipped.len(), 2);
    assert_eq!(e.skipped[0].key, k1);
    assert!(
        e.skipped[0].reason.contains("Rn"),
        "{}",
        e.skipped[0].reason
    );
    assert!(e.trajectory.covariances.is_none());
    assert_eq!(e.covariance_warnings.len(), 1);
    assert_eq!(e.warnings().len(), 3);
    assert_eq!(e.summary()["skipped"], 2);

    // Wrong-size covariances are dropped too.
    result
        .estimate
        .covariances
        .insert(k2, DMatrix::identity(3, 3));
    let e = extract_trajectory(&result).unwrap();
    assert!(e.trajectory.covariances.is_none());
    assert!(
        e.covariance_warnings[0].contains("6×6"),
        "{:?}",
        e.covariance_warnings
    );

    result
        .estimate
        .covariances
        .insert(k2, DMatrix::identity(6, 6));
    let e = extract_trajectory(&result).unwrap();
    assert_eq!(e.trajectory.covariances.as_ref().unwrap().len(), 2);
    // The planar covariance sits at (ρx, ρy, φz).
    let c0 = e.trajectory.covariances.as_ref().unwrap()[0];
    assert_eq!(
        (c0[(0, 0)], c0[(1, 1)], c0[(5, 5)], c0[(2, 2)]),
        (1.0, 1.0, 1.0, 0.0)
    );
}

#[test]
fn extraction_without_poses_is_a_typed_error() {
    let mut result = RunResult::default();
    let k = result.timeline.state_at(0.0).unwrap();
    result
        .estimate
        .values
        .insert(k, R2::new(Vector2::new(1.0, 2.0)));
    let err = extract_trajectory(&result).unwrap_err();
    assert!(
        matches!(&err, ExtractError::NoPoses { states: 1, skipped } if skipped.len() == 1),
        "{err}"
    );
    assert!(extract_trajectory(&RunResult::default()).is_err());
}

#[test]
fn reference_reads_tum_and_kitti() {
    let dir = TempDir::new("ref");
    let truth = Trajectory::from_se2(&stamps(), &reference_poses(), None).unwrap();
    truth.write_tum(dir.path("gt.tum")).unwrap();
    truth
        .write_kitti(dir.path("gt.kitti"), Some(&dir.path("gt.kitti.times")))
        .unwrap();
    let mut result = RunResult::default();
    assert!(reference_trajectory(&result).unwrap().is_none());
    for (file, format) in [
        ("gt.tum", ReferenceFormat::Tum),
        ("gt.kitti", ReferenceFormat::Kitti),
    ] {
        result.reference = Some(ReferenceConfig {
            path: dir.path(file),
            format,
        });
        let read = reference_trajectory(&result).unwrap().unwrap();
        assert_poses_close(&read, &truth, 1e-6);
    }
    result.reference = Some(ReferenceConfig {
        path: dir.path("missing.tum"),
        format: ReferenceFormat::Tum,
    });
    let err = reference_trajectory(&result).unwrap_err();
    assert!(err.to_string().contains("missing.tum"), "{err}");
}

// ---------------------------------------------------------------------------------------------
// Registry
// ---------------------------------------------------------------------------------------------

#[test]
fn every_builtin_output_is_registered_and_its_example_builds() {
    let ctx = BuildContext::for_file("runs/pipeline.toml");
    for name in ["tum", "csv", "metrics_json", "plot"] {
        let info = find(Role::Output, name).unwrap_or_else(|| panic!("{name} not registered"));
        assert_eq!(
            info.example.as_object().unwrap().keys().next().unwrap(),
            "type"
        );
        assert!(info.module.contains("outputs"), "{}", info.module);
        let text = toml::to_string(&info.example).unwrap();
        let value: Value = toml::from_str(&text).unwrap();
        let config: Box<dyn OutputConfig> = serde_json::from_value(value).unwrap();
        config.build(&ctx).unwrap();
        // Unknown keys are refused.
        let mut bad = info.example.clone();
        bad["pathh"] = "x".into();
        assert!(serde_json::from_value::<Box<dyn OutputConfig>>(bad).is_err());
    }
    assert!(
        estimate_core::plugins()
            .iter()
            .filter(|p| p.role == Role::Output)
            .count()
            >= 4
    );
}
