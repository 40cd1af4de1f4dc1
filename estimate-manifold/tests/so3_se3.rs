//! Tests of SO(3) and SE(3): group axioms, Exp/Log, the adjoint, every analytic Jacobian against
//! central differences, numerical edge cases, serde, approx and interpolation.
#![allow(clippy::unwrap_used)]

use core::f64::consts::PI;

use approx::{AbsDiffEq, RelativeEq, assert_relative_eq};
use estimate_manifold::nalgebra::{
    Isometry3, Matrix3, Point3, Quaternion, SMatrix, SVector, Translation3, UnitQuaternion,
    Vector3, Vector6,
};
use estimate_manifold::{LieGroup, Manifold, ManifoldError, SE3, SO3, numerical, testing};
use proptest::prelude::*;

const TOL: f64 = 1e-6;
const H: f64 = numerical::DEFAULT_STEP;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// `‖J − J_num‖_F / max(1, ‖J_num‖_F)`.
fn rel<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    let e = (a - b).norm() / b.norm().max(1.0);
    if e.is_nan() { f64::INFINITY } else { e }
}

fn close<const R: usize, const C: usize>(
    what: &str,
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
) -> Result<(), String> {
    let e = rel(a, b);
    if e <= tol {
        Ok(())
    } else {
        Err(format!(
            "{what}: relative error {e:e} > {tol:e}\n got {a}\n want {b}"
        ))
    }
}

/// Central difference of a map from a vector space into a manifold, in the output's right chart.
fn num_jac_vec<Y: Manifold<DY>, const DX: usize, const DY: usize>(
    f: impl Fn(&SVector<f64, DX>) -> Y,
    x: &SVector<f64, DX>,
    h: f64,
) -> SMatrix<f64, DY, DX> {
    let y0 = f(x);
    let mut j = SMatrix::<f64, DY, DX>::zeros();
    for k in 0..DX {
        let mut d = SVector::<f64, DX>::zeros();
        d[k] = h;
        let fwd = f(&(x + d)).minus(&y0);
        let bwd = f(&(x - d)).minus(&y0);
        j.set_column(k, &((fwd - bwd) / (2.0 * h)));
    }
    j
}

/// Central difference of a map between vector spaces.
fn num_jac_vv<const DX: usize, const DY: usize>(
    f: impl Fn(&SVector<f64, DX>) -> SVector<f64, DY>,
    x: &SVector<f64, DX>,
    h: f64,
) -> SMatrix<f64, DY, DX> {
    let mut j = SMatrix::<f64, DY, DX>::zeros();
    for k in 0..DX {
        let mut d = SVector::<f64, DX>::zeros();
        d[k] = h;
        j.set_column(k, &((f(&(x + d)) - f(&(x - d))) / (2.0 * h)));
    }
    j
}

fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Every Jacobian the [`LieGroup`] trait provides, against central differences.
///
/// Preconditions (the callers' strategies ensure them): `Log x`, `Log(y⁻¹ x)` and the rotational
/// part of `ξ` are inside the injectivity radius with a margin, so no central difference
/// straddles the cut locus at angle `π`.
fn check_trait_jacobians<G: LieGroup<D>, const D: usize>(
    x: &G,
    y: &G,
    xi: &SVector<f64, D>,
) -> Result<(), String> {
    let eye = SMatrix::<f64, D, D>::identity();
    let zero = SVector::<f64, D>::zeros();

    let (_, ja, jb) = x.compose_jac(y);
    close("compose/X", &ja, &numerical::jacobian(|a: &G| a.compose(y), x, H), TOL)?;
    close("compose/Y", &jb, &numerical::jacobian(|b: &G| x.compose(b), y, H), TOL)?;

    let (_, ji) = x.inverse_jac();
    close("inverse", &ji, &numerical::jacobian(|a: &G| a.inverse(), x, H), TOL)?;

    let (_, je) = G::exp_jac(xi);
    close("exp", &je, &num_jac_vec(|v| G::exp(v), xi, H), TOL)?;

    let (_, jl) = x.log_jac();
    close("log", &jl, &numerical::jacobian_to_vector(|a: &G| a.log(), x, H), TOL)?;

    let (_, ja, jb) = x.between_jac(y);
    close("between/X", &ja, &numerical::jacobian(|a: &G| a.between(y), x, H), TOL)?;
    close("between/Y", &jb, &numerical::jacobian(|b: &G| x.between(b), y, H), TOL)?;

    let (_, ja, jb) = x.plus_jac(xi);
    close("plus/X", &ja, &numerical::jacobian(|a: &G| a.plus(xi), x, H), TOL)?;
    close("plus/xi", &jb, &num_jac_vec(|v| x.plus(v), xi, H), TOL)?;

    let (_, ja, jb) = x.minus_jac(y);
    close("minus/X", &ja, &numerical::jacobian_to_vector(|a: &G| a.minus(y), x, H), TOL)?;
    close("minus/Y", &jb, &numerical::jacobian_to_vector(|b: &G| x.minus(b), y, H), TOL)?;

    let jr = G::right_jacobian(xi);
    let jl = G::left_jacobian(xi);
    let jri = G::right_jacobian_inv(xi);
    let jli = G::left_jacobian_inv(xi);
    close("right_jacobian", &jr, &num_jac_vec(|v| G::exp(v), xi, H), TOL)?;
    let exp_inv = G::exp(xi).inverse();
    close(
        "left_jacobian",
        &jl,
        &num_jac_vv(|v| G::exp(v).compose(&exp_inv).log(), xi, H),
        TOL,
    )?;
    let e = G::exp(xi);
    close(
        "right_jacobian_inv",
        &jri,
        &num_jac_vv(|d| e.compose(&G::exp(d)).log(), &zero, H),
        TOL,
    )?;
    close(
        "left_jacobian_inv",
        &jli,
        &num_jac_vv(|d| G::exp(d).compose(&e).log(), &zero, H),
        TOL,
    )?;
    close("J_r J_r⁻¹", &(jr * jri), &eye, 1e-9)?;
    close("J_l J_l⁻¹", &(jl * jli), &eye, 1e-9)?;
    close("J_l = Ad(Exp ξ) J_r", &jl, &(e.adjoint() * jr), 1e-9)?;
    Ok(())
}

fn check_act_jacobians_so3(x: &SO3, p: &Vector3<f64>) -> Result<(), String> {
    let (out, jx, jp) = x.act_jac(p);
    close("act value", &out, &x.act(p), 1e-14)?;
    close("act/X", &jx, &numerical::jacobian_to_vector(|a: &SO3| a.act(p), x, H), TOL)?;
    close("act/p", &jp, &num_jac_vv(|q| x.act(q), p, H), TOL)
}

fn check_act_jacobians_se3(x: &SE3, p: &Vector3<f64>) -> Result<(), String> {
    let (out, jx, jp) = x.act_jac(p);
    close("act value", &out, &x.act(p), 1e-14)?;
    close("act/X", &jx, &numerical::jacobian_to_vector(|a: &SE3| a.act(p), x, H), TOL)?;
    close("act/p", &jp, &num_jac_vv(|q| x.act(q), p, H), TOL)
}

/// Group axioms on a triple, and Exp/Log/adjoint identities.
fn check_axioms<G: LieGroup<D>, const D: usize>(
    x: &G,
    y: &G,
    z: &G,
    xi: &SVector<f64, D>,
) -> Result<(), String> {
    let e = G::identity();
    let d = |a: &G, b: &G| a.minus(b).norm();
    let chk = |what: &str, v: f64, tol: f64| {
        if v <= tol {
            Ok(())
        } else {
            Err(format!("{what}: {v:e} > {tol:e} (x = {x:?}, y = {y:?}, z = {z:?})"))
        }
    };
    chk("associativity", d(&x.compose(y).compose(z), &x.compose(&y.compose(z))), 1e-10)?;
    chk("left identity", d(&e.compose(x), x), 1e-12)?;
    chk("right identity", d(&x.compose(&e), x), 1e-12)?;
    chk("right inverse", x.compose(&x.inverse()).log().norm(), 1e-10)?;
    chk("left inverse", x.inverse().compose(x).log().norm(), 1e-10)?;
    chk("inverse of inverse", d(&x.inverse().inverse(), x), 1e-12)?;
    chk("Exp(Log X) = X", d(&G::exp(&x.log()), x), 1e-10)?;
    chk("X ⊕ (Y ⊖ X) = Y", d(&x.plus(&y.minus(x)), y), 1e-9)?;
    chk("vee(hat ξ) = ξ", (G::vee(&G::hat(xi)) - xi).norm(), 0.0)?;
    // Ad(X) ξ = Log(X Exp(ξ) X⁻¹) (ξ's rotation inside the injectivity radius).
    let lhs = x.adjoint() * xi;
    let rhs = x.compose(&G::exp(xi)).compose(&x.inverse()).log();
    chk("Ad(X) ξ = Log(X Exp ξ X⁻¹)", (lhs - rhs).norm() / rhs.norm().max(1.0), 1e-9)?;
    chk(
        "Ad(XY) = Ad(X)Ad(Y)",
        rel(&x.compose(y).adjoint(), &(x.adjoint() * y.adjoint())),
        1e-10,
    )?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Strategies
// ---------------------------------------------------------------------------------------------

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    prop::array::uniform3(-r..r).prop_map(Vector3::from)
}

/// A rotation vector with angle in `[0, max_angle]` and a uniformly spread axis.
fn rotvec(max_angle: f64) -> impl Strategy<Value = Vector3<f64>> {
    (
        prop::array::uniform3(-1.0..1.0f64).prop_filter("axis", |a| {
            Vector3::from(*a).norm() > 1e-3
        }),
        0.0..max_angle,
    )
        .prop_map(|(a, t)| Vector3::from(a).normalize() * t)
}

/// Any unit quaternion (includes angles arbitrarily close to π and both signs).
fn any_unit_quaternion() -> impl Strategy<Value = UnitQuaternion<f64>> {
    prop::array::uniform4(-1.0..1.0f64)
        .prop_filter("non-zero", |a| a.iter().map(|v| v * v).sum::<f64>() > 1e-4)
        .prop_map(|a| UnitQuaternion::from_quaternion(Quaternion::new(a[0], a[1], a[2], a[3])))
}

fn so3_within(max_angle: f64) -> impl Strategy<Value = SO3> {
    rotvec(max_angle).prop_map(|v| SO3::exp(&v))
}

fn any_so3() -> impl Strategy<Value = SO3> {
    any_unit_quaternion().prop_map(SO3::from_quaternion)
}

fn se3_within(max_angle: f64) -> impl Strategy<Value = SE3> {
    (so3_within(max_angle), vec3(5.0)).prop_map(|(r, t)| SE3::from_parts(r, t))
}

fn any_se3() -> impl Strategy<Value = SE3> {
    (any_so3(), vec3(5.0)).prop_map(|(r, t)| SE3::from_parts(r, t))
}

fn tangent6(max_angle: f64) -> impl Strategy<Value = Vector6<f64>> {
    (vec3(3.0), rotvec(max_angle)).prop_map(|(r, p)| Vector6::new(r.x, r.y, r.z, p.x, p.y, p.z))
}

/// Rotations at most this far from π in the Jacobian properties (see `check_trait_jacobians`).
const MAX_ANGLE: f64 = 3.0;

// ---------------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn so3_axioms(x in any_so3(), y in any_so3(), z in any_so3(), xi in rotvec(MAX_ANGLE)) {
        let r = check_axioms(&x, &y, &z, &xi);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn se3_axioms(x in any_se3(), y in any_se3(), z in any_se3(), xi in tangent6(MAX_ANGLE)) {
        let r = check_axioms(&x, &y, &z, &xi);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn so3_log_exp_inside_radius(v in rotvec(PI - 1e-6)) {
        let back = SO3::exp(&v).log();
        prop_assert!((back - v).norm() <= 1e-9 * v.norm().max(1.0), "{v} -> {back}");
    }

    #[test]
    fn se3_log_exp_inside_radius(v in tangent6(PI - 1e-6)) {
        let back = SE3::exp(&v).log();
        prop_assert!((back - v).norm() <= 1e-8 * v.norm().max(1.0), "{v} -> {back}");
    }

    #[test]
    fn so3_jacobians(x in so3_within(MAX_ANGLE), y in so3_within(MAX_ANGLE),
                     xi in rotvec(MAX_ANGLE), p in vec3(5.0)) {
        prop_assume!(y.between(&x).angle() < MAX_ANGLE);
        let r = check_trait_jacobians(&x, &y, &xi).and_then(|()| check_act_jacobians_so3(&x, &p));
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn se3_jacobians(x in se3_within(MAX_ANGLE), y in se3_within(MAX_ANGLE),
                     xi in tangent6(MAX_ANGLE), p in vec3(5.0)) {
        prop_assume!(y.rotation().between(&x.rotation()).angle() < MAX_ANGLE);
        let r = check_trait_jacobians(&x, &y, &xi).and_then(|()| check_act_jacobians_se3(&x, &p));
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn so3_small_angle_jacobians(x in so3_within(1e-3), xi in rotvec(1e-3)) {
        // Exercises the Taylor branches (angles below 1e-2).
        let y = SO3::exp(&Vector3::new(1e-4, -2e-4, 3e-5));
        let r = check_trait_jacobians(&x, &y, &xi);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn se3_small_angle_jacobians(x in se3_within(0.04), xi in tangent6(0.04)) {
        // Exercises the Taylor branch of the Q block (angles below 0.05).
        let y = SE3::exp(&Vector6::new(0.2, 0.1, -0.3, 1e-4, -2e-4, 3e-5));
        let r = check_trait_jacobians(&x, &y, &xi);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn harness_so3(x in so3_within(MAX_ANGLE), y in so3_within(MAX_ANGLE), z in any_so3(),
                   xi in rotvec(MAX_ANGLE)) {
        prop_assume!(y.between(&x).angle() < MAX_ANGLE);
        let r = testing::check_group_axioms(&[x, y, z], 1e-9);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
        let r = testing::check_jacobians(&x, &y, &xi, TOL);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn harness_se3(x in se3_within(MAX_ANGLE), y in se3_within(MAX_ANGLE), z in any_se3(),
                   xi in tangent6(MAX_ANGLE)) {
        prop_assume!(y.rotation().between(&x.rotation()).angle() < MAX_ANGLE);
        let r = testing::check_group_axioms(&[x, y, z], 1e-9);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
        let r = testing::check_jacobians(&x, &y, &xi, TOL);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn so3_no_nan_for_any_unit_quaternion(q in any_unit_quaternion(), flip in any::<bool>()) {
        let q = if flip { UnitQuaternion::new_unchecked(-q.into_inner()) } else { q };
        let r = SO3::from_quaternion(q);
        let v = r.log();
        prop_assert!(all_finite(&v) && v.norm() <= PI + 1e-12, "{v}");
        prop_assert!(all_finite(&SO3::right_jacobian_inv(&v)));
        prop_assert!(all_finite(&SO3::right_jacobian(&v)));
        prop_assert!(SO3::exp(&v).minus(&r).norm() < 1e-9);
        prop_assert!((r.angle() - v.norm()).abs() < 1e-12);
    }

    #[test]
    fn se3_no_nan(x in any_se3()) {
        let v = x.log();
        prop_assert!(all_finite(&v));
        prop_assert!(all_finite(&SE3::right_jacobian_inv(&v)));
        prop_assert!(SE3::exp(&v).minus(&x).norm() < 1e-8);
    }

    #[test]
    fn so3_slerp_matches_nalgebra(a in any_so3(), b in any_so3(), t in 0.0..1.0f64) {
        prop_assume!(a.between(&b).angle() < PI - 0.1);
        let ours = a.interpolate(&b, t);
        let theirs = SO3::from_quaternion(a.quaternion().slerp(&b.quaternion(), t));
        prop_assert!(ours.abs_diff_eq(&theirs, 1e-9), "{ours} vs {theirs}");
    }

    #[test]
    fn se3_interpolation_on_geodesic(a in any_se3(), b in any_se3(), t in 0.0..1.0f64) {
        prop_assume!(a.rotation().between(&b.rotation()).angle() < PI - 0.1);
        let m = a.interpolate(&b, t);
        let want = a.between(&b).log() * t;
        prop_assert!((a.between(&m).log() - want).norm() < 1e-9 * want.norm().max(1.0));
        prop_assert!(a.interpolate(&b, 0.0).abs_diff_eq(&a, 1e-12));
        prop_assert!(a.interpolate(&b, 1.0).abs_diff_eq(&b, 1e-9));
    }

    #[test]
    fn se3_matches_nalgebra_isometry(a in any_se3(), b in any_se3(), p in vec3(5.0)) {
        let (ia, ib) = (a.to_isometry(), b.to_isometry());
        let c = SE3::from_isometry(&(ia * ib));
        prop_assert!(c.abs_diff_eq(&a.compose(&b), 1e-12));
        let q = ia * Point3::from(p);
        prop_assert!((q.coords - a.act(&p)).norm() < 1e-12);
        prop_assert!(SE3::from_isometry(&ia.inverse()).abs_diff_eq(&a.inverse(), 1e-12));
        let m = a.to_matrix();
        let ph = m * p.push(1.0);
        prop_assert!((ph.xyz() - a.act(&p)).norm() < 1e-12);
    }

    #[test]
    fn so3_serde_round_trip(r in any_so3()) {
        let s = serde_json::to_string(&r).unwrap();
        let back: SO3 = serde_json::from_str(&s).unwrap();
        // serde_json's default float parser may be off by one ulp (no `float_roundtrip`).
        prop_assert!((back.quaternion().coords - r.quaternion().coords).amax() <= 4.0 * f64::EPSILON);
    }

    #[test]
    fn se3_serde_round_trip(x in any_se3()) {
        let s = serde_json::to_string(&x).unwrap();
        let back: SE3 = serde_json::from_str(&s).unwrap();
        prop_assert!(back.abs_diff_eq(&x, 1e-14), "{back} vs {x}");
    }

    #[test]
    fn so3_matrix_round_trip(r in any_so3()) {
        let m = r.matrix();
        let back = SO3::try_from_matrix(&m).unwrap();
        prop_assert!(back.abs_diff_eq(&r, 1e-12));
        prop_assert!(SO3::from_matrix_unchecked(&m).abs_diff_eq(&r, 1e-12));
        prop_assert!((r.to_matrix() - SO3::exp(&r.log()).matrix()).norm() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------------
// Deterministic edge cases
// ---------------------------------------------------------------------------------------------

fn axis() -> Vector3<f64> {
    Vector3::new(1.0, 2.0, -3.0).normalize()
}

const EDGE_ANGLES: [f64; 8] = [0.0, 1e-12, 1e-9, 1e-6, 0.5, 2.0, PI - 1e-9, PI];

#[test]
fn so3_edge_cases_exp_log() {
    for &theta in &EDGE_ANGLES {
        let v = axis() * theta;
        let r = SO3::exp(&v);
        let back = r.log();
        assert!(all_finite(&back), "θ = {theta}");
        if theta < PI {
            assert!((back - v).norm() <= 1e-15_f64.max(1e-12 * theta), "θ = {theta}: {back}");
        } else {
            // Exactly π: either of the two equivalent tangents.
            assert!(
                (back - v).norm() < 1e-12 || (back + v).norm() < 1e-12,
                "θ = π: {back}"
            );
        }
        assert!((r.angle() - theta).abs() < 1e-15_f64.max(1e-12 * theta));
        assert!(SO3::exp(&back).abs_diff_eq(&r, 1e-14));
        // J_r and J_r⁻¹ closed forms (Taylor near 0, the cot(θ/2) form near π) are inverse.
        let jr = SO3::right_jacobian(&v);
        let jri = SO3::right_jacobian_inv(&v);
        assert!(all_finite(&jr) && all_finite(&jri));
        close("J_r J_r⁻¹", &(jr * jri), &Matrix3::identity(), 1e-12).unwrap();
        close("J_l J_l⁻¹", &(SO3::left_jacobian(&v) * SO3::left_jacobian_inv(&v)), &Matrix3::identity(), 1e-12).unwrap();
        // Exp is smooth everywhere, so its Jacobian is checked directly at every angle.
        close("J_r", &jr, &num_jac_vec(|u| SO3::exp(u), &v, H), TOL).unwrap();
    }
}

#[test]
fn so3_edge_cases_jacobians() {
    let y = SO3::from_rpy(0.3, -0.2, 0.1);
    for &theta in &EDGE_ANGLES {
        let x = SO3::exp(&(axis() * theta));
        let xi = axis() * theta;
        if theta <= 2.0 {
            check_trait_jacobians(&x, &y, &xi).unwrap();
        } else {
            // Near and at π a central difference of Log straddles the cut locus (X ⊕ hδ may have
            // an angle > π, whose Log jumps to the antipodal tangent), so Log's and ⊖'s
            // Jacobians are checked on the identity side instead: J_r⁻¹(Log X) must invert the
            // numerically verified J_r(Log X) of Exp, which is smooth there. Everything not
            // involving Log at X is still checked by central differences.
            let v = x.log();
            let jnum = num_jac_vec(|u| SO3::exp(u), &v, H);
            let (_, jl) = x.log_jac();
            close("log_jac ≈ (J_r num)⁻¹", &(jl * jnum), &Matrix3::identity(), TOL).unwrap();
            let (_, ja, jb) = x.compose_jac(&y);
            close("compose/X", &ja, &numerical::jacobian(|a: &SO3| a.compose(&y), &x, H), TOL).unwrap();
            close("compose/Y", &jb, &numerical::jacobian(|b: &SO3| x.compose(b), &y, H), TOL).unwrap();
            let (_, ji) = x.inverse_jac();
            close("inverse", &ji, &numerical::jacobian(|a: &SO3| a.inverse(), &x, H), TOL).unwrap();
            let (_, ja, jb) = x.plus_jac(&xi);
            close("plus/X", &ja, &numerical::jacobian(|a: &SO3| a.plus(&xi), &x, H), TOL).unwrap();
            close("plus/xi", &jb, &num_jac_vec(|u| x.plus(u), &xi, H), TOL).unwrap();
            let (_, jm_a, _) = x.minus_jac(&SO3::identity());
            close("minus/X ≈ (J_r num)⁻¹", &(jm_a * jnum), &Matrix3::identity(), TOL).unwrap();
        }
        check_act_jacobians_so3(&x, &Vector3::new(0.3, -1.0, 2.0)).unwrap();
    }
}

#[test]
fn se3_edge_cases() {
    let rho = Vector3::new(0.3, -0.2, 0.5);
    let y = SE3::from_parts(SO3::from_rpy(0.3, -0.2, 0.1), Vector3::new(1.0, 2.0, -1.0));
    for &theta in &EDGE_ANGLES {
        let phi = axis() * theta;
        let xi = Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z);
        let x = SE3::exp(&xi);
        let back = x.log();
        assert!(all_finite(&back), "θ = {theta}");
        if theta < PI {
            assert!((back - xi).norm() <= 1e-7 * xi.norm(), "θ = {theta}: {back}");
        }
        assert!(SE3::exp(&back).abs_diff_eq(&x, 1e-9), "θ = {theta}");
        let jr = SE3::right_jacobian(&xi);
        let jri = SE3::right_jacobian_inv(&xi);
        assert!(all_finite(&jr) && all_finite(&jri));
        let eye = SMatrix::<f64, 6, 6>::identity();
        close("J_r J_r⁻¹", &(jr * jri), &eye, 1e-10).unwrap();
        close("J_r", &jr, &num_jac_vec(|u| SE3::exp(u), &xi, H), TOL).unwrap();
        close(
            "J_l",
            &SE3::left_jacobian(&xi),
            &num_jac_vv(|u| SE3::exp(u).compose(&x.inverse()).log(), &xi, H),
            TOL,
        )
        .unwrap();
        if theta <= 2.0 {
            check_trait_jacobians(&x, &y, &xi).unwrap();
        } else {
            // See so3_edge_cases_jacobians: Log near π is checked against the inverse of the
            // numerical Jacobian of Exp.
            let jnum = num_jac_vec(|u| SE3::exp(u), &x.log(), H);
            let (_, jl) = x.log_jac();
            close("log_jac ≈ (J_r num)⁻¹", &(jl * jnum), &eye, TOL).unwrap();
        }
        check_act_jacobians_se3(&x, &Vector3::new(0.3, -1.0, 2.0)).unwrap();
    }
}

#[test]
fn so3_special_quaternions_have_no_nan() {
    let s = core::f64::consts::FRAC_1_SQRT_2;
    let cases = [
        (1.0, 0.0, 0.0, 0.0),
        (-1.0, 0.0, 0.0, 0.0),
        (0.0, 1.0, 0.0, 0.0),
        (0.0, 0.0, 1.0, 0.0),
        (0.0, 0.0, 0.0, 1.0),
        (-0.0, 0.6, 0.0, -0.8),
        (0.0, 0.6, 0.8, 0.0),
        (s, s, 0.0, 0.0),
        (-s, 0.0, s, 0.0),
        (1e-300, 0.0, 0.0, 1.0),
        (-1e-300, 0.0, 1.0, 0.0),
        (1.0, 1e-300, 0.0, 0.0),
        (-1.0, 0.0, 1e-160, 0.0),
    ];
    for (w, x, y, z) in cases {
        let r = SO3::from_quaternion_wxyz(w, x, y, z).unwrap();
        let v = r.log();
        assert!(all_finite(&v), "{w} {x} {y} {z}: {v}");
        assert!(v.norm() <= PI + 1e-15);
        assert!(SO3::exp(&v).abs_diff_eq(&r, 1e-14), "{r} vs {}", SO3::exp(&v));
        assert!(all_finite(&SO3::right_jacobian_inv(&v)));
        assert!(all_finite(&SO3::right_jacobian(&v)));
        let x_se3 = SE3::from_parts(r, Vector3::new(1.0, -2.0, 3.0));
        assert!(all_finite(&x_se3.log()));
        assert!(SE3::exp(&x_se3.log()).abs_diff_eq(&x_se3, 1e-12));
    }
    // w = 0 exactly is a half-turn: angle π, Log of norm π along the vector part.
    let half_turn = SO3::from_quaternion_wxyz(0.0, 0.0, 0.6, 0.8).unwrap();
    assert_relative_eq!(half_turn.log(), Vector3::new(0.0, 0.6, 0.8) * PI, epsilon = 1e-15);
    // w < 0 maps to the shorter rotation: −q and q have the same Log.
    let q = SO3::from_quaternion_wxyz_normalize(-0.9, 0.1, 0.2, 0.3).unwrap();
    let mq = SO3::from_quaternion_wxyz_normalize(0.9, -0.1, -0.2, -0.3).unwrap();
    assert_relative_eq!(q.log(), mq.log(), epsilon = 1e-15);
    assert!(q.log().norm() < PI / 2.0);
    // A slightly non-unit stored quaternion still gives finite results.
    let sloppy = SO3::from_quaternion(UnitQuaternion::new_unchecked(Quaternion::new(
        1.0 + 1e-7,
        0.0,
        0.0,
        0.0,
    )));
    assert!(all_finite(&sloppy.log()));
}

#[test]
fn normalisation_drift_after_a_million_compositions() {
    let step_vec = Vector3::new(1.3e-6, -0.7e-6, 2.1e-6);
    let step = SO3::exp(&step_vec);
    let n = 1_000_000;
    let mut acc = SO3::identity();
    let mut acc_se3 = SE3::identity();
    let step_se3 = SE3::exp(&Vector6::new(1e-6, 0.0, 0.0, 1.3e-6, -0.7e-6, 2.1e-6));
    for _ in 0..n {
        acc = acc.compose(&step);
        acc_se3 = acc_se3.compose(&step_se3);
    }
    let drift = (acc.quaternion().into_inner().norm() - 1.0).abs();
    let fixed = acc.normalized();
    let fixed_drift = (fixed.quaternion().into_inner().norm() - 1.0).abs();
    assert!(fixed_drift <= 4.0 * f64::EPSILON, "after normalized(): {fixed_drift:e}");
    assert!(fixed_drift <= drift.max(4.0 * f64::EPSILON));
    // All steps commute (same axis), so the product is Exp(n · step).
    let want = SO3::exp(&(step_vec * f64::from(n)));
    assert!(fixed.distance(&want) < 1e-8, "{}", fixed.distance(&want));
    assert!(all_finite(&acc.log()));
    let se3_drift = (acc_se3.normalized().rotation().quaternion().into_inner().norm() - 1.0).abs();
    assert!(se3_drift <= 4.0 * f64::EPSILON);
    println!("quaternion norm drift after {n} compositions: {drift:e}; after normalized(): {fixed_drift:e}");
}

// ---------------------------------------------------------------------------------------------
// Constructors
// ---------------------------------------------------------------------------------------------

#[test]
fn so3_constructors() {
    // wxyz: checked, then normalised exactly.
    let r = SO3::from_quaternion_wxyz(1.0 + 5e-7, 0.0, 0.0, 0.0).unwrap();
    assert_eq!(r.quaternion().into_inner().norm(), 1.0);
    assert!(matches!(
        SO3::from_quaternion_wxyz(1.1, 0.0, 0.0, 0.0),
        Err(ManifoldError::NotUnitQuaternion { .. })
    ));
    assert!(matches!(
        SO3::from_quaternion_wxyz(f64::NAN, 0.0, 0.0, 0.0),
        Err(ManifoldError::NonFinite { .. })
    ));
    assert!(matches!(
        SO3::from_quaternion_wxyz(1.0, f64::INFINITY, 0.0, 0.0),
        Err(ManifoldError::NonFinite { .. })
    ));
    let n = SO3::from_quaternion_wxyz_normalize(2.0, 0.0, 0.0, 2.0).unwrap();
    assert_relative_eq!(n.log(), Vector3::new(0.0, 0.0, PI / 2.0), epsilon = 1e-15);
    assert!(SO3::from_quaternion_wxyz_normalize(0.0, 0.0, 0.0, 0.0).is_err());
    assert!(SO3::from_quaternion_wxyz_normalize(f64::NAN, 0.0, 0.0, 1.0).is_err());

    // Matrices.
    let r = SO3::from_rpy(0.1, -0.4, 2.0);
    assert!(SO3::try_from_matrix(&r.matrix()).unwrap().abs_diff_eq(&r, 1e-14));
    assert!(matches!(
        SO3::try_from_matrix(&(-Matrix3::identity())),
        Err(ManifoldError::NotRotation { .. })
    ));
    assert!(matches!(
        SO3::try_from_matrix(&(Matrix3::identity() * 1.001)),
        Err(ManifoldError::NotRotation { .. })
    ));
    let mut bad = Matrix3::identity();
    bad[(0, 1)] = f64::NAN;
    assert!(matches!(SO3::try_from_matrix(&bad), Err(ManifoldError::NonFinite { .. })));
    assert!(SO3::try_from_matrix(&(Matrix3::identity() * (1.0 + 1e-8))).is_ok());

    // Axis-angle and roll-pitch-yaw.
    let a = SO3::from_axis_angle(&Vector3::new(0.0, 0.0, 2.0), 0.7);
    assert_relative_eq!(a.log(), Vector3::new(0.0, 0.0, 0.7), epsilon = 1e-15);
    assert_eq!(SO3::from_axis_angle(&Vector3::zeros(), 1.0), SO3::identity());
    let (roll, pitch, yaw) = (0.3, -0.5, 1.2);
    let rpy = SO3::from_rpy(roll, pitch, yaw);
    let want = SO3::exp(&(Vector3::z() * yaw))
        .compose(&SO3::exp(&(Vector3::y() * pitch)))
        .compose(&SO3::exp(&(Vector3::x() * roll)));
    assert!(rpy.abs_diff_eq(&want, 1e-14));
    assert!(rpy.abs_diff_eq(
        &SO3::from_quaternion(UnitQuaternion::from_euler_angles(roll, pitch, yaw)),
        1e-15
    ));

    // Default, hat/vee, matrices agree with nalgebra.
    assert_eq!(SO3::default(), SO3::identity());
    assert_eq!(SE3::default(), SE3::identity());
    let v = Vector3::new(0.1, 0.2, 0.3);
    assert_eq!(SO3::hat(&v) * Vector3::new(1.0, -1.0, 2.0), v.cross(&Vector3::new(1.0, -1.0, 2.0)));
    assert_relative_eq!(
        SO3::exp(&v).matrix(),
        UnitQuaternion::from_scaled_axis(v).to_rotation_matrix().into_inner(),
        epsilon = 1e-15
    );
    assert_relative_eq!(
        UnitQuaternion::from_scaled_axis(v).scaled_axis(),
        SO3::exp(&v).log(),
        epsilon = 1e-15
    );
    assert_eq!(SO3::NAME, "SO3");
    assert_eq!(SE3::NAME, "SE3");
}

#[test]
fn se3_constructors_and_matrix_forms() {
    let r = SO3::from_rpy(0.2, 0.1, -0.3);
    let t = Vector3::new(1.0, 2.0, 3.0);
    let x = SE3::from_parts(r, t);
    assert_eq!(x.rotation(), r);
    assert_eq!(x.translation(), t);
    let iso = Isometry3::from_parts(Translation3::from(t), r.quaternion());
    assert_eq!(SE3::from_isometry(&iso), x);
    assert_eq!(x.to_isometry(), iso);
    let m = x.to_matrix();
    assert_relative_eq!(m, iso.to_homogeneous(), epsilon = 1e-15);
    // hat/vee in (ρ, φ) order, and the matrix exponential of hat(ξ) agrees with Exp.
    let xi = Vector6::new(0.1, -0.2, 0.3, 0.4, -0.5, 0.6);
    let h = SE3::hat(&xi);
    assert_eq!(SE3::vee(&h), xi);
    assert_eq!(h[(0, 3)], 0.1);
    assert_eq!(h[(2, 1)], 0.4);
    let mut series = estimate_manifold::nalgebra::Matrix4::identity();
    let mut term = estimate_manifold::nalgebra::Matrix4::identity();
    for k in 1..30 {
        term = term * h / f64::from(k);
        series += term;
    }
    assert_relative_eq!(SE3::exp(&xi).to_matrix(), series, epsilon = 1e-13);
    // The same for SO3.
    let w = Vector3::new(0.4, -0.5, 0.6);
    let hw = SO3::hat(&w);
    let mut series = Matrix3::identity();
    let mut term = Matrix3::identity();
    for k in 1..30 {
        term = term * hw / f64::from(k);
        series += term;
    }
    assert_relative_eq!(SO3::exp(&w).matrix(), series, epsilon = 1e-14);
}

// ---------------------------------------------------------------------------------------------
// serde, approx, Display
// ---------------------------------------------------------------------------------------------

#[test]
fn serde_formats_and_rejections() {
    let r = SO3::from_quaternion_wxyz(0.0, 0.6, 0.0, 0.8).unwrap();
    let v: serde_json::Value = serde_json::to_value(r).unwrap();
    assert_eq!(v, serde_json::json!({ "w": 0.0, "x": 0.6, "y": 0.0, "z": 0.8 }));

    let x = SE3::from_parts(SO3::identity(), Vector3::new(1.0, 2.0, 3.0));
    let v: serde_json::Value = serde_json::to_value(x).unwrap();
    assert_eq!(
        v,
        serde_json::json!({
            "translation": [1.0, 2.0, 3.0],
            "rotation": { "w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0 }
        })
    );
    let parsed: SE3 = serde_json::from_str(
        r#"{ "translation": [1, 2, 3], "rotation": { "w": 1, "x": 0, "y": 0, "z": 0 } }"#,
    )
    .unwrap();
    assert_eq!(parsed, x);

    // Non-unit quaternions, unknown and missing fields, out-of-range numbers.
    let e = serde_json::from_str::<SO3>(r#"{ "w": 2, "x": 0, "y": 0, "z": 0 }"#).unwrap_err();
    assert!(e.to_string().contains("norm"), "{e}");
    assert!(serde_json::from_str::<SO3>(r#"{ "w": 1, "x": 0, "y": 0 }"#).is_err());
    assert!(serde_json::from_str::<SO3>(r#"{ "w": 1, "x": 0, "y": 0, "z": 0, "q": 1 }"#).is_err());
    assert!(serde_json::from_str::<SO3>(r#"{ "w": 1e400, "x": 0, "y": 0, "z": 0 }"#).is_err());
    assert!(
        serde_json::from_str::<SE3>(
            r#"{ "translation": [1, 2, 3], "rotation": { "w": 0.5, "x": 0, "y": 0, "z": 0 } }"#
        )
        .is_err()
    );
    assert!(
        serde_json::from_str::<SE3>(
            r#"{ "translation": [1, 2], "rotation": { "w": 1, "x": 0, "y": 0, "z": 0 } }"#
        )
        .is_err()
    );

    // Non-finite values (which JSON cannot carry) through a map deserialiser.
    use serde::Deserialize;
    use serde::de::IntoDeserializer;
    use std::collections::BTreeMap;
    let map: BTreeMap<&str, f64> = [("w", f64::NAN), ("x", 0.0), ("y", 0.0), ("z", 0.0)].into();
    let res = SO3::deserialize(
        IntoDeserializer::<serde::de::value::Error>::into_deserializer(map),
    );
    let e = res.unwrap_err();
    assert!(e.to_string().contains("finite"), "{e}");
    let map: BTreeMap<&str, f64> = [("w", 1.0), ("x", f64::INFINITY), ("y", 0.0), ("z", 0.0)].into();
    assert!(
        SO3::deserialize(IntoDeserializer::<serde::de::value::Error>::into_deserializer(map))
            .is_err()
    );
}

#[test]
fn approx_traits() {
    let r = SO3::from_rpy(0.1, 0.2, 0.3);
    let minus_r = SO3::from_quaternion(UnitQuaternion::new_unchecked(-r.quaternion().into_inner()));
    // q and −q are the same rotation.
    assert_relative_eq!(r, minus_r);
    assert!(r.abs_diff_eq(&minus_r, 1e-15));
    let near = r.plus(&Vector3::new(1e-8, 0.0, 0.0));
    assert!(r.abs_diff_eq(&near, 2e-8));
    assert!(!r.abs_diff_eq(&near, 5e-9));
    assert!(r.relative_eq(&near, 1e-12, 2e-8));
    assert!(!r.relative_eq(&near, 1e-12, 1e-9));

    let x = SE3::from_parts(r, Vector3::new(1.0, 2.0, 3.0));
    let y = SE3::from_parts(minus_r, Vector3::new(1.0, 2.0, 3.0 + 1e-10));
    assert_relative_eq!(x, y, epsilon = 1e-9);
    assert!(!x.abs_diff_eq(&y, 1e-12));
    assert!(!x.relative_eq(&SE3::from_parts(r, Vector3::new(1e6, 2.0, 3.0)), 1e-12, 1e-12));
}

#[test]
fn display() {
    let r = SO3::from_quaternion_wxyz(1.0, 0.0, 0.0, 0.0).unwrap();
    assert_eq!(format!("{r}"), "SO3(w: 1, x: 0, y: 0, z: 0)");
    assert_eq!(format!("{r:.2}"), "SO3(w: 1.00, x: 0.00, y: 0.00, z: 0.00)");
    let x = SE3::from_parts(r, Vector3::new(1.0, 2.5, -3.0));
    assert_eq!(
        format!("{x:.1}"),
        "SE3(translation: [1.0, 2.5, -3.0], rotation: SO3(w: 1.0, x: 0.0, y: 0.0, z: 0.0))"
    );
    assert_eq!(format!("{x}"), "SE3(translation: [1, 2.5, -3], rotation: SO3(w: 1, x: 0, y: 0, z: 0))");
}

#[test]
fn adjoint_block_structure() {
    // Ad = [[R, t^∧ R], [0, R]] in the (ρ, φ) order.
    let x = SE3::from_parts(SO3::from_rpy(0.4, -0.3, 1.1), Vector3::new(0.5, -1.5, 2.0));
    let ad = x.adjoint();
    let r = x.rotation().matrix();
    let t = x.translation();
    assert_relative_eq!(ad.fixed_view::<3, 3>(0, 0).into_owned(), r);
    assert_relative_eq!(ad.fixed_view::<3, 3>(3, 3).into_owned(), r);
    assert_relative_eq!(ad.fixed_view::<3, 3>(0, 3).into_owned(), SO3::hat(&t) * r, epsilon = 1e-15);
    assert_eq!(ad.fixed_view::<3, 3>(3, 0).into_owned(), Matrix3::zeros());
    // X · Exp(ξ) = Exp(Ad(X) ξ) · X.
    let xi = Vector6::new(0.1, 0.2, -0.3, 0.2, -0.1, 0.3);
    let lhs = x.compose(&SE3::exp(&xi));
    let rhs = SE3::exp(&(ad * xi)).compose(&x);
    assert!(lhs.abs_diff_eq(&rhs, 1e-12));
}
