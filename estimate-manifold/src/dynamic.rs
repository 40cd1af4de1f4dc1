//! Type-erased manifold values, for containers that hold variables of different types.
//!
//! A factor graph over SE(3) poses and R³ landmarks stores each variable as a
//! `Box<dyn DynManifold>`. [`Erased`] wraps any [`Manifold`] (a blanket implementation, so
//! downstream types work without extra glue), and [`DynManifold::downcast_ref`]-style access
//! recovers the typed value.

use core::any::Any;

use nalgebra::SVector;

use crate::{Manifold, ManifoldError};

/// An object-safe view of a [`Manifold`]: dimension, `⊕`, `⊖` on slices, cloning and downcasting.
pub trait DynManifold: core::fmt::Debug + Send + Sync + 'static {
    /// The tangent dimension.
    fn dim(&self) -> usize;
    /// The Rust type name of the wrapped value, for messages.
    fn type_name(&self) -> &'static str;
    /// In-place `self ← self ⊕ delta`.
    ///
    /// # Errors
    /// [`ManifoldError::Dimension`] when `delta.len() != self.dim()`.
    fn plus_assign(&mut self, delta: &[f64]) -> Result<(), ManifoldError>;
    /// `self ⊖ other` written into `out`.
    ///
    /// # Errors
    /// [`ManifoldError::TypeMismatch`] when `other` wraps another type,
    /// [`ManifoldError::Dimension`] when `out.len() != self.dim()`.
    fn minus_into(&self, other: &dyn DynManifold, out: &mut [f64]) -> Result<(), ManifoldError>;
    /// A boxed copy.
    fn clone_box(&self) -> Box<dyn DynManifold>;
    /// Upcast for downcasting to the concrete [`Erased`] type.
    fn as_any(&self) -> &dyn Any;
    /// Mutable upcast for downcasting.
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl Clone for Box<dyn DynManifold> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

impl dyn DynManifold {
    /// The typed value, if this erased value wraps an `M`.
    #[must_use]
    pub fn downcast_ref<M: Manifold<D>, const D: usize>(&self) -> Option<&M> {
        self.as_any().downcast_ref::<Erased<M, D>>().map(|e| &e.0)
    }

    /// The typed value, mutably, if this erased value wraps an `M`.
    pub fn downcast_mut<M: Manifold<D>, const D: usize>(&mut self) -> Option<&mut M> {
        self.as_any_mut()
            .downcast_mut::<Erased<M, D>>()
            .map(|e| &mut e.0)
    }
}

/// A [`Manifold`] value behind the object-safe [`DynManifold`] interface.
///
/// # Example
/// ```
/// use estimate_manifold::{DynManifold, Erased, LieGroup, SE2};
/// let mut v: Box<dyn DynManifold> = Box::new(Erased(SE2::identity()));
/// v.plus_assign(&[1.0, 0.0, 0.0])?;
/// let x: &SE2 = v.downcast_ref().expect("an SE2");
/// assert_eq!(x.translation().x, 1.0);
/// # Ok::<(), estimate_manifold::ManifoldError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Erased<M, const D: usize>(pub M);

impl<M: Manifold<D>, const D: usize> DynManifold for Erased<M, D> {
    fn dim(&self) -> usize {
        D
    }

    fn type_name(&self) -> &'static str {
        core::any::type_name::<M>()
    }

    fn plus_assign(&mut self, delta: &[f64]) -> Result<(), ManifoldError> {
        if delta.len() != D {
            return Err(ManifoldError::Dimension {
                expected: D,
                found: delta.len(),
            });
        }
        self.0 = self.0.plus(&SVector::<f64, D>::from_column_slice(delta));
        Ok(())
    }

    fn minus_into(&self, other: &dyn DynManifold, out: &mut [f64]) -> Result<(), ManifoldError> {
        let other = other
            .as_any()
            .downcast_ref::<Self>()
            .ok_or(ManifoldError::TypeMismatch {
                expected: self.type_name(),
                found: other.type_name(),
            })?;
        if out.len() != D {
            return Err(ManifoldError::Dimension {
                expected: D,
                found: out.len(),
            });
        }
        out.copy_from_slice(self.0.minus(&other.0).as_slice());
        Ok(())
    }

    fn clone_box(&self) -> Box<dyn DynManifold> {
        Box::new(self.clone())
    }

    fn as_any(&self) -> &dyn Any {
        self
    }

    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}
