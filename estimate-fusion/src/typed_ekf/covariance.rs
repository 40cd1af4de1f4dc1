//! [`Covariance`]: a fixed-size covariance validated once (finite, symmetric, positive definite),
//! so the [`TypedEkf`](crate::TypedEkf)'s steps take their noise without re-checking it, as the
//! dynamic filter's noise models are validated when they are built.

use nalgebra::{SMatrix, SVector};

use super::{TypedEkfError, finite};

/// The relative tolerance on `|C_ij − C_ji|` (of `max |C|`).
const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// An `N × N` covariance known to be finite, symmetric and positive definite.
///
/// # Example
/// ```
/// use estimate_fusion::typed_ekf::Covariance;
/// use nalgebra::Matrix2;
/// let r = Covariance::from_sigmas([0.5, 0.5])?;
/// assert_eq!(*r.matrix(), Matrix2::identity() * 0.25);
/// assert!(Covariance::new(Matrix2::new(1.0, 2.0, 2.0, 1.0)).is_err()); // indefinite
/// # Ok::<(), estimate_fusion::TypedEkfError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance<const N: usize>(SMatrix<f64, N, N>);

impl<const N: usize> Covariance<N> {
    /// Validates `c`.
    ///
    /// # Errors
    /// [`TypedEkfError::NonFinite`] for a NaN or infinite entry,
    /// [`TypedEkfError::NotPositiveDefinite`] when `c` is not symmetric (to 1e-9 of its largest
    /// entry) or not positive definite (its Cholesky factorisation fails).
    pub fn new(c: SMatrix<f64, N, N>) -> Result<Self, TypedEkfError> {
        const INPUT: &str = "Covariance::new";
        if !finite(c.as_slice()) {
            return Err(TypedEkfError::NonFinite {
                input: INPUT.into(),
                what: "the covariance",
            });
        }
        let tolerance = SYMMETRY_TOLERANCE * c.amax();
        let symmetric =
            (0..N).all(|j| (j + 1..N).all(|i| (c[(i, j)] - c[(j, i)]).abs() <= tolerance));
        if !symmetric || c.cholesky().is_none() {
            return Err(TypedEkfError::NotPositiveDefinite {
                input: INPUT.into(),
                what: "the covariance",
            });
        }
        Ok(Self(c))
    }

    /// The diagonal covariance `diag(σ²)`.
    ///
    /// # Errors
    /// As [`new`](Self::new): every `σ` must be finite and non-zero.
    pub fn from_sigmas(sigmas: [f64; N]) -> Result<Self, TypedEkfError> {
        Self::new(SMatrix::from_diagonal(&SVector::from(
            sigmas.map(|s| s * s),
        )))
    }

    /// The matrix.
    #[must_use]
    pub fn matrix(&self) -> &SMatrix<f64, N, N> {
        &self.0
    }
}
