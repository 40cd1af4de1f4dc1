//! [`Stream`]: several [`Source`]s merged into one time-ordered measurement stream (a k-way
//! merge by stamp, ties going to the earlier source), with the order policy of
//! [`StreamConfig`] enforced per source.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::{BuildContext, ConfigError, Measurement, Source, SourceError};

/// How strictly each source's stamps must be ordered.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum OrderPolicy {
    /// `order = "strict"` (default): within a source, stamps never decrease, and one channel
    /// never repeats a stamp (equal stamps on different channels — simultaneous readings — are
    /// fine).
    #[default]
    Strict,
    /// `order = { reorder_window = 0.05 }`: measurements up to this many seconds late (relative
    /// to the newest stamp read from the same source) are buffered and re-sorted; older ones are
    /// an error.
    ReorderWindow(f64),
}

// `"strict"` or `{ reorder_window = 0.05 }` in every format (serde's externally tagged enums are
// maps in TOML/JSON but YAML tags in serde_norway, so the two forms are written by hand).
impl Serialize for OrderPolicy {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match self {
            Self::Strict => s.serialize_str("strict"),
            Self::ReorderWindow(w) => {
                let mut map = s.serialize_map(Some(1))?;
                map.serialize_entry("reorder_window", w)?;
                map.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for OrderPolicy {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = OrderPolicy;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("\"strict\" or { reorder_window = SECONDS }")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<OrderPolicy, E> {
                match v {
                    "strict" => Ok(OrderPolicy::Strict),
                    _ => Err(E::unknown_variant(v, &["strict", "reorder_window"])),
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<OrderPolicy, A::Error> {
                use serde::de::Error;
                let mut window = None;
                while let Some(key) = map.next_key::<String>()? {
                    match key.as_str() {
                        "reorder_window" if window.is_none() => {
                            window = Some(map.next_value::<f64>()?);
                        }
                        "reorder_window" => {
                            return Err(A::Error::duplicate_field("reorder_window"));
                        }
                        _ => return Err(A::Error::unknown_field(&key, &["reorder_window"])),
                    }
                }
                window
                    .map(OrderPolicy::ReorderWindow)
                    .ok_or_else(|| A::Error::missing_field("reorder_window"))
            }
        }
        d.deserialize_any(V)
    }
}

/// The `[stream]` table: the order policy.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StreamConfig {
    /// The order policy.
    pub order: OrderPolicy,
}

impl StreamConfig {
    /// Checks the reorder window is finite and non-negative.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] on `order.reorder_window`.
    pub fn validate(&self, ctx: &BuildContext) -> Result<(), ConfigError> {
        match self.order {
            OrderPolicy::ReorderWindow(w) if !(w.is_finite() && w >= 0.0) => Err(ctx.invalid(
                "order.reorder_window",
                format!("a finite number of seconds ≥ 0, not {w}"),
            )),
            _ => Ok(()),
        }
    }
}

/// A measurement stream that cannot go on. All variants are bad input (exit code 2).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StreamError {
    /// A source failed to read or parse.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A stamp that is NaN or infinite.
    #[error("{}:{line}: source {source_name}: time stamp is {stamp}, expected a finite number of seconds", .file.display())]
    BadStamp {
        /// The source's name.
        source_name: String,
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// The stamp.
        stamp: f64,
    },
    /// A stamp out of order within one source (see [`OrderPolicy`]).
    #[error(
        "{}:{line}: source {source_name}: time stamp {stamp} is {what} the previous {previous}; \
         {hint}",
        .file.display()
    )]
    OutOfOrder {
        /// The source's name.
        source_name: String,
        /// The file.
        file: PathBuf,
        /// The line.
        line: usize,
        /// The offending stamp.
        stamp: f64,
        /// The stamp it should not precede (the newest so far, or the repeated one).
        previous: f64,
        /// "before" or "a repeat of".
        what: &'static str,
        /// What to do about it.
        hint: String,
    },
}

impl StreamError {
    /// Always true: stream errors are bad input data.
    #[must_use]
    pub fn is_input_error(&self) -> bool {
        true
    }
}

/// A buffered measurement, ordered by (stamp, arrival) — min-heap via reversed `Ord`.
#[derive(Debug)]
struct Pending {
    seq: u64,
    m: Measurement,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    fn cmp(&self, other: &Self) -> Ordering {
        // Reversed: BinaryHeap is a max-heap, we want the smallest stamp on top.
        other
            .m
            .stamp
            .total_cmp(&self.m.stamp)
            .then(other.seq.cmp(&self.seq))
    }
}

struct Lane {
    source: Box<dyn Source>,
    buffer: BinaryHeap<Pending>,
    exhausted: bool,
    /// Newest stamp read, and the channels read at exactly that stamp (strict duplicates).
    newest: Option<f64>,
    channels_at_newest: Vec<String>,
    seq: u64,
}

impl Lane {
    fn check(&self, m: &Measurement, policy: OrderPolicy) -> Result<(), StreamError> {
        let name = || self.source.name().to_owned();
        if !m.stamp.is_finite() {
            return Err(StreamError::BadStamp {
                source_name: name(),
                file: m.origin.file.clone(),
                line: m.origin.line,
                stamp: m.stamp,
            });
        }
        let Some(newest) = self.newest else {
            return Ok(());
        };
        let out_of_order = |previous: f64, what: &'static str, hint: String| {
            Err(StreamError::OutOfOrder {
                source_name: self.source.name().to_owned(),
                file: m.origin.file.clone(),
                line: m.origin.line,
                stamp: m.stamp,
                previous,
                what,
                hint,
            })
        };
        match policy {
            OrderPolicy::Strict if m.stamp < newest => out_of_order(
                newest,
                "before",
                "sort the file by time, or set [stream] order = { reorder_window = SECONDS }"
                    .to_owned(),
            ),
            OrderPolicy::Strict
                if m.stamp == newest && self.channels_at_newest.contains(&m.channel) =>
            {
                out_of_order(
                    newest,
                    "a repeat (same channel) of",
                    format!("remove the duplicate {:?} reading", m.channel),
                )
            }
            OrderPolicy::ReorderWindow(w) if newest - m.stamp > w => out_of_order(
                newest,
                "before",
                format!(
                    "it is {:.6} s late, more than the reorder window of {w} s",
                    newest - m.stamp
                ),
            ),
            _ => Ok(()),
        }
    }

    fn record(&mut self, m: &Measurement) {
        match self.newest {
            Some(n) if m.stamp == n => self.channels_at_newest.push(m.channel.clone()),
            Some(n) if m.stamp < n => {}
            _ => {
                self.newest = Some(m.stamp);
                self.channels_at_newest.clear();
                self.channels_at_newest.push(m.channel.clone());
            }
        }
    }

    /// The stamp of the next measurement this lane can release, reading ahead as needed.
    fn head(&mut self, policy: OrderPolicy) -> Result<Option<f64>, StreamError> {
        loop {
            if let Some(top) = self.buffer.peek() {
                let ready = match policy {
                    OrderPolicy::Strict => true,
                    OrderPolicy::ReorderWindow(w) => {
                        self.exhausted || self.newest.is_some_and(|n| n - top.m.stamp >= w)
                    }
                };
                if ready {
                    return Ok(Some(top.m.stamp));
                }
            } else if self.exhausted {
                return Ok(None);
            }
            match self.source.next_measurement() {
                None => self.exhausted = true,
                Some(Err(e)) => {
                    self.exhausted = true;
                    return Err(e.into());
                }
                Some(Ok(m)) => {
                    if let Err(e) = self.check(&m, policy) {
                        self.exhausted = true;
                        self.buffer.clear();
                        return Err(e);
                    }
                    self.record(&m);
                    self.seq += 1;
                    self.buffer.push(Pending { seq: self.seq, m });
                }
            }
        }
    }
}

/// Several sources merged into one stream in stamp order.
///
/// # Example
/// ```
/// use estimate_core::{Measurement, Origin, OrderPolicy, Source, SourceError, Stream};
/// struct Vec1(String, std::vec::IntoIter<f64>);
/// impl Source for Vec1 {
///     fn name(&self) -> &str { &self.0 }
///     fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
///         let t = self.1.next()?;
///         Some(Ok(Measurement::new(t, self.0.clone(), Origin::new("<memory>", 0), t)))
///     }
/// }
/// let a = Vec1("a".into(), vec![0.0, 2.0].into_iter());
/// let b = Vec1("b".into(), vec![1.0, 2.0].into_iter());
/// let stream = Stream::new(vec![Box::new(a), Box::new(b)], OrderPolicy::Strict);
/// let order: Vec<(f64, String)> = stream.map(|m| m.map(|m| (m.stamp, m.channel)))
///     .collect::<Result<_, _>>()?;
/// assert_eq!(order, [(0.0, "a".into()), (1.0, "b".into()), (2.0, "a".into()), (2.0, "b".into())]);
/// # Ok::<(), estimate_core::StreamError>(())
/// ```
pub struct Stream {
    lanes: Vec<Lane>,
    policy: OrderPolicy,
    failed: bool,
}

impl core::fmt::Debug for Stream {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Stream")
            .field(
                "sources",
                &self
                    .lanes
                    .iter()
                    .map(|l| l.source.name())
                    .collect::<Vec<_>>(),
            )
            .field("policy", &self.policy)
            .finish_non_exhaustive()
    }
}

impl Stream {
    /// Merges `sources` (ties go to the earlier one) under `policy`.
    #[must_use]
    pub fn new(sources: Vec<Box<dyn Source>>, policy: OrderPolicy) -> Self {
        let lanes = sources
            .into_iter()
            .map(|source| Lane {
                source,
                buffer: BinaryHeap::new(),
                exhausted: false,
                newest: None,
                channels_at_newest: Vec::new(),
                seq: 0,
            })
            .collect();
        Self {
            lanes,
            policy,
            failed: false,
        }
    }

    fn next_inner(&mut self) -> Result<Option<Measurement>, StreamError> {
        let mut best: Option<(usize, f64)> = None;
        for (i, lane) in self.lanes.iter_mut().enumerate() {
            if let Some(stamp) = lane.head(self.policy)? {
                if best.is_none_or(|(_, b)| stamp < b) {
                    best = Some((i, stamp));
                }
            }
        }
        Ok(best
            .and_then(|(i, _)| self.lanes.get_mut(i))
            .and_then(|lane| lane.buffer.pop())
            .map(|p| p.m))
    }
}

impl Iterator for Stream {
    type Item = Result<Measurement, StreamError>;

    /// The next measurement in stamp order; after an error the stream ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.next_inner() {
            Ok(m) => m.map(Ok),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}
