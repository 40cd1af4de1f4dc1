//! The group SE(2) of planar rigid motions, stored as a rotation [`SO2`] and a translation.
//!
//! The tangent vector is `ξ = (ρ_x, ρ_y, θ)` (translation first). All maps are the exact closed
//! forms of Solà, Deray & Atchuthan 2018 ("A micro Lie theory", App. C): `Exp` eq. 156, `Log`
//! eq. 157, the adjoint eq. 159 and the right Jacobian eq. 163; the coefficients
//! `sin θ / θ`, `(1 − cos θ)/θ`, `(θ − sin θ)/θ²` and `(θ/2) cot(θ/2)` switch to Taylor series
//! near `θ = 0` so that each is accurate to a relative error below `1e-15` (checked against
//! 50-digit references in the unit tests) for `|θ| ≤ 3`; only `(θ/2) cot(θ/2)`, which vanishes at
//! `θ = ±π`, is there accurate in absolute rather than relative terms.

use core::fmt;

use approx::{AbsDiffEq, RelativeEq};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::so2::check_finite;
use crate::{LieGroup, Manifold, SO2};

/// Below this `|θ|` the two-term Taylor series of `sin θ/θ` and `(θ/2) cot(θ/2)` are used; their
/// truncation error there is below `θ⁶/5040 < 1e-27`.
const SMALL_ANGLE: f64 = 1e-4;

/// `sin θ / θ`, exact at `θ = 0`.
pub(crate) fn sinc(theta: f64) -> f64 {
    if theta.abs() < SMALL_ANGLE {
        let t2 = theta * theta;
        1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
    } else {
        theta.sin() / theta
    }
}

/// `(1 − cos θ) / θ²`, computed as `½ (sin(θ/2) / (θ/2))²`, which has no cancellation.
pub(crate) fn one_minus_cos_over_t2(theta: f64) -> f64 {
    let s = sinc(0.5 * theta);
    0.5 * s * s
}

/// `(θ − sin θ) / θ²`. The difference `θ − sin θ` cancels for small `θ` (a relative error of
/// about `6ε/θ²`), so below `|θ| = 1` the Taylor series
/// `θ Σₖ (−1)ᵏ θ²ᵏ / (2k + 3)!`, `k = 0..=8`, is used (truncation error `< 6/21! < 1e-18`
/// relative); above it the direct formula is accurate to `< 7e-16`.
pub(crate) fn theta_minus_sin_over_t2(theta: f64) -> f64 {
    if theta.abs() < 1.0 {
        // 1/(2k+3)! for k = 0..=8, alternating signs, evaluated by Horner's rule in θ².
        const C: [f64; 9] = [
            1.0 / 6.0,
            -1.0 / 120.0,
            1.0 / 5040.0,
            -1.0 / 362_880.0,
            1.0 / 39_916_800.0,
            -1.0 / 6_227_020_800.0,
            1.0 / 1_307_674_368_000.0,
            -1.0 / 355_687_428_096_000.0,
            1.0 / 121_645_100_408_832_000.0,
        ];
        let t2 = theta * theta;
        let mut acc = 0.0;
        for c in C.iter().rev() {
            acc = acc * t2 + c;
        }
        theta * acc
    } else {
        (theta - theta.sin()) / (theta * theta)
    }
}

/// `(θ/2) cot(θ/2) = θ sin θ / (2 (1 − cos θ))`, equal to 1 at `θ = 0` (series
/// `1 − θ²/12 − θ⁴/720` below [`SMALL_ANGLE`]).
pub(crate) fn half_cot_half(theta: f64) -> f64 {
    if theta.abs() < SMALL_ANGLE {
        let t2 = theta * theta;
        1.0 - t2 / 12.0 - t2 * t2 / 720.0
    } else {
        let h = 0.5 * theta;
        h * h.cos() / h.sin()
    }
}

/// A planar rigid motion `(R, t)`, acting on points as `p ↦ R p + t`.
///
/// The tangent order is `(x, y, θ)`. Composition is `(R₁, t₁)(R₂, t₂) = (R₁R₂, t₁ + R₁t₂)`.
///
/// # Example
/// ```
/// use estimate_manifold::{LieGroup, Manifold, SE2};
/// use estimate_manifold::nalgebra::{Vector2, Vector3};
/// use std::f64::consts::FRAC_PI_2;
///
/// let x = SE2::new(1.0, 2.0, FRAC_PI_2);
/// // The pose maps its body-frame x axis onto the world y axis.
/// let p = x.act(&Vector2::new(1.0, 0.0));
/// assert!((p - Vector2::new(1.0, 3.0)).norm() < 1e-15);
/// // Exp and Log are inverse of each other.
/// let xi = Vector3::new(0.3, -0.2, 1.0);
/// assert!((SE2::exp(&xi).log() - xi).norm() < 1e-15);
/// // Right plus and minus: x ⊕ (y ⊖ x) = y.
/// let y = SE2::new(-1.0, 0.5, -2.0);
/// assert!(approx::relative_eq!(x.plus(&y.minus(&x)), y, epsilon = 1e-12));
/// assert_eq!(format!("{}", SE2::new(1.0, 2.0, 0.3)), "SE2(x=1, y=2, θ=0.3)");
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SE2 {
    rotation: SO2,
    translation: Vector2<f64>,
}

impl SE2 {
    /// The motion with translation `(x, y)` and rotation angle `theta`.
    #[must_use]
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            rotation: SO2::from_angle(theta),
            translation: Vector2::new(x, y),
        }
    }

    /// The motion `(rotation, translation)`.
    #[must_use]
    pub fn from_parts(rotation: SO2, translation: Vector2<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// The rotation part.
    #[must_use]
    pub fn rotation(&self) -> SO2 {
        self.rotation
    }

    /// The translation part `t`.
    #[must_use]
    pub fn translation(&self) -> Vector2<f64> {
        self.translation
    }

    /// The x coordinate of the translation.
    #[must_use]
    pub fn x(&self) -> f64 {
        self.translation.x
    }

    /// The y coordinate of the translation.
    #[must_use]
    pub fn y(&self) -> f64 {
        self.translation.y
    }

    /// The rotation angle in `(−π, π]`.
    #[must_use]
    pub fn theta(&self) -> f64 {
        self.rotation.angle()
    }
}

impl Default for SE2 {
    /// The identity motion.
    fn default() -> Self {
        Self::identity()
    }
}

impl Manifold<3> for SE2 {
    fn plus(&self, delta: &SVector<f64, 3>) -> Self {
        self.compose(&Self::exp(delta))
    }

    fn minus(&self, other: &Self) -> SVector<f64, 3> {
        other.between(self).log()
    }
}

impl LieGroup<3> for SE2 {
    type Point = Vector2<f64>;
    type ActJacobian = SMatrix<f64, 2, 3>;
    type PointJacobian = Matrix2<f64>;
    type Matrix = Matrix3<f64>;

    const NAME: &'static str = "SE2";

    fn identity() -> Self {
        Self {
            rotation: SO2::identity(),
            translation: Vector2::zeros(),
        }
    }

    /// `(R₁R₂, t₁ + R₁t₂)`.
    fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: self.rotation.compose(&other.rotation),
            translation: self.translation + self.rotation.act(&other.translation),
        }
    }

    /// `(Rᵀ, −Rᵀt)`.
    fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Self {
            rotation: r,
            translation: -r.act(&self.translation),
        }
    }

    /// `Exp(ρ, θ) = (R(θ), V(θ) ρ)` with `V(θ) = [[A, −B], [B, A]]`, `A = sin θ/θ`,
    /// `B = (1 − cos θ)/θ` (Solà et al. 2018, eq. 156).
    fn exp(xi: &SVector<f64, 3>) -> Self {
        let theta = xi[2];
        let a = sinc(theta);
        let b = theta * one_minus_cos_over_t2(theta);
        Self {
            rotation: SO2::from_angle(theta),
            translation: Vector2::new(a * xi[0] - b * xi[1], b * xi[0] + a * xi[1]),
        }
    }

    /// `Log(R, t) = (V(θ)⁻¹ t, θ)` with the closed-form inverse
    /// `V⁻¹ = [[α, θ/2], [−θ/2, α]]`, `α = (θ/2) cot(θ/2)` (Solà et al. 2018, eq. 157).
    fn log(&self) -> SVector<f64, 3> {
        let theta = self.rotation.angle();
        let alpha = half_cot_half(theta);
        let h = 0.5 * theta;
        let t = self.translation;
        Vector3::new(alpha * t.x + h * t.y, -h * t.x + alpha * t.y, theta)
    }

    fn act(&self, point: &Vector2<f64>) -> Vector2<f64> {
        self.rotation.act(point) + self.translation
    }

    /// `R p + t` with `J_X = [R, R (−p_y, p_x)ᵀ]` and `J_p = R` (Solà et al. 2018, App. C).
    fn act_jac(&self, point: &Vector2<f64>) -> (Vector2<f64>, SMatrix<f64, 2, 3>, Matrix2<f64>) {
        let r = self.rotation.matrix();
        let dr = self.rotation.act(&Vector2::new(-point.y, point.x));
        let jx = SMatrix::<f64, 2, 3>::new(r[(0, 0)], r[(0, 1)], dr.x, r[(1, 0)], r[(1, 1)], dr.y);
        (self.act(point), jx, r)
    }

    /// `Ad(R, t) = [[R, (t_y, −t_x)ᵀ], [0, 1]]` (Solà et al. 2018, eq. 159).
    fn adjoint(&self) -> SMatrix<f64, 3, 3> {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let t = self.translation;
        Matrix3::new(c, -s, t.y, s, c, -t.x, 0.0, 0.0, 1.0)
    }

    /// `(ρ, θ)^∧ = [[0, −θ, ρ_x], [θ, 0, ρ_y], [0, 0, 0]]`.
    fn hat(xi: &SVector<f64, 3>) -> Matrix3<f64> {
        Matrix3::new(0.0, -xi[2], xi[0], xi[2], 0.0, xi[1], 0.0, 0.0, 0.0)
    }

    /// Reads the entries `(0, 2)`, `(1, 2)` and `(1, 0)` of a twist matrix.
    fn vee(m: &Matrix3<f64>) -> SVector<f64, 3> {
        Vector3::new(m[(0, 2)], m[(1, 2)], m[(1, 0)])
    }

    /// The homogeneous matrix `[[R, t], [0, 1]]`.
    fn to_matrix(&self) -> Matrix3<f64> {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let t = self.translation;
        Matrix3::new(c, -s, t.x, s, c, t.y, 0.0, 0.0, 1.0)
    }

    /// The closed form of Solà et al. 2018, eq. 163:
    /// `J_r = [[A, B, D ρ_x − C ρ_y], [−B, A, C ρ_x + D ρ_y], [0, 0, 1]]` with `A = sin θ/θ`,
    /// `B = (1 − cos θ)/θ`, `C = (1 − cos θ)/θ²`, `D = (θ − sin θ)/θ²`.
    fn right_jacobian(xi: &SVector<f64, 3>) -> SMatrix<f64, 3, 3> {
        let theta = xi[2];
        let a = sinc(theta);
        let c = one_minus_cos_over_t2(theta);
        let b = theta * c;
        let d = theta_minus_sin_over_t2(theta);
        let (px, py) = (xi[0], xi[1]);
        Matrix3::new(a, b, d * px - c * py, -b, a, c * px + d * py, 0.0, 0.0, 1.0)
    }

    /// The exact block inverse of [`right_jacobian`](Self::right_jacobian): with
    /// `J_r = [[W, w], [0, 1]]`, `J_r⁻¹ = [[W⁻¹, −W⁻¹ w], [0, 1]]`, where
    /// `W⁻¹ = [[α, −θ/2], [θ/2, α]]`, `α = (θ/2) cot(θ/2)` (since `det W = A² + B² =
    /// 4 sin²(θ/2)/θ²`). Finite for `|θ| < 2π`.
    fn right_jacobian_inv(xi: &SVector<f64, 3>) -> SMatrix<f64, 3, 3> {
        let theta = xi[2];
        let alpha = half_cot_half(theta);
        let h = 0.5 * theta;
        let c = one_minus_cos_over_t2(theta);
        let d = theta_minus_sin_over_t2(theta);
        let (px, py) = (xi[0], xi[1]);
        let w = Vector2::new(d * px - c * py, c * px + d * py);
        let u = Vector2::new(-(alpha * w.x - h * w.y), -(h * w.x + alpha * w.y));
        Matrix3::new(alpha, -h, u.x, h, alpha, u.y, 0.0, 0.0, 1.0)
    }

    /// Renormalises the rotation's unit complex number.
    fn normalized(&self) -> Self {
        Self {
            rotation: self.rotation.normalized(),
            translation: self.translation,
        }
    }
}

impl fmt::Display for SE2 {
    /// Prints `SE2(x=1, y=2, θ=0.3)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "SE2(x={}, y={}, θ={})",
            self.translation.x,
            self.translation.y,
            self.rotation.angle()
        )
    }
}

impl AbsDiffEq for SE2 {
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        f64::EPSILON
    }

    /// Translations component-wise within `epsilon`, and the wrapped angle difference within
    /// `epsilon`.
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        self.translation.abs_diff_eq(&other.translation, epsilon)
            && self.rotation.abs_diff_eq(&other.rotation, epsilon)
    }
}

impl RelativeEq for SE2 {
    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    /// Translations with [`RelativeEq`] of nalgebra vectors, rotations with that of [`SO2`].
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.translation
            .relative_eq(&other.translation, epsilon, max_relative)
            && self
                .rotation
                .relative_eq(&other.rotation, epsilon, max_relative)
    }
}

/// The serialised form of [`SE2`]: `{ "x": f64, "y": f64, "theta": f64 }`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SE2Repr {
    x: f64,
    y: f64,
    theta: f64,
}

impl Serialize for SE2 {
    /// Serialises as `{ "x": x, "y": y, "theta": θ }`, `θ` in `(−π, π]`.
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        SE2Repr {
            x: self.translation.x,
            y: self.translation.y,
            theta: self.rotation.angle(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SE2 {
    /// Reads `{ "x", "y", "theta" }`; rejects missing, unknown or non-finite fields.
    fn deserialize<De: serde::Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        let r = SE2Repr::deserialize(deserializer)?;
        check_finite("SE2 x", r.x).map_err(serde::de::Error::custom)?;
        check_finite("SE2 y", r.y).map_err(serde::de::Error::custom)?;
        check_finite("SE2 theta", r.theta).map_err(serde::de::Error::custom)?;
        Ok(Self::new(r.x, r.y, r.theta))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_match_closed_forms_at_the_switch() {
        for &t in &[0.999_999_9_f64, 1.0, 1.000_000_1, -1.0] {
            let direct = (t - t.sin()) / (t * t);
            assert!((theta_minus_sin_over_t2(t) - direct).abs() <= 1e-15 * direct.abs());
        }
        for &t in &[0.99e-4_f64, 1.01e-4] {
            assert!((sinc(t) - t.sin() / t).abs() <= 3e-16);
            let h = 0.5 * t;
            assert!((half_cot_half(t) - h / h.tan()).abs() <= 2e-16);
        }
        assert_eq!(sinc(0.0), 1.0);
        assert_eq!(half_cot_half(0.0), 1.0);
        assert_eq!(one_minus_cos_over_t2(0.0), 0.5);
        assert_eq!(theta_minus_sin_over_t2(0.0), 0.0);
    }

    #[test]
    fn series_agree_with_the_direct_formula_inside_the_series_range() {
        // At θ = 0.5 the direct formula still has a relative error of only a few 1e-15, so it
        // can serve as the reference for the series.
        for &t in &[0.5_f64, -0.7, 0.9] {
            let direct = (t - t.sin()) / (t * t);
            assert!((theta_minus_sin_over_t2(t) - direct).abs() <= 4e-15 * direct.abs());
        }
    }

    /// Reference values `(θ, sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ², (θ/2) cot(θ/2))` computed
    /// with 50-digit arithmetic (mpmath), rounded to 20 digits.
    #[allow(clippy::excessive_precision)]
    const REFERENCE: [(f64, f64, f64, f64, f64); 10] = [
        (
            1e-09,
            0.99999999999999999983,
            0.49999999999999999996,
            1.6666666666666667704e-10,
            0.99999999999999999992,
        ),
        (
            1e-05,
            0.99999999998333333333,
            0.49999999999583333333,
            1.6666666666583334697e-6,
            0.99999999999166666667,
        ),
        (
            9.9e-05,
            0.9999999983665000008,
            0.49999999959162500013,
            0.000016499999991914174008,
            0.99999999918324999987,
        ),
        (
            0.000101,
            0.9999999982998333342,
            0.49999999957495833348,
            0.000016833333324747492001,
            0.99999999914991666652,
        ),
        (
            0.3,
            0.98506735553779858478,
            0.49626123193771089314,
            0.049775481540671385893,
            0.99248872583849251536,
        ),
        (
            0.7,
            0.92031098176813008654,
            0.47991390350104403056,
            0.11384145461695702645,
            0.95882925567932414825,
        ),
        (
            0.999,
            0.84177203389051191627,
            0.45977558483250814855,
            0.15838635246195003391,
            0.91541619613964650097,
        ),
        (
            1.001,
            0.84116969659166529184,
            0.45961973603574592447,
            0.15867163177655816747,
            0.91507134119915724174,
        ),
        (
            2.5,
            0.23938885764158259762,
            0.28818297848750939437,
            0.30424445694336696095,
            0.41534177156816070967,
        ),
        (
            3.0,
            0.047040002686622407367,
            0.22111027740004949525,
            0.31765333243779253088,
            0.10637226645397867318,
        ),
    ];

    #[test]
    fn coefficients_match_high_precision_references() {
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
        for &(t, s, c, d, a) in &REFERENCE {
            for sign in [1.0, -1.0] {
                let t = sign * t;
                assert!(rel(sinc(t), s) <= 1e-15, "sinc({t})");
                assert!(rel(one_minus_cos_over_t2(t), c) <= 1e-15, "C({t})");
                assert!(rel(theta_minus_sin_over_t2(t), sign * d) <= 1e-15, "D({t})");
                assert!(rel(half_cot_half(t), a) <= 1e-15, "alpha({t})");
            }
        }
    }
}
