//! Monte Carlo checks of the heading and prior samplers against their models: 20 000 readings
//! sampled from a ground-truth state go through the plugin (config → sensor → factor), and the
//! sample covariance of the factor's residual at the truth must match the covariance the factor
//! claims (its noise model) within 5 %. A sampler and a factor that disagree on a convention
//! (compass vs ENU, declination sign, left vs right perturbation of a pose) fail by far more.
#![allow(clippy::unwrap_used)]

use estimate_core::{
    BuildContext, Factor, Measurement, Origin, Sensor, SensorConfig, SensorContext, Timeline,
    Values,
};
use estimate_manifold::{Erased, SE2, SE3, SO3};
use estimate_sensors::heading::{Heading, HeadingConfig, HeadingConvention, HeadingState};
use estimate_sensors::imu::{NavParts, NavState};
use estimate_sensors::priors::{PosePriorConfig, PositionPriorConfig, PriorState};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::SeedableRng;
use rand::rngs::SmallRng;

const SAMPLES: usize = 20_000;

/// A ground-truth state of any type.
type Truth = Box<dyn estimate_manifold::DynManifold>;
const STAMP: f64 = 3.0;

/// The factor a sensor makes for `m` on a state at `STAMP` whose estimate is `truth`, and the
/// factor's raw residual there.
fn residual_at_truth(
    sensor: &mut dyn Sensor,
    m: &Measurement,
    truth: &dyn estimate_manifold::DynManifold,
) -> (DVector<f64>, Box<dyn Factor>) {
    let mut timeline = Timeline::new();
    let key = timeline.state_at(STAMP).unwrap();
    let mut values = Values::new();
    values.insert_dyn(key, truth.clone_box());
    let mut ctx = SensorContext::new(&mut timeline, &values);
    let mut out = sensor.process(m, &mut ctx).unwrap();
    assert_eq!(out.factors.len(), 1);
    let f = out.factors.remove(0);
    assert_eq!(f.keys(), &[key][..]);
    (f.evaluate(&values, false).unwrap().residual, f)
}

/// The covariance a factor claims for its residual: `(Rᵀ R)⁻¹` from its whitening `R`.
fn claimed_covariance(f: &dyn Factor) -> DMatrix<f64> {
    let n = f.dim();
    let mut w = DMatrix::<f64>::identity(n, n);
    for mut col in w.column_iter_mut() {
        let mut c = DVector::from_column_slice(col.as_slice());
        f.noise().whiten(&mut c);
        col.copy_from(&c);
    }
    (w.transpose() * w).try_inverse().unwrap()
}

/// Sample covariance of residuals (about their mean) against the claimed one: every variance
/// within 5 %, every correlation below 0.05, the mean within 4 standard errors of zero.
fn check(name: &str, residuals: &[DVector<f64>], claimed: &DMatrix<f64>) {
    let n = residuals.len() as f64;
    let dim = claimed.nrows();
    let mean = residuals.iter().fold(DVector::zeros(dim), |a, r| a + r) / n;
    let cov = residuals.iter().fold(DMatrix::zeros(dim, dim), |a, r| {
        let d = r - &mean;
        a + &d * d.transpose()
    }) / (n - 1.0);
    for i in 0..dim {
        let ratio = cov[(i, i)] / claimed[(i, i)];
        eprintln!(
            "{name}: axis {i}: sample variance {:.6e}, claimed {:.6e}, ratio {ratio:.4}",
            cov[(i, i)],
            claimed[(i, i)]
        );
        assert!((ratio - 1.0).abs() < 0.05, "{name} axis {i}: ratio {ratio}");
        let se = (claimed[(i, i)] / n).sqrt();
        assert!(
            mean[i].abs() < 4.0 * se,
            "{name} axis {i}: mean {}",
            mean[i]
        );
        for j in 0..i {
            let rho = (cov[(i, j)] - claimed[(i, j)]) / (claimed[(i, i)] * claimed[(j, j)]).sqrt();
            assert!(
                rho.abs() < 0.05,
                "{name} ({i}, {j}): correlation error {rho}"
            );
        }
    }
}

fn build(config: &dyn SensorConfig) -> Box<dyn Sensor> {
    config.build(&BuildContext::default()).unwrap()
}

fn heading_config(convention: HeadingConvention, decl: f64, state: HeadingState) -> HeadingConfig {
    HeadingConfig {
        id: "compass".into(),
        channel: None,
        sigma: 0.07,
        convention,
        declination_deg: decl,
        state,
        attach_within: 0.0,
        offset_state: None,
    }
}

#[test]
fn heading_sampler_matches_the_heading_factor() {
    let rot = SO3::from_rpy(0.3, -0.2, 3.1);
    let cases: [(&str, HeadingConfig, Truth, f64); 3] = [
        (
            "heading compass se2 (yaw near the seam)",
            heading_config(HeadingConvention::Compass, -12.5, HeadingState::Se2),
            Box::new(Erased(SE2::new(1.0, -2.0, -3.1))),
            -3.1,
        ),
        (
            "heading enu se3",
            heading_config(HeadingConvention::Enu, 0.0, HeadingState::Se3),
            Box::new(Erased(SE3::from_parts(rot, Vector3::new(1.0, 2.0, 0.5)))),
            3.1,
        ),
        (
            "heading compass imu",
            heading_config(HeadingConvention::Compass, 4.6, HeadingState::Imu),
            Box::new(Erased(NavState::from_parts(
                rot,
                Vector3::x(),
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
            ))),
            3.1,
        ),
    ];
    for (name, config, truth, yaw) in cases {
        let mut sensor = build(&config);
        let mut rng = SmallRng::seed_from_u64(17);
        let mut claimed = None;
        let residuals: Vec<DVector<f64>> = (0..SAMPLES)
            .map(|_| {
                let h: Heading = config.sample(yaw, 0.0, &mut rng);
                let m = Measurement::new(STAMP, "compass", Origin::new("sim", 1), h);
                let (r, f) = residual_at_truth(sensor.as_mut(), &m, truth.as_ref());
                claimed.get_or_insert_with(|| claimed_covariance(f.as_ref()));
                r
            })
            .collect();
        check(name, &residuals, &claimed.unwrap());
    }
    // sample_state reads the yaw of the state (the Euler yaw of an SE(3) pose).
    let config = heading_config(HeadingConvention::Enu, 0.0, HeadingState::Se3);
    let zero_noise = HeadingConfig {
        sigma: 1e-300,
        ..config
    };
    let h = zero_noise.sample_state(
        &SE3::from_parts(rot, Vector3::zeros()),
        &mut SmallRng::seed_from_u64(1),
    );
    assert!((h.angle - 3.1).abs() < 1e-12, "{}", h.angle);
}

#[test]
fn pose_prior_sampler_matches_the_prior_factor() {
    let trigger = |state: PriorState, sigmas: Vec<f64>| PosePriorConfig {
        id: "start".into(),
        channel: Some("wheels".into()),
        stamp: None,
        state,
        pose: vec![0.0; sigmas.len()],
        sigmas,
    };
    let m = Measurement::new(STAMP, "wheels", Origin::new("sim", 1), 0.0_f64);
    // Large rotation sigmas: a sampler perturbing on the wrong side (Exp(ε) X) would give the
    // residual Ad-rotated covariance, far from diag(σ²).
    let se2 = trigger(PriorState::Se2, vec![0.3, 0.1, 0.4]);
    let truth2 = SE2::new(4.0, -1.0, 2.2);
    let se3 = trigger(PriorState::Se3, vec![0.2, 0.05, 0.1, 0.3, 0.15, 0.4]);
    let truth3 = SE3::from_parts(SO3::from_rpy(0.4, -0.6, 1.9), Vector3::new(1.0, 2.0, 3.0));
    let mut rng = SmallRng::seed_from_u64(23);
    for (name, state) in [
        ("pose prior se2", PriorState::Se2),
        ("pose prior se3", PriorState::Se3),
    ] {
        let mut claimed = None;
        let residuals: Vec<DVector<f64>> = (0..SAMPLES)
            .map(|_| {
                let (config, truth): (PosePriorConfig, Truth) = match state {
                    PriorState::Se2 => (
                        se2.sample_se2(&truth2, &mut rng).unwrap(),
                        Box::new(Erased(truth2)),
                    ),
                    _ => (
                        se3.sample_se3(&truth3, &mut rng).unwrap(),
                        Box::new(Erased(truth3)),
                    ),
                };
                let mut sensor = build(&config);
                let (r, f) = residual_at_truth(sensor.as_mut(), &m, truth.as_ref());
                claimed.get_or_insert_with(|| claimed_covariance(f.as_ref()));
                r
            })
            .collect();
        check(name, &residuals, &claimed.unwrap());
    }
    // Bad sigmas are an error, not a panic.
    assert!(
        trigger(PriorState::Se2, vec![0.1, 0.1])
            .sample_se2(&truth2, &mut rng)
            .is_err()
    );
}

#[test]
fn position_prior_sampler_matches_the_position_factor() {
    let truth = [10.0, 4.0, -2.0];
    let rot = SO3::from_rpy(0.2, 0.1, -1.0);
    let t = Vector3::from(truth);
    let cases: [(&str, PriorState, Vec<f64>, Truth); 3] = [
        (
            "position prior se2",
            PriorState::Se2,
            vec![0.5, 0.2],
            Box::new(Erased(SE2::new(truth[0], truth[1], 0.7))),
        ),
        (
            "position prior se3",
            PriorState::Se3,
            vec![0.05, 0.05, 0.1],
            Box::new(Erased(SE3::from_parts(rot, t))),
        ),
        (
            "position prior imu",
            PriorState::Imu,
            vec![0.3, 0.1, 0.2],
            Box::new(Erased(NavState::from_parts(
                rot,
                Vector3::x(),
                t,
                Vector3::zeros(),
                Vector3::zeros(),
            ))),
        ),
    ];
    let mut rng = SmallRng::seed_from_u64(29);
    for (name, state, sigmas, state_truth) in cases {
        let config = PositionPriorConfig {
            id: "surveyed".into(),
            channel: None,
            stamp: Some(STAMP),
            state,
            position: vec![0.0; sigmas.len()],
            sigmas,
        };
        let m = Measurement::new(STAMP, "any", Origin::new("sim", 1), 0.0_f64);
        let mut claimed = None;
        let residuals: Vec<DVector<f64>> = (0..SAMPLES)
            .map(|_| {
                let mut sensor = build(&config.sample(&truth, &mut rng));
                let (r, f) = residual_at_truth(sensor.as_mut(), &m, state_truth.as_ref());
                claimed.get_or_insert_with(|| claimed_covariance(f.as_ref()));
                r
            })
            .collect();
        check(name, &residuals, &claimed.unwrap());
    }
}
