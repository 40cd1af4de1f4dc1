//! The group SO(2) of planar rotations, stored as a unit complex number `cos θ + i sin θ`.
//!
//! The tangent space is one-dimensional (the angle `θ`); SO(2) is commutative, so its adjoint is
//! the scalar 1 and its left and right Jacobians are both the scalar 1 (Solà, Deray & Atchuthan
//! 2018, "A micro Lie theory", App. A).

use core::f64::consts::PI;
use core::fmt;

use approx::{AbsDiffEq, RelativeEq};
use nalgebra::{Matrix2, SMatrix, SVector, Vector1, Vector2};
use serde::{Deserialize, Serialize};

use crate::{LieGroup, Manifold, ManifoldError};

/// A planar rotation, stored as the unit complex number `(cos θ, sin θ)`.
///
/// The tangent vector is the angle `θ` (a 1-vector); `Exp(θ) = cos θ + i sin θ` and
/// `Log(z) = atan2(sin, cos)` in `(−π, π]`.
///
/// # Example
/// ```
/// use estimate_manifold::{LieGroup, Manifold, SO2};
/// use estimate_manifold::nalgebra::Vector2;
///
/// let a = SO2::from_angle(0.5);
/// let b = SO2::from_angle(3.0);
/// // Composition adds angles and wraps them into (−π, π].
/// let c = a.compose(&b);
/// assert!((c.angle() - (3.5 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
/// // Rotating the x axis by 90°.
/// let p = SO2::from_angle(std::f64::consts::FRAC_PI_2).act(&Vector2::new(1.0, 0.0));
/// assert!((p - Vector2::new(0.0, 1.0)).norm() < 1e-15);
/// // b ⊖ a is the wrapped angle difference, and a ⊕ (b ⊖ a) = b.
/// let d = b.minus(&a);
/// assert!((d[0] - 2.5).abs() < 1e-12);
/// assert!(approx::relative_eq!(a.plus(&d), b, epsilon = 1e-12));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SO2 {
    cos: f64,
    sin: f64,
}

impl SO2 {
    /// The rotation by `theta` radians.
    #[must_use]
    pub fn from_angle(theta: f64) -> Self {
        let (sin, cos) = theta.sin_cos();
        Self { cos, sin }
    }

    /// The rotation whose unit complex number is `(cos, sin) / ‖(cos, sin)‖`.
    ///
    /// # Errors
    /// [`ManifoldError::NonFinite`] when an input is NaN or infinite or both are zero (no
    /// direction to normalise).
    pub fn try_from_cos_sin(cos: f64, sin: f64) -> Result<Self, ManifoldError> {
        if !cos.is_finite() {
            return Err(ManifoldError::NonFinite {
                what: "SO2 cos",
                value: cos,
            });
        }
        if !sin.is_finite() {
            return Err(ManifoldError::NonFinite {
                what: "SO2 sin",
                value: sin,
            });
        }
        let n = cos.hypot(sin);
        if n == 0.0 || !n.is_finite() {
            return Err(ManifoldError::NonFinite {
                what: "SO2 complex norm",
                value: n,
            });
        }
        Ok(Self {
            cos: cos / n,
            sin: sin / n,
        })
    }

    /// The rotation angle in `(−π, π]`.
    #[must_use]
    pub fn angle(&self) -> f64 {
        let a = self.sin.atan2(self.cos);
        // atan2 returns −π for (−1, −0.0); the documented range is (−π, π].
        if a <= -PI { PI } else { a }
    }

    /// The 2×2 rotation matrix `[[cos, −sin], [sin, cos]]`.
    #[must_use]
    pub fn matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.cos, -self.sin, self.sin, self.cos)
    }

    /// The real part `cos θ` of the stored unit complex number.
    #[must_use]
    pub fn cos(&self) -> f64 {
        self.cos
    }

    /// The imaginary part `sin θ` of the stored unit complex number.
    #[must_use]
    pub fn sin(&self) -> f64 {
        self.sin
    }

    /// Rotates a point: `R p`.
    fn rotate(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.cos * p.x - self.sin * p.y,
            self.sin * p.x + self.cos * p.y,
        )
    }
}

impl Default for SO2 {
    /// The identity rotation.
    fn default() -> Self {
        Self::identity()
    }
}

impl Manifold<1> for SO2 {
    fn plus(&self, delta: &SVector<f64, 1>) -> Self {
        self.compose(&Self::exp(delta))
    }

    fn minus(&self, other: &Self) -> SVector<f64, 1> {
        other.between(self).log()
    }
}

impl LieGroup<1> for SO2 {
    type Point = Vector2<f64>;
    type ActJacobian = SMatrix<f64, 2, 1>;
    type PointJacobian = Matrix2<f64>;
    type Matrix = Matrix2<f64>;

    const NAME: &'static str = "SO2";

    fn identity() -> Self {
        Self { cos: 1.0, sin: 0.0 }
    }

    /// The complex product `z₁ z₂`.
    fn compose(&self, other: &Self) -> Self {
        Self {
            cos: self.cos * other.cos - self.sin * other.sin,
            sin: self.sin * other.cos + self.cos * other.sin,
        }
    }

    /// The complex conjugate `z*`.
    fn inverse(&self) -> Self {
        Self {
            cos: self.cos,
            sin: -self.sin,
        }
    }

    /// `Exp(θ) = cos θ + i sin θ` (Solà et al. 2018, App. A).
    fn exp(xi: &SVector<f64, 1>) -> Self {
        Self::from_angle(xi[0])
    }

    /// `Log(z) = atan2(sin, cos)` in `(−π, π]` (Solà et al. 2018, App. A).
    fn log(&self) -> SVector<f64, 1> {
        Vector1::new(self.angle())
    }

    fn act(&self, point: &Vector2<f64>) -> Vector2<f64> {
        self.rotate(point)
    }

    /// `R p` with `J_X = R [1]ₓ p = R (−p_y, p_x)ᵀ` and `J_p = R`.
    fn act_jac(&self, point: &Vector2<f64>) -> (Vector2<f64>, SMatrix<f64, 2, 1>, Matrix2<f64>) {
        let out = self.rotate(point);
        let jx = self.rotate(&Vector2::new(-point.y, point.x));
        (out, jx, self.matrix())
    }

    /// `Ad(R) = 1`: SO(2) is commutative.
    fn adjoint(&self) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::identity()
    }

    /// `θ^∧ = [[0, −θ], [θ, 0]]`.
    fn hat(xi: &SVector<f64, 1>) -> Matrix2<f64> {
        Matrix2::new(0.0, -xi[0], xi[0], 0.0)
    }

    /// Reads the `(1, 0)` entry of `[[0, −θ], [θ, 0]]`.
    fn vee(m: &Matrix2<f64>) -> SVector<f64, 1> {
        Vector1::new(m[(1, 0)])
    }

    fn to_matrix(&self) -> Matrix2<f64> {
        self.matrix()
    }

    /// `J_r(θ) = 1`.
    fn right_jacobian(_xi: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::identity()
    }

    /// `J_r⁻¹(θ) = 1`.
    fn right_jacobian_inv(_xi: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::identity()
    }

    /// Divides `(cos, sin)` by its norm, then applies one Newton step of `1/√(c² + s²)` so that
    /// `c² + s²` is 1 to within a few ulps. A zero or non-finite pair becomes the identity.
    fn normalized(&self) -> Self {
        let n = self.cos.hypot(self.sin);
        if n == 0.0 || !n.is_finite() {
            return Self::identity();
        }
        let (c, s) = (self.cos / n, self.sin / n);
        // Newton step on r ↦ 1/√r at r = c² + s² ≈ 1: scale by (3 − r)/2.
        let r = c.mul_add(c, s * s);
        let k = 0.5 * (3.0 - r);
        Self {
            cos: c * k,
            sin: s * k,
        }
    }
}

impl fmt::Display for SO2 {
    /// Prints `SO2(θ=0.3)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SO2(θ={})", self.angle())
    }
}

impl AbsDiffEq for SO2 {
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        f64::EPSILON
    }

    /// Compares the wrapped angle difference: `|wrap(θ₁ − θ₂)| ≤ epsilon`.
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        self.minus(other)[0].abs() <= epsilon
    }
}

impl RelativeEq for SO2 {
    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    /// `|wrap(θ₁ − θ₂)| ≤ max(epsilon, max_relative · max(|θ₁|, |θ₂|))`.
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        let d = self.minus(other)[0].abs();
        let scale = self.angle().abs().max(other.angle().abs());
        d <= epsilon.max(max_relative * scale)
    }
}

/// The serialised form of [`SO2`]: `{ "theta": f64 }`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SO2Repr {
    theta: f64,
}

impl Serialize for SO2 {
    /// Serialises as `{ "theta": θ }` with `θ` in `(−π, π]`.
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        SO2Repr {
            theta: self.angle(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SO2 {
    /// Reads `{ "theta": θ }`; rejects a missing or non-finite `θ`.
    fn deserialize<De: serde::Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        let r = SO2Repr::deserialize(deserializer)?;
        check_finite("SO2 theta", r.theta).map_err(serde::de::Error::custom)?;
        Ok(Self::from_angle(r.theta))
    }
}

/// `Ok(())` for a finite value, [`ManifoldError::NonFinite`] otherwise.
pub(crate) fn check_finite(what: &'static str, value: f64) -> Result<(), ManifoldError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ManifoldError::NonFinite { what, value })
    }
}
