//! The closed-form SVD step (seed 001) against a brute-force minimisation of eq. 6, the
//! reflection fix, the k-d tree against a linear scan, and Zhang's D_max rule.
#![allow(clippy::unwrap_used)]

use estimate_manifold::{LieGroup, SE2};
use estimate_sensors::scan_matching::{KdTree2, ZhangRejection, weighted_svd_alignment};
use nalgebra::{Point2, Vector2};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn cost(x: &SE2, p: &[Point2<f64>], q: &[Point2<f64>], w: &[f64]) -> f64 {
    p.iter()
        .zip(q)
        .zip(w)
        .map(|((pi, qi), wi)| wi * (qi.coords - x.act(&pi.coords)).norm_squared())
        .sum()
}

/// Coordinate-wise shrinking grid search over (x, y, θ) — a derivative-free brute force.
fn brute(p: &[Point2<f64>], q: &[Point2<f64>], w: &[f64]) -> SE2 {
    let mut best = SE2::new(0.0, 0.0, 0.0);
    let mut span = [2.0, 2.0, 3.1];
    for _ in 0..40 {
        let mut improved = best;
        for i in -10..=10 {
            for j in -10..=10 {
                for k in -10..=10 {
                    let c = SE2::new(
                        best.x() + span[0] * i as f64 / 10.0,
                        best.y() + span[1] * j as f64 / 10.0,
                        best.theta() + span[2] * k as f64 / 10.0,
                    );
                    if cost(&c, p, q, w) < cost(&improved, p, q, w) {
                        improved = c;
                    }
                }
            }
        }
        best = improved;
        span = span.map(|s| s * 0.5);
    }
    best
}

#[test]
fn svd_step_matches_brute_force() {
    let mut rng = SmallRng::seed_from_u64(1);
    for trial in 0..5 {
        let truth = SE2::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-2.0..2.0),
        );
        let p: Vec<Point2<f64>> = (0..8)
            .map(|_| Point2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)))
            .collect();
        let q: Vec<Point2<f64>> = p
            .iter()
            .map(|pi| {
                Point2::from(
                    truth.act(&pi.coords)
                        + Vector2::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)),
                )
            })
            .collect();
        let w: Vec<f64> = (0..8)
            .map(|i| {
                if i == 3 {
                    0.0
                } else {
                    rng.random_range(0.5..2.0)
                }
            })
            .collect();
        let svd = weighted_svd_alignment(&p, &q, &w).unwrap();
        let bf = brute(&p, &q, &w);
        let (cs, cb) = (cost(&svd, &p, &q, &w), cost(&bf, &p, &q, &w));
        assert!(cs <= cb + 1e-9, "trial {trial}: svd cost {cs} > brute {cb}");
        let d = svd.inverse().compose(&bf);
        assert!(
            d.translation().norm() < 1e-4 && d.theta().abs() < 1e-4,
            "trial {trial}: {svd} vs {bf}"
        );
    }
}

#[test]
fn reflection_is_fixed_for_collinear_points() {
    // Mirror-symmetric collinear sets: the unconstrained SVD can return a reflection.
    let p: Vec<Point2<f64>> = (0..5).map(|i| Point2::new(i as f64, 0.0)).collect();
    let truth = SE2::new(0.5, -0.2, 2.5);
    let q: Vec<Point2<f64>> = p
        .iter()
        .map(|pi| Point2::from(truth.act(&pi.coords)))
        .collect();
    let x = weighted_svd_alignment(&p, &q, &[1.0; 5]).unwrap();
    assert!(x.rotation().to_matrix().determinant() > 0.0);
    assert!(cost(&x, &p, &q, &[1.0; 5]) < 1e-20);
    assert!(weighted_svd_alignment(&p, &q, &[0.0; 5]).is_none());
}

#[test]
fn kd_tree_matches_linear_scan() {
    let mut rng = SmallRng::seed_from_u64(2);
    let pts: Vec<Point2<f64>> = (0..500)
        .map(|_| Point2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)))
        .collect();
    let tree = KdTree2::new(&pts);
    for _ in 0..200 {
        let q = Point2::new(rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0));
        let (j, d) = tree.nearest(&q, f64::INFINITY).unwrap();
        let dmin = pts
            .iter()
            .map(|p| (p - q).norm())
            .fold(f64::INFINITY, f64::min);
        assert!((d - dmin).abs() < 1e-12 && ((pts[j] - q).norm() - dmin).abs() < 1e-12);
        let mut all: Vec<f64> = pts.iter().map(|p| (p - q).norm()).collect();
        all.sort_by(f64::total_cmp);
        let mut knn: Vec<f64> = tree
            .k_nearest(&q, 7)
            .iter()
            .map(|i| (pts[*i] - q).norm())
            .collect();
        knn.sort_by(f64::total_cmp);
        assert_eq!(knn.len(), 7);
        for (a, b) in knn.iter().zip(&all) {
            assert!((a - b).abs() < 1e-12);
        }
    }
    assert!(tree.nearest(&Point2::new(100.0, 0.0), 1.0).is_none());
}

#[test]
fn zhang_rule_branches() {
    let z = ZhangRejection {
        resolution: 0.1,
        initial_dmax: 1.0,
        min_dmax: 0.001,
    };
    // μ = 0.05 < D: μ + 3σ.
    let d = [0.04, 0.06];
    let sigma = (2.0f64 * 0.01f64.powi(2)).sqrt();
    assert!((z.update(&d, 1.0) - (0.05 + 3.0 * sigma)).abs() < 1e-12);
    // μ = 0.2 in [D, 3D): μ + 2σ.
    assert!((z.update(&[0.19, 0.21], 1.0) - (0.2 + 2.0 * sigma)).abs() < 1e-12);
    // μ = 0.4 in [3D, 6D): μ + σ.
    assert!((z.update(&[0.39, 0.41], 1.0) - (0.4 + sigma)).abs() < 1e-12);
    // μ ≥ 6D: the median; pairs beyond the previous D_max are not counted.
    assert!((z.update(&[0.7, 0.8, 0.9, 5.0], 1.0) - 0.8).abs() < 1e-12);
}
