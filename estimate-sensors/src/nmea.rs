//! NMEA 0183 reader for the position sentences GGA and RMC, with the accuracy sentences GSA (DOP)
//! and GST (error statistics), parsed with the `nmea` crate (AeroRust, <https://crates.io/crates/nmea>).
//!
//! Every `$` sentence must carry a valid `*hh` checksum (XOR of the bytes between `$` and `*`);
//! a bad sentence is reported as [`ReaderError::Parse`] with its line, the failing field and the
//! reason, and the [`OnError`] policy decides whether the log fails or the line is skipped (and
//! kept in [`NmeaLog::skipped`]). Talker ids are not checked (`GP`, `GN`, `GL`, ... all accepted);
//! other sentence types (GSV, VTG, proprietary `$P...`, ...) are checksum-verified and otherwise
//! ignored. What this module adds to the crate is listed at [`parse_sentence`].
//!
//! Fixes: each GGA with fix quality ≥ 1 gives a [`GnssFix`] with ellipsoidal height =
//! orthometric altitude + geoid separation (field 11, 0 if empty). RMC sentences supply the date
//! (and, only when the log has no GGA at all, the fixes themselves — status `A` only, with no
//! altitude, `alt = NaN`). Times: the RMC date and time of day give UTC seconds; a GGA takes the
//! date of the nearest RMC, with midnight roll-over detected as a jump of more than 12 h in the
//! time of day. Stamps are seconds since the log's epoch, the first timed sentence.
//!
//! Covariances: each GGA fix gets the ENU covariance of [`NmeaAccuracy`] — from a GST of the
//! same UTC time when the log has one, else from HDOP (and the epoch's GSA VDOP) times the UERE
//! of the fix quality; see [`accuracy`]. A GSA belongs to the GGA of its epoch: the GGA before
//! it (receivers send GGA first), or for GSAs before the log's first GGA, that GGA.

pub mod accuracy;

use std::path::Path;

pub use accuracy::{CovarianceSource, Gsa, Gst, NmeaAccuracy, UereTable};

use ::nmea::sentences::rmc::RmcStatusOfFix;
use ::nmea::sentences::{FixType, parse_gga, parse_gsa, parse_gst, parse_rmc};
use ::nmea::{NmeaSentence, SentenceType, parse_nmea_sentence};
use chrono::{Datelike, Timelike};

use crate::gnss::GnssFix;
use crate::readers::{OnError, ReaderError, read_text};

/// Options of the NMEA reader.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NmeaOptions {
    /// What to do with a malformed sentence (`"skip"` or `"fail"`).
    pub on_error: OnError,
    /// Whether a sentence without a `*hh` checksum is an error (default true).
    pub require_checksum: bool,
    /// How fixes get their covariance (default: GST, else HDOP × UERE).
    pub accuracy: NmeaAccuracy,
}

impl Default for NmeaOptions {
    fn default() -> Self {
        Self {
            on_error: OnError::Fail,
            require_checksum: true,
            accuracy: NmeaAccuracy::default(),
        }
    }
}

/// A parsed GGA sentence (global positioning system fix data).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// UTC time of day [s].
    pub time_of_day: f64,
    /// Latitude [deg], `None` when empty (no fix).
    pub lat: Option<f64>,
    /// Longitude [deg], `None` when empty.
    pub lon: Option<f64>,
    /// Fix quality (0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, ...).
    pub quality: u8,
    /// Satellites in use, if given.
    pub satellites: Option<u32>,
    /// Horizontal dilution of precision, if given.
    pub hdop: Option<f64>,
    /// Altitude above mean sea level [m], if given.
    pub altitude_msl: Option<f64>,
    /// Geoid separation (ellipsoid above geoid) [m], if given.
    pub geoid_separation: Option<f64>,
}

/// A parsed RMC sentence (recommended minimum data).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// UTC time of day [s].
    pub time_of_day: f64,
    /// Status `A` (valid) or `V` (warning).
    pub valid: bool,
    /// Latitude [deg], if given.
    pub lat: Option<f64>,
    /// Longitude [deg], if given.
    pub lon: Option<f64>,
    /// Speed over ground [knots], if given.
    pub speed_knots: Option<f64>,
    /// Course over ground [deg], if given.
    pub course_deg: Option<f64>,
    /// Days since 1970-01-01 of the UTC date.
    pub days: i64,
}

/// One sentence the reader understands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sentence {
    /// A GGA fix.
    Gga(Gga),
    /// An RMC record.
    Rmc(Rmc),
    /// A GSA record (dilutions of precision).
    Gsa(Gsa),
    /// A GST record (pseudorange error statistics).
    Gst(Gst),
    /// A well-formed sentence of another type (ignored).
    Other,
}

/// Why a sentence is malformed: the field and the reason (turned into a [`ReaderError::Parse`]
/// with the file and line by [`parse_nmea`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SentenceError {
    /// The failing field (`checksum`, `latitude`, `time`, ...).
    pub field: String,
    /// What was expected.
    pub expected: String,
    /// What was found.
    pub found: String,
}

fn bad(field: &str, expected: impl Into<String>, found: &str) -> SentenceError {
    SentenceError {
        field: field.to_string(),
        expected: expected.into(),
        found: found.to_string(),
    }
}

/// A fix read from an NMEA log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NmeaFix {
    /// Seconds since the log's epoch.
    pub stamp: f64,
    /// The fix, with the covariance of [`NmeaOptions::accuracy`] (none without GST or HDOP).
    pub fix: GnssFix,
    /// The 1-based line of the sentence.
    pub line: usize,
    /// GGA fix quality (1 for RMC-derived fixes).
    pub quality: u8,
    /// GGA horizontal dilution of precision, if given.
    pub hdop: Option<f64>,
    /// The epoch's GSA vertical dilution of precision, if any.
    pub vdop: Option<f64>,
    /// Where the covariance came from, if there is one.
    pub covariance_source: Option<CovarianceSource>,
}

/// The fixes of an NMEA log, its epoch and the lines skipped under `on_error = "skip"`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NmeaLog {
    /// The epoch as UTC seconds since 1970 when the log has an RMC date, else `None` (stamps are
    /// then relative to the first sentence's time of day).
    pub epoch_unix: Option<f64>,
    /// The fixes in file order.
    pub fixes: Vec<NmeaFix>,
    /// The malformed lines that were skipped.
    pub skipped: Vec<ReaderError>,
}

/// The data fields of the sentences the reader parses, in order: (name, what is expected). A
/// parse error of the `nmea` crate is located in a field by where its parser stopped.
const GGA_FIELDS: &[(&str, &str)] = &[
    ("time", "UTC time hhmmss(.ss)"),
    ("latitude", "ddmm.mmmm"),
    ("latitude hemisphere", "`N` or `S`"),
    ("longitude", "dddmm.mmmm"),
    ("longitude hemisphere", "`E` or `W`"),
    ("quality", "a fix quality digit 0-9"),
    ("satellites", "an integer"),
    ("hdop", "a number"),
    ("altitude", "a number"),
    ("altitude unit", "`M`"),
    ("geoid separation", "a number"),
    ("geoid separation unit", "`M`"),
];
const RMC_FIELDS: &[(&str, &str)] = &[
    ("time", "UTC time hhmmss(.ss)"),
    ("status", "`A`, `D` or `V`"),
    ("latitude", "ddmm.mmmm"),
    ("latitude hemisphere", "`N` or `S`"),
    ("longitude", "dddmm.mmmm"),
    ("longitude hemisphere", "`E` or `W`"),
    ("speed", "a number"),
    ("course", "a number"),
    ("date", "a valid ddmmyy date"),
    ("magnetic variation", "a number"),
    ("magnetic variation direction", "`E` or `W`"),
    ("mode", "an FAA mode indicator letter"),
    ("navigation status", "a navigation status letter"),
];
const GSA_FIELDS: &[(&str, &str)] = &[
    ("mode", "`M` or `A`"),
    ("fix type", "`1`, `2` or `3`"),
    ("satellite 1", "a PRN number"),
    ("satellite 2", "a PRN number"),
    ("satellite 3", "a PRN number"),
    ("satellite 4", "a PRN number"),
    ("satellite 5", "a PRN number"),
    ("satellite 6", "a PRN number"),
    ("satellite 7", "a PRN number"),
    ("satellite 8", "a PRN number"),
    ("satellite 9", "a PRN number"),
    ("satellite 10", "a PRN number"),
    ("satellite 11", "a PRN number"),
    ("satellite 12", "a PRN number"),
    ("pdop", "a number"),
    ("hdop", "a number"),
    ("vdop", "a number"),
];
const GST_FIELDS: &[(&str, &str)] = &[
    ("time", "UTC time hhmmss(.ss)"),
    ("rms", "a number"),
    ("semi-major sigma", "a number"),
    ("semi-minor sigma", "a number"),
    ("orientation", "a number"),
    ("latitude sigma", "a number"),
    ("longitude sigma", "a number"),
    ("altitude sigma", "a number"),
];

/// A parse error of the `nmea` crate in the data of a `kind` sentence, located in its field:
/// the crate's parsers stop at the failing field, so the commas before the unparsed rest count
/// the field; a parser that ran out of input means too few fields.
fn data_error(
    kind: &str,
    data: &str,
    fields: &[(&str, &str)],
    e: &::nmea::Error<'_>,
) -> SentenceError {
    let too_few = |found: &str| {
        bad(
            "fields",
            format!("{} comma-separated {kind} fields", fields.len()),
            found,
        )
    };
    let ::nmea::Error::ParsingError(nom::Err::Error(stop) | nom::Err::Failure(stop)) = e else {
        return bad(
            "sentence",
            format!("a valid {kind} sentence"),
            &e.to_string(),
        );
    };
    if stop.input.is_empty() {
        return too_few(&data.split(',').count().to_string());
    }
    let at = data.len().saturating_sub(stop.input.len());
    let index = data.get(..at).map_or(0, |s| s.matches(',').count());
    match fields.get(index) {
        Some((name, expected)) => bad(name, *expected, field(data, index)),
        None => too_few(field(data, index)),
    }
}

/// A framing error of the `nmea` crate (`$`, talker + type, `*hh`), located by where it
/// stopped in `framed`.
fn frame_error(framed: &str, e: &::nmea::Error<'_>) -> SentenceError {
    let address = framed
        .get(1..)
        .and_then(|a| a.split([',', '*']).next())
        .unwrap_or_default();
    match e {
        ::nmea::Error::ParsingError(nom::Err::Error(stop) | nom::Err::Failure(stop)) => {
            match framed.len().saturating_sub(stop.input.len()) {
                0 => bad("start", "a sentence starting with `$`", framed),
                1..=6 => bad(
                    "address",
                    "a talker and an NMEA 0183 sentence type such as GPGGA",
                    address,
                ),
                _ => bad(
                    "checksum",
                    "two hex digits after `*`",
                    framed.rsplit('*').next().unwrap_or_default(),
                ),
            }
        }
        ::nmea::Error::SentenceLength(n) => bad(
            "length",
            format!("at most {} characters", ::nmea::SENTENCE_MAX_LEN),
            &n.to_string(),
        ),
        other => bad("sentence", "an NMEA 0183 sentence", &other.to_string()),
    }
}

/// The `nmea` crate keeps DOPs, altitudes, speeds and GST sigmas as `f32`, rounded from the
/// sentence's decimal; the shortest decimal that round-trips that `f32` (its `Display`) is the
/// sentence's own for the ≤ 7 significant digits receivers send, so parsing it as `f64` gives
/// `0.9`, not `0.899999976`.
fn widen(v: Option<f32>) -> Option<f64> {
    v.map(|x| x.to_string().parse().unwrap_or(f64::from(x)))
}

fn seconds_of_day(t: chrono::NaiveTime) -> f64 {
    f64::from(t.num_seconds_from_midnight()) + f64::from(t.nanosecond()) / 1e9
}

fn required_time(time: Option<chrono::NaiveTime>, data: &str) -> Result<f64, SentenceError> {
    time.map(seconds_of_day)
        .ok_or_else(|| bad("time", "UTC time hhmmss(.ss)", field(data, 0)))
}

/// The crate's latitude or longitude (field `index` of `data`, `deg_digits` degree digits),
/// checked for what the crate does not check: minutes below 60 and the value within ±`limit`°.
fn checked_angle(
    (name, index): (&str, usize),
    data: &str,
    value: Option<f64>,
    deg_digits: usize,
    limit: f64,
) -> Result<Option<f64>, SentenceError> {
    let Some(v) = value else { return Ok(None) };
    let text = field(data, index);
    let minutes = text.get(deg_digits..).and_then(|m| m.parse::<f64>().ok());
    if minutes.is_some_and(|m| (0.0..60.0).contains(&m)) && v.abs() <= limit {
        return Ok(Some(v));
    }
    let form = if deg_digits == 2 {
        "ddmm.mmmm"
    } else {
        "dddmm.mmmm"
    };
    Err(bad(name, format!("{form} within ±{limit}°"), text))
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
pub fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(m);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn field(data: &str, i: usize) -> &str {
    data.split(',').nth(i).unwrap_or("")
}

fn gga(sentence: NmeaSentence<'_>) -> Result<Gga, SentenceError> {
    let data = sentence.data;
    // The crate's `FixType` ends at 8 (simulator); quality 9 (SBAS, sent by NMEA 4.x receivers)
    // is parsed as 2 (differential) and restored.
    let sbas = field(data, 5) == "9";
    let patched: String;
    let sentence = if sbas {
        patched = data
            .split(',')
            .enumerate()
            .map(|(i, f)| if i == 5 { "2" } else { f })
            .collect::<Vec<_>>()
            .join(",");
        NmeaSentence {
            data: &patched,
            ..sentence
        }
    } else {
        sentence
    };
    let g = parse_gga(sentence).map_err(|e| data_error("GGA", data, GGA_FIELDS, &e))?;
    let time_of_day = required_time(g.fix_time, data)?;
    let lat = checked_angle(("latitude", 1), data, g.latitude, 2, 90.0)?;
    let lon = checked_angle(("longitude", 3), data, g.longitude, 3, 180.0)?;
    let quality = match g.fix_type {
        _ if sbas => 9,
        Some(FixType::Gps) => 1,
        Some(FixType::DGps) => 2,
        Some(FixType::Pps) => 3,
        Some(FixType::Rtk) => 4,
        Some(FixType::FloatRtk) => 5,
        Some(FixType::Estimated) => 6,
        Some(FixType::Manual) => 7,
        Some(FixType::Simulation) => 8,
        Some(FixType::Invalid) | None => 0,
    };
    let altitude_msl = widen(g.altitude);
    if quality > 0 && (lat.is_none() || lon.is_none() || altitude_msl.is_none()) {
        return Err(bad(
            "position",
            "latitude, longitude and altitude for a fix with quality > 0",
            data,
        ));
    }
    Ok(Gga {
        time_of_day,
        lat,
        lon,
        quality,
        satellites: g.fix_satellites,
        hdop: widen(g.hdop),
        altitude_msl,
        geoid_separation: widen(g.geoid_separation),
    })
}

fn rmc(sentence: NmeaSentence<'_>) -> Result<Rmc, SentenceError> {
    let data = sentence.data;
    let r = parse_rmc(sentence).map_err(|e| data_error("RMC", data, RMC_FIELDS, &e))?;
    let time_of_day = required_time(r.fix_time, data)?;
    let days = r
        .fix_date
        .map(|d| days_from_civil(i64::from(d.year()), d.month(), d.day()))
        .ok_or_else(|| bad("date", "a valid ddmmyy date", field(data, 8)))?;
    let valid = r.status_of_fix != RmcStatusOfFix::Invalid;
    let lat = checked_angle(("latitude", 2), data, r.lat, 2, 90.0)?;
    let lon = checked_angle(("longitude", 4), data, r.lon, 3, 180.0)?;
    if valid && (lat.is_none() || lon.is_none()) {
        return Err(bad("position", "latitude and longitude for status A", data));
    }
    Ok(Rmc {
        time_of_day,
        valid,
        lat,
        lon,
        speed_knots: widen(r.speed_over_ground),
        course_deg: widen(r.true_course),
        days,
    })
}

/// Parse one NMEA sentence with the `nmea` crate, checksum verified.
///
/// The crate frames the sentence (`$`, talker, type, `*hh`) and parses the fields of GGA, RMC,
/// GSA and GST; its errors are located in the failing field ([`SentenceError::field`]). This
/// function adds what the crate does not do: the checksum comparison's report (computed vs
/// given), sentences without a checksum when `require_checksum` is false (the crate always
/// wants one), minutes below 60 and latitudes/longitudes within range, GGA fix quality 9
/// (SBAS), and the fields a fix needs (time, position, RMC date). Sentence types the crate
/// knows but this reader does not use (GSV, VTG, ...) are [`Sentence::Other`], and so are
/// well-formed sentences of types it does not know (proprietary `$P...` ones such as `PGRME` or
/// `PUBX`), checksum-verified here; a malformed address is an `address` error.
///
/// # Example
///
/// ```
/// use estimate_sensors::nmea::{Sentence, parse_sentence};
///
/// let s = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47";
/// let Ok(Sentence::Gga(gga)) = parse_sentence(s, true) else { panic!("not a GGA") };
/// assert!((gga.lat.unwrap_or(0.0) - 48.1173).abs() < 1e-9);
/// assert_eq!(gga.quality, 1);
/// // One flipped character breaks the checksum, and the error says so.
/// let err = parse_sentence(&s.replace("4807", "4808"), true).unwrap_err();
/// assert_eq!(err.field, "checksum");
/// ```
pub fn parse_sentence(s: &str, require_checksum: bool) -> Result<Sentence, SentenceError> {
    let s = s.trim();
    let has_checksum = s.contains('*');
    if !has_checksum && require_checksum {
        return Err(bad("checksum", "a `*hh` checksum at the end", s));
    }
    // Without a checksum (allowed by config) a placeholder lets the crate frame the sentence;
    // it is not compared.
    let placeholder: String;
    let framed = if has_checksum {
        s
    } else {
        placeholder = format!("{s}*00");
        &placeholder
    };
    let sentence = match parse_nmea_sentence(framed) {
        Ok(sentence) => sentence,
        Err(e) => return other_type(framed, has_checksum).unwrap_or(Err(frame_error(framed, &e))),
    };
    let computed = sentence.calc_checksum();
    if has_checksum && sentence.checksum != computed {
        return Err(bad(
            "checksum",
            format!("*{computed:02X} (computed)"),
            &format!("*{:02X}", sentence.checksum),
        ));
    }
    let data = sentence.data;
    match sentence.message_id {
        SentenceType::GGA => gga(sentence).map(Sentence::Gga),
        SentenceType::RMC => rmc(sentence).map(Sentence::Rmc),
        SentenceType::GSA => {
            let g = parse_gsa(sentence).map_err(|e| data_error("GSA", data, GSA_FIELDS, &e))?;
            Ok(Sentence::Gsa(Gsa {
                pdop: widen(g.pdop),
                hdop: widen(g.hdop),
                vdop: widen(g.vdop),
            }))
        }
        SentenceType::GST => {
            let g = parse_gst(sentence).map_err(|e| data_error("GST", data, GST_FIELDS, &e))?;
            Ok(Sentence::Gst(Gst {
                time_of_day: required_time(g.time, data)?,
                rms: widen(g.rms_sd),
                sigma_major: widen(g.ellipse_semi_major_sd),
                sigma_minor: widen(g.ellipse_semi_minor_sd),
                orientation_deg: widen(g.err_ellipse_orientation),
                sigma_lat: widen(g.lat_sd),
                sigma_lon: widen(g.long_sd),
                sigma_alt: widen(g.alt_sd),
            }))
        }
        _ => Ok(Sentence::Other),
    }
}

/// The NMEA 0183 checksum of a sentence's `body` (the text between `$` and `*`): the XOR of its
/// bytes, written after `*` as two upper-case hex digits.
///
/// ```
/// assert_eq!(estimate_sensors::nmea::checksum("GPXDR,C,19.5,C,AIRT"), 0x44);
/// ```
#[must_use]
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0u8, |c, b| c ^ b)
}

/// A sentence whose type the `nmea` crate does not frame (proprietary `$P...` sentences such as
/// `PGRME` or `PUBX`, and standard types it does not list) but whose frame is well formed: an
/// address of a talker + a three-letter type (5 characters) or `P` + a manufacturer code and a
/// type (at least 4), upper-case letters and digits, then `,` or `*`. It is checksum-verified
/// here (the XOR of the bytes between `$` and `*`, as NMEA 0183 defines it: the crate computes it only
/// for the sentences it frames) and otherwise ignored, as the types the crate knows but this
/// reader does not use. `None` when the address is not such an address (the crate's error
/// stands).
fn other_type(framed: &str, has_checksum: bool) -> Option<Result<Sentence, SentenceError>> {
    let body = framed.strip_prefix('$')?;
    let (content, given) = body.rsplit_once('*')?;
    let address = content.split(',').next()?;
    let well_formed = address
        .bytes()
        .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit());
    let standard = address.len() == 5 && !address.starts_with('P');
    let proprietary = address.len() >= 4 && address.starts_with('P');
    if !well_formed || !(standard || proprietary) {
        return None;
    }
    if !has_checksum {
        return Some(Ok(Sentence::Other));
    }
    let computed = checksum(content);
    Some(match u8::from_str_radix(given, 16) {
        Ok(g) if given.len() == 2 && g == computed => Ok(Sentence::Other),
        Ok(_) => Err(bad(
            "checksum",
            format!("*{computed:02X} (computed)"),
            &format!("*{given}"),
        )),
        Err(_) => Err(bad("checksum", "two hex digits after `*`", given)),
    })
}

/// Read an NMEA log file (see [`parse_nmea`]).
pub fn read_nmea(path: impl AsRef<Path>, options: &NmeaOptions) -> Result<NmeaLog, ReaderError> {
    let path = path.as_ref();
    parse_nmea(&read_text(path)?, path, options)
}

/// Parse the text of an NMEA log; `file` names it in errors.
pub fn parse_nmea(
    text: &str,
    file: impl AsRef<Path>,
    options: &NmeaOptions,
) -> Result<NmeaLog, ReaderError> {
    let file = file.as_ref();
    let mut skipped = Vec::new();
    let mut parsed: Vec<(usize, Sentence)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() {
            continue;
        }
        match parse_sentence(s, options.require_checksum) {
            Ok(Sentence::Other) => {}
            Ok(sentence) => parsed.push((line, sentence)),
            Err(e) => {
                let err = ReaderError::parse(file, line, e.field, e.expected, e.found);
                match options.on_error {
                    OnError::Fail => return Err(err),
                    OnError::Skip => skipped.push(err),
                }
            }
        }
    }
    let (epoch_unix, fixes) = assemble(&parsed, &options.accuracy);
    Ok(NmeaLog {
        epoch_unix,
        fixes,
        skipped,
    })
}

/// Absolute times (UTC seconds when a date is known) for each sentence, then the fixes.
fn assemble(parsed: &[(usize, Sentence)], accuracy: &NmeaAccuracy) -> (Option<f64>, Vec<NmeaFix>) {
    const DAY: f64 = 86_400.0;
    const HALF_DAY: f64 = 43_200.0;
    let rmcs: Vec<(usize, f64, i64)> = parsed
        .iter()
        .enumerate()
        .filter_map(|(k, (_, s))| match s {
            Sentence::Rmc(r) => Some((k, r.time_of_day, r.days)),
            _ => None,
        })
        .collect();
    let has_date = !rmcs.is_empty();
    let mut times = Vec::with_capacity(parsed.len());
    let mut day_count = 0.0;
    let mut prev_tod: Option<f64> = None;
    for (k, (_, s)) in parsed.iter().enumerate() {
        let t = match s {
            Sentence::Rmc(r) => r.days as f64 * DAY + r.time_of_day,
            Sentence::Gga(g) if has_date => {
                // The date of the nearest RMC in file order, corrected for midnight roll-over.
                let nearest = rmcs
                    .iter()
                    .min_by_key(|(j, _, _)| j.abs_diff(k))
                    .copied()
                    .unwrap_or((k, g.time_of_day, 0));
                let mut days = nearest.2 as f64;
                let d = g.time_of_day - nearest.1;
                if d < -HALF_DAY {
                    days += 1.0;
                } else if d > HALF_DAY {
                    days -= 1.0;
                }
                days * DAY + g.time_of_day
            }
            Sentence::Gga(g) => {
                if let Some(p) = prev_tod {
                    if g.time_of_day < p - HALF_DAY {
                        day_count += 1.0;
                    }
                }
                prev_tod = Some(g.time_of_day);
                day_count * DAY + g.time_of_day
            }
            Sentence::Gsa(_) | Sentence::Gst(_) | Sentence::Other => f64::NAN,
        };
        times.push(t);
    }
    let epoch = times.first().copied().unwrap_or(0.0);
    let any_gga = parsed.iter().any(|(_, s)| matches!(s, Sentence::Gga(_)));
    let mut fixes = Vec::new();
    for (k, ((line, s), t)) in parsed.iter().zip(&times).enumerate() {
        let stamp = t - epoch;
        match s {
            Sentence::Gga(g) if g.quality > 0 => {
                if let (Some(lat), Some(lon), Some(h)) = (g.lat, g.lon, g.altitude_msl) {
                    let vdop = epoch_gsa(parsed, k).and_then(|a| a.vdop);
                    let gst = parsed.iter().find_map(|(_, s)| match s {
                        Sentence::Gst(x) if (x.time_of_day - g.time_of_day).abs() < 1e-3 => Some(x),
                        _ => None,
                    });
                    let cov = accuracy.covariance(g.quality, g.hdop, vdop, gst);
                    fixes.push(NmeaFix {
                        stamp,
                        fix: GnssFix {
                            lat,
                            lon,
                            alt: h + g.geoid_separation.unwrap_or(0.0),
                            covariance: cov.map(|(c, _)| {
                                let mut a = [0.0; 9];
                                for r in 0..3 {
                                    for col in 0..3 {
                                        a[3 * r + col] = c[(r, col)];
                                    }
                                }
                                a
                            }),
                        },
                        line: *line,
                        quality: g.quality,
                        hdop: g.hdop,
                        vdop,
                        covariance_source: cov.map(|(_, s)| s),
                    });
                }
            }
            Sentence::Rmc(r) if !any_gga && r.valid => {
                if let (Some(lat), Some(lon)) = (r.lat, r.lon) {
                    fixes.push(NmeaFix {
                        stamp,
                        fix: GnssFix {
                            lat,
                            lon,
                            alt: f64::NAN,
                            covariance: None,
                        },
                        line: *line,
                        quality: 1,
                        hdop: None,
                        vdop: None,
                        covariance_source: None,
                    });
                }
            }
            _ => {}
        }
    }
    (has_date.then_some(epoch), fixes)
}

/// The GSA of the epoch of the GGA at index `k`: the first GSA after it before the next GGA
/// (receivers send GGA first in an epoch); for the log's first GGA, also a GSA before it.
fn epoch_gsa(parsed: &[(usize, Sentence)], k: usize) -> Option<&Gsa> {
    fn scan<'a>(mut it: impl Iterator<Item = &'a (usize, Sentence)>) -> Option<&'a Gsa> {
        it.find_map(|(_, s)| match s {
            Sentence::Gsa(a) => Some(Some(a)),
            Sentence::Gga(_) => Some(None),
            _ => None,
        })
        .flatten()
    }
    let after = parsed.get(k + 1..).unwrap_or_default();
    let before = parsed.get(..k).unwrap_or_default();
    let first = !before.iter().any(|(_, s)| matches!(s, Sentence::Gga(_)));
    scan(after.iter()).or_else(|| {
        if first {
            scan(before.iter().rev())
        } else {
            None
        }
    })
}
