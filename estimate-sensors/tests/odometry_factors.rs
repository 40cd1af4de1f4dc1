//! The odometry models as between factors on SE(2): analytic Jacobians via
//! `estimate_core::testing::check_factor_jacobians`, zero error on the predicted state, and a
//! Monte Carlo check of the tangent-space covariance the factor's noise claims.
#![allow(clippy::unwrap_used)]

use estimate_core::testing::check_factor_jacobians;
use estimate_core::{Factor, Key, Values};
use estimate_manifold::{LieGroup, SE2};
use estimate_sensors::odometry::TwoTrackModel;
use estimate_sensors::odometry::ackermann::{Ackermann, AckermannReading};
use estimate_sensors::odometry::diff_drive::{DiffDrive, WheelReading};
use estimate_sensors::odometry::skid_steer::SkidSteer;
use estimate_sensors::odometry::{
    CovarianceMode, WheelNoise, between_measurement, from_se2, to_se2,
};
use nalgebra::{Matrix3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn values(a: Key, xa: SE2, b: Key, xb: SE2) -> Values {
    let mut v = Values::new();
    v.insert(a, xa);
    v.insert(b, xb);
    v
}

#[test]
fn factor_jacobians_and_zero_error() {
    let (a, b) = (Key::new('x', 0), Key::new('x', 1));
    let noise = WheelNoise::new(1e-3, 1e-3).unwrap();
    let dd = DiffDrive::new(0.4).unwrap().with_noise(noise);
    let ss = SkidSteer::new(0.6).unwrap().with_noise(noise);
    let ack = Ackermann::new(2.5, 0.1, 0.02).unwrap();
    let mut rng = StdRng::seed_from_u64(60);
    for _ in 0..20 {
        let prev = SE2::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        );
        let r = WheelReading::new(rng.random_range(-0.3..0.6), rng.random_range(-0.3..0.6));
        let ar = AckermannReading {
            speed: rng.random_range(-3.0..10.0),
            steering: rng.random_range(-0.4..0.4),
            dt: 0.1,
        };
        let other = SE2::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        );
        let cases: Vec<(Box<dyn Factor>, SE2)> = vec![
            (
                Box::new(dd.between_factor(a, b, &r).unwrap()),
                dd.predict_state(&prev, &r),
            ),
            (
                Box::new(
                    dd.with_covariance(CovarianceMode::Linearised)
                        .between_factor(a, b, &r)
                        .unwrap(),
                ),
                dd.predict_state(&prev, &r),
            ),
            (
                Box::new(ss.between_factor(a, b, &r).unwrap()),
                ss.predict_state(&prev, &r),
            ),
            (
                Box::new(ack.between_factor(a, b, &ar).unwrap()),
                ack.predict_state(&prev, &ar),
            ),
        ];
        for (f, next) in &cases {
            let v = values(a, prev, b, *next);
            assert!(f.error(&v).unwrap().abs() < 1e-18, "{}", f.name());
            check_factor_jacobians(f.as_ref(), &v, 1e-6).unwrap();
            check_factor_jacobians(f.as_ref(), &values(a, prev, b, other), 1e-6).unwrap();
        }
        // predict_state agrees with the plain-vector propagation.
        let p = dd.propagate(&from_se2(&prev), &r);
        let q = from_se2(&dd.predict_state(&prev, &r));
        assert!((p.xy() - q.xy()).norm() < 1e-12);
        assert!((SE2::new(0.0, 0.0, p.z).theta() - q.z).abs() < 1e-12);
    }
    // Zero wheel noise and no floor: a singular noise is a typed error, not a panic.
    let mut zero = DiffDrive::new(0.4)
        .unwrap()
        .with_noise(WheelNoise::new(0.0, 0.0).unwrap());
    zero.factor_floor = 0.0;
    assert!(
        zero.between_factor(a, b, &WheelReading::new(0.1, 0.1))
            .is_err()
    );
    zero.factor_floor = -1.0;
    assert!(
        zero.between_factor(a, b, &WheelReading::new(0.1, 0.1))
            .is_err()
    );
}

#[test]
fn factor_noise_matches_monte_carlo_in_the_tangent_space() {
    let dd = DiffDrive::new(0.4)
        .unwrap()
        .with_noise(WheelNoise::new(4e-4, 2e-3).unwrap());
    let r = WheelReading::new(0.45, 0.25);
    let (z, claimed) = between_measurement(&dd.increment(&r), &dd.increment_covariance(&r));
    let mut rng = StdRng::seed_from_u64(61);
    let n = 20_000;
    let samples: Vec<Vector3<f64>> = (0..n)
        .map(|_| {
            let zs = to_se2(&dd.increment(&dd.sample_reading(&r, &mut rng)));
            z.inverse().compose(&zs).log()
        })
        .collect();
    let mean = samples.iter().fold(Vector3::zeros(), |acc, s| acc + s) / n as f64;
    let mc = samples.iter().fold(Matrix3::zeros(), |acc, s| {
        acc + (s - mean) * (s - mean).transpose()
    }) / (n as f64 - 1.0);
    let err = (claimed - mc).norm() / mc.norm();
    assert!(err < 0.05, "tangent cov rel err {err}\n{claimed}\n{mc}");
}
