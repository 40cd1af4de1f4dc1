//! Diagnosable failures and the gradient stopping rule: non-finite residuals name their factor,
//! LM stops on `‖g‖∞`, and robust kernels are attached from [`OptimizeOptions`].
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
