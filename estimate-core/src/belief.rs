//! [`Belief`]: a Gaussian belief on a manifold, a mean and a covariance in its tangent space.

use estimate_manifold::Manifold;
use nalgebra::{DMatrix, SMatrix, SVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::NoiseError;
use crate::noise::validate_spd;

/// The concentrated Gaussian `X = μ ⊕ ξ`, `ξ ~ N(0, Σ)`, on a manifold of tangent dimension `D`:
/// a mean `μ` and a covariance `Σ` in the tangent space at `μ` (right perturbations, in the
/// tangent order of DESIGN: `(x, y, θ)` for SE(2), `(ρ, φ)` for SE(3)); Solà et al. 2018, Sec. 7.
///
/// The covariance is validated once (finite, symmetric to `1e-9` relative, positive definite) and
/// its Cholesky factor kept, so [`mahalanobis_squared`](Self::mahalanobis_squared) and
/// [`sample`](Self::sample) cannot fail.
///
/// # Example
/// ```
/// use estimate_core::Belief;
/// use estimate_manifold::{LieGroup, SE2};
/// use nalgebra::Matrix3;
///
/// let belief = Belief::new(SE2::identity(), Matrix3::from_diagonal(&[0.04, 0.04, 0.01].into()))?;
/// // 0.2 m along x is one standard deviation.
/// let d2 = belief.mahalanobis_squared(&SE2::new(0.2, 0.0, 0.0));
/// assert!((d2 - 1.0).abs() < 1e-9);
///
/// // A covariance with a negative eigenvalue is rejected.
/// assert!(Belief::new(SE2::identity(), -Matrix3::identity()).is_err());
/// # Ok::<(), estimate_core::NoiseError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Belief<M, const D: usize> {
    mean: M,
    covariance: SMatrix<f64, D, D>,
    /// Lower Cholesky factor, `Σ = L Lᵀ`.
    cholesky: SMatrix<f64, D, D>,
}

impl<M: Manifold<D>, const D: usize> Belief<M, D> {
    /// The belief of mean `mean` and tangent-space covariance `covariance`; the covariance is
    /// stored symmetrised.
    ///
    /// # Errors
    /// [`NoiseError::NonFinite`], [`NoiseError::NotSymmetric`] (beyond `1e-9` relative to the
    /// largest entry), [`NoiseError::NotPositiveDefinite`], or [`NoiseError::Empty`] for `D = 0`.
    pub fn new(mean: M, covariance: SMatrix<f64, D, D>) -> Result<Self, NoiseError> {
        let (sym, l) = validate_spd(
            &DMatrix::from_column_slice(D, D, covariance.as_slice()),
            "covariance",
        )?;
        Ok(Self {
            mean,
            covariance: SMatrix::from_column_slice(sym.as_slice()),
            cholesky: SMatrix::from_column_slice(l.as_slice()),
        })
    }

    /// The mean `μ`.
    #[must_use]
    pub fn mean(&self) -> &M {
        &self.mean
    }

    /// The covariance `Σ` in the tangent space at the mean.
    #[must_use]
    pub fn covariance(&self) -> &SMatrix<f64, D, D> {
        &self.covariance
    }

    /// The lower Cholesky factor `L` of the covariance, `Σ = L Lᵀ`.
    #[must_use]
    pub fn cholesky_factor(&self) -> &SMatrix<f64, D, D> {
        &self.cholesky
    }

    /// The information matrix `Σ⁻¹`.
    #[must_use]
    pub fn information(&self) -> SMatrix<f64, D, D> {
        let mut l_inv = SMatrix::<f64, D, D>::identity();
        for c in 0..D {
            let col = self.forward_substitute(&l_inv.column(c).into_owned());
            l_inv.set_column(c, &col);
        }
        let info = l_inv.transpose() * l_inv;
        (info + info.transpose()) * 0.5
    }

    /// The mean and the covariance.
    #[must_use]
    pub fn into_parts(self) -> (M, SMatrix<f64, D, D>) {
        (self.mean, self.covariance)
    }

    /// The squared Mahalanobis distance `ξᵀ Σ⁻¹ ξ` of `x`, with `ξ = x ⊖ μ`.
    #[must_use]
    pub fn mahalanobis_squared(&self, x: &M) -> f64 {
        self.forward_substitute(&x.minus(&self.mean)).norm_squared()
    }

    /// A sample `μ ⊕ (L n)`, `n ~ N(0, I)` — the same draw, for the same RNG state, as
    /// [`estimate_manifold::sample_gaussian`] with this mean and covariance.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> M {
        let n = SVector::<f64, D>::from_fn(|_, _| StandardNormal.sample(rng));
        self.mean.plus(&(self.cholesky * n))
    }

    /// `L⁻¹ v` by forward substitution (the diagonal of `L` is positive by construction).
    fn forward_substitute(&self, v: &SVector<f64, D>) -> SVector<f64, D> {
        let l = &self.cholesky;
        let mut y = SVector::<f64, D>::zeros();
        for i in 0..D {
            let mut s = v[i];
            for k in 0..i {
                s -= l[(i, k)] * y[k];
            }
            y[i] = s / l[(i, i)];
        }
        y
    }
}
