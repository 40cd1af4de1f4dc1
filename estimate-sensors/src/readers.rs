//! Readers of raw data files: CSV with a header ([`csv`]), carmen logs ([`carmen`]), the GPS
//! files of the bundled datasets ([`gps_files`]) and KITTI poses ([`kitti`], reusing
//! `estimate_core::Trajectory`) and the Victoria Park log as one source ([`victoria_park`]). NMEA 0183 lives in [`crate::nmea`].
//!
//! Every reader reports a malformed line as [`ReaderError::Parse`], naming the file, the 1-based
//! line, the failing field, what was expected and what was found.

pub mod carmen;
pub mod csv;
pub mod gps_files;
pub mod kitti;
pub mod odometry_pose;
pub mod sources;
pub mod victoria_park;

pub use odometry_pose::OdometryPose;

use std::path::{Path, PathBuf};

/// What to do with a malformed line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnError {
    /// Stop at the first malformed line with its error.
    #[default]
    Fail,
    /// Skip it, keep the error in the log's list of skipped lines, and go on.
    Skip,
}

/// Why a data file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReaderError {
    /// The file could not be opened or read.
    #[error("cannot read `{}`: {message}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The operating system's message.
        message: String,
    },
    /// A line is malformed.
    #[error("{}:{line}: field `{field}`: expected {expected}, found `{found}`", file.display())]
    Parse {
        /// The file (as given).
        file: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// The failing field (a column name, a sentence field, `checksum`, ...).
        field: String,
        /// What was expected there.
        expected: String,
        /// What was found (truncated to 80 characters).
        found: String,
    },
}

impl ReaderError {
    /// A parse error; `found` is truncated to 80 characters.
    pub fn parse(
        file: impl Into<PathBuf>,
        line: usize,
        field: impl Into<String>,
        expected: impl Into<String>,
        found: impl AsRef<str>,
    ) -> Self {
        let found = found.as_ref();
        let found = if found.chars().count() > 80 {
            let mut s: String = found.chars().take(77).collect();
            s.push_str("...");
            s
        } else {
            found.to_string()
        };
        ReaderError::Parse {
            file: file.into(),
            line,
            field: field.into(),
            expected: expected.into(),
            found,
        }
    }

    /// The 1-based line of a parse error.
    pub fn line(&self) -> Option<usize> {
        match self {
            ReaderError::Parse { line, .. } => Some(*line),
            ReaderError::Io { .. } => None,
        }
    }

    /// The failing field of a parse error.
    pub fn field(&self) -> Option<&str> {
        match self {
            ReaderError::Parse { field, .. } => Some(field),
            ReaderError::Io { .. } => None,
        }
    }
}

/// Read a whole file as UTF-8 text (lossy: invalid bytes become U+FFFD and then fail to parse
/// with a line number, instead of failing the whole file).
pub fn read_text(path: &Path) -> Result<String, ReaderError> {
    std::fs::read(path)
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .map_err(|e| ReaderError::Io {
            file: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Parse a finite `f64` field, or a [`ReaderError::Parse`] naming it.
pub fn parse_f64(file: &Path, line: usize, field: &str, token: &str) -> Result<f64, ReaderError> {
    match token.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(ReaderError::parse(
            file,
            line,
            field,
            "a finite number",
            token,
        )),
    }
}

/// Parse a non-negative integer field, or a [`ReaderError::Parse`] naming it.
pub fn parse_usize(
    file: &Path,
    line: usize,
    field: &str,
    token: &str,
) -> Result<usize, ReaderError> {
    token
        .trim()
        .parse::<usize>()
        .map_err(|_| ReaderError::parse(file, line, field, "a non-negative integer", token))
}

/// The non-empty, non-comment (`#`) lines of a text with their 1-based numbers, trimmed (CR of
/// CRLF files included).
pub fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}
