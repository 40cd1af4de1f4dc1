//! Initial values for pose graphs without (or ignoring) vertices: odometry composition.
//!
//! The first pose is the identity; each pose `k` reached by an odometry edge `k−1 → k` from an
//! already placed pose is `X_k = X_{k−1} · Z`. Poses the odometry chain does not reach are placed
//! breadth-first through any other edge (`X_j = X_i · Z` forwards, `X_i = X_j · Z⁻¹` backwards),
//! so files whose ids skip numbers still initialise. [`chordal`] (the rotation relaxation of
//! Martinec & Pajdla 2007 / Carlone et al. 2015) is the alternative for noisy rotations.

pub mod chordal;

pub use chordal::chordal;

use std::collections::{BTreeMap, VecDeque};

use estimate_core::Values;
use estimate_manifold::{LieGroup, SE2, SE3};

use crate::graph::{GraphBuildError, pose_key, se2_of, se3_of};
use crate::io::{FilePose, PoseGraphFile};

/// Odometry-composed values for every pose of `file`, with `root` at the identity.
///
/// # Errors
/// [`GraphBuildError::Disconnected`] when some pose is not connected to `root`,
/// [`GraphBuildError::BadPose`] for an invalid quaternion.
pub fn odometry(file: &PoseGraphFile, root: u64) -> Result<Values, GraphBuildError> {
    let se3 = file.pose_dim() == Some(6);
    if se3 {
        compose::<SE3, 6>(file, root, se3_of)
    } else {
        compose::<SE2, 3>(file, root, |p, _| Ok(se2_of(p)))
    }
}

fn compose<G: LieGroup<D>, const D: usize>(
    file: &PoseGraphFile,
    root: u64,
    convert: impl Fn(&FilePose, usize) -> Result<G, GraphBuildError>,
) -> Result<Values, GraphBuildError> {
    let ids = file.pose_ids();
    // adjacency: id -> (edge index, is forward)
    let mut adjacency: BTreeMap<u64, Vec<(usize, bool)>> = BTreeMap::new();
    let mut odometry: BTreeMap<u64, usize> = BTreeMap::new();
    for (k, e) in file.edges.iter().enumerate() {
        adjacency.entry(e.from).or_default().push((k, true));
        adjacency.entry(e.to).or_default().push((k, false));
        if e.to == e.from.wrapping_add(1) {
            odometry.entry(e.to).or_insert(k);
        }
    }
    let mut poses: BTreeMap<u64, G> = BTreeMap::new();
    poses.insert(root, G::identity());
    // 1. the odometry chain in id order
    for &id in ids.range(root.saturating_add(1)..) {
        let (Some(&k), Some(prev)) = (odometry.get(&id), poses.get(&id.wrapping_sub(1))) else {
            continue;
        };
        let e = &file.edges[k];
        let z = convert(&e.measurement, e.line)?;
        let next = prev.compose(&z);
        poses.insert(id, next);
    }
    // 2. breadth-first through any edge for the rest
    if poses.len() < ids.len() {
        let mut queue: VecDeque<u64> = poses.keys().copied().collect();
        while let Some(id) = queue.pop_front() {
            let Some(&here) = poses.get(&id) else {
                continue;
            };
            for &(k, forward) in adjacency.get(&id).map_or(&[][..], Vec::as_slice) {
                let e = &file.edges[k];
                let other = if forward { e.to } else { e.from };
                if poses.contains_key(&other) {
                    continue;
                }
                let z = convert(&e.measurement, e.line)?;
                let pose = if forward {
                    here.compose(&z)
                } else {
                    here.compose(&z.inverse())
                };
                poses.insert(other, pose);
                queue.push_back(other);
            }
        }
    }
    if poses.len() < ids.len() {
        let missing: Vec<u64> = ids
            .iter()
            .filter(|id| !poses.contains_key(id))
            .take(20)
            .copied()
            .collect();
        return Err(GraphBuildError::Disconnected { root, ids: missing });
    }
    let mut values = Values::new();
    for (id, pose) in poses {
        values.insert(pose_key(id), pose.normalized());
    }
    Ok(values)
}
