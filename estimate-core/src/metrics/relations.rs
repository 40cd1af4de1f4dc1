//! The relation-based error of Kümmerle et al. (2009), "On measuring the accuracy of SLAM
//! algorithms", Autonomous Robots 27(4), eq. 2: for each manually verified relative pose
//! `δ*ᵢⱼ` between the robot at stamps `tᵢ` and `tⱼ`, the error of an estimate `x` is
//! `εᵢⱼ = (xᵢ⁻¹ · xⱼ) ⊖ δ*ᵢⱼ`, here the relative transform `δ*ᵢⱼ⁻¹ · xᵢ⁻¹ · xⱼ`, whose
//! translation norm and rotation angle are the translational and rotational errors. The
//! statistics are those the paper's tables report: mean and standard deviation of the absolute
//! errors (and the means of the squared errors).
//!
//! Relation files (`.relations` of the Freiburg benchmark) hold one relation per line:
//! `t1 t2 x y z roll pitch yaw` — the pose at `t2` in the robot frame at `t1`, metres and
//! radians.

use std::path::Path;

use estimate_manifold::{LieGroup, SE3, SO3, nalgebra::Vector3};
use serde::{Deserialize, Serialize};

use super::Statistics;
use crate::{Trajectory, TrajectoryError};

/// One ground-truth relation: the pose at `t2` expressed in the robot frame at `t1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relation {
    /// The first stamp (seconds).
    pub t1: f64,
    /// The second stamp (seconds).
    pub t2: f64,
    /// `x(t1)⁻¹ · x(t2)` as measured.
    pub delta: SE3,
}

/// Reads a `.relations` file.
///
/// # Errors
/// [`TrajectoryError::Io`] when the file cannot be read, [`TrajectoryError::Parse`] naming the
/// line and column of a malformed or non-finite field.
pub fn read_relations(path: impl AsRef<Path>) -> Result<Vec<Relation>, TrajectoryError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_relations(&text, &path.display().to_string())
}

/// Parses the text of a `.relations` file; `file` names it in errors.
///
/// # Errors
/// [`TrajectoryError::Parse`] naming the line and column of a malformed or non-finite field.
pub fn parse_relations(text: &str, file: &str) -> Result<Vec<Relation>, TrajectoryError> {
    const FIELDS: [&str; 8] = ["t1", "t2", "x", "y", "z", "roll", "pitch", "yaw"];
    let mut relations = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() != FIELDS.len() {
            return Err(TrajectoryError::Parse {
                file: file.to_owned(),
                line: index + 1,
                column: 0,
                field: "fields".to_owned(),
                expected: "8 numbers: t1 t2 x y z roll pitch yaw".to_owned(),
                found: format!("{} fields", parts.len()),
            });
        }
        let mut v = [0.0; 8];
        for (k, (part, name)) in parts.iter().zip(FIELDS).enumerate() {
            v[k] = part
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| TrajectoryError::Parse {
                    file: file.to_owned(),
                    line: index + 1,
                    column: k + 1,
                    field: name.to_owned(),
                    expected: "a finite number".to_owned(),
                    found: (*part).to_owned(),
                })?;
        }
        relations.push(Relation {
            t1: v[0],
            t2: v[1],
            delta: SE3::from_parts(
                SO3::from_rpy(v[5], v[6], v[7]),
                Vector3::new(v[2], v[3], v[4]),
            ),
        });
    }
    Ok(relations)
}

/// The relation error statistics (the `estimate eval-relations --json` keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelationsSummary {
    /// Mean absolute translational error, metres.
    pub trans_mean: f64,
    /// Standard deviation of the absolute translational error, metres.
    pub trans_std: f64,
    /// Mean absolute rotational error, degrees.
    pub rot_mean_deg: f64,
    /// Standard deviation of the absolute rotational error, degrees.
    pub rot_std_deg: f64,
    /// Mean squared translational error, m².
    pub trans_sq_mean: f64,
    /// Mean squared rotational error, deg².
    pub rot_sq_mean_deg2: f64,
    /// Relations whose two stamps both have a pose in the estimate.
    pub relations_used: usize,
    /// Relations skipped because a stamp has no pose in the estimate.
    pub relations_skipped: usize,
}

/// The stamp tolerance of [`relation_errors`]: stamps match "exactly" up to the precision the
/// files are written with (the MIT-CSAIL relations carry 5 decimals, 10 µs covers them).
pub const STAMP_TOLERANCE: f64 = 1e-5;

/// The Kümmerle et al. (2009) relation error of `estimate` against `relations`. Stamps are
/// matched exactly (within [`STAMP_TOLERANCE`]); relations with a stamp the estimate lacks are
/// skipped and counted.
///
/// # Errors
/// [`super::MetricsError::Empty`] when no relation can be evaluated.
pub fn relation_errors(
    estimate: &Trajectory,
    relations: &[Relation],
) -> Result<RelationsSummary, super::MetricsError> {
    let find = |t: f64| -> Option<&SE3> {
        let i = estimate
            .stamps
            .partition_point(|&s| s < t - STAMP_TOLERANCE);
        estimate
            .stamps
            .get(i)
            .filter(|&&s| (s - t).abs() <= STAMP_TOLERANCE)
            .map(|_| &estimate.poses[i])
    };
    let mut trans = Vec::with_capacity(relations.len());
    let mut rot = Vec::with_capacity(relations.len());
    for r in relations {
        if let (Some(a), Some(b)) = (find(r.t1), find(r.t2)) {
            let error = r.delta.inverse().compose(&a.between(b));
            trans.push(error.translation().norm());
            rot.push(error.rotation().angle().to_degrees());
        }
    }
    let t = Statistics::from_errors(&trans)?;
    let r = Statistics::from_errors(&rot)?;
    Ok(RelationsSummary {
        trans_mean: t.mean,
        trans_std: t.std,
        rot_mean_deg: r.mean,
        rot_std_deg: r.std,
        trans_sq_mean: t.sse / t.count as f64,
        rot_sq_mean_deg2: r.sse / r.count as f64,
        relations_used: t.count,
        relations_skipped: relations.len() - t.count,
    })
}
