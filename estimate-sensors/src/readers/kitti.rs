//! KITTI pose files (12 numbers per line: the row-major 3×4 `[R | t]`), read by
//! `estimate_core::Trajectory::read_kitti` (reused, not rewritten) with its errors mapped to
//! [`ReaderError`].

use std::path::Path;

use estimate_core::{KittiStamps, Trajectory, TrajectoryError};

use super::ReaderError;

/// Map a trajectory error to a [`ReaderError`] (parse errors keep file, line and field).
pub fn from_trajectory_error(path: &Path, e: TrajectoryError) -> ReaderError {
    match e {
        TrajectoryError::Io { path, source } => ReaderError::Io {
            file: path,
            message: source.to_string(),
        },
        TrajectoryError::Parse {
            file,
            line,
            field,
            expected,
            found,
            ..
        } => ReaderError::parse(file, line, field, expected, found),
        other => ReaderError::parse(path, 0, "file", "a valid trajectory", other.to_string()),
    }
}

/// Read a KITTI pose file with stamps from `stamps` (frame index × period, or a `times.txt`).
pub fn read_kitti(path: impl AsRef<Path>, stamps: &KittiStamps) -> Result<Trajectory, ReaderError> {
    let path = path.as_ref();
    Trajectory::read_kitti(path, stamps).map_err(|e| from_trajectory_error(path, e))
}
