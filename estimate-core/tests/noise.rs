//! Noise models: constructor agreement, every error class, whitening by Monte Carlo, config.
#![allow(clippy::unwrap_used)]

use approx::assert_relative_eq;
use estimate_core::{Diagonal, Gaussian, Isotropic, NoiseConfig, NoiseError, NoiseModel};
use nalgebra::{DMatrix, DVector, Matrix3, dmatrix, dvector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// A random symmetric positive definite matrix `A Aᵀ + ½ I`.
fn random_spd(n: usize, rng: &mut StdRng) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    &a * a.transpose() + DMatrix::identity(n, n) * 0.5
}

fn random_vector(n: usize, rng: &mut StdRng) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.random_range(-2.0..2.0))
}

fn whitened(noise: &dyn NoiseModel, r: &DVector<f64>) -> DVector<f64> {
    let mut w = r.clone();
    noise.whiten(&mut w);
    w
}

#[test]
fn covariance_information_and_sqrt_information_agree() {
    let mut rng = StdRng::seed_from_u64(1);
    for n in 1..=6 {
        let cov = random_spd(n, &mut rng);
        let info = cov.clone().try_inverse().unwrap();
        let from_cov = Gaussian::from_covariance(&cov.clone()).unwrap();
        let from_info = Gaussian::from_information(&info.clone()).unwrap();
        let from_sqrt = Gaussian::from_sqrt_information(from_cov.sqrt_information()).unwrap();

        let r = from_cov.sqrt_information();
        // Upper triangular with a positive diagonal, and Rᵀ R = Σ⁻¹.
        for i in 0..n {
            assert!(r[(i, i)] > 0.0);
            for j in 0..i {
                assert_eq!(r[(i, j)], 0.0);
            }
        }
        assert_relative_eq!(
            r.transpose() * &r,
            info,
            epsilon = 1e-9,
            max_relative = 1e-9
        );
        // The upper Cholesky factor of Ω is unique: all three give the same R.
        assert_relative_eq!(
            r,
            from_info.sqrt_information(),
            epsilon = 1e-9,
            max_relative = 1e-8
        );
        assert_relative_eq!(r, from_sqrt.sqrt_information(), epsilon = 1e-12);

        for model in [&from_cov, &from_info, &from_sqrt] {
            assert_eq!(model.dim(), n);
            assert_relative_eq!(model.covariance(), cov, epsilon = 1e-9, max_relative = 1e-8);
            assert_relative_eq!(
                model.information(),
                info,
                epsilon = 1e-9,
                max_relative = 1e-8
            );
            for _ in 0..5 {
                let v = random_vector(n, &mut rng);
                let expected = (v.transpose() * &info * &v)[(0, 0)];
                assert_relative_eq!(model.squared_mahalanobis(&v), expected, max_relative = 1e-9);
                assert_relative_eq!(model.mahalanobis(&v), expected.sqrt(), max_relative = 1e-9);
                assert_relative_eq!(whitened(model, &v), &r * &v, epsilon = 1e-9);
                let mut j = DMatrix::from_fn(n, 3, |_, _| rng.random_range(-1.0..1.0));
                let expected_j = &r * &j;
                model.whiten_jacobian(&mut j);
                assert_relative_eq!(j, expected_j, epsilon = 1e-9);
            }
        }
    }
}

#[test]
fn hand_computed_sqrt_information() {
    // Ω = [[4, 2], [2, 5]] = Rᵀ R with R = [[2, 1], [0, 2]].
    let g = Gaussian::from_information(&dmatrix![4.0, 2.0; 2.0, 5.0]).unwrap();
    assert_relative_eq!(
        g.sqrt_information(),
        dmatrix![2.0, 1.0; 0.0, 2.0],
        epsilon = 1e-12
    );
    assert_relative_eq!(
        whitened(&g, &dvector![1.0, 1.0]),
        dvector![3.0, 2.0],
        epsilon = 1e-12
    );
    // And from the covariance Ω⁻¹ = [[5, -2], [-2, 4]] / 16.
    let g = Gaussian::from_covariance(&(dmatrix![5.0, -2.0; -2.0, 4.0] / 16.0)).unwrap();
    assert_relative_eq!(
        g.sqrt_information(),
        dmatrix![2.0, 1.0; 0.0, 2.0],
        epsilon = 1e-12
    );
}

#[test]
fn fixed_size_constructors_match() {
    let cov = Matrix3::new(0.5, 0.1, 0.0, 0.1, 0.3, 0.05, 0.0, 0.05, 0.2);
    let fixed = Gaussian::from_covariance_fixed(cov).unwrap();
    let dynamic =
        Gaussian::from_covariance(&DMatrix::from_column_slice(3, 3, cov.as_slice())).unwrap();
    assert_eq!(fixed, dynamic);
    let info = Gaussian::from_information_fixed(cov.try_inverse().unwrap()).unwrap();
    assert_relative_eq!(
        info.sqrt_information(),
        fixed.sqrt_information(),
        epsilon = 1e-9
    );
}

#[test]
fn diagonal_and_isotropic_agree_with_gaussian() {
    let sigmas = [0.5, 2.0, 0.1];
    let variances: Vec<f64> = sigmas.iter().map(|s| s * s).collect();
    let precisions: Vec<f64> = variances.iter().map(|v| 1.0 / v).collect();
    let full = Gaussian::from_covariance(&DMatrix::from_diagonal(&DVector::from_vec(
        variances.clone(),
    )))
    .unwrap();
    let models: [Box<dyn NoiseModel>; 3] = [
        Box::new(Diagonal::from_sigmas(&sigmas).unwrap()),
        Box::new(Diagonal::from_variances(&variances).unwrap()),
        Box::new(Diagonal::from_precisions(&precisions).unwrap()),
    ];
    let v = dvector![1.0, -3.0, 0.2];
    let mut jac = DMatrix::from_fn(3, 2, |i, j| (i + 2 * j) as f64 - 1.5);
    full.whiten_jacobian(&mut jac);
    for m in &models {
        assert_eq!(m.dim(), 3);
        assert_relative_eq!(
            m.squared_mahalanobis(&v),
            full.squared_mahalanobis(&v),
            max_relative = 1e-12
        );
        assert_relative_eq!(
            whitened(m.as_ref(), &v),
            whitened(&full, &v),
            epsilon = 1e-12
        );
        let mut j = DMatrix::from_fn(3, 2, |i, j| (i + 2 * j) as f64 - 1.5);
        m.whiten_jacobian(&mut j);
        assert_relative_eq!(j, jac, epsilon = 1e-12);
        assert_relative_eq!(m.covariance(), full.covariance(), epsilon = 1e-12);
        assert_relative_eq!(m.information(), full.information(), max_relative = 1e-12);
        assert_relative_eq!(
            m.sqrt_information(),
            full.sqrt_information(),
            max_relative = 1e-12
        );
    }

    let iso = Isotropic::from_sigma(3, 0.5).unwrap();
    let diag = Diagonal::from_sigmas(&[0.5; 3]).unwrap();
    assert_relative_eq!(
        iso.squared_mahalanobis(&v),
        diag.squared_mahalanobis(&v),
        max_relative = 1e-12
    );
    assert_relative_eq!(whitened(&iso, &v), whitened(&diag, &v), epsilon = 1e-12);
    assert_relative_eq!(iso.covariance(), diag.covariance(), epsilon = 1e-15);
    assert_relative_eq!(iso.information(), diag.information(), epsilon = 1e-12);
    assert_relative_eq!(
        iso.sqrt_information(),
        diag.sqrt_information(),
        epsilon = 1e-12
    );
    assert_eq!(
        Isotropic::unit(2)
            .unwrap()
            .squared_mahalanobis(&dvector![3.0, 4.0]),
        25.0
    );
}

#[test]
fn whitened_residual_has_identity_covariance() {
    let mut rng = StdRng::seed_from_u64(42);
    let cov = dmatrix![
        0.09, 0.02, -0.01;
        0.02, 0.04, 0.005;
        -0.01, 0.005, 0.01
    ];
    let l = cov.clone().cholesky().unwrap().l();
    for noise in [
        Gaussian::from_covariance(&cov.clone()).unwrap(),
        Gaussian::from_information(&cov.clone().try_inverse().unwrap()).unwrap(),
    ] {
        let n = 10_000;
        let mut sum = DMatrix::<f64>::zeros(3, 3);
        for _ in 0..n {
            let z = DVector::from_fn(3, |_, _| rng.sample::<f64, _>(StandardNormal));
            let mut r = &l * z; // r ~ N(0, Σ)
            noise.whiten(&mut r);
            sum += &r * r.transpose();
        }
        let sample_cov = sum / n as f64;
        let dev = (&sample_cov - DMatrix::<f64>::identity(3, 3)).amax();
        assert!(
            dev < 0.05,
            "sample covariance of R r is not I within 5%:{sample_cov}"
        );
    }
}

#[test]
fn nan_and_infinite_entries_are_typed_errors() {
    let e = Gaussian::from_covariance(&dmatrix![1.0, 0.0; 0.0, f64::NAN]).unwrap_err();
    assert!(
        matches!(e, NoiseError::NonFinite { matrix: "covariance", row: 1, col: 1, value } if value.is_nan()),
        "{e:?}"
    );
    let e = Gaussian::from_information(&dmatrix![1.0, f64::INFINITY; 0.0, 1.0]).unwrap_err();
    assert!(
        matches!(
            e,
            NoiseError::NonFinite {
                matrix: "information",
                row: 0,
                col: 1,
                ..
            }
        ),
        "{e:?}"
    );
    let e =
        Gaussian::from_sqrt_information(dmatrix![f64::NEG_INFINITY, 0.0; 0.0, 1.0]).unwrap_err();
    assert!(
        matches!(
            e,
            NoiseError::NonFinite {
                matrix: "sqrt_information",
                row: 0,
                col: 0,
                ..
            }
        ),
        "{e:?}"
    );
    let e = Diagonal::from_sigmas(&[1.0, f64::NAN]).unwrap_err();
    assert!(
        matches!(
            e,
            NoiseError::NonFinite {
                matrix: "sigmas",
                row: 1,
                ..
            }
        ),
        "{e:?}"
    );
    let e = Isotropic::from_sigma(2, f64::INFINITY).unwrap_err();
    assert!(matches!(e, NoiseError::NonFinite { .. }), "{e:?}");
    // Finite sigmas whose square overflows or underflows.
    assert!(matches!(
        Diagonal::from_sigmas(&[1e200]),
        Err(NoiseError::NonFinite { .. })
    ));
    assert!(matches!(
        Diagonal::from_sigmas(&[1e-200]),
        Err(NoiseError::NonFinite { .. })
    ));
    assert!(e.to_string().contains("finite"));
}

#[test]
fn asymmetric_matrices_are_typed_errors() {
    let e = Gaussian::from_covariance(&dmatrix![1.0, 0.5, 0.0; 0.4, 1.0, 0.0; 0.0, 0.0, 1.0])
        .unwrap_err();
    match e {
        NoiseError::NotSymmetric {
            matrix,
            row,
            col,
            asymmetry,
            tolerance,
        } => {
            assert_eq!((matrix, row, col), ("covariance", 0, 1));
            assert_relative_eq!(asymmetry, 0.1, epsilon = 1e-12);
            assert_relative_eq!(tolerance, 1e-9, epsilon = 1e-20);
        }
        other => panic!("expected NotSymmetric, got {other:?}"),
    }
    assert!(matches!(
        Gaussian::from_information(&dmatrix![2.0, 1.0; 0.0, 2.0]),
        Err(NoiseError::NotSymmetric {
            matrix: "information",
            ..
        })
    ));
    // Rounding-level asymmetry (below 1e-9 relative) is accepted and symmetrised.
    let g = Gaussian::from_covariance(&dmatrix![1.0, 0.5; 0.5 + 1e-12, 1.0]).unwrap();
    let c = g.covariance();
    assert_eq!(c[(0, 1)], c[(1, 0)]);
}

#[test]
fn non_positive_definite_matrices_are_typed_errors() {
    // Eigenvalues 3 and -1: the second pivot fails.
    let e = Gaussian::from_covariance(&dmatrix![1.0, 2.0; 2.0, 1.0]).unwrap_err();
    match &e {
        NoiseError::NotPositiveDefinite {
            matrix,
            pivot,
            value,
            min_eigenvalue,
        } => {
            assert_eq!((*matrix, *pivot), ("covariance", 1));
            assert_relative_eq!(*value, -3.0, epsilon = 1e-12);
            assert_relative_eq!(*min_eigenvalue, -1.0, epsilon = 1e-12);
        }
        other => panic!("expected NotPositiveDefinite, got {other:?}"),
    }
    assert!(e.to_string().contains("not positive definite"));
    // Singular (PSD but not PD) and negative definite.
    assert!(matches!(
        Gaussian::from_covariance(&dmatrix![1.0, 1.0; 1.0, 1.0]),
        Err(NoiseError::NotPositiveDefinite { pivot: 1, .. })
    ));
    assert!(matches!(
        Gaussian::from_information(&dmatrix![-1.0, 0.0; 0.0, 1.0]),
        Err(NoiseError::NotPositiveDefinite {
            matrix: "information",
            pivot: 0,
            ..
        })
    ));
}

#[test]
fn non_positive_sigmas_are_typed_errors() {
    assert_eq!(
        Diagonal::from_sigmas(&[0.1, -0.2, 0.3]).unwrap_err(),
        NoiseError::NonPositiveSigma {
            what: "sigmas",
            index: 1,
            value: -0.2
        }
    );
    assert!(matches!(
        Diagonal::from_variances(&[0.0]),
        Err(NoiseError::NonPositiveSigma {
            what: "variances",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        Diagonal::from_precisions(&[1.0, 1.0, -1.0]),
        Err(NoiseError::NonPositiveSigma {
            what: "precisions",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        Isotropic::from_sigma(3, 0.0),
        Err(NoiseError::NonPositiveSigma { what: "sigma", .. })
    ));
}

#[test]
fn sqrt_information_must_be_upper_triangular_with_positive_diagonal() {
    assert_eq!(
        Gaussian::from_sqrt_information(dmatrix![1.0, 0.0; 0.5, 1.0]).unwrap_err(),
        NoiseError::NotUpperTriangular {
            row: 1,
            col: 0,
            value: 0.5
        }
    );
    assert_eq!(
        Gaussian::from_sqrt_information(dmatrix![1.0, 0.3; 0.0, -2.0]).unwrap_err(),
        NoiseError::NonPositiveDiagonal {
            index: 1,
            value: -2.0
        }
    );
    assert!(matches!(
        Gaussian::from_sqrt_information(dmatrix![0.0, 0.3; 0.0, 2.0]),
        Err(NoiseError::NonPositiveDiagonal { index: 0, .. })
    ));
}

#[test]
fn wrong_dimensions_and_empty_inputs_are_typed_errors() {
    let e = Gaussian::from_covariance(&DMatrix::identity(2, 3)).unwrap_err();
    assert!(
        matches!(
            e,
            NoiseError::Dimension {
                expected: 2,
                found: 3,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(matches!(
        Gaussian::from_covariance(&DMatrix::zeros(0, 0)),
        Err(NoiseError::Empty { what: "covariance" })
    ));
    assert!(matches!(
        Diagonal::from_sigmas(&[]),
        Err(NoiseError::Empty { .. })
    ));
    assert!(matches!(
        Isotropic::from_sigma(0, 1.0),
        Err(NoiseError::Empty { .. })
    ));
}

#[test]
fn mismatched_lengths_give_nan_not_panics() {
    let models: [Box<dyn NoiseModel>; 3] = [
        Box::new(Gaussian::from_covariance(&DMatrix::identity(2, 2)).unwrap()),
        Box::new(Diagonal::from_sigmas(&[1.0, 1.0]).unwrap()),
        Box::new(Isotropic::from_sigma(2, 1.0).unwrap()),
    ];
    for m in &models {
        let mut r = dvector![1.0, 2.0, 3.0];
        m.whiten(&mut r);
        assert!(r.iter().all(|v| v.is_nan()));
        let mut j = DMatrix::zeros(3, 2);
        m.whiten_jacobian(&mut j);
        assert!(j.iter().all(|v| v.is_nan()));
        assert!(m.squared_mahalanobis(&dvector![1.0]).is_nan());
    }
}

#[derive(Debug, serde::Deserialize, serde::Serialize)]
struct Sensor {
    noise: NoiseConfig,
}

fn parse(s: &str) -> Result<NoiseConfig, toml::de::Error> {
    toml::from_str::<Sensor>(s).map(|s| s.noise)
}

#[test]
fn noise_config_forms_build_the_right_models() {
    let v = dvector![0.3, -0.4];
    let cases = [
        (
            "noise = { sigmas = [0.1, 0.2] }",
            Diagonal::from_sigmas(&[0.1, 0.2])
                .unwrap()
                .squared_mahalanobis(&v),
        ),
        (
            "noise = { variances = [0.01, 0.04] }",
            Diagonal::from_sigmas(&[0.1, 0.2])
                .unwrap()
                .squared_mahalanobis(&v),
        ),
        ("noise = { sigma = 0.5, dim = 2 }", v.norm_squared() / 0.25),
        (
            "noise = { covariance = [[0.04, 0.01], [0.01, 0.09]] }",
            Gaussian::from_covariance(&dmatrix![0.04, 0.01; 0.01, 0.09])
                .unwrap()
                .squared_mahalanobis(&v),
        ),
        ("noise = { information = [[4.0, 2.0], [2.0, 5.0]] }", {
            let r = dvector![2.0 * 0.3 - 0.4, 2.0 * -0.4];
            r.norm_squared()
        }),
    ];
    for (text, expected) in cases {
        let config = parse(text).unwrap();
        let model = config.build().unwrap();
        assert_eq!(model.dim(), 2, "{text}");
        assert_relative_eq!(
            model.squared_mahalanobis(&v),
            expected,
            max_relative = 1e-12
        );
        // Round trip through TOML.
        let again = parse(
            &toml::to_string(&Sensor {
                noise: config.clone(),
            })
            .unwrap(),
        )
        .unwrap();
        assert_eq!(again, config);
    }
}

#[test]
fn noise_config_rejects_bad_tables() {
    for (text, needle) in [
        ("noise = { sigmas = [0.1], bogus = 1 }", "unknown field"),
        (
            "noise = { sigmas = [0.1], sigma = 0.1, dim = 1 }",
            "sigmas and sigma",
        ),
        ("noise = { }", "found none"),
        ("noise = { sigma = 0.1 }", "needs `dim = ..`"),
        (
            "noise = { sigmas = [0.1], dim = 1 }",
            "`dim` goes only with `sigma`",
        ),
    ] {
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains(needle), "{text}: {e}");
    }
    // Parsed but invalid: typed errors from build.
    let ragged = parse("noise = { covariance = [[1.0, 0.0], [0.0]] }").unwrap();
    assert!(matches!(
        ragged.build(),
        Err(NoiseError::Dimension {
            expected: 2,
            found: 1,
            ..
        })
    ));
    let negative = parse("noise = { sigmas = [0.1, -1.0] }").unwrap();
    assert!(matches!(
        negative.build(),
        Err(NoiseError::NonPositiveSigma { index: 1, .. })
    ));
    let non_pd = parse("noise = { information = [[1.0, 2.0], [2.0, 1.0]] }").unwrap();
    assert!(matches!(
        non_pd.build(),
        Err(NoiseError::NotPositiveDefinite { .. })
    ));
    let empty = parse("noise = { covariance = [] }").unwrap();
    assert!(matches!(empty.build(), Err(NoiseError::Empty { .. })));
}
