//! Monte Carlo tests of `sample_gaussian` and the uniform rotation samplers.
#![allow(clippy::unwrap_used)]

use core::f64::consts::PI;

use estimate_manifold::nalgebra::{Matrix3, SMatrix, Vector3, Vector6};
use estimate_manifold::{
    LieGroup, Manifold, ManifoldError, SE3, SO2, SO3, UniformRotation, sample_gaussian,
};
use rand::SeedableRng;
use rand::rngs::StdRng;

const N: usize = 20_000;

/// A dense, well-conditioned 6×6 covariance with rotational standard deviations of ~0.2 rad.
fn covariance() -> SMatrix<f64, 6, 6> {
    let a = SMatrix::<f64, 6, 6>::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.05 - 0.1);
    let d = SMatrix::<f64, 6, 6>::from_diagonal(&Vector6::new(0.5, 0.2, 0.3, 0.04, 0.02, 0.03));
    a * a.transpose() * 0.1 + d
}

#[test]
fn gaussian_on_se3_has_the_given_covariance() {
    let mean = SE3::from_parts(SO3::from_rpy(0.3, -1.0, 2.5), Vector3::new(1.0, -2.0, 0.5));
    let sigma = covariance();
    let mut rng = StdRng::seed_from_u64(42);
    let mut sum = Vector6::zeros();
    let mut outer = SMatrix::<f64, 6, 6>::zeros();
    for _ in 0..N {
        let x = sample_gaussian(&mean, &sigma, &mut rng).unwrap();
        let d = x.minus(&mean);
        sum += d;
        outer += d * d.transpose();
    }
    let n = N as f64;
    let m = sum / n;
    let s = (outer - m * m.transpose() * n) / (n - 1.0);
    // Every entry within 5% of the scale sqrt(Σᵢᵢ Σⱼⱼ), and the whole matrix within 5% in the
    // Frobenius norm; the mean within a few standard errors of zero.
    for i in 0..6 {
        for j in 0..6 {
            let scale = (sigma[(i, i)] * sigma[(j, j)]).sqrt();
            let e = (s[(i, j)] - sigma[(i, j)]).abs() / scale;
            assert!(e < 0.05, "entry ({i}, {j}): sample {} vs {}", s[(i, j)], sigma[(i, j)]);
        }
        let diag = (s[(i, i)] - sigma[(i, i)]).abs() / sigma[(i, i)];
        assert!(diag < 0.05, "variance {i}: {} vs {}", s[(i, i)], sigma[(i, i)]);
        assert!(m[i].abs() < 5.0 * (sigma[(i, i)] / n).sqrt(), "mean {i} = {}", m[i]);
    }
    assert!((s - sigma).norm() / sigma.norm() < 0.05);
}

#[test]
fn gaussian_on_so3_is_seeded_and_centred() {
    let mean = SO3::from_rpy(0.1, 0.2, 0.3);
    let sigma = Matrix3::new(0.01, 0.002, 0.0, 0.002, 0.02, 0.001, 0.0, 0.001, 0.015);
    let a = sample_gaussian(&mean, &sigma, &mut StdRng::seed_from_u64(1)).unwrap();
    let b = sample_gaussian(&mean, &sigma, &mut StdRng::seed_from_u64(1)).unwrap();
    assert_eq!(a, b);
    // A dynamically typed RNG works too (R: ?Sized).
    let mut boxed: Box<dyn rand::RngCore> = Box::new(StdRng::seed_from_u64(3));
    let c = sample_gaussian(&mean, &sigma, boxed.as_mut()).unwrap();
    assert!(c.minus(&mean).norm() < 1.0);
}

#[test]
fn invalid_covariances_are_rejected() {
    let mean = SO3::identity();
    let mut rng = StdRng::seed_from_u64(0);
    let is_not_pd = |r: Result<SO3, ManifoldError>| matches!(r, Err(ManifoldError::NotPositiveDefinite { .. }));

    let mut nan = Matrix3::identity();
    nan[(1, 1)] = f64::NAN;
    assert!(is_not_pd(sample_gaussian(&mean, &nan, &mut rng)));
    let mut inf = Matrix3::identity();
    inf[(0, 2)] = f64::INFINITY;
    assert!(is_not_pd(sample_gaussian(&mean, &inf, &mut rng)));

    let mut asym = Matrix3::identity();
    asym[(0, 1)] = 0.1;
    assert!(is_not_pd(sample_gaussian(&mean, &asym, &mut rng)));
    // Asymmetry below the relative 1e-9 tolerance is accepted.
    let mut nearly = Matrix3::identity();
    nearly[(0, 1)] = 1e-12;
    assert!(sample_gaussian(&mean, &nearly, &mut rng).is_ok());

    let indefinite = Matrix3::from_diagonal(&Vector3::new(1.0, -0.1, 1.0));
    assert!(is_not_pd(sample_gaussian(&mean, &indefinite, &mut rng)));
    let singular = Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 1.0));
    assert!(is_not_pd(sample_gaussian(&mean, &singular, &mut rng)));
    assert!(is_not_pd(sample_gaussian(&mean, &Matrix3::zeros(), &mut rng)));
    let e = sample_gaussian(&mean, &asym, &mut rng).unwrap_err();
    assert!(e.to_string().contains("symmetric"), "{e}");
}

/// The Kolmogorov–Smirnov statistic of `samples` against the CDF `cdf`.
fn ks_statistic(mut samples: Vec<f64>, cdf: impl Fn(f64) -> f64) -> f64 {
    samples.sort_by(f64::total_cmp);
    let n = samples.len() as f64;
    samples
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let f = cdf(x);
            (f - i as f64 / n).abs().max(((i + 1) as f64 / n - f).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn uniform_so3_is_haar() {
    let mut rng = StdRng::seed_from_u64(2024);
    let mut mean = Matrix3::zeros();
    let mut angles = Vec::with_capacity(N);
    for _ in 0..N {
        let r = SO3::sample_uniform(&mut rng);
        assert!((r.quaternion().into_inner().norm() - 1.0).abs() < 1e-15);
        mean += r.matrix();
        angles.push(r.angle());
    }
    mean /= N as f64;
    for v in mean.iter() {
        assert!(v.abs() < 0.02, "mean rotation matrix {mean}");
    }
    // The angle of a Haar-random rotation has density (1 − cos θ)/π, CDF (θ − sin θ)/π.
    let ks = ks_statistic(angles, |t| (t - t.sin()) / PI);
    assert!(ks < 0.015, "KS statistic {ks}");
    println!("uniform SO3: KS = {ks:.4}, max |mean R| = {:.4}", mean.amax());
}

#[test]
fn uniform_so2_is_uniform() {
    let mut rng = StdRng::seed_from_u64(7);
    let angles: Vec<f64> = (0..N).map(|_| SO2::sample_uniform(&mut rng).log()[0]).collect();
    assert!(angles.iter().all(|a| (-PI..=PI).contains(a)));
    let ks = ks_statistic(angles, |t| (t + PI) / (2.0 * PI));
    assert!(ks < 0.015, "KS statistic {ks}");
}
