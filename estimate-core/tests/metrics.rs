//! Metrics against evo's golden values (`tests/data/evo/expected.json`, made by
//! `tests/data/evo/make_golden.py` with evo 1.38.1) and hand-made checks.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate_core::metrics::{
    self, Alignment, Delta, EvalOptions, NeesDof, align, associate, evaluate, evaluate_detailed,
    nees, nees_bounds, umeyama, umeyama_planar,
};
use estimate_core::{MetricsError, Trajectory};
use estimate_manifold::{LieGroup, SE2, SE3, SO3};
use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3, Vector6};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

/// The agreement demanded with evo: 1e-9 relative.
const TOL: f64 = 1e-9;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/evo")
}

fn expected() -> Value {
    let text = std::fs::read_to_string(data_dir().join("expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

fn fvec(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

/// Relative deviation, with the denominator floored at `floor` (for entries that are ~0).
fn rel(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / b.abs().max(floor)
}

/// Tracks the worst deviation per metric and asserts it stays under [`TOL`].
#[derive(Default)]
struct Deviations(std::collections::BTreeMap<String, f64>);

impl Deviations {
    fn check(&mut self, metric: &str, context: &str, ours: f64, evo: f64, floor: f64) {
        let d = rel(ours, evo, floor);
        assert!(
            d <= TOL,
            "{context} {metric}: ours {ours:e} vs evo {evo:e} (relative deviation {d:e})"
        );
        let e = self.0.entry(metric.to_string()).or_insert(0.0);
        *e = e.max(d);
    }

    fn check_all(&mut self, metric: &str, context: &str, ours: &[f64], evo: &[f64], floor: f64) {
        assert_eq!(ours.len(), evo.len(), "{context} {metric}: lengths");
        for (a, b) in ours.iter().zip(evo) {
            self.check(metric, context, *a, *b, floor);
        }
    }

    fn check_stats(&mut self, prefix: &str, context: &str, s: &metrics::Statistics, evo: &Value) {
        for (name, ours) in [
            ("rmse", s.rmse),
            ("mean", s.mean),
            ("median", s.median),
            ("std", s.std),
            ("min", s.min),
            ("max", s.max),
            ("sse", s.sse),
        ] {
            self.check(
                &format!("{prefix}.{name}"),
                context,
                ours,
                f(&evo[name]),
                0.0,
            );
        }
    }
}

fn load_pair(p: &Value) -> (Trajectory, Trajectory) {
    let dir = data_dir();
    let r = Trajectory::read_tum(dir.join(p["ref_file"].as_str().unwrap())).unwrap();
    let e = Trajectory::read_tum(dir.join(p["est_file"].as_str().unwrap())).unwrap();
    (r, e)
}

#[test]
fn golden_against_evo() {
    let exp = expected();
    assert_eq!(exp["evo_version"].as_str().unwrap(), "v1.38.1");
    let max_diff = f(&exp["max_diff"]);
    let mut dev = Deviations::default();
    for (name, p) in exp["pairs"].as_object().unwrap() {
        let (r, e) = load_pair(p);
        assert_eq!(r.len() as u64, p["ref_poses"].as_u64().unwrap());
        assert_eq!(e.len() as u64, p["est_poses"].as_u64().unwrap());

        // Association: the same pairs, in the same order, duplicates included.
        let assoc = associate(&r.stamps, &e.stamps, max_diff, 0.0).unwrap();
        assert_eq!(
            assoc.len() as u64,
            p["poses_matched"].as_u64().unwrap(),
            "{name}"
        );
        let rs: Vec<f64> = assoc.reference.iter().map(|&i| r.stamps[i]).collect();
        let es: Vec<f64> = assoc.estimate.iter().map(|&i| e.stamps[i]).collect();
        assert_eq!(
            rs,
            fvec(&p["matched_ref_stamps"]),
            "{name}: reference stamps"
        );
        assert_eq!(
            es,
            fvec(&p["matched_est_stamps"]),
            "{name}: estimate stamps"
        );

        for (mode_name, a) in p["alignments"].as_object().unwrap() {
            let mode: Alignment = mode_name.parse().unwrap();
            let ctx = format!("{name}/{mode_name}");
            let opts = EvalOptions {
                align: mode,
                max_time_diff: max_diff,
                ..EvalOptions::default()
            };
            let report = evaluate_detailed(&r, &e, &opts).unwrap();
            if mode != Alignment::None {
                let sim = report.alignment;
                for i in 0..3 {
                    for j in 0..3 {
                        let evo = f(&a["rotation"][i][j]);
                        dev.check("align.rotation", &ctx, sim.rotation[(i, j)], evo, 1.0);
                    }
                    let evo = f(&a["translation"][i]);
                    dev.check("align.translation", &ctx, sim.translation[i], evo, 1.0);
                }
                dev.check("align.scale", &ctx, sim.scale, f(&a["scale"]), 1.0);
            }
            let ape = &a["ape_trans"];
            dev.check_stats("ape", &ctx, &report.ate.stats, ape);
            dev.check_all(
                "ape.errors",
                &ctx,
                &report.ate.errors,
                &fvec(&ape["errors"]),
                0.0,
            );

            for (label, delta) in [
                ("frames_1", Delta::Frames(1)),
                ("frames_5", Delta::Frames(5)),
                ("meters_2", Delta::Meters(2.0)),
            ] {
                let ctx = format!("{ctx}/{label}");
                let g = &a["rpe"][label];
                let rpe = metrics::rpe(&report.reference, &report.aligned_estimate, delta).unwrap();
                let ids: Vec<u64> = rpe.pairs.iter().map(|&(_, j)| j as u64).collect();
                let evo_ids: Vec<u64> = g["delta_ids"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap())
                    .collect();
                assert_eq!(ids, evo_ids, "{ctx}: RPE pair ids");
                dev.check_stats("rpe_trans", &ctx, &rpe.trans, &g["trans"]);
                dev.check_stats("rpe_rot_deg", &ctx, &rpe.rot_deg, &g["rot_deg"]);
                let ev = fvec(&g["trans"]["errors"]);
                dev.check_all("rpe_trans.errors", &ctx, &rpe.trans_errors, &ev, 0.0);
                let ev = fvec(&g["rot_deg"]["errors"]);
                dev.check_all("rpe_rot_deg.errors", &ctx, &rpe.rot_errors_deg, &ev, 0.0);
            }

            // The public summary carries the same numbers.
            let s = evaluate(&r, &e, &opts).unwrap();
            assert_eq!(s.ate_rmse, report.ate.stats.rmse);
            assert_eq!(s.poses_matched as u64, p["poses_matched"].as_u64().unwrap());
            dev.check(
                "summary.rpe_rot_rmse_deg",
                &ctx,
                s.rpe_rot_rmse_deg,
                f(&a["rpe"]["frames_1"]["rot_deg"]["rmse"]),
                0.0,
            );
        }
    }
    eprintln!("max relative deviation from evo per metric:");
    for (k, v) in &dev.0 {
        eprintln!("  {k:28} {v:.3e}");
    }
}

/// Our SE(2) alignment is not evo's, but on exactly planar data it must equal evo's SE(3) result.
#[test]
fn se2_alignment_matches_evo_se3_on_planar_pair() {
    let exp = expected();
    let p = &exp["pairs"]["planar"];
    let (r, e) = load_pair(p);
    assert!(
        r.positions()
            .iter()
            .chain(&e.positions())
            .all(|v| v.z == 0.0)
    );
    let a = &p["alignments"]["se3"];
    let opts = EvalOptions {
        align: Alignment::Se2,
        ..EvalOptions::default()
    };
    let report = evaluate_detailed(&r, &e, &opts).unwrap();
    for i in 0..3 {
        for j in 0..3 {
            let d = (report.alignment.rotation[(i, j)] - f(&a["rotation"][i][j])).abs();
            assert!(d < 1e-12, "rotation ({i},{j}) off by {d:e}");
        }
        assert!((report.alignment.translation[i] - f(&a["translation"][i])).abs() < 1e-12);
    }
    let evo_rmse = f(&a["ape_trans"]["rmse"]);
    assert!(rel(report.ate.stats.rmse, evo_rmse, 0.0) < TOL);
}

// ------------------------------------------------------------------------------------------------
// Hand-made checks
// ------------------------------------------------------------------------------------------------

fn helix(n: usize, dt: f64) -> Trajectory {
    let mut t = Trajectory::new();
    for k in 0..n {
        let s = k as f64 * dt;
        let q = UnitQuaternion::from_euler_angles(0.1 * s.sin(), 0.05 * s.cos(), 0.3 * s);
        let p = Vector3::new(3.0 * (0.3 * s).cos(), 3.0 * (0.3 * s).sin(), 0.2 * s);
        t.push(s, SE3::from_parts(SO3::from_quaternion(q), p))
            .unwrap();
    }
    t
}

fn transformed(t: &Trajectory, sim: &metrics::Similarity) -> Trajectory {
    Trajectory {
        stamps: t.stamps.clone(),
        poses: t.poses.iter().map(|p| align::apply(sim, p)).collect(),
        covariances: None,
    }
}

#[test]
fn trajectory_against_itself_is_all_zero() {
    let t = helix(50, 0.1);
    for align in [
        Alignment::None,
        Alignment::Se2,
        Alignment::Se3,
        Alignment::Sim3,
    ] {
        let opts = EvalOptions {
            align,
            ..EvalOptions::default()
        };
        let s = evaluate(&t, &t, &opts).unwrap();
        assert_eq!(s.poses_matched, 50);
        assert!(s.ate_rmse < 1e-12 && s.ate_max < 1e-12, "{align:?}: {s:?}");
        assert!(
            s.rpe_trans_rmse < 1e-12 && s.rpe_rot_rmse_deg < 1e-6,
            "{align:?}: {s:?}"
        );
        assert!(s.final_trans_error < 1e-12);
    }
}

#[test]
fn pure_translation_offset() {
    let r = helix(40, 0.1);
    let shift = metrics::Similarity {
        translation: Vector3::new(1.0, 2.0, 2.0),
        ..metrics::Similarity::identity()
    };
    let e = transformed(&r, &shift);
    let none = EvalOptions {
        align: Alignment::None,
        ..EvalOptions::default()
    };
    let s = evaluate(&r, &e, &none).unwrap();
    assert!((s.ate_rmse - 3.0).abs() < 1e-12);
    assert!((s.ate_mean - 3.0).abs() < 1e-12 && (s.ate_max - 3.0).abs() < 1e-12);
    assert!(
        s.rpe_trans_rmse < 1e-12,
        "RPE is invariant to a global offset"
    );
    let s = evaluate(&r, &e, &EvalOptions::default()).unwrap();
    assert!(s.ate_rmse < 1e-12, "{s:?}");
}

#[test]
fn umeyama_recovers_a_known_rotation_and_scale() {
    let r = helix(60, 0.1);
    let rot = UnitQuaternion::from_euler_angles(0.4, -0.7, 2.1);
    let sim = metrics::Similarity {
        rotation: *rot.to_rotation_matrix().matrix(),
        translation: Vector3::new(-3.0, 0.5, 10.0),
        scale: 1.0,
    };
    let x = r.positions();
    let y: Vec<_> = x.iter().map(|p| sim.transform_point(p)).collect();
    let found = umeyama(&x, &y, false).unwrap();
    assert!((found.rotation - sim.rotation).abs().max() < 1e-12);
    assert!((found.translation - sim.translation).abs().max() < 1e-12);
    assert_eq!(found.scale, 1.0);

    let sim3 = metrics::Similarity { scale: 1.3, ..sim };
    let y: Vec<_> = x.iter().map(|p| sim3.transform_point(p)).collect();
    let found = umeyama(&x, &y, true).unwrap();
    assert!((found.scale - 1.3).abs() < 1e-12, "{}", found.scale);
    assert!((found.rotation - sim.rotation).abs().max() < 1e-12);
    assert!((found.translation - sim.translation).abs().max() < 1e-11);
    // And through evaluate: sim3 removes everything, se3 cannot.
    let e = transformed(&r, &sim3);
    let opt = |align| EvalOptions {
        align,
        ..EvalOptions::default()
    };
    assert!(evaluate(&e, &r, &opt(Alignment::Sim3)).unwrap().ate_rmse < 1e-11);
    assert!(evaluate(&e, &r, &opt(Alignment::Se3)).unwrap().ate_rmse > 0.1);
}

#[test]
fn umeyama_rejects_degenerate_input() {
    let x: Vec<_> = (0..10).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
    assert!(matches!(
        umeyama(&x, &x, false),
        Err(MetricsError::AlignmentDegenerate { .. })
    ));
    assert!(umeyama(&x[..3], &x, false).is_err());
    assert!(umeyama(&[], &[], false).is_err());
}

#[test]
fn se2_alignment_is_planar() {
    // Planar reference; estimate = rotation by 0.7 rad about z + (x, y) shift, z left alone.
    let stamps: Vec<f64> = (0..30).map(|k| k as f64 * 0.1).collect();
    let poses: Vec<SE2> = stamps
        .iter()
        .map(|&t| SE2::new(2.0 * t.cos(), t.sin() * t, 0.3 * t))
        .collect();
    let r = Trajectory::from_se2(&stamps, &poses, None).unwrap();
    let (s, c) = 0.7_f64.sin_cos();
    let sim = metrics::Similarity {
        rotation: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        translation: Vector3::new(4.0, -1.0, 0.0),
        scale: 1.0,
    };
    let e = transformed(&r, &sim);
    let found = umeyama_planar(&e.positions(), &r.positions(), false).unwrap();
    assert!((found.rotation - sim.rotation.transpose()).abs().max() < 1e-12);
    assert_eq!(found.translation.z, 0.0);
    let opts = EvalOptions {
        align: Alignment::Se2,
        ..EvalOptions::default()
    };
    let out = evaluate(&r, &e, &opts).unwrap();
    assert!(
        out.ate_rmse < 1e-12 && out.final_rot_error_deg < 1e-9,
        "{out:?}"
    );
    // A z offset is not removed by SE(2) alignment (but is by SE(3)).
    let lifted = transformed(
        &r,
        &metrics::Similarity {
            translation: Vector3::new(0.0, 0.0, 0.5),
            ..metrics::Similarity::identity()
        },
    );
    assert!((evaluate(&r, &lifted, &opts).unwrap().ate_rmse - 0.5).abs() < 1e-12);
}

#[test]
fn rpe_by_distance_selects_like_evo() {
    // Poses 0.6 m apart on a line: with delta 1 m the ids are 0, 2, 4, ... (0.6 < 1 <= 1.2).
    let mut t = Trajectory::new();
    for k in 0..11 {
        let p = SE3::from_parts(SO3::identity(), Vector3::new(0.6 * k as f64, 0.0, 0.0));
        t.push(k as f64, p).unwrap();
    }
    let pairs = metrics::id_pairs(&t.poses, Delta::Meters(1.0)).unwrap();
    assert_eq!(pairs, vec![(0, 2), (2, 4), (4, 6), (6, 8), (8, 10)]);
    let pairs = metrics::id_pairs(&t.poses, Delta::Frames(3)).unwrap();
    assert_eq!(pairs, vec![(0, 3), (3, 6), (6, 9)]);
    assert!(matches!(
        metrics::id_pairs(&t.poses, Delta::Meters(100.0)),
        Err(MetricsError::NoPairs { .. })
    ));
    assert!(matches!(
        metrics::id_pairs(&t.poses, Delta::Frames(0)),
        Err(MetricsError::InvalidDelta { .. })
    ));
}

#[test]
fn no_matching_stamps_is_a_typed_error() {
    let r = helix(10, 0.1);
    let mut e = r.clone();
    for s in &mut e.stamps {
        *s += 100.0;
    }
    let err = evaluate(&r, &e, &EvalOptions::default()).unwrap_err();
    assert!(matches!(err, MetricsError::NoMatches { max_diff, .. } if max_diff == 0.01));
    // A time offset fixes it.
    let opts = EvalOptions {
        time_offset: -100.0,
        ..EvalOptions::default()
    };
    assert_eq!(evaluate(&r, &e, &opts).unwrap().poses_matched, 10);
}

#[test]
fn options_and_summary_serde() {
    let opts: EvalOptions =
        serde_json::from_str(r#"{"align": "sim3", "rpe_delta": {"meters": 2.0}}"#).unwrap();
    assert_eq!(opts.align, Alignment::Sim3);
    assert_eq!(opts.rpe_delta, Delta::Meters(2.0));
    assert_eq!(opts.max_time_diff, 0.01);
    for (name, a) in [
        ("none", Alignment::None),
        ("se2", Alignment::Se2),
        ("se3", Alignment::Se3),
        ("sim3", Alignment::Sim3),
    ] {
        assert_eq!(serde_json::to_string(&a).unwrap(), format!("\"{name}\""));
        assert_eq!(name.parse::<Alignment>().unwrap(), a);
    }
    assert!("se4".parse::<Alignment>().is_err());
    let t = helix(20, 0.1);
    let v = serde_json::to_value(evaluate(&t, &t, &EvalOptions::default()).unwrap()).unwrap();
    for key in [
        "ate_rmse",
        "ate_mean",
        "ate_max",
        "rpe_trans_rmse",
        "rpe_rot_rmse_deg",
        "poses_matched",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["poses_matched"], 20);
}

#[test]
fn final_pose_error_is_the_last_pair() {
    let r = helix(10, 0.1);
    let mut e = r.clone();
    let last = e.poses.len() - 1;
    let bump = SE3::from_parts(
        SO3::from_quaternion(UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1)),
        Vector3::new(0.0, 0.3, 0.4),
    );
    e.poses[last] = bump.compose(&e.poses[last]);
    let d = metrics::final_pose_error(&r, &e).unwrap();
    let expected_t = (e.poses[last].translation() - r.poses[last].translation()).norm();
    assert!((d.translation - expected_t).abs() < 1e-12);
    assert!(
        (d.rotation_deg - 0.1_f64.to_degrees()).abs() < 1e-9,
        "{d:?}"
    );
}

// ------------------------------------------------------------------------------------------------
// NEES
// ------------------------------------------------------------------------------------------------

#[test]
fn nees_bounds_match_chi2_tables() {
    // N = 1, d = 10: the bounds are the χ²₁₀ quantiles themselves.
    let (lo, hi) = nees_bounds(1, 10);
    assert!((hi - 20.483).abs() < 5e-4, "{hi}");
    assert!((lo - 3.247).abs() < 5e-4, "{lo}");
    // N = 100 poses of 1 dof: χ²₁₀₀(0.025)/100 = 0.74222, χ²₁₀₀(0.975)/100 = 1.29561.
    let (lo, hi) = nees_bounds(100, 1);
    assert!((lo - 0.742_22).abs() < 5e-6 && (hi - 1.295_61).abs() < 5e-6);
}

#[test]
fn nees_single_pose_is_the_quadratic_form() {
    let est = SE3::from_parts(SO3::identity(), Vector3::new(1.0, 2.0, 3.0));
    let xi = Vector6::new(0.1, -0.2, 0.3, 0.01, 0.02, -0.03);
    let truth = est.compose(&SE3::exp(&xi));
    let p = Matrix6::from_diagonal(&Vector6::new(0.01, 0.04, 0.09, 1e-4, 4e-4, 9e-4));
    let full = metrics::nees::nees_single(&truth, &est, &p, NeesDof::Full, 0).unwrap();
    let expected: f64 = (0..6).map(|i| xi[i] * xi[i] / p[(i, i)]).sum();
    assert!((full - expected).abs() < 1e-10, "{full} vs {expected}");
    let pos = metrics::nees::nees_single(&truth, &est, &p, NeesDof::Position, 0).unwrap();
    assert!((pos - 3.0).abs() < 1e-10);
    let planar = metrics::nees::nees_single(&truth, &est, &p, NeesDof::Planar, 0).unwrap();
    assert!((planar - 3.0).abs() < 1e-10);
    assert!(matches!(
        metrics::nees::nees_single(&truth, &est, &Matrix6::zeros(), NeesDof::Full, 7),
        Err(MetricsError::SingularCovariance { index: 7 })
    ));
}

/// Monte Carlo: an estimate whose errors are drawn from its claimed covariance is consistent.
#[test]
fn nees_monte_carlo_consistent_and_overconfident() {
    let mut rng = SmallRng::seed_from_u64(7);
    let reference = helix(400, 0.1);
    let a = Matrix6::from_fn(|i, j| {
        if i >= j {
            0.02 * (1.0 + (i + 2 * j) as f64 * 0.1)
        } else {
            0.0
        }
    });
    let cov = a * a.transpose() + Matrix6::identity() * 1e-4;
    let l = cov.cholesky().unwrap().l();
    let mut est = Trajectory::new();
    for (t, p) in reference.stamps.iter().zip(&reference.poses) {
        let z = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
        // truth = est ⊕ ξ, ξ ~ N(0, P)  ⇒  est = truth · Exp(ξ)⁻¹
        let xi = l * z;
        est.push_with_covariance(*t, p.compose(&SE3::exp(&xi).inverse()), cov)
            .unwrap();
    }
    let n = nees(&reference, &est, NeesDof::Full, 0.01).unwrap();
    assert_eq!(n.per_pose.len(), 400);
    assert!(n.consistent, "mean {} not in {:?}", n.mean, n.bounds);
    let n3 = nees(&reference, &est, NeesDof::Position, 0.01).unwrap();
    assert!(n3.consistent && n3.dof == 3, "{} {:?}", n3.mean, n3.bounds);
    // Claiming a 4x smaller covariance makes it overconfident: mean NEES ≈ 4 d.
    let mut over = est.clone();
    for c in over.covariances.as_mut().unwrap() {
        *c /= 4.0;
    }
    let n = nees(&reference, &over, NeesDof::Full, 0.01).unwrap();
    assert!(!n.consistent && n.mean > n.bounds.1);
    // No covariances: typed error.
    assert!(matches!(
        nees(&reference, &reference, NeesDof::Full, 0.01),
        Err(MetricsError::MissingCovariances)
    ));
}

#[test]
fn nees_planar_on_embedded_se2() {
    let mut rng = SmallRng::seed_from_u64(11);
    let stamps: Vec<f64> = (0..2000).map(|k| k as f64 * 0.1).collect();
    let truth: Vec<SE2> = stamps
        .iter()
        .map(|&t| SE2::new(t, (0.3 * t).sin(), 0.2 * t))
        .collect();
    let c2 = Matrix3::new(0.04, 0.01, 0.0, 0.01, 0.09, 0.002, 0.0, 0.002, 0.01);
    let l = c2.cholesky().unwrap().l();
    let xis: Vec<Vector3<f64>> = (0..truth.len())
        .map(|_| l * Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng)))
        .collect();
    let est: Vec<SE2> = truth
        .iter()
        .zip(&xis)
        .map(|(x, xi)| x.compose(&SE2::exp(xi).inverse()))
        .collect();
    let covs = vec![c2; est.len()];
    let r = Trajectory::from_se2(&stamps, &truth, None).unwrap();
    let e = Trajectory::from_se2(&stamps, &est, Some(&covs)).unwrap();
    let n = nees(&r, &e, NeesDof::Planar, 0.01).unwrap();
    // Exactly the planar quadratic form of the drawn tangent errors: the embedding is right.
    let c2_inv = c2.try_inverse().unwrap();
    for (eps, xi) in n.per_pose.iter().zip(&xis) {
        let direct = (xi.transpose() * c2_inv * xi)[0];
        assert!(
            (eps - direct).abs() < 1e-9 * direct.max(1.0),
            "{eps} vs {direct}"
        );
    }
    assert!(n.consistent, "mean {} not in {:?}", n.mean, n.bounds);
    // The full 6-dof NEES is undefined on the embedded (singular) covariance.
    assert!(matches!(
        nees(&r, &e, NeesDof::Full, 0.01),
        Err(MetricsError::SingularCovariance { .. })
    ));
}
