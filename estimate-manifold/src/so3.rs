//! The rotation group SO(3), stored as a unit quaternion.
//!
//! Formulas follow Solà, Deray & Atchuthan (2018), "A micro Lie theory for state estimation in
//! robotics", Appendix B (the 3D rotation group), with right perturbations
//! `R ⊕ θ = R · Exp(θ)` and right Jacobians throughout.

use core::fmt;

use approx::{AbsDiffEq, RelativeEq};
use nalgebra::{Matrix3, Quaternion, Rotation3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::{LieGroup, Manifold, ManifoldError};

/// Accepted deviation of a quaternion's norm from one in [`SO3::from_quaternion_wxyz`].
pub(crate) const UNIT_TOLERANCE: f64 = 1e-6;
/// Accepted orthonormality residual `‖RᵀR − I‖_F` in [`SO3::try_from_matrix`].
pub(crate) const ORTHONORMAL_TOLERANCE: f64 = 1e-6;

/// Below this angle the closed forms of the Jacobians switch to their Taylor expansions.
const SMALL_ANGLE: f64 = 1e-2;

/// A 3D rotation, an element of SO(3), stored as a unit quaternion.
///
/// The tangent space is `R³` (the rotation vector `θ = θ u`, axis `u`, angle `θ`). `Exp` and `Log`
/// are evaluated on the quaternion with Taylor branches at `θ → 0`; `Log` is stable up to and
/// including `θ = π`. `Log` always returns the rotation vector of the shorter rotation
/// (`‖θ‖ ≤ π`), whatever the sign of the stored quaternion.
///
/// # Example
/// ```
/// use estimate_manifold::{LieGroup, Manifold, SO3};
/// use estimate_manifold::nalgebra::Vector3;
///
/// let r = SO3::from_axis_angle(&Vector3::z(), core::f64::consts::FRAC_PI_2);
/// // Rotating the x axis by 90° about z gives the y axis.
/// let p = r.act(&Vector3::x());
/// assert!((p - Vector3::y()).norm() < 1e-12);
/// // ⊕ and ⊖ are inverse to each other.
/// let delta = Vector3::new(0.1, -0.2, 0.3);
/// let moved = r.plus(&delta);
/// assert!((moved.minus(&r) - delta).norm() < 1e-12);
/// // Serialised as a wxyz quaternion.
/// let q = SO3::from_quaternion_wxyz(1.0, 0.0, 0.0, 0.0)?;
/// assert_eq!(q, SO3::identity());
/// # Ok::<(), estimate_manifold::ManifoldError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SO3 {
    q: UnitQuaternion<f64>,
}

/// The skew-symmetric matrix `v^∧` with `v^∧ w = v × w`.
#[inline]
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `(1 − cos θ)/θ²` and `(θ − sin θ)/θ³` for `θ² = theta_sq`, with Taylor branches near zero.
#[inline]
fn jacobian_coefficients(theta_sq: f64) -> (f64, f64) {
    let theta = theta_sq.sqrt();
    if theta < SMALL_ANGLE {
        let t2 = theta_sq;
        let t4 = t2 * t2;
        (
            0.5 - t2 / 24.0 + t4 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0,
        )
    } else {
        let half_sin = (0.5 * theta).sin();
        (
            2.0 * half_sin * half_sin / theta_sq,
            (theta - theta.sin()) / (theta_sq * theta),
        )
    }
}

/// The coefficient `1/θ² − (1 + cos θ)/(2 θ sin θ)` of `(θ^∧)²` in `J_r⁻¹(θ)`.
///
/// Written as `1/θ² − cot(θ/2)/(2θ)` (because `(1 + cos θ)/sin θ = cot(θ/2)`), which is finite and
/// exact at `θ = π` where `sin θ = 0`; Taylor expansion below [`SMALL_ANGLE`].
#[inline]
fn inverse_jacobian_coefficient(theta_sq: f64) -> f64 {
    let theta = theta_sq.sqrt();
    if theta < SMALL_ANGLE {
        let t2 = theta_sq;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let half = 0.5 * theta;
        1.0 / theta_sq - half.cos() / (half.sin() * 2.0 * theta)
    }
}

/// The SO(3) left Jacobian `J_l(θ) = I + (1 − cos θ)/θ² θ^∧ + (θ − sin θ)/θ³ (θ^∧)²`
/// (Solà et al. 2018, App. B). It is also the `V` matrix of SE(3)'s `Exp`.
#[inline]
pub(crate) fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jacobian_coefficients(phi.norm_squared());
    let w = skew(phi);
    Matrix3::identity() + w * a + w * w * b
}

/// The SO(3) inverse left Jacobian `J_l⁻¹(θ) = I − ½ θ^∧ + c(θ) (θ^∧)²`.
#[inline]
pub(crate) fn so3_left_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let c = inverse_jacobian_coefficient(phi.norm_squared());
    let w = skew(phi);
    Matrix3::identity() - w * 0.5 + w * w * c
}

/// The rotation angle `θ ∈ [0, π]` of a unit quaternion, `2·atan2(‖v‖, |w|)`.
#[inline]
fn quaternion_angle(q: &UnitQuaternion<f64>) -> f64 {
    2.0 * q.imag().norm().atan2(q.w.abs())
}

impl SO3 {
    /// Wraps a nalgebra unit quaternion.
    #[inline]
    #[must_use]
    pub fn from_quaternion(q: UnitQuaternion<f64>) -> Self {
        Self { q }
    }

    /// A rotation from quaternion components in `w, x, y, z` order (the project's config
    /// convention).
    ///
    /// The quaternion is normalised after the check (left bit-for-bit unchanged when its norm is
    /// already one to within `4 ε`, so serialised rotations read back exactly).
    ///
    /// # Errors
    /// [`ManifoldError::NonFinite`] for a NaN or infinite component,
    /// [`ManifoldError::NotUnitQuaternion`] when the norm is not within `1e-6` of one.
    pub fn from_quaternion_wxyz(w: f64, x: f64, y: f64, z: f64) -> Result<Self, ManifoldError> {
        check_finite_wxyz(w, x, y, z)?;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(ManifoldError::NotUnitQuaternion {
                norm,
                tolerance: UNIT_TOLERANCE,
            });
        }
        // Renormalise, except when already unit to machine precision (so that a serialised
        // rotation reads back bit for bit).
        let q = if (norm - 1.0).abs() <= 4.0 * f64::EPSILON {
            q
        } else {
            q / norm
        };
        Ok(Self {
            q: UnitQuaternion::new_unchecked(q),
        })
    }

    /// A rotation from any non-zero finite quaternion in `w, x, y, z` order, normalised.
    ///
    /// # Errors
    /// [`ManifoldError::NonFinite`] for a NaN or infinite component,
    /// [`ManifoldError::NotUnitQuaternion`] (with `norm = 0`) for the zero quaternion (or one too
    /// small to normalise).
    pub fn from_quaternion_wxyz_normalize(
        w: f64,
        x: f64,
        y: f64,
        z: f64,
    ) -> Result<Self, ManifoldError> {
        check_finite_wxyz(w, x, y, z)?;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if norm <= f64::MIN_POSITIVE || !norm.is_finite() {
            return Err(ManifoldError::NotUnitQuaternion {
                norm,
                tolerance: UNIT_TOLERANCE,
            });
        }
        Ok(Self {
            q: UnitQuaternion::new_unchecked(q / norm),
        })
    }

    /// A rotation from a rotation matrix, checked.
    ///
    /// # Errors
    /// [`ManifoldError::NonFinite`] for a NaN or infinite entry, [`ManifoldError::NotRotation`]
    /// when `‖RᵀR − I‖_F > 1e-6` or `det R ≤ 0`.
    pub fn try_from_matrix(m: &Matrix3<f64>) -> Result<Self, ManifoldError> {
        if let Some(&value) = m.iter().find(|v| !v.is_finite()) {
            return Err(ManifoldError::NonFinite {
                what: "rotation matrix entry",
                value,
            });
        }
        let residual = (m.transpose() * m - Matrix3::identity()).norm();
        if residual > ORTHONORMAL_TOLERANCE {
            return Err(ManifoldError::NotRotation {
                reason: format!(
                    "orthonormality residual ‖RᵀR − I‖ = {residual:e} exceeds {ORTHONORMAL_TOLERANCE:e}"
                ),
            });
        }
        let det = m.determinant();
        if det <= 0.0 {
            return Err(ManifoldError::NotRotation {
                reason: format!("determinant {det} is not positive"),
            });
        }
        Ok(Self::from_matrix_unchecked(m))
    }

    /// A rotation from a matrix assumed to be a rotation (no check). A slightly non-orthonormal
    /// matrix gives the (normalised) quaternion nearest to it in nalgebra's conversion.
    #[must_use]
    pub fn from_matrix_unchecked(m: &Matrix3<f64>) -> Self {
        let r = Rotation3::from_matrix_unchecked(*m);
        let mut q = UnitQuaternion::from_rotation_matrix(&r);
        q.renormalize();
        Self { q }
    }

    /// The rotation of `angle` radians about `axis` (right-handed). The axis need not be unit
    /// length; a zero axis gives the identity.
    #[must_use]
    pub fn from_axis_angle(axis: &Vector3<f64>, angle: f64) -> Self {
        let n = axis.norm();
        if n == 0.0 {
            return Self::identity();
        }
        let half = 0.5 * angle;
        let v = axis * (half.sin() / n);
        Self {
            q: UnitQuaternion::new_unchecked(Quaternion::new(half.cos(), v.x, v.y, v.z)),
        }
    }

    /// The rotation `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (extrinsic x-y-z, i.e. intrinsic
    /// z-y'-x'' Tait-Bryan angles, as nalgebra's `from_euler_angles`).
    #[must_use]
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self {
            q: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        }
    }

    /// The stored unit quaternion.
    #[inline]
    #[must_use]
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        self.q
    }

    /// The rotation matrix.
    #[inline]
    #[must_use]
    pub fn matrix(&self) -> Matrix3<f64> {
        self.q.to_rotation_matrix().into_inner()
    }

    /// The rotation angle in `[0, π]`.
    #[inline]
    #[must_use]
    pub fn angle(&self) -> f64 {
        quaternion_angle(&self.q)
    }

    /// The geodesic distance `d(A, B) = √(−½ tr(log²(AᵀB)))` of Knuth & Barooah, Sec. II
    /// (seed 002), evaluated through the matrix logarithm of `AᵀB`.
    ///
    /// The logarithm is computed from the rotation matrix alone, independently of the quaternion
    /// path of [`LieGroup::log`]: the angle is `θ = atan2(‖(M − Mᵀ)^∨‖/2, (tr M − 1)/2)`
    /// (well conditioned for all angles, unlike `acos` near 0 and π), and the skew matrix is
    /// `θ/(2 sin θ) (M − Mᵀ)` away from π and `θ k^∧` near π, with the axis `k` read from the
    /// symmetric part `(M + Mᵀ)/2 − cos θ I = (1 − cos θ) k kᵀ`. Mathematically this equals
    /// [`LieGroup::distance`] `= ‖Log(A⁻¹ B)‖ = θ`.
    #[must_use]
    pub fn geodesic_distance_trace(&self, other: &SO3) -> f64 {
        let m = self.matrix().transpose() * other.matrix();
        let log = log_matrix_from_rotation(&m);
        (-0.5 * (log * log).trace()).max(0.0).sqrt()
    }
}

/// The principal matrix logarithm of a rotation matrix, as a skew-symmetric matrix.
fn log_matrix_from_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let anti = (m - m.transpose()) * 0.5;
    let axial = Vector3::new(anti[(2, 1)], anti[(0, 2)], anti[(1, 0)]);
    let sin_theta = axial.norm();
    let cos_theta = ((m.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = sin_theta.atan2(cos_theta);
    if theta < SMALL_ANGLE {
        // θ / sin θ = 1 + θ²/6 + 7θ⁴/360.
        let t2 = theta * theta;
        anti * (1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0)
    } else if theta < core::f64::consts::PI - 1e-3 {
        anti * (theta / sin_theta)
    } else {
        // Near π the antisymmetric part vanishes; read the axis from the symmetric part.
        let sym = (m + m.transpose()) * 0.5 - Matrix3::identity() * cos_theta;
        let one_minus_cos = 1.0 - cos_theta;
        let (mut best, mut best_val) = (0, sym[(0, 0)]);
        for i in 1..3 {
            if sym[(i, i)] > best_val {
                best = i;
                best_val = sym[(i, i)];
            }
        }
        // Column `best` of (1 − cos θ) k kᵀ is (1 − cos θ) k_best k.
        let col: Vector3<f64> = sym.column(best).into_owned();
        let mut k = col / (best_val * one_minus_cos).max(f64::MIN_POSITIVE).sqrt();
        let kn = k.norm();
        if kn > 0.0 {
            k /= kn;
        }
        if k.dot(&axial) < 0.0 {
            k = -k;
        }
        skew(&(k * theta))
    }
}

fn check_finite_wxyz(w: f64, x: f64, y: f64, z: f64) -> Result<(), ManifoldError> {
    for (what, value) in [
        ("quaternion w", w),
        ("quaternion x", x),
        ("quaternion y", y),
        ("quaternion z", z),
    ] {
        if !value.is_finite() {
            return Err(ManifoldError::NonFinite { what, value });
        }
    }
    Ok(())
}

impl Default for SO3 {
    /// The identity rotation.
    fn default() -> Self {
        Self::identity()
    }
}

impl Manifold<3> for SO3 {
    #[inline]
    fn plus(&self, delta: &SVector<f64, 3>) -> Self {
        self.compose(&Self::exp(delta))
    }

    #[inline]
    fn minus(&self, other: &Self) -> SVector<f64, 3> {
        other.between(self).log()
    }
}

impl LieGroup<3> for SO3 {
    type Point = Vector3<f64>;
    type ActJacobian = Matrix3<f64>;
    type PointJacobian = Matrix3<f64>;
    type Matrix = Matrix3<f64>;

    const NAME: &'static str = "SO3";

    #[inline]
    fn identity() -> Self {
        Self {
            q: UnitQuaternion::identity(),
        }
    }

    #[inline]
    fn compose(&self, other: &Self) -> Self {
        Self {
            q: self.q * other.q,
        }
    }

    #[inline]
    fn inverse(&self) -> Self {
        Self {
            q: self.q.inverse(),
        }
    }

    /// `Exp(θ) = (cos(θ/2), sin(θ/2) u)` (Solà et al. 2018, App. B), with the Taylor expansion
    /// of `sin(θ/2)/θ` for small `θ`.
    #[inline]
    fn exp(xi: &SVector<f64, 3>) -> Self {
        let theta_sq = xi.norm_squared();
        let (w, s) = if theta_sq < 1e-8 {
            // cos(θ/2) and sin(θ/2)/θ to O(θ⁴); the next terms are below 1e-20 here.
            (
                1.0 - theta_sq / 8.0 + theta_sq * theta_sq / 384.0,
                0.5 - theta_sq / 48.0 + theta_sq * theta_sq / 3840.0,
            )
        } else {
            let theta = theta_sq.sqrt();
            let (sin, cos) = (0.5 * theta).sin_cos();
            (cos, sin / theta)
        };
        Self {
            q: UnitQuaternion::new_unchecked(Quaternion::new(w, s * xi.x, s * xi.y, s * xi.z)),
        }
    }

    /// `Log(q) = 2 atan2(‖v‖, w) v/‖v‖` for the representative with `w ≥ 0` (the shorter
    /// rotation), so the result has norm in `[0, π]`; the Taylor expansion of
    /// `2 atan(‖v‖/w)/‖v‖` is used for `‖v‖ → 0`. Finite for every unit quaternion, including
    /// `w = 0` (angle exactly `π`) and `w = ±1`.
    #[inline]
    fn log(&self) -> SVector<f64, 3> {
        let (w, v) = if self.q.w < 0.0 {
            (-self.q.w, -self.q.imag())
        } else {
            (self.q.w, self.q.imag())
        };
        let n_sq = v.norm_squared();
        if n_sq < 1e-16 {
            // 2 atan(n/w)/n = (2/w)(1 − n²/(3w²) + …); w ≈ 1 here.
            let scale = 2.0 / w * (1.0 - n_sq / (3.0 * w * w));
            v * scale
        } else {
            let n = n_sq.sqrt();
            v * (2.0 * n.atan2(w) / n)
        }
    }

    #[inline]
    fn act(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.q * point
    }

    /// `R p` with `J_X = −R p^∧` and `J_p = R` (Solà et al. 2018, App. B).
    fn act_jac(&self, point: &Vector3<f64>) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let r = self.matrix();
        (r * point, -r * skew(point), r)
    }

    /// `Ad(R) = R`.
    #[inline]
    fn adjoint(&self) -> SMatrix<f64, 3, 3> {
        self.matrix()
    }

    #[inline]
    fn hat(xi: &SVector<f64, 3>) -> Matrix3<f64> {
        skew(xi)
    }

    #[inline]
    fn vee(m: &Matrix3<f64>) -> SVector<f64, 3> {
        Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
    }

    #[inline]
    fn to_matrix(&self) -> Matrix3<f64> {
        self.matrix()
    }

    /// `J_r(θ) = I − (1 − cos θ)/θ² θ^∧ + (θ − sin θ)/θ³ (θ^∧)²` (Solà et al. 2018, App. B),
    /// Taylor-expanded for `θ < 1e-2`.
    fn right_jacobian(xi: &SVector<f64, 3>) -> SMatrix<f64, 3, 3> {
        so3_left_jacobian(&(-xi))
    }

    /// `J_r⁻¹(θ) = I + ½ θ^∧ + (1/θ² − (1 + cos θ)/(2θ sin θ)) (θ^∧)²` (Solà et al. 2018,
    /// App. B), with the coefficient evaluated as `1/θ² − cot(θ/2)/(2θ)`, exact at `θ = π`.
    fn right_jacobian_inv(xi: &SVector<f64, 3>) -> SMatrix<f64, 3, 3> {
        so3_left_jacobian_inv(&(-xi))
    }

    fn left_jacobian(xi: &SVector<f64, 3>) -> SMatrix<f64, 3, 3> {
        so3_left_jacobian(xi)
    }

    fn left_jacobian_inv(xi: &SVector<f64, 3>) -> SMatrix<f64, 3, 3> {
        so3_left_jacobian_inv(xi)
    }

    #[inline]
    fn normalized(&self) -> Self {
        let mut q = self.q;
        q.renormalize();
        Self { q }
    }

    /// `Ad(Y⁻¹) = Yᵀ` and `I`.
    fn compose_jac(&self, other: &Self) -> (Self, Matrix3<f64>, Matrix3<f64>) {
        (
            self.compose(other),
            other.matrix().transpose(),
            Matrix3::identity(),
        )
    }
}

impl fmt::Display for SO3 {
    /// `SO3(w: …, x: …, y: …, z: …)`; a precision (`{:.3}`) applies to each component.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let q = self.q.quaternion();
        match f.precision() {
            Some(p) => write!(
                f,
                "SO3(w: {:.p$}, x: {:.p$}, y: {:.p$}, z: {:.p$})",
                q.w, q.i, q.j, q.k
            ),
            None => write!(f, "SO3(w: {}, x: {}, y: {}, z: {})", q.w, q.i, q.j, q.k),
        }
    }
}

impl AbsDiffEq for SO3 {
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        f64::EPSILON
    }

    /// Equal when the angle of `self⁻¹ · other` is at most `epsilon` (so `q` and `−q` compare
    /// equal).
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        quaternion_angle(&(self.q.inverse() * other.q)) <= epsilon
    }
}

impl RelativeEq for SO3 {
    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    /// Rotations have a natural unit scale (angles are bounded by π), so the relative test is
    /// `angle(self⁻¹ · other) ≤ max(epsilon, max_relative)`.
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        quaternion_angle(&(self.q.inverse() * other.q)) <= epsilon.max(max_relative)
    }
}

/// The serialised form of a rotation: a `w, x, y, z` quaternion.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct QuaternionRepr {
    pub(crate) w: f64,
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
}

impl From<&SO3> for QuaternionRepr {
    fn from(r: &SO3) -> Self {
        let q = r.q.quaternion();
        Self {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        }
    }
}

impl TryFrom<QuaternionRepr> for SO3 {
    type Error = ManifoldError;

    fn try_from(r: QuaternionRepr) -> Result<Self, ManifoldError> {
        SO3::from_quaternion_wxyz(r.w, r.x, r.y, r.z)
    }
}

impl Serialize for SO3 {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        QuaternionRepr::from(self).serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SO3 {
    /// Reads `{ "w", "x", "y", "z" }`, rejecting non-finite components and norms not within
    /// `1e-6` of one.
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let repr = QuaternionRepr::deserialize(deserializer)?;
        SO3::try_from(repr).map_err(serde::de::Error::custom)
    }
}
