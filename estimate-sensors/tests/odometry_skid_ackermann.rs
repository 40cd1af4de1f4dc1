//! Skid steer and Ackermann: sign convention, Jacobians by finite differences, Monte Carlo of
//! the claimed covariances, inverse kinematics of the samplers.
#![allow(clippy::unwrap_used)]

use estimate_sensors::odometry::TwoTrackModel;
use estimate_sensors::odometry::ackermann::{Ackermann, AckermannReading};
use estimate_sensors::odometry::diff_drive::WheelReading;
use estimate_sensors::odometry::skid_steer::SkidSteer;
use estimate_sensors::odometry::{PoseWithCovariance, WheelNoise};
use nalgebra::{Matrix3, Matrix3x2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

fn sample_cov(samples: &[Vector3<f64>]) -> Matrix3<f64> {
    let n = samples.len() as f64;
    let mean = samples.iter().fold(Vector3::zeros(), |a, s| a + s) / n;
    samples.iter().fold(Matrix3::zeros(), |a, s| {
        a + (s - mean) * (s - mean).transpose()
    }) / (n - 1.0)
}

fn frob_rel(model: &Matrix3<f64>, mc: &Matrix3<f64>) -> f64 {
    (model - mc).norm() / mc.norm()
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    num / den.max(1e-300)
}

fn fd_pose(f: impl Fn(&Vector3<f64>) -> Vector3<f64>, p: &Vector3<f64>) -> Matrix3<f64> {
    let h = 1e-6;
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let mut e = Vector3::zeros();
        e[k] = h;
        j.set_column(k, &((f(&(p + e)) - f(&(p - e))) / (2.0 * h)));
    }
    j
}

fn fd_input(f: impl Fn(f64, f64) -> Vector3<f64>, a: f64, b: f64) -> Matrix3x2<f64> {
    let h = 1e-6;
    let c0 = (f(a + h, b) - f(a - h, b)) / (2.0 * h);
    let c1 = (f(a, b + h) - f(a, b - h)) / (2.0 * h);
    Matrix3x2::from_columns(&[c0, c1])
}

#[test]
fn skid_steer_left_turn_is_positive_theta() {
    let m = SkidSteer::new(0.6).unwrap();
    let p = m.propagate(&Vector3::zeros(), &WheelReading::new(0.2, 0.1));
    assert!(p.z > 0.0);
    let p2 = m.propagate(&p, &WheelReading::new(0.2, 0.1));
    assert!(p2.y > 0.0, "a left turn moves to +y");
    assert!((p.z - (0.1f64 / 0.6).atan()).abs() < 1e-15);
}

#[test]
fn skid_steer_jacobians_and_inverse() {
    let m = SkidSteer::new(0.55).unwrap();
    let mut rng = StdRng::seed_from_u64(10);
    for _ in 0..50 {
        let p = Vector3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        );
        let r = WheelReading::new(rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4));
        let f = fd_pose(|q| m.propagate(q, &r), &p);
        assert!(rel(m.jacobian_pose(&p, &r).as_slice(), f.as_slice()) < 1e-6);
        let g = fd_input(
            |a, b| m.propagate(&p, &WheelReading::new(a, b)),
            r.right,
            r.left,
        );
        assert!(rel(m.jacobian_input(&p, &r).as_slice(), g.as_slice()) < 1e-6);
        let next = m.propagate(&p, &r);
        let back = m.reading_between(&p, &next);
        assert!((back.right - r.right).abs() < 1e-9 && (back.left - r.left).abs() < 1e-9);
    }
}

#[test]
fn skid_steer_covariance_matches_monte_carlo() {
    let m = SkidSteer::new(0.55)
        .unwrap()
        .with_noise(WheelNoise::new(2e-4, 1e-3).unwrap());
    let mut rng = StdRng::seed_from_u64(11);
    let truth_prev = Vector3::new(0.5, 0.2, 0.3);
    let truth_next = m.propagate(&truth_prev, &WheelReading::new(0.32, 0.18));
    let nominal = m.reading_between(&truth_prev, &truth_next);
    let samples: Vec<_> = (0..20_000)
        .map(|_| m.increment(&m.sample_increment(&truth_prev, &truth_next, &mut rng)))
        .collect();
    let e = frob_rel(&m.increment_covariance(&nominal), &sample_cov(&samples));
    assert!(e < 0.05, "skid steer increment cov rel err {e}");
    // And the pose covariance with a (small) uncertain previous pose.
    let prev = PoseWithCovariance {
        mean: truth_prev,
        covariance: Matrix3::from_diagonal(&Vector3::new(1e-3, 2e-3, 1e-3)),
    };
    let l = prev.covariance.cholesky().unwrap().l();
    let samples: Vec<_> = (0..20_000)
        .map(|_| {
            let z = Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
            m.propagate(&(truth_prev + l * z), &m.sample_reading(&nominal, &mut rng))
        })
        .collect();
    let claimed = m
        .propagate_with_covariance(&prev, &nominal)
        .unwrap()
        .covariance;
    let e = frob_rel(&claimed, &sample_cov(&samples));
    assert!(e < 0.05, "skid steer pose cov rel err {e}");
}

#[test]
fn ackermann_jacobians_including_straight_line() {
    let m = Ackermann::new(2.7, 0.05, 0.01).unwrap();
    let mut rng = StdRng::seed_from_u64(12);
    let mut cases: Vec<(f64, f64)> = (0..50)
        .map(|_| (rng.random_range(-5.0..15.0), rng.random_range(-0.5..0.5)))
        .collect();
    cases.push((10.0, 0.0));
    cases.push((10.0, 1e-5));
    for (v, d) in cases {
        let r = AckermannReading {
            speed: v,
            steering: d,
            dt: 0.2,
        };
        let p = Vector3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        );
        let f = fd_pose(|q| m.propagate(q, &r), &p);
        assert!(rel(m.jacobian_pose(&p, &r).as_slice(), f.as_slice()) < 1e-6);
        let g = fd_input(
            |a, b| {
                m.propagate(
                    &p,
                    &AckermannReading {
                        speed: a,
                        steering: b,
                        dt: 0.2,
                    },
                )
            },
            v,
            d,
        );
        let e = rel(m.jacobian_input(&p, &r).as_slice(), g.as_slice());
        assert!(e < 1e-6, "G rel err {e} at v={v} delta={d}");
    }
}

#[test]
fn ackermann_arc_is_exact_and_invertible() {
    let m = Ackermann::new(2.5, 0.0, 0.0).unwrap();
    // Constant steering: many small steps equal one big step (exact arc integration).
    let r = AckermannReading {
        speed: 5.0,
        steering: 0.3,
        dt: 1.0,
    };
    let big = m.propagate(&Vector3::zeros(), &r);
    let mut p = Vector3::zeros();
    for _ in 0..100 {
        p = m.propagate(&p, &AckermannReading { dt: 0.01, ..r });
    }
    assert!((p - big).norm() < 1e-9);
    let back = m
        .reading_between(
            &Vector3::new(1.0, 1.0, 0.5),
            &m.propagate(&Vector3::new(1.0, 1.0, 0.5), &r),
            1.0,
        )
        .unwrap();
    assert!((back.speed - 5.0).abs() < 1e-9 && (back.steering - 0.3).abs() < 1e-9);
    let rev = AckermannReading {
        speed: -2.0,
        steering: -0.2,
        dt: 0.5,
    };
    let back = m
        .reading_between(
            &Vector3::zeros(),
            &m.propagate(&Vector3::zeros(), &rev),
            0.5,
        )
        .unwrap();
    assert!((back.speed + 2.0).abs() < 1e-9 && (back.steering + 0.2).abs() < 1e-9);
}

#[test]
fn ackermann_covariance_matches_monte_carlo() {
    let m = Ackermann::new(2.7, 0.1, 0.01).unwrap();
    let mut rng = StdRng::seed_from_u64(13);
    let r = AckermannReading {
        speed: 8.0,
        steering: 0.15,
        dt: 0.1,
    };
    let samples: Vec<_> = (0..20_000)
        .map(|_| m.increment(&m.sample_reading(&r, &mut rng)))
        .collect();
    let e = frob_rel(&m.increment_covariance(&r), &sample_cov(&samples));
    assert!(e < 0.05, "ackermann rel err {e}");
}

#[test]
fn invalid_inputs_are_errors() {
    assert!(SkidSteer::new(-1.0).is_err());
    assert!(Ackermann::new(0.0, 0.1, 0.1).is_err());
    assert!(Ackermann::new(1.0, -0.1, 0.1).is_err());
    let m = Ackermann::new(1.0, 0.1, 0.1).unwrap();
    let prev = PoseWithCovariance {
        mean: Vector3::zeros(),
        covariance: Matrix3::zeros(),
    };
    assert!(
        m.propagate_with_covariance(
            &prev,
            &AckermannReading {
                speed: f64::NAN,
                steering: 0.0,
                dt: 0.1
            }
        )
        .is_err()
    );
    assert!(
        m.reading_between(&Vector3::zeros(), &Vector3::zeros(), 0.0)
            .is_err()
    );
}

#[test]
fn ackermann_sampled_trajectory_round_trips() {
    let m = Ackermann::new(2.5, 0.0, 0.0).unwrap();
    let mut truth = vec![Vector3::new(0.0, 0.0, 0.0)];
    let stamps: Vec<f64> = (0..30).map(|k| 0.1 * k as f64).collect();
    for k in 1..30 {
        let r = AckermannReading {
            speed: 4.0,
            steering: 0.2 * (0.2 * k as f64).sin(),
            dt: 0.1,
        };
        let next = m.propagate(truth.last().unwrap(), &r);
        truth.push(next);
    }
    let mut rng = StdRng::seed_from_u64(14);
    let readings = m.sample_trajectory(&truth, &stamps, &mut rng).unwrap();
    let end = readings.iter().fold(truth[0], |p, r| m.propagate(&p, r));
    assert!((end - truth[29]).norm() < 1e-9);
    assert!(m.sample_trajectory(&truth, &stamps[1..], &mut rng).is_err());
}
