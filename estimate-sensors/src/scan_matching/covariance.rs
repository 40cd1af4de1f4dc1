//! Uncertainty and degeneracy of an ICP solution from the Gauss-Newton information matrix.
//!
//! With residuals `rᵢ(ξ)` linearised at the solution, `Jᵢ = ∂rᵢ/∂ξ` in the right-perturbation
//! tangent `(x, y, θ)`, the information is `H = Σ wᵢ Jᵢᵀ Jᵢ` (the Gauss-Newton Hessian of
//! `½ Σ wᵢ rᵢ²`). The residual variance is estimated as `σ̂² = Σ wᵢ rᵢ² / (N − 3)` over the `N`
//! scalar residuals with non-zero weight and the covariance is `Cov = σ̂² H⁻¹` (the classical
//! least-squares covariance; Bengtsson & Baerveldt 2003 use it for ICP). It treats the reference
//! as exact and the residuals as independent; the Monte Carlo NEES test of
//! `tests/icp_covariance.rs` checks how far that holds on simulated scans.
//!
//! Degeneracy: `H` is scaled to `(x, y, ℓ θ)` with `ℓ` the RMS radius of the current points, so
//! its eigenvalues share one unit; when `λ_min < ratio · λ_max` some direction (for a corridor,
//! the translation along it) is not constrained and the match is refused with
//! [`MatchError::Degenerate`].

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::MatchError;

/// Eigen-decomposition of `H` in the scaled tangent `(x, y, ℓ θ)`: eigenvalues ascending and the
/// matching unit eigenvectors as columns.
#[must_use]
pub fn scaled_eigen(h: &Matrix3<f64>, ell: f64) -> (Vector3<f64>, Matrix3<f64>) {
    let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / ell));
    let hs = s * h * s;
    let eig = SymmetricEigen::new(0.5 * (hs + hs.transpose()));
    let mut order = [0usize, 1, 2];
    order.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
    let values = Vector3::new(
        eig.eigenvalues[order[0]],
        eig.eigenvalues[order[1]],
        eig.eigenvalues[order[2]],
    );
    let vectors = Matrix3::from_columns(&[
        eig.eigenvectors.column(order[0]).into_owned(),
        eig.eigenvectors.column(order[1]).into_owned(),
        eig.eigenvectors.column(order[2]).into_owned(),
    ]);
    (values, vectors)
}

/// The degeneracy test: the scaled eigenvalues, or [`MatchError::Degenerate`] when
/// `λ_min < ratio · λ_max` (or `H` is not finite / not positive).
///
/// # Errors
/// [`MatchError::Degenerate`].
pub fn check_degeneracy(
    h: &Matrix3<f64>,
    ell: f64,
    ratio: f64,
) -> Result<Vector3<f64>, MatchError> {
    let (values, vectors) = scaled_eigen(h, ell);
    let ok =
        values.iter().all(|v| v.is_finite()) && values[2] > 0.0 && values[0] >= ratio * values[2];
    if ok && values[0] > 0.0 {
        Ok(values)
    } else {
        Err(MatchError::Degenerate {
            eigenvalues: values,
            direction: vectors.column(0).into_owned(),
        })
    }
}

/// `σ̂² H⁻¹` with `σ̂² = weighted_sq_sum / (n_residuals − 3)`.
///
/// # Errors
/// [`MatchError::TooFewCorrespondences`] when `n_residuals ≤ 3`; [`MatchError::Degenerate`] when
/// `H` cannot be inverted.
pub fn hessian_covariance(
    h: &Matrix3<f64>,
    weighted_sq_sum: f64,
    n_residuals: usize,
) -> Result<Matrix3<f64>, MatchError> {
    if n_residuals <= 3 {
        return Err(MatchError::TooFewCorrespondences {
            found: n_residuals,
            needed: 4,
        });
    }
    let sigma2 = weighted_sq_sum / (n_residuals - 3) as f64;
    let inv = h.try_inverse().ok_or_else(|| {
        let (values, vectors) = scaled_eigen(h, 1.0);
        MatchError::Degenerate {
            eigenvalues: values,
            direction: vectors.column(0).into_owned(),
        }
    })?;
    let cov = inv * sigma2;
    Ok(0.5 * (cov + cov.transpose()))
}
