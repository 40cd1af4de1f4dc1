//! Absolute trajectory error: evo's `metrics.APE` with `PoseRelation.translation_part`
//! (evo/core/metrics.py): per associated pose the Euclidean distance between the estimated and the
//! reference positions, `‖p_est,i − p_ref,i‖`, after the chosen alignment.

use serde::Serialize;

use super::{MetricsError, Statistics, check_pair};
use crate::Trajectory;

/// The absolute (translation) error of an associated, aligned estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ate {
    /// Per-pose errors in metres, in association order.
    pub errors: Vec<f64>,
    /// Their statistics.
    pub stats: Statistics,
}

/// The ATE of `estimate` against `reference`, which must already be associated pose by pose
/// (equal lengths) and aligned.
///
/// # Errors
/// [`MetricsError::LengthMismatch`] / [`MetricsError::Empty`].
pub fn ate(reference: &Trajectory, estimate: &Trajectory) -> Result<Ate, MetricsError> {
    check_pair(reference, estimate)?;
    let errors: Vec<f64> = reference
        .poses
        .iter()
        .zip(&estimate.poses)
        .map(|(r, e)| (e.translation() - r.translation()).norm())
        .collect();
    let stats = Statistics::from_errors(&errors)?;
    Ok(Ate { errors, stats })
}
