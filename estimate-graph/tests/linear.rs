//! The block-sparse normal equations and the faer Cholesky against a dense solve, and the typed
//! errors for unconstrained / rank-deficient problems.
#![allow(clippy::unwrap_used)]

use estimate_core::Key;
use estimate_graph::linear::{LinearSolver, NormalEquations, SparseCholesky, VariableLayout};
use estimate_graph::{BetweenSE2, FactorGraph, LmParams, OptimizeError, levenberg_marquardt};
use estimate_manifold::SE2;
use nalgebra::{DMatrix, DVector};

fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}

#[test]
fn sparse_assembly_and_cholesky_match_dense() {
    // variables of dims 3, 6, 2, 3; factors over subsets, one touching a fixed key (None)
    let layout = VariableLayout::new([
        (Key::new('a', 0), 3),
        (Key::new('b', 1), 6),
        (Key::new('c', 2), 2),
        (Key::new('d', 3), 3),
    ]);
    let factors: Vec<Vec<Option<usize>>> = vec![
        vec![Some(0), Some(1)],
        vec![Some(2), Some(0)],
        vec![Some(3)],
        vec![Some(1), None, Some(3)],
        vec![Some(2), Some(1), Some(0)],
        vec![Some(0)],
        vec![Some(2)],
        vec![Some(1)],
    ];
    let n = layout.total_dim();
    let mut ne = NormalEquations::new(&layout, &factors);
    let mut a_dense = Vec::new();
    let mut b_dense = Vec::new();
    let mut seed = 7;
    for (f, vars) in factors.iter().enumerate() {
        let m = 7;
        let b = DVector::from_fn(m, |_, _| lcg(&mut seed));
        let mut row_block = DMatrix::zeros(m, n);
        let mut jacs = Vec::new();
        for v in vars {
            let d = v.map_or(4, |v| layout.dim(v));
            let j = DMatrix::from_fn(m, d, |_, _| lcg(&mut seed));
            if let Some(v) = v {
                row_block
                    .view_mut((0, layout.offset(*v)), (m, d))
                    .copy_from(&j);
            }
            jacs.push(j);
        }
        let slices: Vec<&[f64]> = jacs.iter().map(nalgebra::Matrix::as_slice).collect();
        ne.add_factor(f, b.as_slice(), &slices);
        a_dense.push(row_block);
        b_dense.push(b);
    }
    let mut h = DMatrix::zeros(n, n);
    let mut g = DVector::zeros(n);
    for (a, b) in a_dense.iter().zip(&b_dense) {
        h += a.transpose() * a;
        g += a.transpose() * b;
    }
    for r in 0..n {
        for c in 0..n {
            assert!((ne.get(r, c) - h[(r, c)]).abs() < 1e-12, "H[{r},{c}]");
        }
        assert!((ne.gradient()[r] - g[r]).abs() < 1e-12);
    }
    let mut solver = SparseCholesky::new();
    solver.analyze(ne.pattern()).unwrap();
    for round in 0..2 {
        let mut x: Vec<f64> = g.iter().map(|v| v * (round + 1) as f64).collect();
        solver.factorize(ne.values()).unwrap();
        solver.solve_in_place(&mut x).unwrap();
        let expected = h
            .clone()
            .cholesky()
            .unwrap()
            .solve(&(g.clone() * (round + 1) as f64));
        for i in 0..n {
            assert!(
                (x[i] - expected[i]).abs() < 1e-9 * expected.amax(),
                "x[{i}]"
            );
        }
    }
}

fn chain(n: u64) -> FactorGraph {
    let mut graph = FactorGraph::new();
    let info = DMatrix::identity(3, 3);
    for i in 0..n {
        graph
            .values
            .insert(Key::new('x', i), SE2::new(i as f64, 0.1, 0.0));
    }
    for i in 0..n - 1 {
        graph.add(
            BetweenSE2::new(
                Key::new('x', i),
                Key::new('x', i + 1),
                SE2::new(1.0, 0.0, 0.05),
                &info,
            )
            .unwrap(),
        );
    }
    graph
}

#[test]
fn a_graph_without_gauge_names_the_unconstrained_variables() {
    let mut graph = chain(4);
    match levenberg_marquardt(&mut graph, &LmParams::default()) {
        Err(OptimizeError::Unconstrained { variables, factors }) => {
            assert_eq!(variables.len(), 4);
            assert_eq!(factors.len(), 3);
        }
        other => panic!("expected Unconstrained, got {other:?}"),
    }
    // fixing x0 anchors everything
    graph.fixed.insert(Key::new('x', 0));
    let report = levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    assert!(report.converged);
    assert!(report.final_cost < 1e-12);
}

#[test]
fn a_disconnected_component_is_reported() {
    let mut graph = chain(3);
    graph.fixed.insert(Key::new('x', 0));
    let info = DMatrix::identity(3, 3);
    graph
        .values
        .insert(Key::new('y', 0), SE2::new(0.0, 0.0, 0.0));
    graph
        .values
        .insert(Key::new('y', 1), SE2::new(0.0, 0.0, 0.0));
    graph.add(
        BetweenSE2::new(
            Key::new('y', 0),
            Key::new('y', 1),
            SE2::new(1.0, 0.0, 0.0),
            &info,
        )
        .unwrap(),
    );
    match levenberg_marquardt(&mut graph, &LmParams::default()) {
        Err(OptimizeError::Unconstrained { variables, factors }) => {
            assert_eq!(variables, vec![Key::new('y', 0), Key::new('y', 1)]);
            assert_eq!(factors, vec![(2, "between_se2".to_owned())]);
        }
        other => panic!("expected Unconstrained, got {other:?}"),
    }
}

#[test]
fn invalid_parameters_are_rejected() {
    let mut graph = chain(3);
    graph.fixed.insert(Key::new('x', 0));
    let params = LmParams {
        initial_lambda: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        levenberg_marquardt(&mut graph, &params),
        Err(OptimizeError::Params(_))
    ));
    let json: Result<LmParams, _> = serde_json::from_str(r#"{"max_iterations": 5, "bogus": 1}"#);
    assert!(json.is_err());
    let json: LmParams = serde_json::from_str(r#"{"max_iterations": 5}"#).unwrap();
    assert_eq!(json.max_iterations, 5);
    assert_eq!(json.initial_lambda, LmParams::default().initial_lambda);
}
