//! Direct products `A × B` of two Lie groups (Solà, Deray & Atchuthan 2018, "A micro Lie
//! theory", Sec. 4, "composite manifolds").
//!
//! Every operation acts component-wise. The tangent vector stacks the components' tangents,
//! `ξ = [ξ_A; ξ_B]`, so the adjoint and every Jacobian is block diagonal
//! `diag(J_A, J_B)`.

use core::fmt;

use approx::{AbsDiffEq, RelativeEq};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::{LieGroup, Manifold, Rn, SE2, SO3};

/// The product group `A × B`, with tangent dimension `D = DA + DB`.
///
/// Rust cannot yet compute `DA + DB` in a type, so `D` is spelled out and checked at compile
/// time: every constructor (and [`identity`](LieGroup::identity), [`exp`](LieGroup::exp))
/// evaluates an assertion `DA + DB == D`, and a wrong alias fails to build as soon as it is
/// used:
///
/// ```compile_fail
/// use estimate_manifold::{LieGroup, Product, Rn, SE2};
/// // SE2 has dimension 3 and R² dimension 2, so D must be 5, not 6.
/// type Wrong = Product<SE2, Rn<2>, 3, 2, 6>;
/// let _x = Wrong::identity();
/// ```
///
/// The correct alias builds:
///
/// ```
/// use estimate_manifold::{LieGroup, Manifold, Product, Rn, SE2, SE2xR2};
/// use estimate_manifold::nalgebra::{SVector, Vector2};
/// let x = SE2xR2::new(SE2::new(1.0, 0.0, 0.5), Rn::new(Vector2::new(0.1, 0.2)));
/// let y = x.plus(&SVector::<f64, 5>::new(0.0, 0.0, 0.1, 1.0, 0.0));
/// assert!((y.second().vector() - Vector2::new(1.1, 0.2)).norm() < 1e-15);
/// assert!((y.first().theta() - 0.6).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Product<A, B, const DA: usize, const DB: usize, const D: usize> {
    /// The first component.
    pub a: A,
    /// The second component.
    pub b: B,
}

/// A planar pose with a 2-vector (a velocity, a landmark): `SE(2) × R²`, tangent
/// `(x, y, θ, v₁, v₂)`.
pub type SE2xR2 = Product<SE2, Rn<2>, 3, 2, 5>;

/// A rotation with a 3-vector (a pose-graph node as `SO(3) × R³`): tangent `(φ, v)`.
pub type SO3xR3 = Product<SO3, Rn<3>, 3, 3, 6>;

impl<A, B, const DA: usize, const DB: usize, const D: usize> Product<A, B, DA, DB, D> {
    /// Fails the build when the alias's `D` is not `DA + DB`. Referenced with
    /// `let () = Self::CHECK;` in the constructors.
    const CHECK: () = assert!(
        DA + DB == D,
        "Product<A, B, DA, DB, D>: D must equal DA + DB"
    );

    /// The element `(a, b)`.
    #[must_use]
    pub fn new(a: A, b: B) -> Self {
        let () = Self::CHECK;
        Self { a, b }
    }
}

impl<A: Copy, B: Copy, const DA: usize, const DB: usize, const D: usize> Product<A, B, DA, DB, D> {
    /// The first component.
    #[must_use]
    pub fn first(&self) -> A {
        self.a
    }

    /// The second component.
    #[must_use]
    pub fn second(&self) -> B {
        self.b
    }
}

/// The first `DA` entries of `xi`.
fn head<const DA: usize, const D: usize>(xi: &SVector<f64, D>) -> SVector<f64, DA> {
    SVector::<f64, DA>::from_fn(|i, _| xi[i])
}

/// The entries `DA..DA + DB` of `xi`.
fn tail<const DA: usize, const DB: usize, const D: usize>(
    xi: &SVector<f64, D>,
) -> SVector<f64, DB> {
    SVector::<f64, DB>::from_fn(|i, _| xi[DA + i])
}

/// `[a; b]`.
fn stack<const DA: usize, const DB: usize, const D: usize>(
    a: &SVector<f64, DA>,
    b: &SVector<f64, DB>,
) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|i, _| if i < DA { a[i] } else { b[i - DA] })
}

/// `diag(a, b)`.
fn block_diag<const DA: usize, const DB: usize, const D: usize>(
    a: &SMatrix<f64, DA, DA>,
    b: &SMatrix<f64, DB, DB>,
) -> SMatrix<f64, D, D> {
    SMatrix::<f64, D, D>::from_fn(|i, j| {
        if i < DA && j < DA {
            a[(i, j)]
        } else if i >= DA && j >= DA {
            b[(i - DA, j - DA)]
        } else {
            0.0
        }
    })
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> Default for Product<A, B, DA, DB, D>
where
    A: LieGroup<DA>,
    B: LieGroup<DB>,
{
    /// The identity `(E_A, E_B)`.
    fn default() -> Self {
        Self::identity()
    }
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> Manifold<D>
    for Product<A, B, DA, DB, D>
where
    A: LieGroup<DA>,
    B: LieGroup<DB>,
{
    fn plus(&self, delta: &SVector<f64, D>) -> Self {
        self.compose(&Self::exp(delta))
    }

    fn minus(&self, other: &Self) -> SVector<f64, D> {
        other.between(self).log()
    }
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> LieGroup<D>
    for Product<A, B, DA, DB, D>
where
    A: LieGroup<DA>,
    B: LieGroup<DB>,
{
    type Point = (A::Point, B::Point);
    /// The two diagonal blocks `(∂(a·p)/∂a, ∂(b·q)/∂b)`; the off-diagonal blocks are zero.
    type ActJacobian = (A::ActJacobian, B::ActJacobian);
    /// The two diagonal blocks `(∂(a·p)/∂p, ∂(b·q)/∂q)`.
    type PointJacobian = (A::PointJacobian, B::PointJacobian);
    type Matrix = (A::Matrix, B::Matrix);

    const NAME: &'static str = "Product";

    fn identity() -> Self {
        Self::new(A::identity(), B::identity())
    }

    fn compose(&self, other: &Self) -> Self {
        Self::new(self.a.compose(&other.a), self.b.compose(&other.b))
    }

    fn inverse(&self) -> Self {
        Self::new(self.a.inverse(), self.b.inverse())
    }

    /// `Exp([ξ_A; ξ_B]) = (Exp_A(ξ_A), Exp_B(ξ_B))`.
    fn exp(xi: &SVector<f64, D>) -> Self {
        let () = Self::CHECK;
        Self::new(A::exp(&head::<DA, D>(xi)), B::exp(&tail::<DA, DB, D>(xi)))
    }

    /// `Log(a, b) = [Log_A(a); Log_B(b)]`.
    fn log(&self) -> SVector<f64, D> {
        stack::<DA, DB, D>(&self.a.log(), &self.b.log())
    }

    /// `(a · p, b · q)`.
    fn act(&self, point: &Self::Point) -> Self::Point {
        (self.a.act(&point.0), self.b.act(&point.1))
    }

    fn act_jac(
        &self,
        point: &Self::Point,
    ) -> (Self::Point, Self::ActJacobian, Self::PointJacobian) {
        let (pa, ja, jpa) = self.a.act_jac(&point.0);
        let (pb, jb, jpb) = self.b.act_jac(&point.1);
        ((pa, pb), (ja, jb), (jpa, jpb))
    }

    /// `diag(Ad(a), Ad(b))`.
    fn adjoint(&self) -> SMatrix<f64, D, D> {
        block_diag::<DA, DB, D>(&self.a.adjoint(), &self.b.adjoint())
    }

    /// `(ξ_A^∧, ξ_B^∧)`.
    fn hat(xi: &SVector<f64, D>) -> Self::Matrix {
        (A::hat(&head::<DA, D>(xi)), B::hat(&tail::<DA, DB, D>(xi)))
    }

    /// `[M_A^∨; M_B^∨]`.
    fn vee(m: &Self::Matrix) -> SVector<f64, D> {
        stack::<DA, DB, D>(&A::vee(&m.0), &B::vee(&m.1))
    }

    /// The pair of the components' matrices.
    fn to_matrix(&self) -> Self::Matrix {
        (self.a.to_matrix(), self.b.to_matrix())
    }

    /// `diag(J_r,A(ξ_A), J_r,B(ξ_B))`.
    fn right_jacobian(xi: &SVector<f64, D>) -> SMatrix<f64, D, D> {
        block_diag::<DA, DB, D>(
            &A::right_jacobian(&head::<DA, D>(xi)),
            &B::right_jacobian(&tail::<DA, DB, D>(xi)),
        )
    }

    /// `diag(J_r,A⁻¹(ξ_A), J_r,B⁻¹(ξ_B))`.
    fn right_jacobian_inv(xi: &SVector<f64, D>) -> SMatrix<f64, D, D> {
        block_diag::<DA, DB, D>(
            &A::right_jacobian_inv(&head::<DA, D>(xi)),
            &B::right_jacobian_inv(&tail::<DA, DB, D>(xi)),
        )
    }

    /// Both components normalised.
    fn normalized(&self) -> Self {
        Self::new(self.a.normalized(), self.b.normalized())
    }
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> fmt::Display
    for Product<A, B, DA, DB, D>
where
    A: fmt::Display,
    B: fmt::Display,
{
    /// Prints `(first × second)`, e.g. `(SE2(x=1, y=0, θ=0) × Rn(0, 0))`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({} × {})", self.a, self.b)
    }
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> AbsDiffEq for Product<A, B, DA, DB, D>
where
    A: AbsDiffEq<Epsilon = f64>,
    B: AbsDiffEq<Epsilon = f64>,
{
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        f64::EPSILON
    }

    /// Both components within `epsilon`.
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        self.a.abs_diff_eq(&other.a, epsilon) && self.b.abs_diff_eq(&other.b, epsilon)
    }
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> RelativeEq for Product<A, B, DA, DB, D>
where
    A: RelativeEq<Epsilon = f64>,
    B: RelativeEq<Epsilon = f64>,
{
    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    /// Both components relatively equal.
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.a.relative_eq(&other.a, epsilon, max_relative)
            && self.b.relative_eq(&other.b, epsilon, max_relative)
    }
}

/// The serialised form of a [`Product`], borrowed: `{ "first": ..., "second": ... }`.
#[derive(Serialize)]
struct ProductRef<'a, A, B> {
    first: &'a A,
    second: &'a B,
}

/// The serialised form of a [`Product`], owned.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProductRepr<A, B> {
    first: A,
    second: B,
}

impl<A, B, const DA: usize, const DB: usize, const D: usize> Serialize for Product<A, B, DA, DB, D>
where
    A: Serialize,
    B: Serialize,
{
    /// Serialises as `{ "first": a, "second": b }`.
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        ProductRef {
            first: &self.a,
            second: &self.b,
        }
        .serialize(serializer)
    }
}

impl<'de, A, B, const DA: usize, const DB: usize, const D: usize> Deserialize<'de>
    for Product<A, B, DA, DB, D>
where
    A: Deserialize<'de>,
    B: Deserialize<'de>,
{
    /// Reads `{ "first": a, "second": b }`; the components validate their own fields.
    fn deserialize<De: serde::Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        let r = ProductRepr::<A, B>::deserialize(deserializer)?;
        Ok(Self::new(r.first, r.second))
    }
}
