//! The local ENU datum: fixed once (from config or from the first valid fix), reported when it is
//! fixed, and never silently reset — a later attempt to set it again is an error.

use crate::geodesy::{EnuFrame, Geodetic};

/// Where the datum came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DatumSource {
    /// Given in the pipeline config.
    Config,
    /// The first valid fix of the log, at this stamp [s].
    FirstFix {
        /// Stamp of the fix [s since the log's epoch].
        stamp: f64,
    },
}

/// Errors of the datum lifecycle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DatumError {
    /// The datum was already fixed; re-setting it would silently move every ENU position.
    #[error(
        "the ENU datum is already fixed at ({:.9}°, {:.9}°, {:.3} m) from {existing_source:?}; \
         refusing to re-set it to ({:.9}°, {:.9}°, {:.3} m)",
        existing.lat_deg(), existing.lon_deg(), existing.alt,
        attempted.lat_deg(), attempted.lon_deg(), attempted.alt
    )]
    AlreadySet {
        /// The datum in force.
        existing: Geodetic,
        /// Where it came from.
        existing_source: DatumSource,
        /// The origin that was refused.
        attempted: Geodetic,
    },
    /// The proposed origin is not a valid geodetic position.
    #[error("invalid datum origin ({lat}, {lon}, {alt}) [rad, rad, m]")]
    Invalid {
        /// Latitude [rad].
        lat: f64,
        /// Longitude [rad].
        lon: f64,
        /// Height [m].
        alt: f64,
    },
}

/// The ENU datum of a run: unset, then fixed exactly once.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Datum {
    state: Option<(EnuFrame, DatumSource)>,
}

impl Datum {
    /// An unset datum.
    pub fn unset() -> Self {
        Self::default()
    }

    /// A datum fixed from config.
    pub fn from_config(origin: Geodetic) -> Result<Self, DatumError> {
        let mut d = Self::unset();
        d.set(origin, DatumSource::Config)?;
        Ok(d)
    }

    /// Fix the datum. Fails if it is already fixed (even to the same origin from another
    /// source: the lifecycle is explicit) or if the origin is invalid. On success returns the
    /// one-line log message describing the datum, which callers report (stderr) once.
    pub fn set(&mut self, origin: Geodetic, source: DatumSource) -> Result<String, DatumError> {
        if let Some((frame, existing_source)) = &self.state {
            return Err(DatumError::AlreadySet {
                existing: frame.origin(),
                existing_source: *existing_source,
                attempted: origin,
            });
        }
        if !origin.is_valid() {
            return Err(DatumError::Invalid {
                lat: origin.lat,
                lon: origin.lon,
                alt: origin.alt,
            });
        }
        self.state = Some((EnuFrame::new(origin), source));
        Ok(self.describe().unwrap_or_default())
    }

    /// Fix the datum from a fix if it is still unset; returns the log message when this call
    /// fixed it, `None` when it was already fixed (the normal case after the first fix).
    pub fn init_from_fix(
        &mut self,
        origin: Geodetic,
        stamp: f64,
    ) -> Result<Option<String>, DatumError> {
        if self.is_set() {
            return Ok(None);
        }
        self.set(origin, DatumSource::FirstFix { stamp }).map(Some)
    }

    /// Whether the datum is fixed.
    pub fn is_set(&self) -> bool {
        self.state.is_some()
    }

    /// The ENU frame, once fixed.
    pub fn frame(&self) -> Option<&EnuFrame> {
        self.state.as_ref().map(|(f, _)| f)
    }

    /// Where the datum came from, once fixed.
    pub fn source(&self) -> Option<DatumSource> {
        self.state.as_ref().map(|(_, s)| *s)
    }

    /// A one-line description for the log, once fixed.
    pub fn describe(&self) -> Option<String> {
        self.state.as_ref().map(|(f, s)| {
            let o = f.origin();
            let from = match s {
                DatumSource::Config => "config".to_string(),
                DatumSource::FirstFix { stamp } => {
                    format!("the first valid fix (t = {stamp:.3} s)")
                }
            };
            format!(
                "gnss: ENU datum fixed at lat {:.9}°, lon {:.9}°, h {:.3} m (WGS-84) from {from}",
                o.lat_deg(),
                o.lon_deg(),
                o.alt
            )
        })
    }
}
