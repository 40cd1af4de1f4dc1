//! The `graph` estimator and the `g2o` output through the plugin traits: same cost as
//! `levenberg_marquardt` on the same graph, same covariances as `Marginals`, and a g2o file
//! that reads back to the optimised vertices.

use std::collections::BTreeSet;

use estimate_core::{
    BetweenResidual, BinaryFactor, BuildContext, EstimatorConfig, Factor, Gaussian, Key,
    OutputConfig, PriorResidual, Role, RunResult, SensorOutput, Timeline, UnaryFactor, Values,
};
use estimate_graph::{
    BetweenSE2, FactorGraph, GraphEstimatorConfig, LmParams, Marginals, POSE_GRAPH_ARTIFACT, io,
    levenberg_marquardt,
};
use estimate_manifold::{LieGroup, SE2, SO2};
use nalgebra::{DMatrix, Vector2, Vector3};

fn pose(x: f64, y: f64, theta: f64) -> SE2 {
    SE2::from_parts(SO2::from_angle(theta), Vector2::new(x, y))
}

fn information() -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![100.0, 80.0, 400.0]))
}

/// A square of 5 poses, odometry (mixing `BetweenSE2` and the generic `BinaryFactor`), two loop
/// closures with slightly inconsistent measurements, noisy initial guesses.
struct Problem {
    timeline: Timeline,
    keys: Vec<Key>,
    initial: Vec<SE2>,
}

fn problem() -> Problem {
    let mut timeline = Timeline::new();
    let keys: Vec<Key> = (0..5)
        .map(|i| timeline.state_at(f64::from(i)).expect("increasing stamps"))
        .collect();
    let initial = vec![
        pose(0.0, 0.0, 0.0),
        pose(1.1, 0.1, 1.5),
        pose(1.0, 1.2, 3.1),
        pose(-0.1, 0.9, -1.6),
        pose(0.1, -0.1, 0.05),
    ];
    Problem {
        timeline,
        keys,
        initial,
    }
}

fn factors(keys: &[Key]) -> Vec<Box<dyn Factor>> {
    let step = pose(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    let mut out: Vec<Box<dyn Factor>> = Vec::new();
    for i in 0..4 {
        if i % 2 == 0 {
            out.push(Box::new(
                BetweenSE2::new(keys[i], keys[i + 1], step, &information()).expect("noise"),
            ));
        } else {
            let noise = Gaussian::from_information(&information()).expect("noise");
            out.push(Box::new(
                BinaryFactor::<BetweenResidual<SE2, 3>, 3, 3, 3>::new(
                    BetweenResidual::new(step),
                    keys[i],
                    keys[i + 1],
                    Box::new(noise),
                )
                .expect("factor"),
            ));
        }
    }
    out.push(Box::new(
        BetweenSE2::new(keys[4], keys[0], pose(0.02, -0.01, 0.01), &information()).expect("noise"),
    ));
    out.push(Box::new(
        BetweenSE2::new(keys[0], keys[2], pose(1.05, 0.97, 3.13), &information()).expect("noise"),
    ));
    out
}

/// A prior on the last pose: not a between factor, so the g2o output skips it.
fn prior(key: Key) -> Box<dyn Factor> {
    let noise = Gaussian::from_information(&information()).expect("noise");
    Box::new(
        UnaryFactor::<PriorResidual<SE2, 3>, 3, 3>::new(
            PriorResidual::new(pose(0.0, 0.0, 0.0)),
            key,
            Box::new(noise),
        )
        .expect("factor"),
    )
}

fn reference_graph(p: &Problem) -> FactorGraph {
    let mut graph = FactorGraph::new();
    graph.factors = factors(&p.keys);
    graph.factors.push(prior(p.keys[4]));
    for (k, x) in p.keys.iter().zip(&p.initial) {
        graph.values.insert(*k, *x);
    }
    graph.fixed = BTreeSet::from([p.keys[0]]);
    graph
}

fn se2(values: &Values, k: Key) -> SE2 {
    *values.get::<SE2, 3>(k).expect("an SE2 pose")
}

#[test]
fn graph_estimator_matches_lm_marginals_and_writes_g2o() {
    let p = problem();
    let dir = std::env::temp_dir().join(format!("estimate-graph-estimator-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let ctx = BuildContext::for_file(dir.join("pipeline.toml"));

    let config = GraphEstimatorConfig::default();
    let mut estimator = config.build(&ctx).expect("builds");
    // first the odometry with the initial guesses, as sensors would, then the rest
    let mut all = factors(&p.keys);
    let rest = all.split_off(4);
    for (n, f) in all.into_iter().enumerate() {
        let mut out = SensorOutput::new();
        out.factors.push(f);
        if n == 0 {
            out = out.with_initial(p.keys[0], Box::new(estimate_manifold::Erased(p.initial[0])));
        }
        out = out.with_initial(
            p.keys[n + 1],
            Box::new(estimate_manifold::Erased(p.initial[n + 1])),
        );
        estimator.add(f64::from(n as u32), out).expect("add");
        assert_eq!(
            se2(estimator.current(), p.keys[n + 1]).log(),
            p.initial[n + 1].log(),
            "current() holds the initial guesses"
        );
    }
    let mut out = SensorOutput::new();
    out.factors.extend(rest);
    out.factors.push(prior(p.keys[4]));
    estimator.add(4.0, out).expect("add");
    let estimate = estimator.finish(&p.timeline).expect("finish");

    let mut reference = reference_graph(&p);
    let report = levenberg_marquardt(&mut reference, &LmParams::default()).expect("lm");
    let metric = |name: &str| estimate.metrics[name].clone();
    assert!((metric("final_cost").as_f64().expect("number") - report.final_cost).abs() < 1e-9);
    assert!((metric("initial_cost").as_f64().expect("number") - report.initial_cost).abs() < 1e-9);
    assert_eq!(metric("iterations"), serde_json::json!(report.iterations));
    assert_eq!(metric("converged"), serde_json::json!(true));
    assert_eq!(metric("solver"), serde_json::json!("lm"));
    assert_eq!(metric("skipped_factors"), serde_json::json!(1));
    assert!(metric("seconds").is_number());

    let marginals = Marginals::compute(&reference, &p.keys).expect("marginals");
    for &k in &p.keys {
        let ours = &estimate.covariances[&k];
        let theirs = marginals.covariance(k).expect("a block");
        assert!((ours - &theirs).abs().max() < 1e-12, "covariance of {k}");
        let d = se2(&estimate.values, k)
            .between(&se2(&reference.values, k))
            .log();
        assert!(d.norm() < 1e-9, "value of {k}");
    }

    // the g2o output
    let path = dir.join("optimized.g2o");
    let output: Box<dyn OutputConfig> = Box::new(estimate_graph::G2oOutput { path: path.clone() });
    let result = RunResult {
        estimate: estimate.clone(),
        timeline: p.timeline.clone(),
        ..RunResult::default()
    };
    let written = output
        .build(&ctx)
        .expect("builds")
        .write(&result)
        .expect("writes");
    assert_eq!(written.path.as_deref(), Some(path.as_path()));
    assert_eq!(written.metrics["edges"], serde_json::json!(6));
    assert_eq!(written.metrics["skipped_factors"], serde_json::json!(1));
    let file = io::read(&path).expect("re-reads");
    assert_eq!(file.edges.len(), 6);
    assert_eq!(file.vertices.len(), 5);
    for v in &file.vertices {
        let k = p
            .keys
            .iter()
            .copied()
            .find(|k| k.index() == v.id)
            .expect("a state");
        let x = se2(&estimate.values, k);
        let io::FilePose::Se2 {
            x: vx,
            y: vy,
            theta,
        } = v.pose
        else {
            panic!("an SE2 vertex");
        };
        let diff = Vector3::new(
            vx - x.x(),
            vy - x.y(),
            SO2::from_angle(theta - x.theta()).log()[0],
        );
        assert!(diff.norm() < 1e-9, "vertex {}", v.id);
    }
    // the edges carry the measurements: the re-read graph has the same optimum cost
    let mut reread =
        FactorGraph::from_file(&file, estimate_graph::Initialization::Vertices).expect("a graph");
    reread
        .factors
        .push(prior(estimate_graph::pose_key(p.keys[4].index())));
    let cost = reread.cost().expect("cost");
    assert!(
        (cost - report.final_cost).abs() < 1e-9,
        "{cost} vs {}",
        report.final_cost
    );

    // without a pose graph the output says who provides one
    let mut bare = result.clone();
    bare.estimate.artifacts.remove(POSE_GRAPH_ARTIFACT);
    let err = output
        .build(&ctx)
        .expect("builds")
        .write(&bare)
        .expect_err("no graph");
    assert!(err.to_string().contains("graph"), "{err}");
    assert!(err.is_input_error());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Loop closures weighted by a decision outside the factor (`gnc::WeightedFactor`, as the
/// `laser_slam` sensor emits them): a rejected one (weight 0) is left out of the g2o file, a
/// down-weighted one keeps its measurement with the information scaled by its weight.
#[test]
fn the_g2o_output_leaves_rejected_closures_out_and_scales_weighted_ones() {
    use estimate_graph::gnc::{SharedWeight, WeightedFactor};
    use std::sync::Arc;
    let p = problem();
    let dir = std::env::temp_dir().join(format!("estimate-graph-weighted-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let ctx = BuildContext::for_file(dir.join("pipeline.toml"));
    let mut estimator = GraphEstimatorConfig::default().build(&ctx).expect("builds");
    let mut all = factors(&p.keys);
    let closures = all.split_off(4);
    let mut out = SensorOutput::new();
    for (k, x) in p.keys.iter().zip(&p.initial) {
        out = out.with_initial(*k, Box::new(estimate_manifold::Erased(*x)));
    }
    out.factors.extend(all);
    let (rejected, halved) = (SharedWeight::new(1.0), SharedWeight::new(1.0));
    for (f, w) in closures.into_iter().zip([&rejected, &halved]) {
        out.factors
            .push(Box::new(WeightedFactor::new(Arc::from(f), w.clone())));
    }
    // decided after the factors were emitted, as the sensor's re-optimisations do
    rejected.set(0.0);
    halved.set(0.5);
    estimator.add(0.0, out).expect("add");
    let estimate = estimator.finish(&p.timeline).expect("finish");
    let path = dir.join("weighted.g2o");
    let output: Box<dyn OutputConfig> = Box::new(estimate_graph::G2oOutput { path: path.clone() });
    let result = RunResult {
        estimate,
        timeline: p.timeline.clone(),
        ..RunResult::default()
    };
    output
        .build(&ctx)
        .expect("builds")
        .write(&result)
        .expect("writes");
    let file = io::read(&path).expect("re-reads");
    assert_eq!(
        file.edges.len(),
        5,
        "four odometry edges and the halved closure"
    );
    let (from, to) = (p.keys[4].index(), p.keys[0].index());
    assert!(
        !file.edges.iter().any(|e| e.from == from && e.to == to),
        "the rejected closure is left out"
    );
    let (from, to) = (p.keys[0].index(), p.keys[2].index());
    let halved_edge = file
        .edges
        .iter()
        .find(|e| e.from == from && e.to == to)
        .expect("the halved closure");
    assert!((&halved_edge.information - information() * 0.5).abs().max() < 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_initial_guess_is_named() {
    let p = problem();
    let ctx = BuildContext::for_file("pipeline.toml");
    let mut estimator = GraphEstimatorConfig::default().build(&ctx).expect("builds");
    let mut out = SensorOutput::new();
    out.factors = factors(&p.keys);
    out = out.with_initial(p.keys[0], Box::new(estimate_manifold::Erased(p.initial[0])));
    estimator.add(0.0, out).expect("add");
    let err = estimator.finish(&p.timeline).expect_err("no guesses");
    assert!(err.to_string().contains(&p.keys[1].to_string()), "{err}");
}

#[test]
fn examples_parse_and_build() {
    let names: Vec<(Role, &str)> = estimate_core::plugins()
        .iter()
        .map(|i| (i.role, i.name.as_str()))
        .collect();
    assert!(names.contains(&(Role::Estimator, "graph")), "{names:?}");
    assert!(names.contains(&(Role::Output, "g2o")), "{names:?}");
    let ctx = BuildContext::for_file("pipeline.toml");
    let info = estimate_core::find(Role::Estimator, "graph").expect("registered");
    let first = info
        .example
        .as_object()
        .and_then(|o| o.keys().next().cloned());
    assert_eq!(first.as_deref(), Some("type"));
    let config: Box<dyn EstimatorConfig> =
        serde_json::from_value(info.example.clone()).expect("parses");
    config.build(&ctx).expect("builds");
    let info = estimate_core::find(Role::Output, "g2o").expect("registered");
    let config: Box<dyn OutputConfig> =
        serde_json::from_value(info.example.clone()).expect("parses");
    config.build(&ctx).expect("builds");
    // gn and an unknown field
    let gn: Box<dyn EstimatorConfig> = serde_json::from_value(serde_json::json!({
        "type": "graph", "solver": "gn", "covariances": false,
        "robust": { "kind": "huber", "param": 1.345 }
    }))
    .expect("parses");
    gn.build(&ctx).expect("builds");
    let bad = serde_json::from_value::<Box<dyn EstimatorConfig>>(
        serde_json::json!({ "type": "graph", "solvr": "lm" }),
    );
    assert!(bad.is_err());
}
