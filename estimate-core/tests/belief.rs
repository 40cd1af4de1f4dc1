//! Belief: checked construction, Mahalanobis distance, sampling (agreement with
//! `estimate_manifold::sample_gaussian` and a Monte Carlo covariance check).
#![allow(clippy::unwrap_used)]

use approx::assert_relative_eq;
use estimate_core::{Belief, NoiseError};
use estimate_manifold::{LieGroup, Manifold, SE2, SE3, sample_gaussian};
use nalgebra::{Matrix3, Matrix6, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn cov3() -> Matrix3<f64> {
    Matrix3::new(0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.01)
}

#[test]
fn construction_rejects_bad_covariances() {
    let mut c = cov3();
    c[(2, 1)] = f64::NAN;
    assert!(matches!(
        Belief::new(SE2::identity(), c),
        Err(NoiseError::NonFinite { row: 2, col: 1, .. })
    ));
    let mut c = cov3();
    c[(0, 1)] += 1e-3;
    assert!(matches!(
        Belief::new(SE2::identity(), c),
        Err(NoiseError::NotSymmetric { .. })
    ));
    let c = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
    assert!(matches!(
        Belief::new(SE2::identity(), c),
        Err(NoiseError::NotPositiveDefinite { pivot: 1, .. })
    ));
    assert!(matches!(
        Belief::new(SE2::identity(), Matrix3::zeros()),
        Err(NoiseError::NotPositiveDefinite { pivot: 0, .. })
    ));
    // Rounding-level asymmetry is accepted and symmetrised.
    let mut c = cov3();
    c[(0, 1)] += 1e-15;
    let b = Belief::new(SE2::identity(), c).unwrap();
    assert_eq!(b.covariance()[(0, 1)], b.covariance()[(1, 0)]);
}

#[test]
fn accessors_and_mahalanobis() {
    let mean = SE2::new(1.0, 2.0, 0.5);
    let b = Belief::new(mean, cov3()).unwrap();
    assert_eq!(b.mean(), &mean);
    assert_eq!(b.covariance(), &cov3());
    let l = b.cholesky_factor();
    assert_relative_eq!(l * l.transpose(), cov3(), epsilon = 1e-15);
    assert_relative_eq!(
        b.information(),
        cov3().try_inverse().unwrap(),
        max_relative = 1e-10
    );
    assert_eq!(b.mahalanobis_squared(&mean), 0.0);
    let xi = Vector3::new(0.1, -0.2, 0.05);
    let x = mean.plus(&xi);
    let expected = (xi.transpose() * cov3().try_inverse().unwrap() * xi)[(0, 0)];
    assert_relative_eq!(b.mahalanobis_squared(&x), expected, max_relative = 1e-9);
    let (m, c) = b.into_parts();
    assert_eq!((m, c), (mean, cov3()));
}

#[test]
fn sample_is_sample_gaussian_with_the_same_rng() {
    let mean = SE2::new(1.0, 2.0, 0.5);
    let b = Belief::new(mean, cov3()).unwrap();
    let (mut r1, mut r2) = (StdRng::seed_from_u64(9), StdRng::seed_from_u64(9));
    for _ in 0..10 {
        let ours = b.sample(&mut r1);
        let theirs = sample_gaussian(&mean, &cov3(), &mut r2).unwrap();
        assert_relative_eq!(ours.minus(&theirs), Vector3::zeros(), epsilon = 1e-12);
    }
}

#[test]
fn samples_have_the_claimed_covariance() {
    let mean = SE3::exp(&nalgebra::Vector6::new(1.0, -2.0, 0.5, 0.3, -0.2, 1.1));
    let a = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.01);
    let cov = a * a.transpose() + Matrix6::identity() * 0.01;
    let b = Belief::new(mean, cov).unwrap();
    let mut rng = StdRng::seed_from_u64(11);
    let n = 10_000;
    let mut sum = Matrix6::zeros();
    let mut d2 = 0.0;
    for _ in 0..n {
        let x = b.sample(&mut rng);
        let xi = x.minus(&mean);
        sum += xi * xi.transpose();
        d2 += b.mahalanobis_squared(&x);
    }
    let sample_cov = sum / f64::from(n);
    // Whitened sample covariance within 5% of I, and E[d²] = 6 (χ²₆ mean).
    let l_inv = b.cholesky_factor().try_inverse().unwrap();
    let white = l_inv * sample_cov * l_inv.transpose();
    assert!((white - Matrix6::identity()).amax() < 0.05, "{white}");
    assert_relative_eq!(d2 / f64::from(n), 6.0, max_relative = 0.05);
}
