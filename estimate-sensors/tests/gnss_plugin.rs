//! The `gnss` sensor plugin: config, datum, factors (Jacobians checked with
//! estimate_core::testing::check_factor_jacobians), Gauss-Markov chaining and the gate.
#![allow(clippy::unwrap_used)]

use estimate_core::testing::check_factor_jacobians;
use estimate_core::{
    BuildContext, Measurement, Origin, Role, SensorConfig, SensorContext, Timeline, Values, find,
};
use estimate_manifold::{SE2, SE3, SO3};
use estimate_sensors::gnss::{GnssFix, PositionEnu};
use nalgebra::Vector3;

fn sensor(json: &str) -> Box<dyn estimate_core::Sensor> {
    let cfg: Box<dyn SensorConfig> = serde_json::from_str(json).unwrap();
    cfg.build(&BuildContext::default()).unwrap()
}

fn fix(stamp: f64, lat: f64, lon: f64) -> Measurement {
    let f = GnssFix {
        lat,
        lon,
        alt: 7.3,
        covariance: Some([0.81, 0.0, 0.0, 0.0, 0.81, 0.0, 0.0, 0.0, 3.24]),
    };
    Measurement::new(stamp, "gps", Origin::new("gps.csv", 2), f)
}

#[test]
fn registered_with_a_type_first_example() {
    let info = find(Role::Sensor, "gnss").unwrap();
    let first = info
        .example
        .as_object()
        .unwrap()
        .keys()
        .next()
        .unwrap()
        .clone();
    assert_eq!(first, "type");
    for name in ["csv", "nmea", "carmen"] {
        let s = find(Role::Source, name).unwrap();
        assert_eq!(
            s.example.as_object().unwrap().keys().next().unwrap(),
            "type"
        );
    }
    estimate_core::check_registry().unwrap();
    // The example builds (round trip through the registry's JSON).
    let cfg: Box<dyn SensorConfig> = serde_json::from_value(info.example.clone()).unwrap();
    assert_eq!(cfg.id(), "dgps");
}

#[test]
fn white_fixes_give_unary_factors_with_correct_jacobians() {
    let mut s = sensor(
        r#"{"type":"gnss","id":"gps","noise":{"kind":"white","sigma":0.9},"lever_arm":[0.4,-0.2,1.0]}"#,
    );
    let mut timeline = Timeline::new();
    let values = Values::new();
    let m0 = fix(0.0, 42.375812, -71.147394);
    assert!(s.accepts(&m0));
    let mut ctx = SensorContext::new(&mut timeline, &values);
    let out = s.process(&m0, &mut ctx).unwrap();
    assert_eq!(out.factors.len(), 1);
    assert_eq!(out.initial.len(), 1);
    let key = out.initial[0].0;
    // The datum is the first fix: the antenna is at the origin, so the state guess is −R l.
    let mut v = Values::new();
    v.insert(key, SE2::new(1.0, -2.0, 0.7));
    let f = &out.factors[0];
    assert_eq!((f.dim(), f.keys()), (2, &[key][..]));
    check_factor_jacobians(f.as_ref(), &v, 1e-6).unwrap();
    // At the initial guess the residual is zero.
    let mut g = Values::new();
    g.insert_dyn(key, out.initial[0].1.clone_box());
    let e = f.evaluate(&g, false).unwrap();
    assert!(e.residual.amax() < 1e-9, "{}", e.residual);
    // The reported 0.81 m² variance is used: at 0.9 m east error the cost is ½.
    let mut w = Values::new();
    let guess = *g.get::<SE2, 3>(key).unwrap();
    w.insert(key, SE2::new(guess.x() + 0.9, guess.y(), guess.theta()));
    assert!((f.error(&w).unwrap() - 0.5).abs() < 1e-9);
    // Wrong payloads / channels are not accepted; bad fixes are data errors.
    let other = Measurement::new(1.0, "gps", Origin::new("x", 1), 3.0_f64);
    assert!(!s.accepts(&other));
    let bad = Measurement::new(
        1.0,
        "gps",
        Origin::new("gps.csv", 9),
        GnssFix {
            lat: 95.0,
            lon: 0.0,
            alt: 0.0,
            covariance: None,
        },
    );
    let mut ctx = SensorContext::new(&mut timeline, &values);
    let err = s.process(&bad, &mut ctx).unwrap_err();
    assert!(
        err.is_input_error() && err.to_string().contains("gps.csv:9"),
        "{err}"
    );
}

#[test]
fn gauss_markov_fixes_chain_binary_factors() {
    let mut s = sensor(
        r#"{"type":"gnss","id":"dgps","channel":"enu","noise":{"kind":"gauss_markov","sigma":0.4,"tau":30.0},"state":"se3","lever_arm":[0.1,0.2,0.5]}"#,
    );
    let mut timeline = Timeline::new();
    let values = Values::new();
    let mut keys = Vec::new();
    let mut factors = Vec::new();
    for k in 0..3 {
        let p = PositionEnu {
            enu: Vector3::new(k as f64, 0.5 * k as f64, 0.1),
            covariance: None,
        };
        let m = Measurement::new(2.0 * k as f64, "enu", Origin::new("enu.csv", k + 2), p);
        let mut ctx = SensorContext::new(&mut timeline, &values);
        let out = s.process(&m, &mut ctx).unwrap();
        keys.push(out.initial[0].0);
        factors.extend(out.factors);
    }
    assert_eq!(
        factors.iter().map(|f| f.keys().len()).collect::<Vec<_>>(),
        vec![1, 2, 2]
    );
    let mut v = Values::new();
    for (i, k) in keys.iter().enumerate() {
        v.insert(
            *k,
            SE3::from_parts(
                SO3::from_rpy(0.1 * i as f64, -0.2, 1.0 + i as f64),
                Vector3::new(1.0, 2.0, 3.0),
            ),
        );
    }
    for f in &factors {
        check_factor_jacobians(f.as_ref(), &v, 1e-6).unwrap();
    }
    // Whitened noise: σ²(1 − ρ²) with ρ = e^{−2/30}.
    let rho = (-2.0_f64 / 30.0).exp();
    let mut info = nalgebra::DVector::from_element(3, 1.0);
    factors[1].noise().whiten(&mut info);
    let expect = 1.0 / (0.4 * (1.0 - rho * rho).sqrt());
    assert!((info[0] - expect).abs() < 1e-9, "{} vs {expect}", info[0]);
}

#[test]
fn gate_rejects_outliers_against_the_current_estimate() {
    let mut s = sensor(
        r#"{"type":"gnss","id":"gps","noise":{"kind":"white","sigma":1.0},"gate":{"chi2":9.0},"datum":{"lat":42.375812,"lon":-71.147394,"alt":7.3},"use_reported_covariance":false}"#,
    );
    let mut timeline = Timeline::new();
    let key = timeline.state_at(5.0).unwrap();
    let mut current = Values::new();
    current.insert(key, SE2::new(0.0, 0.0, 0.0));
    // ~111 m north of the datum: rejected; at the datum: accepted.
    let mut ctx = SensorContext::new(&mut timeline, &current);
    let out = s
        .process(&fix(5.0, 42.376812, -71.147394), &mut ctx)
        .unwrap();
    assert!(out.is_empty());
    let mut ctx = SensorContext::new(&mut timeline, &current);
    let out = s
        .process(&fix(5.0, 42.375812, -71.147394), &mut ctx)
        .unwrap();
    assert_eq!(out.factors.len(), 1);
    assert!(out.initial.is_empty(), "the state already has an estimate");
}

#[test]
fn bad_configs_name_the_field() {
    let bad = [
        (
            r#"{"type":"gnss","id":"g","noise":{"kind":"gauss_markov","sigma":0.4}}"#,
            "noise.tau",
        ),
        (
            r#"{"type":"gnss","id":"g","noise":{"kind":"white","sigma":-1.0}}"#,
            "noise.sigma",
        ),
        (
            r#"{"type":"gnss","id":"g","noise":{"kind":"white","sigma":1.0},"datum":{"lat":91.0,"lon":0.0}}"#,
            "datum",
        ),
        (
            r#"{"type":"gnss","id":"g","noise":{"kind":"white","sigma":1.0},"gate":{"chi2":0.0}}"#,
            "gate.chi2",
        ),
    ];
    for (json, field) in bad {
        let cfg: Box<dyn SensorConfig> = serde_json::from_str(json).unwrap();
        let err = cfg.build(&BuildContext::default()).err().unwrap();
        assert!(err.to_string().contains(field), "{json}: {err}");
    }
    assert!(
        serde_json::from_str::<Box<dyn SensorConfig>>(
            r#"{"type":"gnss","id":"g","noise":{"kind":"pink","sigma":1.0}}"#
        )
        .is_err()
    );
}

/// A fix newer than every state creates its state; the guess takes the heading of the newest
/// state *estimated before* the fix (read before the fix's state is created, which has none).
#[test]
fn new_state_guess_takes_the_heading_of_the_previous_estimate() {
    let datum = r#""datum":{"lat":42.375812,"lon":-71.147394,"alt":7.3}"#;
    for (state, heading) in [("se2", 1.2_f64), ("se3", -0.8)] {
        let mut s = sensor(&format!(
            r#"{{"type":"gnss","id":"gps","noise":{{"kind":"white","sigma":1.0}},"lever_arm":[0.5,0.0,0.0],"state":"{state}",{datum}}}"#
        ));
        let mut timeline = Timeline::new();
        let k0 = timeline.state_at(0.0).unwrap();
        let mut current = Values::new();
        if state == "se2" {
            current.insert(k0, SE2::new(0.0, 0.0, heading));
        } else {
            current.insert(
                k0,
                SE3::from_parts(SO3::from_rpy(0.0, 0.0, heading), Vector3::zeros()),
            );
        }
        let mut ctx = SensorContext::new(&mut timeline, &current);
        let out = s
            .process(&fix(1.0, 42.375812, -71.147394), &mut ctx)
            .unwrap();
        assert_eq!(out.initial.len(), 1);
        let (key, guess) = &out.initial[0];
        assert_ne!(*key, k0, "the fix at t = 1 s has its own new state");
        let mut g = Values::new();
        g.insert_dyn(*key, guess.clone_box());
        // The antenna is at the datum, so the body is at −R(ψ) l with ψ the previous heading.
        let (yaw, t) = if state == "se2" {
            let x = *g.get::<SE2, 3>(*key).unwrap();
            (x.theta(), Vector3::new(x.x(), x.y(), 0.0))
        } else {
            let x = *g.get::<SE3, 6>(*key).unwrap();
            let r = x.rotation().matrix();
            (r[(1, 0)].atan2(r[(0, 0)]), x.translation())
        };
        assert!(
            (yaw - heading).abs() < 1e-12,
            "{state}: yaw {yaw} vs {heading}"
        );
        let expect = -0.5 * Vector3::new(heading.cos(), heading.sin(), 0.0);
        assert!((t - expect).amax() < 1e-6, "{state}: {t} vs {expect}");
    }
}
