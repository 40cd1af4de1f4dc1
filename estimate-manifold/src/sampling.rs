//! Random sampling on manifolds with a caller-supplied RNG.
//!
//! [`sample_gaussian`] draws from the concentrated Gaussian `X = μ ⊕ ξ`, `ξ ~ N(0, Σ)` in the
//! tangent space at the mean (Solà et al. 2018, Sec. 7 on uncertainty on manifolds), and
//! [`UniformRotation`] draws rotations from the Haar (uniform) measure.

use nalgebra::{Cholesky, SMatrix, SVector};
use rand::Rng;
use rand::distr::{Distribution, StandardUniform};
use rand_distr::StandardNormal;

use crate::{LieGroup, Manifold, ManifoldError, SO2, SO3};

/// The relative tolerance on `|Σᵢⱼ − Σⱼᵢ|` (relative to the largest entry of `Σ`).
const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// A sample `mean ⊕ (L n)` of the Gaussian with the given tangent-space covariance at `mean`,
/// where `L Lᵀ = covariance` is the Cholesky factor and `n ~ N(0, I)`.
///
/// # Errors
/// [`ManifoldError::NotPositiveDefinite`] when the covariance contains NaN or infinite entries,
/// is not symmetric to a relative `1e-9` (relative to its largest entry), or is not positive
/// definite (the Cholesky factorisation fails; a singular covariance is rejected too).
///
/// # Example
/// ```
/// use estimate_manifold::{sample_gaussian, LieGroup, SO3};
/// use estimate_manifold::nalgebra::Matrix3;
/// use rand::SeedableRng;
///
/// let mut rng = rand::rngs::StdRng::seed_from_u64(7);
/// let x = sample_gaussian(&SO3::identity(), &(Matrix3::identity() * 1e-4), &mut rng)?;
/// assert!(x.log().norm() < 0.1);
/// # Ok::<(), estimate_manifold::ManifoldError>(())
/// ```
pub fn sample_gaussian<M: Manifold<D>, R: Rng + ?Sized, const D: usize>(
    mean: &M,
    covariance: &SMatrix<f64, D, D>,
    rng: &mut R,
) -> Result<M, ManifoldError> {
    let l = cholesky_factor(covariance)?;
    let n = SVector::<f64, D>::from_fn(|_, _| StandardNormal.sample(rng));
    Ok(mean.plus(&(l * n)))
}

/// Validates a covariance and returns its lower Cholesky factor.
fn cholesky_factor<const D: usize>(
    covariance: &SMatrix<f64, D, D>,
) -> Result<SMatrix<f64, D, D>, ManifoldError> {
    if let Some(v) = covariance.iter().find(|v| !v.is_finite()) {
        return Err(ManifoldError::NotPositiveDefinite {
            reason: format!("entry {v} is not finite"),
        });
    }
    let scale = covariance.amax();
    for i in 0..D {
        for j in (i + 1)..D {
            let diff = (covariance[(i, j)] - covariance[(j, i)]).abs();
            if diff > SYMMETRY_TOLERANCE * scale {
                return Err(ManifoldError::NotPositiveDefinite {
                    reason: format!(
                        "not symmetric: entries ({i}, {j}) and ({j}, {i}) differ by {diff:e}"
                    ),
                });
            }
        }
    }
    let symmetric = (covariance + covariance.transpose()) * 0.5;
    Cholesky::new(symmetric)
        .map(|c| c.l())
        .ok_or_else(|| ManifoldError::NotPositiveDefinite {
            reason: "Cholesky factorisation failed (not positive definite)".to_owned(),
        })
}

/// Rotation groups with a uniform (Haar-measure) distribution.
pub trait UniformRotation: Sized {
    /// A rotation drawn uniformly at random.
    fn sample_uniform<R: Rng + ?Sized>(rng: &mut R) -> Self;
}

impl UniformRotation for SO3 {
    /// Shoemake's method (K. Shoemake, "Uniform random rotations", Graphics Gems III, 1992):
    /// with `u₁, u₂, u₃ ~ U[0, 1)`,
    /// `q = (√(1−u₁) sin 2πu₂, √(1−u₁) cos 2πu₂, √u₁ sin 2πu₃, √u₁ cos 2πu₃)` is uniform on the
    /// unit 3-sphere, hence its rotation is uniform on SO(3).
    fn sample_uniform<R: Rng + ?Sized>(rng: &mut R) -> Self {
        let u1: f64 = StandardUniform.sample(rng);
        let u2: f64 = StandardUniform.sample(rng);
        let u3: f64 = StandardUniform.sample(rng);
        let tau = core::f64::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        let (s2, c2) = (tau * u2).sin_cos();
        let (s3, c3) = (tau * u3).sin_cos();
        // (x, y, z, w) = (a s₂, a c₂, b s₃, b c₃); the norm is one up to rounding.
        SO3::from_quaternion_wxyz_normalize(b * c3, a * s2, a * c2, b * s3)
            .unwrap_or_else(|_| SO3::identity())
    }
}

impl UniformRotation for SO2 {
    /// An angle uniform in `[−π, π)`.
    fn sample_uniform<R: Rng + ?Sized>(rng: &mut R) -> Self {
        let u: f64 = StandardUniform.sample(rng);
        SO2::from_angle(core::f64::consts::TAU * u - core::f64::consts::PI)
    }
}
