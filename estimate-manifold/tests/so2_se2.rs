//! Properties of SO(2) and SE(2): group axioms, Exp/Log, adjoint, every Jacobian against central
//! differences (angles within 1e-9 of 0 and of π included), finiteness, normalisation drift,
//! serde, approx, interpolation and distance.
#![allow(clippy::unwrap_used)]

use std::f64::consts::PI;

use approx::{assert_abs_diff_eq, assert_relative_eq, relative_eq};
use estimate_manifold::nalgebra::{Matrix3, SMatrix, Vector1, Vector2, Vector3};
use estimate_manifold::{LieGroup, Manifold, Rn, SE2, SO2, numerical, testing};
use proptest::prelude::*;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// Angles where closed forms switch branch or lose precision.
const EDGE_ANGLES: [f64; 21] = [
    0.0,
    -0.0,
    1e-12,
    -1e-12,
    1e-9,
    -1e-9,
    0.99e-4,
    1.01e-4,
    0.5,
    -0.5,
    0.999_999,
    1.000_001,
    -1.0,
    2.0,
    -2.5,
    PI - 1e-9,
    -PI + 1e-9,
    PI - 1e-6,
    -PI + 1e-6,
    3.0,
    PI,
];

const TOL: f64 = 1e-6;
const AXIOM_TOL: f64 = 1e-9;

fn random_angles(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = SmallRng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-PI..PI)).collect()
}

fn so2_samples() -> Vec<SO2> {
    EDGE_ANGLES
        .iter()
        .copied()
        .chain(random_angles(30, 1))
        .map(SO2::from_angle)
        .collect()
}

fn se2_samples() -> Vec<SE2> {
    let mut rng = SmallRng::seed_from_u64(2);
    let translations = [
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, -2.0),
        Vector2::new(1e-9, 3.0),
        Vector2::new(-7.0, 4.5),
    ];
    let mut out = Vec::new();
    for (k, &th) in EDGE_ANGLES.iter().enumerate() {
        let t = translations[k % translations.len()];
        out.push(SE2::new(t.x, t.y, th));
    }
    for th in random_angles(30, 3) {
        out.push(SE2::new(
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            th,
        ));
    }
    out
}

fn se2_tangents() -> Vec<Vector3<f64>> {
    let rhos = [
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, -2.0),
        Vector2::new(-5.0, 0.3),
    ];
    let mut out = Vec::new();
    for &th in &EDGE_ANGLES {
        for rho in &rhos {
            out.push(Vector3::new(rho.x, rho.y, th));
        }
    }
    out
}

fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -PI..=PI,
        1 => proptest::sample::select(EDGE_ANGLES.to_vec()),
    ]
}

fn so2() -> impl Strategy<Value = SO2> {
    angle().prop_map(SO2::from_angle)
}

fn se2() -> impl Strategy<Value = SE2> {
    (-10.0..10.0_f64, -10.0..10.0_f64, angle()).prop_map(|(x, y, th)| SE2::new(x, y, th))
}

fn se2_tangent() -> impl Strategy<Value = Vector3<f64>> {
    (-10.0..10.0_f64, -10.0..10.0_f64, angle()).prop_map(|(x, y, th)| Vector3::new(x, y, th))
}

/// Finite values of every scale, including zero, subnormals and exact multiples of π.
fn wide() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e8..1e8_f64,
        -1e-6..1e-6_f64,
        proptest::sample::select(vec![
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            1e-300,
            PI,
            -PI,
            2.0 * PI,
            -2.0 * PI,
            1e8 * PI,
        ]),
    ]
}

fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

fn check_so2_act_jac(x: &SO2, p: &Vector2<f64>) -> Result<(), String> {
    let (out, jx, jp) = x.act_jac(p);
    if (out - x.act(p)).norm() > 1e-15 * (1.0 + p.norm()) {
        return Err(format!("act_jac value at {x:?}, {p}"));
    }
    let n_x = numerical::jacobian_to_vector(|r: &SO2| r.act(p), x, numerical::DEFAULT_STEP);
    let n_p = numerical::jacobian_to_vector(|q: &Rn<2>| x.act(&q.0), &Rn(*p), 1e-6);
    let (ex, ep) = (
        testing::relative_error(&jx, &n_x),
        testing::relative_error(&jp, &n_p),
    );
    if ex > TOL || ep > TOL {
        return Err(format!(
            "SO2 act_jac at {x:?}, p = {p}: errors {ex:e}, {ep:e}"
        ));
    }
    Ok(())
}

fn check_se2_act_jac(x: &SE2, p: &Vector2<f64>) -> Result<(), String> {
    let (out, jx, jp) = x.act_jac(p);
    if (out - x.act(p)).norm() > 1e-15 * (1.0 + p.norm() + x.translation().norm()) {
        return Err(format!("act_jac value at {x:?}, {p}"));
    }
    let n_x = numerical::jacobian_to_vector(|r: &SE2| r.act(p), x, numerical::DEFAULT_STEP);
    let n_p = numerical::jacobian_to_vector(|q: &Rn<2>| x.act(&q.0), &Rn(*p), 1e-6);
    let (ex, ep) = (
        testing::relative_error(&jx, &n_x),
        testing::relative_error(&jp, &n_p),
    );
    if ex > TOL || ep > TOL {
        return Err(format!(
            "SE2 act_jac at {x:?}, p = {p}: errors {ex:e}, {ep:e}"
        ));
    }
    Ok(())
}

// ---------------------------------------------------------------- deterministic edge cases

#[test]
fn so2_group_axioms_on_edge_cases() {
    testing::check_group_axioms(&so2_samples(), AXIOM_TOL).unwrap();
}

#[test]
fn se2_group_axioms_on_edge_cases() {
    testing::check_group_axioms(&se2_samples(), AXIOM_TOL).unwrap();
}

#[test]
fn so2_jacobians_on_edge_cases() {
    let s = so2_samples();
    for (i, x) in s.iter().enumerate() {
        let y = &s[(i + 7) % s.len()];
        let xi = x.log();
        testing::check_jacobians(x, y, &xi, TOL).unwrap();
        testing::check_jacobians(x, x, &(-xi), TOL).unwrap();
    }
}

#[test]
fn se2_jacobians_on_edge_cases() {
    let s = se2_samples();
    let t = se2_tangents();
    for (i, xi) in t.iter().enumerate() {
        let x = &s[i % s.len()];
        let y = &s[(i * 7 + 3) % s.len()];
        testing::check_jacobians(x, y, xi, TOL).unwrap();
        // X and Y a near half-turn or a near zero-turn apart.
        let y2 = x.compose(&SE2::exp(xi));
        testing::check_jacobians(&y2, x, xi, TOL).unwrap();
    }
}

#[test]
fn act_jacobians_on_edge_cases() {
    let points = [
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.0),
        Vector2::new(-3.0, 2.5),
    ];
    for x in so2_samples() {
        for p in &points {
            check_so2_act_jac(&x, p).unwrap();
        }
    }
    for x in se2_samples() {
        for p in &points {
            check_se2_act_jac(&x, p).unwrap();
        }
    }
}

#[test]
fn so2_log_exp_near_pi_and_zero() {
    for &a in &[PI - 1e-9, -PI + 1e-9, 1e-9, -1e-12, 1e-300] {
        let back = SO2::exp(&Vector1::new(a)).log()[0];
        assert_relative_eq!(back, a, max_relative = 1e-15);
    }
    // Exactly π is represented as +π, and −π maps to +π.
    assert_eq!(SO2::from_angle(PI).angle(), PI);
    assert_eq!(SO2::from_angle(-PI).angle(), PI);
    assert!(SO2::from_angle(-PI + 1e-15).angle() < 0.0);
}

#[test]
fn se2_log_exp_near_pi_and_zero() {
    for &th in &[PI - 1e-9, -PI + 1e-9, 1e-9, -1e-12, 0.0, 1e-4, 2.0] {
        let xi = Vector3::new(1.5, -0.7, th);
        let back = SE2::exp(&xi).log();
        assert_relative_eq!(back, xi, epsilon = 1e-13, max_relative = 1e-12);
    }
}

#[test]
fn se2_exp_matches_the_matrix_exponential() {
    for xi in se2_tangents() {
        let m = SE2::hat(&xi).exp();
        assert_relative_eq!(SE2::exp(&xi).to_matrix(), m, epsilon = 1e-11);
    }
}

#[test]
fn se2_closed_forms_at_zero_are_exact() {
    let xi = Vector3::new(2.0, -3.0, 0.0);
    let x = SE2::exp(&xi);
    assert_eq!(x, SE2::new(2.0, -3.0, 0.0));
    assert_eq!(x.log(), xi);
    let jr = SE2::right_jacobian(&xi);
    assert_relative_eq!(
        jr,
        Matrix3::new(1.0, 0.0, 1.5, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0),
        epsilon = 1e-15
    );
    assert_relative_eq!(
        SE2::right_jacobian_inv(&xi) * jr,
        Matrix3::identity(),
        epsilon = 1e-15
    );
}

#[test]
fn se2_adjoint_and_hat() {
    let x = SE2::new(1.0, 2.0, 0.3);
    let xi = Vector3::new(0.2, -0.4, 0.1);
    // Ad(X) ξ^∧ = X ξ^∧ X⁻¹ in matrix form.
    let lhs = SE2::hat(&(x.adjoint() * xi));
    let rhs = x.to_matrix() * SE2::hat(&xi) * x.inverse().to_matrix();
    assert_relative_eq!(lhs, rhs, epsilon = 1e-14);
    assert_eq!(SE2::vee(&SE2::hat(&xi)), xi);
    assert_eq!(SO2::vee(&SO2::hat(&Vector1::new(0.7)))[0], 0.7);
}

#[test]
fn accessors_and_defaults() {
    let x = SE2::from_parts(SO2::from_angle(0.3), Vector2::new(1.0, 2.0));
    assert_eq!(x, SE2::new(1.0, 2.0, 0.3));
    assert_eq!((x.x(), x.y()), (1.0, 2.0));
    assert_relative_eq!(x.theta(), 0.3, max_relative = 1e-15);
    assert_eq!(x.rotation(), SO2::from_angle(0.3));
    assert_eq!(x.translation(), Vector2::new(1.0, 2.0));
    assert_eq!(SE2::default(), SE2::identity());
    assert_eq!(SO2::default(), SO2::identity());
    let r = SO2::from_angle(0.3);
    assert_relative_eq!(r.cos(), 0.3_f64.cos());
    assert_relative_eq!(r.sin(), 0.3_f64.sin());
    assert_relative_eq!(r.matrix(), r.to_matrix());
    assert_eq!(<SO2 as LieGroup<1>>::NAME, "SO2");
    assert_eq!(<SE2 as LieGroup<3>>::NAME, "SE2");
    assert!(SO2::try_from_cos_sin(f64::NAN, 1.0).is_err());
    assert!(SO2::try_from_cos_sin(0.0, 0.0).is_err());
    assert_relative_eq!(
        SO2::try_from_cos_sin(0.0, 2.0).unwrap(),
        SO2::from_angle(PI / 2.0),
        epsilon = 1e-15
    );
}

#[test]
fn display() {
    assert_eq!(SE2::new(1.0, 2.0, 0.3).to_string(), "SE2(x=1, y=2, θ=0.3)");
    assert_eq!(SO2::from_angle(0.25).to_string(), "SO2(θ=0.25)");
}

#[test]
fn normalisation_drift_of_a_million_small_rotations() {
    let step = SO2::from_angle(1e-3);
    let mut r = SO2::identity();
    for _ in 0..1_000_000 {
        r = r.compose(&step);
    }
    let n = r.normalized();
    let drift = (n.cos() * n.cos() + n.sin() * n.sin() - 1.0).abs();
    assert!(drift < 1e-15, "drift after normalisation {drift:e}");
    // The angle is still 1000 rad, wrapped (the accumulated rounding is ~1e-10).
    let expected = SO2::from_angle(1000.0);
    assert_abs_diff_eq!(n, expected, epsilon = 1e-8);
    // SE2 normalises its rotation.
    let x = SE2::from_parts(r, Vector2::new(1.0, 2.0)).normalized();
    let c = x.rotation();
    assert!((c.cos() * c.cos() + c.sin() * c.sin() - 1.0).abs() < 1e-15);
    assert_eq!(x.translation(), Vector2::new(1.0, 2.0));
}

#[test]
fn normalized_repairs_a_badly_scaled_rotation() {
    let r = SO2::try_from_cos_sin(3.0, 4.0).unwrap();
    let n = r.normalized();
    assert_relative_eq!(n.cos(), 0.6, max_relative = 1e-15);
    assert_relative_eq!(n.sin(), 0.8, max_relative = 1e-15);
}

#[test]
fn serde_round_trip_and_rejection() {
    let r = SO2::from_angle(0.3);
    let s = serde_json::to_string(&r).unwrap();
    assert_eq!(s, r#"{"theta":0.3}"#);
    let back: SO2 = serde_json::from_str(&s).unwrap();
    assert_relative_eq!(back, r, epsilon = 1e-15);

    let x = SE2::new(1.0, -2.0, 0.5);
    let s = serde_json::to_string(&x).unwrap();
    assert_eq!(s, r#"{"x":1.0,"y":-2.0,"theta":0.5}"#);
    let back: SE2 = serde_json::from_str(&s).unwrap();
    assert_relative_eq!(back, x, epsilon = 1e-15);

    // Missing, unknown and malformed fields.
    assert!(serde_json::from_str::<SO2>("{}").is_err());
    assert!(serde_json::from_str::<SO2>(r#"{"theta":0.1,"phi":1}"#).is_err());
    assert!(serde_json::from_str::<SE2>(r#"{"x":1.0,"theta":0.5}"#).is_err());
    assert!(serde_json::from_str::<SE2>(r#"{"x":1.0,"y":"a","theta":0.5}"#).is_err());
    assert!(serde_json::from_str::<SE2>(r#"{"x":NaN,"y":1,"theta":0.5}"#).is_err());
    // Serialising NaN gives JSON null, which does not read back.
    let nan = SE2::new(f64::NAN, 0.0, 0.0);
    let s = serde_json::to_string(&nan).unwrap();
    assert!(serde_json::from_str::<SE2>(&s).is_err());
}

#[test]
fn serde_rejects_non_finite_values_from_a_non_json_format() {
    use serde::Deserialize;
    use serde::de::value::{Error, MapDeserializer};
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let d = MapDeserializer::<_, Error>::new(vec![("theta", bad)].into_iter());
        let e = SO2::deserialize(d).unwrap_err().to_string();
        assert!(e.contains("finite"), "{e}");
        let d = MapDeserializer::<_, Error>::new(
            vec![("x", 0.0), ("y", bad), ("theta", 0.0)].into_iter(),
        );
        let e = SE2::deserialize(d).unwrap_err().to_string();
        assert!(e.contains("finite"), "{e}");
    }
    let d =
        MapDeserializer::<_, Error>::new(vec![("x", 1.0), ("y", 2.0), ("theta", 0.5)].into_iter());
    assert_eq!(SE2::deserialize(d).unwrap(), SE2::new(1.0, 2.0, 0.5));
}

#[test]
fn approx_traits_wrap_angles() {
    let a = SO2::from_angle(PI - 1e-12);
    let b = SO2::from_angle(-PI + 1e-12);
    assert_abs_diff_eq!(a, b, epsilon = 1e-11);
    assert_relative_eq!(a, b, epsilon = 1e-11);
    assert!(!relative_eq!(a, SO2::from_angle(0.0), epsilon = 1e-6));
    assert!(!relative_eq!(
        SO2::from_angle(0.1),
        SO2::from_angle(0.1 + 1e-6),
        epsilon = 1e-9
    ));
    let x = SE2::new(1.0, 2.0, PI - 1e-12);
    let y = SE2::new(1.0 + 1e-13, 2.0, -PI + 1e-12);
    assert_relative_eq!(x, y, epsilon = 1e-11);
    assert!(!relative_eq!(x, SE2::new(1.1, 2.0, PI), epsilon = 1e-6));
    assert!(!relative_eq!(x, SE2::new(1.0, 2.0, 0.0), epsilon = 1e-6));
}

#[test]
fn interpolation_endpoints_and_midpoints() {
    // A pure rotation: the midpoint is the half rotation.
    let a = SE2::identity();
    let b = SE2::new(0.0, 0.0, 1.0);
    assert_relative_eq!(
        a.interpolate(&b, 0.5),
        SE2::new(0.0, 0.0, 0.5),
        epsilon = 1e-15
    );
    // A pure translation.
    let c = SE2::new(2.0, 0.0, 0.0);
    assert_relative_eq!(
        a.interpolate(&c, 0.5),
        SE2::new(1.0, 0.0, 0.0),
        epsilon = 1e-15
    );
    // A screw motion: the midpoint M satisfies X⁻¹M = M⁻¹Y.
    let x = SE2::new(1.0, 2.0, 0.3);
    let y = SE2::new(-1.0, 0.5, 2.0);
    let m = x.interpolate(&y, 0.5);
    assert_relative_eq!(x.between(&m), m.between(&y), epsilon = 1e-12);
    assert_relative_eq!(x.interpolate(&y, 0.0), x, epsilon = 1e-12);
    assert_relative_eq!(x.interpolate(&y, 1.0), y, epsilon = 1e-12);
    // SO2 takes the short way across ±π.
    let p = SO2::from_angle(PI - 0.1);
    let q = SO2::from_angle(-PI + 0.1);
    assert_relative_eq!(p.interpolate(&q, 0.5), SO2::from_angle(PI), epsilon = 1e-14);
    assert_relative_eq!(
        SO2::from_angle(0.2).interpolate(&SO2::from_angle(0.6), 0.5),
        SO2::from_angle(0.4),
        epsilon = 1e-15
    );
}

#[test]
fn se2_mixed_examples() {
    // A quarter turn then a unit step forward ends at (0, 1) facing −x.
    let x = SE2::new(0.0, 0.0, PI / 2.0).compose(&SE2::new(1.0, 0.0, PI / 2.0));
    assert_relative_eq!(x, SE2::new(0.0, 1.0, PI), epsilon = 1e-15);
    assert_relative_eq!(
        x.inverse().act(&Vector2::new(0.0, 1.0)),
        Vector2::zeros(),
        epsilon = 1e-15
    );
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn prop_so2_axioms(a in so2(), b in so2(), c in so2()) {
        let r = testing::check_group_axioms(&[a, b, c], AXIOM_TOL);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_se2_axioms(a in se2(), b in se2(), c in se2()) {
        let r = testing::check_group_axioms(&[a, b, c], AXIOM_TOL);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_so2_jacobians(x in so2(), y in so2(), t in angle()) {
        let r = testing::check_jacobians(&x, &y, &Vector1::new(t), TOL);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_se2_jacobians(x in se2(), y in se2(), xi in se2_tangent()) {
        let r = testing::check_jacobians(&x, &y, &xi, TOL);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_act_jacobians(x in so2(), y in se2(), px in -10.0..10.0_f64, py in -10.0..10.0_f64) {
        let p = Vector2::new(px, py);
        let r = check_so2_act_jac(&x, &p).and_then(|()| check_se2_act_jac(&y, &p));
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_log_exp_and_exp_log(xi in se2_tangent()) {
        let mut inside = xi;
        inside[2] = inside[2].clamp(-PI + 1e-9, PI);
        let back = SE2::exp(&inside).log();
        prop_assert!((back - inside).norm() <= 1e-9 * inside.norm().max(1.0), "{back} vs {inside}");
        let x = SE2::exp(&xi);
        prop_assert!(relative_eq!(SE2::exp(&x.log()), x, epsilon = 1e-9));
    }

    #[test]
    fn prop_adjoint(x in se2(), xi in se2_tangent()) {
        let lhs = x.compose(&SE2::exp(&xi));
        let rhs = SE2::exp(&(x.adjoint() * xi)).compose(&x);
        prop_assert!(relative_eq!(lhs, rhs, epsilon = 1e-9));
    }

    #[test]
    fn prop_no_nan(x in wide(), y in wide(), th in wide(), px in wide(), py in wide()) {
        let xi = Vector3::new(x, y, th);
        let g = SE2::exp(&xi);
        let h = SE2::new(x, y, th);
        let p = Vector2::new(px, py);
        prop_assert!(all_finite(&g.log()) && all_finite(&h.log()));
        prop_assert!(all_finite(&SE2::right_jacobian(&xi)));
        prop_assert!(all_finite(&SE2::right_jacobian_inv(&xi)));
        prop_assert!(all_finite(&SE2::left_jacobian(&xi)));
        prop_assert!(all_finite(&SE2::left_jacobian_inv(&xi)));
        prop_assert!(all_finite(&h.adjoint()) && all_finite(&h.to_matrix()));
        let (q, jx, jp) = h.act_jac(&p);
        prop_assert!(all_finite(&q) && all_finite(&jx) && all_finite(&jp));
        prop_assert!(all_finite(&h.minus(&g)) && all_finite(&h.inverse().log()));
        let (_, j1, j2) = h.minus_jac(&g);
        prop_assert!(all_finite(&j1) && all_finite(&j2));
        let r = SO2::from_angle(th);
        prop_assert!(r.angle().is_finite() && r.log()[0].abs() <= PI);
        prop_assert!(all_finite(&r.act_jac(&p).1));
        prop_assert!(r.normalized().cos().is_finite());
    }

    #[test]
    fn prop_distance(a in so2(), b in so2(), x in se2(), y in se2()) {
        let d = a.distance(&b);
        prop_assert!((d - b.distance(&a)).abs() <= 1e-12);
        let wrapped = SO2::from_angle(b.angle() - a.angle()).angle().abs();
        prop_assert!((d - wrapped).abs() <= 1e-12, "{} vs {}", d, wrapped);
        prop_assert!(d <= PI);
        let dse = x.distance(&y);
        prop_assert!((dse - y.distance(&x)).abs() <= 1e-9 * dse.max(1.0));
        prop_assert!(x.distance(&x) <= 1e-12);
    }

    #[test]
    fn prop_serde_round_trip(x in se2()) {
        let s = serde_json::to_string(&x).unwrap();
        let back: SE2 = serde_json::from_str(&s).unwrap();
        prop_assert!(relative_eq!(back, x, epsilon = 1e-14));
        let r = x.rotation();
        let back: SO2 = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        prop_assert!(relative_eq!(back, r, epsilon = 1e-15));
    }

    #[test]
    fn prop_interpolation_is_geodesic(x in se2(), y in se2(), t in 0.0..1.0_f64) {
        // d(X, interp(t)) = t d(X, Y) along the one-parameter subgroup.
        let m = x.interpolate(&y, t);
        let d = x.distance(&y);
        prop_assert!((x.distance(&m) - t * d).abs() <= 1e-9 * d.max(1.0));
    }
}
