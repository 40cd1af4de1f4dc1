//! The TUM RGB-D trajectory format and `estimate`'s covariance side file.
//!
//! TUM: one pose per line, `t x y z qx qy qz qw` (Sturm et al. 2012; quaternion scalar last),
//! separated by any whitespace; lines starting with `#` and blank lines are skipped. Quaternions
//! within 1e-3 of unit norm are normalised, others rejected. Written with `{:.9}` stamps
//! (nanoseconds) and shortest round-trip (`{}`) values, so a write/read round trip is exact for the
//! positions and exact up to the final normalisation for the quaternions.
//!
//! Covariance side file `<path>.cov` (ours): a `#` header, then one line per pose
//! `t c00 c01 c02 c03 c04 c05 c11 c12 … c15 c22 … c55` — the stamp and the 21 upper-triangular
//! entries, row by row, of the 6×6 covariance in the SE(3) tangent `(ρx ρy ρz φx φy φz)` at the
//! pose (right perturbation). Lines are in pose order and their stamps must equal the trajectory's
//! (within 1 µs).

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use estimate_manifold::{SE3, SO3};
use nalgebra::{Matrix6, Quaternion, UnitQuaternion, Vector3};

use super::{Trajectory, TrajectoryError};
use crate::output::write_atomic;

const TUM_FIELDS: [&str; 8] = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"];

/// How far from unit norm a file quaternion may be and still be accepted (and normalised).
pub(crate) const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// The side-file path `<path>.cov`.
#[must_use]
pub fn covariance_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".cov");
    PathBuf::from(s)
}

pub(crate) fn read_text(path: &Path) -> Result<String, TrajectoryError> {
    std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Parse one whitespace-separated number, naming the field on failure.
pub(crate) fn parse_number(
    file: &str,
    line: usize,
    column: usize,
    field: &str,
    token: &str,
) -> Result<f64, TrajectoryError> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(TrajectoryError::Parse {
            file: file.to_string(),
            line,
            column,
            field: field.to_string(),
            expected: "a finite number".into(),
            found: token.to_string(),
        }),
    }
}

/// The content lines of a text file: `(1-based line number, fields)`, skipping blank lines and
/// `#` comments.
pub(crate) fn content_lines(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(i, l)| {
        let t = l.trim();
        if t.is_empty() || t.starts_with('#') {
            None
        } else {
            Some((i + 1, t.split_whitespace().collect()))
        }
    })
}

pub(crate) fn wrong_field_count(
    file: &str,
    line: usize,
    expected: usize,
    fields: &[&str],
) -> TrajectoryError {
    TrajectoryError::Parse {
        file: file.to_string(),
        line,
        column: 0,
        field: "fields".into(),
        expected: format!("{expected} whitespace-separated numbers"),
        found: format!("{} fields", fields.len()),
    }
}

/// Append with the stamp check, reporting `file:line` as the context.
pub(crate) fn push_checked(
    traj: &mut Trajectory,
    file: &str,
    line: usize,
    stamp: f64,
    pose: SE3,
) -> Result<(), TrajectoryError> {
    traj.check_next(&format!("{file}:{line}"), stamp, &pose)?;
    traj.stamps.push(stamp);
    traj.poses.push(pose);
    Ok(())
}

impl Trajectory {
    /// Read a TUM trajectory file (`t x y z qx qy qz qw` per line; `#` comments and blank lines
    /// skipped). Covariances are not read; see
    /// [`read_tum_with_covariances`](Self::read_tum_with_covariances).
    ///
    /// # Errors
    /// [`TrajectoryError::Io`] if the file cannot be read; [`TrajectoryError::Parse`] naming the
    /// line, column and field of the first malformed line (wrong field count, a token that is not a
    /// finite number, a quaternion farther than 1e-3 from unit norm);
    /// [`TrajectoryError::NonIncreasingStamp`] when a stamp does not exceed the previous one.
    ///
    /// # Example
    /// ```
    /// use estimate_core::Trajectory;
    /// let dir = std::env::temp_dir().join(format!("estimate-tum-doc-{}", std::process::id()));
    /// std::fs::create_dir_all(&dir).unwrap();
    /// let path = dir.join("gt.tum");
    /// std::fs::write(&path, "# t x y z qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n").unwrap();
    /// let traj = Trajectory::read_tum(&path).unwrap();
    /// assert_eq!(traj.len(), 2);
    /// assert_eq!(traj.poses[1].translation().x, 1.0);
    /// # std::fs::remove_dir_all(&dir).unwrap();
    /// ```
    pub fn read_tum(path: impl AsRef<Path>) -> Result<Self, TrajectoryError> {
        let path = path.as_ref();
        let text = read_text(path)?;
        Self::parse_tum(&text, &path.display().to_string())
    }

    /// Parse TUM text; `file` names the source in errors.
    ///
    /// # Errors
    /// As [`read_tum`](Self::read_tum).
    pub fn parse_tum(text: &str, file: &str) -> Result<Self, TrajectoryError> {
        let mut traj = Trajectory::new();
        for (line, fields) in content_lines(text) {
            if fields.len() != TUM_FIELDS.len() {
                return Err(wrong_field_count(file, line, TUM_FIELDS.len(), &fields));
            }
            let mut v = [0.0; 8];
            for (k, token) in fields.iter().enumerate() {
                v[k] = parse_number(file, line, k + 1, TUM_FIELDS[k], token)?;
            }
            let q = Quaternion::new(v[7], v[4], v[5], v[6]);
            let norm = q.norm();
            if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                return Err(TrajectoryError::Parse {
                    file: file.to_string(),
                    line,
                    column: 5,
                    field: "qx qy qz qw".into(),
                    expected: format!(
                        "a unit quaternion (norm within {QUATERNION_NORM_TOLERANCE} of 1)"
                    ),
                    found: format!("norm {norm}"),
                });
            }
            let rotation = SO3::from_quaternion(UnitQuaternion::from_quaternion(q));
            let pose = SE3::from_parts(rotation, Vector3::new(v[1], v[2], v[3]));
            push_checked(&mut traj, file, line, v[0], pose)?;
        }
        Ok(traj)
    }

    /// Read a TUM file and its covariance side file `<path>.cov` (which must exist).
    ///
    /// # Errors
    /// As [`read_tum`](Self::read_tum) and [`read_covariances`](Self::read_covariances).
    pub fn read_tum_with_covariances(path: impl AsRef<Path>) -> Result<Self, TrajectoryError> {
        let path = path.as_ref();
        let mut traj = Self::read_tum(path)?;
        traj.read_covariances(covariance_path(path))?;
        Ok(traj)
    }

    /// Write the trajectory as TUM text (`{:.9}` stamps, shortest round-trip values).
    ///
    /// # Errors
    /// Any error of `w`.
    pub fn write_tum_to(&self, w: &mut dyn Write) -> io::Result<()> {
        writeln!(w, "# t x y z qx qy qz qw")?;
        for (t, p) in self.stamps.iter().zip(&self.poses) {
            let x = p.translation();
            let q = p.rotation().quaternion();
            writeln!(
                w,
                "{t:.9} {} {} {} {} {} {} {}",
                x.x, x.y, x.z, q.i, q.j, q.k, q.w
            )?;
        }
        Ok(())
    }

    /// Write a TUM file atomically; when the trajectory has covariances, also write the side
    /// file `<path>.cov` (atomically, after the TUM file).
    ///
    /// # Errors
    /// [`TrajectoryError::Output`] if a write fails (files already there are left untouched).
    pub fn write_tum(&self, path: impl AsRef<Path>) -> Result<(), TrajectoryError> {
        let path = path.as_ref();
        write_atomic(path, |w| self.write_tum_to(w))?;
        if self.covariances.is_some() {
            self.write_covariances(covariance_path(path))?;
        }
        Ok(())
    }

    /// Write the covariance side file format (see the module docs) to `w`; nothing but the header
    /// when there are no covariances.
    ///
    /// # Errors
    /// Any error of `w`.
    pub fn write_covariances_to(&self, w: &mut dyn Write) -> io::Result<()> {
        writeln!(
            w,
            "# t and the upper triangle (row-major, 21 values) of the 6x6 covariance in the SE(3) tangent (rho_x rho_y rho_z phi_x phi_y phi_z) at the pose"
        )?;
        let Some(covs) = &self.covariances else {
            return Ok(());
        };
        for (t, c) in self.stamps.iter().zip(covs) {
            write!(w, "{t:.9}")?;
            for i in 0..6 {
                for j in i..6 {
                    write!(w, " {}", c[(i, j)])?;
                }
            }
            writeln!(w)?;
        }
        Ok(())
    }

    /// Write the covariance side file atomically to `path` (usually `<trajectory>.cov`).
    ///
    /// # Errors
    /// [`TrajectoryError::LengthMismatch`] without covariances; [`TrajectoryError::Output`] if the
    /// write fails.
    pub fn write_covariances(&self, path: impl AsRef<Path>) -> Result<(), TrajectoryError> {
        match &self.covariances {
            Some(c) if c.len() == self.len() => {}
            other => {
                return Err(TrajectoryError::LengthMismatch {
                    context: path.as_ref().display().to_string(),
                    what: "covariances",
                    found: other.as_ref().map_or(0, Vec::len),
                    poses: self.len(),
                });
            }
        }
        write_atomic(path, |w| self.write_covariances_to(w))?;
        Ok(())
    }

    /// Read a covariance side file (see the module docs) into this trajectory.
    ///
    /// # Errors
    /// [`TrajectoryError::Io`]; [`TrajectoryError::Parse`] for a malformed line, a stamp that does
    /// not equal the pose's, or a negative diagonal entry; [`TrajectoryError::LengthMismatch`] when
    /// the line count differs from the pose count.
    pub fn read_covariances(&mut self, path: impl AsRef<Path>) -> Result<(), TrajectoryError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = read_text(path)?;
        let mut covs = Vec::with_capacity(self.len());
        for (line, fields) in content_lines(&text) {
            if fields.len() != 22 {
                return Err(wrong_field_count(&file, line, 22, &fields));
            }
            let index = covs.len();
            let t = parse_number(&file, line, 1, "t", fields[0])?;
            let Some(&expected_t) = self.stamps.get(index) else {
                return Err(TrajectoryError::LengthMismatch {
                    context: file,
                    what: "covariances",
                    found: index + 1,
                    poses: self.len(),
                });
            };
            if (t - expected_t).abs() > 1e-6 {
                return Err(TrajectoryError::Parse {
                    file,
                    line,
                    column: 1,
                    field: "t".into(),
                    expected: format!("the stamp of pose {index}, {expected_t:.9}"),
                    found: fields[0].to_string(),
                });
            }
            let mut c = Matrix6::zeros();
            let mut k = 1;
            for i in 0..6 {
                for j in i..6 {
                    let name = format!("c{i}{j}");
                    let v = parse_number(&file, line, k + 1, &name, fields[k])?;
                    if i == j && v < 0.0 {
                        return Err(TrajectoryError::Parse {
                            file,
                            line,
                            column: k + 1,
                            field: name,
                            expected: "a non-negative variance".into(),
                            found: fields[k].to_string(),
                        });
                    }
                    c[(i, j)] = v;
                    c[(j, i)] = v;
                    k += 1;
                }
            }
            covs.push(c);
        }
        if covs.len() != self.len() {
            return Err(TrajectoryError::LengthMismatch {
                context: file,
                what: "covariances",
                found: covs.len(),
                poses: self.len(),
            });
        }
        self.covariances = Some(covs);
        Ok(())
    }
}
