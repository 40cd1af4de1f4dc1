//! The additive group `(Rⁿ, +)` of Euclidean vectors (Solà, Deray & Atchuthan 2018, "A micro
//! Lie theory", Sec. 4 and Table I).
//!
//! Composition is addition, the inverse is negation, `Exp` and `Log` are the identity, and the
//! adjoint and every Jacobian are the identity matrix. Positions, velocities, biases and
//! landmarks are `Rn` states.

use core::fmt;

use approx::{AbsDiffEq, RelativeEq};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::{LieGroup, Manifold};

/// A vector of `Rⁿ` as an element of the additive Lie group.
///
/// The "matrix form" of `Rn` ([`LieGroup::Matrix`], [`LieGroup::to_matrix`], [`LieGroup::hat`])
/// is the vector itself, and `hat`/`vee` are the identity: the additive group needs no matrix
/// embedding in this crate (the `(N+1)×(N+1)` homogeneous form would only add work).
///
/// # Example
/// ```
/// use estimate_manifold::{LieGroup, R2};
/// use estimate_manifold::nalgebra::Vector2;
/// let a = R2::new(Vector2::new(1.0, 2.0));
/// let b = R2::new(Vector2::new(0.5, -1.0));
/// assert_eq!(a.compose(&b).vector(), Vector2::new(1.5, 1.0));
/// assert_eq!(a.inverse().vector(), Vector2::new(-1.0, -2.0));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rn<const N: usize>(pub SVector<f64, N>);

/// The plane `R²` as an additive group.
pub type R2 = Rn<2>;
/// Space `R³` as an additive group.
pub type R3 = Rn<3>;

impl<const N: usize> Rn<N> {
    /// The element with vector `v`.
    #[must_use]
    pub fn new(v: SVector<f64, N>) -> Self {
        Self(v)
    }

    /// The vector.
    #[must_use]
    pub fn vector(&self) -> SVector<f64, N> {
        self.0
    }
}

impl<const N: usize> Default for Rn<N> {
    /// The zero vector.
    fn default() -> Self {
        Self(SVector::zeros())
    }
}

impl<const N: usize> From<SVector<f64, N>> for Rn<N> {
    fn from(v: SVector<f64, N>) -> Self {
        Self(v)
    }
}

impl<const N: usize> Manifold<N> for Rn<N> {
    /// `v + δ`.
    fn plus(&self, delta: &SVector<f64, N>) -> Self {
        Self(self.0 + delta)
    }

    /// `v − w`.
    fn minus(&self, other: &Self) -> SVector<f64, N> {
        self.0 - other.0
    }
}

impl<const N: usize> LieGroup<N> for Rn<N> {
    type Point = SVector<f64, N>;
    type ActJacobian = SMatrix<f64, N, N>;
    type PointJacobian = SMatrix<f64, N, N>;
    /// The vector itself (see the type's documentation).
    type Matrix = SVector<f64, N>;

    const NAME: &'static str = "Rn";

    fn identity() -> Self {
        Self(SVector::zeros())
    }

    /// `v + w`.
    fn compose(&self, other: &Self) -> Self {
        Self(self.0 + other.0)
    }

    /// `−v`.
    fn inverse(&self) -> Self {
        Self(-self.0)
    }

    /// `Exp(ξ) = ξ`.
    fn exp(xi: &SVector<f64, N>) -> Self {
        Self(*xi)
    }

    /// `Log(v) = v`.
    fn log(&self) -> SVector<f64, N> {
        self.0
    }

    /// Translation: `v · p = v + p`.
    fn act(&self, point: &SVector<f64, N>) -> SVector<f64, N> {
        self.0 + point
    }

    /// `v + p` with both Jacobians the identity.
    fn act_jac(
        &self,
        point: &SVector<f64, N>,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
        (self.0 + point, SMatrix::identity(), SMatrix::identity())
    }

    /// `Ad = I`: the group is commutative.
    fn adjoint(&self) -> SMatrix<f64, N, N> {
        SMatrix::identity()
    }

    /// The identity: the Lie algebra of `Rⁿ` is `Rⁿ`.
    fn hat(xi: &SVector<f64, N>) -> SVector<f64, N> {
        *xi
    }

    /// The identity.
    fn vee(m: &SVector<f64, N>) -> SVector<f64, N> {
        *m
    }

    /// The vector itself.
    fn to_matrix(&self) -> SVector<f64, N> {
        self.0
    }

    /// `J_r = I`.
    fn right_jacobian(_xi: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        SMatrix::identity()
    }

    /// `J_r⁻¹ = I`.
    fn right_jacobian_inv(_xi: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        SMatrix::identity()
    }

    /// The element itself: every vector is in the group.
    fn normalized(&self) -> Self {
        *self
    }
}

impl<const N: usize> fmt::Display for Rn<N> {
    /// Prints `Rn(1, 2, 3)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Rn(")?;
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{v}")?;
        }
        write!(f, ")")
    }
}

impl<const N: usize> AbsDiffEq for Rn<N> {
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        f64::EPSILON
    }

    /// Component-wise absolute comparison.
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        self.0.abs_diff_eq(&other.0, epsilon)
    }
}

impl<const N: usize> RelativeEq for Rn<N> {
    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    /// Component-wise relative comparison, as for nalgebra vectors.
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.0.relative_eq(&other.0, epsilon, max_relative)
    }
}

impl<const N: usize> Serialize for Rn<N> {
    /// Serialises as a plain sequence of `N` numbers, `[1.0, 2.0]`.
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.0.iter())
    }
}

impl<'de, const N: usize> Deserialize<'de> for Rn<N> {
    /// Reads a sequence of exactly `N` finite numbers.
    fn deserialize<De: serde::Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        struct Visitor<const N: usize>;

        impl<'de, const N: usize> serde::de::Visitor<'de> for Visitor<N> {
            type Value = Rn<N>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "a sequence of {N} finite numbers")
            }

            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Rn<N>, A::Error> {
                let mut v = SVector::<f64, N>::zeros();
                for i in 0..N {
                    let x: f64 = seq
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                    if !x.is_finite() {
                        return Err(serde::de::Error::custom(format!(
                            "Rn component {i}: expected a finite number, found {x}"
                        )));
                    }
                    v[i] = x;
                }
                if seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
                    return Err(serde::de::Error::invalid_length(N + 1, &self));
                }
                Ok(Rn(v))
            }
        }

        deserializer.deserialize_seq(Visitor::<N>)
    }
}
