//! The [`Manifold`] and [`LieGroup`] traits every state type implements.
//!
//! The tangent dimension is the trait's const parameter `D`, so generic code can name
//! `SVector<f64, D>` and `SMatrix<f64, D, D>` directly: fixed-size, stack-allocated nalgebra types
//! in the hot path, with no allocator bounds. Each concrete group implements the trait for exactly
//! one `D`, so the compiler infers it (`x.log()` on an [`SE2`](crate::SE2) is a 3-vector).
//!
//! Conventions (fixed by the project's DESIGN.md): perturbations are on the **right**,
//! `X ⊕ ξ = X · Exp(ξ)` and `Y ⊖ X = Log(X⁻¹ · Y)`; every Jacobian is a right Jacobian
//! (Solà, Deray & Atchuthan 2018, "A micro Lie theory for state estimation in robotics", eqs. 41-44).

use nalgebra::{SMatrix, SVector};

/// A smooth manifold with a retraction `⊕` and its local inverse `⊖` on a `D`-dimensional tangent
/// space.
///
/// Every [`LieGroup`] is a `Manifold` through `X ⊕ ξ = X · Exp(ξ)`. Types that are manifolds but not
/// groups (unit vectors, say) implement only this trait.
pub trait Manifold<const D: usize>: Clone + core::fmt::Debug + Send + Sync + 'static {
    /// `self ⊕ delta`: move from `self` along the tangent vector `delta` (right perturbation).
    fn plus(&self, delta: &SVector<f64, D>) -> Self;

    /// `self ⊖ other`: the tangent vector `ξ` with `other ⊕ ξ = self`, i.e. `Log(other⁻¹ · self)`.
    fn minus(&self, other: &Self) -> SVector<f64, D>;
}

/// A matrix Lie group of tangent dimension `D`, with the operations and right Jacobians of
/// Solà et al. (2018).
///
/// Implementors provide the required methods; the `*_jac` siblings and `between`, `interpolate`,
/// `distance` have default implementations in terms of them. Jacobians are named `J_out_in` in
/// the docs and returned in the order of the operands.
pub trait LieGroup<const D: usize>: Manifold<D> + Copy + PartialEq {
    /// The space the group acts on (`Vector2` for SO2/SE2, `Vector3` for SO3/SE3).
    type Point: Copy + core::fmt::Debug + PartialEq;
    /// The Jacobian of the action with respect to the group element, `∂(X·p)/∂X`
    /// (`point dimension × D`).
    type ActJacobian: Copy + core::fmt::Debug;
    /// The Jacobian of the action with respect to the point, `∂(X·p)/∂p`
    /// (`point dimension × point dimension`; the rotation matrix for rigid motions).
    type PointJacobian: Copy + core::fmt::Debug;
    /// The square matrix form of the group and of its Lie algebra (`2×2` for SO2, `3×3` for SE2 and
    /// SO3, `4×4` for SE3).
    type Matrix: Copy + core::fmt::Debug;

    /// A short name for messages and serialisation ("SE2", "SO3", ...).
    const NAME: &'static str;

    /// The identity element `E`.
    fn identity() -> Self;

    /// The group product `self · other`.
    #[must_use]
    fn compose(&self, other: &Self) -> Self;

    /// The inverse `self⁻¹`.
    #[must_use]
    fn inverse(&self) -> Self;

    /// The exponential map `Exp(ξ)` from the tangent space at the identity onto the group.
    fn exp(xi: &SVector<f64, D>) -> Self;

    /// The logarithmic map `Log(X)`, the inverse of [`exp`](Self::exp) within the injectivity
    /// radius (rotation angle `< π`; at exactly `π` one of the two equivalent tangents is returned).
    fn log(&self) -> SVector<f64, D>;

    /// The group action on a point, `X · p`.
    fn act(&self, point: &Self::Point) -> Self::Point;

    /// The action with its Jacobians `(X·p, J_out_X, J_out_p)`.
    fn act_jac(&self, point: &Self::Point)
    -> (Self::Point, Self::ActJacobian, Self::PointJacobian);

    /// The adjoint matrix `Ad(X)`, with `X · Exp(ξ) = Exp(Ad(X) ξ) · X`.
    fn adjoint(&self) -> SMatrix<f64, D, D>;

    /// `ξ^∧`: the tangent vector as an element of the Lie algebra (a matrix).
    fn hat(xi: &SVector<f64, D>) -> Self::Matrix;

    /// `M^∨`: the inverse of [`hat`](Self::hat). Only the entries that `hat` fills are read.
    fn vee(m: &Self::Matrix) -> SVector<f64, D>;

    /// The group element as a matrix (homogeneous for SE2/SE3).
    fn to_matrix(&self) -> Self::Matrix;

    /// The right Jacobian `J_r(ξ)`, with `Exp(ξ + δ) ≈ Exp(ξ) · Exp(J_r(ξ) δ)`.
    fn right_jacobian(xi: &SVector<f64, D>) -> SMatrix<f64, D, D>;

    /// The inverse right Jacobian `J_r⁻¹(ξ)`, with `Log(Exp(ξ) · Exp(δ)) ≈ ξ + J_r⁻¹(ξ) δ`.
    fn right_jacobian_inv(xi: &SVector<f64, D>) -> SMatrix<f64, D, D>;

    /// Re-projects the stored parameters onto the group (unit quaternion, orthonormal rotation),
    /// removing the floating-point drift of long chains of compositions.
    #[must_use]
    fn normalized(&self) -> Self;

    /// The left Jacobian `J_l(ξ) = J_r(−ξ)`, with `Exp(ξ + δ) ≈ Exp(J_l(ξ) δ) · Exp(ξ)`.
    fn left_jacobian(xi: &SVector<f64, D>) -> SMatrix<f64, D, D> {
        Self::right_jacobian(&(-xi))
    }

    /// The inverse left Jacobian `J_l⁻¹(ξ) = J_r⁻¹(−ξ)`.
    fn left_jacobian_inv(xi: &SVector<f64, D>) -> SMatrix<f64, D, D> {
        Self::right_jacobian_inv(&(-xi))
    }

    /// The relative element `self⁻¹ · other` ("between", as in GTSAM and g2o).
    #[must_use]
    fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }

    /// The geodesic interpolation `self · Exp(t · Log(self⁻¹ · other))`: `t = 0` gives `self`,
    /// `t = 1` gives `other`.
    #[must_use]
    fn interpolate(&self, other: &Self, t: f64) -> Self {
        self.compose(&Self::exp(&(self.between(other).log() * t)))
    }

    /// The Riemannian (geodesic) distance `d(A, B) = ‖Log(A⁻¹ · B)‖` of the left-invariant metric
    /// whose inner product on the tangent space is the Euclidean one.
    fn distance(&self, other: &Self) -> f64 {
        self.between(other).log().norm()
    }

    /// `self · other` with `(J_out_self, J_out_other) = (Ad(other⁻¹), I)` (Solà eqs. 165-166).
    fn compose_jac(&self, other: &Self) -> (Self, SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
        (
            self.compose(other),
            other.inverse().adjoint(),
            SMatrix::identity(),
        )
    }

    /// `self⁻¹` with `J_out_self = −Ad(self)` (Solà eq. 160).
    fn inverse_jac(&self) -> (Self, SMatrix<f64, D, D>) {
        (self.inverse(), -self.adjoint())
    }

    /// `Exp(ξ)` with `J_out_ξ = J_r(ξ)`.
    fn exp_jac(xi: &SVector<f64, D>) -> (Self, SMatrix<f64, D, D>) {
        (Self::exp(xi), Self::right_jacobian(xi))
    }

    /// `Log(self)` with `J_out_self = J_r⁻¹(Log(self))`.
    fn log_jac(&self) -> (SVector<f64, D>, SMatrix<f64, D, D>) {
        let xi = self.log();
        let j = Self::right_jacobian_inv(&xi);
        (xi, j)
    }

    /// `self⁻¹ · other` with `(J_out_self, J_out_other) = (−Ad(other⁻¹ · self), I)`.
    fn between_jac(&self, other: &Self) -> (Self, SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
        let out = self.between(other);
        (out, -out.inverse().adjoint(), SMatrix::identity())
    }

    /// `self ⊕ ξ` with `(J_out_self, J_out_ξ) = (Ad(Exp(ξ))⁻¹, J_r(ξ))` (Solà eqs. 179-180).
    fn plus_jac(&self, xi: &SVector<f64, D>) -> (Self, SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
        let step = Self::exp(xi);
        (
            self.compose(&step),
            step.inverse().adjoint(),
            Self::right_jacobian(xi),
        )
    }

    /// `self ⊖ other` with `(J_out_self, J_out_other) = (J_r⁻¹(τ), −J_l⁻¹(τ))`, `τ = self ⊖ other`
    /// (Solà eqs. 181-182).
    fn minus_jac(&self, other: &Self) -> (SVector<f64, D>, SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
        let tau = other.between(self).log();
        (
            tau,
            Self::right_jacobian_inv(&tau),
            -Self::left_jacobian_inv(&tau),
        )
    }
}
