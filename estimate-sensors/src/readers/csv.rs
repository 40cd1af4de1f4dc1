//! CSV files with a header row whose columns are mapped by name in config.
//!
//! [`CsvTable`] reads the rows (the `csv` crate: quoting, CRLF, a configurable delimiter and
//! comment character); the typed extractors pick columns by header name:
//! [`CsvGnssColumns`] (lat/lon/alt and optional ENU variances → [`GnssFix`]),
//! [`CsvEnuColumns`] (pre-projected east/north → [`PositionEnu`]) and [`CsvPoseColumns`]
//! (x, y and a yaw or a quaternion → [`OdometryPose`]). Every failure names the file, the line,
//! the column and what was found.

use std::path::{Path, PathBuf};

use estimate_manifold::SE2;
use nalgebra::{Matrix3, Vector3};

use super::odometry_pose::OdometryPose;
use super::{OnError, ReaderError, parse_f64};
use crate::gnss::{GnssFix, PositionEnu};

/// How to read a CSV file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CsvOptions {
    /// Field delimiter (default `,`).
    pub delimiter: char,
    /// Lines starting with this character are skipped (default none).
    pub comment: Option<char>,
    /// What to do with a malformed row.
    pub on_error: OnError,
    /// Column names for a file without a header row (e.g. Victoria Park `aa3_gpsx.csv`, whose
    /// only header is a `#` comment); `None` (default): the first row is the header.
    pub header: Option<Vec<String>>,
}

impl Default for CsvOptions {
    fn default() -> Self {
        Self {
            delimiter: ',',
            comment: None,
            on_error: OnError::Fail,
            header: None,
        }
    }
}

/// One data row: its 1-based line and its fields (trimmed).
#[derive(Debug, Clone, PartialEq)]
pub struct CsvRow {
    /// 1-based line in the file.
    pub line: usize,
    /// The fields, as many as header columns.
    pub fields: Vec<String>,
}

/// A CSV file: header, rows, and the rows skipped under `on_error = "skip"`.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvTable {
    /// The file (for messages).
    pub file: PathBuf,
    /// The column names of the header row.
    pub header: Vec<String>,
    /// The data rows.
    pub rows: Vec<CsvRow>,
    /// The options it was read with.
    pub options: CsvOptions,
    /// Malformed rows that were skipped.
    pub skipped: Vec<ReaderError>,
}

fn ascii_byte(c: char, what: &str, file: &Path) -> Result<u8, ReaderError> {
    u8::try_from(c)
        .ok()
        .filter(u8::is_ascii)
        .ok_or_else(|| ReaderError::parse(file, 0, what, "an ASCII character", c.to_string()))
}

impl CsvTable {
    /// Read a CSV file.
    pub fn read(path: impl AsRef<Path>, options: &CsvOptions) -> Result<Self, ReaderError> {
        let path = path.as_ref();
        Self::parse(&super::read_text(path)?, path, options)
    }

    /// Parse CSV text; `file` names it in errors.
    pub fn parse(
        text: &str,
        file: impl AsRef<Path>,
        options: &CsvOptions,
    ) -> Result<Self, ReaderError> {
        let file = file.as_ref();
        let mut b = ::csv::ReaderBuilder::new();
        b.has_headers(false)
            .flexible(true)
            .trim(::csv::Trim::All)
            .delimiter(ascii_byte(options.delimiter, "delimiter", file)?);
        if let Some(c) = options.comment {
            b.comment(Some(ascii_byte(c, "comment", file)?));
        }
        let mut reader = b.from_reader(text.as_bytes());
        let mut header: Option<Vec<String>> = options.header.clone();
        let mut rows = Vec::new();
        let mut skipped = Vec::new();
        for rec in reader.records() {
            let rec = match rec {
                Ok(r) => r,
                Err(e) => {
                    let line = e.position().map_or(0, |p| p.line() as usize);
                    let err = ReaderError::parse(file, line, "row", "a CSV record", e.to_string());
                    match options.on_error {
                        OnError::Fail => return Err(err),
                        OnError::Skip => {
                            skipped.push(err);
                            continue;
                        }
                    }
                }
            };
            let line = rec.position().map_or(0, |p| p.line() as usize);
            if rec.iter().all(str::is_empty) {
                continue;
            }
            let fields: Vec<String> = rec.iter().map(str::to_string).collect();
            match &header {
                None => header = Some(fields),
                Some(h) if h.len() != fields.len() => {
                    let err = ReaderError::parse(
                        file,
                        line,
                        "row",
                        format!("{} fields as in the header", h.len()),
                        format!("{} fields", fields.len()),
                    );
                    match options.on_error {
                        OnError::Fail => return Err(err),
                        OnError::Skip => skipped.push(err),
                    }
                }
                Some(_) => rows.push(CsvRow { line, fields }),
            }
        }
        let header = header
            .ok_or_else(|| ReaderError::parse(file, 1, "header", "a header row", "empty file"))?;
        Ok(Self {
            file: file.to_path_buf(),
            header,
            rows,
            options: options.clone(),
            skipped,
        })
    }

    /// The index of a column by name, or an error naming the header's columns.
    pub fn column(&self, name: &str) -> Result<usize, ReaderError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| {
            ReaderError::parse(
                &self.file,
                1,
                name,
                format!("a header column named `{name}`"),
                self.header.join(","),
            )
        })
    }

    /// Checks the column mapping's unit scales (`(field name, scale)`): each must be finite and
    /// non-zero, else an error naming the field (reported at the header line).
    pub fn check_scales(&self, scales: &[(&str, f64)]) -> Result<(), ReaderError> {
        match scales.iter().find(|(_, s)| !(s.is_finite() && *s != 0.0)) {
            Some((name, s)) => Err(ReaderError::parse(
                &self.file,
                1,
                *name,
                "a finite non-zero scale",
                s.to_string(),
            )),
            None => Ok(()),
        }
    }

    /// The value of column `col` (named `name`) of a row as a finite number.
    pub fn number(&self, row: &CsvRow, col: usize, name: &str) -> Result<f64, ReaderError> {
        let token = row.fields.get(col).map_or("", String::as_str);
        parse_f64(&self.file, row.line, name, token)
    }

    /// Map every row with `f`, applying the table's error policy to the rows `f` rejects (their
    /// errors are added to [`skipped`](Self::skipped) under `skip`).
    pub fn map_rows<T>(
        &mut self,
        mut f: impl FnMut(&Self, &CsvRow) -> Result<T, ReaderError>,
    ) -> Result<Vec<T>, ReaderError> {
        let mut out = Vec::with_capacity(self.rows.len());
        let mut skipped = Vec::new();
        for row in &self.rows {
            match f(self, row) {
                Ok(v) => out.push(v),
                Err(e) => match self.options.on_error {
                    OnError::Fail => return Err(e),
                    OnError::Skip => skipped.push(e),
                },
            }
        }
        self.skipped.extend(skipped);
        Ok(out)
    }
}

/// A value read from a row: the stamp, the 1-based line, the payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    /// Stamp [s] (the stamp column times `stamp_scale`).
    pub stamp: f64,
    /// 1-based line.
    pub line: usize,
    /// The payload.
    pub value: T,
}

fn opt_col(t: &CsvTable, name: &Option<String>) -> Result<Option<(usize, String)>, ReaderError> {
    name.as_ref()
        .map(|n| t.column(n).map(|c| (c, n.clone())))
        .transpose()
}

fn one_default() -> f64 {
    1.0
}

/// Column names of a GNSS fix CSV (defaults: the `gps_fix.csv` of the robot_localization data).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvGnssColumns {
    /// Stamp column.
    pub stamp: String,
    /// Multiplier taking the stamp column to seconds (1e-3 for milliseconds).
    #[serde(default = "one_default")]
    pub stamp_scale: f64,
    /// Latitude [deg] column.
    pub lat: String,
    /// Longitude [deg] column.
    pub lon: String,
    /// Ellipsoidal height [m] column, if any.
    #[serde(default)]
    pub alt: Option<String>,
    /// East variance [m²] column, if any (with north and up gives a diagonal covariance).
    #[serde(default)]
    pub var_east: Option<String>,
    /// North variance [m²] column, if any.
    #[serde(default)]
    pub var_north: Option<String>,
    /// Up variance [m²] column, if any.
    #[serde(default)]
    pub var_up: Option<String>,
}

impl CsvGnssColumns {
    /// The columns of robot_localization's `gps_fix.csv` (NavSatFix converted to CSV).
    pub fn robot_localization() -> Self {
        Self {
            stamp: "stamp_s".into(),
            stamp_scale: 1.0,
            lat: "latitude_deg".into(),
            lon: "longitude_deg".into(),
            alt: Some("altitude_m".into()),
            var_east: Some("var_east_m2".into()),
            var_north: Some("var_north_m2".into()),
            var_up: Some("var_up_m2".into()),
        }
    }

    /// Read the fixes of a table. Latitude/longitude outside ±90°/±180° and negative variances
    /// are parse errors of their column.
    pub fn read(&self, table: &mut CsvTable) -> Result<Vec<Stamped<GnssFix>>, ReaderError> {
        let st = table.column(&self.stamp)?;
        let la = table.column(&self.lat)?;
        let lo = table.column(&self.lon)?;
        let al = opt_col(table, &self.alt)?;
        let var = [
            opt_col(table, &self.var_east)?,
            opt_col(table, &self.var_north)?,
            opt_col(table, &self.var_up)?,
        ];
        let scale = self.stamp_scale;
        table.map_rows(|t, row| {
            let stamp = t.number(row, st, &self.stamp)? * scale;
            let lat = t.number(row, la, &self.lat)?;
            if lat.abs() > 90.0 {
                return Err(ReaderError::parse(
                    &t.file,
                    row.line,
                    &self.lat,
                    "latitude within ±90°",
                    lat.to_string(),
                ));
            }
            let lon = t.number(row, lo, &self.lon)?;
            if lon.abs() > 180.0 {
                return Err(ReaderError::parse(
                    &t.file,
                    row.line,
                    &self.lon,
                    "longitude within ±180°",
                    lon.to_string(),
                ));
            }
            let alt = match &al {
                Some((c, n)) => t.number(row, *c, n)?,
                None => f64::NAN,
            };
            let covariance = if var.iter().all(Option::is_some) {
                let mut d = [0.0; 3];
                for (k, v) in var.iter().enumerate() {
                    if let Some((c, n)) = v {
                        d[k] = t.number(row, *c, n)?;
                        if d[k] < 0.0 {
                            return Err(ReaderError::parse(
                                &t.file,
                                row.line,
                                n.as_str(),
                                "a variance ≥ 0",
                                d[k].to_string(),
                            ));
                        }
                    }
                }
                Some([d[0], 0.0, 0.0, 0.0, d[1], 0.0, 0.0, 0.0, d[2]])
            } else {
                None
            };
            Ok(Stamped {
                stamp,
                line: row.line,
                value: GnssFix {
                    lat,
                    lon,
                    alt,
                    covariance,
                },
            })
        })
    }
}

/// Column names of a CSV of positions already in a local ENU frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvEnuColumns {
    /// Stamp column.
    pub stamp: String,
    /// Multiplier taking the stamp column to seconds.
    #[serde(default = "one_default")]
    pub stamp_scale: f64,
    /// East [m] column.
    pub east: String,
    /// North [m] column.
    pub north: String,
    /// Up [m] column, if any (0 otherwise).
    #[serde(default)]
    pub up: Option<String>,
}

impl CsvEnuColumns {
    /// Read the positions of a table (no covariance: the sensor's sigmas apply).
    pub fn read(&self, table: &mut CsvTable) -> Result<Vec<Stamped<PositionEnu>>, ReaderError> {
        let st = table.column(&self.stamp)?;
        let e = table.column(&self.east)?;
        let n = table.column(&self.north)?;
        let u = opt_col(table, &self.up)?;
        let scale = self.stamp_scale;
        table.map_rows(|t, row| {
            let up = match &u {
                Some((c, name)) => t.number(row, *c, name)?,
                None => 0.0,
            };
            Ok(Stamped {
                stamp: t.number(row, st, &self.stamp)? * scale,
                line: row.line,
                value: PositionEnu {
                    enu: Vector3::new(
                        t.number(row, e, &self.east)?,
                        t.number(row, n, &self.north)?,
                        up,
                    ),
                    covariance: None::<Matrix3<f64>>,
                },
            })
        })
    }
}

/// Column names of a planar odometry-pose CSV: `x`, `y` and either a `theta` column or a
/// quaternion `[qx, qy, qz, qw]` (yaw extracted).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvPoseColumns {
    /// Stamp column.
    pub stamp: String,
    /// Multiplier taking the stamp column to seconds.
    #[serde(default = "one_default")]
    pub stamp_scale: f64,
    /// x [m] column.
    pub x: String,
    /// y [m] column.
    pub y: String,
    /// Heading [rad] column.
    #[serde(default)]
    pub theta: Option<String>,
    /// Quaternion columns `[qx, qy, qz, qw]`, used when `theta` is not given.
    #[serde(default)]
    pub quaternion: Option<[String; 4]>,
}

impl CsvPoseColumns {
    /// The columns of robot_localization's `wheel_odom.csv`.
    pub fn robot_localization() -> Self {
        Self {
            stamp: "stamp_s".into(),
            stamp_scale: 1.0,
            x: "x_m".into(),
            y: "y_m".into(),
            theta: None,
            quaternion: Some(["qx".into(), "qy".into(), "qz".into(), "qw".into()]),
        }
    }

    /// Read the poses of a table.
    pub fn read(&self, table: &mut CsvTable) -> Result<Vec<Stamped<OdometryPose>>, ReaderError> {
        let st = table.column(&self.stamp)?;
        let xc = table.column(&self.x)?;
        let yc = table.column(&self.y)?;
        let th = opt_col(table, &self.theta)?;
        let q = match (&th, &self.quaternion) {
            (Some(_), _) => None,
            (None, Some(names)) => {
                let mut cols = [0usize; 4];
                for (k, n) in names.iter().enumerate() {
                    cols[k] = table.column(n)?;
                }
                Some((cols, names.clone()))
            }
            (None, None) => {
                return Err(ReaderError::parse(
                    &table.file,
                    1,
                    "theta",
                    "a `theta` or `quaternion` column mapping",
                    "neither",
                ));
            }
        };
        let scale = self.stamp_scale;
        table.map_rows(|t, row| {
            let yaw = match (&th, &q) {
                (Some((c, n)), _) => t.number(row, *c, n)?,
                (None, Some((cols, names))) => {
                    let v: Vec<f64> = cols
                        .iter()
                        .zip(names.iter())
                        .map(|(c, n)| t.number(row, *c, n))
                        .collect::<Result<_, _>>()?;
                    let (qx, qy, qz, qw) = (v[0], v[1], v[2], v[3]);
                    let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
                    if !(norm > 0.5 && norm < 1.5) {
                        return Err(ReaderError::parse(
                            &t.file,
                            row.line,
                            names[3].as_str(),
                            "a unit quaternion",
                            format!("norm {norm}"),
                        ));
                    }
                    (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz))
                }
                (None, None) => 0.0,
            };
            Ok(Stamped {
                stamp: t.number(row, st, &self.stamp)? * scale,
                line: row.line,
                value: OdometryPose {
                    pose: SE2::new(
                        t.number(row, xc, &self.x)?,
                        t.number(row, yc, &self.y)?,
                        yaw,
                    ),
                    tv: None,
                    rv: None,
                },
            })
        })
    }
}
