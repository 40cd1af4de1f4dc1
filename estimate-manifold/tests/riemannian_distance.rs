//! The trace form of the geodesic distance on SO(3), `d(A, B) = √(−½ tr(log²(AᵀB)))`
//! (Knuth & Barooah, Sec. II, seed 002), against `distance() = ‖Log(A⁻¹ B)‖`.
#![allow(clippy::unwrap_used)]

use core::f64::consts::PI;

use estimate_manifold::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use estimate_manifold::{LieGroup, SO3, UniformRotation};
use proptest::prelude::*;
use rand::SeedableRng;

const TOL: f64 = 1e-9;

fn agree(a: &SO3, b: &SO3) -> Result<(), String> {
    let d_trace = a.geodesic_distance_trace(b);
    let d_log = a.distance(b);
    if d_trace.is_finite() && (d_trace - d_log).abs() <= TOL {
        Ok(())
    } else {
        Err(format!("trace form {d_trace} vs ‖Log(A⁻¹B)‖ = {d_log} for A = {a}, B = {b}"))
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_pairs(a in prop::array::uniform4(-1.0..1.0f64), b in prop::array::uniform4(-1.0..1.0f64)) {
        let norm = |q: [f64; 4]| q.iter().map(|v| v * v).sum::<f64>();
        prop_assume!(norm(a) > 1e-4 && norm(b) > 1e-4);
        let a = SO3::from_quaternion(UnitQuaternion::from_quaternion(Quaternion::new(a[0], a[1], a[2], a[3])));
        let b = SO3::from_quaternion(UnitQuaternion::from_quaternion(Quaternion::new(b[0], b[1], b[2], b[3])));
        let r = agree(&a, &b);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
        // Symmetric, and zero on the diagonal.
        prop_assert!((a.geodesic_distance_trace(&b) - b.geodesic_distance_trace(&a)).abs() <= TOL);
        prop_assert!(a.geodesic_distance_trace(&a) <= TOL);
    }
}

#[test]
fn seeded_uniform_pairs() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    for _ in 0..10_000 {
        let a = SO3::sample_uniform(&mut rng);
        let b = SO3::sample_uniform(&mut rng);
        agree(&a, &b).unwrap();
    }
}

#[test]
fn near_pi_and_near_zero_pairs() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(20);
    let offsets = [0.0, 1e-15, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3, 1e-2, 0.1];
    let axes = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        Vector3::new(1.0, 1.0, 1.0).normalize(),
        Vector3::new(-0.3, 0.9, 0.1).normalize(),
    ];
    for _ in 0..20 {
        let a = SO3::sample_uniform(&mut rng);
        for axis in &axes {
            for &eps in &offsets {
                // Near π (including exactly π) ...
                let b = a.compose(&SO3::exp(&(axis * (PI - eps))));
                agree(&a, &b).unwrap();
                assert!((a.geodesic_distance_trace(&b) - (PI - eps)).abs() < 1e-9);
                // ... and near 0 (including exactly 0).
                let c = a.compose(&SO3::exp(&(axis * eps)));
                agree(&a, &c).unwrap();
                assert!((a.geodesic_distance_trace(&c) - eps).abs() < 1e-9);
            }
        }
    }
    // A half-turn from a quaternion with w = 0 exactly.
    let half = SO3::from_quaternion_wxyz(0.0, 0.0, 0.6, 0.8).unwrap();
    assert!((SO3::identity().geodesic_distance_trace(&half) - PI).abs() < 1e-12);
    agree(&SO3::identity(), &half).unwrap();
}
