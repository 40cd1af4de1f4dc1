//! The simulator of seed 002's experiments: the vMF quaternion sampler against the density of
//! `w = μᵀq` (Monte Carlo mean vs quadrature), and the graph it builds.
#![allow(clippy::unwrap_used)]

use estimate_graph::sim::{SimParams, sample_vmf_quaternion, simulate};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// E[w] under p(w) ∝ exp(κw) √(1 − w²) on [−1, 1] (vMF on S³), by Simpson's rule.
fn mean_w(kappa: f64) -> f64 {
    let n = 20_000;
    let h = 2.0 / n as f64;
    let (mut z, mut m) = (0.0, 0.0);
    for i in 0..=n {
        let w: f64 = -1.0 + i as f64 * h;
        let c = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let p = (kappa * (w - 1.0)).exp() * (1.0 - w * w).max(0.0).sqrt();
        z += c * p;
        m += c * p * w;
    }
    m / z
}

#[test]
fn vmf_sampler_matches_the_density_of_w() {
    let mut rng = StdRng::seed_from_u64(42);
    for kappa in [1.0, 5.0, 50.0, 1000.0] {
        let n = 40_000;
        let samples: Vec<f64> = (0..n)
            .map(|_| sample_vmf_quaternion(kappa, &mut rng).w)
            .collect();
        let m = samples.iter().sum::<f64>() / n as f64;
        let var = samples.iter().map(|w| (w - m).powi(2)).sum::<f64>() / n as f64;
        let se = (var / n as f64).sqrt();
        let expect = mean_w(kappa);
        assert!(
            (m - expect).abs() < 5.0 * se + 1e-6,
            "κ = {kappa}: {m} vs {expect} (se {se})"
        );
    }
}

#[test]
fn simulated_graph_has_odometry_and_loop_closures() {
    let mut rng = StdRng::seed_from_u64(1);
    let s = simulate(&SimParams::default(), &mut rng);
    let n = SimParams::default().poses;
    assert_eq!(s.truth.len(), n);
    assert_eq!(s.file.vertices.len(), n);
    assert!(s.file.edges.len() > n, "{}", s.file.edges.len());
    assert!(s.file.fixed.contains(&0));
}
