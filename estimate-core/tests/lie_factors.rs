//! Prior and between factors on SE(2) and SE(3): analytic Jacobians against central differences
//! at random values, and residual values by hand.
#![allow(clippy::unwrap_used)]

use approx::assert_relative_eq;
use estimate_core::testing::check_factor_jacobians;
use estimate_core::{
    BetweenResidual, BinaryFactor, Factor, Gaussian, Isotropic, Key, PriorResidual, Residual2,
    UnaryFactor, Values,
};
use estimate_manifold::{LieGroup, R3, SE2, SE3, SO3};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const A: Key = Key::new('x', 0);
const B: Key = Key::new('x', 1);

fn random_se2(rng: &mut StdRng) -> SE2 {
    SE2::new(
        rng.random_range(-5.0..5.0),
        rng.random_range(-5.0..5.0),
        rng.random_range(-3.0..3.0),
    )
}

fn random_se3(rng: &mut StdRng) -> SE3 {
    let rho = Vector3::from_fn(|_, _| rng.random_range(-5.0..5.0));
    let axis = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
    let phi = axis * rng.random_range(0.0..3.0);
    SE3::exp(&Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z))
}

/// A measurement near `truth`: the residual stays well inside the injectivity radius.
fn perturb<G: LieGroup<D>, const D: usize>(truth: &G, rng: &mut StdRng, scale: f64) -> G {
    truth.compose(&G::exp(&nalgebra::SVector::<f64, D>::from_fn(|_, _| {
        rng.random_range(-scale..scale)
    })))
}

#[test]
fn se2_prior_and_between_jacobians_match_central_differences() {
    let mut rng = StdRng::seed_from_u64(2);
    for _ in 0..200 {
        let (xa, xb) = (random_se2(&mut rng), random_se2(&mut rng));
        let mut values = Values::new();
        values.insert(A, xa);
        values.insert(B, xb);
        let prior = UnaryFactor::new(
            PriorResidual::new(perturb(&xa, &mut rng, 0.5)),
            A,
            Box::new(Isotropic::from_sigma(3, 0.1).unwrap()),
        )
        .unwrap();
        check_factor_jacobians(&prior, &values, 1e-6).unwrap();
        let between = BinaryFactor::new(
            BetweenResidual::new(perturb(&xa.between(&xb), &mut rng, 0.5)),
            A,
            B,
            Box::new(Isotropic::from_sigma(3, 0.1).unwrap()),
        )
        .unwrap();
        check_factor_jacobians(&between, &values, 1e-6).unwrap();
    }
}

#[test]
fn se3_prior_and_between_jacobians_match_central_differences() {
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..200 {
        let (xa, xb) = (random_se3(&mut rng), random_se3(&mut rng));
        let mut values = Values::new();
        values.insert(A, xa);
        values.insert(B, xb);
        let prior = UnaryFactor::new(
            PriorResidual::new(perturb(&xa, &mut rng, 0.5)),
            A,
            Box::new(Isotropic::from_sigma(6, 0.1).unwrap()),
        )
        .unwrap();
        check_factor_jacobians(&prior, &values, 1e-6).unwrap();
        let between = BinaryFactor::new(
            BetweenResidual::new(perturb(&xa.between(&xb), &mut rng, 0.5)),
            A,
            B,
            Box::new(Isotropic::from_sigma(6, 0.1).unwrap()),
        )
        .unwrap();
        check_factor_jacobians(&between, &values, 1e-6).unwrap();
    }
}

#[test]
fn rn_and_so3_factors_pass_the_check() {
    let mut rng = StdRng::seed_from_u64(4);
    let mut values = Values::new();
    let r = SO3::exp(&Vector3::new(0.3, -1.2, 0.8));
    let s = SO3::exp(&Vector3::new(-0.5, 0.4, 2.0));
    values.insert(A, r);
    values.insert(B, s);
    let between = BinaryFactor::new(
        BetweenResidual::new(perturb(&r.between(&s), &mut rng, 0.3)),
        A,
        B,
        Box::new(
            Gaussian::from_covariance_fixed(Matrix3::new(
                0.02, 0.005, 0.0, 0.005, 0.03, 0.0, 0.0, 0.0, 0.01,
            ))
            .unwrap(),
        ),
    )
    .unwrap();
    check_factor_jacobians(&between, &values, 1e-6).unwrap();

    let k = Key::new('b', 0);
    values.insert(k, R3::exp(&Vector3::new(1.0, 2.0, 3.0)));
    let prior = UnaryFactor::new(
        PriorResidual::new(R3::exp(&Vector3::new(0.5, 2.0, 3.5))),
        k,
        Box::new(Isotropic::from_sigma(3, 0.1).unwrap()),
    )
    .unwrap();
    assert_relative_eq!(
        prior.evaluate(&values, false).unwrap().residual,
        nalgebra::dvector![0.5, 0.0, -0.5],
        epsilon = 1e-12
    );
    check_factor_jacobians(&prior, &values, 1e-6).unwrap();
}

#[test]
fn se2_between_residual_by_hand() {
    // Xa at the origin facing +y, Xb one metre ahead of it (at (0, 1)), measured 0.9 m ahead:
    // Xa⁻¹ Xb = (1, 0, 0), Z⁻¹ Xa⁻¹ Xb = (0.1, 0, 0), r = Log = (0.1, 0, 0).
    let xa = SE2::new(0.0, 0.0, core::f64::consts::FRAC_PI_2);
    let xb = SE2::new(0.0, 1.0, core::f64::consts::FRAC_PI_2);
    let res = BetweenResidual::new(SE2::new(0.9, 0.0, 0.0));
    assert_relative_eq!(
        res.residual(&xa, &xb),
        Vector3::new(0.1, 0.0, 0.0),
        epsilon = 1e-12
    );
    assert_eq!(res.measured(), &SE2::new(0.9, 0.0, 0.0));

    // Cost ½ rᵀ Ω r with σ = 0.05 on x: ½ (0.1/0.05)² = 2.
    let f =
        BinaryFactor::new(res, A, B, Box::new(Isotropic::from_sigma(3, 0.05).unwrap())).unwrap();
    let mut values = Values::new();
    values.insert(A, xa);
    values.insert(B, xb);
    assert_relative_eq!(f.error(&values).unwrap(), 2.0, epsilon = 1e-12);
    assert_eq!(f.name(), "between_se2");
}

/// The between residual with a plausible but wrong `∂r/∂δa` (the adjoint of `Xa⁻¹ Xb` instead of
/// its inverse), which the check must catch on a non-commutative group.
#[derive(Debug)]
struct WrongAdjoint(BetweenResidual<SE3, 6>);

impl Residual2<6, 6, 6> for WrongAdjoint {
    type A = SE3;
    type B = SE3;
    fn name(&self) -> &str {
        "wrong_adjoint"
    }
    fn residual(&self, a: &SE3, b: &SE3) -> nalgebra::SVector<f64, 6> {
        self.0.residual(a, b)
    }
    fn jacobians(&self, a: &SE3, b: &SE3) -> Option<(Matrix6<f64>, Matrix6<f64>)> {
        let (_, jb) = self.0.jacobians(a, b)?;
        Some((-jb * a.between(b).adjoint(), jb))
    }
}

#[test]
fn check_catches_a_wrong_adjoint_on_se3() {
    let mut rng = StdRng::seed_from_u64(5);
    let (xa, xb) = (random_se3(&mut rng), random_se3(&mut rng));
    let mut values = Values::new();
    values.insert(A, xa);
    values.insert(B, xb);
    let f = BinaryFactor::new(
        WrongAdjoint(BetweenResidual::new(perturb(
            &xa.between(&xb),
            &mut rng,
            0.3,
        ))),
        A,
        B,
        Box::new(Isotropic::from_sigma(6, 0.1).unwrap()),
    )
    .unwrap();
    let msg = check_factor_jacobians(&f, &values, 1e-6).unwrap_err();
    assert!(msg.contains("wrong_adjoint") && msg.contains("x0"), "{msg}");
}
