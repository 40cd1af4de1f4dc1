//! Robust kernels: weight = dρ/ds, inlier behaviour, GTSAM consistency, config parsing.
#![allow(clippy::unwrap_used)]

use approx::assert_relative_eq;
use estimate_core::{
    Cauchy, Dcs, GemanMcClure, Huber, RobustConfig, RobustError, RobustKernel, RobustKind, Tukey,
    Welsch,
};

fn kernels() -> Vec<Box<dyn RobustKernel>> {
    let mut out: Vec<Box<dyn RobustKernel>> = Vec::new();
    for p in [0.5, 1.345, 3.0] {
        out.push(Box::new(Huber::new(p).unwrap()));
        out.push(Box::new(Cauchy::new(p).unwrap()));
        out.push(Box::new(GemanMcClure::new(p).unwrap()));
        out.push(Box::new(Tukey::new(p).unwrap()));
        out.push(Box::new(Welsch::new(p).unwrap()));
        out.push(Box::new(Dcs::new(p).unwrap()));
    }
    out
}

#[test]
fn weight_is_the_derivative_of_the_loss() {
    for k in kernels() {
        for i in 0..400 {
            let s = 0.013 + f64::from(i) * 0.125; // 0.013 .. 50, avoiding the kinks exactly
            let h = 1e-6 * s.max(1.0);
            let numerical = (k.loss(s + h) - k.loss(s - h)) / (2.0 * h);
            let w = k.weight(s);
            assert!(
                (w - numerical).abs() <= 1e-6 * w.abs().max(1e-3) + 1e-7,
                "{k:?} at s = {s}: weight {w}, dρ/ds {numerical}"
            );
            assert!((0.0..=1.0).contains(&w), "{k:?}: weight {w} at s = {s}");
            assert!(k.loss(s) <= s + 1e-12, "{k:?}: ρ(s) > s at s = {s}");
        }
    }
}

#[test]
fn loss_is_the_squared_distance_near_zero() {
    for k in kernels() {
        assert_eq!(k.loss(0.0), 0.0, "{k:?}");
        assert_relative_eq!(k.weight(0.0), 1.0, epsilon = 1e-15);
        for s in [1e-8, 1e-6, 1e-4] {
            assert_relative_eq!(k.loss(s), s, max_relative = 1e-3);
        }
    }
}

#[test]
fn tukey_is_constant_beyond_c() {
    let c = 2.0;
    let t = Tukey::new(c).unwrap();
    for s in [4.0, 4.0001, 10.0, 1e6] {
        assert_relative_eq!(t.loss(s), c * c / 3.0, epsilon = 1e-12);
        assert_eq!(t.weight(s), 0.0);
    }
    assert!(t.weight(3.99) > 0.0);
}

// GTSAM's noiseModel::mEstimator definitions, on the whitened norm e (gtsam/linear/LossFunctions.cpp).
fn gtsam_huber(k: f64, e: f64) -> (f64, f64) {
    let a = e.abs();
    if a <= k {
        (e * e / 2.0, 1.0)
    } else {
        (k * a - k * k / 2.0, k / a)
    }
}
fn gtsam_cauchy(c: f64, e: f64) -> (f64, f64) {
    let c2 = c * c;
    (c2 / 2.0 * (1.0 + e * e / c2).ln(), c2 / (c2 + e * e))
}
fn gtsam_geman_mcclure(c: f64, e: f64) -> (f64, f64) {
    let c2 = c * c;
    let e2 = e * e;
    (c2 * e2 / (c2 + e2) / 2.0, c2 * c2 / ((c2 + e2) * (c2 + e2)))
}
fn gtsam_tukey(c: f64, e: f64) -> (f64, f64) {
    let c2 = c * c;
    if e.abs() <= c {
        let q = 1.0 - e * e / c2;
        (c2 / 6.0 * (1.0 - q * q * q), q * q)
    } else {
        (c2 / 6.0, 0.0)
    }
}
fn gtsam_welsch(c: f64, e: f64) -> (f64, f64) {
    let c2 = c * c;
    (c2 / 2.0 * (1.0 - (-e * e / c2).exp()), (-e * e / c2).exp())
}

#[test]
fn huber_matches_gtsam_by_hand() {
    // Our loss(e²) = 2 ρ_GTSAM(e), so the cost ½ loss equals GTSAM's robust factor error.
    let k = 1.345;
    let h = Huber::new(k).unwrap();
    // e = 0.5 ≤ k: ρ_G = 0.5²/2 = 0.125, w = 1.
    assert_relative_eq!(0.5 * h.loss(0.25), 0.125, epsilon = 1e-15);
    assert_eq!(h.weight(0.25), 1.0);
    // e = 3 > k: ρ_G = 1.345·3 − 1.345²/2 = 4.035 − 0.9045125 = 3.1304875, w = 1.345/3.
    assert_relative_eq!(0.5 * h.loss(9.0), 3.130_487_5, epsilon = 1e-12);
    assert_relative_eq!(h.weight(9.0), 0.448_333_333_333_333_3, epsilon = 1e-15);
}

#[test]
fn every_kernel_matches_gtsam_m_estimators() {
    type Gtsam = fn(f64, f64) -> (f64, f64);
    for c in [0.7, 1.345, 4.6851] {
        let pairs: [(Box<dyn RobustKernel>, Gtsam); 5] = [
            (Box::new(Huber::new(c).unwrap()), gtsam_huber),
            (Box::new(Cauchy::new(c).unwrap()), gtsam_cauchy),
            (Box::new(GemanMcClure::new(c).unwrap()), gtsam_geman_mcclure),
            (Box::new(Tukey::new(c).unwrap()), gtsam_tukey),
            (Box::new(Welsch::new(c).unwrap()), gtsam_welsch),
        ];
        for (ours, gtsam) in &pairs {
            for e in [0.0, 0.1, 0.5, 1.0, 2.0, 3.0, 7.5, 20.0] {
                let (rho, w) = gtsam(c, e);
                assert_relative_eq!(
                    ours.loss(e * e),
                    2.0 * rho,
                    epsilon = 1e-12,
                    max_relative = 1e-12
                );
                assert_relative_eq!(ours.weight(e * e), w, epsilon = 1e-12, max_relative = 1e-12);
                // IRLS: ψ(e) = dρ_G/de = w(e)·e.
                let h = 1e-6;
                if (e - c).abs() > 1e-3 && e > 1e-3 {
                    let psi = (gtsam(c, e + h).0 - gtsam(c, e - h).0) / (2.0 * h);
                    assert_relative_eq!(
                        psi,
                        ours.weight(e * e) * e,
                        epsilon = 1e-6,
                        max_relative = 1e-6
                    );
                }
            }
        }
    }
}

#[test]
fn dcs_scaling_is_agarwal_eq_9() {
    let phi = 1.0;
    let d = Dcs::new(phi).unwrap();
    for chi2 in [0.5, 1.0, 2.0, 10.0, 100.0] {
        let s = f64::min(1.0, 2.0 * phi / (phi + chi2));
        assert_relative_eq!(d.weight(chi2), s * s, epsilon = 1e-15);
    }
    assert!(d.loss(1e9) < 3.0 * phi);
}

#[test]
fn constructors_reject_bad_parameters() {
    for p in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            Huber::new(p),
            Err(RobustError::InvalidParameter {
                kind: "huber",
                name: "k",
                ..
            })
        ));
        assert!(Cauchy::new(p).is_err());
        assert!(GemanMcClure::new(p).is_err());
        assert!(Tukey::new(p).is_err());
        assert!(Welsch::new(p).is_err());
        assert!(matches!(
            Dcs::new(p),
            Err(RobustError::InvalidParameter { name: "phi", .. })
        ));
    }
}

#[test]
fn cli_form_parses_and_round_trips() {
    let c: RobustConfig = "huber:1.345".parse().unwrap();
    assert_eq!(
        c,
        RobustConfig {
            kind: RobustKind::Huber,
            param: 1.345
        }
    );
    assert_eq!(c.to_string(), "huber:1.345");
    for kind in RobustKind::ALL {
        let text = format!("{kind}:2.5");
        let parsed: RobustConfig = text.parse().unwrap();
        assert_eq!(parsed.kind, kind);
        assert_eq!(parsed.build().unwrap().name(), kind.name());
        assert_eq!(parsed.to_string(), text);
    }
    assert_eq!(
        "Geman-McClure:1".parse::<RobustConfig>().unwrap().kind,
        RobustKind::GemanMcClure
    );
    assert_eq!(
        " Tukey : 4.6851".parse::<RobustConfig>().unwrap().param,
        4.6851
    );
}

#[test]
fn cli_form_errors_are_typed_and_list_the_kinds() {
    let e = "hubber:1".parse::<RobustConfig>().unwrap_err();
    assert_eq!(
        e,
        RobustError::UnknownKind {
            found: "hubber".to_owned()
        }
    );
    let msg = e.to_string();
    for name in RobustKind::NAMES {
        assert!(msg.contains(name), "{msg}");
    }
    assert!(matches!(
        "huber".parse::<RobustConfig>(),
        Err(RobustError::Syntax { .. })
    ));
    let e = "huber:abc".parse::<RobustConfig>().unwrap_err();
    assert!(matches!(e, RobustError::Syntax { .. }));
    assert!(e.to_string().contains("huber:1.345"), "{e}");
    assert!(matches!(
        "cauchy:-2".parse::<RobustConfig>(),
        Err(RobustError::InvalidParameter { kind: "cauchy", .. })
    ));
}

#[derive(Debug, serde::Deserialize, serde::Serialize)]
struct Graph {
    robust: RobustConfig,
}

#[test]
fn serde_form_parses_and_rejects_unknowns() {
    let g: Graph = toml::from_str(r#"robust = { kind = "huber", param = 1.345 }"#).unwrap();
    assert_eq!(
        g.robust,
        RobustConfig {
            kind: RobustKind::Huber,
            param: 1.345
        }
    );
    let k = g.robust.build().unwrap();
    assert_eq!(k.weight(9.0), 1.345 / 3.0);
    let back: Graph = toml::from_str(&toml::to_string(&g).unwrap()).unwrap();
    assert_eq!(back.robust, g.robust);

    for kind in RobustKind::ALL {
        let text = format!("robust = {{ kind = \"{}\", param = 2.0 }}", kind.name());
        let g: Graph = toml::from_str(&text).unwrap();
        assert_eq!(g.robust.kind, kind, "{text}");
        assert_eq!(g.robust.build().unwrap().name(), kind.name());
    }
    let e = toml::from_str::<Graph>(r#"robust = { kind = "hubber", param = 1.0 }"#).unwrap_err();
    assert!(e.to_string().contains("geman_mcclure"), "{e}");
    let e =
        toml::from_str::<Graph>(r#"robust = { kind = "huber", param = 1.0, k = 2 }"#).unwrap_err();
    assert!(e.to_string().contains("unknown field"), "{e}");
    let g: Graph = toml::from_str(r#"robust = { kind = "tukey", param = 0.0 }"#).unwrap();
    assert!(matches!(
        g.robust.build(),
        Err(RobustError::InvalidParameter { .. })
    ));
}
