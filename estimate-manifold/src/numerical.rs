//! Central finite differences on manifolds.
//!
//! These are the reference every analytic Jacobian in the workspace is tested against, and the
//! fallback a factor uses when it provides no analytic Jacobian. The derivative of `f: M → N` at
//! `x` is taken in the right-perturbation charts of both manifolds:
//! `J[:, k] = (f(x ⊕ h e_k) ⊖ f(x ⊖ h e_k)) / 2h`, with the difference formed in `N`'s tangent
//! space at `f(x)` (Solà et al. 2018, eq. 41).

use nalgebra::{SMatrix, SVector};

use crate::Manifold;

/// The default step of [`jacobian`]: about the cube root of machine epsilon, which balances the
/// `O(h²)` truncation error of a central difference against the rounding error `O(ε / h)`.
pub const DEFAULT_STEP: f64 = 6.0e-6;

/// The right Jacobian `∂f(x ⊕ δ) ⊖ f(x) / ∂δ` of a map between manifolds, by central differences.
///
/// # Example
/// ```
/// use estimate_manifold::{numerical, LieGroup, SO2};
/// let x = SO2::from_angle(0.3);
/// // The Jacobian of the inverse is -Ad(x) = -1 on SO(2).
/// let j = numerical::jacobian(|r: &SO2| r.inverse(), &x, numerical::DEFAULT_STEP);
/// assert!((j[(0, 0)] + 1.0).abs() < 1e-8);
/// ```
pub fn jacobian<X, Y, const DX: usize, const DY: usize>(
    f: impl Fn(&X) -> Y,
    x: &X,
    step: f64,
) -> SMatrix<f64, DY, DX>
where
    X: Manifold<DX>,
    Y: Manifold<DY>,
{
    let y0 = f(x);
    let mut j = SMatrix::<f64, DY, DX>::zeros();
    for k in 0..DX {
        let mut delta = SVector::<f64, DX>::zeros();
        delta[k] = step;
        let forward = f(&x.plus(&delta)).minus(&y0);
        let backward = f(&x.plus(&(-delta))).minus(&y0);
        j.set_column(k, &((forward - backward) / (2.0 * step)));
    }
    j
}

/// The Jacobian of a map from a manifold into a plain vector space `R^DY`, by central differences.
pub fn jacobian_to_vector<X, const DX: usize, const DY: usize>(
    f: impl Fn(&X) -> SVector<f64, DY>,
    x: &X,
    step: f64,
) -> SMatrix<f64, DY, DX>
where
    X: Manifold<DX>,
{
    let mut j = SMatrix::<f64, DY, DX>::zeros();
    for k in 0..DX {
        let mut delta = SVector::<f64, DX>::zeros();
        delta[k] = step;
        let forward = f(&x.plus(&delta));
        let backward = f(&x.plus(&(-delta)));
        j.set_column(k, &((forward - backward) / (2.0 * step)));
    }
    j
}
