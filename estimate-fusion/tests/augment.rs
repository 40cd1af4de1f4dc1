//! State augmentation from config: an odometry scale and a GNSS lever arm declared in
//! `[estimator] augment = [...]`, estimated by the EKF through the augmented factors of
//! `estimate_sensors::augmented` on a simulated run with a 3% odometry scale error and a
//! 0.67 m lever arm.
#![allow(clippy::unwrap_used)]

use estimate_core::metrics::nees::nees_bounds;
use estimate_core::{
    BinaryFactor, ConfigFormat, Diagonal, Estimator, Key, SensorOutput, Timeline, parse_config,
};
use estimate_fusion::ekf::augmented_key;
use estimate_fusion::{Ekf, EkfConfig};
use estimate_manifold::{Erased, LieGroup, Manifold, Rn, SE2, sample_gaussian};
use estimate_sensors::augmented::{LeverArmGnssResidual, ScaledOdometryFactor, state_key};
use nalgebra::{DVector, Matrix2, Matrix3, Vector1, Vector2, Vector3};
use rand::SeedableRng;

const CONFIG: &str = r#"
gate = { enabled = false }  # a consistency check: the 99% gate would drop 1% of honest fixes
initial_sigma = [0.05, 0.05, 0.01]
augment = [
  { name = "odom_scale", dim = 1, prior = [1.0], sigma = [0.05] },
  { name = "gnss_lever_arm", dim = 2, prior = [0.0, 0.0], sigma = [1.0] },
]
"#;

const SCALE: f64 = 1.03;
const LEVER: [f64; 2] = [0.6, -0.3];
const STEPS: usize = 600;
const DT: f64 = 0.1;

struct Outcome {
    scale: (f64, f64),
    lever: (Vector2<f64>, Vector2<f64>),
    /// The NEES of the final joint [pose; scale; lever] (dof 6).
    final_nees: f64,
    /// The pose NEES after each GNSS update (dof 3).
    pose_nees: Vec<f64>,
}

fn run(seed: u64) -> Outcome {
    let config: EkfConfig = parse_config(CONFIG, ConfigFormat::Toml, "augment.toml").unwrap();
    let mut ekf = Ekf::new(&config).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let q = Matrix3::from_diagonal(&Vector3::new(
        0.01f64.powi(2),
        0.005f64.powi(2),
        0.002f64.powi(2),
    ));
    let sigmas_q = [0.01, 0.005, 0.002];
    let sigma_gnss = 0.2;
    let (s_key, l_key) = (state_key("odom_scale"), state_key("gnss_lever_arm"));
    let lever = Vector2::new(LEVER[0], LEVER[1]);
    let mut timeline = Timeline::new();
    let mut truth = SE2::new(0.0, 0.0, 0.3);
    let mut prev = timeline.state_at(0.0).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(prev, Box::new(Erased(truth))),
    )
    .unwrap();
    let mut pose_nees = Vec::new();
    for k in 1..=STEPS {
        let t = k as f64 * DT;
        let z_true = SE2::new(0.15, 0.0, 0.04 * (0.1 * t).sin() + 0.01);
        truth = sample_gaussian(&truth.compose(&z_true), &q, &mut rng).unwrap();
        // The wheels under-report the distance by the scale factor.
        let measured = SE2::new(z_true.x() / SCALE, z_true.y() / SCALE, z_true.theta());
        let x = timeline.state_at(t).unwrap();
        let odometry = ScaledOdometryFactor::new(
            measured,
            prev,
            x,
            s_key,
            Box::new(Diagonal::from_sigmas(&sigmas_q).unwrap()),
        )
        .unwrap();
        let guess = ekf
            .current()
            .get::<SE2, 3>(prev)
            .unwrap()
            .compose(&measured);
        ekf.add(
            t,
            SensorOutput::new()
                .with_factor(odometry)
                .with_initial(x, Box::new(Erased(guess)))
                .with_initial(s_key, Box::new(Erased(Rn::<1>::new(Vector1::new(1.0))))),
        )
        .unwrap();
        if k % 10 == 0 {
            let n = sample_gaussian(
                &Rn::<2>::default(),
                &(Matrix2::identity() * sigma_gnss * sigma_gnss),
                &mut rng,
            )
            .unwrap();
            let antenna = truth.translation() + truth.rotation().matrix() * lever + n.0;
            let fix = BinaryFactor::new(
                LeverArmGnssResidual { z: antenna },
                x,
                l_key,
                Box::new(Diagonal::from_sigmas(&[sigma_gnss, sigma_gnss]).unwrap()),
            )
            .unwrap();
            ekf.add(
                t,
                SensorOutput::new()
                    .with_factor(fix)
                    .with_initial(l_key, Box::new(Erased(Rn::<2>::default()))),
            )
            .unwrap();
            let est: &SE2 = ekf.current().get(x).unwrap();
            let e = truth.minus(est);
            let p = ekf.marginal(x).unwrap();
            let pinv = Matrix3::from_fn(|i, j| p[(i, j)]).try_inverse().unwrap();
            pose_nees.push((e.transpose() * pinv * e)[0]);
        }
        prev = x;
    }
    assert_eq!(ekf.rejections().len(), 0, "{:?}", ekf.rejections());
    // The filter holds the current pose and the two augmented states: 3 + 1 + 2.
    assert_eq!(ekf.layout().dim(), 6);
    let s: Rn<1> = *ekf.current().get(s_key).unwrap();
    let l: Rn<2> = *ekf.current().get(l_key).unwrap();
    let ps = ekf.marginal(s_key).unwrap();
    let pl = ekf.marginal(l_key).unwrap();
    // The joint error [pose; scale; lever] in the layout's order.
    let est: SE2 = *ekf.current().get(prev).unwrap();
    let mut e = DVector::zeros(6);
    let mut rows = Vec::new();
    for (key, err) in [
        (prev, truth.minus(&est).as_slice().to_vec()),
        (s_key, vec![SCALE - s.0[0]]),
        (l_key, (lever - l.0).as_slice().to_vec()),
    ] {
        let slot = ekf.layout().find(key).unwrap();
        for (i, v) in err.iter().enumerate() {
            e[rows.len()] = *v;
            rows.push(slot.offset + i);
        }
    }
    let joint = estimate_fusion::ekf::select_square(ekf.covariance(), &rows);
    let final_nees = e.dot(&(joint.try_inverse().unwrap() * &e));
    let estimate = ekf.finish(&timeline).unwrap();
    let reported = &estimate.metrics["augmented"]["odom_scale"];
    assert!((reported["value"][0].as_f64().unwrap() - s.0[0]).abs() < 1e-15);
    Outcome {
        scale: (s.0[0], ps[(0, 0)].sqrt()),
        lever: (l.0, Vector2::new(pl[(0, 0)].sqrt(), pl[(1, 1)].sqrt())),
        final_nees,
        pose_nees,
    }
}

#[test]
fn odometry_scale_and_lever_arm_are_recovered_within_their_claimed_sigma() {
    const RUNS: usize = 20;
    let mut final_nees = 0.0;
    let mut pose_nees = vec![0.0; STEPS / 10];
    // Normalised errors (estimate − truth)/σ of the scale and the two lever-arm components.
    let mut z = Vec::new();
    for seed in 0..RUNS as u64 {
        let o = run(300 + seed);
        if seed == 0 {
            eprintln!(
                "augmented: scale {:.5} ± {:.5} (truth {SCALE}), lever ({:.4}, {:.4}) ± ({:.4}, {:.4}) (truth {LEVER:?})",
                o.scale.0, o.scale.1, o.lever.0.x, o.lever.0.y, o.lever.1.x, o.lever.1.y
            );
        }
        z.push((o.scale.0 - SCALE) / o.scale.1);
        // Informative: the 3% error is resolved at more than 3σ, the lever arm to < 10 cm.
        assert!(
            o.scale.1 < 0.01,
            "the scale stayed uncertain: {:?}",
            o.scale
        );
        for (i, truth) in LEVER.iter().enumerate() {
            z.push((o.lever.0[i] - truth) / o.lever.1[i]);
            assert!(
                o.lever.1[i] < 0.1,
                "the lever arm stayed uncertain: {:?}",
                o.lever
            );
        }
        final_nees += o.final_nees / RUNS as f64;
        for (acc, v) in pose_nees.iter_mut().zip(&o.pose_nees) {
            *acc += v / RUNS as f64;
        }
    }
    let within3 = z.iter().filter(|v| v.abs() < 3.0).count();
    let worst = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    eprintln!(
        "augmented: {within3} of {} normalised calibration errors within 3σ (worst {worst:.2}σ)",
        z.len()
    );
    // A Gaussian puts 99.7% within 3σ; allow one tail sample in the 60, none beyond 4σ.
    assert!(within3 + 1 >= z.len(), "{z:?}");
    assert!(worst < 4.0, "{z:?}");
    let (lo, hi) = nees_bounds(RUNS, 6);
    let (plo, phi) = nees_bounds(RUNS, 3);
    let inside = pose_nees
        .iter()
        .filter(|v| (plo..=phi).contains(*v))
        .count() as f64
        / pose_nees.len() as f64;
    let mean_pose = pose_nees.iter().sum::<f64>() / pose_nees.len() as f64;
    eprintln!(
        "augmented NEES over {RUNS} runs: final joint (dof 6) {final_nees:.3} in [{lo:.3}, {hi:.3}]; \
         pose (dof 3) mean {mean_pose:.3}, {:.1}% of updates inside [{plo:.3}, {phi:.3}]",
        100.0 * inside
    );
    assert!((lo..=hi).contains(&final_nees));
    assert!((plo..=phi).contains(&mean_pose));
    assert!(inside >= 0.85, "{inside}");
}

#[test]
fn sensors_and_the_estimator_agree_on_the_keys() {
    for name in ["odom_scale", "gnss_lever_arm", "gyro_bias", "é", ""] {
        assert_eq!(state_key(name), augmented_key(name));
    }
}

#[test]
fn bad_augment_declarations_are_named() {
    for (text, field) in [
        (
            "augment = [{ name = \"s\", dim = 1, prior = [1.0, 2.0], sigma = [0.1] }]",
            "augment[0].prior",
        ),
        (
            "augment = [{ name = \"s\", dim = 1, prior = [1.0], sigma = [0.0] }]",
            "augment[0].sigma",
        ),
        (
            "augment = [{ name = \"s\", dim = 1, prior = [1.0], sigma = [0.1] }, { name = \"s\", dim = 2, prior = [1.0, 0.0], sigma = [0.1] }]",
            "augment[1].name",
        ),
        (
            "augment = [{ name = \"s\", dim = 12, prior = [1.0], sigma = [0.1] }]",
            "augment[0].dim",
        ),
    ] {
        let config: EkfConfig = parse_config(text, ConfigFormat::Toml, "t.toml").unwrap();
        let err = config.settings().err().unwrap();
        assert_eq!(err.field, field, "{err}");
    }
    // A sensor's guess of the wrong dimension for a declared state is an error, not a panic.
    let config: EkfConfig = parse_config(
        "initial_sigma = [0.1]\naugment = [{ name = \"s\", dim = 1, prior = [1.0], sigma = [0.1] }]",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    let mut ekf = Ekf::new(&config).unwrap();
    let err = ekf
        .add(
            0.0,
            SensorOutput::new()
                .with_initial(augmented_key("s"), Box::new(Erased(Rn::<2>::default()))),
        )
        .err()
        .unwrap();
    assert!(err.to_string().contains("dim = 1"), "{err}");
}

#[test]
fn a_declared_state_no_sensor_uses_is_reported() {
    let config: EkfConfig = parse_config(
        "initial_sigma = [0.1]\naugment = [\n  { name = \"used\", dim = 1, prior = [1.0], sigma = [0.1] },\n  { name = \"unused\", dim = 2, prior = [0.0, 0.0], sigma = [0.5] },\n]",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    let mut ekf = Ekf::new(&config).unwrap();
    assert_eq!(ekf.unused_augmented(), ["used", "unused"]);
    // A sensor mentions only `used` (its initial guess), next to the first pose.
    ekf.add(
        0.0,
        SensorOutput::new()
            .with_initial(Key::new('x', 0), Box::new(Erased(SE2::identity())))
            .with_initial(augmented_key("used"), Box::new(Erased(Rn::<1>::default()))),
    )
    .unwrap();
    assert_eq!(ekf.unused_augmented(), ["unused"]);
    let estimate = ekf.finish(&Timeline::new()).unwrap();
    assert_eq!(
        estimate.metrics["augmented_unused"],
        serde_json::json!(["unused"])
    );
    // The used state is estimated and reported; the unused one is not.
    assert!(estimate.metrics["augmented"].get("used").is_some());
    assert!(estimate.metrics["augmented"].get("unused").is_none());
}

#[test]
fn a_random_walk_state_diffuses_by_its_rate_times_the_interval() {
    // Two augmented states no measurement informs: `walk` with a 0.2 /√s random walk, `fixed`
    // constant. Poses at t = 0, 1, 3 s predicted by odometry.
    let config: EkfConfig = parse_config(
        "initial_sigma = [0.1]\naugment = [\n  { name = \"walk\", dim = 2, prior = [0.0, 0.0], sigma = [0.1], random_walk = [0.2, 0.3] },\n  { name = \"fixed\", dim = 1, prior = [1.0], sigma = [0.1] },\n]",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    for unscented in [false, true] {
        let mut ekf = if unscented {
            Ekf::unscented(&config).unwrap()
        } else {
            Ekf::new(&config).unwrap()
        };
        ekf.add(
            0.0,
            SensorOutput::new()
                .with_initial(Key::new('x', 0), Box::new(Erased(SE2::identity())))
                .with_initial(augmented_key("walk"), Box::new(Erased(Rn::<2>::default())))
                .with_initial(augmented_key("fixed"), Box::new(Erased(Rn::<1>::default()))),
        )
        .unwrap();
        for (k, t) in [(1u64, 1.0), (2, 3.0)] {
            let odometry = BinaryFactor::new(
                estimate_core::BetweenResidual::new(SE2::new(1.0, 0.0, 0.0)),
                Key::new('x', k - 1),
                Key::new('x', k),
                Box::new(Diagonal::from_sigmas(&[0.05, 0.05, 0.01]).unwrap()),
            )
            .unwrap();
            ekf.add(
                t,
                SensorOutput::new().with_factor(odometry).with_initial(
                    Key::new('x', k),
                    Box::new(Erased(SE2::new(k as f64, 0.0, 0.0))),
                ),
            )
            .unwrap();
        }
        let walk = ekf.marginal(augmented_key("walk")).unwrap();
        let fixed = ekf.marginal(augmented_key("fixed")).unwrap();
        // 3 s of random walk on the 0.1² prior.
        let expected = [0.01 + 0.04 * 3.0, 0.01 + 0.09 * 3.0];
        for i in 0..2 {
            assert!(
                (walk[(i, i)] - expected[i]).abs() < 1e-9,
                "unscented {unscented}: walk variance {} (expected {})",
                walk[(i, i)],
                expected[i]
            );
        }
        assert!((fixed[(0, 0)] - 0.01).abs() < 1e-12, "{fixed}");
    }
    // A bad rate is named.
    let config: EkfConfig = parse_config(
        "augment = [{ name = \"s\", dim = 1, prior = [1.0], sigma = [0.1], random_walk = [-0.1] }]",
        ConfigFormat::Toml,
        "t.toml",
    )
    .unwrap();
    assert_eq!(
        config.settings().err().unwrap().field,
        "augment[0].random_walk"
    );
}
