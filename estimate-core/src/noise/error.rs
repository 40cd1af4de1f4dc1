//! [`NoiseError`]: why a covariance, information matrix or sigma vector was rejected.

/// A covariance, information matrix, square-root information or sigma vector that cannot define a
/// Gaussian noise model (or a [`Belief`](crate::Belief)).
///
/// Every variant names the offending input (`matrix` / `what`: "covariance", "information",
/// "sqrt_information", "sigmas", ...) and where in it the problem is, so a config error can point
/// at the entry to fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NoiseError {
    /// An entry is NaN or infinite.
    #[error("{matrix}: entry ({row}, {col}) is {value}; every entry must be a finite number")]
    NonFinite {
        /// Which input.
        matrix: &'static str,
        /// Row of the entry (the index, for a vector).
        row: usize,
        /// Column of the entry (0 for a vector).
        col: usize,
        /// The value found.
        value: f64,
    },
    /// The matrix is not symmetric within the relative tolerance.
    #[error(
        "{matrix}: not symmetric, entries ({row}, {col}) and ({col}, {row}) differ by {asymmetry:e} \
         (tolerance {tolerance:e} = 1e-9 × the largest |entry|); symmetrise it, e.g. (A + Aᵀ)/2"
    )]
    NotSymmetric {
        /// Which input.
        matrix: &'static str,
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// `|A_ij − A_ji|` of the worst pair.
        asymmetry: f64,
        /// The absolute tolerance applied (1e-9 relative to the largest absolute entry).
        tolerance: f64,
    },
    /// The matrix is symmetric but not positive definite: the Cholesky factorisation failed.
    #[error(
        "{matrix}: not positive definite, the Cholesky pivot {pivot} is {value:e} \
         (smallest eigenvalue {min_eigenvalue:e}); a covariance must have all eigenvalues > 0"
    )]
    NotPositiveDefinite {
        /// Which input.
        matrix: &'static str,
        /// The index of the first non-positive Cholesky pivot.
        pivot: usize,
        /// The pivot value (the squared diagonal of the factor before the square root).
        value: f64,
        /// The smallest eigenvalue of the (symmetrised) matrix.
        min_eigenvalue: f64,
    },
    /// A sigma, variance or precision is zero or negative.
    #[error("{what}[{index}] = {value}; standard deviations, variances and precisions must be > 0")]
    NonPositiveSigma {
        /// Which input ("sigmas", "variances", "precisions", "sigma").
        what: &'static str,
        /// The index of the offending entry.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// A square-root information matrix has a non-zero entry below the diagonal.
    #[error(
        "sqrt_information: entry ({row}, {col}) = {value:e} is below the diagonal; \
         the square-root information must be upper triangular (R with Rᵀ R = Σ⁻¹)"
    )]
    NotUpperTriangular {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The value found.
        value: f64,
    },
    /// A square-root information matrix has a non-positive diagonal entry.
    #[error("sqrt_information: diagonal entry {index} = {value}; it must be > 0")]
    NonPositiveDiagonal {
        /// The diagonal index.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// A dimension does not match (a non-square matrix, a ragged row, a wrong size).
    #[error("{what}: expected dimension {expected}, found {found}")]
    Dimension {
        /// What was measured ("covariance columns", "covariance row 2", ...).
        what: String,
        /// The dimension required.
        expected: usize,
        /// The dimension found.
        found: usize,
    },
    /// The input is empty (a 0×0 matrix, no sigmas, dimension 0).
    #[error("{what}: empty; a noise model needs dimension ≥ 1")]
    Empty {
        /// Which input.
        what: &'static str,
    },
}
