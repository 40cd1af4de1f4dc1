//! Time association of a reference and an estimate trajectory, exactly as evo's
//! `evo.core.sync.associate_trajectories(traj_ref, traj_est, max_diff, offset_2)` with the default
//! `SyncMethod.nearest_time`.
//!
//! evo's rules, reproduced here:
//! - it iterates the trajectory with **fewer** poses (the "short" one) so that none of its poses is
//!   lost; on equal counts the short one is the *estimate* (evo's `traj_2`);
//! - the offset is added to the estimate's stamps (to the long side's stamps when the estimate is
//!   long, subtracted from the reference's stamps when the estimate is short);
//! - each short stamp takes the nearest long stamp within `max_diff` (inclusive); a long pose may be
//!   matched by several short poses (duplicates are kept, in the short side's order); on an exact
//!   tie the *earlier* long stamp wins (`diff_ub < diff_lb` for the later one, `diff_lb <= diff_ub`
//!   for the earlier one, in `matching_time_indices`);
//! - if the long side's stamps are not sorted, evo falls back to a linear `argmin` search (first
//!   minimum), which is reproduced too.

use super::MetricsError;

/// Matched index pairs: `reference[i]` ↔ `estimate[i]`, in the order evo produces them.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Association {
    /// Indices into the reference trajectory.
    pub reference: Vec<usize>,
    /// Indices into the estimate trajectory.
    pub estimate: Vec<usize>,
}

impl Association {
    /// The number of matched pairs.
    #[must_use]
    pub fn len(&self) -> usize {
        self.reference.len()
    }

    /// Whether nothing matched.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.reference.is_empty()
    }
}

/// evo's `matching_time_indices(stamps_1, stamps_2, max_diff, offset_2)`: for each stamp of
/// `stamps_1` the index of the nearest stamp of `stamps_2 + offset_2` within `max_diff`.
/// Returns `(indices_1, indices_2)`.
#[must_use]
pub fn matching_time_indices(
    stamps_1: &[f64],
    stamps_2: &[f64],
    max_diff: f64,
    offset_2: f64,
) -> (Vec<usize>, Vec<usize>) {
    let mut out_1 = Vec::new();
    let mut out_2 = Vec::new();
    let stamps_2: Vec<f64> = stamps_2.iter().map(|s| s + offset_2).collect();
    let (Some(&first), Some(&last)) = (stamps_2.first(), stamps_2.last()) else {
        return (out_1, out_2);
    };
    let sorted = stamps_2.windows(2).all(|w| w[1] - w[0] >= 0.0);
    if !sorted {
        for (i1, &s1) in stamps_1.iter().enumerate() {
            // np.argmin: the first minimum (NaN compares as the minimum in numpy; stamps are
            // finite here by construction of `Trajectory`).
            let mut best = 0;
            let mut best_diff = f64::INFINITY;
            for (i2, &s2) in stamps_2.iter().enumerate() {
                let d = (s2 - s1).abs();
                if d < best_diff {
                    best_diff = d;
                    best = i2;
                }
            }
            if best_diff <= max_diff {
                out_1.push(i1);
                out_2.push(best);
            }
        }
        return (out_1, out_2);
    }
    let n2 = stamps_2.len();
    for (i1, &s1) in stamps_1.iter().enumerate() {
        if s1 < first - max_diff || s1 > last + max_diff {
            continue;
        }
        // np.searchsorted(stamps_2, s1, side="right"): first index with stamps_2[i] > s1.
        let mut i2 = stamps_2.partition_point(|&s| s <= s1);
        if i2 >= n2 {
            i2 = n2 - 1;
        }
        let diff_ub = stamps_2[i2] - s1;
        let diff_lb = if i2 > 0 {
            s1 - stamps_2[i2 - 1]
        } else {
            f64::INFINITY
        };
        let best = if diff_ub <= max_diff && diff_ub < diff_lb {
            i2
        } else if diff_lb <= max_diff && diff_lb <= diff_ub {
            i2 - 1
        } else {
            continue;
        };
        out_1.push(i1);
        out_2.push(best);
    }
    (out_1, out_2)
}

/// Associate reference and estimate stamps like evo's
/// `associate_trajectories(traj_ref, traj_est, max_diff=max_diff, offset_2=offset)`.
///
/// # Errors
/// [`MetricsError::NoMatches`] when no pair of stamps is within `max_diff`.
pub fn associate(
    reference: &[f64],
    estimate: &[f64],
    max_diff: f64,
    offset: f64,
) -> Result<Association, MetricsError> {
    let estimate_longer = estimate.len() > reference.len();
    let assoc = if estimate_longer {
        let (r, e) = matching_time_indices(reference, estimate, max_diff, offset);
        Association {
            reference: r,
            estimate: e,
        }
    } else {
        let (e, r) = matching_time_indices(estimate, reference, max_diff, -offset);
        Association {
            reference: r,
            estimate: e,
        }
    };
    if assoc.is_empty() {
        let span = |s: &[f64]| match (s.first(), s.last()) {
            (Some(&a), Some(&b)) => (a, b),
            _ => (f64::NAN, f64::NAN),
        };
        return Err(MetricsError::NoMatches {
            max_diff,
            ref_span: span(reference),
            est_span: span(estimate),
        });
    }
    Ok(assoc)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn tie_prefers_earlier_stamp() {
        // 0.5 is exactly between 0.0 and 1.0.
        let (a, b) = matching_time_indices(&[0.5], &[0.0, 1.0], 0.5, 0.0);
        assert_eq!((a, b), (vec![0], vec![0]));
        // Unsorted fallback: argmin takes the first minimum as well.
        let (a, b) = matching_time_indices(&[0.5], &[1.0, 0.0], 0.5, 0.0);
        assert_eq!((a, b), (vec![0], vec![0]));
    }

    #[test]
    fn max_diff_is_inclusive_and_duplicates_are_kept() {
        let (a, b) = matching_time_indices(&[0.0, 0.25, 0.5, 2.0], &[0.0, 0.5], 0.25, 0.0);
        assert_eq!(a, vec![0, 1, 2]);
        assert_eq!(b, vec![0, 0, 1]);
    }

    #[test]
    fn iterates_the_shorter_side_estimate_on_ties() {
        // Equal counts: estimate stamps are iterated, two of them match reference 1.
        let r = [0.0, 1.0, 2.0];
        let e = [0.995, 1.004, 5.0];
        let a = associate(&r, &e, 0.01, 0.0).unwrap();
        assert_eq!(a.reference, vec![1, 1]);
        assert_eq!(a.estimate, vec![0, 1]);
        // Longer estimate: the reference is iterated, each reference pose at most once.
        let e = [0.995, 1.004, 5.0, 6.0];
        let a = associate(&r, &e, 0.01, 0.0).unwrap();
        assert_eq!(a.reference, vec![1]);
        assert_eq!(a.estimate, vec![1]);
    }

    #[test]
    fn offset_applies_to_estimate() {
        let r = [0.0, 1.0, 2.0];
        let e = [10.0, 11.0, 12.0, 13.0];
        let a = associate(&r, &e, 0.01, -10.0).unwrap();
        assert_eq!(a.reference, vec![0, 1, 2]);
        assert_eq!(a.estimate, vec![0, 1, 2]);
        let e = [10.0, 11.0];
        let a = associate(&r, &e, 0.01, -10.0).unwrap();
        assert_eq!(a.reference, vec![0, 1]);
        assert_eq!(a.estimate, vec![0, 1]);
    }

    #[test]
    fn no_matches_is_an_error() {
        let err = associate(&[0.0, 1.0], &[5.0, 6.0], 0.01, 0.0).unwrap_err();
        assert!(matches!(err, MetricsError::NoMatches { .. }));
        assert!(err.to_string().contains("0.01"), "{err}");
    }
}
