//! [`Measurement`]: one time-stamped reading from a data source, with where it came from and a
//! type-erased [`Payload`] that the sensor plugin which understands it downcasts.
//!
//! The payload is open: any `T: Any + Debug + Send + Sync` is a payload (blanket impl), so a
//! downstream crate defines its own measurement type (a UWB range, a wheel-tick count) without
//! touching this crate, and its sensor recovers it with [`Measurement::payload_as`].

use std::path::PathBuf;
use std::sync::Arc;

use core::any::Any;

/// The data carried by a [`Measurement`]: any `'static` type that is `Debug + Send + Sync`.
///
/// There is a blanket implementation, so nothing has to be implemented by hand; downcast with
/// [`downcast_ref`](trait.Payload.html#method.downcast_ref) (on `dyn Payload`) or
/// [`Measurement::payload_as`].
///
/// # Example
/// ```
/// use std::sync::Arc;
/// use estimate_core::Payload;
/// #[derive(Debug)]
/// struct Range { metres: f64 }
/// let p: Arc<dyn Payload> = Arc::new(Range { metres: 3.5 });
/// assert_eq!(p.downcast_ref::<Range>().map(|r| r.metres), Some(3.5));
/// assert!(p.downcast_ref::<f64>().is_none());
/// ```
pub trait Payload: Any + core::fmt::Debug + Send + Sync {
    /// Upcast, for downcasting to the concrete type.
    fn as_any(&self) -> &dyn Any;
    /// The Rust type name of the payload, for messages.
    fn type_name(&self) -> &'static str;
}

impl<T: Any + core::fmt::Debug + Send + Sync> Payload for T {
    fn as_any(&self) -> &dyn Any {
        self
    }

    fn type_name(&self) -> &'static str {
        core::any::type_name::<T>()
    }
}

impl dyn Payload {
    /// The payload as a `T`, if it is one.
    #[must_use]
    pub fn downcast_ref<T: Any>(&self) -> Option<&T> {
        self.as_any().downcast_ref::<T>()
    }

    /// Whether the payload is a `T`.
    #[must_use]
    pub fn is<T: Any>(&self) -> bool {
        self.as_any().is::<T>()
    }
}

/// Where a measurement came from: a file (or another named origin) and a 1-based line number
/// (0 when the origin has no lines, e.g. an in-memory or binary source).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Origin {
    /// The file the measurement was read from, as given in the config (or a label such as
    /// `"<memory>"`).
    pub file: PathBuf,
    /// The 1-based line, or 0 when unknown.
    pub line: usize,
}

impl Origin {
    /// An origin at `line` of `file`.
    #[must_use]
    pub fn new(file: impl Into<PathBuf>, line: usize) -> Self {
        Self {
            file: file.into(),
            line,
        }
    }
}

impl core::fmt::Display for Origin {
    /// `file:line`, or just `file` when the line is unknown.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.line == 0 {
            write!(f, "{}", self.file.display())
        } else {
            write!(f, "{}:{}", self.file.display(), self.line)
        }
    }
}

/// One time-stamped reading, as a [`Source`](crate::Source) yields it.
///
/// # Example
/// ```
/// use estimate_core::{Measurement, Origin};
/// let m = Measurement::new(1.5, "uwb", Origin::new("log.csv", 7), 3.25_f64);
/// assert_eq!(m.payload_as::<f64>(), Some(&3.25));
/// assert_eq!(m.origin.to_string(), "log.csv:7");
/// ```
#[derive(Debug, Clone)]
pub struct Measurement {
    /// Seconds since the log's epoch.
    pub stamp: f64,
    /// The channel (sensor stream) name, matched by sensors' [`accepts`](crate::Sensor::accepts).
    pub channel: String,
    /// Where it was read from, for error messages.
    pub origin: Origin,
    /// The data; shared, so fanning a measurement out to several sensors costs no copy.
    pub payload: Arc<dyn Payload>,
}

impl Measurement {
    /// A measurement with the given payload.
    #[must_use]
    pub fn new(
        stamp: f64,
        channel: impl Into<String>,
        origin: Origin,
        payload: impl Payload,
    ) -> Self {
        Self {
            stamp,
            channel: channel.into(),
            origin,
            payload: Arc::new(payload),
        }
    }

    /// The payload as a `T`, if it is one.
    #[must_use]
    pub fn payload_as<T: Any>(&self) -> Option<&T> {
        self.payload.downcast_ref::<T>()
    }
}
