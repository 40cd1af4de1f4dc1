//! The best linear unbiased estimate (BLUE) of one state from N correlated estimates: the
//! N-source generalisation of the correlated fusion that Mirats Tur & Albores Borja (2007, Sec. V)
//! announce.
//!
//! Given N estimates `z_i` of the same state `x` with errors `z_i − x` of joint covariance `Σ`
//! (all diagonal *and* cross blocks), stacked as `z = H x + e`, `H = [I; I; …]`, the BLUE is the
//! generalised least-squares solution
//!
//! ```text
//! x̂ = (Hᵀ Σ⁻¹ H)⁻¹ Hᵀ Σ⁻¹ z,    cov[x̂] = (Hᵀ Σ⁻¹ H)⁻¹.
//! ```
//!
//! [`fuse_observed`] allows any observation matrix `H` (e.g. a position fix seeing only part of a
//! pose). Everything is computed with Cholesky factorisations: `Σ = L Lᵀ`, `W = L⁻¹ H`,
//! `w = L⁻¹ z` by forward substitution, then `(Wᵀ W) x̂ = Wᵀ w` by a second Cholesky solve; no
//! explicit inverse of `Σ` is formed. [`fuse_manifold`] applies the same estimate to manifold
//! states in a tangent space (see there).

use estimate_manifold::Manifold;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// Why a BLUE (or another fusion in this crate) could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FusionError {
    /// No estimate was given.
    #[error("no estimates to fuse")]
    Empty,
    /// A matrix or vector has the wrong size.
    #[error("{what}: expected {expected}, found {found}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// The size expected (e.g. "6×6").
        expected: String,
        /// The size given.
        found: String,
    },
    /// An input contains NaN or an infinity.
    #[error("{what} contains a non-finite entry")]
    NonFinite {
        /// Which argument.
        what: &'static str,
    },
    /// A covariance (or information) matrix that must be positive definite is not.
    #[error("{what} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
    },
    /// A square matrix that must be invertible is singular.
    #[error("{what} is singular")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// A parameter is out of range.
    #[error("{what}: {message}")]
    Invalid {
        /// Which parameter.
        what: &'static str,
        /// What was expected.
        message: String,
    },
}

/// A fused Gaussian estimate: a mean and its covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Fused {
    /// The fused estimate `x̂`.
    pub mean: DVector<f64>,
    /// Its covariance `(Hᵀ Σ⁻¹ H)⁻¹`.
    pub covariance: DMatrix<f64>,
}

pub(crate) fn check_finite_matrix(m: &DMatrix<f64>, what: &'static str) -> Result<(), FusionError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(FusionError::NonFinite { what })
    }
}

pub(crate) fn check_finite_vector(v: &DVector<f64>, what: &'static str) -> Result<(), FusionError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(FusionError::NonFinite { what })
    }
}

pub(crate) fn check_shape(
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
    what: &'static str,
) -> Result<(), FusionError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(FusionError::Dimension {
            what,
            expected: format!("{rows}×{cols}"),
            found: format!("{}×{}", m.nrows(), m.ncols()),
        })
    }
}

/// The symmetric part `(M + Mᵀ)/2`.
pub(crate) fn symmetrise(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// The Cholesky factorisation of a symmetric positive-definite matrix (its symmetric part),
/// after checking it is square and finite.
pub(crate) fn cholesky(
    m: &DMatrix<f64>,
    what: &'static str,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>, FusionError> {
    check_shape(m, m.nrows(), m.nrows(), what)?;
    check_finite_matrix(m, what)?;
    symmetrise(m)
        .cholesky()
        .ok_or(FusionError::NotPositiveDefinite { what })
}

/// The inverse of a symmetric positive-definite matrix by Cholesky solves (`L Lᵀ X = I`),
/// symmetrised.
pub(crate) fn spd_inverse(m: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>, FusionError> {
    let chol = cholesky(m, what)?;
    Ok(symmetrise(&chol.solve(&DMatrix::identity(m.nrows(), m.nrows()))))
}

/// The BLUE of one state of dimension `n` from N estimates `z_i` (each of length `n`) whose
/// errors have the joint covariance `joint` (`Nn × Nn`, block `(i, j)` = `cov[z_i, z_j]`):
/// `x̂ = (Hᵀ Σ⁻¹ H)⁻¹ Hᵀ Σ⁻¹ z`, `cov = (Hᵀ Σ⁻¹ H)⁻¹`, `H = [I; …; I]`.
///
/// With two sources this is the correlated fusion of Mirats Tur & Albores Borja 2007, eqs. 11
/// and 14 (see [`crate::correlated`]); with zero cross blocks it is the information-weighted
/// mean (the sequential Kalman update).
///
/// # Errors
/// [`FusionError::Empty`], [`FusionError::Dimension`] (estimates of different lengths, `joint`
/// not `Nn × Nn`), [`FusionError::NonFinite`], [`FusionError::NotPositiveDefinite`] (`joint` or
/// the fused information).
///
/// # Example
/// ```
/// use estimate_fusion::blue;
/// use nalgebra::{DMatrix, DVector};
///
/// // Two scalar estimates, variances 1 and 4, correlation coefficient 0.25 (covariance 0.5).
/// let z = [DVector::from_element(1, 1.0), DVector::from_element(1, 2.0)];
/// let joint = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.5, 4.0]);
/// let fused = blue::fuse(&z, &joint)?;
/// // Weights (σ₂² − c, σ₁² − c) / (σ₁² + σ₂² − 2c) = (3.5, 0.5) / 4.
/// assert!((fused.mean[0] - (3.5 * 1.0 + 0.5 * 2.0) / 4.0).abs() < 1e-12);
/// // Variance (σ₁² σ₂² − c²) / (σ₁² + σ₂² − 2c).
/// assert!((fused.covariance[(0, 0)] - (4.0 - 0.25) / 4.0).abs() < 1e-12);
/// # Ok::<(), estimate_fusion::FusionError>(())
/// ```
pub fn fuse(estimates: &[DVector<f64>], joint: &DMatrix<f64>) -> Result<Fused, FusionError> {
    let first = estimates.first().ok_or(FusionError::Empty)?;
    let n = first.len();
    let count = estimates.len();
    let mut z = DVector::zeros(n * count);
    for (i, zi) in estimates.iter().enumerate() {
        if zi.len() != n {
            return Err(FusionError::Dimension {
                what: "estimate",
                expected: format!("length {n} (that of the first estimate)"),
                found: format!("length {} (estimate {i})", zi.len()),
            });
        }
        z.rows_mut(i * n, n).copy_from(zi);
    }
    let mut h = DMatrix::zeros(n * count, n);
    for i in 0..count {
        h.view_mut((i * n, 0), (n, n)).fill_with_identity();
    }
    fuse_observed(&z, &h, joint)
}

/// The general BLUE of `x` (length `n`) from the stacked observation `z = H x + e`,
/// `cov[e] = Σ` (`m × m`, any cross-covariances), `H` of size `m × n` with full column rank:
/// `x̂ = (Hᵀ Σ⁻¹ H)⁻¹ Hᵀ Σ⁻¹ z`, `cov = (Hᵀ Σ⁻¹ H)⁻¹` (Cholesky solves throughout).
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`], [`FusionError::NotPositiveDefinite`]
/// for `Σ`, or for `Hᵀ Σ⁻¹ H` when `H` does not have full column rank.
pub fn fuse_observed(
    z: &DVector<f64>,
    h: &DMatrix<f64>,
    sigma: &DMatrix<f64>,
) -> Result<Fused, FusionError> {
    let m = z.len();
    if m == 0 {
        return Err(FusionError::Empty);
    }
    check_shape(h, m, h.ncols(), "observation matrix H")?;
    check_shape(sigma, m, m, "joint covariance Σ")?;
    check_finite_vector(z, "estimates z")?;
    check_finite_matrix(h, "observation matrix H")?;
    let chol = cholesky(sigma, "joint covariance Σ")?;
    let l = chol.l();
    // W = L⁻¹ H, w = L⁻¹ z (forward substitution).
    let w_h = l
        .solve_lower_triangular(h)
        .ok_or(FusionError::NotPositiveDefinite {
            what: "joint covariance Σ",
        })?;
    let w_z = l
        .solve_lower_triangular(z)
        .ok_or(FusionError::NotPositiveDefinite {
            what: "joint covariance Σ",
        })?;
    let information = symmetrise(&(w_h.transpose() * &w_h));
    let info_chol = cholesky(&information, "fused information Hᵀ Σ⁻¹ H")?;
    let mean = info_chol.solve(&(w_h.transpose() * w_z));
    let covariance = symmetrise(&info_chol.solve(&DMatrix::identity(h.ncols(), h.ncols())));
    Ok(Fused { mean, covariance })
}

/// When to stop the tangent-space iteration of [`fuse_manifold`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManifoldOptions {
    /// At most this many relinearisations (≥ 1).
    pub max_iterations: usize,
    /// Stop when the tangent step's norm is below this.
    pub tolerance: f64,
}

impl Default for ManifoldOptions {
    fn default() -> Self {
        Self {
            max_iterations: 20,
            tolerance: 1e-12,
        }
    }
}

/// The BLUE of a manifold-valued state from N estimates `z_i` with joint tangent-space
/// covariance `joint` (`N·D × N·D`).
///
/// The estimates are combined in the tangent space at a reference point `x`, starting at the
/// first estimate and iterated to the fixed point `x ← x ⊕ BLUE(z_1 ⊖ x, …, z_N ⊖ x)`: at
/// convergence the BLUE of the tangent vectors is zero, i.e. `x` is the (generalised) weighted
/// mean of the estimates on the manifold. The returned covariance is the BLUE covariance in the
/// tangent space at `x`. To first order, as everywhere in the tangent-space calculus, the
/// covariances of the `z_i` are used unchanged at `x` (no transport of the tangent frames);
/// the result is exact for vector spaces and for estimates close together on a Lie group.
///
/// # Errors
/// As [`fuse`], and [`FusionError::Invalid`] when `options.max_iterations` is 0 or the
/// iteration produces non-finite values.
pub fn fuse_manifold<M: Manifold<D>, const D: usize>(
    estimates: &[M],
    joint: &DMatrix<f64>,
    options: ManifoldOptions,
) -> Result<(M, SMatrix<f64, D, D>), FusionError> {
    let first = estimates.first().ok_or(FusionError::Empty)?;
    if options.max_iterations == 0 {
        return Err(FusionError::Invalid {
            what: "max_iterations",
            message: "at least one iteration".into(),
        });
    }
    let mut x = first.clone();
    let mut covariance = SMatrix::<f64, D, D>::zeros();
    for _ in 0..options.max_iterations {
        let tangents: Vec<DVector<f64>> = estimates
            .iter()
            .map(|z| DVector::from_column_slice(z.minus(&x).as_slice()))
            .collect();
        let fused = fuse(&tangents, joint)?;
        check_finite_vector(&fused.mean, "tangent step")?;
        let step = SVector::<f64, D>::from_column_slice(fused.mean.as_slice());
        covariance = SMatrix::from_column_slice(fused.covariance.as_slice());
        x = x.plus(&step);
        if step.norm() < options.tolerance {
            break;
        }
    }
    Ok((x, covariance))
}
