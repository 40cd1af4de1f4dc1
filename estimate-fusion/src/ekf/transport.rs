//! The tangent-space transport of the right-perturbation error state.
//!
//! After an update moves the estimate from `X̂` to `X̂ ⊕ δ̂`, the error `e` (with `X = X̂ ⊕ (δ̂ + e)`)
//! must be re-expressed at the new estimate: `X = (X̂ ⊕ δ̂) ⊕ e'` with
//! `e' = Log(Exp(δ̂)⁻¹ Exp(δ̂ + e)) ≈ J_r(δ̂) e`, so the covariance reset is `P ← J P Jᵀ` with
//! `J = J_r(δ̂) ≈ I − ½ ad(δ̂)` (the right Jacobian of the group, Solà et al. 2018, eq. 41-44).
//! The same `J_r(η)` maps a perturbation of an iterate `X̂ ⊕ η` back to the tangent at `X̂` (the
//! iterated EKF needs it).
//!
//! Known groups use their analytic right Jacobian; `Rn` needs none (the identity); any other
//! manifold falls back to central differences of `(X ⊕ (δ + h eᵢ)) ⊖ (X ⊕ δ)` through the erased
//! [`DynManifold`] interface.

use estimate_manifold::{DynManifold, Erased, LieGroup, Rn, SE2, SE3, SO2, SO3};
use nalgebra::{DMatrix, SVector};

use super::workspace::write;

/// The central-difference step of the fallback.
const STEP: f64 = 1e-6;

/// `J_r(δ)` of the variable `value` at tangent `delta`, or `None` when it is the identity
/// (vector spaces, or `δ = 0`).
#[must_use]
pub fn right_jacobian(value: &dyn DynManifold, delta: &[f64]) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(0, 0);
    right_jacobian_into(value, delta, &mut j).then_some(j)
}

/// As [`right_jacobian`], written into `out` (its storage reused when it is already `d × d`; the
/// known groups allocate nothing). Returns `false` (and leaves `out` unspecified) when `J_r` is
/// the identity or the numerical fallback fails.
pub fn right_jacobian_into(value: &dyn DynManifold, delta: &[f64], out: &mut DMatrix<f64>) -> bool {
    if delta.iter().all(|d| *d == 0.0) {
        return false;
    }
    let any = value.as_any();
    if any.is::<Erased<SE2, 3>>() {
        typed::<SE2, 3>(delta, out);
        return true;
    }
    if any.is::<Erased<SE3, 6>>() {
        typed::<SE3, 6>(delta, out);
        return true;
    }
    if any.is::<Erased<SO3, 3>>() {
        typed::<SO3, 3>(delta, out);
        return true;
    }
    if any.is::<Erased<SO2, 1>>() || is_vector_space(value) {
        return false; // SO(2) is abelian and Rⁿ a vector space: J_r = I.
    }
    match numerical(value, delta) {
        Some(j) => {
            *out = j;
            true
        }
        None => false,
    }
}

fn typed<G: LieGroup<D>, const D: usize>(delta: &[f64], out: &mut DMatrix<f64>) {
    let xi = SVector::<f64, D>::from_column_slice(delta);
    let j = G::right_jacobian(&xi);
    write(out, D, D, j.as_slice());
}

fn is_vector_space(value: &dyn DynManifold) -> bool {
    let any = value.as_any();
    any.is::<Erased<Rn<1>, 1>>()
        || any.is::<Erased<Rn<2>, 2>>()
        || any.is::<Erased<Rn<3>, 3>>()
        || any.is::<Erased<Rn<4>, 4>>()
        || any.is::<Erased<Rn<5>, 5>>()
        || any.is::<Erased<Rn<6>, 6>>()
        || any.is::<Erased<Rn<7>, 7>>()
        || any.is::<Erased<Rn<8>, 8>>()
        || any.is::<Erased<Rn<9>, 9>>()
}

/// Central differences of `ε ↦ (X ⊕ (δ + ε)) ⊖ (X ⊕ δ)` at `ε = 0`; `None` if a step fails.
fn numerical(value: &dyn DynManifold, delta: &[f64]) -> Option<DMatrix<f64>> {
    let d = value.dim();
    let mut base = value.clone_box();
    base.plus_assign(delta).ok()?;
    let mut j = DMatrix::zeros(d, d);
    let mut shifted = delta.to_vec();
    let mut plus = vec![0.0; d];
    let mut minus = vec![0.0; d];
    for i in 0..d {
        shifted[i] = delta[i] + STEP;
        let mut a = value.clone_box();
        a.plus_assign(&shifted).ok()?;
        a.minus_into(base.as_ref(), &mut plus).ok()?;
        shifted[i] = delta[i] - STEP;
        let mut b = value.clone_box();
        b.plus_assign(&shifted).ok()?;
        b.minus_into(base.as_ref(), &mut minus).ok()?;
        shifted[i] = delta[i];
        for r in 0..d {
            j[(r, i)] = (plus[r] - minus[r]) / (2.0 * STEP);
        }
    }
    Some(j)
}

#[cfg(test)]
mod tests {
    use super::*;
    use estimate_manifold::Product;

    #[test]
    fn numerical_fallback_matches_the_analytic_jacobian() {
        type P = Product<SE2, Rn<2>, 3, 2, 5>;
        let x: Box<dyn DynManifold> = Box::new(Erased(P::identity()));
        let delta = [0.1, -0.2, 0.3, 0.5, 0.4];
        let j = right_jacobian(x.as_ref(), &delta).unwrap_or_else(|| DMatrix::identity(5, 5));
        let analytic = SE2::right_jacobian(&SVector::<f64, 3>::new(0.1, -0.2, 0.3));
        for r in 0..3 {
            for c in 0..3 {
                assert!((j[(r, c)] - analytic[(r, c)]).abs() < 1e-8);
            }
        }
        assert!((j[(3, 3)] - 1.0).abs() < 1e-8 && j[(3, 0)].abs() < 1e-8);
    }
}
