//! Relative pose error: evo's `metrics.RPE` (evo/core/metrics.py) with `all_pairs=False` and
//! `pairs_from_reference=False`, for the relations `translation_part` and `rotation_angle_deg`.
//!
//! For each index pair `(i, j)` chosen on the **estimate** (evo's `id_pairs_from_delta`), the error
//! pose is `E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)` with `Q` the reference and `P` the estimate
//! (`RPE.rpe_base`, TUM RGB-D notation); the translation error is `‖t(E)‖`, the rotation error the
//! angle of `R(E)` in degrees (`so3_log_angle(·, degrees=True)`).
//!
//! Pair selection (evo/core/filters.py):
//! - [`Delta::Frames`]`(d)` — `filter_pairs_by_index`: ids `0, d, 2d, …` and their consecutive
//!   pairs;
//! - [`Delta::Meters`]`(δ)` — `filter_pairs_by_path`: walk the estimate from pose 0 accumulating
//!   `‖p_k − p_{k−1}‖`; whenever the sum reaches `δ` (`>=`) take `k` as the next id and restart the
//!   sum at 0; pairs are consecutive ids. (evo's tolerance `rel_delta_tol` only affects
//!   `all_pairs=True`, so it plays no part here.)

use estimate_manifold::{LieGroup, SE3};
use serde::{Deserialize, Serialize};

use super::{MetricsError, Statistics, check_pair, rotation_angle};
use crate::Trajectory;

/// The RPE step between the two poses of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Delta {
    /// A fixed number of (associated) frames (evo `--delta d --delta_unit f`).
    Frames(usize),
    /// A travelled distance in metres along the estimate (evo `--delta x --delta_unit m`).
    Meters(f64),
}

impl Default for Delta {
    fn default() -> Self {
        Delta::Frames(1)
    }
}

/// The relative errors of an associated, aligned estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rpe {
    /// The index pairs `(i, j)` used, in order.
    pub pairs: Vec<(usize, usize)>,
    /// Per-pair translation errors in metres.
    pub trans_errors: Vec<f64>,
    /// Per-pair rotation errors in degrees.
    pub rot_errors_deg: Vec<f64>,
    /// Statistics of `trans_errors`.
    pub trans: Statistics,
    /// Statistics of `rot_errors_deg`.
    pub rot_deg: Statistics,
}

/// The index pairs evo's `id_pairs_from_delta(poses, delta, unit, all_pairs=False)` selects.
///
/// # Errors
/// [`MetricsError::InvalidDelta`] for a zero frame count or a non-positive / non-finite distance;
/// [`MetricsError::NoPairs`] when no pair fits (evo's "empty index list").
pub fn id_pairs(poses: &[SE3], delta: Delta) -> Result<Vec<(usize, usize)>, MetricsError> {
    let ids: Vec<usize> = match delta {
        Delta::Frames(0) => {
            return Err(MetricsError::InvalidDelta {
                delta: "0 frames".into(),
            });
        }
        Delta::Frames(d) => (0..poses.len()).step_by(d).collect(),
        Delta::Meters(m) if !(m.is_finite() && m >= 0.0) => {
            return Err(MetricsError::InvalidDelta {
                delta: format!("{m} m"),
            });
        }
        Delta::Meters(m) => {
            let mut ids = Vec::new();
            if !poses.is_empty() {
                ids.push(0);
            }
            let mut path = 0.0;
            for i in 1..poses.len() {
                path += (poses[i].translation() - poses[i - 1].translation()).norm();
                if path >= m {
                    ids.push(i);
                    path = 0.0;
                }
            }
            ids
        }
    };
    let pairs: Vec<(usize, usize)> = ids.windows(2).map(|w| (w[0], w[1])).collect();
    if pairs.is_empty() {
        return Err(MetricsError::NoPairs {
            delta: match delta {
                Delta::Frames(d) => format!("{d} frames"),
                Delta::Meters(m) => format!("{m} m"),
            },
            poses: poses.len(),
        });
    }
    Ok(pairs)
}

/// The RPE of `estimate` against `reference` (associated pose by pose and aligned), with pairs
/// selected on the estimate.
///
/// # Errors
/// [`MetricsError::LengthMismatch`] / [`MetricsError::Empty`], and the errors of [`id_pairs`].
pub fn rpe(
    reference: &Trajectory,
    estimate: &Trajectory,
    delta: Delta,
) -> Result<Rpe, MetricsError> {
    check_pair(reference, estimate)?;
    let pairs = id_pairs(&estimate.poses, delta)?;
    let mut trans_errors = Vec::with_capacity(pairs.len());
    let mut rot_errors_deg = Vec::with_capacity(pairs.len());
    for &(i, j) in &pairs {
        let q_rel = reference.poses[i].between(&reference.poses[j]);
        let p_rel = estimate.poses[i].between(&estimate.poses[j]);
        let e = q_rel.between(&p_rel);
        trans_errors.push(e.translation().norm());
        rot_errors_deg.push(rotation_angle(&e).to_degrees());
    }
    Ok(Rpe {
        trans: Statistics::from_errors(&trans_errors)?,
        rot_deg: Statistics::from_errors(&rot_errors_deg)?,
        pairs,
        trans_errors,
        rot_errors_deg,
    })
}
