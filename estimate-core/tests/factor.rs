//! Factor wrappers: linearisation by hand, the numerical fallback, non-finite residuals, build
//! errors, and the Jacobian check harness (including that it can fail).
#![allow(clippy::unwrap_used)]

#[path = "support/vec2.rs"]
mod vec2;

use approx::assert_relative_eq;
use estimate_core::testing::check_factor_jacobians;
use estimate_core::{
    BetweenResidual, BinaryFactor, Diagonal, Factor, FactorBuildError, FactorError, Gaussian,
    Huber, Isotropic, Key, PriorResidual, Residual1, Residual2, RobustKernel, UnaryFactor, Values,
    ValuesError,
};
use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, SVector, Vector2, dmatrix, dvector};
use vec2::V2;

const A: Key = Key::new('x', 0);
const B: Key = Key::new('x', 1);

/// r = b − a − z on R².
#[derive(Debug)]
struct Offset {
    z: Vector2<f64>,
}

impl Residual2<2, 2, 2> for Offset {
    type A = V2;
    type B = V2;
    fn name(&self) -> &str {
        "offset"
    }
    fn residual(&self, a: &V2, b: &V2) -> SVector<f64, 2> {
        b.0 - a.0 - self.z
    }
    fn jacobians(&self, _: &V2, _: &V2) -> Option<(SMatrix<f64, 2, 2>, SMatrix<f64, 2, 2>)> {
        Some((-Matrix2::identity(), Matrix2::identity()))
    }
}

/// A nonlinear residual r = (a.x² + b.y, sin(a.y)·b.x); `analytic` chooses between the correct
/// Jacobians, none (numerical fallback), and a deliberately wrong one.
#[derive(Debug)]
struct Curvy {
    analytic: Analytic,
}

#[derive(Debug, Clone, Copy)]
enum Analytic {
    Correct,
    None,
    Wrong,
}

impl Curvy {
    fn exact(a: &V2, b: &V2) -> (SMatrix<f64, 2, 2>, SMatrix<f64, 2, 2>) {
        let (ax, ay) = (a.0.x, a.0.y);
        let (bx, _) = (b.0.x, b.0.y);
        (
            Matrix2::new(2.0 * ax, 0.0, 0.0, ay.cos() * bx),
            Matrix2::new(0.0, 1.0, ay.sin(), 0.0),
        )
    }
}

impl Residual2<2, 2, 2> for Curvy {
    type A = V2;
    type B = V2;
    fn name(&self) -> &str {
        "curvy"
    }
    fn residual(&self, a: &V2, b: &V2) -> SVector<f64, 2> {
        Vector2::new(a.0.x * a.0.x + b.0.y, a.0.y.sin() * b.0.x)
    }
    fn jacobians(&self, a: &V2, b: &V2) -> Option<(SMatrix<f64, 2, 2>, SMatrix<f64, 2, 2>)> {
        match self.analytic {
            Analytic::Correct => Some(Self::exact(a, b)),
            Analytic::None => None,
            Analytic::Wrong => {
                let (ja, mut jb) = Self::exact(a, b);
                jb[(1, 0)] += 0.01; // off by 1 % of a unit entry
                Some((ja, jb))
            }
        }
    }
}

/// A unary residual that is NaN when x < 0.
#[derive(Debug)]
struct SqrtX;

impl Residual1<2, 1> for SqrtX {
    type A = V2;
    fn name(&self) -> &str {
        "sqrt_x"
    }
    fn residual(&self, a: &V2) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(a.0.x.sqrt())
    }
}

fn values(a: V2, b: V2) -> Values {
    let mut v = Values::new();
    v.insert(A, a);
    v.insert(B, b);
    v
}

#[test]
fn binary_linearization_matches_hand_computed_whitening() {
    let v = values(V2::new(1.0, 2.0), V2::new(4.0, 3.0));
    // r = (4 − 1 − 2, 3 − 2 − 0.5) = (1, 0.5).
    let z = Vector2::new(2.0, 0.5);

    // Diagonal σ = (0.5, 2): whitened r = (2, 0.25), A_a = −diag(2, 0.5), A_b = diag(2, 0.5).
    let f = BinaryFactor::new(
        Offset { z },
        A,
        B,
        Box::new(Diagonal::from_sigmas(&[0.5, 2.0]).unwrap()),
    )
    .unwrap();
    let lin = f.linearize(&v).unwrap();
    assert_relative_eq!(lin.residual, dvector![2.0, 0.25], epsilon = 1e-15);
    assert_relative_eq!(
        lin.jacobians[0],
        dmatrix![-2.0, 0.0; 0.0, -0.5],
        epsilon = 1e-15
    );
    assert_relative_eq!(
        lin.jacobians[1],
        dmatrix![2.0, 0.0; 0.0, 0.5],
        epsilon = 1e-15
    );
    assert_relative_eq!(f.error(&v).unwrap(), 0.5 * (4.0 + 0.0625), epsilon = 1e-15);

    // Full information Ω = [[4, 2], [2, 5]] = Rᵀ R, R = [[2, 1], [0, 2]]: R r = (2.5, 1).
    let f = BinaryFactor::new(
        Offset { z },
        A,
        B,
        Box::new(Gaussian::from_information(&dmatrix![4.0, 2.0; 2.0, 5.0]).unwrap()),
    )
    .unwrap();
    let lin = f.linearize(&v).unwrap();
    assert_relative_eq!(lin.residual, dvector![2.5, 1.0], epsilon = 1e-12);
    assert_relative_eq!(
        lin.jacobians[0],
        dmatrix![-2.0, -1.0; 0.0, -2.0],
        epsilon = 1e-12
    );
    assert_relative_eq!(
        lin.jacobians[1],
        dmatrix![2.0, 1.0; 0.0, 2.0],
        epsilon = 1e-12
    );
    assert_relative_eq!(f.error(&v).unwrap(), 0.5 * 7.25, epsilon = 1e-12);

    // With Huber k = 1: d² = 7.25, w = 1/√7.25, everything scaled by √w; cost ½ (2k d − k²).
    let f = f.with_robust(Box::new(Huber::new(1.0).unwrap()));
    let d = 7.25f64.sqrt();
    let s = (1.0 / d).sqrt();
    let lin = f.linearize(&v).unwrap();
    assert_relative_eq!(lin.residual, dvector![2.5 * s, s], epsilon = 1e-12);
    assert_relative_eq!(
        lin.jacobians[1],
        dmatrix![2.0 * s, s; 0.0, 2.0 * s],
        epsilon = 1e-12
    );
    assert_relative_eq!(f.error(&v).unwrap(), 0.5 * (2.0 * d - 1.0), epsilon = 1e-12);
    assert_eq!(f.robust().unwrap().name(), "huber");
    assert_eq!(f.keys(), &[A, B]);
    assert_eq!(f.dim(), 2);
    assert_eq!(f.name(), "offset");
}

#[test]
fn evaluate_returns_raw_residual_and_jacobians() {
    let v = values(V2::new(1.0, 2.0), V2::new(4.0, 3.0));
    let f = BinaryFactor::new(
        Offset {
            z: Vector2::zeros(),
        },
        A,
        B,
        Box::new(Isotropic::from_sigma(2, 0.1).unwrap()),
    )
    .unwrap();
    let e = f.evaluate(&v, true).unwrap();
    assert_eq!(e.residual, dvector![3.0, 1.0]);
    assert_eq!(
        e.jacobians,
        vec![-DMatrix::identity(2, 2), DMatrix::identity(2, 2)]
    );
    assert!(f.evaluate(&v, false).unwrap().jacobians.is_empty());
}

#[test]
fn numerical_fallback_is_used_when_jacobians_return_none() {
    let (a, b) = (V2::new(0.7, -0.4), V2::new(1.3, 2.1));
    let v = values(a, b);
    let noise = || Box::new(Isotropic::from_sigma(2, 1.0).unwrap());
    let numeric = BinaryFactor::new(
        Curvy {
            analytic: Analytic::None,
        },
        A,
        B,
        noise(),
    )
    .unwrap();
    assert!(numeric.residual().jacobians(&a, &b).is_none());
    let e = numeric.evaluate(&v, true).unwrap();
    let (ja, jb) = Curvy::exact(&a, &b);
    assert_relative_eq!(
        e.jacobians[0],
        DMatrix::from_column_slice(2, 2, ja.as_slice()),
        epsilon = 1e-8
    );
    assert_relative_eq!(
        e.jacobians[1],
        DMatrix::from_column_slice(2, 2, jb.as_slice()),
        epsilon = 1e-8
    );

    // Unary too: d√x/dx = 1/(2√x).
    let u = UnaryFactor::new(SqrtX, A, Box::new(Isotropic::from_sigma(1, 1.0).unwrap())).unwrap();
    let mut v1 = Values::new();
    v1.insert(A, V2::new(4.0, 0.0));
    let e = u.evaluate(&v1, true).unwrap();
    assert_relative_eq!(e.jacobians[0], dmatrix![0.25, 0.0], epsilon = 1e-9);
}

#[test]
fn jacobian_check_passes_for_correct_and_fails_for_wrong_jacobians() {
    let v = values(V2::new(0.7, -0.4), V2::new(1.3, 2.1));
    let noise = || Box::new(Isotropic::from_sigma(2, 0.3).unwrap());
    let good = BinaryFactor::new(
        Curvy {
            analytic: Analytic::Correct,
        },
        A,
        B,
        noise(),
    )
    .unwrap();
    check_factor_jacobians(&good, &v, 1e-6).unwrap();

    let bad = BinaryFactor::new(
        Curvy {
            analytic: Analytic::Wrong,
        },
        A,
        B,
        noise(),
    )
    .unwrap();
    let msg = check_factor_jacobians(&bad, &v, 1e-6).unwrap_err();
    assert!(msg.contains("curvy"), "{msg}");
    assert!(msg.contains("x1"), "{msg}");
    assert!(msg.contains("worst entry (1, 0)"), "{msg}");
    // Only the Jacobian w.r.t. x1 is off; a loose enough tolerance accepts it.
    check_factor_jacobians(&bad, &v, 0.1).unwrap();
}

#[test]
fn prior_and_between_on_a_test_group() {
    let v = values(V2::new(0.7, -0.4), V2::new(1.3, 2.1));
    let prior = UnaryFactor::new(
        PriorResidual::new(V2::new(1.0, 1.0)),
        A,
        Box::new(Isotropic::from_sigma(2, 0.5).unwrap()),
    )
    .unwrap();
    assert_eq!(prior.name(), "prior_v2");
    assert_relative_eq!(
        prior.evaluate(&v, false).unwrap().residual,
        dvector![-0.3, -1.4],
        epsilon = 1e-12
    );
    check_factor_jacobians(&prior, &v, 1e-6).unwrap();

    let between = BinaryFactor::new(
        BetweenResidual::new(V2::new(0.5, 2.0)),
        A,
        B,
        Box::new(Isotropic::from_sigma(2, 0.5).unwrap()),
    )
    .unwrap();
    assert_eq!(between.name(), "between_v2");
    assert_relative_eq!(
        between.evaluate(&v, false).unwrap().residual,
        dvector![0.1, 0.5],
        epsilon = 1e-12
    );
    check_factor_jacobians(&between, &v, 1e-6).unwrap();
}

#[test]
fn nan_residual_is_non_finite_naming_the_factor() {
    let u = UnaryFactor::new(SqrtX, A, Box::new(Isotropic::from_sigma(1, 1.0).unwrap())).unwrap();
    let mut v = Values::new();
    v.insert(A, V2::new(-1.0, 0.0));
    for err in [
        u.error(&v).unwrap_err(),
        u.linearize(&v).unwrap_err(),
        u.evaluate(&v, true).unwrap_err(),
    ] {
        match &err {
            FactorError::NonFinite { factor, keys, what } => {
                assert_eq!(
                    (factor.as_str(), keys.as_slice(), *what),
                    ("sqrt_x", &[A][..], "residual")
                );
            }
            other => panic!("expected NonFinite, got {other:?}"),
        }
        assert!(err.to_string().contains("sqrt_x"));
    }
    assert!(
        check_factor_jacobians(&u, &v, 1e-6)
            .unwrap_err()
            .contains("sqrt_x")
    );
}

#[test]
fn build_errors_are_typed() {
    let e = BinaryFactor::new(
        Offset {
            z: Vector2::zeros(),
        },
        A,
        B,
        Box::new(Isotropic::from_sigma(3, 1.0).unwrap()),
    )
    .unwrap_err();
    assert_eq!(
        e,
        FactorBuildError::NoiseDimension {
            factor: "offset".to_owned(),
            residual: 2,
            noise: 3
        }
    );
    let e = BinaryFactor::new(
        Offset {
            z: Vector2::zeros(),
        },
        A,
        A,
        Box::new(Isotropic::from_sigma(2, 1.0).unwrap()),
    )
    .unwrap_err();
    assert_eq!(
        e,
        FactorBuildError::DuplicateKey {
            factor: "offset".to_owned(),
            key: A
        }
    );
    assert!(matches!(
        UnaryFactor::new(SqrtX, A, Box::new(Isotropic::from_sigma(2, 1.0).unwrap())),
        Err(FactorBuildError::NoiseDimension {
            residual: 1,
            noise: 2,
            ..
        })
    ));
}

#[test]
fn missing_and_mistyped_variables_are_values_errors() {
    let f = BinaryFactor::new(
        Offset {
            z: Vector2::zeros(),
        },
        A,
        B,
        Box::new(Isotropic::from_sigma(2, 1.0).unwrap()),
    )
    .unwrap();
    let mut v = Values::new();
    v.insert(A, V2::new(0.0, 0.0));
    assert_eq!(
        f.error(&v).unwrap_err(),
        FactorError::Values(ValuesError::Missing(B))
    );
    let msg = check_factor_jacobians(&f, &v, 1e-6).unwrap_err();
    assert!(msg.contains("offset") && msg.contains("x1"), "{msg}");
}

#[test]
fn robust_weight_reaches_linearization() {
    // A Tukey outlier gets weight 0: the whitened system vanishes but the cost stays c²/6.
    let v = values(V2::new(0.0, 0.0), V2::new(10.0, 0.0));
    let f = BinaryFactor::new(
        Offset {
            z: Vector2::zeros(),
        },
        A,
        B,
        Box::new(Isotropic::from_sigma(2, 1.0).unwrap()),
    )
    .unwrap()
    .with_robust(Box::new(estimate_core::Tukey::new(3.0).unwrap()));
    let lin = f.linearize(&v).unwrap();
    assert_eq!(lin.residual, DVector::zeros(2));
    assert_relative_eq!(f.error(&v).unwrap(), 1.5, epsilon = 1e-12);
    let k: &dyn RobustKernel = f.robust().unwrap();
    assert_eq!(k.weight(100.0), 0.0);
}
