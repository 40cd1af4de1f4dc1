//! Diagnosable failures and the gradient stopping rule: non-finite residuals name their factor,
//! LM stops on `‖g‖∞` and on the predicted decrease, and robust kernels are attached from
//! [`OptimizeOptions`].
#![allow(clippy::unwrap_used)]

use estimate_core::{FactorError, Key};
use estimate_graph::{
    BetweenSE2, FactorGraph, LmParams, OptimizeError, OptimizeOptions, RobustScope, Solver,
    TerminationReason, levenberg_marquardt, optimize_file,
};
use estimate_manifold::SE2;
use nalgebra::DMatrix;

fn chain(n: u64, bad: Option<u64>) -> FactorGraph {
    let mut graph = FactorGraph::new();
    let info = DMatrix::identity(3, 3);
    for i in 0..n {
        graph
            .values
            .insert(Key::new('x', i), SE2::new(i as f64, 0.1, 0.0));
    }
    for i in 0..n - 1 {
        let dx = if Some(i) == bad { f64::NAN } else { 1.0 };
        graph.add(
            BetweenSE2::new(
                Key::new('x', i),
                Key::new('x', i + 1),
                SE2::new(dx, 0.0, 0.05),
                &info,
            )
            .unwrap(),
        );
    }
    graph.fixed.insert(Key::new('x', 0));
    graph
}

#[test]
fn a_non_finite_residual_names_its_factor() {
    let mut graph = chain(5, Some(2));
    match levenberg_marquardt(&mut graph, &LmParams::default()) {
        Err(OptimizeError::Factor(FactorError::NonFinite { factor, keys, what })) => {
            assert_eq!(factor, "between_se2");
            assert_eq!(keys, vec![Key::new('x', 2), Key::new('x', 3)]);
            assert_eq!(what, "residual");
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn lm_stops_on_the_gradient_norm() {
    let mut graph = chain(6, None);
    // an inconsistent loop closure, so the minimum has a positive cost
    graph.add(
        BetweenSE2::new(
            Key::new('x', 0),
            Key::new('x', 5),
            SE2::new(4.5, 0.3, 0.1),
            &DMatrix::identity(3, 3),
        )
        .unwrap(),
    );
    let params = LmParams {
        gradient_tolerance: 1e-6,
        relative_cost_tolerance: 0.0,
        step_tolerance: 0.0,
        ..Default::default()
    };
    let r = levenberg_marquardt(&mut graph, &params).unwrap();
    assert!(r.converged);
    match r.termination {
        TerminationReason::GradientNorm {
            measured,
            threshold,
        } => {
            assert!(measured < threshold);
        }
        other => panic!("expected GradientNorm, got {other:?}"),
    }
    let bad = LmParams {
        gradient_tolerance: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        levenberg_marquardt(&mut graph, &bad),
        Err(OptimizeError::Params(_))
    ));
}

#[test]
fn optimize_file_attaches_the_robust_kernel() {
    let path = format!("{}/../data/g2o/intel.g2o", env!("CARGO_MANIFEST_DIR"));
    let options = OptimizeOptions {
        solver: Solver::Lm(LmParams::default()),
        robust: Some("huber:1.345".parse().unwrap()),
        robust_scope: RobustScope::LoopClosures,
        ..Default::default()
    };
    let out = optimize_file(&path, &options).unwrap();
    let robust = out
        .graph
        .factors
        .iter()
        .filter(|f| f.robust().is_some())
        .count();
    let closures = out
        .file
        .edges
        .iter()
        .filter(|e| e.from.abs_diff(e.to) != 1)
        .count();
    assert_eq!(robust, closures);
    assert!(out.report.converged);
    // robust cost of the outlier-free intel: at most the plain reference cost
    assert!(
        out.report.final_cost <= 22.5021166,
        "{}",
        out.report.final_cost
    );
    eprintln!(
        "intel with Huber(1.345) on {robust} loop closures: cost {:.6}",
        out.report.final_cost
    );
}

#[test]
fn lm_restarted_at_its_minimum_stops_on_the_predicted_decrease_without_trying_steps() {
    // a loop with inconsistent measurements: a non-zero-residual minimum
    let mut graph = FactorGraph::from_file(
        &estimate_graph::io::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../data/g2o/tinyGrid3D.g2o"
        ))
        .unwrap(),
        estimate_graph::Initialization::Vertices,
    )
    .unwrap();
    let first = levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    assert!(first.converged, "{:?}", first.termination);
    // from the minimum the model predicts no decrease above the tolerance: one linearisation and
    // solve, no step tried (before this rule, LM tried steps whose actual decrease is rounding
    // noise, rejecting them with growing damping)
    let again = levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    assert!(
        matches!(again.termination, TerminationReason::PredictedDecrease { measured, threshold }
            if measured <= threshold),
        "{:?}",
        again.termination
    );
    assert_eq!(again.iterations, 1, "{:?}", again.steps);
    assert!(!again.steps[0].accepted);
    assert_eq!(again.final_cost, first.final_cost);
    // and the first run ended the same way, at the reference cost of data/g2o/README.md
    assert!(matches!(
        first.termination,
        TerminationReason::PredictedDecrease { .. }
    ));
    assert!((first.final_cost - 9.31390943).abs() < 1e-6 * 9.31390943);
}
