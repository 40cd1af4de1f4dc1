//! Normalised estimation error squared (Bar-Shalom, Li & Kirubarajan 2001, §5.4.2): for each pose
//! with a covariance `P`, `ε = eᵀ P⁻¹ e` with `e = ref ⊖ est = Log(est⁻¹ · ref)` in the SE(3)
//! tangent `(ρ, φ)` at the estimate (the convention the covariances are stored in). A consistent
//! estimator has `E[ε] = d`; the mean over `N` poses times `N` is `χ²_{N d}` for independent errors,
//! so the two-sided 95% acceptance interval of the mean is
//! `[χ²_{Nd}(0.025) / N, χ²_{Nd}(0.975) / N]`.
//!
//! The selectable dof are marginals of the same tangent Gaussian: the full 6, the translation
//! components `ρ` (3), or the planar `(ρx, ρy, φz)` (3) that [`Trajectory::from_se2`] fills.

use estimate_manifold::{LieGroup, SE3};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::chi2::chi2_quantile;
use super::{MetricsError, associate};
use crate::Trajectory;

/// Which components of the tangent error enter the NEES.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NeesDof {
    /// All six `(ρ, φ)` components.
    #[default]
    Full,
    /// The translation components `ρ` (indices 0-2) and their covariance block.
    Position,
    /// The planar components `(ρx, ρy, φz)` (indices 0, 1, 5), i.e. SE(2)'s `(x, y, θ)`.
    Planar,
}

impl NeesDof {
    /// The tangent indices used.
    #[must_use]
    pub fn indices(self) -> &'static [usize] {
        match self {
            NeesDof::Full => &[0, 1, 2, 3, 4, 5],
            NeesDof::Position => &[0, 1, 2],
            NeesDof::Planar => &[0, 1, 5],
        }
    }

    /// The number of degrees of freedom.
    #[must_use]
    pub fn dof(self) -> usize {
        self.indices().len()
    }
}

/// The NEES of an estimate with covariances against a reference.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Nees {
    /// Per associated pose `ε_i`.
    pub per_pose: Vec<f64>,
    /// The stamps of the estimate poses used.
    pub stamps: Vec<f64>,
    /// The mean NEES.
    pub mean: f64,
    /// Degrees of freedom per pose.
    pub dof: usize,
    /// The two-sided 95% interval of the mean for a consistent estimator.
    pub bounds: (f64, f64),
    /// Whether `mean` lies inside `bounds`.
    pub consistent: bool,
}

/// The two-sided 95% bounds of the mean NEES over `n` poses of `dof` degrees of freedom:
/// `(χ²_{n·dof}(0.025) / n, χ²_{n·dof}(0.975) / n)`.
#[must_use]
pub fn nees_bounds(n: usize, dof: usize) -> (f64, f64) {
    let k = (n * dof) as f64;
    let nf = n as f64;
    (chi2_quantile(k, 0.025) / nf, chi2_quantile(k, 0.975) / nf)
}

/// `ε = eᵀ P⁻¹ e` on the chosen components of `e = reference ⊖ estimate`, `P` the estimate's
/// covariance in its tangent.
///
/// # Errors
/// [`MetricsError::SingularCovariance`] when the selected block is not positive definite.
pub fn nees_single(
    reference: &SE3,
    estimate: &SE3,
    covariance: &nalgebra::Matrix6<f64>,
    dof: NeesDof,
    index: usize,
) -> Result<f64, MetricsError> {
    let e = estimate.between(reference).log();
    let idx = dof.indices();
    let m = idx.len();
    let ev = DVector::from_iterator(m, idx.iter().map(|&i| e[i]));
    let p = DMatrix::from_fn(m, m, |a, b| covariance[(idx[a], idx[b])]);
    let chol = p
        .cholesky()
        .ok_or(MetricsError::SingularCovariance { index })?;
    let x = chol.solve(&ev);
    Ok(ev.dot(&x))
}

/// The NEES of `estimate` (which must carry covariances) against `reference`, associated by time
/// like the other metrics (no alignment: NEES needs both in the same frame).
///
/// # Errors
/// [`MetricsError::MissingCovariances`], the association errors, and
/// [`MetricsError::SingularCovariance`].
pub fn nees(
    reference: &Trajectory,
    estimate: &Trajectory,
    dof: NeesDof,
    max_time_diff: f64,
) -> Result<Nees, MetricsError> {
    let covs = estimate
        .covariances
        .as_ref()
        .filter(|c| c.len() == estimate.len())
        .ok_or(MetricsError::MissingCovariances)?;
    let assoc = associate(&reference.stamps, &estimate.stamps, max_time_diff, 0.0)?;
    let mut per_pose = Vec::with_capacity(assoc.len());
    let mut stamps = Vec::with_capacity(assoc.len());
    for (&ir, &ie) in assoc.reference.iter().zip(&assoc.estimate) {
        per_pose.push(nees_single(
            &reference.poses[ir],
            &estimate.poses[ie],
            &covs[ie],
            dof,
            ie,
        )?);
        stamps.push(estimate.stamps[ie]);
    }
    let n = per_pose.len();
    let mean = per_pose.iter().sum::<f64>() / n as f64;
    let bounds = nees_bounds(n, dof.dof());
    Ok(Nees {
        per_pose,
        stamps,
        mean,
        dof: dof.dof(),
        bounds,
        consistent: mean >= bounds.0 && mean <= bounds.1,
    })
}
