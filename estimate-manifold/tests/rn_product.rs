//! Properties of the vector groups `Rn` and of products (`SE2 × R²`): group axioms, Jacobians
//! against central differences, block-diagonal structure, serde, approx, interpolation.
#![allow(clippy::unwrap_used)]

use std::f64::consts::PI;

use approx::{assert_relative_eq, relative_eq};
use estimate_manifold::nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector4};
use estimate_manifold::{
    LieGroup, Manifold, Product, R2, R3, Rn, SE2, SE2xR2, SO3, SO3xR3, numerical, testing,
};
use proptest::prelude::*;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

const TOL: f64 = 1e-6;
const AXIOM_TOL: f64 = 1e-9;

const EDGE_ANGLES: [f64; 12] = [
    0.0,
    1e-12,
    -1e-12,
    1e-9,
    -1e-9,
    0.5,
    -0.5,
    2.0,
    PI - 1e-9,
    -PI + 1e-9,
    PI - 1e-6,
    PI,
];

fn r3_samples() -> Vec<R3> {
    let mut rng = SmallRng::seed_from_u64(11);
    let mut out = vec![
        R3::identity(),
        R3::new(Vector3::new(1e-12, -1e-9, 0.0)),
        R3::new(Vector3::new(1e3, -3.0, 2.5)),
    ];
    for _ in 0..20 {
        out.push(R3::new(Vector3::from_fn(|_, _| {
            rng.random_range(-10.0..10.0)
        })));
    }
    out
}

fn product_samples() -> Vec<SE2xR2> {
    let mut rng = SmallRng::seed_from_u64(12);
    let mut out = Vec::new();
    for (k, &th) in EDGE_ANGLES.iter().enumerate() {
        let s = f64::from(u8::try_from(k).unwrap());
        out.push(SE2xR2::new(
            SE2::new(s - 4.0, 1.0 - 0.5 * s, th),
            Rn::new(Vector2::new(0.3 * s, -s)),
        ));
    }
    for _ in 0..20 {
        out.push(SE2xR2::new(
            SE2::new(
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
                rng.random_range(-PI..PI),
            ),
            Rn::new(Vector2::new(
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
            )),
        ));
    }
    out
}

fn product_tangents() -> Vec<SVector<f64, 5>> {
    EDGE_ANGLES
        .iter()
        .map(|&th| SVector::<f64, 5>::new(1.0, -2.0, th, 0.5, -0.25))
        .collect()
}

fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -PI..=PI,
        1 => proptest::sample::select(EDGE_ANGLES.to_vec()),
    ]
}

fn coord() -> impl Strategy<Value = f64> {
    -10.0..10.0_f64
}

fn r3() -> impl Strategy<Value = R3> {
    (coord(), coord(), coord()).prop_map(|(a, b, c)| R3::new(Vector3::new(a, b, c)))
}

fn product() -> impl Strategy<Value = SE2xR2> {
    (coord(), coord(), angle(), coord(), coord())
        .prop_map(|(x, y, th, u, v)| SE2xR2::new(SE2::new(x, y, th), Rn::new(Vector2::new(u, v))))
}

fn product_tangent() -> impl Strategy<Value = SVector<f64, 5>> {
    (coord(), coord(), angle(), coord(), coord())
        .prop_map(|(x, y, th, u, v)| SVector::<f64, 5>::new(x, y, th, u, v))
}

/// The 5×5 matrix `m` is `diag(a, b)` with `a` 3×3 and `b` 2×2, off-diagonal blocks exactly 0.
fn is_block_diag(m: &SMatrix<f64, 5, 5>, a: &SMatrix<f64, 3, 3>, b: &SMatrix<f64, 2, 2>) -> bool {
    let top_right = m.fixed_view::<3, 2>(0, 3);
    let bottom_left = m.fixed_view::<2, 3>(3, 0);
    top_right.iter().all(|&v| v == 0.0)
        && bottom_left.iter().all(|&v| v == 0.0)
        && m.fixed_view::<3, 3>(0, 0) == *a
        && m.fixed_view::<2, 2>(3, 3) == *b
}

fn check_product_act_jac(x: &SE2xR2, p: &Vector2<f64>, q: &Vector2<f64>) -> Result<(), String> {
    let ((pa, pb), (ja, jb), (jpa, jpb)) = x.act_jac(&(*p, *q));
    let (wa, wb) = x.act(&(*p, *q));
    if pa != wa || pb != wb {
        return Err("act_jac value".into());
    }
    // The full 4×5 Jacobian of (a·p, b·q) with respect to the product, by central differences.
    let stack = |g: &SE2xR2| {
        let (u, v) = g.act(&(*p, *q));
        Vector4::new(u.x, u.y, v.x, v.y)
    };
    let n = numerical::jacobian_to_vector(stack, x, numerical::DEFAULT_STEP);
    let mut full = SMatrix::<f64, 4, 5>::zeros();
    full.fixed_view_mut::<2, 3>(0, 0).copy_from(&ja);
    full.fixed_view_mut::<2, 2>(2, 3).copy_from(&jb);
    let e = testing::relative_error(&full, &n);
    if e > TOL {
        return Err(format!(
            "product act_jac J_X at {x:?}: error {e:e}\n{full}\n{n}"
        ));
    }
    let stack_p = |r: &Rn<4>| {
        let (u, v) = x.act(&(Vector2::new(r.0[0], r.0[1]), Vector2::new(r.0[2], r.0[3])));
        Vector4::new(u.x, u.y, v.x, v.y)
    };
    let n_p = numerical::jacobian_to_vector(stack_p, &Rn(Vector4::new(p.x, p.y, q.x, q.y)), 1e-6);
    let mut full_p = SMatrix::<f64, 4, 4>::zeros();
    full_p.fixed_view_mut::<2, 2>(0, 0).copy_from(&jpa);
    full_p.fixed_view_mut::<2, 2>(2, 2).copy_from(&jpb);
    let e = testing::relative_error(&full_p, &n_p);
    if e > TOL {
        return Err(format!("product act_jac J_p at {x:?}: error {e:e}"));
    }
    Ok(())
}

// ---------------------------------------------------------------- Rn

#[test]
fn rn_axioms_and_jacobians_on_samples() {
    let s = r3_samples();
    testing::check_group_axioms(&s, AXIOM_TOL).unwrap();
    for (i, x) in s.iter().enumerate() {
        let y = &s[(i + 1) % s.len()];
        testing::check_jacobians(x, y, &y.vector(), TOL).unwrap();
    }
    let ones = [
        Rn::<1>::new(SVector::<f64, 1>::new(2.0)),
        Rn::<1>::identity(),
    ];
    testing::check_group_axioms(&ones, AXIOM_TOL).unwrap();
    let six = [
        Rn::<6>::identity(),
        Rn::<6>::new(SVector::<f64, 6>::from_fn(|i, _| {
            0.5 - f64::from(u8::try_from(i).unwrap())
        })),
    ];
    testing::check_group_axioms(&six, AXIOM_TOL).unwrap();
    testing::check_jacobians(&six[0], &six[1], &six[1].vector(), TOL).unwrap();
}

#[test]
fn rn_is_the_additive_group() {
    let a = R2::new(Vector2::new(1.0, 2.0));
    let b = R2::new(Vector2::new(-0.5, 4.0));
    assert_eq!(a.compose(&b).vector(), Vector2::new(0.5, 6.0));
    assert_eq!(a.inverse().vector(), Vector2::new(-1.0, -2.0));
    assert_eq!(
        R2::exp(&Vector2::new(3.0, 4.0)).vector(),
        Vector2::new(3.0, 4.0)
    );
    assert_eq!(a.log(), a.vector());
    assert_eq!(a.minus(&b), Vector2::new(1.5, -2.0));
    assert_eq!(
        a.plus(&Vector2::new(1.0, 1.0)).vector(),
        Vector2::new(2.0, 3.0)
    );
    assert_eq!(a.adjoint(), SMatrix::<f64, 2, 2>::identity());
    assert_eq!(R2::hat(&a.vector()), a.vector());
    assert_eq!(R2::vee(&a.to_matrix()), a.vector());
    assert_eq!(
        R2::right_jacobian(&a.vector()),
        SMatrix::<f64, 2, 2>::identity()
    );
    assert_eq!(
        R2::left_jacobian_inv(&a.vector()),
        SMatrix::<f64, 2, 2>::identity()
    );
    assert_eq!(a.act(&Vector2::new(1.0, 1.0)), Vector2::new(2.0, 3.0));
    let (_, jx, jp) = a.act_jac(&Vector2::new(1.0, 1.0));
    assert_eq!(jx, SMatrix::<f64, 2, 2>::identity());
    assert_eq!(jp, SMatrix::<f64, 2, 2>::identity());
    assert_eq!(a.distance(&b), (a.vector() - b.vector()).norm());
    assert_eq!(a.interpolate(&b, 0.5).vector(), Vector2::new(0.25, 3.0));
    assert_eq!(R3::default(), R3::identity());
    assert_eq!(a.normalized(), a);
    assert_eq!(<R3 as LieGroup<3>>::NAME, "Rn");
    assert_eq!(
        R3::new(Vector3::new(1.0, 2.5, -3.0)).to_string(),
        "Rn(1, 2.5, -3)"
    );
    assert_eq!(R2::from(Vector2::new(1.0, 2.0)), a);
}

#[test]
fn rn_act_jacobian_against_numerical() {
    for x in r3_samples() {
        let p = Vector3::new(0.5, -1.0, 2.0);
        let (_, jx, jp) = x.act_jac(&p);
        let n_x = numerical::jacobian_to_vector(|g: &R3| g.act(&p), &x, numerical::DEFAULT_STEP);
        let n_p = numerical::jacobian_to_vector(|q: &R3| x.act(&q.0), &Rn(p), 1e-6);
        assert!(testing::relative_error(&jx, &n_x) <= TOL);
        assert!(testing::relative_error(&jp, &n_p) <= TOL);
    }
}

#[test]
fn rn_serde_is_a_plain_array() {
    let a = R3::new(Vector3::new(1.0, -2.5, 3.0));
    let s = serde_json::to_string(&a).unwrap();
    assert_eq!(s, "[1.0,-2.5,3.0]");
    let back: R3 = serde_json::from_str(&s).unwrap();
    assert_eq!(back, a);
    assert!(serde_json::from_str::<R3>("[1.0,2.0]").is_err());
    assert!(serde_json::from_str::<R3>("[1.0,2.0,3.0,4.0]").is_err());
    assert!(serde_json::from_str::<R3>("[1.0,null,3.0]").is_err());
    assert!(serde_json::from_str::<R3>(r#"{"x":1}"#).is_err());
    use serde::Deserialize;
    use serde::de::value::{Error, SeqDeserializer};
    let d = SeqDeserializer::<_, Error>::new(vec![1.0, f64::NAN, 3.0].into_iter());
    let e = R3::deserialize(d).unwrap_err().to_string();
    assert!(e.contains("finite"), "{e}");
}

#[test]
fn rn_approx() {
    let a = R3::new(Vector3::new(1.0, 2.0, 3.0));
    let b = R3::new(Vector3::new(1.0 + 1e-12, 2.0, 3.0));
    assert_relative_eq!(a, b, epsilon = 1e-10);
    assert!(!relative_eq!(
        a,
        R3::new(Vector3::new(1.1, 2.0, 3.0)),
        epsilon = 1e-6
    ));
}

// ---------------------------------------------------------------- Product

#[test]
fn product_axioms_and_jacobians_on_edge_cases() {
    let s = product_samples();
    testing::check_group_axioms(&s, AXIOM_TOL).unwrap();
    let t = product_tangents();
    for (i, x) in s.iter().enumerate() {
        let y = &s[(i + 5) % s.len()];
        testing::check_jacobians(x, y, &t[i % t.len()], TOL).unwrap();
    }
}

#[test]
fn product_jacobians_are_block_diagonal() {
    let s = product_samples();
    for (i, x) in s.iter().enumerate() {
        let y = &s[(i + 3) % s.len()];
        let xi = product_tangents()[i % EDGE_ANGLES.len()];
        let (xa, xb) = (x.first(), x.second());
        let (ya, yb) = (y.first(), y.second());
        let xia = Vector3::new(xi[0], xi[1], xi[2]);
        let xib = Vector2::new(xi[3], xi[4]);
        assert!(is_block_diag(&x.adjoint(), &xa.adjoint(), &xb.adjoint()));
        assert!(is_block_diag(
            &SE2xR2::right_jacobian(&xi),
            &SE2::right_jacobian(&xia),
            &R2::right_jacobian(&xib)
        ));
        assert!(is_block_diag(
            &SE2xR2::right_jacobian_inv(&xi),
            &SE2::right_jacobian_inv(&xia),
            &R2::right_jacobian_inv(&xib)
        ));
        assert!(is_block_diag(
            &SE2xR2::left_jacobian(&xi),
            &SE2::left_jacobian(&xia),
            &R2::left_jacobian(&xib)
        ));
        let (_, j1, j2) = x.compose_jac(y);
        let (_, a1, a2) = xa.compose_jac(&ya);
        let (_, b1, b2) = xb.compose_jac(&yb);
        assert!(is_block_diag(&j1, &a1, &b1) && is_block_diag(&j2, &a2, &b2));
        let (_, j1, j2) = x.minus_jac(y);
        let (_, a1, a2) = xa.minus_jac(&ya);
        let (_, b1, b2) = xb.minus_jac(&yb);
        assert!(is_block_diag(&j1, &a1, &b1) && is_block_diag(&j2, &a2, &b2));
        let (_, j1, j2) = x.plus_jac(&xi);
        let (_, a1, a2) = xa.plus_jac(&xia);
        let (_, b1, b2) = xb.plus_jac(&xib);
        assert!(is_block_diag(&j1, &a1, &b1) && is_block_diag(&j2, &a2, &b2));
        // The components' maps, stacked.
        let l = x.log();
        assert_eq!(l.fixed_rows::<3>(0), xa.log());
        assert_eq!(l.fixed_rows::<2>(3), xb.log());
        let e = SE2xR2::exp(&xi);
        assert_eq!(e.a, SE2::exp(&xia));
        assert_eq!(e.b, R2::exp(&xib));
        let (ha, hb) = SE2xR2::hat(&xi);
        assert_eq!(SE2xR2::vee(&(ha, hb)), xi);
    }
}

#[test]
fn product_act_jacobian_on_edge_cases() {
    for x in product_samples() {
        check_product_act_jac(&x, &Vector2::new(1.0, -2.0), &Vector2::new(0.5, 3.0)).unwrap();
    }
}

#[test]
fn product_basics() {
    let x = SE2xR2::new(SE2::new(1.0, 2.0, 0.3), Rn::new(Vector2::new(4.0, 5.0)));
    assert_eq!(x.first(), SE2::new(1.0, 2.0, 0.3));
    assert_eq!(x.second().vector(), Vector2::new(4.0, 5.0));
    assert_eq!(SE2xR2::default(), SE2xR2::identity());
    assert_eq!(<SE2xR2 as LieGroup<5>>::NAME, "Product");
    assert_eq!(x.to_string(), "(SE2(x=1, y=2, θ=0.3) × Rn(4, 5))");
    let (m, v) = x.to_matrix();
    assert_eq!(m, x.a.to_matrix());
    assert_eq!(v, Vector2::new(4.0, 5.0));
    // A product of products.
    type Nested = Product<SE2xR2, R3, 5, 3, 8>;
    let n = Nested::new(x, R3::new(Vector3::new(1.0, 2.0, 3.0)));
    testing::check_group_axioms(&[n, Nested::identity(), n.inverse()], AXIOM_TOL).unwrap();
    testing::check_jacobians(&n, &n.inverse(), &SVector::<f64, 8>::from_element(0.3), TOL).unwrap();
}

#[test]
fn product_serde() {
    let x = SE2xR2::new(SE2::new(1.0, 2.0, 0.5), Rn::new(Vector2::new(4.0, -5.0)));
    let s = serde_json::to_string(&x).unwrap();
    assert_eq!(
        s,
        r#"{"first":{"x":1.0,"y":2.0,"theta":0.5},"second":[4.0,-5.0]}"#
    );
    let back: SE2xR2 = serde_json::from_str(&s).unwrap();
    assert_relative_eq!(back, x, epsilon = 1e-15);
    assert!(serde_json::from_str::<SE2xR2>(r#"{"first":{"x":1.0,"y":2.0,"theta":0.5}}"#).is_err());
    assert!(
        serde_json::from_str::<SE2xR2>(r#"{"first":{"x":1.0,"y":2.0},"second":[4.0,-5.0]}"#)
            .is_err()
    );
    assert!(
        serde_json::from_str::<SE2xR2>(
            r#"{"first":{"x":1.0,"y":2.0,"theta":0.5},"second":[4.0,null]}"#
        )
        .is_err()
    );
    assert!(
        serde_json::from_str::<SE2xR2>(
            r#"{"first":{"x":1.0,"y":2.0,"theta":0.5},"second":[4.0,-5.0],"third":1}"#
        )
        .is_err()
    );
}

#[test]
fn product_approx_and_interpolation() {
    let x = SE2xR2::new(
        SE2::new(1.0, 2.0, PI - 1e-12),
        Rn::new(Vector2::new(4.0, 5.0)),
    );
    let y = SE2xR2::new(
        SE2::new(1.0, 2.0, -PI + 1e-12),
        Rn::new(Vector2::new(4.0, 5.0 + 1e-13)),
    );
    assert_relative_eq!(x, y, epsilon = 1e-11);
    assert!(!relative_eq!(x, SE2xR2::identity(), epsilon = 1e-6));
    let a = SE2xR2::identity();
    let b = SE2xR2::new(SE2::new(0.0, 0.0, 1.0), Rn::new(Vector2::new(2.0, -2.0)));
    let m = a.interpolate(&b, 0.5);
    assert_relative_eq!(
        m,
        SE2xR2::new(SE2::new(0.0, 0.0, 0.5), Rn::new(Vector2::new(1.0, -1.0))),
        epsilon = 1e-15
    );
    assert_relative_eq!(a.interpolate(&b, 0.0), a, epsilon = 1e-15);
    assert_relative_eq!(a.interpolate(&b, 1.0), b, epsilon = 1e-15);
    let d = a.distance(&b);
    assert_relative_eq!(d, (1.0_f64 + 8.0).sqrt(), max_relative = 1e-15);
    assert_relative_eq!(d, b.distance(&a), max_relative = 1e-15);
}

#[test]
fn so3xr3_axioms_jacobians_and_blocks() {
    let mut rng = SmallRng::seed_from_u64(13);
    let mut s = vec![SO3xR3::identity()];
    for &th in &EDGE_ANGLES {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        s.push(SO3xR3::new(
            SO3::exp(&(axis * th)),
            Rn::new(Vector3::new(th, -1.0, 2.0)),
        ));
    }
    for _ in 0..20 {
        let phi = Vector3::from_fn(|_, _| rng.random_range(-1.5..1.5));
        let v = Vector3::from_fn(|_, _| rng.random_range(-10.0..10.0));
        s.push(SO3xR3::new(SO3::exp(&phi), Rn::new(v)));
    }
    testing::check_group_axioms(&s, AXIOM_TOL).unwrap();
    for (i, x) in s.iter().enumerate() {
        let y = &s[(i + 4) % s.len()];
        let xi = SVector::<f64, 6>::new(0.1, -0.2, 0.3, 1.0, 2.0, -3.0)
            * (0.5 + 0.1 * f64::from(u8::try_from(i % 10).unwrap()));
        testing::check_jacobians(x, y, &xi, TOL).unwrap();
        let a = x.first();
        let ad = x.adjoint();
        assert_eq!(ad.fixed_view::<3, 3>(0, 0), a.adjoint());
        assert_eq!(
            ad.fixed_view::<3, 3>(3, 3),
            SMatrix::<f64, 3, 3>::identity()
        );
        assert!(ad.fixed_view::<3, 3>(0, 3).iter().all(|&v| v == 0.0));
        assert!(ad.fixed_view::<3, 3>(3, 0).iter().all(|&v| v == 0.0));
    }
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn prop_rn_axioms_and_jacobians(a in r3(), b in r3(), c in r3()) {
        let r = testing::check_group_axioms(&[a, b, c], AXIOM_TOL)
            .and_then(|()| testing::check_jacobians(&a, &b, &c.vector(), TOL));
        prop_assert!(r.is_ok(), "{:?}", r);
        prop_assert!((a.distance(&b) - b.distance(&a)).abs() <= 1e-12);
    }

    #[test]
    fn prop_product_axioms(a in product(), b in product(), c in product()) {
        let r = testing::check_group_axioms(&[a, b, c], AXIOM_TOL);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_product_jacobians(x in product(), y in product(), xi in product_tangent()) {
        let r = testing::check_jacobians(&x, &y, &xi, TOL);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_product_act_jac(x in product(), px in coord(), py in coord(), qx in coord(), qy in coord()) {
        let r = check_product_act_jac(&x, &Vector2::new(px, py), &Vector2::new(qx, qy));
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn prop_product_log_exp(xi in product_tangent()) {
        let x = SE2xR2::exp(&xi);
        prop_assert!(relative_eq!(SE2xR2::exp(&x.log()), x, epsilon = 1e-9));
        let mut inside = xi;
        inside[2] = inside[2].clamp(-PI + 1e-9, PI);
        prop_assert!((SE2xR2::exp(&inside).log() - inside).norm() <= 1e-9 * inside.norm().max(1.0));
    }

    #[test]
    fn prop_product_serde(x in product()) {
        let back: SE2xR2 = serde_json::from_str(&serde_json::to_string(&x).unwrap()).unwrap();
        prop_assert!(relative_eq!(back, x, epsilon = 1e-14));
    }

    #[test]
    fn prop_product_distance(a in product(), b in product()) {
        let d = a.distance(&b);
        prop_assert!((d - b.distance(&a)).abs() <= 1e-9 * d.max(1.0));
        let split = a.a.distance(&b.a).hypot(a.b.distance(&b.b));
        prop_assert!((d - split).abs() <= 1e-12 * d.max(1.0));
    }
}
