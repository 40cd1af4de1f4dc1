//! The `laser_odometry` sensor plugin on simulated scans: registration, the measured relative
//! poses against the truth, the factor Jacobians, and no laser factor for a degenerate corridor.
#![allow(clippy::unwrap_used)]

use estimate_core::testing::check_factor_jacobians;
use estimate_core::{
    BuildContext, ConfigFormat, Factor, Measurement, Origin, Role, SensorConfig, SensorContext,
    Timeline, Values, find, parse_config,
};
use estimate_manifold::{LieGroup, SE2};
use estimate_sensors::laser::LaserScan;
use estimate_sensors::laser_odometry::{LaserOdometryConfig, LaserOdometrySensor};
use estimate_sensors::laser_sim::{LaserConfig, LaserSim, World};
use estimate_sensors::readers::OdometryPose;

fn scan(sim: &mut LaserSim, pose: &SE2, stamp: f64) -> LaserScan {
    let s = sim.scan(pose);
    let c = sim.config();
    LaserScan {
        stamp,
        angle_min: s.angle_min,
        angle_increment: s.angle_increment,
        range_min: c.min_range,
        range_max: c.max_range,
        ranges: s.ranges,
    }
}

fn config(text: &str) -> Box<dyn SensorConfig> {
    parse_config::<Box<dyn SensorConfig>>(text, ConfigFormat::Toml, "test.toml").unwrap()
}

/// Feed `(stamp, pose)` scans (plus noisy odometry poses on "odom" if `odom`) and collect
/// factors, the values of the initial guesses, and the true poses by key.
fn run(
    sensor: &mut dyn estimate_core::Sensor,
    world: World,
    poses: &[SE2],
    odom: bool,
) -> (Vec<Box<dyn Factor>>, Values, Values) {
    let mut sim = LaserSim::new(world, LaserConfig::default(), 11).unwrap();
    let mut timeline = Timeline::new();
    let mut values = Values::new();
    let mut truth = Values::new();
    let mut factors = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        let t = 0.2 * i as f64;
        let mut ms = Vec::new();
        if odom {
            // Odometry with a 5 % scale error and a heading bias: a rough initial guess.
            let o = SE2::new(1.05 * p.x(), 1.05 * p.y(), p.theta() * 1.03);
            ms.push(Measurement::new(
                t,
                "odom",
                Origin::new("<sim>", 2 * i + 1),
                OdometryPose {
                    pose: o,
                    tv: None,
                    rv: None,
                },
            ));
        }
        ms.push(Measurement::new(
            t,
            "laser",
            Origin::new("<sim>", 2 * i + 2),
            scan(&mut sim, p, t),
        ));
        for m in &ms {
            assert!(sensor.accepts(m));
            let out = {
                let mut ctx = SensorContext::new(&mut timeline, &values);
                sensor.process(m, &mut ctx).unwrap()
            };
            for (k, v) in out.initial {
                values.insert_dyn(k, v);
            }
            factors.extend(out.factors);
        }
        let key = timeline.find(t).unwrap();
        truth.insert(key, *p);
    }
    (factors, values, truth)
}

fn room_path() -> Vec<SE2> {
    (0..8)
        .map(|i| {
            let s = i as f64;
            SE2::new(-1.0 + 0.15 * s, -0.5 + 0.04 * s, 0.1 + 0.03 * s)
        })
        .collect()
}

#[test]
fn registered_with_type_first() {
    let info = find(Role::Sensor, "laser_odometry").unwrap();
    let first = info.example.as_object().unwrap().keys().next().unwrap();
    assert_eq!(first, "type");
    parse_config::<Box<dyn SensorConfig>>(&info.example.to_string(), ConfigFormat::Json, "ex")
        .unwrap();
    let err = parse_config::<Box<dyn SensorConfig>>(
        "type = \"laser_odometry\"\nid = \"l\"\nmatcher = \"point_to_plane\"\n",
        ConfigFormat::Toml,
        "t",
    );
    assert!(err.is_err());
    let err = config("type = \"laser_odometry\"\nid = \"l\"\ncovariance_floor = [0.0, 0.1, 0.1]\n")
        .build(&BuildContext::default().section("sensors[0]"))
        .err()
        .unwrap();
    assert!(err.to_string().contains("covariance_floor"), "{err}");
}

#[test]
fn room_factors_match_the_truth() {
    for (text, odom) in [
        ("type = \"laser_odometry\"\nid = \"l\"\n", false),
        (
            "type = \"laser_odometry\"\nid = \"l\"\nmatcher = \"point_to_point\"\nodom_channel = \"odom\"\n",
            true,
        ),
        (
            "type = \"laser_odometry\"\nid = \"l\"\nmatcher = \"point_to_line\"\nodom_channel = \"odom\"\n",
            true,
        ),
    ] {
        let mut s = config(text).build(&BuildContext::default()).unwrap();
        let poses = room_path();
        let (factors, values, truth) = run(s.as_mut(), World::room_with_furniture(), &poses, odom);
        assert_eq!(factors.len(), poses.len() - 1, "{text}");
        for f in &factors {
            assert_eq!(f.name(), "laser_odometry");
            // r = Log(Z⁻¹ Xi⁻¹ Xj) at the true poses: the measured increment's error.
            let r = f.evaluate(&truth, false).unwrap().residual;
            assert!(r[0].hypot(r[1]) < 0.03, "{text}: {r}");
            assert!(r[2].abs() < 0.3f64.to_radians(), "{text}: {r}");
            check_factor_jacobians(f.as_ref(), &values, 1e-6).unwrap();
            let mut perturbed = truth.clone();
            let k = f.keys()[1];
            let x = *perturbed.get::<SE2, 3>(k).unwrap();
            perturbed.insert(k, x.compose(&SE2::new(0.2, -0.1, 0.3)));
            check_factor_jacobians(f.as_ref(), &perturbed, 1e-6).unwrap();
        }
        // The initial guesses chain the increments (dead reckoning over 7 steps, first pose at identity,
        // so compare relative to it).
        let k0 = truth.keys().next().unwrap();
        let t0 = *truth.get::<SE2, 3>(k0).unwrap();
        for k in truth.keys() {
            let g = values.get::<SE2, 3>(k).unwrap();
            let t = t0.inverse().compose(truth.get::<SE2, 3>(k).unwrap());
            let d = g.inverse().compose(&t);
            assert!(
                d.x().hypot(d.y()) < 0.1 && d.theta().abs() < 0.03,
                "{text}: {d:?}"
            );
        }
    }
}

#[test]
fn corridor_gives_no_laser_factor() {
    let cfg: LaserOdometryConfig =
        serde_json::from_str(r#"{"id": "l", "odom_channel": "odom"}"#).unwrap();
    let poses: Vec<SE2> = (0..3)
        .map(|i| SE2::new(0.3 * i as f64, 0.0, 0.01 * i as f64))
        .collect();
    let mut s = LaserOdometrySensor::new(cfg.clone());
    let (factors, values, _) = run(&mut s, World::corridor(), &poses, true);
    assert!(factors.is_empty());
    assert_eq!(s.counts().degenerate, 2, "{}", s.counts());
    assert_eq!(s.counts().matched, 0);
    // The odometry-only guess is used for the new states.
    assert_eq!(values.len(), 3);
    // With fallback_sigma, the odometry increment links the states instead (not a laser factor).
    let mut cfg = cfg;
    cfg.fallback_sigma = Some([0.05, 0.05, 0.05]);
    let mut s = LaserOdometrySensor::new(cfg);
    let (factors, _, _) = run(&mut s, World::corridor(), &poses, true);
    assert_eq!(factors.len(), 2);
    assert!(
        factors
            .iter()
            .all(|f| f.name() == "laser_odometry_fallback")
    );
}

/// Mean position and heading error of the dead-reckoned chain (the sensor's initial guesses,
/// first pose at the identity) over all states.
fn chain_error(values: &Values, truth: &Values) -> (f64, f64) {
    let k0 = truth.keys().next().unwrap();
    let t0 = *truth.get::<SE2, 3>(k0).unwrap();
    let (mut et, mut er, mut n) = (0.0, 0.0, 0.0);
    for k in truth.keys() {
        let t = t0.inverse().compose(truth.get::<SE2, 3>(k).unwrap());
        let d = values.get::<SE2, 3>(k).unwrap().inverse().compose(&t);
        et += d.x().hypot(d.y());
        er += d.theta().abs();
        n += 1.0;
    }
    (et / n, er / n)
}

#[test]
fn keyframe_matching_drifts_less_than_scan_to_scan() {
    // 120 small steps (4 cm, 0.6°): scan-to-scan adds one match error per step, scan-to-keyframe
    // one per keyframe (every 0.4 m / 0.2 rad).
    let poses: Vec<SE2> = (0..120)
        .map(|i| {
            let s = i as f64;
            SE2::new(
                -2.4 + 0.04 * s * (0.01 * s).cos(),
                0.3 * (0.02 * s).sin(),
                0.0105 * s,
            )
        })
        .collect();
    let mut errors = Vec::new();
    for text in [
        "type = \"laser_odometry\"\nid = \"l\"\n",
        "type = \"laser_odometry\"\nid = \"l\"\nkeyframe_translation = 0.4\nkeyframe_rotation = 0.2\n",
        "type = \"laser_odometry\"\nid = \"l\"\nkeyframe_translation = 0.4\nkeyframe_rotation = 0.2\nlocal_map_keyframes = 3\n",
    ] {
        let mut s = config(text).build(&BuildContext::default()).unwrap();
        let (factors, values, truth) = run(s.as_mut(), World::room_with_furniture(), &poses, false);
        assert_eq!(factors.len(), poses.len() - 1, "{text}");
        // The factors chain consecutive states.
        for f in &factors {
            let [a, b] = f.keys() else { panic!() };
            assert_eq!(a.index() + 1, b.index());
        }
        let e = chain_error(&values, &truth);
        println!("{text:?}: mean chain error {:.4} m, {:.5} rad", e.0, e.1);
        errors.push(e);
    }
    let (scan, keyframe, local) = (errors[0], errors[1], errors[2]);
    assert!(
        keyframe.0 < 0.7 * scan.0,
        "keyframe {keyframe:?} vs scan {scan:?}"
    );
    assert!(
        local.0 < 0.7 * scan.0,
        "local map {local:?} vs scan {scan:?}"
    );
    assert!(keyframe.1 < scan.1 && local.1 < scan.1);
}

/// Odometry that lags the laser: the reading repeats for a few scans, then jumps by the whole
/// motion (as in the MIT-CSAIL log). With `anchor_stale_odometry`, `track_odometry` must not
/// count that motion twice.
#[test]
fn stale_odometry_is_not_counted_twice() {
    use estimate_sensors::laser_odometry::{KeyframeTracker, TrackerConfig};
    let poses: Vec<SE2> = (0..40)
        .map(|i| {
            let s = i as f64;
            SE2::new(-2.0 + 0.1 * s, -0.6 + 0.02 * s, 0.05 * s)
        })
        .collect();
    // Stale on scans 10..16 and 25..28: the reading of the last fresh scan.
    let fresh = |i: usize| match i {
        10..16 => 9,
        25..28 => 24,
        _ => i,
    };
    let mut sim = LaserSim::new(World::room_with_furniture(), LaserConfig::default(), 5).unwrap();
    let mut tracker = KeyframeTracker::new(TrackerConfig {
        keyframe_translation: 0.3,
        keyframe_rotation: 0.2,
        local_map_keyframes: 3,
        anchor_stale_odometry: true,
        ..TrackerConfig::default()
    });
    for (i, p) in poses.iter().enumerate() {
        let t = tracker.track_odometry(sim.scan_points(p), Some(poses[fresh(i)]));
        if i == 0 {
            continue;
        }
        let truth = poses[i - 1].inverse().compose(p);
        let e = truth.inverse().compose(&t.increment);
        assert!(
            t.alignment.is_ok() && e.x().hypot(e.y()) < 0.02 && e.theta().abs() < 0.01,
            "scan {i}: increment {} vs truth {truth} ({:?})",
            t.increment,
            t.alignment.err()
        );
    }
}

/// A robot standing still for many scans (stale odometry, constant-velocity guesses): the
/// tracked poses stay on the group (unit rotation), where unnormalised compositions drifted
/// geometrically and broke the tracker after about forty scans.
#[test]
fn long_standstill_keeps_unit_rotations() {
    use estimate_sensors::laser_odometry::{KeyframeTracker, TrackerConfig};
    let p = SE2::new(0.3, -0.2, 0.4);
    let mut sim = LaserSim::new(World::room_with_furniture(), LaserConfig::default(), 9).unwrap();
    let mut tracker = KeyframeTracker::new(TrackerConfig {
        keyframe_translation: 0.3,
        keyframe_rotation: 0.2,
        local_map_keyframes: 3,
        anchor_stale_odometry: true,
        ..TrackerConfig::default()
    });
    for i in 0..120 {
        let t = tracker.track_odometry(sim.scan_points(&p), Some(SE2::new(5.0, 1.0, -2.0)));
        for q in [t.pose, t.increment] {
            let r = q.rotation();
            let norm = r.cos().hypot(r.sin());
            assert!((norm - 1.0).abs() < 1e-12, "scan {i}: |R| = {norm}");
        }
        assert!(i == 0 || t.alignment.is_ok(), "scan {i}: {:?}", t.alignment);
        assert!(t.pose.x().hypot(t.pose.y()) < 0.05, "scan {i}: {}", t.pose);
    }
}

/// Without `anchor_stale_odometry` (the default) the guess is the increment between consecutive
/// readings: a repeated reading guesses no motion. Empty scans make every match fail, so each
/// reported increment is the guess itself.
#[test]
fn default_guess_is_the_reading_increment() {
    use estimate_sensors::laser_odometry::{KeyframeTracker, TrackerConfig};
    let readings = [
        SE2::new(0.0, 0.0, 0.0),
        SE2::new(0.1, 0.0, 0.05),
        SE2::new(0.1, 0.0, 0.05),
        SE2::new(0.3, 0.02, 0.1),
    ];
    for anchor in [false, true] {
        let mut tracker = KeyframeTracker::new(TrackerConfig {
            anchor_stale_odometry: anchor,
            ..TrackerConfig::default()
        });
        let increments: Vec<SE2> = readings
            .iter()
            .map(|o| {
                let t = tracker.track_odometry(Vec::new(), Some(*o));
                assert!(t.alignment.is_err());
                t.increment
            })
            .collect();
        for i in 1..readings.len() {
            let plain = readings[i - 1].inverse().compose(&readings[i]);
            // Anchored, the repeated reading guesses the previous increment (constant
            // velocity), and the next one the motion since the anchor less what was tracked.
            let expected = match (anchor, i) {
                (true, 2) => increments[1],
                (true, 3) => increments[2]
                    .inverse()
                    .compose(&readings[1].inverse().compose(&readings[3])),
                _ => plain,
            };
            let e = expected.inverse().compose(&increments[i]);
            assert!(
                e.x().hypot(e.y()) < 1e-12 && e.theta().abs() < 1e-12,
                "anchor {anchor}, scan {i}: {} vs {expected}",
                increments[i]
            );
        }
    }
}
