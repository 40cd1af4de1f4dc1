//! Gauss-Markov augmented states — the shaping-filter augmentation for coloured measurement
//! errors (`augment = [{ ..., gauss_markov = { tau } }]`) — and the `gnss` sensor's
//! `bias_state` that uses one:
//!
//! - the exact discretisation: with no measurement, the mean decays as `e^{−T/τ}`, the
//!   variance follows `σ²(1 − e^{−2T/τ}) + e^{−2T/τ} σ₀²` and the cross-covariance with the pose
//!   decays as `e^{−T/τ}`, for uneven steps, in the EKF and the UKF;
//! - on the seed-000 P-path (wheels + DGPS with Gauss-Markov errors, σ 0.4 m, τ 30 s) over
//!   30 Monte Carlo seeds, the EKF with the GNSS error as a Gauss-Markov state is consistent
//!   (the position NEES averaged over the seeds inside its 95 % interval at nearly every epoch),
//!   while the EKF that takes the same errors as white with the same σ is overconfident;
//! - the config errors (both process models, a bad τ, `bias_state` with `gauss_markov` noise or
//!   with `lever_arm_state`, an undeclared or mis-dimensioned state).
#![allow(clippy::unwrap_used)]

#[path = "common/p_path.rs"]
mod p_path;

use estimate_core::metrics::nees::nees_bounds;
use estimate_core::{
    BinaryFactor, ConfigFormat, Diagonal, Estimator, Key, PriorResidual, RunOutcome, SensorOutput,
    Timeline, UnaryFactor, parse_config,
};
use estimate_fusion::ekf::augmented_key;
use estimate_fusion::{Ekf, EkfConfig};
use estimate_manifold::{Erased, LieGroup, Manifold, Rn, SE2};
use estimate_sensors::augmented::HeadingOffsetResidual;
use nalgebra::{Vector1, Vector2};

/// Mean, variance and pose cross-covariance of a Gauss-Markov state after uneven predictions
/// with no measurement on it: the closed forms of the stationary first-order process from the
/// post-update moments at `t = 0`.
#[test]
fn the_gauss_markov_state_follows_the_exact_discretisation() {
    let (tau, sigma, sigma0) = (2.0, 0.5, 1.0);
    let config: EkfConfig = parse_config(
        &format!(
            "initial_sigma = [0.1]\nprocess_noise = [0.01]\ngate = {{ enabled = false }}\n\
             augment = [\n\
             {{ name = \"b\", dim = 2, prior = [0.3, -0.2], sigma = [{sigma0}], gauss_markov = {{ tau = {tau}, sigma = [{sigma}] }} }},\n\
             {{ name = \"h\", dim = 1, prior = [0.0], sigma = [{sigma0}], gauss_markov = {{ tau = {tau} }} }},\n\
             ]"
        ),
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    let (b, h) = (augmented_key("b"), augmented_key("h"));
    for unscented in [false, true] {
        let mut ekf = if unscented {
            Ekf::unscented(&config).unwrap()
        } else {
            Ekf::new(&config).unwrap()
        };
        // t = 0: the pose, both states, and a heading with an offset `h`, which correlates `h`
        // with the pose.
        let x0 = Key::new('x', 0);
        let heading = BinaryFactor::new(
            HeadingOffsetResidual { z: 0.4 },
            x0,
            h,
            Box::new(Diagonal::from_sigmas(&[0.05]).unwrap()),
        )
        .unwrap();
        ekf.add(
            0.0,
            SensorOutput::new()
                .with_factor(heading)
                .with_initial(x0, Box::new(Erased(SE2::identity())))
                .with_initial(b, Box::new(Erased(Rn::<2>::default())))
                .with_initial(h, Box::new(Erased(Rn::<1>::default()))),
        )
        .unwrap();
        let h0: Rn<1> = *ekf.current().get(h).unwrap();
        let slot = |ekf: &Ekf, k: Key| ekf.layout().find(k).unwrap().offset;
        let var_h0 = ekf.marginal(h).unwrap()[(0, 0)];
        let cross0 = ekf.covariance()[(slot(&ekf, x0) + 2, slot(&ekf, h))];
        assert!(h0.0[0].abs() > 0.1, "the heading moved the offset: {h0:?}");
        assert!(cross0.abs() > 1e-4, "the update correlated h with the pose");
        assert!(
            var_h0 < 0.05 * sigma0 * sigma0,
            "the update informed h: {var_h0}"
        );
        // Random-walk poses (no motion factor) at uneven stamps.
        let mut previous = x0;
        for (k, t) in [(1u64, 0.5), (2, 0.6), (3, 2.1), (4, 5.0)] {
            let x = Key::new('x', k);
            ekf.add(
                t,
                SensorOutput::new().with_initial(x, Box::new(Erased(SE2::identity()))),
            )
            .unwrap();
            let phi: f64 = (-t / tau).exp();
            let pb = ekf.marginal(b).unwrap();
            let mb: Rn<2> = *ekf.current().get(b).unwrap();
            for (i, prior) in [0.3, -0.2].iter().enumerate() {
                let expected = sigma * sigma * (1.0 - phi * phi) + phi * phi * sigma0 * sigma0;
                assert!(
                    (pb[(i, i)] - expected).abs() < 1e-12,
                    "unscented {unscented}, t = {t}: var b[{i}] = {} (expected {expected})",
                    pb[(i, i)]
                );
                assert!((mb.0[i] - phi * prior).abs() < 1e-12, "{mb:?}");
            }
            assert!(pb[(0, 1)].abs() < 1e-15, "{pb}");
            let var_h = ekf.marginal(h).unwrap()[(0, 0)];
            let expected_h = sigma0 * sigma0 * (1.0 - phi * phi) + phi * phi * var_h0;
            assert!(
                (var_h - expected_h).abs() < 1e-12,
                "{var_h} vs {expected_h}"
            );
            let mh: Rn<1> = *ekf.current().get(h).unwrap();
            assert!((mh.0[0] - phi * h0.0[0]).abs() < 1e-12);
            // The new pose is a copy of the previous one (random walk), so its covariance
            // with `h` is the decayed one of the first pose.
            let cross = ekf.covariance()[(slot(&ekf, x) + 2, slot(&ekf, h))];
            assert!(
                (cross - phi * cross0).abs() < 1e-12,
                "t = {t}: cov(θ, h) = {cross} (expected {})",
                phi * cross0
            );
            assert!(!ekf.layout().contains(previous), "the old pose left");
            previous = x;
        }
    }
}

/// The RTS smoother's transition of a Gauss-Markov state is `φ`: a measurement of the state
/// at `T` moves the smoothed first pose, correlated with the state at 0, by
/// `φ_T C (y − ŷ) / (P_hh(T) + R)` (`C = Cov(θ₀, h₀)`, the exact Gaussian conditioning), not by
/// the amount a constant state (transition 1) would give.
#[test]
fn the_smoother_conditions_through_the_decayed_state() {
    let tau: f64 = 2.0;
    let config: EkfConfig = parse_config(
        &format!(
            "initial_sigma = [0.1]\nprocess_noise = [0.01]\ngate = {{ enabled = false }}\n\
             smoother = true\n\
             augment = [{{ name = \"h\", dim = 1, prior = [0.0], sigma = [1.0], gauss_markov = {{ tau = {tau} }} }}]"
        ),
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    let h = augmented_key("h");
    for unscented in [false, true] {
        let mut ekf = if unscented {
            Ekf::unscented(&config).unwrap()
        } else {
            Ekf::new(&config).unwrap()
        };
        let mut timeline = Timeline::new();
        let x0 = timeline.state_at(0.0).unwrap();
        let heading = BinaryFactor::new(
            HeadingOffsetResidual { z: 0.4 },
            x0,
            h,
            Box::new(Diagonal::from_sigmas(&[0.05]).unwrap()),
        )
        .unwrap();
        ekf.add(
            0.0,
            SensorOutput::new()
                .with_factor(heading)
                .with_initial(x0, Box::new(Erased(SE2::identity())))
                .with_initial(h, Box::new(Erased(Rn::<1>::default()))),
        )
        .unwrap();
        let theta0: f64 = ekf.current().get::<SE2, 3>(x0).unwrap().theta();
        let slot = |ekf: &Ekf, k: Key| ekf.layout().find(k).unwrap().offset;
        let c = ekf.covariance()[(slot(&ekf, x0) + 2, slot(&ekf, h))];
        for t in [1.0, 2.0, 3.0] {
            let x = timeline.state_at(t).unwrap();
            ekf.add(
                t,
                SensorOutput::new().with_initial(x, Box::new(Erased(SE2::identity()))),
            )
            .unwrap();
        }
        let phi: f64 = (-3.0 / tau).exp();
        let predicted: f64 = ekf.current().get::<Rn<1>, 1>(h).unwrap().0[0];
        let p_hh = ekf.marginal(h).unwrap()[(0, 0)];
        let (y, r) = (-0.5, 0.1f64);
        let fix = UnaryFactor::new(
            PriorResidual::new(Rn::<1>::new(Vector1::new(y))),
            h,
            Box::new(Diagonal::from_sigmas(&[r]).unwrap()),
        )
        .unwrap();
        ekf.add(3.0, SensorOutput::new().with_factor(fix)).unwrap();
        let estimate = ekf.finish(&timeline).unwrap();
        let smoothed = estimate.values.get::<SE2, 3>(x0).unwrap().theta();
        let expected = theta0 + phi * c * (y - predicted) / (p_hh + r * r);
        let constant = theta0 + c * (y - predicted) / (p_hh + r * r);
        println!(
            "unscented {unscented}: smoothed θ0 {smoothed:.6}, expected {expected:.6} (a \
             constant state's transition would give {constant:.6})"
        );
        assert!(
            (smoothed - expected).abs() < 1e-9,
            "unscented {unscented}: {smoothed} vs {expected}"
        );
        assert!((constant - expected).abs() > 1e-3);
    }
}

fn pipeline(gnss: &str, estimator: &str) -> String {
    format!(
        r#"
[source]
type = "simulated"
scenario = "{}"

[[sensors]]
type = "diff_drive_odometry"
id = "wheels"
channel = "wheels"
wheel_base = 0.4
covariance = "exact_moments"
noise = {{ per_metre = 5e-5, floor = 1e-4 }}

[[sensors]]
type = "gnss"
id = "dgps"
channel = "dgps"
{gnss}

[estimator]
initial_sigma = [0.01, 0.01, 0.01]
gate = {{ enabled = false }}
{estimator}
"#,
        p_path::scenario().display(),
    )
}

/// The white EKF of examples/pipelines/mirats_tur_2007.toml.
const WHITE: (&str, &str) = (
    r#"noise = { kind = "white", sigma = 0.4 }"#,
    r#"type = "ekf""#,
);
/// The same errors as a Gauss-Markov state: the fix's white part is 2 cm (the simulated DGPS
/// error is all coloured; a white part must be positive).
const SHAPED: (&str, &str) = (
    "noise = { kind = \"white\", sigma = 0.02 }\nbias_state = \"gnss_bias\"",
    "type = \"ekf\"\naugment = [{ name = \"gnss_bias\", dim = 2, prior = [0.0, 0.0], sigma = [0.4], gauss_markov = { tau = 30.0 } }]",
);

/// The position NEES (dof 2) of the filtered state at each of `epochs` (s) in one run.
fn position_nees(outcome: &RunOutcome, epochs: &[f64]) -> Vec<f64> {
    let result = &outcome.result;
    let truth = result.truth.as_ref().unwrap();
    epochs
        .iter()
        .map(|&t| {
            let key = result.timeline.find(t).unwrap();
            let est: &SE2 = result.estimate.values.get(key).unwrap();
            let p = &result.estimate.covariances[&key];
            let i = truth
                .stamps
                .iter()
                .position(|s| (s - t).abs() < 1e-6)
                .unwrap();
            let q = truth.poses[i];
            let (tx, ty) = (q.translation().x, q.translation().y);
            let r = q.rotation().matrix();
            let true_pose = SE2::new(tx, ty, r[(1, 0)].atan2(r[(0, 0)]));
            let e = true_pose.minus(est);
            let e = Vector2::new(e[0], e[1]);
            let pp = nalgebra::Matrix2::new(p[(0, 0)], p[(0, 1)], p[(1, 0)], p[(1, 1)]);
            (e.transpose() * pp.try_inverse().unwrap() * e)[0]
        })
        .collect()
}

/// The consistency property that breaks if the augmentation were wrong: over 30 seeds, the
/// seed-averaged position NEES of the shaping-filter EKF stays inside its 95 % interval at
/// nearly every epoch (with a constant bias, or one decaying at the wrong rate, or no bias,
/// the filter is overconfident), while the EKF that takes the coloured errors as white with
/// the same marginal σ is far above it.
#[test]
fn the_shaping_filter_ekf_is_consistent_where_the_white_one_is_overconfident() {
    const SEEDS: u64 = 30;
    // Every 5 s from 5 s to 150 s (the DGPS is lost over the last 30 s).
    let epochs: Vec<f64> = (1..=30).map(|i| 5.0 * f64::from(i)).collect();
    let mut mean = [vec![0.0; epochs.len()], vec![0.0; epochs.len()]];
    for seed in 0..SEEDS {
        for (m, (gnss, estimator)) in mean.iter_mut().zip([SHAPED, WHITE]) {
            let outcome = p_path::run(&pipeline(gnss, estimator), seed).unwrap();
            let metrics = &outcome.result.estimate.metrics;
            assert_eq!(metrics["rejected"], 0, "{}", metrics["rejected_list"]);
            for (acc, v) in m.iter_mut().zip(position_nees(&outcome, &epochs)) {
                *acc += v / SEEDS as f64;
            }
        }
    }
    let (lo, hi) = nees_bounds(SEEDS as usize, 2);
    let inside = |m: &[f64]| m.iter().filter(|v| **v >= lo && **v <= hi).count();
    let average = |m: &[f64]| m.iter().sum::<f64>() / m.len() as f64;
    let [shaped, white] = &mean;
    println!(
        "position NEES averaged over {SEEDS} seeds, 95% interval [{lo:.2}, {hi:.2}]:\n  \
         shaping filter: {} of {} epochs inside, mean {:.2}, max {:.2}\n  \
         white:          {} of {} epochs inside, mean {:.2}, max {:.2}",
        inside(shaped),
        epochs.len(),
        average(shaped),
        shaped.iter().fold(0.0f64, |a, b| a.max(*b)),
        inside(white),
        epochs.len(),
        average(white),
        white.iter().fold(0.0f64, |a, b| a.max(*b)),
    );
    // 95 % intervals: a consistent filter leaves about 1.5 of 30 epochs outside (the epochs
    // are correlated, so allow 4).
    assert!(inside(shaped) + 4 >= epochs.len(), "{shaped:?}");
    assert!(average(shaped) > lo && average(shaped) < hi, "{shaped:?}");
    assert!(inside(white) <= 3, "{white:?}");
    assert!(average(white) > 3.0 * hi, "{white:?}");
}

/// The UKF runs the same shaping filter (one seed: the estimate is the EKF's to well within
/// its σ on this mildly non-linear problem).
#[test]
fn the_ukf_runs_the_shaping_filter_like_the_ekf() {
    let epochs = [30.0, 90.0, 150.0];
    let ekf = p_path::run(&pipeline(SHAPED.0, SHAPED.1), 7).unwrap();
    let ukf = p_path::run(
        &pipeline(SHAPED.0, &SHAPED.1.replace("\"ekf\"", "\"ukf\"")),
        7,
    )
    .unwrap();
    for t in epochs {
        let key = ekf.result.timeline.find(t).unwrap();
        let a: &SE2 = ekf.result.estimate.values.get(key).unwrap();
        let b: &SE2 = ukf.result.estimate.values.get(key).unwrap();
        let sigma = ekf.result.estimate.covariances[&key][(0, 0)].sqrt();
        let d = (a.translation() - b.translation()).norm();
        assert!(
            d < 0.1 * sigma,
            "t = {t}: EKF and UKF {d} m apart (σ {sigma})"
        );
    }
    let bias = |o: &RunOutcome| {
        o.result.estimate.metrics["augmented"]["gnss_bias"]["sigma"][0]
            .as_f64()
            .unwrap()
    };
    assert!((bias(&ekf) - bias(&ukf)).abs() < 0.05 * bias(&ekf));
}

#[test]
fn bad_gauss_markov_configs_are_named() {
    let field = |augment: &str| {
        let config: EkfConfig = parse_config(
            &format!("augment = [{augment}]"),
            ConfigFormat::Toml,
            "t.toml",
        )
        .unwrap();
        config.settings().err().unwrap().field
    };
    assert_eq!(
        field(
            "{ name = \"b\", dim = 1, prior = [0.0], sigma = [1.0], random_walk = [0.1], gauss_markov = { tau = 3.0 } }"
        ),
        "augment[0].gauss_markov"
    );
    assert_eq!(
        field(
            "{ name = \"b\", dim = 1, prior = [0.0], sigma = [1.0], gauss_markov = { tau = 0.0 } }"
        ),
        "augment[0].gauss_markov.tau"
    );
    assert_eq!(
        field(
            "{ name = \"b\", dim = 2, prior = [0.0, 0.0], sigma = [1.0], gauss_markov = { tau = 3.0, sigma = [1.0, 2.0, 3.0] } }"
        ),
        "augment[0].gauss_markov.sigma"
    );
    // An unknown field of `gauss_markov` is a parse error naming it.
    let err = parse_config::<EkfConfig>(
        "augment = [{ name = \"b\", dim = 1, prior = [0.0], sigma = [1.0], gauss_markov = { tau = 3.0, rho = 0.9 } }]",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap_err();
    assert!(err.to_string().contains("rho"), "{err}");
}

#[test]
fn bad_bias_state_configs_are_named() {
    let declared = SHAPED.1;
    // With Gauss-Markov noise the coloured error would be modelled twice.
    let gm =
        "noise = { kind = \"gauss_markov\", sigma = 0.4, tau = 30.0 }\nbias_state = \"gnss_bias\"";
    let err = p_path::run(&pipeline(gm, declared), 0).unwrap_err();
    assert!(err.contains("bias_state") && err.contains("white"), "{err}");
    let both = "noise = { kind = \"white\", sigma = 0.02 }\nbias_state = \"gnss_bias\"\nlever_arm_state = \"l\"";
    let err = p_path::run(&pipeline(both, declared), 0).unwrap_err();
    assert!(
        err.contains("bias_state") && err.contains("lever_arm_state"),
        "{err}"
    );
    // A state nobody declares, and one of the wrong dimension: at the first fix.
    let err = p_path::run(&pipeline(SHAPED.0, "type = \"ekf\""), 0).unwrap_err();
    assert!(
        err.contains("bias_state = \"gnss_bias\"") && err.contains("names no state"),
        "{err}"
    );
    let dim3 = declared
        .replace("dim = 2", "dim = 3")
        .replace("[0.0, 0.0]", "[0.0, 0.0, 0.0]");
    let err = p_path::run(&pipeline(SHAPED.0, &dim3), 0).unwrap_err();
    assert!(err.contains("dim = 2") && err.contains("dim = 3"), "{err}");
}
