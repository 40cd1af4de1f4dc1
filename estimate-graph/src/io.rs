//! Pose-graph files: g2o (`VERTEX_SE2`, `EDGE_SE2`, `VERTEX_SE3:QUAT`, `EDGE_SE3:QUAT`, `FIX`) and
//! TORO (`VERTEX2`, `EDGE2`, `VERTEX3`, `EDGE3`; roll-pitch-yaw angles and their information
//! converted to the project's quaternions and tangent, see the `toro` module).
//!
//! [`read`] / [`parse`] accept both formats, line by line and even mixed in one file, into a
//! format-neutral [`PoseGraphFile`]: vertices, edges with their information matrices in the
//! project's tangent order (g2o's order, translation then rotation), fixed vertices, and a count
//! of every line type that is not understood (reported, never silently dropped). Files with edges
//! but no vertices are valid; the graph layer initialises them from odometry.
//!
//! Every information matrix is checked when read: NaN, infinite or not positive definite is a
//! [`GraphIoError::Information`] naming the file and line. [`write`] picks the format from the
//! extension (`.g2o` or TORO's `.graph`); [`write_g2o`] and [`write_toro`] write through a
//! temporary file renamed into place, so a failed write never leaves half a file.

mod g2o;
mod toro;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nalgebra::DMatrix;

pub use g2o::{format_g2o, write_g2o};
pub use toro::format_toro;

/// A pose as written in a file, before it becomes a group element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FilePose {
    /// A planar pose `(x, y, θ)`, θ in radians.
    Se2 {
        /// x translation.
        x: f64,
        /// y translation.
        y: f64,
        /// Heading in radians.
        theta: f64,
    },
    /// A spatial pose: translation and a unit quaternion in the file's `(x, y, z, w)` order
    /// (stored as read, not re-normalised).
    Se3 {
        /// Translation `(x, y, z)`.
        translation: [f64; 3],
        /// Quaternion `(qx, qy, qz, qw)`.
        quaternion_xyzw: [f64; 4],
    },
}

impl FilePose {
    /// The tangent dimension of the pose (3 for SE(2), 6 for SE(3)).
    #[must_use]
    pub const fn dim(&self) -> usize {
        match self {
            FilePose::Se2 { .. } => 3,
            FilePose::Se3 { .. } => 6,
        }
    }
}

/// A `VERTEX_*` line: an initial estimate of one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct FileVertex {
    /// The vertex id.
    pub id: u64,
    /// The pose.
    pub pose: FilePose,
    /// The 1-based line number in the file.
    pub line: usize,
}

/// An `EDGE_*` line: a relative-pose measurement `Z` from `from` to `to` with its information
/// matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct FileEdge {
    /// The id of the first pose (`Xi`).
    pub from: u64,
    /// The id of the second pose (`Xj`).
    pub to: u64,
    /// The measurement `Z ≈ Xi⁻¹ Xj`.
    pub measurement: FilePose,
    /// The full symmetric information matrix `Ω` (3×3 or 6×6) in the tangent order of
    /// DESIGN.md: `(x, y, θ)` for SE(2), `(ρ, φ)` for SE(3) — which is g2o's order.
    pub information: DMatrix<f64>,
    /// The 1-based line number in the file.
    pub line: usize,
}

/// The contents of a pose-graph file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoseGraphFile {
    /// Vertices in file order (possibly none).
    pub vertices: Vec<FileVertex>,
    /// Edges in file order.
    pub edges: Vec<FileEdge>,
    /// Ids named by `FIX` lines.
    pub fixed: BTreeSet<u64>,
    /// Line tags that were not understood, with how many lines had each.
    pub unknown: BTreeMap<String, usize>,
    /// Human-readable warnings (one per unknown tag) for the caller to show.
    pub warnings: Vec<String>,
}

impl PoseGraphFile {
    /// The tangent dimension of the poses (3 or 6), or `None` for an empty file.
    #[must_use]
    pub fn pose_dim(&self) -> Option<usize> {
        self.vertices
            .first()
            .map(|v| v.pose.dim())
            .or_else(|| self.edges.first().map(|e| e.measurement.dim()))
    }

    /// The ids of every pose named by a vertex or an edge, ascending.
    #[must_use]
    pub fn pose_ids(&self) -> BTreeSet<u64> {
        let mut ids: BTreeSet<u64> = self.vertices.iter().map(|v| v.id).collect();
        for e in &self.edges {
            ids.insert(e.from);
            ids.insert(e.to);
        }
        ids
    }
}

/// Why a pose-graph file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraphIoError {
    /// The file could not be opened, read, or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// A malformed line.
    #[error("{file}:{line}: field `{field}`: expected {expected}, found `{found}`")]
    Parse {
        /// The file (or `<string>` when parsing text).
        file: String,
        /// The 1-based line number.
        line: usize,
        /// The field that failed (e.g. `qw`, `I_11`, `id1`).
        field: String,
        /// What was expected there.
        expected: String,
        /// What was found (`end of line` when the line is too short).
        found: String,
    },
    /// An information matrix that is NaN, infinite or not positive definite.
    #[error(
        "{file}:{line}: information matrix {reason}; every edge needs a symmetric positive-definite information matrix"
    )]
    Information {
        /// The file.
        file: String,
        /// The 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A graph the requested format cannot represent, or an unknown output extension.
    #[error("{format}: {reason}")]
    Unsupported {
        /// The format (`TORO`) or the path.
        format: &'static str,
        /// What cannot be written.
        reason: String,
    },
    /// Two vertices with the same id, or poses of different dimension in one file.
    #[error("{file}:{line}: {reason}")]
    Inconsistent {
        /// The file.
        file: String,
        /// The 1-based line number.
        line: usize,
        /// What is inconsistent.
        reason: String,
    },
}

/// The pose-graph file formats that can be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// g2o (`VERTEX_SE2`/`EDGE_SE2`, `VERTEX_SE3:QUAT`/`EDGE_SE3:QUAT`).
    G2o,
    /// TORO (`VERTEX2`/`EDGE2` for planar graphs, `VERTEX3`/`EDGE3` for spatial ones).
    Toro,
}

impl Format {
    /// The format of a path's extension: `.g2o` → g2o, `.graph` or `.toro` → TORO.
    ///
    /// # Errors
    /// [`GraphIoError::Unsupported`] for any other extension.
    pub fn from_path(path: &Path) -> Result<Self, GraphIoError> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("g2o") => Ok(Self::G2o),
            Some("graph" | "toro") => Ok(Self::Toro),
            _ => Err(GraphIoError::Unsupported {
                format: "output",
                reason: format!(
                    "{}: expected the extension .g2o (g2o) or .graph / .toro (TORO)",
                    path.display()
                ),
            }),
        }
    }
}

/// Writes `graph` to `path` in the format its extension names ([`Format::from_path`]).
///
/// # Errors
/// [`GraphIoError::Unsupported`] for an unknown extension or, as TORO, an SE(3) pose at gimbal
/// lock ([`format_toro`]), [`GraphIoError::Io`] when the file cannot be written.
pub fn write(path: impl AsRef<Path>, graph: &PoseGraphFile) -> Result<(), GraphIoError> {
    let path = path.as_ref();
    match Format::from_path(path)? {
        Format::G2o => write_g2o(path, graph),
        Format::Toro => write_toro(path, graph),
    }
}

/// Writes `graph` as TORO ([`format_toro`]: 2D or 3D by its poses) to `path` atomically.
///
/// # Errors
/// As [`format_toro`], and [`GraphIoError::Io`] when the file cannot be written.
pub fn write_toro(path: impl AsRef<Path>, graph: &PoseGraphFile) -> Result<(), GraphIoError> {
    write_text(path.as_ref(), &format_toro(graph)?)
}

/// Writes `text` through a temporary sibling renamed into place
/// ([`estimate_core::write_atomic`]): on failure the previous file, if any, is untouched.
fn write_text(path: &Path, text: &str) -> Result<(), GraphIoError> {
    estimate_core::write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(|e| match e {
        estimate_core::OutputError::Io { source, .. } => GraphIoError::Io {
            file: path.to_path_buf(),
            source,
        },
        other => GraphIoError::Io {
            file: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, other.to_string()),
        },
    })
}

/// Reads a g2o or TORO file (the format is decided per line by its tag).
///
/// # Errors
/// [`GraphIoError::Io`] when the file cannot be read, otherwise as [`parse`].
pub fn read(path: impl AsRef<Path>) -> Result<PoseGraphFile, GraphIoError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| GraphIoError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses the text of a g2o or TORO file; `file` names it in error messages.
///
/// Blank lines and `#` comments are skipped. Unknown tags are counted in
/// [`PoseGraphFile::unknown`] with a warning.
///
/// # Errors
/// [`GraphIoError::Parse`] for a malformed line, [`GraphIoError::Information`] for a bad
/// information matrix, [`GraphIoError::Inconsistent`] for a duplicate vertex or mixed SE(2)/SE(3).
pub fn parse(text: &str, file: &str) -> Result<PoseGraphFile, GraphIoError> {
    let mut out = PoseGraphFile::default();
    let mut vertex_ids = BTreeSet::new();
    let mut dim: Option<usize> = None;
    for (index, raw) in text.lines().enumerate() {
        let line_no = index + 1;
        let content = raw.split('#').next().unwrap_or("");
        let mut fields = Fields::new(content, file, line_no);
        let Some(tag) = fields.tag() else { continue };
        let record = match tag {
            g2o::VERTEX_SE2 | g2o::VERTEX_SE3 | g2o::EDGE_SE2 | g2o::EDGE_SE3 | g2o::FIX => {
                g2o::parse_line(tag, &mut fields)?
            }
            toro::VERTEX2 | toro::EDGE2 | toro::VERTEX3 | toro::EDGE3 => {
                toro::parse_line(tag, &mut fields)?
            }
            other => {
                *out.unknown.entry(other.to_owned()).or_insert(0) += 1;
                continue;
            }
        };
        fields.finish()?;
        let record_dim = match &record {
            Record::Vertex(v) => Some(v.pose.dim()),
            Record::Edge(e) => Some(e.measurement.dim()),
            Record::Fix(_) => None,
        };
        if let Some(d) = record_dim {
            match dim {
                None => dim = Some(d),
                Some(prev) if prev != d => {
                    return Err(GraphIoError::Inconsistent {
                        file: file.to_owned(),
                        line: line_no,
                        reason: format!(
                            "a {d}-dof pose in a file of {prev}-dof poses; SE(2) and SE(3) cannot be mixed"
                        ),
                    });
                }
                Some(_) => {}
            }
        }
        match record {
            Record::Vertex(v) => {
                if !vertex_ids.insert(v.id) {
                    return Err(GraphIoError::Inconsistent {
                        file: file.to_owned(),
                        line: line_no,
                        reason: format!("vertex {} is defined twice", v.id),
                    });
                }
                out.vertices.push(v);
            }
            Record::Edge(e) => {
                check_information(&e.information, file, line_no)?;
                out.edges.push(e);
            }
            Record::Fix(ids) => out.fixed.extend(ids),
        }
    }
    for (tag, count) in &out.unknown {
        out.warnings.push(format!(
            "{file}: {count} line(s) of unsupported type `{tag}` were skipped"
        ));
    }
    Ok(out)
}

/// One understood line.
pub(crate) enum Record {
    Vertex(FileVertex),
    Edge(FileEdge),
    Fix(Vec<u64>),
}

/// Checks that an information matrix is finite and symmetric positive definite.
fn check_information(info: &DMatrix<f64>, file: &str, line: usize) -> Result<(), GraphIoError> {
    let bad = |reason: String| GraphIoError::Information {
        file: file.to_owned(),
        line,
        reason,
    };
    if let Some(v) = info.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!("contains the non-finite value {v}")));
    }
    if info.clone().cholesky().is_none() {
        return Err(bad("is not positive definite".to_owned()));
    }
    Ok(())
}

/// A cursor over the whitespace-separated fields of one line, producing typed
/// [`GraphIoError::Parse`] errors.
pub(crate) struct Fields<'a> {
    tokens: std::str::SplitWhitespace<'a>,
    file: &'a str,
    line: usize,
}

impl<'a> Fields<'a> {
    fn new(content: &'a str, file: &'a str, line: usize) -> Self {
        Self {
            tokens: content.split_whitespace(),
            file,
            line,
        }
    }

    fn tag(&mut self) -> Option<&'a str> {
        self.tokens.next()
    }

    pub(crate) fn line(&self) -> usize {
        self.line
    }

    fn error(&self, field: &str, expected: &str, found: &str) -> GraphIoError {
        GraphIoError::Parse {
            file: self.file.to_owned(),
            line: self.line,
            field: field.to_owned(),
            expected: expected.to_owned(),
            found: found.to_owned(),
        }
    }

    /// The next field as a finite-or-not f64 (NaN is caught by the information check).
    pub(crate) fn f64(&mut self, field: &str) -> Result<f64, GraphIoError> {
        let token = self
            .tokens
            .next()
            .ok_or_else(|| self.error(field, "a number", "end of line"))?;
        token
            .parse::<f64>()
            .map_err(|_| self.error(field, "a number", token))
    }

    /// The next field as a finite f64 (poses and measurements).
    pub(crate) fn finite(&mut self, field: &str) -> Result<f64, GraphIoError> {
        let v = self.f64(field)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.error(field, "a finite number", &v.to_string()))
        }
    }

    /// The next field as a vertex id.
    pub(crate) fn id(&mut self, field: &str) -> Result<u64, GraphIoError> {
        let token = self
            .tokens
            .next()
            .ok_or_else(|| self.error(field, "a non-negative integer vertex id", "end of line"))?;
        token
            .parse::<u64>()
            .map_err(|_| self.error(field, "a non-negative integer vertex id", token))
    }

    /// All remaining fields as ids (for `FIX`).
    pub(crate) fn rest_ids(&mut self, field: &str) -> Result<Vec<u64>, GraphIoError> {
        let mut ids = Vec::new();
        while let Some(token) = self.tokens.next() {
            ids.push(
                token
                    .parse::<u64>()
                    .map_err(|_| self.error(field, "a non-negative integer vertex id", token))?,
            );
        }
        if ids.is_empty() {
            return Err(self.error(field, "at least one vertex id", "end of line"));
        }
        Ok(ids)
    }

    /// The quaternion `(x, y, z, w)` with a non-zero, finite norm.
    pub(crate) fn quaternion(&mut self) -> Result<[f64; 4], GraphIoError> {
        let q = [
            self.finite("qx")?,
            self.finite("qy")?,
            self.finite("qz")?,
            self.finite("qw")?,
        ];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-2 {
            return Err(self.error(
                "qw",
                "a unit quaternion (x y z w, norm 1 within 1e-2)",
                &format!("norm {norm}"),
            ));
        }
        Ok(q)
    }

    /// `n(n+1)/2` upper-triangular values, row by row, into a symmetric `n×n` matrix.
    pub(crate) fn upper_triangular(&mut self, n: usize) -> Result<DMatrix<f64>, GraphIoError> {
        let mut m = DMatrix::zeros(n, n);
        for r in 0..n {
            for c in r..n {
                let v = self.f64(&format!("I_{}{}", r + 1, c + 1))?;
                m[(r, c)] = v;
                m[(c, r)] = v;
            }
        }
        Ok(m)
    }

    /// Fails if fields are left over.
    fn finish(&mut self) -> Result<(), GraphIoError> {
        match self.tokens.next() {
            None => Ok(()),
            Some(extra) => Err(self.error("end of line", "no further fields", extra)),
        }
    }
}
