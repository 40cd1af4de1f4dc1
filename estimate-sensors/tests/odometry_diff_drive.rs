//! Differential drive: Jacobians by finite differences, exact moments against the paper's
//! k1..k5 grouping, both cross-covariance routes, and Monte Carlo checks of every covariance.
#![allow(clippy::unwrap_used)]

use estimate_sensors::odometry::TwoTrackModel;
use estimate_sensors::odometry::diff_drive::{DiffDrive, Integration, WheelReading};
use estimate_sensors::odometry::exact_moments::{
    cross_covariance_eigen, cross_covariance_stein, increment_moments, paper_moments,
};
use estimate_sensors::odometry::{CovarianceMode, PoseWithCovariance, WheelNoise};
use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

fn sample_cov(samples: &[Vector3<f64>]) -> (Vector3<f64>, Matrix3<f64>) {
    let n = samples.len() as f64;
    let mean = samples.iter().fold(Vector3::zeros(), |a, s| a + s) / n;
    let cov = samples.iter().fold(Matrix3::zeros(), |a, s| {
        a + (s - mean) * (s - mean).transpose()
    }) / (n - 1.0);
    (mean, cov)
}

fn frob_rel(model: &Matrix3<f64>, mc: &Matrix3<f64>) -> f64 {
    (model - mc).norm() / mc.norm()
}

fn gaussian3<R: Rng>(rng: &mut R, mean: &Vector3<f64>, cov: &Matrix3<f64>) -> Vector3<f64> {
    let l = cov.cholesky().unwrap().l();
    let z = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
    mean + l * z
}

fn models() -> Vec<DiffDrive> {
    let noise = WheelNoise::new(4e-4, 2e-3).unwrap();
    vec![
        DiffDrive::new(0.45).unwrap().with_noise(noise),
        DiffDrive::new(0.45)
            .unwrap()
            .with_noise(noise)
            .with_integration(Integration::Euler),
    ]
}

#[test]
fn jacobians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(1);
    for model in models() {
        for _ in 0..50 {
            let pose = Vector3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-3.0..3.0),
            );
            let r = WheelReading::new(rng.random_range(-0.3..0.5), rng.random_range(-0.3..0.5));
            let h = 1e-6;
            let f = model.jacobian_pose(&pose, &r);
            let mut fnum = Matrix3::zeros();
            for j in 0..3 {
                let mut e = Vector3::zeros();
                e[j] = h;
                let d = (model.propagate(&(pose + e), &r) - model.propagate(&(pose - e), &r))
                    / (2.0 * h);
                fnum.set_column(j, &d);
            }
            let g = model.jacobian_input(&pose, &r);
            let mut gnum = nalgebra::Matrix3x2::zeros();
            for j in 0..2 {
                let mut e = Vector2::zeros();
                e[j] = h;
                let rp = WheelReading::new(r.right + e[0], r.left + e[1]);
                let rm = WheelReading::new(r.right - e[0], r.left - e[1]);
                let d = (model.propagate(&pose, &rp) - model.propagate(&pose, &rm)) / (2.0 * h);
                gnum.set_column(j, &d);
            }
            let ef = rel_err(
                &DMatrix::from_column_slice(3, 3, f.as_slice()),
                &DMatrix::from_column_slice(3, 3, fnum.as_slice()),
            );
            let eg = rel_err(
                &DMatrix::from_column_slice(3, 2, g.as_slice()),
                &DMatrix::from_column_slice(3, 2, gnum.as_slice()),
            );
            assert!(ef < 1e-6, "F rel err {ef}");
            assert!(eg < 1e-6, "G rel err {eg}");
        }
    }
}

#[test]
fn general_moments_reduce_to_the_paper_grouping() {
    let mut rng = StdRng::seed_from_u64(2);
    let model = models()[1];
    for _ in 0..100 {
        let r = WheelReading::new(rng.random_range(-0.3..0.5), rng.random_range(-0.3..0.5));
        let step = model.wheel_step(&r);
        let th = rng.random_range(-3.0..3.0);
        let var = rng.random_range(0.0..1.0);
        let a = paper_moments(&step, th, var);
        let b = increment_moments(&step, th, var);
        assert!((a.second - b.second).norm() < 1e-14);
        assert!((a.mean - b.mean).norm() < 1e-14);
    }
}

#[test]
fn stein_and_eigen_cross_covariances_agree() {
    let mut rng = StdRng::seed_from_u64(3);
    for model in models() {
        for _ in 0..100 {
            let r = WheelReading::new(rng.random_range(-0.3..0.5), rng.random_range(-0.3..0.5));
            let step = model.wheel_step(&r);
            let a = Matrix3::from_fn(|_, _| rng.random_range(-0.5..0.5));
            let cov = a * a.transpose() + Matrix3::identity() * 1e-3;
            let th = rng.random_range(-3.0..3.0);
            let s = cross_covariance_stein(&step, th, &cov);
            let e = cross_covariance_eigen(&step, th, &cov);
            assert!((s - e).norm() <= 1e-12 * (1.0 + s.norm()), "{s} vs {e}");
        }
    }
}

/// Monte Carlo of the increment in the previous frame: each mode against its own sampler.
#[test]
fn increment_covariance_matches_monte_carlo() {
    let mut rng = StdRng::seed_from_u64(4);
    let n = 20_000;
    for base in models() {
        for mode in [CovarianceMode::ExactMoments, CovarianceMode::Linearised] {
            let model = base.with_covariance(mode);
            for r in [
                WheelReading::new(0.30, 0.22),
                WheelReading::new(0.5, -0.1),
                WheelReading::new(0.2, 0.2),
            ] {
                let samples: Vec<_> = (0..n)
                    .map(|_| model.increment(&model.sample_reading(&r, &mut rng)))
                    .collect();
                let (mean, mc) = sample_cov(&samples);
                let claimed = model.increment_covariance(&r);
                let e = frob_rel(&claimed, &mc);
                assert!(
                    e < 0.05,
                    "{mode:?} {:?} {r:?}: rel {e}\n{claimed}\n{mc}",
                    model.integration
                );
                if mode == CovarianceMode::ExactMoments {
                    let m = model.increment_moments(&r, 0.0, 0.0).mean;
                    for i in 0..3 {
                        assert!(
                            (m[i] - mean[i]).abs() < 4.0 * (mc[(i, i)] / n as f64).sqrt() + 1e-12
                        );
                    }
                }
            }
        }
    }
}

/// One step from a previous pose with a LARGE heading uncertainty (σ_θ = 0.8 rad): the exact
/// moments (eqs. 1-3, 22-28, with the cross terms) match Monte Carlo; first-order propagation
/// does not.
#[test]
fn large_heading_uncertainty_exact_vs_linearised_vs_monte_carlo() {
    let mut rng = StdRng::seed_from_u64(5);
    let n = 40_000;
    let prev = PoseWithCovariance {
        mean: Vector3::new(1.0, -2.0, 0.6),
        covariance: Matrix3::new(0.04, 0.01, 0.05, 0.01, 0.03, -0.04, 0.05, -0.04, 0.64),
    };
    let r = WheelReading::new(1.1, 0.9);
    for base in models() {
        let exact = base.with_covariance(CovarianceMode::ExactMoments);
        let lin = base.with_covariance(CovarianceMode::Linearised);
        let samples: Vec<_> = (0..n)
            .map(|_| {
                let p = gaussian3(&mut rng, &prev.mean, &prev.covariance);
                exact.propagate(&p, &exact.sample_reading(&r, &mut rng))
            })
            .collect();
        let (mc_mean, mc_cov) = sample_cov(&samples);
        let pe = exact.propagate_with_covariance(&prev, &r).unwrap();
        let pl = lin.propagate_with_covariance(&prev, &r).unwrap();
        let ee = frob_rel(&pe.covariance, &mc_cov);
        let el = frob_rel(&pl.covariance, &mc_cov);
        println!(
            "integration {:?}, sigma_theta = 0.8 rad, {n} samples",
            exact.integration
        );
        println!(
            "  Monte Carlo mean {:.5?}\n  exact mean (eq. 28) {:.5?}\n  linearised mean {:.5?}",
            mc_mean.as_slice(),
            pe.mean.as_slice(),
            pl.mean.as_slice()
        );
        println!(
            "  Monte Carlo cov{mc_cov:.5}  exact-moments cov (rel Frobenius err {ee:.4}){:.5}  linearised cov (rel Frobenius err {el:.4}){:.5}",
            pe.covariance, pl.covariance
        );
        assert!(ee < 0.05, "exact rel err {ee}");
        assert!(
            el > 0.15,
            "linearised should be measurably wrong, rel err {el}"
        );
        for i in 0..3 {
            let se = (mc_cov[(i, i)] / n as f64).sqrt();
            assert!((pe.mean[i] - mc_mean[i]).abs() < 4.0 * se, "mean {i}");
        }
        // The nominal (linearised) mean is off by many standard errors in x/y.
        let off = (pl.mean - mc_mean).xy().norm() / (mc_cov[(0, 0)] / n as f64).sqrt();
        assert!(off > 10.0);
    }
}

/// Several exact steps chained with the recursion of eqs. 1-3 against Monte Carlo of the
/// same chain (small heading uncertainty, where the Gaussian closure is accurate).
#[test]
fn chained_recursion_matches_monte_carlo() {
    let mut rng = StdRng::seed_from_u64(6);
    let n = 20_000;
    let model = models()[0];
    let readings = [
        WheelReading::new(0.3, 0.25),
        WheelReading::new(0.3, 0.3),
        WheelReading::new(0.2, 0.35),
        WheelReading::new(0.4, 0.3),
    ];
    let start = PoseWithCovariance {
        mean: Vector3::new(0.0, 0.0, 0.2),
        covariance: Matrix3::from_diagonal(&Vector3::new(1e-3, 1e-3, 4e-3)),
    };
    let mut est = start;
    for r in &readings {
        est = model.propagate_with_covariance(&est, r).unwrap();
    }
    let samples: Vec<_> = (0..n)
        .map(|_| {
            let mut p = gaussian3(&mut rng, &start.mean, &start.covariance);
            for r in &readings {
                p = model.propagate(&p, &model.sample_reading(r, &mut rng));
            }
            p
        })
        .collect();
    let (_, mc) = sample_cov(&samples);
    let e = frob_rel(&est.covariance, &mc);
    assert!(e < 0.05, "chained rel err {e}\n{}\n{mc}", est.covariance);
}

#[test]
fn sampler_inverts_the_kinematics() {
    let model = models()[0].with_noise(WheelNoise::new(0.0, 0.0).unwrap());
    let prev = Vector3::new(1.0, 2.0, 0.4);
    let r = WheelReading::new(0.31, 0.17);
    let next = model.propagate(&prev, &r);
    let mut rng = StdRng::seed_from_u64(7);
    let back = model.sample_increment(&prev, &next, &mut rng);
    assert!((back.right - r.right).abs() < 1e-12 && (back.left - r.left).abs() < 1e-12);
    let sp = WheelReading::from_speeds(0.5, 0.4, 0.1);
    assert!((sp.right - 0.05).abs() < 1e-15);
}

#[test]
fn bad_parameters_are_typed_errors() {
    assert!(DiffDrive::new(0.0).is_err());
    assert!(DiffDrive::new(f64::NAN).is_err());
    assert!(WheelNoise::new(-1.0, 0.0).is_err());
    let m = models()[0];
    let prev = PoseWithCovariance {
        mean: Vector3::zeros(),
        covariance: Matrix3::zeros(),
    };
    assert!(
        m.propagate_with_covariance(&prev, &WheelReading::new(f64::INFINITY, 0.0))
            .is_err()
    );
}

/// Eqs. 1-3 decomposition `Σ + cov[ΔP] + C + Cᵀ` reproduces the propagated covariance in both
/// modes (in linearised mode with the first-order world-frame cov[ΔP] = (F−I)Σ(F−I)ᵀ + GQGᵀ).
#[test]
fn covariance_decomposition_of_eqs_1_to_3() {
    let prev = PoseWithCovariance {
        mean: Vector3::new(0.3, 0.1, -0.7),
        covariance: Matrix3::new(0.02, 0.005, 0.01, 0.005, 0.03, -0.02, 0.01, -0.02, 0.09),
    };
    let r = WheelReading::new(0.4, 0.3);
    for base in models() {
        let ex = base.with_covariance(CovarianceMode::ExactMoments);
        let c = ex.cross_covariance(&prev, &r);
        let m = ex.increment_moments(&r, prev.mean.z, prev.covariance[(2, 2)]);
        let total = prev.covariance + m.covariance + c + c.transpose();
        let p = ex.propagate_with_covariance(&prev, &r).unwrap();
        assert!((total - p.covariance).norm() < 1e-14);
        let lin = base.with_covariance(CovarianceMode::Linearised);
        let f = lin.jacobian_pose(&prev.mean, &r);
        let g = lin.jacobian_input(&prev.mean, &r);
        let fm = f - Matrix3::identity();
        let cov_dp =
            fm * prev.covariance * fm.transpose() + g * lin.input_covariance(&r) * g.transpose();
        let c = lin.cross_covariance(&prev, &r);
        let total = prev.covariance + cov_dp + c + c.transpose();
        let p = lin.propagate_with_covariance(&prev, &r).unwrap();
        assert!((total - p.covariance).norm() < 1e-14);
        // wheel speeds × dt
        let gs = lin.jacobian_speeds(&prev.mean, &WheelReading::from_speeds(4.0, 3.0, 0.1), 0.1);
        assert!((gs - g * 0.1).norm() < 1e-15);
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// The paper's eigen-decomposition route and the Stein closed form agree on random
    /// covariances, headings and readings.
    #[test]
    fn cross_covariance_routes_agree(
        r in -0.5f64..0.8, l in -0.5f64..0.8, th in -3.2f64..3.2,
        a in proptest::array::uniform9(-0.6f64..0.6), midpoint in proptest::bool::ANY,
    ) {
        let a = Matrix3::from_row_slice(&a);
        let cov = a * a.transpose() + Matrix3::identity() * 1e-4;
        let model = if midpoint { models()[0] } else { models()[1] };
        let step = model.wheel_step(&WheelReading::new(r, l));
        let s = cross_covariance_stein(&step, th, &cov);
        let e = cross_covariance_eigen(&step, th, &cov);
        proptest::prop_assert!((s - e).norm() <= 1e-12 * (1.0 + s.norm()));
    }
}

#[test]
fn sampled_trajectory_dead_reckons_back_to_the_truth() {
    let model = models()[0];
    let exact = model.with_noise(WheelNoise::new(0.0, 0.0).unwrap());
    let truth: Vec<Vector3<f64>> = (0..50)
        .scan(Vector3::new(0.0, 0.0, 0.0), |p, k| {
            let r = WheelReading::new(0.1 + 0.02 * (k as f64 * 0.3).sin(), 0.1);
            let out = *p;
            *p = exact.propagate(p, &r);
            Some(out)
        })
        .collect();
    let mut rng = StdRng::seed_from_u64(8);
    let clean = exact.sample_trajectory(&truth, &mut rng);
    assert_eq!(clean.len(), truth.len() - 1);
    let end = clean.iter().fold(truth[0], |p, r| exact.propagate(&p, r));
    assert!((end - truth[truth.len() - 1]).norm() < 1e-9);
    // Seeded: the same seed gives the same noisy readings.
    let a = model.sample_trajectory(&truth, &mut StdRng::seed_from_u64(9));
    let b = model.sample_trajectory(&truth, &mut StdRng::seed_from_u64(9));
    assert_eq!(a, b);
    assert_ne!(a, clean);
}
