//! Covariance intersection (Julier & Uhlmann 1997): a consistent fusion of estimates whose
//! cross-correlation is unknown.
//!
//! `P⁻¹ = Σ ωᵢ Pᵢ⁻¹`, `x = P Σ ωᵢ Pᵢ⁻¹ xᵢ`, with weights `ω` on the simplex (`ωᵢ ≥ 0`,
//! `Σ ωᵢ = 1`) chosen to minimise `tr P` or `det P` ([`Criterion`]). For any weights on the
//! simplex and *any* actual cross-covariances, `P` bounds the true error covariance
//! (`P − cov[x − x_true] ⪰ 0`), which the tests check on random joint covariances.
//!
//! The optimisation: both criteria are convex in `ω` (`tr (Σ ωᵢ Iᵢ)⁻¹` and
//! `−log det Σ ωᵢ Iᵢ`, with `log det` used for the determinant). For two sources a golden-section
//! search over `ω₁ ∈ [0, 1]`; for N sources a pairwise coordinate descent on the simplex: each
//! sweep visits every pair `(i, j)` and redistributes their combined weight `s = ωᵢ + ωⱼ` by a
//! golden-section search over `t` in `ωᵢ = t s`, `ωⱼ = (1 − t) s` (which stays on the simplex),
//! until a sweep improves the criterion by less than a relative `1e-12` or after 100 sweeps.
//! All inverses are Cholesky solves.

use nalgebra::{DMatrix, DVector};

use crate::blue::{
    FusionError, check_finite_vector, check_shape, cholesky, spd_inverse, symmetrise,
};

/// What the weights minimise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// `tr P` (the usual choice: the mean squared error bound).
    #[default]
    Trace,
    /// `det P` (the volume of the uncertainty ellipsoid; minimised as `log det P`).
    Determinant,
}

/// A covariance-intersection result.
#[derive(Debug, Clone, PartialEq)]
pub struct Intersection {
    /// The fused estimate.
    pub mean: DVector<f64>,
    /// The consistent covariance bound `P`.
    pub covariance: DMatrix<f64>,
    /// The weights `ω` (on the simplex), one per source.
    pub weights: Vec<f64>,
}

const GOLDEN_TOLERANCE: f64 = 1e-10;
const MAX_SWEEPS: usize = 100;

struct Sources {
    information: Vec<DMatrix<f64>>,
    information_mean: Vec<DVector<f64>>,
    n: usize,
}

impl Sources {
    fn new(sources: &[(DVector<f64>, DMatrix<f64>)]) -> Result<Self, FusionError> {
        let (first, _) = sources.first().ok_or(FusionError::Empty)?;
        let n = first.len();
        let mut information = Vec::with_capacity(sources.len());
        let mut information_mean = Vec::with_capacity(sources.len());
        for (x, p) in sources {
            if x.len() != n {
                return Err(FusionError::Dimension {
                    what: "estimate",
                    expected: format!("length {n} (that of the first estimate)"),
                    found: format!("length {}", x.len()),
                });
            }
            check_finite_vector(x, "estimate")?;
            check_shape(p, n, n, "source covariance")?;
            let chol = cholesky(p, "source covariance")?;
            information.push(symmetrise(&chol.solve(&DMatrix::identity(n, n))));
            information_mean.push(chol.solve(x));
        }
        Ok(Self {
            information,
            information_mean,
            n,
        })
    }

    fn information_at(&self, w: &[f64]) -> DMatrix<f64> {
        let mut info = DMatrix::zeros(self.n, self.n);
        for (wi, ii) in w.iter().zip(&self.information) {
            if *wi > 0.0 {
                info += ii * *wi;
            }
        }
        info
    }

    /// The criterion at `w` (∞ if the information is not positive definite).
    fn cost(&self, w: &[f64], criterion: Criterion) -> f64 {
        let Some(chol) = symmetrise(&self.information_at(w)).cholesky() else {
            return f64::INFINITY;
        };
        match criterion {
            // tr P = tr (info⁻¹).
            Criterion::Trace => chol.solve(&DMatrix::identity(self.n, self.n)).trace(),
            // log det P = −log det info = −2 Σ log Lᵢᵢ.
            Criterion::Determinant => -2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>(),
        }
    }
}

/// The minimiser of a unimodal `f` on `[0, 1]` by golden-section search (endpoints included).
fn golden_section(mut f: impl FnMut(f64) -> f64) -> f64 {
    let inv_phi = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut x1 = hi - inv_phi * (hi - lo);
    let mut x2 = lo + inv_phi * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    while hi - lo > GOLDEN_TOLERANCE {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - inv_phi * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + inv_phi * (hi - lo);
            f2 = f(x2);
        }
    }
    let mid = 0.5 * (lo + hi);
    // The optimum may sit on the boundary (one source dominates).
    [(0.0, f(0.0)), (1.0, f(1.0)), (mid, f(mid))]
        .into_iter()
        .fold((mid, f64::INFINITY), |best, (t, v)| if v < best.1 { (t, v) } else { best })
        .0
}

/// The CI weights for `sources` (`(xᵢ, Pᵢ)` pairs) minimising `criterion`, by golden-section
/// search (two sources) or pairwise coordinate descent (N sources), see the module doc.
fn optimal_weights(sources: &Sources, criterion: Criterion) -> Vec<f64> {
    let count = sources.information.len();
    let mut w = vec![1.0 / count as f64; count];
    if count == 1 {
        return w;
    }
    let mut cost = sources.cost(&w, criterion);
    for _ in 0..MAX_SWEEPS {
        let before = cost;
        for i in 0..count {
            for j in (i + 1)..count {
                let s = w[i] + w[j];
                if s <= 0.0 {
                    continue;
                }
                let mut trial = w.clone();
                let t = golden_section(|t| {
                    trial[i] = t * s;
                    trial[j] = (1.0 - t) * s;
                    sources.cost(&trial, criterion)
                });
                let mut candidate = w.clone();
                candidate[i] = t * s;
                candidate[j] = (1.0 - t) * s;
                let c = sources.cost(&candidate, criterion);
                if c <= cost {
                    w = candidate;
                    cost = c;
                }
            }
        }
        if count == 2 || (before - cost).abs() <= 1e-12 * before.abs().max(1e-300) {
            break;
        }
    }
    w
}

/// Fuses `(xᵢ, Pᵢ)` of unknown cross-correlation by covariance intersection with the weights
/// minimising `criterion` (see the module doc).
///
/// # Errors
/// [`FusionError::Empty`], [`FusionError::Dimension`], [`FusionError::NonFinite`],
/// [`FusionError::NotPositiveDefinite`] for a source covariance.
///
/// # Example
/// ```
/// use estimate_fusion::covariance_intersection::{intersect, Criterion};
/// use nalgebra::{DMatrix, DVector};
///
/// // Two sensors each precise along a different axis.
/// let a = (DVector::from_vec(vec![1.0, 0.0]), DMatrix::from_diagonal(&DVector::from_vec(vec![0.1, 4.0])));
/// let b = (DVector::from_vec(vec![1.2, 0.3]), DMatrix::from_diagonal(&DVector::from_vec(vec![4.0, 0.1])));
/// let ci = intersect(&[a, b], Criterion::Trace)?;
/// assert!((ci.weights[0] - 0.5).abs() < 1e-6); // symmetric problem
/// assert!(ci.covariance[(0, 0)] < 4.0 && ci.covariance[(1, 1)] < 4.0);
/// # Ok::<(), estimate_fusion::FusionError>(())
/// ```
pub fn intersect(
    sources: &[(DVector<f64>, DMatrix<f64>)],
    criterion: Criterion,
) -> Result<Intersection, FusionError> {
    let prepared = Sources::new(sources)?;
    let weights = optimal_weights(&prepared, criterion);
    intersect_prepared(&prepared, weights)
}

/// Covariance intersection with given weights (`ωᵢ ≥ 0`, normalised to sum 1).
///
/// # Errors
/// As [`intersect`], and [`FusionError::Invalid`] for negative, non-finite or all-zero weights,
/// or a weight count different from the source count.
pub fn intersect_with_weights(
    sources: &[(DVector<f64>, DMatrix<f64>)],
    weights: &[f64],
) -> Result<Intersection, FusionError> {
    let prepared = Sources::new(sources)?;
    if weights.len() != sources.len() {
        return Err(FusionError::Invalid {
            what: "weights",
            message: format!("one per source ({}), got {}", sources.len(), weights.len()),
        });
    }
    let sum: f64 = weights.iter().sum();
    if weights.iter().any(|w| !w.is_finite() || *w < 0.0) || sum <= 0.0 || !sum.is_finite() {
        return Err(FusionError::Invalid {
            what: "weights",
            message: "non-negative finite weights with a positive sum".into(),
        });
    }
    intersect_prepared(&prepared, weights.iter().map(|w| w / sum).collect())
}

fn intersect_prepared(sources: &Sources, weights: Vec<f64>) -> Result<Intersection, FusionError> {
    let info = symmetrise(&sources.information_at(&weights));
    let covariance = spd_inverse(&info, "CI information Σ ωᵢ Pᵢ⁻¹")?;
    let mut eta = DVector::zeros(sources.n);
    for (wi, ei) in weights.iter().zip(&sources.information_mean) {
        eta += ei * *wi;
    }
    let mean = &covariance * eta;
    Ok(Intersection {
        mean,
        covariance,
        weights,
    })
}
