//! The optional IMU, heading and Ackermann sensors of the `bakirci_stop_and_go` and
//! `mirats_tur_p_path` scenarios: off by default (the other records unchanged bit for bit),
//! reproducible per seed, following the truth (the IMU integrates back onto it, the Ackermann
//! readings reproduce its arcs, the heading errors have the configured σ), written as CSV the
//! `csv` source reads back exactly, and an IMU + GNSS pipeline on them (the `imu` and `gnss`
//! plugins, the EKF) tracking the truth.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate_core::{BuildContext, ConfigFormat, Runner, SourceConfig, Trajectory, parse_config};
use estimate_fusion as _;
use estimate_manifold::{LieGroup, SO3};
use estimate_sensors::heading::{HeadingConvention, enu_yaw, wrap_angle};
use estimate_sensors::imu::{ImuNoise, STANDARD_GRAVITY};
use estimate_sensors::odometry::ackermann::Ackermann;
use estimate_sensors::simulation::bakirci::StopAndGoScenario;
use estimate_sensors::simulation::mirats_tur::PPathScenario;
use estimate_sensors::simulation::motion_sensors::{AckermannSim, HeadingSim, ImuSim};
use estimate_sensors::simulation::{
    ScenarioConfig, SimPayload, SimRecord, SimulatedDataset, write_dataset,
};
use nalgebra::Vector3;

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("estimate-motion-sim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn imu(rate_hz: f64, noise: ImuNoise) -> ImuSim {
    ImuSim {
        channel: "imu".into(),
        rate_hz,
        noise,
        gyro_bias: [0.0, 0.0, 2e-3],
        accel_bias: [0.02, -0.01, 0.0],
        gravity: STANDARD_GRAVITY,
    }
}

const NOISE: ImuNoise = ImuNoise {
    gyro: 1e-3,
    accel: 1e-2,
    gyro_bias_walk: 1e-5,
    accel_bias_walk: 1e-4,
};

fn compass() -> HeadingSim {
    HeadingSim {
        channel: "compass".into(),
        rate_hz: 5.0,
        sigma: 0.05,
        convention: HeadingConvention::Compass,
        declination_deg: 5.5,
    }
}

fn car() -> AckermannSim {
    AckermannSim {
        channel: "car".into(),
        rate_hz: 10.0,
        wheelbase: 0.5,
        sigma_speed: 0.02,
        sigma_steering: 0.005,
    }
}

fn with_motion_sensors() -> (StopAndGoScenario, PPathScenario) {
    (
        StopAndGoScenario {
            imu: Some(imu(10.0, NOISE)),
            heading: Some(compass()),
            ackermann: Some(car()),
            ..StopAndGoScenario::default()
        },
        PPathScenario {
            imu: Some(imu(10.0, NOISE)),
            heading: Some(compass()),
            ackermann: Some(car()),
            ..PPathScenario::default()
        },
    )
}

fn records<'a>(d: &'a SimulatedDataset, channel: &'a str) -> Vec<&'a SimRecord> {
    d.channel(channel).collect()
}

#[test]
fn off_by_default_reproducible_and_independent_of_the_other_sensors() {
    let (bakirci, mirats) = with_motion_sensors();
    type Scenario = Box<dyn ScenarioConfig>;
    let pairs: [(Scenario, Scenario, [&str; 2]); 2] = [
        (
            Box::new(StopAndGoScenario::default()),
            Box::new(bakirci),
            ["wheels", "gnss"],
        ),
        (
            Box::new(PPathScenario::default()),
            Box::new(mirats),
            ["wheels", "dgps"],
        ),
    ];
    for (plain, extended, channels) in pairs {
        let a = plain.generate(11).unwrap();
        let b = extended.generate(11).unwrap();
        assert_eq!(a.truth, b.truth);
        assert_eq!(a.channels(), channels.to_vec(), "no new channel by default");
        for ch in channels {
            assert_eq!(records(&a, ch), records(&b, ch), "{ch} unchanged");
        }
        for ch in ["imu", "compass", "car"] {
            assert!(!records(&b, ch).is_empty(), "{ch}");
        }
        // Bit-identical per seed, other noise with another seed.
        assert_eq!(b, extended.generate(11).unwrap());
        let c = extended.generate(12).unwrap();
        assert_ne!(records(&b, "imu"), records(&c, "imu"));
        // Records stay in stamp order.
        assert!(b.records.windows(2).all(|w| w[0].stamp <= w[1].stamp));
    }
}

/// Strapdown integration of the samples (IMU at the truth rate) with the IMU simulator's
/// discretisation (constant rate and specific force over each interval), from the first true
/// pose, biases removed.
fn integrate(sim: &ImuSim, samples: &[&SimRecord], truth: &Trajectory) -> Vec<Vector3<f64>> {
    let dt = 1.0 / sim.rate_hz;
    let g = Vector3::new(0.0, 0.0, -sim.gravity);
    let p0 = truth.poses[0].translation();
    let mut r = truth.poses[0].rotation();
    let mut p = p0;
    // The first state's velocity: the one-sided difference of the truth (the simulator's).
    let mut v = (truth.poses[1].translation() - p0) / dt;
    let mut out = vec![p];
    for rec in samples {
        let SimPayload::Imu(s) = &rec.payload else {
            panic!()
        };
        let a = r.matrix() * (s.accel - Vector3::from(sim.accel_bias)) + g;
        p += v * dt + a * (0.5 * dt * dt);
        v += a * dt;
        r = r
            .compose(&SO3::exp(&((s.gyro - Vector3::from(sim.gyro_bias)) * dt)))
            .normalized();
        out.push(p);
    }
    out
}

#[test]
fn the_imu_integrates_back_onto_the_truth() {
    // Negligible noise: what is left is the discretisation of the documented motion.
    let quiet = ImuNoise {
        gyro: 1e-12,
        accel: 1e-12,
        gyro_bias_walk: 1e-14,
        accel_bias_walk: 1e-14,
    };
    for rate in [10.0, 50.0] {
        let sim = imu(rate, quiet);
        let cases: [(&str, Box<dyn ScenarioConfig>); 2] = [
            (
                "stop and go",
                Box::new(StopAndGoScenario {
                    imu: Some(sim.clone()),
                    rate_hz: rate,
                    ..StopAndGoScenario::default()
                }),
            ),
            (
                "P path",
                Box::new(PPathScenario {
                    imu: Some(sim.clone()),
                    rate_hz: rate,
                    ..PPathScenario::default()
                }),
            ),
        ];
        for (name, scenario) in cases {
            let d = scenario.generate(3).unwrap();
            let samples = records(&d, "imu");
            assert_eq!(samples.len(), d.truth.len() - 1, "one sample per interval");
            let path = integrate(&sim, &samples, &d.truth);
            // The documented motion: the IMU's path at sample j is p_j + ¼ (p_{j+1} − 2 p_j +
            // p_{j−1}) (exact at both ends), not a drift.
            let p = |j: usize| d.truth.poses[j].translation();
            let n = path.len() - 1;
            let (mut worst, mut offset): (f64, f64) = (0.0, 0.0);
            for (j, q) in path.iter().enumerate() {
                let expected = if j == 0 || j == n {
                    Vector3::zeros()
                } else {
                    (p(j + 1) - p(j) * 2.0 + p(j - 1)) * 0.25
                };
                offset = offset.max((q - p(j)).norm());
                worst = worst.max((q - p(j) - expected).norm());
            }
            println!(
                "{name} at {rate} Hz: IMU path within {offset:.2e} m of the truth, \
                 {worst:.1e} m from the documented p + ¼ Δ²p"
            );
            assert!(worst < 1e-5, "{name} at {rate} Hz: {worst} m");
            // Standing still (the stop: four equal truth positions around the sample) the
            // accelerometer reads gravity plus its bias, exactly.
            let still: Vec<usize> = (1..samples.len() - 2)
                .filter(|&j| {
                    (j - 1..=j + 2)
                        .all(|i| d.truth.poses[i].translation() == d.truth.poses[j].translation())
                })
                .collect();
            assert_eq!(still.is_empty(), name == "P path", "{name}: a stop");
            for j in still {
                let SimPayload::Imu(s) = &samples[j].payload else {
                    panic!()
                };
                let f = s.accel - Vector3::from(sim.accel_bias);
                assert!(
                    (f - Vector3::new(0.0, 0.0, STANDARD_GRAVITY)).norm() < 1e-9,
                    "{f}"
                );
            }
        }
    }
}

#[test]
fn heading_errors_have_the_configured_sigma_and_ackermann_readings_follow_the_arcs() {
    let (_, mirats) = with_motion_sensors();
    let d = PPathScenario {
        heading: Some(HeadingSim {
            rate_hz: 10.0,
            ..compass()
        }),
        ackermann: Some(AckermannSim {
            sigma_speed: 0.0,
            sigma_steering: 0.0,
            ..car()
        }),
        ..mirats
    }
    .generate(5)
    .unwrap();
    let yaw_at = |t: f64| {
        let k = d.truth.stamps.iter().position(|s| *s == t).unwrap();
        let r = d.truth.poses[k].rotation().matrix();
        r[(1, 0)].atan2(r[(0, 0)])
    };
    let errors: Vec<f64> = records(&d, "compass")
        .iter()
        .map(|r| {
            let SimPayload::Heading(h) = &r.payload else {
                panic!()
            };
            let z = enu_yaw(h.angle, HeadingConvention::Compass, 5.5f64.to_radians());
            wrap_angle(z - yaw_at(r.stamp))
        })
        .collect();
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let sd = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    println!(
        "{} headings: error mean {mean:.4} rad, sd {sd:.4} rad (σ = 0.05)",
        errors.len()
    );
    assert!(mean.abs() < 4.0 * 0.05 / n.sqrt());
    // sd of a sample of n: relative standard error 1/√(2n) ≈ 2 %.
    assert!((sd / 0.05 - 1.0).abs() < 0.08, "{sd}");
    // Noise-free Ackermann readings reproduce the truth: exactly on each line and arc, and
    // to a fraction of a millimetre on the few steps that straddle two of them (not one arc).
    let model = Ackermann::new(0.5, 0.0, 0.0).unwrap();
    let mut pose = Vector3::zeros();
    let mut worst: f64 = 0.0;
    for r in records(&d, "car") {
        let SimPayload::Ackermann(a) = &r.payload else {
            panic!()
        };
        pose = model.propagate(&pose, a);
        let k = d.truth.stamps.iter().position(|s| *s == r.stamp).unwrap();
        let t = d.truth.poses[k].translation();
        worst = worst.max((pose.xy() - t.xy()).norm());
        assert!(wrap_angle(pose.z - yaw_at(r.stamp)).abs() < 1e-9);
    }
    println!("noise-free Ackermann dead reckoning: within {worst:.2e} m of the truth");
    assert!(worst < 1e-3, "{worst} m");
}

fn csv_source(dir: &std::path::Path, toml: &str) -> Vec<estimate_core::Measurement> {
    let cfg: Box<dyn SourceConfig> = parse_config(toml, ConfigFormat::Toml, "s.toml").unwrap();
    let mut source = cfg.build(&BuildContext::in_dir(dir, "<test>")).unwrap();
    std::iter::from_fn(|| source.next_measurement().map(Result::unwrap)).collect()
}

#[test]
fn written_csv_files_read_back_exactly_through_the_csv_source() {
    let (bakirci, _) = with_motion_sensors();
    let d = bakirci.generate(8).unwrap();
    let dir = temp_dir("readback");
    let manifest = write_dataset(&d, &dir).unwrap();
    for f in ["imu.csv", "compass.csv", "car.csv"] {
        assert!(manifest.files.iter().any(|m| m.path == f), "{f}");
    }
    let imu = csv_source(
        &dir,
        r#"type = "csv"
path = "imu.csv"
channel = "imu"
payload = { kind = "imu", stamp = "stamp_s", gyro = ["gyro_x_radps", "gyro_y_radps", "gyro_z_radps"], accel = ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"] }
"#,
    );
    let heading = csv_source(
        &dir,
        "type = \"csv\"\npath = \"compass.csv\"\nchannel = \"compass\"\npayload = { kind = \"heading\", stamp = \"stamp_s\", heading = \"heading_rad\" }\n",
    );
    let car = csv_source(
        &dir,
        "type = \"csv\"\npath = \"car.csv\"\nchannel = \"car\"\npayload = { kind = \"ackermann\", stamp = \"stamp_s\", speed = \"speed_mps\", steering = \"steering_rad\", dt = \"dt_s\" }\n",
    );
    for (channel, read) in [("imu", imu), ("compass", heading), ("car", car)] {
        let want = records(&d, channel);
        assert_eq!(read.len(), want.len(), "{channel}");
        for (m, r) in read.iter().zip(want) {
            assert_eq!(m.stamp, r.stamp);
            let ok = match &r.payload {
                SimPayload::Imu(s) => m.payload_as() == Some(s),
                SimPayload::Heading(h) => m.payload_as() == Some(h),
                SimPayload::Ackermann(a) => m.payload_as() == Some(a),
                other => panic!("{other:?}"),
            };
            assert!(ok, "{channel} at t = {}", r.stamp);
        }
    }
    // Without a dt column the duration is the time since the previous row.
    let car = csv_source(
        &dir,
        "type = \"csv\"\npath = \"car.csv\"\nchannel = \"car\"\npayload = { kind = \"ackermann\", stamp = \"stamp_s\", speed = \"speed_mps\", steering = \"steering_rad\" }\n",
    );
    let dts: Vec<f64> = car
        .iter()
        .map(|m| {
            m.payload_as::<estimate_sensors::odometry::ackermann::AckermannReading>()
                .unwrap()
                .dt
        })
        .collect();
    assert_eq!(dts[0], 0.0);
    assert!(dts[1..].iter().all(|dt| (dt - 0.1).abs() < 1e-9));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// An IMU + GNSS pipeline on the simulated stop-and-go route: the `simulated` source, the
/// `imu` sensor (its chain of navigation states, initial state from the scenario), GNSS fixes on
/// those states, the EKF. GNSS alone has 2.25 m per axis.
#[test]
fn imu_and_gnss_through_the_plugins_track_the_truth() {
    let dir = temp_dir("pipeline");
    let scenario = r#"
[scenario]
type = "bakirci_stop_and_go"
stops = 1
rate_hz = 50.0

[scenario.imu]
channel = "imu"
rate_hz = 50.0
noise = { gyro = 1e-3, accel = 1e-2, gyro_bias_walk = 1e-5, accel_bias_walk = 1e-4 }
gyro_bias = [0.0, 0.0, 2e-3]
accel_bias = [0.02, -0.01, 0.0]
"#;
    std::fs::write(dir.join("scenario.toml"), scenario).unwrap();
    let imu_only = r#"
[source]
type = "simulated"
scenario = "scenario.toml"

[[sensors]]
type = "imu"
id = "imu"
period = 0.2
noise = { gyro = 1e-3, accel = 1e-2, gyro_bias_walk = 1e-5, accel_bias_walk = 1e-4 }
initial = { attitude = [0.0, 0.0, 0.0], velocity = [0.0, 0.0, 0.0], sigmas = [0.01, 0.2, 0.05, 0.005, 0.05] }

[estimator]
type = "ekf"

[[outputs]]
type = "metrics_json"
path = "metrics.json"
align = "none"
"#;
    let gnss = r#"
[[sensors]]
type = "gnss"
id = "gnss"
state = "imu"
noise = { kind = "white", sigma = 2.25, sigma_up = 4.5 }
"#;
    let ate = |text: &str| {
        let ctx = BuildContext::in_dir(&dir, dir.join("pipeline.toml")).with_seed(4);
        let outcome = Runner::from_str(text, ConfigFormat::Toml, ctx)
            .unwrap()
            .run()
            .unwrap();
        let m = &outcome.reports[0].metrics;
        assert!(m["eval"]["poses_matched"].as_u64().unwrap() > 250, "{m:?}");
        m["eval"]["ate_rmse"].as_f64().unwrap()
    };
    let free = ate(imu_only);
    let fused = ate(&format!("{imu_only}\n{gnss}"));
    println!(
        "stop and go (1 stop, 60 s), simulated IMU alone: ATE RMSE {free:.2} m; \
         with 5 Hz GNSS (σ 2.25 m): {fused:.3} m"
    );
    assert!(free > 5.0, "the biased IMU drifts: {free} m");
    // GNSS alone: 2.25 m per axis, 3.2 m RMS horizontally.
    assert!(fused < 1.5 && fused < 0.15 * free, "IMU + GNSS: {fused} m");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_example_scenario_with_motion_sensors_generates() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/scenarios/bakirci_stop_and_go_imu.toml");
    let file = estimate_sensors::simulation::ScenarioFile::load(&path).unwrap();
    let d = file.generate(None, &BuildContext::for_file(&path)).unwrap();
    assert_eq!(d.channels(), ["wheels", "gnss", "imu", "compass", "car"]);
    assert_eq!(records(&d, "imu").len(), d.truth.len() - 1);
}
