//! First-order motor identification (Bakirci et al., eqs. 16-17).
#![allow(clippy::unwrap_used)]

use estimate_sensors::motor::{FirstOrderMotor, identify_step_response};
use rand::SeedableRng;
use rand::rngs::StdRng;

#[test]
fn recovers_gain_and_time_constant_from_noisy_step() {
    let truth = FirstOrderMotor {
        gain: 1.05,
        tau: 0.3,
    };
    let times: Vec<f64> = (0..600).map(|k| k as f64 * 0.005).collect();
    for seed in 0..5 {
        let mut rng = StdRng::seed_from_u64(50 + seed);
        let u = 0.8;
        let x = truth.sample_step_response(u, &times, 0.01, &mut rng);
        let fit = identify_step_response(&times, &x, u).unwrap();
        println!(
            "seed {seed}: initial {:?} -> fit {:?} in {} it, rms {:.4}",
            fit.initial, fit.motor, fit.iterations, fit.rms
        );
        assert!((fit.motor.gain / 1.05 - 1.0).abs() < 0.02);
        assert!((fit.motor.tau / 0.3 - 1.0).abs() < 0.02);
        assert!(fit.rms < 0.03);
    }
}

#[test]
fn exact_data_is_fitted_exactly() {
    let truth = FirstOrderMotor {
        gain: 1.08,
        tau: 0.41,
    };
    let times: Vec<f64> = (0..200).map(|k| k as f64 * 0.02).collect();
    let x: Vec<f64> = times
        .iter()
        .map(|&t| truth.step_response(-1.5, t))
        .collect();
    let fit = identify_step_response(&times, &x, -1.5).unwrap();
    // Eq. 16: the free response decays by 1/e per time constant.
    assert!((truth.free_response(2.0, 0.41) - 2.0 / std::f64::consts::E).abs() < 1e-12);
    assert!((fit.motor.gain - 1.08).abs() < 1e-8 && (fit.motor.tau - 0.41).abs() < 1e-8);
}

#[test]
fn bad_input_is_an_error() {
    assert!(identify_step_response(&[0.0, 1.0], &[0.0, 1.0], 1.0).is_err());
    let t = [0.0, 0.1, 0.2, 0.3, 0.4];
    assert!(identify_step_response(&t, &[0.0; 5], 1.0).is_err());
    assert!(identify_step_response(&t, &[0.0, 0.1, 0.2, 0.3, 0.4], 0.0).is_err());
    assert!(identify_step_response(&t, &[0.0, f64::NAN, 0.2, 0.3, 0.4], 1.0).is_err());
}
