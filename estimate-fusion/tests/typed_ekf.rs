//! The statically typed EKF ([`TypedEkf`]) against the dynamic [`Ekf`] on the same SE(2)
//! odometry + GNSS sequence (same estimate and covariance to 1e-12), against a closed-form
//! Kalman filter on a linear-Gaussian `Rn<4>` model, its rejections (gate, NaN, non-PD, singular
//! motion) leaving the filter unchanged, and the NEES of a simulated SE(2) run.
#![allow(clippy::unwrap_used)]

#[path = "common/models.rs"]
mod models;

use estimate_core::metrics::nees::nees_bounds;
use estimate_core::{
    BetweenResidual, Estimator, Key, PriorResidual, Residual1, Residual2, SensorOutput,
};
use estimate_fusion::gating::Threshold;
use estimate_fusion::typed_ekf::Covariance;
use estimate_fusion::{Ekf, EkfConfig, Gate, TypedEkf, TypedEkfError, UpdateOutcome};
use estimate_manifold::{Erased, LieGroup, Manifold, Rn, SE2, sample_gaussian};
use models::{GnssPosition, LinearMotion, LinearObservation, between_se2, gnss, prior_se2};
use nalgebra::{DMatrix, Matrix2, Matrix3, Matrix4, SMatrix, SVector, Vector2, Vector3, Vector4};
use rand::SeedableRng;
use rand::rngs::StdRng;

const INITIAL_SIGMA: [f64; 3] = [0.5, 0.5, 0.05];
const ODO_SIGMA: [f64; 3] = [0.02, 0.01, 0.005];
const GNSS_SIGMA: f64 = 0.5;

fn diag3(sigmas: [f64; 3]) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::from_iterator(sigmas.iter().map(|s| s * s)))
}

fn cov<const N: usize>(m: SMatrix<f64, N, N>) -> Covariance<N> {
    Covariance::new(m).unwrap()
}

fn dynamic(m: &Matrix3<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(3, 3, m.as_slice())
}

/// One measurement of the comparison sequence.
enum Fix {
    Gnss(Vector2<f64>),
    Pose(SE2),
}

#[test]
fn typed_filter_matches_the_dynamic_ekf_on_se2_with_gnss() {
    let q = cov(diag3(ODO_SIGMA));
    let r_gnss = cov(Matrix2::identity() * GNSS_SIGMA * GNSS_SIGMA);
    let r_pose = cov(diag3([0.3, 0.3, 0.02]));
    let config = EkfConfig {
        initial_sigma: Some(INITIAL_SIGMA.to_vec()),
        ..EkfConfig::default()
    };
    let x0 = SE2::new(0.2, -0.1, 0.3);
    let mut ekf = Ekf::new(&config).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(Key::new('x', 0), Box::new(Erased(x0))),
    )
    .unwrap();
    let mut typed = TypedEkf::new(x0, cov(diag3(INITIAL_SIGMA))).unwrap();
    let (mut accepted, mut gated) = (0, 0);
    for k in 0..60u64 {
        let t = k as f64;
        // A curving path, a fix off the estimate by a varying offset, an outlier every 17th
        // step, a full-pose fix every 10th.
        let odo = SE2::new(0.1 + 0.01 * (0.3 * t).sin(), 0.02 * (0.1 * t).cos(), 0.05);
        let (prev, x) = (Key::new('x', k), Key::new('x', k + 1));
        let guess = ekf.current().get::<SE2, 3>(prev).unwrap().compose(&odo);
        let mut predict = SensorOutput::new().with_initial(x, Box::new(Erased(guess)));
        predict
            .factors
            .push(between_se2(prev, x, odo, &dynamic(q.matrix())));
        ekf.add(t + 1.0, predict).unwrap();
        // Both prediction paths: Gauss-Newton on the residual, and the closed form.
        let between = BetweenResidual::new(odo);
        if k % 2 == 0 {
            typed.predict(&between, &q).unwrap();
        } else {
            typed.predict_between(&between, &q).unwrap();
        }
        let offset = Vector2::new(0.3 * (0.7 * t).cos(), 0.2 * (0.4 * t).sin());
        let outlier = if k % 17 == 5 { 10.0 } else { 0.0 };
        let fix = if k % 10 == 3 {
            Fix::Pose(typed.state().compose(&SE2::new(0.1, -0.05, 0.01)))
        } else {
            Fix::Gnss(typed.state().translation() + offset + Vector2::new(outlier, 0.0))
        };
        let mut update = SensorOutput::new();
        let outcome = match fix {
            Fix::Gnss(z) => {
                update.factors.push(gnss(x, z, GNSS_SIGMA));
                typed.update(&GnssPosition { z }, &r_gnss).unwrap()
            }
            Fix::Pose(z) => {
                update
                    .factors
                    .push(prior_se2(x, z, &dynamic(r_pose.matrix())));
                typed.update(&PriorResidual::new(z), &r_pose).unwrap()
            }
        };
        let rejected_before = ekf.rejections().len();
        ekf.add(t + 1.0, update).unwrap();
        match outcome {
            UpdateOutcome::Accepted { d2 } => {
                accepted += 1;
                let innovation = ekf.last_innovation().unwrap();
                assert!((innovation.d2 - d2).abs() < 1e-12, "step {k}: d²");
            }
            UpdateOutcome::Gated { .. } => {
                gated += 1;
                assert_eq!(ekf.rejections().len(), rejected_before + 1, "step {k}");
            }
        }
        let xd: &SE2 = ekf.current().get(x).unwrap();
        let pd = ekf.marginal(x).unwrap();
        let dx = typed.state().minus(xd).amax();
        let dp = (dynamic(typed.covariance()) - &pd).amax();
        assert!(
            dx < 1e-12 && dp < 1e-12,
            "step {k}: |Δx| {dx:e}, |ΔP| {dp:e}"
        );
    }
    assert!(
        gated >= 3 && accepted >= 50,
        "{accepted} accepted, {gated} gated"
    );
}

#[test]
fn linear_gaussian_case_equals_the_closed_form_kalman_filter() {
    let dt = 0.5;
    let f = Matrix4::new(
        1.0, 0.0, dt, 0.0, //
        0.0, 1.0, 0.0, dt, //
        0.0, 0.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    );
    let (g, qa) = (
        SMatrix::<f64, 4, 2>::new(0.5 * dt * dt, 0.0, 0.0, 0.5 * dt * dt, dt, 0.0, 0.0, dt),
        0.3,
    );
    let q = g * g.transpose() * qa + Matrix4::identity() * 1e-6;
    let h = SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let r = Matrix2::new(0.2, 0.05, 0.05, 0.1);
    let (mut m, mut p) = (Vector4::new(1.0, -2.0, 0.5, 0.3), Matrix4::identity() * 2.0);
    let (qc, rc) = (cov(q), cov(r));
    let mut typed = TypedEkf::new(Rn(m), cov(p))
        .unwrap()
        .with_gate(Gate::new(Threshold::Off));
    let mut by_jacobian = typed.clone();
    let motion = LinearMotion { f };
    for k in 0..30 {
        let t = f64::from(k);
        let z = Vector2::new(1.0 + 0.2 * t + (1.3 * t).sin(), -2.0 + 0.1 * t * t / 10.0);
        // Closed form: x ← F x, P ← F P Fᵀ + Q; K = P Hᵀ (H P Hᵀ + R)⁻¹, x ← x + K (z − H x),
        // P ← (I − K H) P.
        m = f * m;
        p = f * p * f.transpose() + q;
        let s = h * p * h.transpose() + r;
        let kg = p * h.transpose() * s.try_inverse().unwrap();
        let innovation = z - h * m;
        let d2 = innovation.dot(&(s.try_inverse().unwrap() * innovation));
        m += kg * innovation;
        p = (Matrix4::identity() - kg * h) * p;
        // The typed filter, from the motion residual and from (F, Q) directly.
        typed.predict(&motion, &qc).unwrap();
        by_jacobian
            .predict_with(Rn(f * by_jacobian.state().0), &f, &qc)
            .unwrap();
        let observation = LinearObservation {
            h,
            z,
            name: "position",
        };
        for filter in [&mut typed, &mut by_jacobian] {
            match filter.update(&observation, &rc).unwrap() {
                UpdateOutcome::Accepted { d2: got } => assert!((got - d2).abs() < 1e-12),
                gated => panic!("{gated:?} with the gate off"),
            }
            let dm = (filter.state().0 - m).amax();
            let dp = (filter.covariance() - p).amax();
            assert!(
                dm < 1e-12 && dp < 1e-12,
                "step {k}: |Δm| {dm:e}, |ΔP| {dp:e}"
            );
        }
    }
}

/// A motion residual that does not depend on the new state: `J'` is zero.
#[derive(Debug)]
struct Blind;

impl Residual2<3, 3, 3> for Blind {
    type A = SE2;
    type B = SE2;
    fn name(&self) -> &str {
        "blind"
    }
    fn residual(&self, a: &SE2, _b: &SE2) -> SVector<f64, 3> {
        a.log()
    }
}

/// A residual without an analytic Jacobian whose value is NaN past `x = 5`.
#[derive(Debug)]
struct NanBeyond;

impl Residual1<3, 1> for NanBeyond {
    type A = SE2;
    fn name(&self) -> &str {
        "nan_beyond"
    }
    fn residual(&self, x: &SE2) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(if x.x() > 5.0 { f64::NAN } else { x.x() })
    }
}

#[test]
fn rejections_return_typed_errors_and_leave_the_filter_unchanged() {
    let p0 = diag3([0.2, 0.2, 0.05]);
    let mut ekf = TypedEkf::new(SE2::new(6.0, 0.0, 0.1), cov(p0)).unwrap();
    let r = cov(Matrix2::identity() * 0.01);
    let unchanged = |ekf: &TypedEkf<SE2, 3>| {
        assert_eq!(*ekf.state(), SE2::new(6.0, 0.0, 0.1));
        assert_eq!(*ekf.covariance(), p0);
    };
    // An outlier 5 m away is gated (χ²₂(0.99) ≈ 9.21).
    let outlier = GnssPosition {
        z: Vector2::new(11.0, 0.0),
    };
    match ekf.update(&outlier, &r).unwrap() {
        UpdateOutcome::Gated { d2, threshold } => {
            assert!(
                d2 > threshold && (threshold - 9.2103).abs() < 1e-3,
                "{d2} {threshold}"
            );
        }
        accepted => panic!("{accepted:?}"),
    }
    unchanged(&ekf);
    // A looser gate per residual name lets it through.
    let mut loose = ekf
        .clone()
        .with_gate(Gate::default().with("gnss_position", Threshold::Chi2(1e6)));
    assert!(matches!(
        loose.update(&outlier, &r).unwrap(),
        UpdateOutcome::Accepted { .. }
    ));
    assert!(loose.state().x() > 9.5, "{}", loose.state().x()); // K ≈ 0.04 / 0.05 of the 5 m
    // A NaN measurement, a NaN residual from a numerically differentiated model.
    let nan = GnssPosition {
        z: Vector2::new(f64::NAN, 0.0),
    };
    assert!(matches!(
        ekf.update(&nan, &r),
        Err(TypedEkfError::NonFinite { ref input, .. }) if input == "gnss_position"
    ));
    assert!(matches!(
        ekf.update(&NanBeyond, &cov(SMatrix::<f64, 1, 1>::new(0.1))),
        Err(TypedEkfError::NonFinite { .. })
    ));
    unchanged(&ekf);
    // Non-PD, asymmetric and NaN covariances are rejected when built.
    for bad in [
        Matrix2::new(0.01, 0.0, 0.0, -0.01),
        Matrix2::new(0.01, 0.005, 0.0, 0.01),
        Matrix2::new(0.0, 0.0, 0.0, 0.0),
    ] {
        let err = Covariance::new(bad).unwrap_err();
        assert!(
            matches!(err, TypedEkfError::NotPositiveDefinite { .. }),
            "{err}"
        );
    }
    assert!(matches!(
        Covariance::new(Matrix2::new(f64::NAN, 0.0, 0.0, 0.01)),
        Err(TypedEkfError::NonFinite { .. })
    ));
    assert!(matches!(
        Covariance::from_sigmas([0.1, 0.0]),
        Err(TypedEkfError::NotPositiveDefinite { .. })
    ));
    let fix = GnssPosition {
        z: Vector2::new(6.1, 0.0),
    };
    // Predictions: NaN odometry, a residual that does not determine the
    // new state, a NaN transition.
    let q = cov(diag3(ODO_SIGMA));
    let nan_odo = BetweenResidual::new(SE2::new(f64::NAN, 0.0, 0.0));
    assert!(matches!(
        ekf.predict(&nan_odo, &q),
        Err(TypedEkfError::NonFinite { .. })
    ));
    assert!(matches!(
        ekf.predict_between(&nan_odo, &q),
        Err(TypedEkfError::NonFinite { .. })
    ));
    let odo = BetweenResidual::new(SE2::new(0.1, 0.0, 0.0));
    let err = ekf.predict(&Blind, &q).unwrap_err();
    assert!(matches!(err, TypedEkfError::Singular { .. }), "{err}");
    assert!(err.to_string().contains("blind"));
    let mut f = Matrix3::identity();
    f[(0, 2)] = f64::INFINITY;
    assert!(matches!(
        ekf.predict_with(SE2::new(6.1, 0.0, 0.1), &f, &q),
        Err(TypedEkfError::NonFinite { .. })
    ));
    unchanged(&ekf);
    // The constructor.
    assert!(matches!(
        TypedEkf::new(SE2::new(f64::NAN, 0.0, 0.0), cov(p0)),
        Err(TypedEkfError::NonFinite { .. })
    ));
    // And after all that the filter still works.
    ekf.predict(&odo, &q).unwrap();
    assert!(matches!(
        ekf.update(&fix, &r).unwrap(),
        UpdateOutcome::Accepted { .. }
    ));
}

#[test]
fn nees_of_a_simulated_se2_run_is_inside_the_95_percent_bounds() {
    // 60 Monte Carlo runs of 50 steps: truth X' = X U, odometry Z = U Exp(w), w ~ N(0, Q),
    // GNSS z = t(X) + v, v ~ N(0, σ² I), the filter started at X₀ Exp(e), e ~ N(0, P₀).
    const RUNS: usize = 60;
    const STEPS: usize = 50;
    let q = cov(diag3([0.05, 0.02, 0.02]));
    let p0 = cov(diag3([0.5, 0.5, 0.1]));
    let r = cov(Matrix2::identity() * 0.3 * 0.3);
    let u = SE2::new(0.5, 0.0, 0.08);
    let mut rng = StdRng::seed_from_u64(20_261_215);
    let mut nees = vec![0.0; STEPS];
    for _ in 0..RUNS {
        let mut truth = SE2::new(1.0, 2.0, 0.5);
        let start = sample_gaussian(&truth, p0.matrix(), &mut rng).unwrap();
        // The gate off: every fix is drawn from the model, none is an outlier.
        let mut ekf = TypedEkf::new(start, p0)
            .unwrap()
            .with_gate(Gate::new(Threshold::Off));
        for slot in &mut nees {
            truth = truth.compose(&u);
            let z = sample_gaussian(&u, q.matrix(), &mut rng).unwrap();
            ekf.predict_between(&BetweenResidual::new(z), &q).unwrap();
            let noisy = sample_gaussian(&Rn(truth.translation()), r.matrix(), &mut rng).unwrap();
            let outcome = ekf.update(&GnssPosition { z: noisy.0 }, &r).unwrap();
            assert!(matches!(outcome, UpdateOutcome::Accepted { .. }));
            let e = truth.minus(ekf.state());
            *slot += e.dot(&(ekf.covariance().try_inverse().unwrap() * e)) / RUNS as f64;
        }
    }
    let (lo, hi) = nees_bounds(RUNS, 3);
    let outside: Vec<(usize, f64)> = nees
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, v)| *v < lo || *v > hi)
        .collect();
    // At 95 % bounds a consistent filter has about 5 % of the steps outside.
    assert!(
        outside.len() <= STEPS / 10,
        "NEES outside [{lo:.3}, {hi:.3}] at {outside:?}"
    );
    let mean = nees.iter().sum::<f64>() / STEPS as f64;
    assert!((2.5..3.5).contains(&mean), "mean NEES {mean}");
}
