//! INS error model (Balakirsky et al., eqs. 1-4): exact one-step moments against Monte Carlo,
//! and the drift a biased rate factor produces.
#![allow(clippy::unwrap_used)]

use estimate_sensors::ins::{InsErrorModel, InsPose, MultiplicativeNoise};
use nalgebra::{Matrix6, Vector3, Vector6};
use rand::SeedableRng;
use rand::rngs::StdRng;

#[test]
fn step_moments_match_monte_carlo() {
    let model = InsErrorModel {
        rate_noise: MultiplicativeNoise {
            mean: 1.02,
            sigma: 0.3,
        },
        distance_noise: MultiplicativeNoise {
            mean: 0.99,
            sigma: 0.05,
        },
    };
    let truth_prev = InsPose {
        position: Vector3::new(0.0, 0.0, 0.0),
        attitude: Vector3::new(0.1, 0.2, 0.5),
    };
    let truth_next = InsPose {
        position: Vector3::new(0.8, 0.5, 0.3),
        attitude: Vector3::new(0.3, 0.6, 1.4),
    };
    let est = InsPose {
        position: Vector3::new(0.1, -0.1, 0.0),
        attitude: Vector3::new(0.12, 0.25, 0.45),
    };
    let dt = 0.2;
    let (mean, cov) = model
        .step_moments(&est, &truth_prev, &truth_next, dt)
        .unwrap();
    let mut rng = StdRng::seed_from_u64(40);
    let n = 40_000;
    let samples: Vec<Vector6<f64>> = (0..n)
        .map(|_| {
            model
                .step(&est, &truth_prev, &truth_next, dt, &mut rng)
                .unwrap()
                .to_vector()
        })
        .collect();
    let mc_mean = samples.iter().fold(Vector6::zeros(), |a, s| a + s) / n as f64;
    let mc = samples.iter().fold(Matrix6::zeros(), |a, s| {
        a + (s - mc_mean) * (s - mc_mean).transpose()
    }) / (n as f64 - 1.0);
    let err = (cov - mc).norm() / mc.norm();
    println!("INS one-step covariance rel Frobenius error {err:.4}");
    assert!(err < 0.05, "rel err {err}\n{cov}\n{mc}");
    for i in 0..6 {
        assert!(
            (mean[i] - mc_mean[i]).abs() < 4.0 * (mc[(i, i)] / n as f64).sqrt() + 1e-12,
            "mean {i}"
        );
    }
}

#[test]
fn biased_rate_factor_drifts_the_heading() {
    let model = InsErrorModel {
        rate_noise: MultiplicativeNoise {
            mean: 1.01,
            sigma: 0.0,
        },
        distance_noise: MultiplicativeNoise {
            mean: 1.0,
            sigma: 0.0,
        },
    };
    let mut rng = StdRng::seed_from_u64(41);
    let mut truth = InsPose::default();
    let mut est = truth;
    for _ in 0..100 {
        let next = InsPose {
            position: truth.position
                + Vector3::new(
                    0.1 * truth.attitude.z.cos(),
                    0.1 * truth.attitude.z.sin(),
                    0.0,
                ),
            attitude: truth.attitude + Vector3::new(0.0, 0.0, 0.05),
        };
        est = model.step(&est, &truth, &next, 0.1, &mut rng).unwrap();
        truth = next;
    }
    // 5 rad turned in total: 1 % scale error = 0.05 rad heading error.
    assert!((est.attitude.z - truth.attitude.z - 0.05).abs() < 1e-9);
    assert!(InsErrorModel::rates(&truth, &truth, 0.0).is_err());
}

#[test]
fn noise_free_simulation_reproduces_a_planar_truth() {
    let model = InsErrorModel {
        rate_noise: MultiplicativeNoise {
            mean: 1.0,
            sigma: 0.0,
        },
        distance_noise: MultiplicativeNoise {
            mean: 1.0,
            sigma: 0.0,
        },
    };
    // A straight climb: constant yaw and pitch, so eq. 4 is exact.
    let dir = Vector3::new(
        0.3f64.cos() * 0.1f64.cos(),
        0.3f64.sin() * 0.1f64.cos(),
        0.1f64.sin(),
    );
    let truth: Vec<InsPose> = (0..20)
        .map(|k| InsPose {
            position: dir * (0.5 * k as f64),
            attitude: Vector3::new(0.0, 0.1, 0.3),
        })
        .collect();
    let sim = model
        .simulate(&truth, 0.1, &mut StdRng::seed_from_u64(42))
        .unwrap();
    assert_eq!(sim.len(), truth.len());
    for (a, b) in sim.iter().zip(&truth) {
        assert!((a.position - b.position).norm() < 1e-12);
    }
    assert!(
        model
            .simulate(&[], 0.1, &mut StdRng::seed_from_u64(1))
            .unwrap()
            .is_empty()
    );
}
