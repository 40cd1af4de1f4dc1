//! GNSS model pieces: lever-arm Jacobians vs finite differences, the datum lifecycle, the
//! Gauss-Markov sampler (Monte Carlo) and correlation-time estimation.
#![allow(clippy::unwrap_used)]

use estimate_manifold::{Manifold, SE2, SE3, SO3};
use estimate_sensors::geodesy::Geodetic;
use estimate_sensors::gnss::{
    Datum, DatumError, DatumSource, EnuSigmas, GaussMarkov, GnssFix, estimate_correlation_time,
    estimate_correlation_time_ar1, fix_to_enu, lever_arm_se2, lever_arm_se3,
};
use nalgebra::{SVector, Vector2, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;

#[test]
fn lever_arm_se2_jacobian_matches_central_differences() {
    let lever = Vector2::new(0.7, -0.25);
    for &(x, y, th) in &[(0.0, 0.0, 0.0), (3.0, -2.0, 1.2), (-1.0, 5.0, -2.9)] {
        let pose = SE2::new(x, y, th);
        let (h, j) = lever_arm_se2(&pose, &lever);
        let expect = Vector2::new(x, y) + nalgebra::Rotation2::new(th).matrix() * lever;
        assert!((h - expect).amax() < 1e-12);
        let eps = 1e-6;
        for k in 0..3 {
            let mut d = SVector::<f64, 3>::zeros();
            d[k] = eps;
            let (hp, _) = lever_arm_se2(&pose.plus(&d), &lever);
            let (hm, _) = lever_arm_se2(&pose.plus(&(-d)), &lever);
            let col = (hp - hm) / (2.0 * eps);
            assert!(
                (col - j.column(k)).amax() < 1e-8,
                "column {k}: {col} vs {}",
                j.column(k)
            );
        }
    }
}

#[test]
fn lever_arm_se3_jacobian_matches_central_differences() {
    let lever = Vector3::new(0.3, -0.1, 1.4);
    let poses = [
        SE3::default(),
        SE3::from_parts(SO3::from_rpy(0.3, -0.4, 2.0), Vector3::new(1.0, 2.0, -3.0)),
        SE3::from_parts(
            SO3::from_rpy(-1.2, 0.9, -2.8),
            Vector3::new(-10.0, 0.5, 7.0),
        ),
    ];
    for pose in poses {
        let (h, j) = lever_arm_se3(&pose, &lever);
        assert!((h - (pose.translation() + pose.rotation().matrix() * lever)).amax() < 1e-12);
        let eps = 1e-6;
        for k in 0..6 {
            let mut d = SVector::<f64, 6>::zeros();
            d[k] = eps;
            let (hp, _) = lever_arm_se3(&pose.plus(&d), &lever);
            let (hm, _) = lever_arm_se3(&pose.plus(&(-d)), &lever);
            let col = (hp - hm) / (2.0 * eps);
            assert!((col - j.column(k)).amax() < 1e-8, "column {k}");
        }
    }
}

#[test]
fn datum_is_fixed_once_and_never_reset() {
    let mut d = Datum::unset();
    assert!(!d.is_set());
    let first = Geodetic::from_degrees(42.375812, -71.147394, 7.3);
    let msg = d.init_from_fix(first, 0.04).unwrap().unwrap();
    assert!(
        msg.contains("42.375812") && msg.contains("first valid fix"),
        "{msg}"
    );
    assert_eq!(d.source(), Some(DatumSource::FirstFix { stamp: 0.04 }));
    // Later fixes do not move it.
    let later = Geodetic::from_degrees(42.4, -71.1, 10.0);
    assert_eq!(d.init_from_fix(later, 1.0).unwrap(), None);
    assert_eq!(d.frame().unwrap().origin(), first);
    // An explicit re-set is an error that names both origins.
    let err = d.set(later, DatumSource::Config).unwrap_err();
    assert!(matches!(err, DatumError::AlreadySet { .. }));
    assert!(err.to_string().contains("already fixed"), "{err}");
    assert_eq!(d.frame().unwrap().origin(), first);
    // From config; invalid origins refused.
    let c = Datum::from_config(first).unwrap();
    assert_eq!(c.source(), Some(DatumSource::Config));
    assert!(Datum::from_config(Geodetic::new(2.0, 0.0, 0.0)).is_err());
    assert!(Datum::from_config(Geodetic::new(f64::NAN, 0.0, 0.0)).is_err());
}

#[test]
fn fix_to_enu_uses_reported_or_config_covariance() {
    let datum = Datum::from_config(Geodetic::from_degrees(42.375812, -71.147394, 7.3)).unwrap();
    let sig = EnuSigmas {
        horizontal: 0.9,
        vertical: 1.8,
    };
    let fix = GnssFix {
        lat: 42.375812,
        lon: -71.147394,
        alt: 7.3,
        covariance: None,
    };
    let p = fix_to_enu(&fix, &datum, &sig).unwrap();
    assert!(p.enu.amax() < 1e-6);
    let c = p.covariance.unwrap();
    assert!((c[(0, 0)] - 0.81).abs() < 1e-12 && (c[(2, 2)] - 3.24).abs() < 1e-12);
    let reported = GnssFix {
        covariance: Some([0.5, 0.1, 0.0, 0.1, 0.6, 0.0, 0.0, 0.0, 2.0]),
        ..fix
    };
    let p = fix_to_enu(&reported, &datum, &sig).unwrap();
    assert_eq!(p.covariance.unwrap()[(0, 1)], 0.1);
    assert!(fix_to_enu(&fix, &Datum::unset(), &sig).is_none());
}

#[test]
fn gauss_markov_sampler_variance_and_autocorrelation_monte_carlo() {
    let gm = GaussMarkov::new(0.4, 30.0);
    let dt = 2.0;
    let steps = 20;
    let runs = 20_000;
    let mut rng = StdRng::seed_from_u64(7);
    let mut var0 = 0.0;
    let mut var_end = 0.0;
    let mut cov1 = 0.0;
    let mut cov_end = 0.0;
    for _ in 0..runs {
        let mut s = gm.sampler(&mut rng);
        let x0 = s.value();
        let x1 = s.step(dt, &mut rng);
        let mut x = x1;
        for _ in 1..steps {
            x = s.step(dt, &mut rng);
        }
        var0 += x0 * x0;
        var_end += x * x;
        cov1 += x0 * x1;
        cov_end += x0 * x;
    }
    let n = runs as f64;
    let s2 = 0.16;
    let (var0, var_end, cov1, cov_end) = (var0 / n, var_end / n, cov1 / n, cov_end / n);
    assert!((var0 / s2 - 1.0).abs() < 0.05, "var0 {var0}");
    assert!((var_end / s2 - 1.0).abs() < 0.05, "var_end {var_end}");
    let rho1 = (-dt / 30.0_f64).exp();
    let rho_end = (-(steps as f64) * dt / 30.0).exp();
    assert!(
        (cov1 / (s2 * rho1) - 1.0).abs() < 0.05,
        "lag-1 {cov1} vs {}",
        s2 * rho1
    );
    assert!(
        (cov_end / (s2 * rho_end) - 1.0).abs() < 0.05,
        "lag-{steps} {cov_end} vs {}",
        s2 * rho_end
    );
    assert!((gm.covariance(dt) - s2 * rho1).abs() < 1e-15);
    assert_eq!(GaussMarkov::new(1.0, 0.0).rho(1.0), 0.0);
}

#[test]
fn correlation_time_recovered_from_a_simulated_static_log() {
    let dt = 1.0;
    let mut rng = StdRng::seed_from_u64(2007);
    for seed_run in 0..3 {
        let gm = GaussMarkov::new(0.5, 30.0);
        let mut s = gm.sampler(&mut rng);
        let log = s.path(40_000, dt, &mut rng);
        let tau = estimate_correlation_time(&log, dt).unwrap();
        let tau_ar1 = estimate_correlation_time_ar1(&log, dt).unwrap();
        eprintln!("run {seed_run}: tau_acf = {tau:.2} s, tau_ar1 = {tau_ar1:.2} s");
        assert!((tau / 30.0 - 1.0).abs() < 0.10, "ACF tau {tau}");
        assert!((tau_ar1 / 30.0 - 1.0).abs() < 0.10, "AR(1) tau {tau_ar1}");
    }
    // A constant log, a too-short log and bad dt are typed errors.
    assert!(estimate_correlation_time(&[1.0; 100], 1.0).is_err());
    assert!(estimate_correlation_time(&[1.0, 2.0], 1.0).is_err());
    assert!(estimate_correlation_time(&[0.0, 1.0, 0.5, 0.2, 0.1, 0.9, 0.3, 0.4], -1.0).is_err());
    let mut s = GaussMarkov::new(1.0, 1e4).sampler(&mut rng);
    let short = s.path(200, 1.0, &mut rng);
    assert!(estimate_correlation_time(&short, 1.0).is_err());
    assert!(estimate_correlation_time_ar1(&short, 1.0).is_err());
}
