//! Errors of the manifold crate.

/// A value that cannot be turned into a group element.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ManifoldError {
    /// A parameter is NaN or infinite.
    #[error("{what}: expected finite numbers, found {value}")]
    NonFinite {
        /// Which parameter (e.g. "quaternion w").
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A quaternion whose norm is too far from one to be a rotation.
    #[error(
        "quaternion norm {norm} is not 1 (tolerance {tolerance}); normalise it or use the `_normalize` constructor"
    )]
    NotUnitQuaternion {
        /// The norm found.
        norm: f64,
        /// The accepted deviation from 1.
        tolerance: f64,
    },
    /// A matrix that is not a rotation (not orthonormal or determinant not +1).
    #[error("matrix is not a rotation: {reason}")]
    NotRotation {
        /// What failed (orthogonality residual or determinant).
        reason: String,
    },
    /// A dimension mismatch when crossing from dynamic to static sizes.
    #[error("expected a {expected}-dimensional tangent vector, found {found}")]
    Dimension {
        /// The dimension the manifold has.
        expected: usize,
        /// The length supplied.
        found: usize,
    },
    /// A covariance that is not symmetric positive definite (or contains NaN).
    #[error("covariance is not symmetric positive definite: {reason}")]
    NotPositiveDefinite {
        /// What failed.
        reason: String,
    },
    /// Two erased manifold values of different types were combined.
    #[error("type mismatch: expected {expected}, found {found}")]
    TypeMismatch {
        /// The type name expected.
        expected: &'static str,
        /// The type name found.
        found: &'static str,
    },
}
