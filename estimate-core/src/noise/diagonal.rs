//! [`Diagonal`] and [`Isotropic`]: noise models with independent components.

use nalgebra::{DMatrix, DVector};
use smallvec::SmallVec;

use super::{NoiseError, NoiseModel, zeroed_square};

/// Per-component values, inline up to 6 components (every pose and velocity residual), on the
/// heap beyond: building a factor's noise model, and dropping it, then costs no allocation.
type Components = SmallVec<[f64; 6]>;

/// Independent components with standard deviations `σᵢ`: `Σ = diag(σᵢ²)`, `R = diag(1/σᵢ)`.
///
/// # Example
/// ```
/// use estimate_core::{Diagonal, NoiseModel};
/// use nalgebra::dvector;
/// let noise = Diagonal::from_sigmas(&[0.5, 2.0])?;
/// assert!((noise.squared_mahalanobis(&dvector![1.0, 2.0]) - 5.0).abs() < 1e-12);
/// # Ok::<(), estimate_core::NoiseError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Diagonal {
    sigmas: Components,
    inv_sigmas: Components,
}

/// Checks a non-empty slice of finite, strictly positive numbers.
fn check_positive(values: &[f64], what: &'static str) -> Result<(), NoiseError> {
    if values.is_empty() {
        return Err(NoiseError::Empty { what });
    }
    for (index, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(NoiseError::NonFinite {
                matrix: what,
                row: index,
                col: 0,
                value,
            });
        }
        if value <= 0.0 {
            return Err(NoiseError::NonPositiveSigma { what, index, value });
        }
    }
    Ok(())
}

/// Rejects a σ whose variance overflows (σ = 1e200) or whose information overflows (σ = 1e-200).
fn check_square(index: usize, sigma: f64) -> Result<(), NoiseError> {
    let variance = sigma * sigma;
    if !variance.is_finite() {
        return Err(NoiseError::NonFinite {
            matrix: "variances",
            row: index,
            col: 0,
            value: variance,
        });
    }
    let information = 1.0 / variance;
    if !information.is_finite() {
        return Err(NoiseError::NonFinite {
            matrix: "information",
            row: index,
            col: index,
            value: information,
        });
    }
    Ok(())
}

impl Diagonal {
    /// From standard deviations `σᵢ` (GTSAM `Diagonal::Sigmas`).
    ///
    /// # Errors
    /// [`NoiseError::Empty`], [`NoiseError::NonFinite`] or [`NoiseError::NonPositiveSigma`].
    pub fn from_sigmas(sigmas: &[f64]) -> Result<Self, NoiseError> {
        check_positive(sigmas, "sigmas")?;
        Self::from_valid_sigmas(Components::from_slice(sigmas))
    }

    /// From variances `σᵢ²` (GTSAM `Diagonal::Variances`).
    ///
    /// # Errors
    /// As [`from_sigmas`](Self::from_sigmas).
    pub fn from_variances(variances: &[f64]) -> Result<Self, NoiseError> {
        check_positive(variances, "variances")?;
        Self::from_valid_sigmas(variances.iter().map(|v| v.sqrt()).collect())
    }

    /// From precisions `1/σᵢ²` (GTSAM `Diagonal::Precisions`).
    ///
    /// # Errors
    /// As [`from_sigmas`](Self::from_sigmas).
    pub fn from_precisions(precisions: &[f64]) -> Result<Self, NoiseError> {
        check_positive(precisions, "precisions")?;
        Self::from_valid_sigmas(precisions.iter().map(|p| 1.0 / p.sqrt()).collect())
    }

    fn from_valid_sigmas(sigmas: Components) -> Result<Self, NoiseError> {
        for (index, &sigma) in sigmas.iter().enumerate() {
            check_square(index, sigma)?;
        }
        let inv_sigmas = sigmas.iter().map(|s| 1.0 / s).collect();
        Ok(Self { sigmas, inv_sigmas })
    }

    /// The standard deviations `σᵢ`.
    #[must_use]
    pub fn sigmas(&self) -> &[f64] {
        &self.sigmas
    }
}

impl NoiseModel for Diagonal {
    fn dim(&self) -> usize {
        self.sigmas.len()
    }

    fn whiten(&self, r: &mut DVector<f64>) {
        if r.len() != self.dim() {
            r.fill(f64::NAN);
            return;
        }
        for (v, w) in r.iter_mut().zip(&self.inv_sigmas) {
            *v *= w;
        }
    }

    fn whiten_jacobian(&self, j: &mut DMatrix<f64>) {
        if j.nrows() != self.dim() {
            j.fill(f64::NAN);
            return;
        }
        for (i, mut row) in j.row_iter_mut().enumerate() {
            row *= self.inv_sigmas[i];
        }
    }

    fn squared_mahalanobis(&self, r: &DVector<f64>) -> f64 {
        if r.len() != self.dim() {
            return f64::NAN;
        }
        r.iter()
            .zip(self.inv_sigmas.iter())
            .map(|(v, w)| (v * w) * (v * w))
            .sum()
    }

    fn covariance(&self) -> DMatrix<f64> {
        let mut out = DMatrix::zeros(0, 0);
        self.covariance_into(&mut out);
        out
    }

    fn covariance_into(&self, out: &mut DMatrix<f64>) {
        zeroed_square(out, self.dim());
        for (i, s) in self.sigmas.iter().enumerate() {
            out[(i, i)] = s * s;
        }
    }

    fn information(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&DVector::from_iterator(
            self.dim(),
            self.inv_sigmas.iter().map(|w| w * w),
        ))
    }

    fn sqrt_information(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&DVector::from_column_slice(&self.inv_sigmas))
    }
}

/// The same standard deviation `σ` on every component: `Σ = σ² I`.
///
/// # Example
/// ```
/// use estimate_core::{Isotropic, NoiseModel};
/// let noise = Isotropic::from_sigma(3, 0.1)?;
/// assert_eq!(noise.dim(), 3);
/// assert!((noise.covariance()[(2, 2)] - 0.01).abs() < 1e-15);
/// # Ok::<(), estimate_core::NoiseError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Isotropic {
    dim: usize,
    sigma: f64,
}

impl Isotropic {
    /// `dim` components of standard deviation `sigma` (GTSAM `Isotropic::Sigma`).
    ///
    /// # Errors
    /// [`NoiseError::Empty`] for `dim == 0`, [`NoiseError::NonFinite`] or
    /// [`NoiseError::NonPositiveSigma`].
    pub fn from_sigma(dim: usize, sigma: f64) -> Result<Self, NoiseError> {
        if dim == 0 {
            return Err(NoiseError::Empty { what: "dim" });
        }
        check_positive(&[sigma], "sigma")?;
        check_square(0, sigma)?;
        Ok(Self { dim, sigma })
    }

    /// The unit noise model `Σ = I` of dimension `dim` (GTSAM `Unit::Create`).
    ///
    /// # Errors
    /// [`NoiseError::Empty`] for `dim == 0`.
    pub fn unit(dim: usize) -> Result<Self, NoiseError> {
        Self::from_sigma(dim, 1.0)
    }

    /// The standard deviation `σ`.
    #[must_use]
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl NoiseModel for Isotropic {
    fn dim(&self) -> usize {
        self.dim
    }

    fn whiten(&self, r: &mut DVector<f64>) {
        if r.len() != self.dim {
            r.fill(f64::NAN);
            return;
        }
        *r /= self.sigma;
    }

    fn whiten_jacobian(&self, j: &mut DMatrix<f64>) {
        if j.nrows() != self.dim {
            j.fill(f64::NAN);
            return;
        }
        *j /= self.sigma;
    }

    fn squared_mahalanobis(&self, r: &DVector<f64>) -> f64 {
        if r.len() != self.dim {
            return f64::NAN;
        }
        r.norm_squared() / (self.sigma * self.sigma)
    }

    fn covariance(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dim, self.dim) * (self.sigma * self.sigma)
    }

    fn covariance_into(&self, out: &mut DMatrix<f64>) {
        zeroed_square(out, self.dim);
        out.fill_diagonal(self.sigma * self.sigma);
    }

    fn information(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dim, self.dim) / (self.sigma * self.sigma)
    }

    fn sqrt_information(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dim, self.dim) / self.sigma
    }
}
