//! [`Values`]: the current value of every variable, of any manifold type.

use std::collections::BTreeMap;

use estimate_manifold::{DynManifold, Erased, Manifold};

use crate::Key;

/// A map from [`Key`] to a manifold-valued variable, heterogeneous in type (SE(2) poses beside R³
/// biases), with typed access.
///
/// # Example
/// ```
/// use estimate_core::{Key, Values};
/// use estimate_manifold::SE2;
/// let mut values = Values::new();
/// values.insert(Key::new('x', 0), SE2::new(1.0, 2.0, 0.5));
/// let x: &SE2 = values.get(Key::new('x', 0))?;
/// assert_eq!(x.x(), 1.0);
/// # Ok::<(), estimate_core::ValuesError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct Values {
    map: BTreeMap<Key, Box<dyn DynManifold>>,
}

/// A failed lookup in [`Values`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ValuesError {
    /// No variable has this key.
    #[error("no variable {0} in the values")]
    Missing(Key),
    /// The variable exists with another type.
    #[error("variable {key} is a {found}, not a {expected}")]
    WrongType {
        /// The key looked up.
        key: Key,
        /// The type asked for.
        expected: &'static str,
        /// The type stored.
        found: &'static str,
    },
}

impl Values {
    /// An empty set of values.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Inserts (or replaces) the variable `key`, returning the previous value if there was one.
    pub fn insert<M: Manifold<D>, const D: usize>(
        &mut self,
        key: Key,
        value: M,
    ) -> Option<Box<dyn DynManifold>> {
        self.map.insert(key, Box::new(Erased(value)))
    }

    /// Inserts an already type-erased variable.
    pub fn insert_dyn(
        &mut self,
        key: Key,
        value: Box<dyn DynManifold>,
    ) -> Option<Box<dyn DynManifold>> {
        self.map.insert(key, value)
    }

    /// The variable `key` as an `M`.
    ///
    /// # Errors
    /// [`ValuesError::Missing`] or [`ValuesError::WrongType`].
    pub fn get<M: Manifold<D>, const D: usize>(&self, key: Key) -> Result<&M, ValuesError> {
        let v = self.map.get(&key).ok_or(ValuesError::Missing(key))?;
        v.downcast_ref::<M, D>().ok_or(ValuesError::WrongType {
            key,
            expected: core::any::type_name::<M>(),
            found: v.type_name(),
        })
    }

    /// The type-erased variable `key`.
    ///
    /// # Errors
    /// [`ValuesError::Missing`].
    pub fn get_dyn(&self, key: Key) -> Result<&dyn DynManifold, ValuesError> {
        self.map
            .get(&key)
            .map(AsRef::as_ref)
            .ok_or(ValuesError::Missing(key))
    }

    /// The type-erased variable `key`, mutably (to apply a step in place).
    ///
    /// # Errors
    /// [`ValuesError::Missing`].
    pub fn get_dyn_mut(&mut self, key: Key) -> Result<&mut dyn DynManifold, ValuesError> {
        self.map
            .get_mut(&key)
            .map(AsMut::as_mut)
            .ok_or(ValuesError::Missing(key))
    }

    /// Whether a variable with this key exists.
    #[must_use]
    pub fn contains(&self, key: Key) -> bool {
        self.map.contains_key(&key)
    }

    /// Removes a variable.
    pub fn remove(&mut self, key: Key) -> Option<Box<dyn DynManifold>> {
        self.map.remove(&key)
    }

    /// The number of variables.
    #[must_use]
    pub fn len(&self) -> usize {
        self.map.len()
    }

    /// Whether there are no variables.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    /// The keys in ascending order.
    pub fn keys(&self) -> impl Iterator<Item = Key> + '_ {
        self.map.keys().copied()
    }

    /// `(key, value)` pairs in ascending key order.
    pub fn iter(&self) -> impl Iterator<Item = (Key, &dyn DynManifold)> + '_ {
        self.map.iter().map(|(k, v)| (*k, v.as_ref()))
    }
}
