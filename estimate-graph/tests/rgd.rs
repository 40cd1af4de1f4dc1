//! RPGO (seed 002, eq. 7): gradients of the eq. 4 costs against central differences (SE(3) and
//! SE(2), both weightings), convergence on simulated and file graphs, the CLI path.
#![allow(clippy::unwrap_used)]

use estimate_graph::product_graph::{ProductGraph, Weighting};
use estimate_graph::rgd::{RgdParams, riemannian_gradient_descent};
use estimate_graph::sim::{SimParams, pose_errors, simulate};
use estimate_graph::{FactorGraph, Initialization, OptimizeOptions, Solver, io, optimize_file};
use estimate_manifold::{LieGroup, SE3, SO3};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn sim_graph(kappa: f64, poses: usize, seed: u64) -> (ProductGraph, Vec<SE3>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let s = simulate(
        &SimParams {
            poses,
            kappa,
            ..SimParams::default()
        },
        &mut rng,
    );
    let g = FactorGraph::from_file(&s.file, Initialization::Vertices).unwrap();
    (ProductGraph::from_file(&s.file, &g).unwrap(), s.truth)
}

fn perturb(g: &mut ProductGraph, rng: &mut StdRng, planar: bool) {
    for i in 0..g.len() {
        let w = if planar {
            Vector3::new(0.0, 0.0, rng.random::<f64>() - 0.5)
        } else {
            Vector3::new(rng.random(), rng.random(), rng.random()) - Vector3::repeat(0.5)
        };
        g.rotations[i] = g.rotations[i].compose(&SO3::exp(&w));
        let mut dt = Vector3::new(rng.random(), rng.random(), rng.random()) - Vector3::repeat(0.5);
        if planar {
            dt.z = 0.0;
        }
        g.translations[i] += dt;
    }
}

fn check_gradient(g: &ProductGraph, w: Weighting, planar: bool) {
    let (f, gr, gt) = g.gradient_at(&g.rotations, &g.translations, w);
    assert!((f - g.product_cost(w)).abs() < 1e-9 * f.max(1.0));
    let h = 1e-6;
    for i in 0..g.len() {
        for a in 0..3 {
            let mut e = Vector3::zeros();
            e[a] = h;
            let (mut rp, mut rm) = (g.rotations.clone(), g.rotations.clone());
            rp[i] = rp[i].compose(&SO3::exp(&e));
            rm[i] = rm[i].compose(&SO3::exp(&-e));
            let num = (g.product_cost_at(&rp, &g.translations, w)
                - g.product_cost_at(&rm, &g.translations, w))
                / (2.0 * h);
            let masked = g.fixed[i] || (planar && a < 2);
            let expect = if masked { 0.0 } else { num };
            assert!(
                (gr[i][a] - expect).abs() < 1e-5 * (1.0 + num.abs()),
                "rot grad pose {i} axis {a}: {} vs {num}",
                gr[i][a]
            );
            let (mut tp, mut tm) = (g.translations.clone(), g.translations.clone());
            tp[i][a] += h;
            tm[i][a] -= h;
            let num = (g.product_cost_at(&g.rotations, &tp, w)
                - g.product_cost_at(&g.rotations, &tm, w))
                / (2.0 * h);
            let masked = g.fixed[i] || (planar && a == 2);
            let expect = if masked { 0.0 } else { num };
            assert!(
                (gt[i][a] - expect).abs() < 1e-5 * (1.0 + num.abs()),
                "trans grad pose {i} axis {a}: {} vs {num}",
                gt[i][a]
            );
        }
    }
}

#[test]
fn gradients_match_central_differences_se3() {
    let (mut g, _) = sim_graph(20.0, 12, 1);
    let mut rng = StdRng::seed_from_u64(2);
    perturb(&mut g, &mut rng, false);
    check_gradient(&g, Weighting::Unweighted, false);
    check_gradient(&g, Weighting::Information, false);
}

#[test]
fn gradients_match_central_differences_se2() {
    let text = "\
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1 0.1 0.3
VERTEX_SE2 2 2 0.5 0.9
VERTEX_SE2 3 1.5 1.5 2.0
EDGE_SE2 0 1 1 0 0.2 100 1 0 100 0 400
EDGE_SE2 1 2 1 0.2 0.5 50 0 0 60 2 300
EDGE_SE2 2 3 0.5 1 1.0 10 0 0 10 0 30
EDGE_SE2 3 0 -1 -1 -2.2 20 0 0 20 0 40
";
    let file = io::parse(text, "inline.g2o").unwrap();
    let fg = FactorGraph::from_file(&file, Initialization::Vertices).unwrap();
    let mut g = ProductGraph::from_file(&file, &fg).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    perturb(&mut g, &mut rng, true);
    check_gradient(&g, Weighting::Unweighted, true);
    check_gradient(&g, Weighting::Information, true);
    // the SE(2) log cost equals the factor graph's
    g.write_values(&mut { fg.values.clone() });
    let mut values = fg.values.clone();
    g.write_values(&mut values);
    let lm_cost = fg.cost_at(&values).unwrap();
    assert!((lm_cost - g.se_log_cost()).abs() < 1e-9 * lm_cost.max(1.0));
}

#[test]
fn rgd_converges_on_a_low_noise_simulation() {
    let (mut g, truth) = sim_graph(1e5, 25, 4);
    let before = pose_errors(&(0..g.len()).map(|i| g.pose(i)).collect::<Vec<_>>(), &truth);
    let report = riemannian_gradient_descent(
        &mut g,
        &RgdParams {
            weighting: Weighting::Unweighted,
            gradient_tolerance: 1e-6,
            ..RgdParams::default()
        },
    )
    .unwrap();
    eprintln!(
        "rgd: {} iterations, {:?}",
        report.report.iterations, report.report.termination
    );
    assert!(report.report.converged, "{:?}", report.report.termination);
    assert!(report.gradient_norm <= 1e-6);
    assert!(report.product_final_cost < report.product_initial_cost);
    let after = pose_errors(&(0..g.len()).map(|i| g.pose(i)).collect::<Vec<_>>(), &truth);
    assert!(after.1 < before.1, "{after:?} vs {before:?}");
    assert!(after.0 < 0.05 && after.1 < 0.2, "{after:?}");
}

#[test]
fn optimize_file_runs_rgd_and_epgo_on_tiny_grid() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/g2o/tinyGrid3D.g2o");
    let lm = optimize_file(path, &OptimizeOptions::default()).unwrap();
    for solver in [
        Solver::Rgd(RgdParams::default()),
        Solver::Epgo(estimate_graph::EpgoParams::default()),
    ] {
        let out = optimize_file(
            path,
            &OptimizeOptions {
                solver,
                ..OptimizeOptions::default()
            },
        )
        .unwrap();
        let (initial, fin) = out.product_cost.unwrap();
        assert!(fin < initial);
        // the reported final cost is the SE-Log cost, and it matches the graph
        let graph_cost = out.graph.cost().unwrap();
        assert!((graph_cost - out.report.final_cost).abs() < 1e-9 * graph_cost.max(1.0));
        // near LM's minimum of the SE-Log cost (a different but close cost)
        assert!(
            out.report.final_cost < 1.1 * lm.report.final_cost + 1e-6,
            "{}: {} vs lm {}",
            out.report.solver,
            out.report.final_cost,
            lm.report.final_cost
        );
    }
}
