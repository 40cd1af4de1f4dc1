//! The rigid-motion group SE(3): a rotation [`SO3`] and a translation.
//!
//! Formulas follow Solà, Deray & Atchuthan (2018), "A micro Lie theory for state estimation in
//! robotics", Appendix D (the 3D rigid motion group), with the tangent ordered `(ρ, φ)` —
//! translation first, as in manif (GTSAM orders rotation first) — and right Jacobians.

use core::fmt;

use approx::{AbsDiffEq, RelativeEq};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, SMatrix, SVector, Translation3, Vector3, Vector6,
};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::so3::{QuaternionRepr, skew, so3_left_jacobian, so3_left_jacobian_inv};
use crate::{LieGroup, Manifold, ManifoldError, SO3};

/// Below this rotation angle the coefficients of the `Q` block switch to Taylor expansions (their
/// closed forms cancel catastrophically as `θ → 0`).
const Q_SMALL_ANGLE: f64 = 0.05;

/// A rigid motion in 3D, an element of SE(3): `X · p = R p + t`.
///
/// The tangent vector is `ξ = (ρ, φ)` with `ρ` the translational and `φ` the rotational part, so
/// `Exp(ξ) = (Exp(φ), V(φ) ρ)` with `V = J_l` of SO(3).
///
/// # Example
/// ```
/// use estimate_manifold::{LieGroup, Manifold, SE3, SO3};
/// use estimate_manifold::nalgebra::{Vector3, Vector6};
///
/// let x = SE3::from_parts(
///     SO3::from_axis_angle(&Vector3::z(), core::f64::consts::FRAC_PI_2),
///     Vector3::new(1.0, 2.0, 3.0),
/// );
/// // Rotate, then translate.
/// let p = x.act(&Vector3::x());
/// assert!((p - Vector3::new(1.0, 3.0, 3.0)).norm() < 1e-12);
/// // Tangent order is (translation, rotation).
/// let delta = Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.2);
/// assert!((x.plus(&delta).minus(&x) - delta).norm() < 1e-12);
/// assert!(x.compose(&x.inverse()).translation().norm() < 1e-12);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SE3 {
    rotation: SO3,
    translation: Vector3<f64>,
}

/// The `Q(ρ, φ)` block of the SE(3) left Jacobian `J_l(ρ, φ) = [[J_l(φ), Q], [0, J_l(φ)]]`
/// (Barfoot & Furgale 2014; Solà et al. 2018, App. D):
///
/// `Q = ½ ρ^∧ + c₁ (φ^∧ρ^∧ + ρ^∧φ^∧ + φ^∧ρ^∧φ^∧) + c₂ ((φ^∧)²ρ^∧ + ρ^∧(φ^∧)² − 3φ^∧ρ^∧φ^∧)
///      + c₃ (φ^∧ρ^∧(φ^∧)² + (φ^∧)²ρ^∧φ^∧)`
///
/// with `c₁ = (θ − sin θ)/θ³`, `c₂ = (θ² + 2 cos θ − 2)/(2θ⁴)`, `c₃ = (2θ − 3 sin θ + θ cos θ)/(2θ⁵)`.
fn q_block(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let theta = t2.sqrt();
    let (c1, c2, c3) = if theta < Q_SMALL_ANGLE {
        let t4 = t2 * t2;
        let t6 = t4 * t2;
        (
            1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0 - t6 / 362_880.0,
            1.0 / 24.0 - t2 / 720.0 + t4 / 40320.0 - t6 / 3_628_800.0,
            1.0 / 120.0 - t2 / 2520.0 + t4 / 120_960.0 - t6 / 9_979_200.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        let t3 = t2 * theta;
        let half_sin = (0.5 * theta).sin();
        // 2 cos θ − 2 = −4 sin²(θ/2), which is accurate for small θ.
        (
            (theta - s) / t3,
            (t2 - 4.0 * half_sin * half_sin) / (2.0 * t2 * t2),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t2 * t3),
        )
    };
    let r = skew(rho);
    let p = skew(phi);
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    let pp = p * p;
    r * 0.5 + (pr + rp + prp) * c1 + (pp * r + rp * p - prp * 3.0) * c2 + (prp * p + pp * rp) * c3
}

impl SE3 {
    /// A rigid motion from its rotation and translation.
    #[inline]
    #[must_use]
    pub fn from_parts(rotation: SO3, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// The rotation part.
    #[inline]
    #[must_use]
    pub fn rotation(&self) -> SO3 {
        self.rotation
    }

    /// The translation part.
    #[inline]
    #[must_use]
    pub fn translation(&self) -> Vector3<f64> {
        self.translation
    }

    /// A rigid motion from a nalgebra isometry.
    #[inline]
    #[must_use]
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self {
            rotation: SO3::from_quaternion(iso.rotation),
            translation: iso.translation.vector,
        }
    }

    /// The rigid motion as a nalgebra isometry.
    #[inline]
    #[must_use]
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.translation),
            self.rotation.quaternion(),
        )
    }
}

impl Default for SE3 {
    /// The identity motion.
    fn default() -> Self {
        Self::identity()
    }
}

impl Manifold<6> for SE3 {
    #[inline]
    fn plus(&self, delta: &SVector<f64, 6>) -> Self {
        self.compose(&Self::exp(delta))
    }

    #[inline]
    fn minus(&self, other: &Self) -> SVector<f64, 6> {
        other.between(self).log()
    }
}

#[inline]
fn split(xi: &SVector<f64, 6>) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(xi[0], xi[1], xi[2]),
        Vector3::new(xi[3], xi[4], xi[5]),
    )
}

/// Assembles `[[a, b], [c, d]]` from four 3×3 blocks.
#[inline]
fn blocks(
    a: &Matrix3<f64>,
    b: &Matrix3<f64>,
    c: &Matrix3<f64>,
    d: &Matrix3<f64>,
) -> SMatrix<f64, 6, 6> {
    let mut m = SMatrix::<f64, 6, 6>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

impl LieGroup<6> for SE3 {
    type Point = Vector3<f64>;
    type ActJacobian = SMatrix<f64, 3, 6>;
    type PointJacobian = Matrix3<f64>;
    type Matrix = Matrix4<f64>;

    const NAME: &'static str = "SE3";

    #[inline]
    fn identity() -> Self {
        Self {
            rotation: SO3::identity(),
            translation: Vector3::zeros(),
        }
    }

    #[inline]
    fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: self.rotation.compose(&other.rotation),
            translation: self.translation + self.rotation.act(&other.translation),
        }
    }

    #[inline]
    fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        Self {
            rotation: r_inv,
            translation: -r_inv.act(&self.translation),
        }
    }

    /// `Exp(ρ, φ) = (Exp(φ), V(φ) ρ)` with `V(φ) = J_l(φ)` of SO(3) (Solà et al. 2018, App. D),
    /// Taylor-expanded near `φ = 0`.
    fn exp(xi: &SVector<f64, 6>) -> Self {
        let (rho, phi) = split(xi);
        Self {
            rotation: SO3::exp(&phi),
            translation: so3_left_jacobian(&phi) * rho,
        }
    }

    /// `Log(R, t) = (V⁻¹(φ) t, φ)` with `φ = Log(R)` (Solà et al. 2018, App. D).
    fn log(&self) -> SVector<f64, 6> {
        let phi = self.rotation.log();
        let rho = so3_left_jacobian_inv(&phi) * self.translation;
        Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
    }

    #[inline]
    fn act(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.act(point) + self.translation
    }

    /// `R p + t` with `J_X = [R, −R p^∧]` and `J_p = R` (Solà et al. 2018, App. D).
    fn act_jac(&self, point: &Vector3<f64>) -> (Vector3<f64>, SMatrix<f64, 3, 6>, Matrix3<f64>) {
        let r = self.rotation.matrix();
        let mut j = SMatrix::<f64, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-r * skew(point)));
        (r * point + self.translation, j, r)
    }

    /// `Ad(X) = [[R, t^∧ R], [0, R]]` for the `(ρ, φ)` order (Solà et al. 2018, App. D).
    fn adjoint(&self) -> SMatrix<f64, 6, 6> {
        let r = self.rotation.matrix();
        blocks(&r, &(skew(&self.translation) * r), &Matrix3::zeros(), &r)
    }

    fn hat(xi: &SVector<f64, 6>) -> Matrix4<f64> {
        let (rho, phi) = split(xi);
        let w = skew(&phi);
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
        m
    }

    fn vee(m: &Matrix4<f64>) -> SVector<f64, 6> {
        Vector6::new(
            m[(0, 3)],
            m[(1, 3)],
            m[(2, 3)],
            m[(2, 1)],
            m[(0, 2)],
            m[(1, 0)],
        )
    }

    fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// `J_r(ρ, φ) = J_l(−ρ, −φ) = [[J_r(φ), Q(−ρ, −φ)], [0, J_r(φ)]]` (Solà et al. 2018,
    /// App. D), with `Q` of [`q_block`]'s closed form (Taylor near `φ = 0`).
    fn right_jacobian(xi: &SVector<f64, 6>) -> SMatrix<f64, 6, 6> {
        let (rho, phi) = split(xi);
        let j = so3_left_jacobian(&(-phi));
        let q = q_block(&(-rho), &(-phi));
        blocks(&j, &q, &Matrix3::zeros(), &j)
    }

    /// `J_r⁻¹ = [[J⁻¹, −J⁻¹ Q J⁻¹], [0, J⁻¹]]` with `J = J_r(φ)` of SO(3) and `Q = Q(−ρ, −φ)`.
    fn right_jacobian_inv(xi: &SVector<f64, 6>) -> SMatrix<f64, 6, 6> {
        let (rho, phi) = split(xi);
        let ji = so3_left_jacobian_inv(&(-phi));
        let q = q_block(&(-rho), &(-phi));
        blocks(&ji, &(-ji * q * ji), &Matrix3::zeros(), &ji)
    }

    #[inline]
    fn normalized(&self) -> Self {
        Self {
            rotation: self.rotation.normalized(),
            translation: self.translation,
        }
    }
}

impl fmt::Display for SE3 {
    /// `SE3(translation: [x, y, z], rotation: SO3(w: …, …))`; a precision applies to every number.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.translation;
        match f.precision() {
            Some(p) => write!(
                f,
                "SE3(translation: [{:.p$}, {:.p$}, {:.p$}], rotation: {:.p$})",
                t.x, t.y, t.z, self.rotation
            ),
            None => write!(
                f,
                "SE3(translation: [{}, {}, {}], rotation: {})",
                t.x, t.y, t.z, self.rotation
            ),
        }
    }
}

impl AbsDiffEq for SE3 {
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        f64::EPSILON
    }

    /// Rotations compared by the angle of `R₁⁻¹ R₂`, translations entry-wise.
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        self.rotation.abs_diff_eq(&other.rotation, epsilon)
            && self.translation.abs_diff_eq(&other.translation, epsilon)
    }
}

impl RelativeEq for SE3 {
    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    /// Rotations as [`SO3`]'s `relative_eq`, translations as nalgebra's.
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.rotation
            .relative_eq(&other.rotation, epsilon, max_relative)
            && self
                .translation
                .relative_eq(&other.translation, epsilon, max_relative)
    }
}

/// The serialised form: `{ "translation": [x, y, z], "rotation": { "w", "x", "y", "z" } }`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SE3Repr {
    translation: [f64; 3],
    rotation: QuaternionRepr,
}

impl Serialize for SE3 {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        SE3Repr {
            translation: [self.translation.x, self.translation.y, self.translation.z],
            rotation: QuaternionRepr::from(&self.rotation),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SE3 {
    /// Rejects non-finite translations, and rotations that [`SO3`]'s deserialiser rejects.
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let repr = SE3Repr::deserialize(deserializer)?;
        for value in repr.translation {
            if !value.is_finite() {
                return Err(serde::de::Error::custom(ManifoldError::NonFinite {
                    what: "translation",
                    value,
                }));
            }
        }
        let rotation = SO3::try_from(repr.rotation).map_err(serde::de::Error::custom)?;
        Ok(Self::from_parts(rotation, Vector3::from(repr.translation)))
    }
}
