//! Chordal initialisation: exact on noiseless graphs, LM from it reaches the reference cost on
//! every dataset, and it escapes the local minimum that odometry initialisation falls into when
//! rotations are very noisy.
#![allow(clippy::unwrap_used)]

#[path = "support/synthetic.rs"]
mod synthetic;

use estimate_graph::{
    FactorGraph, Initialization, LmParams, OptimizeOptions, Solver, init, levenberg_marquardt,
    optimize_file, pose_key,
};
use estimate_manifold::{LieGroup, SE2, SE3};
use synthetic::*;

fn noiseless_edges(n: usize, extra: usize, rng: &mut rand::rngs::StdRng) -> Vec<(usize, usize)> {
    use rand::Rng;
    let mut pairs: Vec<(usize, usize)> = (1..n).map(|k| (k - 1, k)).collect();
    for _ in 0..extra {
        let i = rng.random_range(0..n);
        let j = rng.random_range(0..n);
        if i != j {
            pairs.push((i, j));
        }
    }
    pairs
}

#[test]
fn chordal_is_exact_on_noiseless_se2_graphs() {
    let mut rng = rng(1);
    let truth = random_se2(40, &mut rng);
    let pairs = noiseless_edges(truth.len(), 60, &mut rng);
    let edges = pairs
        .iter()
        .map(|&(i, j)| {
            edge(
                i as u64,
                j as u64,
                file_se2(&truth[i].between(&truth[j])),
                &[0.1, 0.2, 0.05],
            )
        })
        .collect();
    let f = file(Vec::new(), edges);
    let values = init::chordal(&f, 0).unwrap();
    let mut worst: f64 = 0.0;
    for (k, t) in truth.iter().enumerate() {
        let x = values.get::<SE2, 3>(pose_key(k as u64)).unwrap();
        worst = worst.max(t.between(x).log().amax());
    }
    eprintln!("SE(2) noiseless chordal: max |Log(truth⁻¹ x)| = {worst:e}");
    assert!(worst < 1e-9, "{worst}");
}

#[test]
fn chordal_is_exact_on_noiseless_se3_graphs() {
    let mut rng = rng(2);
    let truth = random_se3(40, &mut rng);
    let pairs = noiseless_edges(truth.len(), 60, &mut rng);
    let edges = pairs
        .iter()
        .map(|&(i, j)| {
            edge(
                i as u64,
                j as u64,
                file_se3(&truth[i].between(&truth[j])),
                &[0.1, 0.1, 0.2, 0.05, 0.05, 0.02],
            )
        })
        .collect();
    let f = file(Vec::new(), edges);
    let values = init::chordal(&f, 0).unwrap();
    let mut worst: f64 = 0.0;
    for (k, t) in truth.iter().enumerate() {
        let x = values.get::<SE3, 6>(pose_key(k as u64)).unwrap();
        worst = worst.max(t.between(x).log().amax());
    }
    eprintln!("SE(3) noiseless chordal: max |Log(truth⁻¹ x)| = {worst:e}");
    // the file stores quaternions, whose round trip costs a few ulps
    assert!(worst < 1e-9, "{worst}");
}

fn path(name: &str) -> String {
    format!("{}/../data/g2o/{name}.g2o", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn lm_from_chordal_reaches_the_reference_cost_on_every_dataset() {
    let reference = [
        ("intel", 22.5021165),
        ("MIT", 385.119492),
        ("CSAIL", 20.2754417),
        ("manhattan", 1774.52054),
        ("kitti_05", 78.5519246),
        ("sphere2500", 675.700963),
        ("parking-garage", 0.634192400),
        ("smallGrid3D", 517.925332),
        ("tinyGrid3D", 9.31390943),
    ];
    for (name, cost) in reference {
        let mut iterations = Vec::new();
        for init in [Initialization::Odometry, Initialization::Chordal] {
            let options = OptimizeOptions {
                solver: Solver::Lm(LmParams::default()),
                init,
                ..Default::default()
            };
            let out = optimize_file(path(name), &options).unwrap();
            let r = &out.report;
            let rel = (r.final_cost - cost) / cost;
            assert!(r.converged, "{name} {init:?}: {:?}", r.termination);
            assert!(rel < 1e-6, "{name} {init:?}: {} vs {cost}", r.final_cost);
            iterations.push((r.initial_cost, r.iterations, r.final_cost));
        }
        eprintln!(
            "{name:>15}: odometry init cost {:.6e} -> {} iterations; chordal init cost {:.6e} -> {} iterations (final {:.9})",
            iterations[0].0, iterations[0].1, iterations[1].0, iterations[1].1, iterations[1].2
        );
    }
}

fn lm_cost(file: &estimate_graph::io::PoseGraphFile, init: Initialization) -> (f64, usize) {
    let mut graph = FactorGraph::from_file(file, init).unwrap();
    let params = LmParams {
        max_iterations: 300,
        ..Default::default()
    };
    let r = levenberg_marquardt(&mut graph, &params).unwrap();
    (r.final_cost, r.iterations)
}

#[test]
fn chordal_escapes_the_local_minimum_of_odometry_with_noisy_rotations() {
    // 8 × 8 grids, σ_t = 0.05 m; cases picked by `scan_noisy_rotation_cases` (ignored test)
    let (f, _) = grid_se2(8, (0.05, 0.5), (0.05, 0.5), 2);
    let (odo, it_o) = lm_cost(&f, Initialization::Odometry);
    let (cho, it_c) = lm_cost(&f, Initialization::Chordal);
    eprintln!(
        "SE(2) 8x8 grid, σ_rot = 0.5 rad: LM from odometry {odo:.6} ({it_o} it), from chordal {cho:.6} ({it_c} it)"
    );
    assert!(cho < 0.9 * odo, "SE(2): chordal {cho} vs odometry {odo}");
    let (f, _) = grid_se3(8, (0.05, 0.3), (0.05, 0.3), 4);
    let (odo, it_o) = lm_cost(&f, Initialization::Odometry);
    let (cho, it_c) = lm_cost(&f, Initialization::Chordal);
    eprintln!(
        "SE(3) 8x8 grid, σ_rot = 0.3 rad: LM from odometry {odo:.6} ({it_o} it), from chordal {cho:.6} ({it_c} it)"
    );
    assert!(cho < 0.9 * odo, "SE(3): chordal {cho} vs odometry {odo}");
}

#[test]
#[ignore = "seed scan used to pick the local-minimum case"]
fn scan_noisy_rotation_cases() {
    for side in [8usize, 12] {
        for sr in [0.2, 0.3, 0.5] {
            for seed in 0..6 {
                let (f, _) = grid_se2(side, (0.05, sr), (0.05, sr), seed);
                let (odo, _) = lm_cost(&f, Initialization::Odometry);
                let (cho, _) = lm_cost(&f, Initialization::Chordal);
                eprintln!(
                    "se2 side {side} sr {sr} seed {seed}: odo {odo:.4} chordal {cho:.4} ratio {:.3}",
                    odo / cho
                );
                let (f, _) = grid_se3(side, (0.05, sr), (0.05, sr), seed);
                let (odo, _) = lm_cost(&f, Initialization::Odometry);
                let (cho, _) = lm_cost(&f, Initialization::Chordal);
                eprintln!(
                    "se3 side {side} sr {sr} seed {seed}: odo {odo:.4} chordal {cho:.4} ratio {:.3}",
                    odo / cho
                );
            }
        }
    }
}
