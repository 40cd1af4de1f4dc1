//! Time-stamped pose sequences with optional per-pose covariances, and their files.
//!
//! A [`Trajectory`] is what every estimator outputs and what `estimate eval` compares: stamps in
//! seconds (strictly increasing, finite), [`SE3`] poses (planar runs are embedded with
//! [`Trajectory::from_se2`]) and optionally one 6×6 covariance per pose in the SE(3) tangent
//! `(ρ, φ)` at that pose (right perturbation, DESIGN.md).
//!
//! Files: TUM (`t x y z qx qy qz qw`, [`Trajectory::read_tum`], [`Trajectory::write_tum`]) with a
//! covariance side file `<path>.cov` ([`Trajectory::read_covariances`]), and KITTI odometry poses
//! (3×4 row-major, [`Trajectory::read_kitti`], [`Trajectory::write_kitti`]). Every writer goes
//! through [`write_atomic`](crate::write_atomic).

mod kitti;
mod tum;

pub use kitti::KittiStamps;

use std::path::PathBuf;

use estimate_manifold::{SE2, SE3, SO3};
use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3};

use crate::output::OutputError;

/// Why a trajectory could not be built, read or written.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    /// A file could not be opened or read.
    #[error("cannot read `{path}`: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A line of a file is malformed.
    #[error("{file}:{line}: column {column} ({field}): expected {expected}, found `{found}`")]
    Parse {
        /// The file (as given).
        file: String,
        /// The 1-based line number.
        line: usize,
        /// The 1-based whitespace-separated column (0 when the line as a whole is wrong, e.g.
        /// the wrong number of fields).
        column: usize,
        /// The name of the field ("t", "qx", "r01", "fields", ...).
        field: String,
        /// What was expected there.
        expected: String,
        /// What was found.
        found: String,
    },
    /// Stamps must be finite and strictly increasing.
    #[error(
        "{context}: stamp {stamp} at pose {index} does not follow the previous stamp {previous} (stamps must be strictly increasing)"
    )]
    NonIncreasingStamp {
        /// Where ("file:line" or "push").
        context: String,
        /// The 0-based pose index.
        index: usize,
        /// The offending stamp.
        stamp: f64,
        /// The stamp before it.
        previous: f64,
    },
    /// A stamp or a pose value is NaN or infinite.
    #[error("{context}: pose {index} is not finite (stamp {stamp})")]
    NonFinite {
        /// Where ("file:line" or "push").
        context: String,
        /// The 0-based pose index.
        index: usize,
        /// The stamp.
        stamp: f64,
    },
    /// The number of covariances (or of stamps) does not match the number of poses.
    #[error("{context}: {found} {what} for {poses} poses")]
    LengthMismatch {
        /// Where.
        context: String,
        /// "covariances", "stamps", ...
        what: &'static str,
        /// How many there are.
        found: usize,
        /// How many poses there are.
        poses: usize,
    },
    /// Writing failed (the previous file, if any, is untouched).
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// A time-stamped sequence of SE(3) poses with optional per-pose covariances.
///
/// Invariants kept by the constructors, readers and [`push`](Self::push) (and checked again by the
/// metrics through [`validate`](Self::validate), since the fields are public): `stamps.len() ==
/// poses.len()`, stamps finite and strictly increasing, and `covariances`, when present, one per
/// pose.
///
/// # Files
/// - **TUM** ([`read_tum`](Self::read_tum), [`write_tum`](Self::write_tum)): one pose per line,
///   `t x y z qx qy qz qw`, whitespace-separated; `#` comments and blank lines skipped;
///   quaternions within 1e-3 of unit norm are normalised, others rejected. Written with `{:.9}`
///   stamps and shortest round-trip values.
/// - **Covariance side file** `<path>.cov` ([`read_covariances`](Self::read_covariances),
///   [`write_covariances`](Self::write_covariances), written by `write_tum` when covariances are
///   present): `#` header, then per pose `t c00 c01 c02 c03 c04 c05 c11 … c15 c22 … c55`, the stamp
///   and the 21 upper-triangular entries (row by row) of the 6×6 covariance in the tangent
///   `(ρx ρy ρz φx φy φz)` at the pose; lines in pose order, stamps equal to the poses' (1 µs).
/// - **KITTI** ([`read_kitti`](Self::read_kitti), [`write_kitti`](Self::write_kitti)): 12 numbers
///   per line, the 3×4 `[R | t]` row-major; stamps from [`KittiStamps`] (index or `times.txt`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Stamps in seconds.
    pub stamps: Vec<f64>,
    /// Poses (body in world).
    pub poses: Vec<SE3>,
    /// Optional covariances, one per pose, in the `(ρ, φ)` tangent at the pose.
    pub covariances: Option<Vec<Matrix6<f64>>>,
}

fn pose_is_finite(pose: &SE3) -> bool {
    let q = pose.rotation().quaternion();
    pose.translation().iter().all(|v| v.is_finite()) && q.coords.iter().all(|v| v.is_finite())
}

impl Trajectory {
    /// An empty trajectory without covariances.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The number of poses.
    #[must_use]
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no poses.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    fn check_next(&self, context: &str, stamp: f64, pose: &SE3) -> Result<(), TrajectoryError> {
        let index = self.len();
        if !stamp.is_finite() || !pose_is_finite(pose) {
            return Err(TrajectoryError::NonFinite {
                context: context.to_string(),
                index,
                stamp,
            });
        }
        if let Some(&previous) = self.stamps.last() {
            if stamp <= previous {
                return Err(TrajectoryError::NonIncreasingStamp {
                    context: context.to_string(),
                    index,
                    stamp,
                    previous,
                });
            }
        }
        Ok(())
    }

    /// Append a pose.
    ///
    /// # Errors
    /// [`TrajectoryError::NonFinite`] / [`TrajectoryError::NonIncreasingStamp`] for a bad stamp or
    /// pose, [`TrajectoryError::LengthMismatch`] if the trajectory carries covariances (use
    /// [`push_with_covariance`](Self::push_with_covariance)).
    pub fn push(&mut self, stamp: f64, pose: SE3) -> Result<(), TrajectoryError> {
        self.check_next("push", stamp, &pose)?;
        if let Some(c) = &self.covariances {
            return Err(TrajectoryError::LengthMismatch {
                context: "push without a covariance".into(),
                what: "covariances",
                found: c.len(),
                poses: self.len() + 1,
            });
        }
        self.stamps.push(stamp);
        self.poses.push(pose);
        Ok(())
    }

    /// Append a pose with its covariance (in the `(ρ, φ)` tangent at the pose). The first call on
    /// an empty trajectory switches covariances on.
    ///
    /// # Errors
    /// As [`push`](Self::push); [`TrajectoryError::LengthMismatch`] if the trajectory already has
    /// poses without covariances.
    pub fn push_with_covariance(
        &mut self,
        stamp: f64,
        pose: SE3,
        covariance: Matrix6<f64>,
    ) -> Result<(), TrajectoryError> {
        self.check_next("push", stamp, &pose)?;
        let n = self.len();
        let covs = self.covariances.get_or_insert_with(Vec::new);
        if covs.len() != n {
            return Err(TrajectoryError::LengthMismatch {
                context: "push with a covariance".into(),
                what: "covariances",
                found: covs.len(),
                poses: n + 1,
            });
        }
        covs.push(covariance);
        self.stamps.push(stamp);
        self.poses.push(pose);
        Ok(())
    }

    /// Check the invariants (lengths, finite strictly increasing stamps, finite poses).
    ///
    /// # Errors
    /// The first violated invariant.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        if self.stamps.len() != self.poses.len() {
            return Err(TrajectoryError::LengthMismatch {
                context: "trajectory".into(),
                what: "stamps",
                found: self.stamps.len(),
                poses: self.poses.len(),
            });
        }
        if let Some(c) = &self.covariances {
            if c.len() != self.poses.len() {
                return Err(TrajectoryError::LengthMismatch {
                    context: "trajectory".into(),
                    what: "covariances",
                    found: c.len(),
                    poses: self.poses.len(),
                });
            }
        }
        let mut check = Trajectory::new();
        for (&t, p) in self.stamps.iter().zip(&self.poses) {
            check.check_next("trajectory", t, p)?;
            check.stamps.push(t);
            check.poses.push(*p);
        }
        Ok(())
    }

    /// Embed a planar trajectory: `SE2(x, y, θ)` becomes the SE(3) pose at `(x, y, 0)` rotated by
    /// `θ` about z. A planar covariance in `(x, y, θ)` is placed at the SE(3) tangent entries
    /// `(ρx, ρy, φz)` = indices `(0, 1, 5)`; the other entries are zero (exact for the embedding:
    /// `Log` of an embedded SE(2) element has these components and no others), so use the planar
    /// NEES ([`NeesDof::Planar`](crate::metrics::NeesDof::Planar)) on such trajectories.
    ///
    /// # Errors
    /// [`TrajectoryError::LengthMismatch`] when the slices differ in length; stamp errors as
    /// [`push`](Self::push).
    pub fn from_se2(
        stamps: &[f64],
        poses: &[SE2],
        covariances: Option<&[Matrix3<f64>]>,
    ) -> Result<Self, TrajectoryError> {
        if stamps.len() != poses.len() {
            return Err(TrajectoryError::LengthMismatch {
                context: "from_se2".into(),
                what: "stamps",
                found: stamps.len(),
                poses: poses.len(),
            });
        }
        if let Some(c) = covariances {
            if c.len() != poses.len() {
                return Err(TrajectoryError::LengthMismatch {
                    context: "from_se2".into(),
                    what: "covariances",
                    found: c.len(),
                    poses: poses.len(),
                });
            }
        }
        let mut out = Trajectory::new();
        for (i, (&t, p)) in stamps.iter().zip(poses).enumerate() {
            let pose = se2_to_se3(p);
            match covariances {
                Some(c) => out.push_with_covariance(t, pose, se2_covariance_to_se3(&c[i]))?,
                None => out.push(t, pose)?,
            }
        }
        Ok(out)
    }

    /// The positions of all poses.
    #[must_use]
    pub fn positions(&self) -> Vec<Vector3<f64>> {
        self.poses.iter().map(SE3::translation).collect()
    }

    /// The sub-trajectory at the given indices (duplicates allowed, in the given order — as
    /// evo's `reduce_to_ids`). Indices out of range are skipped.
    #[must_use]
    pub fn select(&self, indices: &[usize]) -> Trajectory {
        let ok: Vec<usize> = indices
            .iter()
            .copied()
            .filter(|&i| i < self.len())
            .collect();
        Trajectory {
            stamps: ok.iter().map(|&i| self.stamps[i]).collect(),
            poses: ok.iter().map(|&i| self.poses[i]).collect(),
            covariances: self
                .covariances
                .as_ref()
                .map(|c| ok.iter().filter_map(|&i| c.get(i).copied()).collect()),
        }
    }
}

/// The SE(3) embedding of a planar pose: `(x, y, 0)` and a rotation by `θ` about z.
#[must_use]
pub fn se2_to_se3(p: &SE2) -> SE3 {
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.theta());
    SE3::from_parts(SO3::from_quaternion(q), Vector3::new(p.x(), p.y(), 0.0))
}

/// A planar covariance in `(x, y, θ)` placed at the SE(3) tangent indices `(0, 1, 5)` =
/// `(ρx, ρy, φz)`, zeros elsewhere.
#[must_use]
pub fn se2_covariance_to_se3(c: &Matrix3<f64>) -> Matrix6<f64> {
    const IDX: [usize; 3] = [0, 1, 5];
    let mut out = Matrix6::zeros();
    for (a, &i) in IDX.iter().enumerate() {
        for (b, &j) in IDX.iter().enumerate() {
            out[(i, j)] = c[(a, b)];
        }
    }
    out
}
