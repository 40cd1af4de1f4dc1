//! [`Key`]: the identifier of one variable (a state at a stamp, a bias, a landmark).

use serde::{Deserialize, Serialize};

/// The identifier of a variable in [`Values`](crate::Values) and in a factor's key list.
///
/// A key is a symbol character and an index, packed like GTSAM's `Symbol` (`x5` is the state
/// with index 5, `b0` a bias, `l12` a landmark). The packing is an implementation detail; compare
/// and hash keys, print them with `Display`.
///
/// # Example
/// ```
/// use estimate_core::Key;
/// let k = Key::new('x', 5);
/// assert_eq!(k.symbol(), 'x');
/// assert_eq!(k.index(), 5);
/// assert_eq!(k.to_string(), "x5");
/// ```
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Key(u64);

impl Key {
    const INDEX_BITS: u32 = 56;
    const INDEX_MASK: u64 = (1 << Self::INDEX_BITS) - 1;

    /// The key `symbol` + `index`. Symbols are ASCII characters; the index keeps its low 56 bits.
    #[must_use]
    pub const fn new(symbol: char, index: u64) -> Self {
        Key((((symbol as u64) & 0xff) << Self::INDEX_BITS) | (index & Self::INDEX_MASK))
    }

    /// The symbol character.
    #[must_use]
    pub const fn symbol(self) -> char {
        ((self.0 >> Self::INDEX_BITS) as u8) as char
    }

    /// The index.
    #[must_use]
    pub const fn index(self) -> u64 {
        self.0 & Self::INDEX_MASK
    }
}

impl core::fmt::Display for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}{}", self.symbol(), self.index())
    }
}

impl core::fmt::Debug for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Display::fmt(self, f)
    }
}
