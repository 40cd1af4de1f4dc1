//! [`Timeline`]: which state variable belongs to which time stamp, plus the named extra
//! variables (biases, lever arms, landmarks) of a run.
//!
//! State keys are `x0, x1, …` allocated in creation order; in a run whose states are created in
//! time order (the normal case, and the only one [`Timeline::state_at`] allows) that is also
//! increasing stamp order. Stamps within [`Timeline::TOLERANCE`] of an existing state share it.
//! Named variables get `n0, n1, …`, one per distinct name, stable for the run.

use std::collections::BTreeMap;

use crate::Key;

/// A stamp that would have to go before the newest state, refused by [`Timeline::state_at`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "stamp {stamp} s is older than the newest state ({newest} s); use Timeline::insert_past to \
     add a state in the past"
)]
pub struct PastStamp {
    /// The stamp asked for.
    pub stamp: f64,
    /// The newest state's stamp.
    pub newest: f64,
}

/// Stamps ↔ state keys, in stamp order, plus named keys.
///
/// # Example
/// ```
/// use estimate_core::{Key, Timeline};
/// let mut t = Timeline::new();
/// assert_eq!(t.state_at(0.0)?, Key::new('x', 0));
/// assert_eq!(t.state_at(0.5)?, Key::new('x', 1));
/// assert_eq!(t.state_at(0.5 + 1e-12)?, Key::new('x', 1)); // same state
/// assert!(t.state_at(0.25).is_err());                       // the past needs insert_past
/// assert_eq!(t.insert_past(0.25), Key::new('x', 2));
/// let stamps: Vec<f64> = t.states().map(|(s, _)| s).collect();
/// assert_eq!(stamps, [0.0, 0.25, 0.5]);
/// assert_eq!(t.named("gyro_bias"), Key::new('n', 0));
/// # Ok::<(), estimate_core::PastStamp>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Timeline {
    /// `(stamp, key)` sorted by stamp.
    states: Vec<(f64, Key)>,
    next_state: u64,
    names: BTreeMap<String, Key>,
}

impl Timeline {
    /// Two stamps closer than this (seconds) are the same state.
    pub const TOLERANCE: f64 = 1e-9;

    /// An empty timeline.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The state at `stamp`: the existing one within [`TOLERANCE`](Self::TOLERANCE), or a new
    /// state if `stamp` is newer than every state.
    ///
    /// # Errors
    /// [`PastStamp`] when `stamp` is older than the newest state and matches none; call
    /// [`insert_past`](Self::insert_past) if that is really meant.
    pub fn state_at(&mut self, stamp: f64) -> Result<Key, PastStamp> {
        if let Some(key) = self.find(stamp) {
            return Ok(key);
        }
        match self.states.last() {
            Some(&(newest, _)) if stamp < newest => Err(PastStamp { stamp, newest }),
            _ => Ok(self.push(stamp)),
        }
    }

    /// The state at `stamp`, created where it belongs in stamp order even if newer states exist
    /// (an existing state within tolerance is returned as is).
    ///
    /// The new key's index is the next free one, so after this call key order is no longer stamp
    /// order; iterate with [`states`](Self::states), which is always in stamp order. Backends that
    /// assume states arrive in time order (filters) may reject a factor on such a state.
    pub fn insert_past(&mut self, stamp: f64) -> Key {
        if let Some(key) = self.find(stamp) {
            return key;
        }
        let key = Key::new('x', self.next_state);
        self.next_state += 1;
        let at = self.states.partition_point(|&(s, _)| s < stamp);
        self.states.insert(at, (stamp, key));
        key
    }

    fn push(&mut self, stamp: f64) -> Key {
        let key = Key::new('x', self.next_state);
        self.next_state += 1;
        self.states.push((stamp, key));
        key
    }

    /// The existing state within tolerance of `stamp`, if any.
    #[must_use]
    pub fn find(&self, stamp: f64) -> Option<Key> {
        let at = self.states.partition_point(|&(s, _)| s < stamp);
        [at.checked_sub(1), Some(at)]
            .into_iter()
            .flatten()
            .filter_map(|i| self.states.get(i))
            .find(|(s, _)| (s - stamp).abs() <= Self::TOLERANCE)
            .map(|&(_, k)| k)
    }

    /// The stamp of state `key`, if it is one of this timeline's states.
    #[must_use]
    pub fn stamp_of(&self, key: Key) -> Option<f64> {
        self.states.iter().find(|(_, k)| *k == key).map(|&(s, _)| s)
    }

    /// The newest state.
    #[must_use]
    pub fn latest(&self) -> Option<(f64, Key)> {
        self.states.last().copied()
    }

    /// The state just before `stamp` (strictly older, beyond tolerance).
    #[must_use]
    pub fn before(&self, stamp: f64) -> Option<(f64, Key)> {
        let at = self
            .states
            .partition_point(|&(s, _)| s < stamp - Self::TOLERANCE);
        at.checked_sub(1).and_then(|i| self.states.get(i)).copied()
    }

    /// `(stamp, key)` for every state, in stamp order.
    pub fn states(&self) -> impl ExactSizeIterator<Item = (f64, Key)> + '_ {
        self.states.iter().copied()
    }

    /// The number of states.
    #[must_use]
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are no states.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The key of the named variable `name` (`n0`, `n1`, … in order of first use), created on
    /// first use and stable afterwards.
    pub fn named(&mut self, name: &str) -> Key {
        if let Some(&key) = self.names.get(name) {
            return key;
        }
        let key = Key::new('n', self.names.len() as u64);
        self.names.insert(name.to_owned(), key);
        key
    }

    /// The key of `name` if it has been used.
    #[must_use]
    pub fn get_named(&self, name: &str) -> Option<Key> {
        self.names.get(name).copied()
    }

    /// `(name, key)` for every named variable, in name order.
    pub fn names(&self) -> impl Iterator<Item = (&str, Key)> + '_ {
        self.names.iter().map(|(n, k)| (n.as_str(), *k))
    }
}
