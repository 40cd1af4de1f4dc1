//! KITTI odometry pose files: one pose per line, the 12 numbers of the 3×4 matrix `[R | t]`
//! row-major (`r00 r01 r02 tx r10 r11 r12 ty r20 r21 r22 tz`), no stamps. Stamps come from the
//! line index or from a KITTI `times.txt` (one stamp per line).
//!
//! KITTI files usually carry 6-9 significant digits, so the rotation is only approximately
//! orthonormal: it is accepted if `‖RᵀR − I‖_max ≤ 1e-3` and `det R > 0`, and projected onto SO(3)
//! by SVD (the nearest rotation in the Frobenius norm).

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use estimate_manifold::{SE3, SO3};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::tum::{content_lines, parse_number, push_checked, read_text, wrong_field_count};
use super::{Trajectory, TrajectoryError};
use crate::output::write_atomic;

const KITTI_FIELDS: [&str; 12] = [
    "r00", "r01", "r02", "tx", "r10", "r11", "r12", "ty", "r20", "r21", "r22", "tz",
];

/// Where the stamps of a KITTI pose file come from.
#[derive(Debug, Clone, PartialEq)]
pub enum KittiStamps {
    /// `t = start + i · period` for the i-th pose (`Index { start: 0.0, period: 1.0 }` is the
    /// plain frame index).
    Index {
        /// The first stamp.
        start: f64,
        /// Seconds between poses (0.1 for the KITTI odometry sequences).
        period: f64,
    },
    /// A KITTI `times.txt`: one stamp per line, as many as poses.
    TimesFile(PathBuf),
}

fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(u * d * v_t)
}

impl Trajectory {
    /// Read a KITTI pose file, with stamps from `stamps`.
    ///
    /// # Errors
    /// [`TrajectoryError::Io`]; [`TrajectoryError::Parse`] naming the line and field of a
    /// malformed line or a matrix that is not (nearly) a rotation;
    /// [`TrajectoryError::LengthMismatch`] if a times file has a different number of stamps;
    /// [`TrajectoryError::NonIncreasingStamp`] for unordered times.
    pub fn read_kitti(
        path: impl AsRef<Path>,
        stamps: &KittiStamps,
    ) -> Result<Self, TrajectoryError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = read_text(path)?;
        let mut rows = Vec::new();
        for (line, fields) in content_lines(&text) {
            if fields.len() != KITTI_FIELDS.len() {
                return Err(wrong_field_count(&file, line, KITTI_FIELDS.len(), &fields));
            }
            let mut v = [0.0; 12];
            for (k, token) in fields.iter().enumerate() {
                v[k] = parse_number(&file, line, k + 1, KITTI_FIELDS[k], token)?;
            }
            let m = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
            let orth = (m.transpose() * m - Matrix3::identity()).abs().max();
            let r = if orth <= 1e-3 && m.determinant() > 0.0 {
                nearest_rotation(&m)
            } else {
                None
            };
            let Some(r) = r else {
                return Err(TrajectoryError::Parse {
                    file,
                    line,
                    column: 1,
                    field: "r00..r22".into(),
                    expected: "a rotation matrix (orthonormal within 1e-3, det > 0)".into(),
                    found: format!("max |RᵀR − I| = {orth:.3e}, det = {:.6}", m.determinant()),
                });
            };
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
            let pose = SE3::from_parts(SO3::from_quaternion(q), Vector3::new(v[3], v[7], v[11]));
            rows.push((line, pose));
        }
        let times: Vec<(String, usize, f64)> = match stamps {
            KittiStamps::Index { start, period } => rows
                .iter()
                .enumerate()
                .map(|(i, (line, _))| (file.clone(), *line, start + i as f64 * period))
                .collect(),
            KittiStamps::TimesFile(times_path) => {
                let tfile = times_path.display().to_string();
                let ttext = read_text(times_path)?;
                let mut out = Vec::new();
                for (line, fields) in content_lines(&ttext) {
                    if fields.len() != 1 {
                        return Err(wrong_field_count(&tfile, line, 1, &fields));
                    }
                    out.push((
                        tfile.clone(),
                        line,
                        parse_number(&tfile, line, 1, "t", fields[0])?,
                    ));
                }
                if out.len() != rows.len() {
                    return Err(TrajectoryError::LengthMismatch {
                        context: tfile,
                        what: "stamps",
                        found: out.len(),
                        poses: rows.len(),
                    });
                }
                out
            }
        };
        let mut traj = Trajectory::new();
        for ((sfile, sline, t), (_, pose)) in times.into_iter().zip(rows) {
            push_checked(&mut traj, &sfile, sline, t, pose)?;
        }
        Ok(traj)
    }

    /// Write the poses in KITTI format (shortest round-trip values) to `w`.
    ///
    /// # Errors
    /// Any error of `w`.
    pub fn write_kitti_to(&self, w: &mut dyn Write) -> io::Result<()> {
        for p in &self.poses {
            let r = p.rotation().matrix();
            let t = p.translation();
            writeln!(
                w,
                "{} {} {} {} {} {} {} {} {} {} {} {}",
                r[(0, 0)],
                r[(0, 1)],
                r[(0, 2)],
                t.x,
                r[(1, 0)],
                r[(1, 1)],
                r[(1, 2)],
                t.y,
                r[(2, 0)],
                r[(2, 1)],
                r[(2, 2)],
                t.z
            )?;
        }
        Ok(())
    }

    /// Write a KITTI pose file atomically, and, if `times` is given, the stamps (`{:.9}`, one per
    /// line) to that times file.
    ///
    /// # Errors
    /// [`TrajectoryError::Output`] if a write fails.
    pub fn write_kitti(
        &self,
        path: impl AsRef<Path>,
        times: Option<&Path>,
    ) -> Result<(), TrajectoryError> {
        write_atomic(path, |w| self.write_kitti_to(w))?;
        if let Some(times) = times {
            write_atomic(times, |w| {
                for t in &self.stamps {
                    writeln!(w, "{t:.9}")?;
                }
                Ok(())
            })?;
        }
        Ok(())
    }
}
