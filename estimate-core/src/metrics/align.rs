//! Trajectory alignment: Umeyama's least-squares similarity between two point sets, and the
//! alignment modes `none`, `se2`, `se3`, `sim3` of `estimate eval`.
//!
//! Umeyama, S. (1991). "Least-squares estimation of transformation parameters between two point
//! patterns". IEEE TPAMI 13(4), 376-380. Given points `x_i` (the estimate) and `y_i` (the
//! reference) it finds `c, R, t` minimising `(1/n) Σ ‖y_i − (c R x_i + t)‖²`:
//!
//! - means `μx, μy` (eqs. 34-35), the variance `σx² = (1/n) Σ ‖x_i − μx‖²` (eq. 36) and the
//!   covariance `Σxy = (1/n) Σ (y_i − μy)(x_i − μx)ᵀ` (eq. 38) with its SVD `U D Vᵀ`;
//! - `S = I`, or `diag(1, …, 1, −1)` when `det U · det V < 0` (eq. 43, so `R` is a proper rotation);
//! - `R = U S Vᵀ` (eq. 40), `c = tr(D S) / σx²` (eq. 42), `t = μy − c R μx` (eq. 41).
//!
//! This mirrors evo's `evo.core.geometry.umeyama_alignment` step for step, including its
//! degeneracy test (fewer than `m − 1` singular values above machine epsilon), and
//! [`apply`] mirrors `evo.core.trajectory.PosePath3D.align` (scale the positions, then left-multiply
//! every pose by `(R, t)`).

use estimate_manifold::{SE3, SO3};
use nalgebra::{Matrix2, Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::MetricsError;

/// How the estimate is aligned to the reference before the errors are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Alignment {
    /// No alignment (evo's default).
    None,
    /// Planar rigid alignment: a rotation about z and an (x, y) translation, from Umeyama's method
    /// on the (x, y) coordinates. This is `estimate`'s own mode for 2D runs; evo has no SE(2)
    /// alignment (on exactly planar data it gives the same result as evo's SE(3) alignment).
    Se2,
    /// Rigid alignment, evo's `--align` (`align=True`).
    #[default]
    Se3,
    /// Similarity alignment, evo's `--align --correct_scale` (`align=True, correct_scale=True`).
    Sim3,
}

impl Alignment {
    /// The lowercase name used in config, on the command line and in JSON.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Alignment::None => "none",
            Alignment::Se2 => "se2",
            Alignment::Se3 => "se3",
            Alignment::Sim3 => "sim3",
        }
    }
}

impl std::str::FromStr for Alignment {
    type Err = MetricsError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "none" => Ok(Alignment::None),
            "se2" => Ok(Alignment::Se2),
            "se3" => Ok(Alignment::Se3),
            "sim3" => Ok(Alignment::Sim3),
            other => Err(MetricsError::UnknownAlignment {
                name: other.to_string(),
            }),
        }
    }
}

/// A similarity transform `p ↦ c R p + t` (rotation, translation, scale), as found by [`umeyama`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// The rotation `R`.
    pub rotation: Matrix3<f64>,
    /// The translation `t`.
    pub translation: Vector3<f64>,
    /// The scale `c` (exactly 1 for rigid alignments).
    pub scale: f64,
}

impl Similarity {
    /// The identity transform.
    #[must_use]
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }

    /// `c R p + t`.
    #[must_use]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (p * self.scale) + self.translation
    }
}

/// Umeyama's least-squares similarity taking the points `x` onto the points `y`
/// (`y_i ≈ c R x_i + t`), Umeyama 1991 eqs. 34-43; `with_scale = false` fixes `c = 1`.
///
/// # Errors
/// [`MetricsError::AlignmentDegenerate`] when the point sets have different lengths, are empty,
/// or the cross-covariance has rank below 2 (all points collinear), as evo refuses too.
pub fn umeyama(
    x: &[Vector3<f64>],
    y: &[Vector3<f64>],
    with_scale: bool,
) -> Result<Similarity, MetricsError> {
    if x.len() != y.len() || x.is_empty() {
        return Err(MetricsError::AlignmentDegenerate {
            reason: format!("point sets of sizes {} and {}", x.len(), y.len()),
        });
    }
    let n = x.len() as f64;
    let mean_x = x.iter().sum::<Vector3<f64>>() / n;
    let mean_y = y.iter().sum::<Vector3<f64>>() / n;
    let sigma_x = x.iter().map(|p| (p - mean_x).norm_squared()).sum::<f64>() / n;
    let mut cov = Matrix3::zeros();
    for (px, py) in x.iter().zip(y) {
        cov += (py - mean_y) * (px - mean_x).transpose();
    }
    cov /= n;
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(MetricsError::AlignmentDegenerate {
            reason: "the SVD of the cross-covariance did not converge".into(),
        });
    };
    let d = svd.singular_values;
    if d.iter().filter(|&&s| s > f64::EPSILON).count() < 2 {
        return Err(MetricsError::AlignmentDegenerate {
            reason: "degenerate covariance rank (collinear or coincident points)".into(),
        });
    }
    // S of eq. 43: flip the direction belonging to the smallest singular value (evo's last one,
    // numpy sorts descending; nalgebra's order is not relied upon here).
    let mut s = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        s[d.imin()] = -1.0;
    }
    let rotation = u * Matrix3::from_diagonal(&s) * v_t;
    let scale = if with_scale { d.dot(&s) / sigma_x } else { 1.0 };
    let translation = mean_y - rotation * mean_x * scale;
    Ok(Similarity {
        rotation,
        translation,
        scale,
    })
}

/// Planar Umeyama: the rotation about z and the (x, y) translation taking the (x, y) parts of `x`
/// onto those of `y` (eqs. 34-43 with m = 2; z is ignored and left unchanged, so the returned
/// translation has z = 0). Ours, for 2D runs; evo has no such mode.
///
/// # Errors
/// [`MetricsError::AlignmentDegenerate`] for empty or unequal point sets or when the planar
/// cross-covariance has rank 0 (all points coincide in x-y).
pub fn umeyama_planar(
    x: &[Vector3<f64>],
    y: &[Vector3<f64>],
    with_scale: bool,
) -> Result<Similarity, MetricsError> {
    if x.len() != y.len() || x.is_empty() {
        return Err(MetricsError::AlignmentDegenerate {
            reason: format!("point sets of sizes {} and {}", x.len(), y.len()),
        });
    }
    let n = x.len() as f64;
    let xy = |p: &Vector3<f64>| Vector2::new(p.x, p.y);
    let mean_x = x.iter().map(xy).sum::<Vector2<f64>>() / n;
    let mean_y = y.iter().map(xy).sum::<Vector2<f64>>() / n;
    let sigma_x = x
        .iter()
        .map(|p| (xy(p) - mean_x).norm_squared())
        .sum::<f64>()
        / n;
    let mut cov = Matrix2::zeros();
    for (px, py) in x.iter().zip(y) {
        cov += (xy(py) - mean_y) * (xy(px) - mean_x).transpose();
    }
    cov /= n;
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(MetricsError::AlignmentDegenerate {
            reason: "the SVD of the planar cross-covariance did not converge".into(),
        });
    };
    let d = svd.singular_values;
    if d.iter().filter(|&&s| s > f64::EPSILON).count() < 1 {
        return Err(MetricsError::AlignmentDegenerate {
            reason: "degenerate planar covariance (all points coincide)".into(),
        });
    }
    let mut s = Vector2::new(1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        s[d.imin()] = -1.0;
    }
    let r2 = u * Matrix2::from_diagonal(&s) * v_t;
    let scale = if with_scale { d.dot(&s) / sigma_x } else { 1.0 };
    let t2 = mean_y - r2 * mean_x * scale;
    // Re-orthonormalise through the angle so the 3×3 rotation is exactly a rotation about z.
    let theta = r2[(1, 0)].atan2(r2[(0, 0)]);
    let (sn, cs) = theta.sin_cos();
    let rotation = Matrix3::new(cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, 1.0);
    Ok(Similarity {
        rotation,
        translation: Vector3::new(t2.x, t2.y, 0.0),
        scale,
    })
}

/// The alignment of the associated estimate positions onto the reference positions for `mode`
/// (the identity for [`Alignment::None`]).
///
/// # Errors
/// As [`umeyama`] / [`umeyama_planar`].
pub fn align_positions(
    estimate: &[Vector3<f64>],
    reference: &[Vector3<f64>],
    mode: Alignment,
) -> Result<Similarity, MetricsError> {
    match mode {
        Alignment::None => Ok(Similarity::identity()),
        Alignment::Se2 => umeyama_planar(estimate, reference, false),
        Alignment::Se3 => umeyama(estimate, reference, false),
        Alignment::Sim3 => umeyama(estimate, reference, true),
    }
}

/// Apply a similarity to a pose the way evo's `PosePath3D.align` does (`scale`, then
/// `transform`): the position becomes `c R p + t` and the orientation `R · R_pose`.
#[must_use]
pub fn apply(sim: &Similarity, pose: &SE3) -> SE3 {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(sim.rotation));
    let rotation = SO3::from_quaternion(q * pose.rotation().quaternion());
    SE3::from_parts(rotation, sim.transform_point(&pose.translation()))
}
