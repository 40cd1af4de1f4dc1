//! Marginal covariances: against dense inversion of the full information matrix, the gauge
//! handling, rank-deficiency errors, and a Monte Carlo check of the covariance they claim.
#![allow(clippy::unwrap_used)]

#[path = "support/synthetic.rs"]
mod synthetic;

use estimate_core::{Factor, Key};
use estimate_graph::{
    BetweenSE2, FactorGraph, Gauge, Initialization, LmParams, Marginals, MarginalsError,
    OptimizeError, io, levenberg_marquardt, pose_key,
};
use estimate_manifold::{LieGroup, SE2};
use nalgebra::{DMatrix, Matrix3};
use synthetic::*;

/// `H = Σ AₖᵀAₖ` over the free variables (in `values` key order), densely, from each factor's
/// own linearisation — independent of the crate's sparse assembly.
fn dense_information(graph: &FactorGraph) -> (Vec<Key>, Vec<usize>, DMatrix<f64>) {
    let keys: Vec<Key> = graph
        .values
        .keys()
        .filter(|k| !graph.fixed.contains(k))
        .collect();
    let mut offsets = Vec::new();
    let mut n = 0;
    for &k in &keys {
        offsets.push(n);
        n += graph.values.get_dyn(k).unwrap().dim();
    }
    let mut h = DMatrix::zeros(n, n);
    for f in &graph.factors {
        let lin = f.linearize(&graph.values).unwrap();
        for (a, ka) in f.keys().iter().enumerate() {
            let Some(ia) = keys.iter().position(|k| k == ka) else {
                continue;
            };
            for (b, kb) in f.keys().iter().enumerate() {
                let Some(ib) = keys.iter().position(|k| k == kb) else {
                    continue;
                };
                let block = lin.jacobians[a].transpose() * &lin.jacobians[b];
                let mut view = h.view_mut((offsets[ia], offsets[ib]), block.shape());
                view += &block;
            }
        }
    }
    (keys, offsets, h)
}

fn max_error_vs_dense(graph: &FactorGraph) -> f64 {
    let (keys, offsets, h) = dense_information(graph);
    let cov = h.try_inverse().unwrap();
    let all: Vec<Key> = graph.values.keys().collect();
    let m = Marginals::compute(graph, &all).unwrap();
    let scale = cov.amax();
    let mut worst: f64 = 0.0;
    for (a, &ka) in keys.iter().enumerate() {
        for (b, &kb) in keys.iter().enumerate() {
            let got = m.cross(ka, kb).unwrap();
            let want = cov.view((offsets[a], offsets[b]), got.shape());
            worst = worst.max((got - want).amax() / scale);
        }
    }
    for k in &graph.fixed {
        assert_eq!(m.covariance(*k).unwrap().amax(), 0.0);
    }
    worst
}

fn ring(n: usize, noise: f64, seed: u64) -> (FactorGraph, Vec<SE2>) {
    let truth: Vec<SE2> = (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            SE2::new(
                3.0 * a.cos(),
                3.0 * a.sin(),
                a + std::f64::consts::FRAC_PI_2,
            )
        })
        .collect();
    let x0 = truth[0].inverse();
    let truth: Vec<SE2> = truth.iter().map(|p| x0.compose(p)).collect();
    let mut rng = rng(seed);
    let mut edges = Vec::new();
    let sig = [0.05, 0.03, 0.02];
    for k in 0..n {
        let j = (k + 1) % n;
        let xi = nalgebra::Vector3::from_fn(|a, _| noise * sig[a] * normal(&mut rng));
        let z = truth[k].between(&truth[j]).compose(&SE2::exp(&xi));
        edges.push(edge(k as u64, j as u64, file_se2(&z), &sig));
    }
    let f = file(Vec::new(), edges);
    (
        FactorGraph::from_file(&f, Initialization::Odometry).unwrap(),
        truth,
    )
}

#[test]
fn marginals_match_dense_inversion_on_tiny_grid_3d() {
    let file = io::read(format!(
        "{}/../data/g2o/tinyGrid3D.g2o",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let mut graph = FactorGraph::from_file(&file, Initialization::Auto).unwrap();
    levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    let err = max_error_vs_dense(&graph);
    eprintln!("tinyGrid3D: max |marginals − dense H⁻¹| / max |H⁻¹| = {err:e}");
    assert!(err < 1e-9, "{err}");
}

#[test]
fn marginals_match_dense_inversion_on_a_2d_loop() {
    let (mut graph, _) = ring(10, 1.0, 3);
    levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    let err = max_error_vs_dense(&graph);
    eprintln!("10-pose SE(2) loop: max |marginals − dense H⁻¹| / max |H⁻¹| = {err:e}");
    assert!(err < 1e-9, "{err}");
    let m = Marginals::compute(&graph, &[pose_key(5)]).unwrap();
    assert_eq!(
        m.gauge(),
        &Gauge::Fixed {
            variables: vec![pose_key(0)]
        }
    );
}

#[test]
fn a_gauge_free_graph_is_fixed_at_its_first_variable_and_says_so() {
    let (mut graph, _) = ring(10, 1.0, 4);
    levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    let keys: Vec<Key> = (0..10).map(pose_key).collect();
    let anchored = Marginals::compute(&graph, &keys).unwrap();
    graph.fixed.clear();
    let free = Marginals::compute(&graph, &keys).unwrap();
    assert_eq!(
        free.gauge(),
        &Gauge::GaugeFixed {
            variables: vec![pose_key(0)]
        }
    );
    assert!((free.joint() - anchored.joint()).amax() < 1e-12);
    assert_eq!(free.covariance(pose_key(0)).unwrap().amax(), 0.0);
    assert!(matches!(
        Marginals::compute(&graph, &[Key::new('y', 0)]),
        Err(MarginalsError::UnknownVariable(_))
    ));
}

/// A factor on the heading of one SE(2) pose only: it leaves the translation unconstrained.
#[derive(Debug)]
struct HeadingOnly {
    keys: [Key; 2],
    noise: estimate_core::Isotropic,
}

impl Factor for HeadingOnly {
    fn name(&self) -> &str {
        "heading_only"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        1
    }
    fn noise(&self) -> &dyn estimate_core::NoiseModel {
        &self.noise
    }
    fn evaluate(
        &self,
        values: &estimate_core::Values,
        _jacobians: bool,
    ) -> Result<estimate_core::Evaluation, estimate_core::FactorError> {
        let xi = values.get::<SE2, 3>(self.keys[0])?;
        let xj = values.get::<SE2, 3>(self.keys[1])?;
        let r = xi.between(xj).theta();
        Ok(estimate_core::Evaluation {
            residual: nalgebra::DVector::from_element(1, r),
            jacobians: vec![
                DMatrix::from_row_slice(1, 3, &[0.0, 0.0, -1.0]),
                DMatrix::from_row_slice(1, 3, &[0.0, 0.0, 1.0]),
            ],
        })
    }
}

#[test]
fn a_pose_held_only_by_a_rotation_edge_is_named() {
    let (mut graph, _) = ring(6, 1.0, 5);
    levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    graph.values.insert(pose_key(99), SE2::new(1.0, 2.0, 0.3));
    graph.add(HeadingOnly {
        keys: [pose_key(2), pose_key(99)],
        noise: estimate_core::Isotropic::from_sigma(1, 0.1).unwrap(),
    });
    match Marginals::compute(&graph, &[pose_key(99)]) {
        Err(MarginalsError::Optimize(OptimizeError::RankDeficient { variable, factors })) => {
            assert_eq!(variable, pose_key(99));
            assert_eq!(factors.len(), 1);
            assert_eq!(factors[0].1, "heading_only");
            eprintln!("{}", OptimizeError::RankDeficient { variable, factors });
        }
        other => panic!("expected RankDeficient, got {other:?}"),
    }
    // Gauss-Newton reports the same
    match estimate_graph::gauss_newton(&mut graph, &estimate_graph::GnParams::default()) {
        Err(OptimizeError::RankDeficient { variable, .. }) => assert_eq!(variable, pose_key(99)),
        other => panic!("expected RankDeficient, got {other:?}"),
    }
}

#[test]
fn monte_carlo_covariance_matches_the_marginals() {
    // 6-pose loop with small noise (nearly linear): re-optimise 2000 noisy instances and compare
    // the empirical covariance of Log(truth⁻¹ estimate) with the marginals at the truth.
    let n = 6;
    let (noiseless, truth) = ring(n, 0.0, 0);
    let mut at_truth = noiseless;
    for (k, t) in truth.iter().enumerate() {
        at_truth.values.insert(pose_key(k as u64), *t);
    }
    let keys: Vec<Key> = (1..n as u64).map(pose_key).collect();
    let marginals = Marginals::compute(&at_truth, &keys).unwrap();
    // 2000 rather than 500: with 500 the sampling error of a 3×3 covariance is already ~6-10 %
    let samples = 2000;
    let mut sums = vec![Matrix3::<f64>::zeros(); n];
    for s in 0..samples {
        let (mut graph, _) = ring(n, 1.0, 1000 + s as u64);
        levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
        for k in 1..n {
            let x = graph.values.get::<SE2, 3>(pose_key(k as u64)).unwrap();
            let e = truth[k].between(x).log();
            sums[k] += e * e.transpose();
        }
    }
    let mut worst: f64 = 0.0;
    for (k, sum) in sums.iter().enumerate().skip(1) {
        let empirical = sum / samples as f64;
        let claimed = marginals.covariance(pose_key(k as u64)).unwrap();
        let claimed = Matrix3::from_fn(|a, b| claimed[(a, b)]);
        let rel = (empirical - claimed).norm() / claimed.norm();
        eprintln!(
            "pose {k}: ‖Σ_MC − Σ‖_F / ‖Σ‖_F = {rel:.3}; σ_MC = {:?}, σ = {:?}",
            empirical.diagonal().map(f64::sqrt).as_slice(),
            claimed.diagonal().map(f64::sqrt).as_slice()
        );
        worst = worst.max(rel);
    }
    assert!(worst < 0.1, "worst relative covariance error {worst}");
}

#[test]
fn robust_kernels_from_options_change_only_the_selected_edges() {
    use estimate_graph::{RobustScope, attach_robust};
    let (mut graph, _) = ring(8, 1.0, 6);
    let cfg: estimate_core::RobustConfig = "cauchy:1.0".parse().unwrap();
    // a ring 0..7 plus the closing edge 7 → 0, the only non-consecutive pair
    assert_eq!(
        attach_robust(&mut graph, &cfg, RobustScope::LoopClosures).unwrap(),
        1
    );
    assert!(graph.factors[7].robust().is_some());
    assert!(graph.factors[0].robust().is_none());
    assert_eq!(
        attach_robust(&mut graph, &cfg, RobustScope::All).unwrap(),
        8
    );
    let r = levenberg_marquardt(&mut graph, &LmParams::default()).unwrap();
    assert!(r.converged);
    let _unused = BetweenSE2::new;
}
