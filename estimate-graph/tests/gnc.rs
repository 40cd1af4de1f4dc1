//! Graduated non-convexity: with a share of the loop closures replaced by random outliers, plain
//! LM is far off the outlier-free solution while GNC-TLS recovers it and flags the outliers.
#![allow(clippy::unwrap_used)]

#[path = "support/synthetic.rs"]
mod synthetic;

use std::collections::BTreeSet;

use estimate_graph::io::{FilePose, PoseGraphFile};
use estimate_graph::{
    FactorGraph, GncLoss, GncParams, Initialization, LmParams, RobustScope, attach_robust, gnc, io,
    levenberg_marquardt, pose_key,
};
use estimate_manifold::SE2;
use rand::Rng;
use synthetic::*;

/// Replaces `fraction` of the loop closures (non-consecutive edges) by random relative poses
/// between random non-consecutive pairs; returns the corrupted file, the outlier-free file (the
/// replaced edges dropped) and the indices of the outlier edges in the corrupted file.
fn corrupt(
    f: &PoseGraphFile,
    fraction: f64,
    seed: u64,
) -> (PoseGraphFile, PoseGraphFile, BTreeSet<usize>) {
    let mut rng = rng(seed);
    let n = f.pose_ids().len() as u64;
    let closures: Vec<usize> = f
        .edges
        .iter()
        .enumerate()
        .filter(|(_, e)| e.from.abs_diff(e.to) != 1)
        .map(|(k, _)| k)
        .collect();
    let count = (fraction * closures.len() as f64).round() as usize;
    let mut chosen = BTreeSet::new();
    while chosen.len() < count {
        chosen.insert(closures[rng.random_range(0..closures.len())]);
    }
    let mut bad = f.clone();
    let mut clean = f.clone();
    clean.edges = f
        .edges
        .iter()
        .enumerate()
        .filter(|(k, _)| !chosen.contains(k))
        .map(|(_, e)| e.clone())
        .collect();
    for &k in &chosen {
        let e = &mut bad.edges[k];
        loop {
            let i = rng.random_range(0..n);
            let j = rng.random_range(0..n);
            if i.abs_diff(j) > 1 {
                e.from = i;
                e.to = j;
                break;
            }
        }
        e.measurement = FilePose::Se2 {
            x: rng.random_range(-5.0..5.0),
            y: rng.random_range(-5.0..5.0),
            theta: rng.random_range(-3.1..3.1),
        };
    }
    (bad, clean, chosen)
}

fn solve(f: &PoseGraphFile) -> FactorGraph {
    let mut g = FactorGraph::from_file(f, Initialization::Auto).unwrap();
    levenberg_marquardt(&mut g, &LmParams::default()).unwrap();
    g
}

fn ate(a: &FactorGraph, b: &FactorGraph) -> f64 {
    let mut s = 0.0;
    let mut n = 0;
    for k in a.values.keys() {
        let (Ok(p), Ok(q)) = (a.values.get::<SE2, 3>(k), b.values.get::<SE2, 3>(k)) else {
            continue;
        };
        s += (p.translation() - q.translation()).norm_squared();
        n += 1;
    }
    (s / n as f64).sqrt()
}

fn check(
    name: &str,
    f: &PoseGraphFile,
    fraction: f64,
    threshold: Option<f64>,
    losses: &[GncLoss],
    max_ate: f64,
) {
    let (bad, clean, outliers) = corrupt(f, fraction, 7);
    let reference = solve(&clean);
    let plain = solve(&bad);
    let plain_ate = ate(&plain, &reference);
    let mut huber = FactorGraph::from_file(&bad, Initialization::Auto).unwrap();
    attach_robust(
        &mut huber,
        &"huber:1.345".parse().unwrap(),
        RobustScope::LoopClosures,
    )
    .unwrap();
    levenberg_marquardt(&mut huber, &LmParams::default()).unwrap();
    let huber_ate = ate(&huber, &reference);
    for &loss in losses {
        let mut g = FactorGraph::from_file(&bad, Initialization::Auto).unwrap();
        let params = GncParams {
            loss,
            threshold,
            ..Default::default()
        };
        let report = gnc(&mut g, &params).unwrap();
        let flagged: BTreeSet<usize> = report.outliers.iter().copied().collect();
        let hits = flagged.intersection(&outliers).count();
        let precision = hits as f64 / flagged.len().max(1) as f64;
        let recall = hits as f64 / outliers.len().max(1) as f64;
        let gnc_ate = ate(&g, &reference);
        eprintln!(
            "{name}: {} outliers of {} edges; ATE to the outlier-free LM: plain LM {plain_ate:.4} m, \
             Huber(loop closures) {huber_ate:.4} m, GNC-{loss:?} {gnc_ate:.2e} m \
             ({} outer / {} LM iterations, {:.2} s, converged {}), precision {precision:.3}, recall {recall:.3}",
            outliers.len(),
            bad.edges.len(),
            report.iterations,
            report.lm_iterations,
            report.seconds,
            report.converged,
        );
        assert!(
            plain_ate > 100.0 * max_ate,
            "plain LM is not off: {plain_ate}"
        );
        if loss == GncLoss::TruncatedLeastSquares {
            assert!(report.converged);
            assert!(gnc_ate < max_ate, "GNC ATE {gnc_ate}");
            assert!(
                recall == 1.0 && precision > 0.95,
                "precision {precision}, recall {recall}"
            );
        }
        // the graph's factors are handed back unweighted
        assert_eq!(g.factors.len(), bad.edges.len());
    }
}

const BOTH: [GncLoss; 2] = [GncLoss::TruncatedLeastSquares, GncLoss::GemanMcClure];

#[test]
fn gnc_recovers_the_outlier_free_solution_on_a_synthetic_grid() {
    // 20 % of the closures replaced. The noise is calibrated, so the χ² 0.99 default would cut
    // ~1 % of the true inliers (and move the solution by that much); a 0.99999 threshold
    // (χ²₃ ≈ 25.9) separates them from the random outliers.
    let (f, _) = grid_se2(15, (0.02, 0.01), (0.02, 0.01), 11);
    check("15x15 grid", &f, 0.2, Some(25.9), &BOTH, 1e-3);
    let _ = pose_key(0);
}

fn intel() -> PoseGraphFile {
    io::read(format!(
        "{}/../data/g2o/intel.g2o",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn gnc_recovers_the_outlier_free_solution_on_intel() {
    // 10 % of intel's loop closures replaced; TLS with the default χ² 0.99 threshold (~8 s in
    // the test profile)
    check(
        "intel",
        &intel(),
        0.1,
        None,
        &[GncLoss::TruncatedLeastSquares],
        1e-3,
    );
}

#[test]
#[ignore = "slow (~30 s): GNC-GM on intel, for the report"]
fn gnc_geman_mcclure_on_intel() {
    check("intel", &intel(), 0.1, None, &[GncLoss::GemanMcClure], 1e-3);
}
