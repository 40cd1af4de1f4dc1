//! The EKF under bad conditions: a GNSS outage, a burst of outliers, a NaN measurement,
//! out-of-order measurements within and beyond `max_lag`, a random-walk prediction without
//! odometry, a state in the past, a robust factor, and a partial (non-square) motion factor.
//! Each leaves a finite PD covariance.
#![allow(clippy::unwrap_used)]

#[path = "common/models.rs"]
mod models;

use estimate_core::{
    BinaryFactor, Estimate, Estimator, Factor, Huber, Key, Residual2, SensorOutput, Timeline,
    UnaryFactor,
};
use estimate_fusion::{Ekf, EkfConfig, RejectReason};
use estimate_manifold::{Erased, LieGroup, Manifold, SE2};
use models::{GnssPosition, between_se2, finite_pd, gnss, noise};
use nalgebra::{DMatrix, SMatrix, SVector, Vector2};

const DT: f64 = 0.1;

fn odo_cov() -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
        0.02f64.powi(2),
        0.01f64.powi(2),
        0.005f64.powi(2),
    ]))
}

/// The true pose at step `k` of a gentle arc.
fn truth(k: usize) -> SE2 {
    let mut x = SE2::new(0.0, 0.0, 0.1);
    for i in 0..k {
        x = x.compose(&step(i));
    }
    x
}

fn step(i: usize) -> SE2 {
    SE2::new(0.2, 0.0, 0.05 * (0.1 * i as f64).cos())
}

fn config() -> EkfConfig {
    EkfConfig {
        initial_sigma: Some(vec![0.5, 0.5, 0.1]),
        ..EkfConfig::default()
    }
}

/// Drives the filter: odometry every step, GNSS from `fix(k)` (None: no fix).
struct Run {
    ekf: Ekf,
    timeline: Timeline,
    keys: Vec<Key>,
}

impl Run {
    fn new(config: &EkfConfig) -> Self {
        let mut ekf = Ekf::new(config).unwrap();
        let mut timeline = Timeline::new();
        let x0 = timeline.state_at(0.0).unwrap();
        ekf.add(
            0.0,
            SensorOutput::new().with_initial(x0, Box::new(Erased(truth(0)))),
        )
        .unwrap();
        Self {
            ekf,
            timeline,
            keys: vec![x0],
        }
    }

    fn odometry(&mut self, k: usize) {
        let t = k as f64 * DT;
        let x = self.timeline.state_at(t).unwrap();
        let prev = self.keys[k - 1];
        let guess = self
            .ekf
            .current()
            .get::<SE2, 3>(prev)
            .unwrap()
            .compose(&step(k - 1));
        let mut out = SensorOutput::new().with_initial(x, Box::new(Erased(guess)));
        out.factors
            .push(between_se2(prev, x, step(k - 1), &odo_cov()));
        self.ekf.add(t, out).unwrap();
        self.keys.push(x);
    }

    fn fix(&mut self, k: usize, z: Vector2<f64>) {
        let mut out = SensorOutput::new();
        out.factors.push(gnss(self.keys[k], z, 0.3));
        self.ekf.add(k as f64 * DT, out).unwrap();
    }

    fn trace(&self) -> f64 {
        self.ekf
            .marginal(*self.keys.last().unwrap())
            .unwrap()
            .trace()
    }
}

/// A deterministic "noisy" fix near the truth.
fn fix_near_truth(k: usize) -> Vector2<f64> {
    truth(k).translation()
        + Vector2::new(0.2 * (1.3 * k as f64).sin(), -0.2 * (0.7 * k as f64).cos())
}

#[test]
fn gnss_outage_grows_the_covariance_finitely() {
    let mut run = Run::new(&config());
    let mut traces = Vec::new();
    for k in 1..=120 {
        run.odometry(k);
        if !(40..90).contains(&k) {
            run.fix(k, fix_near_truth(k));
        }
        traces.push(run.trace());
        assert!(finite_pd(run.ekf.covariance()), "step {k}");
    }
    // During the outage the covariance only grows.
    for k in 41..89 {
        assert!(
            traces[k] > traces[k - 1],
            "step {k}: {} -> {}",
            traces[k - 1],
            traces[k]
        );
    }
    assert!(traces[88] > 3.0 * traces[38]);
    // And shrinks back once fixes return.
    assert!(traces[119] < 0.5 * traces[88]);
    let est: &SE2 = run.ekf.current().get(*run.keys.last().unwrap()).unwrap();
    assert!((est.translation() - truth(120).translation()).norm() < 1.0);
    assert!(run.ekf.rejections().is_empty());
}

#[test]
fn a_burst_of_outliers_is_gated_and_reported() {
    let mut run = Run::new(&config());
    for k in 1..=60 {
        run.odometry(k);
        let z = if (30..35).contains(&k) {
            fix_near_truth(k) + Vector2::new(25.0, -40.0)
        } else {
            fix_near_truth(k)
        };
        run.fix(k, z);
        assert!(finite_pd(run.ekf.covariance()));
    }
    let rejected = run.ekf.rejections();
    assert_eq!(rejected.len(), 5, "{rejected:?}");
    for (i, r) in rejected.iter().enumerate() {
        assert_eq!(r.reason, RejectReason::Gated);
        assert_eq!(r.factor, "gnss_position");
        assert!((r.stamp - (30 + i) as f64 * DT).abs() < 1e-12);
        assert!(r.d2.unwrap() > 1000.0);
    }
    let est: &SE2 = run.ekf.current().get(*run.keys.last().unwrap()).unwrap();
    assert!((est.translation() - truth(60).translation()).norm() < 0.5);
    let timeline = run.timeline.clone();
    let e = run.ekf.finish(&timeline).unwrap();
    assert_eq!(e.metrics["rejected"], 5);
    assert_eq!(e.metrics["rejected_list"].as_array().unwrap().len(), 5);
    assert_eq!(e.metrics["rejected_list"][0]["reason"], "gated");
    assert_eq!(e.metrics["updates"], 55);
}

#[test]
fn a_nan_measurement_is_rejected_and_reported() {
    let mut run = Run::new(&config());
    for k in 1..=10 {
        run.odometry(k);
        let z = if k == 5 {
            Vector2::new(f64::NAN, 1.0)
        } else {
            fix_near_truth(k)
        };
        run.fix(k, z);
        assert!(finite_pd(run.ekf.covariance()));
        let est: &SE2 = run.ekf.current().get(run.keys[k]).unwrap();
        assert!(est.log().iter().all(|v| v.is_finite()));
    }
    let r = run.ekf.rejections();
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].reason, RejectReason::NonFinite);
    assert!((r[0].stamp - 0.5).abs() < 1e-12);
}

fn assert_estimates_equal(a: &Estimate, b: &Estimate, timeline: &Timeline, tol: f64) -> f64 {
    let mut worst = 0.0f64;
    for (_, key) in timeline.states() {
        let xa: &SE2 = a.values.get(key).unwrap();
        let xb: &SE2 = b.values.get(key).unwrap();
        worst = worst.max(xa.minus(xb).amax());
        worst = worst.max((&a.covariances[&key] - &b.covariances[&key]).amax());
    }
    assert!(worst < tol, "max difference {worst:e}");
    worst
}

fn in_order_and_delayed(smoother: bool, delayed_step: usize, delivered_after: usize) -> (Run, Run) {
    let cfg = EkfConfig {
        max_lag: 1.0,
        smoother,
        ..config()
    };
    let mut a = Run::new(&cfg);
    let mut b = Run::new(&cfg);
    for k in 1..=30 {
        a.odometry(k);
        a.fix(k, fix_near_truth(k));
        b.odometry(k);
        if k != delayed_step {
            b.fix(k, fix_near_truth(k));
        }
        if k == delivered_after {
            b.fix(delayed_step, fix_near_truth(delayed_step));
        }
        assert!(finite_pd(b.ekf.covariance()));
    }
    (a, b)
}

#[test]
fn an_out_of_order_fix_within_the_lag_is_replayed_exactly() {
    for smoother in [false, true] {
        let (mut a, mut b) = in_order_and_delayed(smoother, 10, 14);
        assert_eq!(b.ekf.counters().replays, 1);
        assert!(b.ekf.rejections().is_empty());
        let timeline = a.timeline.clone();
        let ea = a.ekf.finish(&timeline).unwrap();
        let eb = b.ekf.finish(&timeline).unwrap();
        let worst = assert_estimates_equal(&ea, &eb, &timeline, 1e-9);
        eprintln!("replay (smoother = {smoother}): max difference to the in-order run {worst:.3e}");
        assert_eq!(ea.metrics["updates"], eb.metrics["updates"]);
    }
}

#[test]
fn an_out_of_order_fix_beyond_the_lag_is_rejected() {
    // max_lag = 1 s = 10 steps; the fix for step 3 arrives after step 20.
    let (_, b) = in_order_and_delayed(false, 3, 20);
    let r = b.ekf.rejections();
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!(r[0].reason, RejectReason::BeyondLag);
    assert_eq!(b.ekf.counters().replays, 0);
    assert!(finite_pd(b.ekf.covariance()));
    // Without a buffer (max_lag = 0) any delayed factor is rejected.
    let mut c = Run::new(&config());
    for k in 1..=5 {
        c.odometry(k);
    }
    c.fix(2, fix_near_truth(2));
    assert_eq!(c.ekf.rejections()[0].reason, RejectReason::BeyondLag);
}

#[test]
fn a_new_state_in_the_past_is_rejected() {
    let mut run = Run::new(&config());
    for k in 1..=5 {
        run.odometry(k);
    }
    let past = run.timeline.insert_past(0.25);
    let mut out = SensorOutput::new().with_initial(past, Box::new(Erased(truth(2))));
    out.factors.push(gnss(past, fix_near_truth(2), 0.3));
    run.ekf.add(0.25, out).unwrap();
    assert_eq!(run.ekf.rejections()[0].reason, RejectReason::PastState);
    assert!(!run.ekf.current().contains(past));
}

#[test]
fn without_odometry_the_random_walk_predicts() {
    let cfg = EkfConfig {
        process_noise: Some(vec![0.04, 0.04, 0.01]),
        ..config()
    };
    let mut ekf = Ekf::new(&cfg).unwrap();
    let mut timeline = Timeline::new();
    let x0 = timeline.state_at(0.0).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(x0, Box::new(Erased(SE2::new(1.0, 2.0, 0.3)))),
    )
    .unwrap();
    let p0 = ekf.marginal(x0).unwrap();
    let x1 = timeline.state_at(2.0).unwrap();
    let mut out = SensorOutput::new().with_initial(x1, Box::new(Erased(SE2::identity())));
    out.factors.push(gnss(x1, Vector2::new(1.1, 2.1), 0.3));
    ekf.add(2.0, out).unwrap();
    assert_eq!(ekf.counters().process_predictions, 1);
    assert_eq!(ekf.layout().len(), 1);
    // The filtered x0 is carried as the mean (not the initial guess), P grows by Q Δt, the fix
    // pulls it.
    let x: &SE2 = ekf.current().get(x1).unwrap();
    assert!(x.x() > 1.0 && x.x() < 1.1 && (x.theta() - 0.3).abs() < 1e-9);
    assert_eq!(ekf.marginal(x0).unwrap(), p0);
    assert!(finite_pd(ekf.covariance()));
    // Without process noise and odometry, a new state is an error, not a panic.
    let mut strict = Ekf::new(&config()).unwrap();
    strict
        .add(
            0.0,
            SensorOutput::new().with_initial(x0, Box::new(Erased(SE2::identity()))),
        )
        .unwrap();
    // (initial_sigma applies to states, so this one enters from its prior instead.)
    let out = SensorOutput::new().with_initial(x1, Box::new(Erased(SE2::identity())));
    strict.add(2.0, out).unwrap();
    assert_eq!(strict.counters().priors, 2);
    let mut none = Ekf::new(&EkfConfig::default()).unwrap();
    let err = none
        .add(
            0.0,
            SensorOutput::new().with_initial(x0, Box::new(Erased(SE2::identity()))),
        )
        .unwrap_err();
    assert!(err.to_string().contains("initial_sigma"), "{err}");
}

#[test]
fn a_robust_factor_is_reweighted() {
    let run_with = |robust: bool| {
        let mut run = Run::new(&EkfConfig {
            gate: Some(estimate_fusion::gating::GateConfig {
                enabled: false,
                ..Default::default()
            }),
            ..config()
        });
        run.odometry(1);
        let z = truth(1).translation() + Vector2::new(3.0, 0.0);
        let cov = DMatrix::from_diagonal_element(2, 2, 0.09);
        let mut f = UnaryFactor::new(GnssPosition { z }, run.keys[1], noise(&cov)).unwrap();
        if robust {
            f = f.with_robust(Box::new(Huber::new(1.345).unwrap()));
        }
        run.ekf.add(DT, SensorOutput::new().with_factor(f)).unwrap();
        assert!(finite_pd(run.ekf.covariance()));
        let x: SE2 = *run.ekf.current().get(run.keys[1]).unwrap();
        (
            x.x() - truth(1).x(),
            run.ekf.marginal(run.keys[1]).unwrap().trace(),
        )
    };
    let (plain, p_plain) = run_with(false);
    let (robust, p_robust) = run_with(true);
    assert!(robust > 0.0 && robust < 0.7 * plain, "{robust} vs {plain}");
    assert!(p_robust > p_plain);
}

/// A relative-translation factor `r = R_aᵀ (t_b − t_a) − z`: 2 rows on a 3-dof new pose.
#[derive(Debug, Clone)]
struct RelativeTranslation {
    z: Vector2<f64>,
}

impl Residual2<3, 3, 2> for RelativeTranslation {
    type A = SE2;
    type B = SE2;
    fn name(&self) -> &str {
        "relative_translation"
    }
    fn residual(&self, a: &SE2, b: &SE2) -> SVector<f64, 2> {
        a.between(b).translation() - self.z
    }
}

#[test]
fn a_partial_motion_factor_updates_the_jointly_augmented_state() {
    let cfg = EkfConfig {
        process_noise: Some(vec![1.0, 1.0, 0.01]),
        ..config()
    };
    let mut ekf = Ekf::new(&cfg).unwrap();
    let mut timeline = Timeline::new();
    let x0 = timeline.state_at(0.0).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(x0, Box::new(Erased(SE2::identity()))),
    )
    .unwrap();
    let x1 = timeline.state_at(1.0).unwrap();
    let cov = DMatrix::from_diagonal_element(2, 2, 1e-4);
    let f = BinaryFactor::new(
        RelativeTranslation {
            z: Vector2::new(1.0, 0.0),
        },
        x0,
        x1,
        noise(&cov),
    )
    .unwrap();
    let f: Box<dyn Factor> = Box::new(f);
    let mut out = SensorOutput::new().with_initial(x1, Box::new(Erased(SE2::identity())));
    out.factors.push(f);
    ekf.add(1.0, out).unwrap();
    let c = ekf.counters();
    assert_eq!((c.predictions, c.process_predictions, c.updates), (0, 1, 1));
    let x: &SE2 = ekf.current().get(x1).unwrap();
    assert!((x.x() - 1.0).abs() < 0.05, "{}", x.x());
    assert!(finite_pd(ekf.covariance()));
    let _ = SMatrix::<f64, 2, 3>::zeros();
}
