//! Constant-velocity motion model: Jacobian by finite differences, the white-acceleration
//! blocks, Monte Carlo of the predicted covariance against the continuous-time sampler.
#![allow(clippy::unwrap_used)]

use estimate_sensors::motion::ConstantVelocity;
use nalgebra::{Matrix6, Vector3, Vector6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

#[test]
fn jacobian_matches_finite_differences() {
    let m = ConstantVelocity::new(0.1, 0.05, 0.02).unwrap();
    let mut rng = StdRng::seed_from_u64(30);
    for k in 0..60 {
        let mut s = Vector6::from_fn(|_, _| rng.random_range(-2.0..2.0));
        if k % 10 == 0 {
            s[5] = 1e-7; // nearly straight
        }
        let dt = rng.random_range(0.01..1.0);
        let h = 1e-6;
        let mut num = Matrix6::zeros();
        for j in 0..6 {
            let mut e = Vector6::zeros();
            e[j] = h;
            num.set_column(
                j,
                &((m.predict(&(s + e), dt) - m.predict(&(s - e), dt)) / (2.0 * h)),
            );
        }
        let an = m.jacobian(&s, dt);
        let err = (an - num).norm() / num.norm();
        assert!(err < 1e-6, "rel err {err}");
    }
}

#[test]
fn straight_motion_gives_white_acceleration_blocks() {
    let (qx, qw) = (0.3, 0.07);
    let m = ConstantVelocity::new(qx, 0.1, qw).unwrap();
    let s = Vector6::new(1.0, 2.0, 0.0, 0.0, 0.0, 0.0);
    let dt = 0.4;
    let q = m.process_noise(&s, dt);
    let tol = 1e-12;
    assert!((q[(0, 0)] - qx * dt.powi(3) / 3.0).abs() < tol);
    assert!((q[(0, 3)] - qx * dt.powi(2) / 2.0).abs() < tol);
    assert!((q[(3, 3)] - qx * dt).abs() < tol);
    assert!((q[(2, 2)] - qw * dt.powi(3) / 3.0).abs() < tol);
    assert!((q[(2, 5)] - qw * dt.powi(2) / 2.0).abs() < tol);
    assert!((q[(5, 5)] - qw * dt).abs() < tol);
    assert_eq!(m.process_noise(&s, 0.0), Matrix6::zeros());
}

#[test]
fn predicted_covariance_matches_monte_carlo() {
    let m = ConstantVelocity::new(0.2, 0.05, 0.1).unwrap();
    let s0 = Vector6::new(0.0, 0.0, 0.3, 1.5, 0.1, 0.8);
    let p0 = Matrix6::from_diagonal(&Vector6::new(1e-3, 1e-3, 5e-4, 1e-2, 4e-3, 2e-3));
    let dt = 0.5;
    let (_, claimed) = m.predict_with_covariance(&s0, &p0, dt);
    let l = p0.cholesky().unwrap().l();
    let mut rng = StdRng::seed_from_u64(31);
    let n = 20_000;
    let samples: Vec<Vector6<f64>> = (0..n)
        .map(|_| {
            let z = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
            m.sample(&(s0 + l * z), dt, 40, &mut rng)
        })
        .collect();
    let mean = samples.iter().fold(Vector6::zeros(), |a, s| a + s) / n as f64;
    let mc = samples.iter().fold(Matrix6::zeros(), |a, s| {
        a + (s - mean) * (s - mean).transpose()
    }) / (n as f64 - 1.0);
    let err = (claimed - mc).norm() / mc.norm();
    println!("constant velocity: rel Frobenius error {err:.4}");
    assert!(err < 0.05, "rel err {err}\n{claimed}\n{mc}");
    // The process noise alone (P0 = 0) as well.
    let (_, q_only) = m.predict_with_covariance(&s0, &Matrix6::zeros(), dt);
    let samples: Vec<Vector6<f64>> = (0..n).map(|_| m.sample(&s0, dt, 40, &mut rng)).collect();
    let mean = samples.iter().fold(Vector6::zeros(), |a, s| a + s) / n as f64;
    let mc = samples.iter().fold(Matrix6::zeros(), |a, s| {
        a + (s - mean) * (s - mean).transpose()
    }) / (n as f64 - 1.0);
    let err = (q_only - mc).norm() / mc.norm();
    assert!(err < 0.05, "process noise rel err {err}\n{q_only}\n{mc}");
}

#[test]
fn velocity_between_inverts_prediction() {
    let m = ConstantVelocity::new(0.0, 0.0, 0.0).unwrap();
    let s = Vector6::new(1.0, -1.0, 2.5, 0.7, -0.2, 1.1);
    let next = m.predict(&s, 0.8);
    let v = ConstantVelocity::velocity_between(
        &s.fixed_rows::<3>(0).into(),
        &next.fixed_rows::<3>(0).into(),
        0.8,
    )
    .unwrap();
    assert!((v - Vector3::new(0.7, -0.2, 1.1)).norm() < 1e-12);
    assert!(ConstantVelocity::new(-1.0, 0.0, 0.0).is_err());
}
