//! Two-source correlated probabilistic fusion: Mirats Tur & Albores Borja 2007, Sec. III,
//! eqs. 6-14, and its extension to a partial-state measurement.
//!
//! Two estimates of the same state: `P^od` (odometry) with `A = cov[P^od]`, `P^gps` with
//! `C = cov[P^gps]`, and their cross-covariance `B = cov[P^od, P^gps]`. The joint Gaussian (eq. 6)
//! is factored with the block identity (eq. 7) into two independent factors: `P^gps` with `C`,
//! and the *conditioned* odometry `P̃^od` (eq. 9) with `Ã = A − B C⁻¹ Bᵀ` (eq. 10). Maximising
//! their product gives the fused estimate `P^f = P^od + G (P^gps − P^od)` (eq. 11) with the gain
//! `G = I − (C⁻¹ + Mᵀ Ã⁻¹ M)⁻¹ Mᵀ Ã⁻¹`, `M = I − B C⁻¹` (eqs. 12-13), and the covariance of
//! eq. 14 (*derived*, see [`fused_covariance`]). With `B = 0` the gain is the Kalman gain
//! `A (A + C)⁻¹` (the paper's remark after eq. 14); in general it equals the Bar-Shalom–Campo
//! gain `(A − B)(A + C − B − Bᵀ)⁻¹` and the result is the two-source BLUE of
//! [`crate::blue::fuse`] (all three checked in the tests).
//!
//! # Partial-state measurements (*derived*)
//!
//! A GNSS fix observes `h(X)` (the position of a planar pose), not the full state. Linearising
//! `h(X ⊕ δ) ≈ h(X) + H δ` at the odometry estimate, the pair (odometry error `e^od`, GNSS error
//! `e^gps`) with joint covariance `[[A, B], [Bᵀ, C]]` (now `B = cov[e^od, e^gps]` is `n × m`)
//! is the stacked observation `[P^od; z] = [I; H] x + e`, whose BLUE
//! `x̂ = (Hₛᵀ Σ⁻¹ Hₛ)⁻¹ Hₛᵀ Σ⁻¹ [P^od; z]` (with `Hₛ = [I; H]`) can be written in gain form as
//!
//! ```text
//! S = H A Hᵀ + C − H B − Bᵀ Hᵀ            (cov of the innovation ν = z − h(P^od))
//! K = (A Hᵀ − B) S⁻¹                       (eqs. 12-13 for H ≠ I: Bar-Shalom–Campo form)
//! P^f = P^od ⊕ K ν                         (eq. 11)
//! cov[P^f] = A − K (A Hᵀ − B)ᵀ − (A Hᵀ − B) Kᵀ + K S Kᵀ       (eq. 14)
//! ```
//!
//! from `e^f = (I − K H) e^od + K e^gps`; with `H = I` these are eqs. 11-14 exactly, with
//! `B = 0` the EKF update. [`fuse_observed`] implements it; the tests check it against the
//! general stacked BLUE [`crate::blue::fuse_observed`].

use nalgebra::{DMatrix, DVector};

use crate::blue::{
    FusionError, check_finite_matrix, check_finite_vector, check_shape, cholesky, spd_inverse,
    symmetrise,
};

/// The result of a two-source fusion: `P^f`, `cov[P^f]` and the gain used.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrelatedFusion {
    /// The fused estimate `P^f` (eq. 11).
    pub mean: DVector<f64>,
    /// Its covariance `cov[P^f]` (eq. 14).
    pub covariance: DMatrix<f64>,
    /// The gain `G` (eq. 12).
    pub gain: DMatrix<f64>,
}

fn check_blocks(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<(), FusionError> {
    let n = a.nrows();
    check_shape(a, n, n, "odometry covariance A")?;
    check_shape(c, n, n, "GNSS covariance C")?;
    check_shape(b, n, n, "cross-covariance B")?;
    check_finite_matrix(b, "cross-covariance B")?;
    check_finite_matrix(a, "odometry covariance A")?;
    check_finite_matrix(c, "GNSS covariance C")
}

/// `Ã = cov[P̃^od] = A − B C⁻¹ Bᵀ` — Mirats Tur & Albores Borja 2007, eq. 10 (the Schur
/// complement of `C` in the joint covariance; positive definite iff the joint one is).
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`], [`FusionError::NotPositiveDefinite`]
/// for `C`.
pub fn conditioned_covariance(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<DMatrix<f64>, FusionError> {
    check_blocks(a, b, c)?;
    let c_chol = cholesky(c, "GNSS covariance C")?;
    // B C⁻¹ Bᵀ = B (C⁻¹ Bᵀ).
    Ok(symmetrise(&(a - b * c_chol.solve(&b.transpose()))))
}

/// `P̃^od = P^od + B C⁻¹ (P^f − P^gps)` — Mirats Tur & Albores Borja 2007, eq. 9: the odometry
/// estimate conditioned on the GNSS error, independent of it, of covariance
/// [`conditioned_covariance`].
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`], [`FusionError::NotPositiveDefinite`]
/// for `C`.
pub fn conditioned_estimate(
    p_od: &DVector<f64>,
    p_gps: &DVector<f64>,
    p_f: &DVector<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<DVector<f64>, FusionError> {
    let n = p_od.len();
    check_shape(b, n, n, "cross-covariance B")?;
    check_shape(c, n, n, "GNSS covariance C")?;
    if p_gps.len() != n || p_f.len() != n {
        return Err(FusionError::Dimension {
            what: "estimate",
            expected: format!("length {n}"),
            found: format!("lengths {} and {}", p_gps.len(), p_f.len()),
        });
    }
    check_finite_matrix(b, "cross-covariance B")?;
    let c_chol = cholesky(c, "GNSS covariance C")?;
    Ok(p_od + b * c_chol.solve(&(p_f - p_gps)))
}

/// The fusion gain `G = I − (C⁻¹ + Mᵀ Ã⁻¹ M)⁻¹ Mᵀ Ã⁻¹` with `M = I − B C⁻¹` — Mirats Tur &
/// Albores Borja 2007, eqs. 12-13 (`Ã` of eq. 10). Computed with Cholesky solves: `C⁻¹` and
/// `Ã⁻¹ M` from the factors of `C` and `Ã`, the outer inverse as a solve with the factor of
/// `N = C⁻¹ + Mᵀ Ã⁻¹ M`.
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`], [`FusionError::NotPositiveDefinite`]
/// for `C`, `Ã` (the joint covariance is not positive definite) or `N`.
pub fn gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<DMatrix<f64>, FusionError> {
    check_blocks(a, b, c)?;
    let n = a.nrows();
    let identity = DMatrix::<f64>::identity(n, n);
    let c_inv = spd_inverse(c, "GNSS covariance C")?;
    let a_tilde = conditioned_covariance(a, b, c)?;
    let a_tilde_chol = cholesky(&a_tilde, "conditioned covariance Ã (eq. 10)")?;
    let m = &identity - b * &c_inv; // eq. 13
    // Mᵀ Ã⁻¹ = (Ã⁻¹ M)ᵀ since Ã is symmetric.
    let mt_at_inv = a_tilde_chol.solve(&m).transpose();
    let normal = symmetrise(&(&c_inv + &mt_at_inv * &m));
    let normal_chol = cholesky(&normal, "C⁻¹ + Mᵀ Ã⁻¹ M (eq. 12)")?;
    Ok(identity - normal_chol.solve(&mt_at_inv)) // eq. 12
}

/// The Bar-Shalom–Campo gain `(A − B)(A + C − B − Bᵀ)⁻¹`, the textbook form of the same BLUE
/// (Bar-Shalom & Campo 1986); used to check [`gain`].
///
/// # Errors
/// As [`gain`]; [`FusionError::NotPositiveDefinite`] when `A + C − B − Bᵀ` is not.
pub fn bar_shalom_campo_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<DMatrix<f64>, FusionError> {
    check_blocks(a, b, c)?;
    let s = symmetrise(&(a + c - b - b.transpose()));
    let s_chol = cholesky(&s, "A + C − B − Bᵀ")?;
    // G = (A − B) S⁻¹ ⇔ Gᵀ = S⁻¹ (A − B)ᵀ.
    Ok(s_chol.solve(&(a - b).transpose()).transpose())
}

/// `cov[P^f] = A + G (B − A)ᵀ + (B − A) Gᵀ + G (A + C − B − Bᵀ) Gᵀ` — Mirats Tur & Albores Borja
/// 2007, eq. 14 (*derived*: the extracted text is garbled; this is `cov[(I − G) P^od + G P^gps]`
/// and matches the extracted pieces). Valid for any gain `G`, so it also gives the *true*
/// covariance of a suboptimal fusion (e.g. the naive Kalman gain applied to correlated data).
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`].
pub fn fused_covariance(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    g: &DMatrix<f64>,
) -> Result<DMatrix<f64>, FusionError> {
    check_blocks(a, b, c)?;
    check_shape(g, a.nrows(), a.nrows(), "gain G")?;
    check_finite_matrix(g, "gain G")?;
    let b_minus_a = b - a;
    let s = a + c - b - b.transpose();
    Ok(symmetrise(
        &(a + g * b_minus_a.transpose() + &b_minus_a * g.transpose() + g * s * g.transpose()),
    ))
}

/// Fuses two correlated estimates of the same state — Mirats Tur & Albores Borja 2007, eqs. 11
/// (`P^f = P^od + G (P^gps − P^od)`), 12-13 (the gain, [`gain`]) and 14 (the covariance,
/// [`fused_covariance`]).
///
/// # Errors
/// As [`gain`]; [`FusionError::Dimension`] / [`FusionError::NonFinite`] for the estimates.
///
/// # Example
/// ```
/// use estimate_fusion::correlated;
/// use nalgebra::{DMatrix, DVector};
///
/// let a = DMatrix::from_diagonal(&DVector::from_vec(vec![0.5, 0.5, 0.02])); // odometry
/// let c = DMatrix::from_diagonal(&DVector::from_vec(vec![0.16, 0.16, 0.1])); // GNSS
/// let b = DMatrix::from_diagonal(&DVector::from_vec(vec![0.05, 0.05, 0.0])); // correlated
/// let p_od = DVector::from_vec(vec![10.0, 5.0, 0.3]);
/// let p_gps = DVector::from_vec(vec![10.4, 4.8, 0.35]);
///
/// let fused = correlated::fuse(&p_od, &a, &p_gps, &c, &b)?;
/// // It is the Bar-Shalom–Campo BLUE, and more certain than either source.
/// let bsc = correlated::bar_shalom_campo_gain(&a, &b, &c)?;
/// assert!((&fused.gain - bsc).norm() < 1e-12);
/// assert!(fused.covariance[(0, 0)] < 0.16);
/// // Ignoring B would claim a smaller (overconfident) variance than the correct one.
/// let naive = correlated::fuse(&p_od, &a, &p_gps, &c, &DMatrix::zeros(3, 3))?;
/// assert!(naive.covariance[(0, 0)] < fused.covariance[(0, 0)]);
/// # Ok::<(), estimate_fusion::FusionError>(())
/// ```
pub fn fuse(
    p_od: &DVector<f64>,
    a: &DMatrix<f64>,
    p_gps: &DVector<f64>,
    c: &DMatrix<f64>,
    b: &DMatrix<f64>,
) -> Result<CorrelatedFusion, FusionError> {
    let n = a.nrows();
    if p_od.len() != n || p_gps.len() != n {
        return Err(FusionError::Dimension {
            what: "estimate",
            expected: format!("length {n}"),
            found: format!("lengths {} and {}", p_od.len(), p_gps.len()),
        });
    }
    check_finite_vector(p_od, "odometry estimate")?;
    check_finite_vector(p_gps, "GNSS estimate")?;
    let g = gain(a, b, c)?;
    let mean = p_od + &g * (p_gps - p_od); // eq. 11
    let covariance = fused_covariance(a, b, c, &g)?; // eq. 14
    Ok(CorrelatedFusion {
        mean,
        covariance,
        gain: g,
    })
}

/// A correlated update from a partial-state measurement (see the module doc): the tangent
/// step `K ν`, the fused covariance and the gain.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedFusion {
    /// The correction `K ν` to apply to the odometry estimate (`P^f = P^od ⊕ K ν`).
    pub step: DVector<f64>,
    /// `cov[P^f]` in the tangent space of the odometry estimate.
    pub covariance: DMatrix<f64>,
    /// The gain `K = (A Hᵀ − B) S⁻¹` (`n × m`).
    pub gain: DMatrix<f64>,
    /// The innovation covariance `S = H A Hᵀ + C − H B − Bᵀ Hᵀ` (`m × m`).
    pub innovation_covariance: DMatrix<f64>,
}

fn check_observed(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    h: &DMatrix<f64>,
) -> Result<(), FusionError> {
    let n = a.nrows();
    let m = c.nrows();
    check_shape(a, n, n, "state covariance A")?;
    check_shape(c, m, m, "measurement covariance C")?;
    check_shape(h, m, n, "observation Jacobian H")?;
    check_shape(b, n, m, "cross-covariance B")?;
    check_finite_matrix(a, "state covariance A")?;
    check_finite_matrix(b, "cross-covariance B")?;
    check_finite_matrix(c, "measurement covariance C")?;
    check_finite_matrix(h, "observation Jacobian H")
}

/// The innovation covariance `S = H A Hᵀ + C − H B − Bᵀ Hᵀ` of a partial-state measurement
/// correlated with the state (`B = cov[e^x, e^z]`, `n × m`); *derived*, see the module doc.
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`].
pub fn innovation_covariance(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    h: &DMatrix<f64>,
) -> Result<DMatrix<f64>, FusionError> {
    check_observed(a, b, c, h)?;
    let hb = h * b;
    Ok(symmetrise(&(h * a * h.transpose() + c - &hb - hb.transpose())))
}

/// `cov[P^f] = A − K (A Hᵀ − B)ᵀ − (A Hᵀ − B) Kᵀ + K S Kᵀ` for any gain `K` (eq. 14 extended to
/// `H ≠ I`, *derived* from `e^f = (I − K H) e^x + K e^z`, see the module doc).
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`].
pub fn observed_covariance(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    h: &DMatrix<f64>,
    k: &DMatrix<f64>,
) -> Result<DMatrix<f64>, FusionError> {
    let s = innovation_covariance(a, b, c, h)?;
    check_shape(k, a.nrows(), c.nrows(), "gain K")?;
    check_finite_matrix(k, "gain K")?;
    let t = a * h.transpose() - b;
    Ok(symmetrise(
        &(a - k * t.transpose() - &t * k.transpose() + k * s * k.transpose()),
    ))
}

/// The correlated fusion of a state estimate (covariance `A`) with a measurement of `h(x)`
/// (covariance `C`, cross-covariance `B = cov[e^x, e^z]`, Jacobian `H`) given the innovation
/// `ν = z − h(x̂)`: Mirats Tur & Albores Borja 2007, eqs. 11-14 generalised to `H ≠ I`
/// (*derived*, module doc): `K = (A Hᵀ − B) S⁻¹`, step `K ν`, covariance of eq. 14's extension.
///
/// # Errors
/// [`FusionError::Dimension`], [`FusionError::NonFinite`], [`FusionError::NotPositiveDefinite`]
/// when `S` is not.
pub fn fuse_observed(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    h: &DMatrix<f64>,
    innovation: &DVector<f64>,
) -> Result<ObservedFusion, FusionError> {
    let s = innovation_covariance(a, b, c, h)?;
    if innovation.len() != c.nrows() {
        return Err(FusionError::Dimension {
            what: "innovation",
            expected: format!("length {}", c.nrows()),
            found: format!("length {}", innovation.len()),
        });
    }
    check_finite_vector(innovation, "innovation")?;
    let s_chol = cholesky(&s, "innovation covariance S")?;
    // K = (A Hᵀ − B) S⁻¹ ⇔ Kᵀ = S⁻¹ (H A − Bᵀ).
    let k = s_chol.solve(&(h * a - b.transpose())).transpose();
    let step = &k * innovation;
    let covariance = observed_covariance(a, b, c, h, &k)?;
    Ok(ObservedFusion {
        step,
        covariance,
        gain: k,
        innovation_covariance: s,
    })
}
