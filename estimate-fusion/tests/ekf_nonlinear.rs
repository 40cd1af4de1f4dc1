//! The EKF on nonlinear models: FilterPy golden values (unicycle + range-bearing on an
//! `Rn<3>`-embedded state) and the NEES/NIS consistency of an SE(2) odometry + GNSS run whose
//! models match the simulated truth.
#![allow(clippy::unwrap_used)]

#[path = "common/models.rs"]
mod models;

use estimate_core::metrics::nees::nees_bounds;
use estimate_core::{BinaryFactor, Estimator, SensorOutput, Timeline, UnaryFactor};
use estimate_fusion::gating::GateConfig;
use estimate_fusion::{Ekf, EkfConfig};
use estimate_manifold::{Erased, LieGroup, Manifold, Rn, SE2, sample_gaussian};
use models::{RangeBearing, Unicycle, between_se2, gnss, noise};
use nalgebra::{DMatrix, Matrix2, Matrix3, Vector2, Vector3};
use rand::SeedableRng;
use serde_json::Value;

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn vector3(v: &Value) -> Vector3<f64> {
    let x: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
    Vector3::new(x[0], x[1], x[2])
}

fn no_gate() -> Option<GateConfig> {
    Some(GateConfig {
        enabled: false,
        ..GateConfig::default()
    })
}

#[test]
fn filterpy_range_bearing() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/filterpy/range_bearing.json"
    ))
    .unwrap();
    let golden: Value = serde_json::from_str(&text).unwrap();
    let dt = golden["dt"].as_f64().unwrap();
    let q = matrix(&golden["q"]);
    let r = matrix(&golden["r"]);
    let p0 = matrix(&golden["p0"]);
    let landmarks: Vec<Vec<f64>> = serde_json::from_value(golden["landmarks"].clone()).unwrap();
    let config = EkfConfig {
        gate: no_gate(),
        initial_sigma: Some((0..3).map(|i| p0[(i, i)].sqrt()).collect()),
        ..EkfConfig::default()
    };
    let mut ekf = Ekf::new(&config).unwrap();
    let mut timeline = Timeline::new();
    let mut prev = timeline.state_at(0.0).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new()
            .with_initial(prev, Box::new(Erased(Rn::<3>::new(vector3(&golden["x0"]))))),
    )
    .unwrap();
    let mut worst = 0.0f64;
    let mut check = |ekf: &Ekf, key, x: &Value, p: &Value| {
        let xv: &Rn<3> = ekf.current().get(key).unwrap();
        let dx = (xv.0 - vector3(x)).amax();
        let dp = (ekf.marginal(key).unwrap() - matrix(p)).amax();
        worst = worst.max(dx).max(dp);
    };
    for (k, step) in golden["steps"].as_array().unwrap().iter().enumerate() {
        let t = (k + 1) as f64 * dt;
        let x = timeline.state_at(t).unwrap();
        let u: Vec<f64> = serde_json::from_value(step["u"].clone()).unwrap();
        let motion = Unicycle {
            v: u[0],
            w: u[1],
            dt,
        };
        let guess = *ekf.current().get::<Rn<3>, 3>(prev).unwrap();
        let odo = BinaryFactor::new(motion, prev, x, noise(&q)).unwrap();
        ekf.add(
            t,
            SensorOutput::new()
                .with_factor(odo)
                .with_initial(x, Box::new(Erased(guess))),
        )
        .unwrap();
        check(&ekf, x, &step["predicted_x"], &step["predicted_p"]);
        let lm = &landmarks[step["landmark"].as_u64().unwrap() as usize];
        let z: Vec<f64> = serde_json::from_value(step["z"].clone()).unwrap();
        let rb = RangeBearing {
            landmark: Vector2::new(lm[0], lm[1]),
            z: Vector2::new(z[0], z[1]),
        };
        ekf.add(
            t,
            SensorOutput::new().with_factor(UnaryFactor::new(rb, x, noise(&r)).unwrap()),
        )
        .unwrap();
        check(&ekf, x, &step["x"], &step["p"]);
        prev = x;
    }
    eprintln!("FilterPy EKF: max deviation (means and covariances) = {worst:.3e}");
    assert!(worst < 1e-9, "max deviation {worst:e}");
    assert!(ekf.rejections().is_empty());
}

/// One simulated SE(2) run: (NEES per step, NIS per GNSS update).
fn simulate(seed: u64, steps: usize) -> (Vec<f64>, Vec<(usize, f64)>) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let q = Matrix3::from_diagonal(&Vector3::new(
        0.02f64.powi(2),
        0.01f64.powi(2),
        0.005f64.powi(2),
    ));
    let qd = DMatrix::from_fn(3, 3, |i, j| q[(i, j)]);
    let sigma_gnss = 0.5;
    let sigma0 = [0.5, 0.5, 0.05];
    let p0 = Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.0025));
    let config = EkfConfig {
        gate: no_gate(),
        initial_sigma: Some(sigma0.to_vec()),
        ..EkfConfig::default()
    };
    let mut ekf = Ekf::new(&config).unwrap();
    let mut timeline = Timeline::new();
    let x0_hat = SE2::new(0.0, 0.0, 0.2);
    let mut truth = sample_gaussian(&x0_hat, &p0, &mut rng).unwrap();
    let mut prev = timeline.state_at(0.0).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(prev, Box::new(Erased(x0_hat))),
    )
    .unwrap();
    let mut nees = Vec::new();
    let mut nis = Vec::new();
    for k in 1..=steps {
        let t = k as f64 * 0.1;
        let z = SE2::new(0.1, 0.0, 0.1 * (0.02 * k as f64).sin());
        truth = sample_gaussian(&truth.compose(&z), &q, &mut rng).unwrap();
        let x = timeline.state_at(t).unwrap();
        let guess = ekf.current().get::<SE2, 3>(prev).unwrap().compose(&z);
        ekf.add(
            t,
            SensorOutput::new()
                .with_initial(x, Box::new(Erased(guess)))
                .with_factor_box(between_se2(prev, x, z, &qd)),
        )
        .unwrap();
        if k % 2 == 0 {
            let noise = sample_gaussian(
                &Rn::<2>::default(),
                &(Matrix2::identity() * sigma_gnss * sigma_gnss),
                &mut rng,
            )
            .unwrap();
            let fix = truth.translation() + noise.0;
            ekf.add(
                t,
                SensorOutput::new().with_factor_box(gnss(x, fix, sigma_gnss)),
            )
            .unwrap();
            let inn = ekf.last_innovation().unwrap();
            assert_eq!(inn.dim, 2);
            nis.push((k, inn.d2));
        }
        let est: &SE2 = ekf.current().get(x).unwrap();
        let e = truth.minus(est);
        let p = ekf.marginal(x).unwrap();
        let pinv = Matrix3::from_fn(|i, j| p[(i, j)]).try_inverse().unwrap();
        nees.push((e.transpose() * pinv * e)[0]);
        prev = x;
    }
    (nees, nis)
}

trait WithBox {
    fn with_factor_box(self, f: Box<dyn estimate_core::Factor>) -> Self;
}

impl WithBox for SensorOutput {
    fn with_factor_box(mut self, f: Box<dyn estimate_core::Factor>) -> Self {
        self.factors.push(f);
        self
    }
}

#[test]
fn nees_and_nis_are_consistent_on_a_simulated_se2_run() {
    const RUNS: usize = 50;
    const STEPS: usize = 200;
    let mut nees = vec![0.0; STEPS];
    let mut nis = vec![0.0; STEPS / 2];
    for run in 0..RUNS {
        let (e, n) = simulate(1000 + run as u64, STEPS);
        for (acc, v) in nees.iter_mut().zip(&e) {
            *acc += v / RUNS as f64;
        }
        for (acc, (_, v)) in nis.iter_mut().zip(&n) {
            *acc += v / RUNS as f64;
        }
    }
    let (lo, hi) = nees_bounds(RUNS, 3);
    let inside = nees.iter().filter(|v| (lo..=hi).contains(*v)).count() as f64 / STEPS as f64;
    let mean = nees.iter().sum::<f64>() / STEPS as f64;
    let (nlo, nhi) = nees_bounds(RUNS, 2);
    let nis_inside =
        nis.iter().filter(|v| (nlo..=nhi).contains(*v)).count() as f64 / nis.len() as f64;
    let nis_mean = nis.iter().sum::<f64>() / nis.len() as f64;
    // The bounds of the grand mean over all RUNS × STEPS samples (too tight if steps correlate,
    // reported for information).
    let (glo, ghi) = nees_bounds(RUNS * STEPS, 3);
    eprintln!(
        "NEES: mean {mean:.3} (dof 3), per-step 95% bounds [{lo:.3}, {hi:.3}], {:.1}% of steps inside; grand-mean bounds [{glo:.3}, {ghi:.3}]",
        100.0 * inside
    );
    eprintln!(
        "NIS: mean {nis_mean:.3} (dof 2), per-step 95% bounds [{nlo:.3}, {nhi:.3}], {:.1}% inside",
        100.0 * nis_inside
    );
    assert!((lo..=hi).contains(&mean), "mean NEES {mean}");
    assert!(inside >= 0.9, "only {inside} of the per-step NEES inside");
    assert!((nlo..=nhi).contains(&nis_mean), "mean NIS {nis_mean}");
    assert!(
        nis_inside >= 0.9,
        "only {nis_inside} of the per-step NIS inside"
    );
}

#[test]
fn iterated_update_converges_on_a_strongly_nonlinear_fix() {
    // A pose prior far from the estimate in heading: the IEKF lands closer to the MAP.
    let sigma = [0.3, 0.3, 0.5];
    let mut results = Vec::new();
    for iterations in [1, 8] {
        let config = EkfConfig {
            gate: no_gate(),
            iterations,
            initial_sigma: Some(sigma.to_vec()),
            ..EkfConfig::default()
        };
        let mut ekf = Ekf::new(&config).unwrap();
        let mut timeline = Timeline::new();
        let x = timeline.state_at(0.0).unwrap();
        ekf.add(
            0.0,
            SensorOutput::new().with_initial(x, Box::new(Erased(SE2::identity()))),
        )
        .unwrap();
        let cov = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.01, 0.01, 0.01]));
        ekf.add(
            0.0,
            SensorOutput::new().with_factor_box(models::prior_se2(
                x,
                SE2::new(1.0, 0.5, 1.2),
                &cov,
            )),
        )
        .unwrap();
        let est: SE2 = *ekf.current().get(x).unwrap();
        assert!(models::finite_pd(ekf.covariance()));
        results.push(est);
    }
    // The MAP of prior N(I, diag σ²) × the fix: Gauss-Newton to convergence, by hand.
    let target = SE2::new(1.0, 0.5, 1.2);
    let p0 = Matrix3::from_diagonal(&Vector3::new(
        sigma[0].powi(2),
        sigma[1].powi(2),
        sigma[2].powi(2),
    ));
    let info0 = p0.try_inverse().unwrap();
    let info_z = Matrix3::identity() * 100.0;
    let mut x = SE2::identity();
    for _ in 0..50 {
        let e0 = x.minus(&SE2::identity());
        let ez = target.inverse().compose(&x).log();
        let j0 = SE2::right_jacobian_inv(&e0);
        let jz = SE2::right_jacobian_inv(&ez);
        let h = j0.transpose() * info0 * j0 + jz.transpose() * info_z * jz;
        let g = j0.transpose() * info0 * e0 + jz.transpose() * info_z * ez;
        x = x.plus(&(-(h.try_inverse().unwrap() * g)));
    }
    let err = |e: &SE2| x.minus(e).norm();
    eprintln!(
        "IEKF: |EKF − MAP| = {:.3e}, |IEKF − MAP| = {:.3e}",
        err(&results[0]),
        err(&results[1])
    );
    assert!(err(&results[1]) < 1e-6);
    assert!(err(&results[1]) < err(&results[0]));
}

#[test]
fn rts_on_se2_beats_the_filter_and_keeps_pd_covariances() {
    let q = Matrix3::from_diagonal(&Vector3::new(
        0.03f64.powi(2),
        0.01f64.powi(2),
        0.01f64.powi(2),
    ));
    let qd = DMatrix::from_fn(3, 3, |i, j| q[(i, j)]);
    let mut errors = [0.0f64; 2];
    for (i, smoother) in [false, true].into_iter().enumerate() {
        let mut rng_run = rand::rngs::StdRng::seed_from_u64(5);
        let config = EkfConfig {
            gate: no_gate(),
            smoother,
            initial_sigma: Some(vec![0.3, 0.3, 0.05]),
            ..EkfConfig::default()
        };
        let mut ekf = Ekf::new(&config).unwrap();
        let mut timeline = Timeline::new();
        let mut truth = vec![SE2::new(0.0, 0.0, 0.0)];
        let mut prev = timeline.state_at(0.0).unwrap();
        ekf.add(
            0.0,
            SensorOutput::new().with_initial(prev, Box::new(Erased(truth[0]))),
        )
        .unwrap();
        for k in 1..=150 {
            let t = k as f64 * 0.1;
            let z = SE2::new(0.15, 0.0, 0.03);
            let next = sample_gaussian(&truth[k - 1].compose(&z), &q, &mut rng_run).unwrap();
            truth.push(next);
            let x = timeline.state_at(t).unwrap();
            let guess = ekf.current().get::<SE2, 3>(prev).unwrap().compose(&z);
            ekf.add(
                t,
                SensorOutput::new()
                    .with_initial(x, Box::new(Erased(guess)))
                    .with_factor_box(between_se2(prev, x, z, &qd)),
            )
            .unwrap();
            if k % 5 == 0 {
                let n = sample_gaussian(
                    &Rn::<2>::default(),
                    &(Matrix2::identity() * 0.09),
                    &mut rng_run,
                )
                .unwrap();
                ekf.add(
                    t,
                    SensorOutput::new().with_factor_box(gnss(x, next.translation() + n.0, 0.3)),
                )
                .unwrap();
            }
            prev = x;
        }
        let estimate = ekf.finish(&timeline).unwrap();
        assert_eq!(estimate.metrics["smoothed"], smoother);
        for ((_, key), truth) in timeline.states().zip(&truth) {
            let x: &SE2 = estimate.values.get(key).unwrap();
            errors[i] += (x.translation() - truth.translation()).norm_squared();
            assert!(models::finite_pd(&estimate.covariances[&key]));
        }
    }
    let (filtered, smoothed) = ((errors[0] / 151.0).sqrt(), (errors[1] / 151.0).sqrt());
    eprintln!("SE2 RTS: position RMSE filtered {filtered:.4} m, smoothed {smoothed:.4} m");
    assert!(smoothed < 0.8 * filtered);
}
