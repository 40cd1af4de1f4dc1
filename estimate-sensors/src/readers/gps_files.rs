//! The GPS files of the bundled datasets:
//! - Victoria Park `aa3_gpsx.csv` (`timeGps_ms,Lo_m,La_m`: ms clock, local east, local north,
//!   one `#` header line) and the ACFR ASCII `GPS.txt` (`TimeGPS[s] GPSLat[m] GPSLon[m]`, tab
//!   separated, CRLF, NORTH before EAST) — both already projected to a local metric frame, read
//!   as [`PositionEnu`] (up = 0, no covariance);
//! - robot_localization `gps_fix.csv` (NavSatFix as CSV) — WGS-84 fixes with diagonal ENU
//!   variances, read through [`CsvGnssColumns::robot_localization`].

use std::path::Path;

use nalgebra::Vector3;

use super::csv::{CsvGnssColumns, CsvOptions, CsvTable, Stamped};
use super::{OnError, ReaderError, content_lines, parse_f64, read_text};
use crate::gnss::{GnssFix, PositionEnu};

fn three_columns(
    text: &str,
    file: &Path,
    on_error: OnError,
    names: [&str; 3],
    split: impl Fn(&str) -> Vec<&str>,
    build: impl Fn(f64, f64, f64) -> (f64, Vector3<f64>),
) -> Result<(Vec<Stamped<PositionEnu>>, Vec<ReaderError>), ReaderError> {
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for (line, l) in content_lines(text) {
        let parsed = (|| {
            let f = split(l);
            if f.len() != 3 {
                return Err(ReaderError::parse(
                    file,
                    line,
                    "row",
                    "3 fields",
                    format!("{} fields: {l}", f.len()),
                ));
            }
            let a = parse_f64(file, line, names[0], f[0])?;
            let b = parse_f64(file, line, names[1], f[1])?;
            let c = parse_f64(file, line, names[2], f[2])?;
            let (stamp, enu) = build(a, b, c);
            Ok(Stamped {
                stamp,
                line,
                value: PositionEnu {
                    enu,
                    covariance: None,
                },
            })
        })();
        match parsed {
            Ok(v) => out.push(v),
            Err(e) if on_error == OnError::Skip => skipped.push(e),
            Err(e) => return Err(e),
        }
    }
    Ok((out, skipped))
}

/// Parse Victoria Park `aa3_gpsx.csv` text: stamps in seconds of the aa3 millisecond clock
/// (`time_ms / 1000`), `(east, north, 0)` positions. Returns the positions and, under
/// `skip`, the skipped lines.
pub fn parse_victoria_aa3_gps(
    text: &str,
    file: impl AsRef<Path>,
    on_error: OnError,
) -> Result<(Vec<Stamped<PositionEnu>>, Vec<ReaderError>), ReaderError> {
    three_columns(
        text,
        file.as_ref(),
        on_error,
        ["timeGps_ms", "Lo_m", "La_m"],
        |l| l.split(',').collect(),
        |t, e, n| (t * 1e-3, Vector3::new(e, n, 0.0)),
    )
}

/// Parse Victoria Park ACFR ASCII `GPS.txt` text (`time north east`, whitespace separated):
/// `(east, north, 0)` positions relative to the first fix.
pub fn parse_victoria_ascii_gps(
    text: &str,
    file: impl AsRef<Path>,
    on_error: OnError,
) -> Result<(Vec<Stamped<PositionEnu>>, Vec<ReaderError>), ReaderError> {
    three_columns(
        text,
        file.as_ref(),
        on_error,
        ["TimeGPS", "GPSLat", "GPSLon"],
        |l| l.split_whitespace().collect(),
        |t, n, e| (t, Vector3::new(e, n, 0.0)),
    )
}

/// Read either Victoria Park GPS file, by name (`*.csv` → aa3, else ASCII `GPS.txt`).
pub fn read_victoria_gps(
    path: impl AsRef<Path>,
    on_error: OnError,
) -> Result<(Vec<Stamped<PositionEnu>>, Vec<ReaderError>), ReaderError> {
    let path = path.as_ref();
    let text = read_text(path)?;
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
    {
        parse_victoria_aa3_gps(&text, path, on_error)
    } else {
        parse_victoria_ascii_gps(&text, path, on_error)
    }
}

/// Parse robot_localization `gps_fix.csv` text: WGS-84 fixes with the diagonal ENU covariance
/// of the NavSatFix.
pub fn parse_robot_localization_gps(
    text: &str,
    file: impl AsRef<Path>,
    on_error: OnError,
) -> Result<(Vec<Stamped<GnssFix>>, Vec<ReaderError>), ReaderError> {
    let options = CsvOptions {
        on_error,
        ..CsvOptions::default()
    };
    let mut table = CsvTable::parse(text, file, &options)?;
    let fixes = CsvGnssColumns::robot_localization().read(&mut table)?;
    Ok((fixes, table.skipped))
}
