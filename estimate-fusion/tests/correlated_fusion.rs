//! The algebra of the correlated fusion: Mirats Tur & Albores Borja 2007 eqs. 9-14 against the
//! Kalman gain, the Bar-Shalom–Campo gain and the N-source BLUE; the partial-state extension
//! against the stacked BLUE; the tangent-space BLUE on SE(2); typed errors.
#![allow(clippy::unwrap_used)]

use estimate_fusion::blue::{self, ManifoldOptions};
use estimate_fusion::{FusionError, correlated};
use estimate_manifold::{LieGroup, Manifold, SE2};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.sample::<f64, _>(StandardNormal))
}

/// A random SPD matrix `X Xᵀ + εI` of size n, reasonably conditioned.
fn random_spd(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let x = random_matrix(rng, n, n + 2);
    &x * x.transpose() / (n as f64) + DMatrix::identity(n, n) * 0.1
}

/// Splits a 2n × 2n joint covariance into (A, B, C).
fn blocks(joint: &DMatrix<f64>, n: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        joint.view((0, 0), (n, n)).into_owned(),
        joint.view((0, n), (n, n)).into_owned(),
        joint.view((n, n), (n, n)).into_owned(),
    )
}

fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

#[test]
fn zero_cross_covariance_gives_the_kalman_gain() {
    let mut rng = StdRng::seed_from_u64(1);
    for n in [1, 2, 3, 6] {
        for _ in 0..20 {
            let a = random_spd(&mut rng, n);
            let c = random_spd(&mut rng, n);
            let b = DMatrix::zeros(n, n);
            let g = correlated::gain(&a, &b, &c).unwrap();
            let kalman = (&a + &c).lu().solve(&a.transpose()).unwrap().transpose(); // A (A+C)⁻¹
            assert!((&g - &kalman).norm() < 1e-12, "n={n}: {}", (&g - &kalman).norm());
        }
    }
}

#[test]
fn gain_equals_bar_shalom_campo_on_random_joint_covariances() {
    let mut rng = StdRng::seed_from_u64(2);
    let mut worst = 0.0f64;
    for n in [1, 2, 3, 5] {
        for _ in 0..50 {
            let joint = random_spd(&mut rng, 2 * n);
            let (a, b, c) = blocks(&joint, n);
            let g = correlated::gain(&a, &b, &c).unwrap();
            let bsc = correlated::bar_shalom_campo_gain(&a, &b, &c).unwrap();
            worst = worst.max((&g - &bsc).norm());
        }
    }
    assert!(worst < 1e-12, "max |G − G_BSC| = {worst:e}");
}

#[test]
fn two_source_fusion_is_the_blue() {
    let mut rng = StdRng::seed_from_u64(3);
    for n in [1, 3, 4] {
        for _ in 0..30 {
            let joint = random_spd(&mut rng, 2 * n);
            let (a, b, c) = blocks(&joint, n);
            let p_od = DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal));
            let p_gps = DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal));
            let fused = correlated::fuse(&p_od, &a, &p_gps, &c, &b).unwrap();
            let blue = blue::fuse(&[p_od.clone(), p_gps.clone()], &joint).unwrap();
            assert!((&fused.mean - &blue.mean).norm() < 1e-12 * (1.0 + blue.mean.norm()));
            assert!((&fused.covariance - &blue.covariance).norm() < 1e-12);
            // Eq. 10: Ã is the Schur complement A − B C⁻¹ Bᵀ; eq. 9 at P^f = P^gps is P^od.
            let a_tilde = correlated::conditioned_covariance(&a, &b, &c).unwrap();
            let schur = &a - &b * c.clone().lu().solve(&b.transpose()).unwrap();
            assert!(rel(&a_tilde, &schur) < 1e-10);
            let tilde = correlated::conditioned_estimate(&p_od, &p_gps, &p_gps, &b, &c).unwrap();
            assert!((&tilde - &p_od).norm() < 1e-15);
        }
    }
}

#[test]
fn fused_covariance_is_never_larger_than_either_source() {
    let mut rng = StdRng::seed_from_u64(4);
    for _ in 0..50 {
        let joint = random_spd(&mut rng, 6);
        let (a, b, c) = blocks(&joint, 3);
        let z = DVector::zeros(3);
        let f = correlated::fuse(&z, &a, &z, &c, &b).unwrap();
        for source in [&a, &c] {
            let diff = source - &f.covariance;
            let min = diff.symmetric_eigenvalues().min();
            assert!(min > -1e-10, "source − fused has eigenvalue {min}");
        }
    }
}

#[test]
fn uncorrelated_n_source_blue_is_the_sequential_kalman_update() {
    let mut rng = StdRng::seed_from_u64(5);
    for n in [1, 3] {
        for count in [2, 3, 5] {
            let covs: Vec<_> = (0..count).map(|_| random_spd(&mut rng, n)).collect();
            let zs: Vec<_> = (0..count)
                .map(|_| DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal)))
                .collect();
            let mut joint = DMatrix::zeros(n * count, n * count);
            for (i, c) in covs.iter().enumerate() {
                joint.view_mut((i * n, i * n), (n, n)).copy_from(c);
            }
            let fused = blue::fuse(&zs, &joint).unwrap();
            // Sequential Kalman: x = z_0, P = C_0; then x += K (z_i − x), P = (I − K) P.
            let mut x = zs[0].clone();
            let mut p = covs[0].clone();
            for i in 1..count {
                let s = &p + &covs[i];
                let k = s.lu().solve(&p.transpose()).unwrap().transpose();
                x = &x + &k * (&zs[i] - &x);
                p = (DMatrix::identity(n, n) - &k) * &p;
            }
            assert!((&fused.mean - &x).norm() < 1e-12 * (1.0 + x.norm()), "n={n} N={count}");
            assert!((&fused.covariance - &p).norm() < 1e-12 * (1.0 + p.norm()));
        }
    }
}

#[test]
fn partial_state_fusion_is_the_stacked_blue() {
    let mut rng = StdRng::seed_from_u64(6);
    let (n, m) = (3, 2);
    for _ in 0..50 {
        let joint = random_spd(&mut rng, n + m);
        let a = joint.view((0, 0), (n, n)).into_owned();
        let b = joint.view((0, n), (n, m)).into_owned();
        let c = joint.view((n, n), (m, m)).into_owned();
        let h = random_matrix(&mut rng, m, n);
        let x_od = DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal));
        let z = DVector::from_fn(m, |_, _| rng.sample::<f64, _>(StandardNormal));
        let innovation = &z - &h * &x_od;
        let upd = correlated::fuse_observed(&a, &b, &c, &h, &innovation).unwrap();
        // Stacked BLUE: [x_od; z] = [I; H] x + e.
        let mut stacked_z = DVector::zeros(n + m);
        stacked_z.rows_mut(0, n).copy_from(&x_od);
        stacked_z.rows_mut(n, m).copy_from(&z);
        let mut hs = DMatrix::zeros(n + m, n);
        hs.view_mut((0, 0), (n, n)).fill_with_identity();
        hs.view_mut((n, 0), (m, n)).copy_from(&h);
        let blue = blue::fuse_observed(&stacked_z, &hs, &joint).unwrap();
        assert!((&x_od + &upd.step - &blue.mean).norm() < 1e-11 * (1.0 + blue.mean.norm()));
        assert!(rel(&upd.covariance, &blue.covariance) < 1e-11);
    }
    // With H = I it is eqs. 11-14.
    let joint = random_spd(&mut rng, 6);
    let (a, b, c) = blocks(&joint, 3);
    let x = DVector::from_vec(vec![1.0, 2.0, 0.3]);
    let z = DVector::from_vec(vec![1.5, 1.7, 0.1]);
    let upd = correlated::fuse_observed(&a, &b, &c, &DMatrix::identity(3, 3), &(&z - &x)).unwrap();
    let f = correlated::fuse(&x, &a, &z, &c, &b).unwrap();
    assert!((&x + &upd.step - &f.mean).norm() < 1e-12);
    assert!((&upd.covariance - &f.covariance).norm() < 1e-12);
    assert!((&upd.gain - &f.gain).norm() < 1e-12);
}

#[test]
fn manifold_blue_is_a_fixed_point_and_exact_for_identical_estimates() {
    let joint = {
        let mut rng = StdRng::seed_from_u64(7);
        random_spd(&mut rng, 6)
    };
    let x = SE2::new(1.0, -2.0, 0.7);
    let (fused, cov) =
        blue::fuse_manifold::<SE2, 3>(&[x, x], &joint, ManifoldOptions::default()).unwrap();
    assert!(fused.minus(&x).norm() < 1e-12);
    let (_, _, c) = blocks(&joint, 3);
    assert!(cov.norm() <= c.norm() * 10.0);

    // Two nearby poses: at the fixed point the tangent BLUE is zero.
    let z1 = SE2::new(1.0, 2.0, 0.3);
    let z2 = z1.compose(&SE2::exp(&nalgebra::Vector3::new(0.2, -0.1, 0.15)));
    let (fused, _) =
        blue::fuse_manifold::<SE2, 3>(&[z1, z2], &joint, ManifoldOptions::default()).unwrap();
    let t = [
        DVector::from_column_slice(z1.minus(&fused).as_slice()),
        DVector::from_column_slice(z2.minus(&fused).as_slice()),
    ];
    let step = blue::fuse(&t, &joint).unwrap().mean;
    assert!(step.norm() < 1e-10, "{step}");
}

#[test]
fn typed_errors() {
    let z = [DVector::from_element(2, 1.0), DVector::from_element(2, 2.0)];
    // Σ not PD.
    let bad = -DMatrix::<f64>::identity(4, 4);
    assert!(matches!(
        blue::fuse(&z, &bad),
        Err(FusionError::NotPositiveDefinite { .. })
    ));
    // NaN.
    let mut nan = DMatrix::<f64>::identity(4, 4);
    nan[(1, 2)] = f64::NAN;
    assert!(matches!(blue::fuse(&z, &nan), Err(FusionError::NonFinite { .. })));
    // Dimension.
    assert!(matches!(
        blue::fuse(&z, &DMatrix::identity(3, 3)),
        Err(FusionError::Dimension { .. })
    ));
    assert!(matches!(
        blue::fuse(&[DVector::zeros(2), DVector::zeros(3)], &DMatrix::identity(5, 5)),
        Err(FusionError::Dimension { .. })
    ));
    assert!(matches!(blue::fuse(&[], &DMatrix::identity(0, 0)), Err(FusionError::Empty)));
    // A joint covariance that is not PD although the blocks are (|correlation| > 1).
    let a = DMatrix::identity(2, 2);
    let b = DMatrix::identity(2, 2) * 2.0;
    assert!(correlated::gain(&a, &b, &a).is_err());
    let e = correlated::fuse(&DVector::zeros(3), &a, &DVector::zeros(2), &a, &b);
    assert!(matches!(e, Err(FusionError::Dimension { .. })));
    // Errors display a message.
    assert!(!blue::fuse(&z, &bad).unwrap_err().to_string().is_empty());
}
