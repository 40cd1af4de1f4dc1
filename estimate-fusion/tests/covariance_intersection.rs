//! Covariance intersection: consistency for any correlation, optimality of the weights, and the
//! limit of an uninformative source.
#![allow(clippy::unwrap_used)]

use estimate_fusion::FusionError;
use estimate_fusion::covariance_intersection::{Criterion, intersect, intersect_with_weights};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

fn random_spd(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let x = DMatrix::from_fn(n, n + 2, |_, _| rng.sample::<f64, _>(StandardNormal));
    &x * x.transpose() / (n as f64) + DMatrix::identity(n, n) * 0.05
}

/// The true covariance of the CI estimate `x = P Σ ωᵢ Pᵢ⁻¹ xᵢ` when the source errors have the
/// joint covariance `joint`: `P W Σ Wᵀ P`, `W = [ω₁ P₁⁻¹, …]`.
fn true_covariance(
    p: &DMatrix<f64>,
    covs: &[DMatrix<f64>],
    w: &[f64],
    joint: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = p.nrows();
    let mut big_w = DMatrix::zeros(n, n * covs.len());
    for (i, c) in covs.iter().enumerate() {
        let inv = c.clone().cholesky().unwrap().inverse();
        big_w.view_mut((0, i * n), (n, n)).copy_from(&(inv * w[i]));
    }
    p * &big_w * joint * big_w.transpose() * p
}

#[test]
fn ci_is_consistent_for_any_correlation() {
    let mut rng = StdRng::seed_from_u64(11);
    let mut worst = f64::INFINITY;
    for (n, count) in [(2, 2), (3, 2), (3, 3), (2, 4)] {
        for criterion in [Criterion::Trace, Criterion::Determinant] {
            for _ in 0..40 {
                let joint = random_spd(&mut rng, n * count);
                let covs: Vec<_> = (0..count)
                    .map(|i| joint.view((i * n, i * n), (n, n)).into_owned())
                    .collect();
                let sources: Vec<_> = covs
                    .iter()
                    .map(|c| (DVector::from_fn(n, |_, _| rng.sample(StandardNormal)), c.clone()))
                    .collect();
                let ci = intersect(&sources, criterion).unwrap();
                let s: f64 = ci.weights.iter().sum();
                assert!((s - 1.0).abs() < 1e-12 && ci.weights.iter().all(|w| *w >= 0.0));
                let truth = true_covariance(&ci.covariance, &covs, &ci.weights, &joint);
                let diff = &ci.covariance - truth;
                let min = diff.symmetric_eigenvalues().min() / ci.covariance.norm();
                worst = worst.min(min);
                assert!(min > -1e-9, "P_CI − P_true has relative eigenvalue {min}");
            }
        }
    }
    eprintln!("CI: smallest relative eigenvalue of P_CI − P_true over all draws: {worst:e}");
}

#[test]
fn weights_minimise_the_criterion() {
    let mut rng = StdRng::seed_from_u64(12);
    for count in [2, 3] {
        for criterion in [Criterion::Trace, Criterion::Determinant] {
            for _ in 0..10 {
                let sources: Vec<_> = (0..count)
                    .map(|_| (DVector::zeros(3), random_spd(&mut rng, 3)))
                    .collect();
                let ci = intersect(&sources, criterion).unwrap();
                let cost = |p: &DMatrix<f64>| match criterion {
                    Criterion::Trace => p.trace(),
                    Criterion::Determinant => p.determinant().ln(),
                };
                let best = cost(&ci.covariance);
                // No point of a grid on the simplex does better.
                let steps = 20;
                for i in 0..=steps {
                    for j in 0..=(steps - i) {
                        let mut w = vec![i as f64 / steps as f64, j as f64 / steps as f64];
                        if count == 3 {
                            w.push(1.0 - w[0] - w[1]);
                        } else if j != steps - i {
                            continue;
                        }
                        if let Ok(other) = intersect_with_weights(&sources, &w) {
                            assert!(
                                cost(&other.covariance) >= best - 1e-8 * best.abs().max(1.0),
                                "{criterion:?}: grid {w:?} beats {:?}",
                                ci.weights
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn reduces_to_the_better_source_when_the_other_is_uninformative() {
    let good = (
        DVector::from_vec(vec![1.0, 2.0, 3.0]),
        DMatrix::from_row_slice(3, 3, &[0.2, 0.05, 0.0, 0.05, 0.3, 0.01, 0.0, 0.01, 0.1]),
    );
    let useless = (
        DVector::from_vec(vec![-50.0, 40.0, 7.0]),
        DMatrix::identity(3, 3) * 1e9,
    );
    for criterion in [Criterion::Trace, Criterion::Determinant] {
        for sources in [
            vec![good.clone(), useless.clone()],
            vec![useless.clone(), good.clone(), useless.clone()],
        ] {
            let ci = intersect(&sources, criterion).unwrap();
            assert!((&ci.mean - &good.0).norm() < 1e-6, "{criterion:?}: {}", ci.mean);
            assert!((&ci.covariance - &good.1).norm() < 1e-6 * good.1.norm());
        }
    }
}

#[test]
fn typed_errors() {
    assert!(matches!(intersect(&[], Criterion::Trace), Err(FusionError::Empty)));
    let a = (DVector::zeros(2), DMatrix::identity(2, 2));
    let bad = (DVector::zeros(2), -DMatrix::identity(2, 2));
    assert!(matches!(
        intersect(&[a.clone(), bad], Criterion::Trace),
        Err(FusionError::NotPositiveDefinite { .. })
    ));
    let short = (DVector::zeros(3), DMatrix::identity(3, 3));
    assert!(matches!(
        intersect(&[a.clone(), short], Criterion::Trace),
        Err(FusionError::Dimension { .. })
    ));
    assert!(intersect_with_weights(&[a.clone(), a.clone()], &[-1.0, 2.0]).is_err());
    assert!(intersect_with_weights(&[a.clone(), a], &[1.0]).is_err());
}
