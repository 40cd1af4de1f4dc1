//! Every check returns `Ok(())` or an `Err` naming the check, the elements involved and the
//! discrepancy, so a property test can report it with `prop_assert!(r.is_ok(), "{r:?}")` or a
//! plain test with `check(...).unwrap()`. The checks are generic over [`LieGroup`], so a group
//! written in another crate gets the same coverage as the groups of this one:
//!
//! ```
//! use estimate_manifold::{testing, LieGroup, SE2};
//! use estimate_manifold::nalgebra::Vector3;
//! let samples = [SE2::identity(), SE2::new(1.0, -2.0, 0.5), SE2::new(0.3, 0.1, -3.0)];
//! testing::check_group_axioms(&samples, 1e-9)?;
//! testing::check_jacobians(&samples[1], &samples[2], &Vector3::new(0.2, -0.1, 0.7), 1e-6)?;
//! # Ok::<(), String>(())
//! ```
//!
//! Relative errors are `‖J − J_num‖_F / max(1, ‖J_num‖_F)` for matrices and
//! `‖a − b‖ / max(1, ‖b‖)` for tangent vectors; two group elements `a`, `b` are compared through
//! `‖a ⊖ b‖ / max(1, ‖Log b‖)`.

use nalgebra::{SMatrix, SVector};

use crate::{LieGroup, Rn, numerical};

/// The finite-difference step used by [`check_jacobians`] ([`numerical::DEFAULT_STEP`]).
pub const STEP: f64 = numerical::DEFAULT_STEP;

/// `‖a − b‖_F / max(1, ‖b‖_F)`.
#[must_use]
pub fn relative_error<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> f64 {
    let e = (a - b).norm() / b.norm().max(1.0);
    if e.is_nan() { f64::INFINITY } else { e }
}

/// `‖a ⊖ b‖ / max(1, ‖Log b‖)`: the relative distance between two group elements.
#[must_use]
pub fn element_error<G: LieGroup<D>, const D: usize>(a: &G, b: &G) -> f64 {
    let e = a.minus(b).norm() / b.log().norm().max(1.0);
    if e.is_nan() { f64::INFINITY } else { e }
}

/// `Ok` when `got` and `want` (group elements) agree to `tol`, else a message naming `check`.
fn same_element<G: LieGroup<D>, const D: usize>(
    check: &str,
    context: &dyn Fn() -> String,
    got: &G,
    want: &G,
    tol: f64,
) -> Result<(), String> {
    let e = element_error(got, want);
    if e <= tol {
        Ok(())
    } else {
        Err(format!(
            "{check} failed for {}: got {got:?}, expected {want:?}, relative error {e:.3e} > {tol:e}",
            context()
        ))
    }
}

/// `Ok` when two matrices (or vectors) agree to `tol` in [`relative_error`].
fn same_matrix<const R: usize, const C: usize>(
    check: &str,
    context: &dyn Fn() -> String,
    got: &SMatrix<f64, R, C>,
    want: &SMatrix<f64, R, C>,
    tol: f64,
) -> Result<(), String> {
    let e = relative_error(got, want);
    if e <= tol {
        Ok(())
    } else {
        Err(format!(
            "{check} failed for {}: relative error {e:.3e} > {tol:e}\n  got      {got}\n  expected {want}",
            context()
        ))
    }
}

/// Checks the group axioms and the consistency of the maps of a [`LieGroup`] on `samples`.
///
/// For each sample `X` (with `Y`, `Z` the next two samples, cyclically):
/// identity (`E·X = X·E = X`, `Log E = 0`), inverse (`X·X⁻¹ = X⁻¹·X = E`), associativity
/// (`(XY)Z = X(YZ)`), `Exp(Log X) = X`, `Log(Exp ξ) = ξ` for `ξ = ½ Log X` (always inside the
/// injectivity radius) and for `ξ = Log X` (where, at a half-turn only, the other tangent of the
/// same element is accepted), the adjoint (`Ad(X) ξ = Log(X Exp(ξ) X⁻¹)` for `ξ = ½ Log Y`,
/// `Ad(XY) = Ad(X) Ad(Y)`, `Ad(X⁻¹) Ad(X) = I`), `vee(hat(ξ)) = ξ`, `between(X, Y) = X⁻¹Y` and
/// `X · between(X, Y) = Y`, `X ⊕ ξ = X Exp(ξ)`, `X ⊕ (Y ⊖ X) = Y`, interpolation end points,
/// symmetry of [`distance`](LieGroup::distance), `J_l(ξ) = Ad(Exp ξ) J_r(ξ)`, and
/// `normalized(X) = X`.
///
/// # Errors
/// A message naming the first failing check, the sample index and element, and the discrepancy.
pub fn check_group_axioms<G: LieGroup<D>, const D: usize>(
    samples: &[G],
    tol: f64,
) -> Result<(), String> {
    let e = G::identity();
    let log_e = e.log();
    if log_e.norm() > tol {
        return Err(format!("Log(E) = 0 failed: Log(E) = {log_e}"));
    }
    let n = samples.len();
    for (i, x) in samples.iter().enumerate() {
        let y = &samples[(i + 1) % n];
        let z = &samples[(i + 2) % n];
        let cx = || format!("sample #{i} X = {x:?}");
        let cxy = || format!("sample #{i} X = {x:?}, Y = {y:?}");
        let cxyz = || format!("sample #{i} X = {x:?}, Y = {y:?}, Z = {z:?}");

        same_element("left identity E·X = X", &cx, &e.compose(x), x, tol)?;
        same_element("right identity X·E = X", &cx, &x.compose(&e), x, tol)?;
        same_element("inverse X·X⁻¹ = E", &cx, &x.compose(&x.inverse()), &e, tol)?;
        same_element("inverse X⁻¹·X = E", &cx, &x.inverse().compose(x), &e, tol)?;
        same_element(
            "associativity (XY)Z = X(YZ)",
            &cxyz,
            &x.compose(y).compose(z),
            &x.compose(&y.compose(z)),
            tol,
        )?;

        let tau = x.log();
        same_element("Exp(Log X) = X", &cx, &G::exp(&tau), x, tol)?;
        let half = tau * 0.5;
        same_matrix(
            "Log(Exp ξ) = ξ, ξ = ½ Log X",
            &cx,
            &G::exp(&half).log(),
            &half,
            tol,
        )?;
        let back = G::exp(&tau).log();
        if relative_error(&back, &tau) > tol {
            // At a half-turn two tangents map to the same element; accept the other one.
            let same = element_error(&G::exp(&back), &G::exp(&tau)) <= tol;
            if !same {
                same_matrix("Log(Exp ξ) = ξ, ξ = Log X", &cx, &back, &tau, tol)?;
            }
        }
        same_matrix("vee(hat(ξ)) = ξ", &cx, &G::vee(&G::hat(&tau)), &tau, tol)?;

        let xi = y.log() * 0.5;
        let conj = x.compose(&G::exp(&xi)).compose(&x.inverse()).log();
        same_matrix(
            "adjoint Ad(X)ξ = Log(X Exp(ξ) X⁻¹), ξ = ½ Log Y",
            &cxy,
            &(x.adjoint() * xi),
            &conj,
            tol,
        )?;
        same_matrix(
            "adjoint Ad(XY) = Ad(X) Ad(Y)",
            &cxy,
            &(x.adjoint() * y.adjoint()),
            &x.compose(y).adjoint(),
            tol,
        )?;
        same_matrix(
            "adjoint Ad(X⁻¹) Ad(X) = I",
            &cx,
            &(x.inverse().adjoint() * x.adjoint()),
            &SMatrix::identity(),
            tol,
        )?;

        same_element(
            "between(X, Y) = X⁻¹·Y",
            &cxy,
            &x.between(y),
            &x.inverse().compose(y),
            tol,
        )?;
        same_element(
            "X·between(X, Y) = Y",
            &cxy,
            &x.compose(&x.between(y)),
            y,
            tol,
        )?;
        same_element(
            "X ⊕ ξ = X·Exp(ξ), ξ = ½ Log Y",
            &cxy,
            &x.plus(&xi),
            &x.compose(&G::exp(&xi)),
            tol,
        )?;
        same_element("X ⊕ (Y ⊖ X) = Y", &cxy, &x.plus(&y.minus(x)), y, tol)?;
        same_element(
            "interpolate(X, Y, 0) = X",
            &cxy,
            &x.interpolate(y, 0.0),
            x,
            tol,
        )?;
        same_element(
            "interpolate(X, Y, 1) = Y",
            &cxy,
            &x.interpolate(y, 1.0),
            y,
            tol,
        )?;
        let (dxy, dyx) = (x.distance(y), y.distance(x));
        if (dxy - dyx).abs() > tol * dxy.max(1.0) || dxy.is_nan() || dyx.is_nan() {
            return Err(format!(
                "distance symmetry d(X, Y) = d(Y, X) failed for {}: {dxy} vs {dyx}",
                cxy()
            ));
        }
        same_matrix(
            "J_l(ξ) = Ad(Exp ξ) J_r(ξ), ξ = ½ Log X",
            &cx,
            &G::left_jacobian(&half),
            &(G::exp(&half).adjoint() * G::right_jacobian(&half)),
            tol,
        )?;
        same_element("normalized(X) = X", &cx, &x.normalized(), x, tol)?;
    }
    Ok(())
}

/// The numerical left Jacobian of `Exp` at `xi`: columns
/// `(Log(Exp(ξ + h eₖ) Exp(ξ)⁻¹) − Log(Exp(ξ − h eₖ) Exp(ξ)⁻¹)) / 2h`.
fn numerical_left_jacobian<G: LieGroup<D>, const D: usize>(
    xi: &SVector<f64, D>,
    h: f64,
) -> SMatrix<f64, D, D> {
    let inv = G::exp(xi).inverse();
    let mut j = SMatrix::<f64, D, D>::zeros();
    for k in 0..D {
        let mut d = SVector::<f64, D>::zeros();
        d[k] = h;
        let f = G::exp(&(xi + d)).compose(&inv).log();
        let b = G::exp(&(xi - d)).compose(&inv).log();
        j.set_column(k, &((f - b) / (2.0 * h)));
    }
    j
}

/// `true` when a numerical Jacobian of a vector-valued map jumped across the cut locus of
/// `Log` (a column of norm above `0.1 / h`, far beyond any analytic Jacobian inside the
/// injectivity radius).
fn jumped<const R: usize, const C: usize>(j: &SMatrix<f64, R, C>, h: f64) -> bool {
    j.column_iter().any(|c| {
        let n = c.norm();
        n.is_nan() || n > 0.1 / h
    })
}

/// Checks every analytic Jacobian of a [`LieGroup`] against central differences of
/// [`numerical::jacobian`] at the elements `x`, `y` and the tangent vector `xi`.
///
/// Covered: [`compose_jac`](LieGroup::compose_jac) (both operands, at `x·y`),
/// [`inverse_jac`](LieGroup::inverse_jac) (at `x`), [`exp_jac`](LieGroup::exp_jac) and
/// [`right_jacobian`](LieGroup::right_jacobian) (at `xi`), [`left_jacobian`](LieGroup::left_jacobian)
/// (against a left-perturbation central difference), [`right_jacobian_inv`](LieGroup::right_jacobian_inv)
/// and [`left_jacobian_inv`](LieGroup::left_jacobian_inv) (`J·J⁻¹ = I`, and against the inverse of
/// the numerical Jacobian), [`log_jac`](LieGroup::log_jac) (at `x`), [`between_jac`](LieGroup::between_jac)
/// (at `x`, `y`), [`plus_jac`](LieGroup::plus_jac) (at `x`, `xi`) and
/// [`minus_jac`](LieGroup::minus_jac) (at `x`, `y`); the values the `*_jac` methods return are
/// compared with the plain operations too.
///
/// `Log` and `⊖` are discontinuous across the cut locus (rotation angle `π`), where a central
/// difference straddling it is meaningless; their Jacobians are therefore also checked as the
/// inverses of the numerical Jacobians of `Exp` (right and left), which is smooth everywhere, and
/// the direct central difference is skipped when it visibly jumped.
///
/// # Errors
/// A message naming the first failing Jacobian, the inputs, both matrices and the relative error
/// `‖J − J_num‖_F / max(1, ‖J_num‖_F)`.
pub fn check_jacobians<G: LieGroup<D>, const D: usize>(
    x: &G,
    y: &G,
    xi: &SVector<f64, D>,
    tol: f64,
) -> Result<(), String> {
    let h = STEP;
    let cx = || format!("X = {x:?}");
    let cxy = || format!("X = {x:?}, Y = {y:?}");
    let cxi = || format!("ξ = {xi}");
    let cxxi = || format!("X = {x:?}, ξ = {xi}");
    let exact = 1e-12_f64.max(tol * 1e-3);

    // compose
    let (xy, j_a, j_b) = x.compose_jac(y);
    same_element("compose_jac value", &cxy, &xy, &x.compose(y), exact)?;
    let n_a = numerical::jacobian(|a: &G| a.compose(y), x, h);
    let n_b = numerical::jacobian(|b: &G| x.compose(b), y, h);
    same_matrix("compose_jac J_XY_X", &cxy, &j_a, &n_a, tol)?;
    same_matrix("compose_jac J_XY_Y", &cxy, &j_b, &n_b, tol)?;

    // inverse
    let (inv, j_inv) = x.inverse_jac();
    same_element("inverse_jac value", &cx, &inv, &x.inverse(), exact)?;
    let n_inv = numerical::jacobian(|a: &G| a.inverse(), x, h);
    same_matrix("inverse_jac J_X⁻¹_X", &cx, &j_inv, &n_inv, tol)?;

    // exp and the right Jacobian
    let (ex, j_exp) = G::exp_jac(xi);
    same_element("exp_jac value", &cxi, &ex, &G::exp(xi), exact)?;
    let n_exp = numerical::jacobian(|v: &Rn<D>| G::exp(&v.0), &Rn(*xi), h);
    same_matrix("exp_jac J_Exp_ξ", &cxi, &j_exp, &n_exp, tol)?;
    let jr = G::right_jacobian(xi);
    same_matrix("right_jacobian J_r(ξ)", &cxi, &jr, &n_exp, tol)?;

    // left Jacobian
    let jl = G::left_jacobian(xi);
    let n_jl = numerical_left_jacobian::<G, D>(xi, h);
    same_matrix("left_jacobian J_l(ξ)", &cxi, &jl, &n_jl, tol)?;

    // inverses of the right and left Jacobians
    let jr_inv = G::right_jacobian_inv(xi);
    let jl_inv = G::left_jacobian_inv(xi);
    let eye = SMatrix::<f64, D, D>::identity();
    same_matrix(
        "right_jacobian_inv J_r⁻¹ J_r = I",
        &cxi,
        &(jr_inv * jr),
        &eye,
        tol,
    )?;
    same_matrix(
        "right_jacobian_inv J_r J_r⁻¹ = I",
        &cxi,
        &(jr * jr_inv),
        &eye,
        tol,
    )?;
    same_matrix(
        "left_jacobian_inv J_l⁻¹ J_l = I",
        &cxi,
        &(jl_inv * jl),
        &eye,
        tol,
    )?;
    let n_jr_inv = n_exp
        .try_inverse()
        .ok_or_else(|| format!("right_jacobian_inv: numerical J_r is singular at {}", cxi()))?;
    same_matrix(
        "right_jacobian_inv vs numerical",
        &cxi,
        &jr_inv,
        &n_jr_inv,
        tol,
    )?;
    let n_jl_inv = n_jl
        .try_inverse()
        .ok_or_else(|| format!("left_jacobian_inv: numerical J_l is singular at {}", cxi()))?;
    same_matrix(
        "left_jacobian_inv vs numerical",
        &cxi,
        &jl_inv,
        &n_jl_inv,
        tol,
    )?;

    // log: the derivative of the local inverse of Exp at τ = Log X, and directly.
    let (tau, j_log) = x.log_jac();
    same_matrix("log_jac value", &cx, &tau, &x.log(), exact)?;
    let n_exp_tau = numerical::jacobian(|v: &Rn<D>| G::exp(&v.0), &Rn(tau), h);
    let n_log_via_exp = n_exp_tau
        .try_inverse()
        .ok_or_else(|| format!("log_jac: numerical J_r(Log X) is singular at {}", cx()))?;
    same_matrix(
        "log_jac J_Log_X vs (numerical J_r(Log X))⁻¹",
        &cx,
        &j_log,
        &n_log_via_exp,
        tol,
    )?;
    let n_log = numerical::jacobian_to_vector(|a: &G| a.log(), x, h);
    if !jumped(&n_log, h) {
        same_matrix("log_jac J_Log_X", &cx, &j_log, &n_log, tol)?;
    }

    // between
    let (bt, j_bx, j_by) = x.between_jac(y);
    same_element("between_jac value", &cxy, &bt, &x.between(y), exact)?;
    let n_bx = numerical::jacobian(|a: &G| a.between(y), x, h);
    let n_by = numerical::jacobian(|b: &G| x.between(b), y, h);
    same_matrix("between_jac J_X⁻¹Y_X", &cxy, &j_bx, &n_bx, tol)?;
    same_matrix("between_jac J_X⁻¹Y_Y", &cxy, &j_by, &n_by, tol)?;

    // plus
    let (pl, j_px, j_pxi) = x.plus_jac(xi);
    same_element("plus_jac value", &cxxi, &pl, &x.plus(xi), exact)?;
    let n_px = numerical::jacobian(|a: &G| a.plus(xi), x, h);
    let n_pxi = numerical::jacobian(|v: &Rn<D>| x.plus(&v.0), &Rn(*xi), h);
    same_matrix("plus_jac J_X⊕ξ_X", &cxxi, &j_px, &n_px, tol)?;
    same_matrix("plus_jac J_X⊕ξ_ξ", &cxxi, &j_pxi, &n_pxi, tol)?;

    // minus: τ = X ⊖ Y.
    let (mt, j_mx, j_my) = x.minus_jac(y);
    same_matrix("minus_jac value", &cxy, &mt, &x.minus(y), exact)?;
    let n_exp_mt = numerical::jacobian(|v: &Rn<D>| G::exp(&v.0), &Rn(mt), h);
    let n_mx_via = n_exp_mt
        .try_inverse()
        .ok_or_else(|| format!("minus_jac: numerical J_r(X ⊖ Y) is singular at {}", cxy()))?;
    let n_jl_mt = numerical_left_jacobian::<G, D>(&mt, h);
    let n_my_via = -n_jl_mt
        .try_inverse()
        .ok_or_else(|| format!("minus_jac: numerical J_l(X ⊖ Y) is singular at {}", cxy()))?;
    same_matrix(
        "minus_jac J_X⊖Y_X vs (numerical J_r)⁻¹",
        &cxy,
        &j_mx,
        &n_mx_via,
        tol,
    )?;
    same_matrix(
        "minus_jac J_X⊖Y_Y vs −(numerical J_l)⁻¹",
        &cxy,
        &j_my,
        &n_my_via,
        tol,
    )?;
    let n_mx = numerical::jacobian_to_vector(|a: &G| a.minus(y), x, h);
    let n_my = numerical::jacobian_to_vector(|b: &G| x.minus(b), y, h);
    if !jumped(&n_mx, h) {
        same_matrix("minus_jac J_X⊖Y_X", &cxy, &j_mx, &n_mx, tol)?;
    }
    if !jumped(&n_my, h) {
        same_matrix("minus_jac J_X⊖Y_Y", &cxy, &j_my, &n_my, tol)?;
    }
    Ok(())
}
