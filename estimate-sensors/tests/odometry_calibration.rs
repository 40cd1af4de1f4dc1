//! Systematic differential-drive calibration: recover wheel radii and base from a driven path.
#![allow(clippy::unwrap_used)]

use estimate_sensors::odometry::calibration::{EncoderStep, calibrate_diff_drive};
use estimate_sensors::odometry::diff_drive::{DiffDrive, WheelReading};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

#[test]
fn recovers_radii_and_base() {
    let (rr, rl, b) = (0.1015, 0.0987, 0.523);
    let truth_model = DiffDrive::new(b).unwrap();
    let mut rng = StdRng::seed_from_u64(20);
    let noise = Normal::new(0.0, 2e-3).unwrap(); // encoder noise, rad
    let mut poses = vec![Vector3::new(0.0, 0.0, 0.0)];
    let mut enc = Vec::new();
    for k in 0..400 {
        // a path with straights and turns both ways
        let (wr, wl) = match (k / 50) % 4 {
            0 => (2.0, 2.0),
            1 => (2.5, 1.0),
            2 => (1.8, 1.8),
            _ => (0.8, 2.4),
        };
        let wr = wr + rng.random_range(-0.2..0.2);
        let wl = wl + rng.random_range(-0.2..0.2);
        let next =
            truth_model.propagate(poses.last().unwrap(), &WheelReading::new(rr * wr, rl * wl));
        poses.push(next);
        enc.push(EncoderStep {
            right: wr + noise.sample(&mut rng),
            left: wl + noise.sample(&mut rng),
        });
    }
    let c = calibrate_diff_drive(&poses, &enc).unwrap();
    println!("calibration: {c:?} (truth r_R = {rr}, r_L = {rl}, b = {b})");
    assert!((c.radius_right / rr - 1.0).abs() < 2e-3);
    assert!((c.radius_left / rl - 1.0).abs() < 2e-3);
    assert!((c.wheel_base / b - 1.0).abs() < 5e-3);
}

#[test]
fn degenerate_paths_are_errors() {
    let poses = vec![Vector3::zeros(); 3];
    assert!(
        calibrate_diff_drive(
            &poses,
            &[EncoderStep {
                right: 1.0,
                left: 1.0
            }]
        )
        .is_err()
    );
    let straight: Vec<_> = (0..5)
        .map(|k| Vector3::new(0.1 * k as f64, 0.0, 0.0))
        .collect();
    let enc = vec![
        EncoderStep {
            right: 1.0,
            left: 1.0
        };
        4
    ];
    assert!(calibrate_diff_drive(&straight, &enc).is_err());
}
