//! [`FactorGraph`]: factors, the current values of their variables, and the fixed variables (the
//! gauge), built by hand or from a parsed g2o/TORO file.

use std::collections::{BTreeMap, BTreeSet};

use estimate_core::{Factor, FactorError, Key, NoiseError, Values};
use estimate_manifold::{LieGroup, SE2, SE3, SO2, SO3};
use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};

use crate::init;
use crate::io::{FilePose, FileVertex, PoseGraphFile};
use crate::pose_between::{BetweenSE2, BetweenSE3};

/// The symbol of pose keys made from file ids: vertex `k` is `Key::new('x', k)`.
pub const POSE_SYMBOL: char = 'x';

/// The key of the pose with file id `id`.
#[must_use]
pub const fn pose_key(id: u64) -> Key {
    Key::new(POSE_SYMBOL, id)
}

/// A nonlinear least-squares problem: `Σ ½ ρ(‖R r‖²)` over `factors`, at `values`, with the
/// variables in `fixed` held constant (they fix the gauge of a pose graph).
#[derive(Debug, Default)]
pub struct FactorGraph {
    /// The factors.
    pub factors: Vec<Box<dyn Factor>>,
    /// The current value of every variable the factors read.
    pub values: Values,
    /// Variables that are not optimised.
    pub fixed: BTreeSet<Key>,
}

/// How poses are initialised when a graph is built from a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Initialization {
    /// The file's vertices when it has any, odometry composition otherwise.
    #[default]
    Auto,
    /// The file's vertices (every pose an edge names must have one).
    Vertices,
    /// Compose the odometry edges `i → i+1` from the identity at the first pose, then the other
    /// edges breadth-first for poses the odometry chain does not reach (see [`init`]).
    Odometry,
    /// Chordal initialisation (rotation relaxation projected onto SO(n), then translations by
    /// linear least squares; see [`init::chordal`](crate::init::chordal)). Ignores the vertices.
    Chordal,
}

/// Why a graph could not be built from a file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GraphBuildError {
    /// An edge's information matrix was rejected by the noise model.
    #[error("line {line}: edge {from} -> {to}: {source}")]
    Noise {
        /// The 1-based line of the edge.
        line: usize,
        /// First pose id.
        from: u64,
        /// Second pose id.
        to: u64,
        /// The noise-model error.
        source: NoiseError,
    },
    /// A pose with no vertex when vertices were asked for.
    #[error(
        "line {line}: pose {id} has no VERTEX line; use odometry initialisation or add the vertex"
    )]
    MissingVertex {
        /// The pose id.
        id: u64,
        /// The line of the first edge naming it.
        line: usize,
    },
    /// A quaternion that is not a rotation.
    #[error("line {line}: {reason}")]
    BadPose {
        /// The line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Poses that no chain of edges connects to the first pose (odometry initialisation).
    #[error(
        "poses {ids:?} are not connected to pose {root} by any edge, so odometry cannot place them"
    )]
    Disconnected {
        /// The first pose.
        root: u64,
        /// The unreachable poses (at most the first 20).
        ids: Vec<u64>,
    },
    /// `FIX` names a pose that does not exist.
    #[error("FIX names pose {id}, which no vertex or edge defines")]
    UnknownFixed {
        /// The id.
        id: u64,
    },
    /// The file has no poses.
    #[error("the file has no vertices and no edges")]
    Empty,
}

impl FactorGraph {
    /// An empty graph.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a factor and returns its index.
    pub fn add(&mut self, factor: impl Factor + 'static) -> usize {
        self.factors.push(Box::new(factor));
        self.factors.len() - 1
    }

    /// The total cost `Σ ½ ρ(‖R r‖²)` at the current values.
    ///
    /// # Errors
    /// The first factor that cannot be evaluated.
    pub fn cost(&self) -> Result<f64, FactorError> {
        self.cost_at(&self.values)
    }

    /// The total cost at other values.
    ///
    /// # Errors
    /// The first factor that cannot be evaluated.
    pub fn cost_at(&self, values: &Values) -> Result<f64, FactorError> {
        self.factors.iter().map(|f| f.error(values)).sum()
    }

    /// The pose graph of a parsed file: one [`PoseBetween`](crate::PoseBetween) factor per edge,
    /// poses keyed by [`pose_key`], initialised as `init` says, and the gauge fixed by the `FIX`
    /// lines or, when there are none, by the first pose (the first vertex of the file, or the
    /// smallest id for files without vertices).
    ///
    /// # Errors
    /// [`GraphBuildError`] for a bad information matrix, a missing vertex, or poses odometry
    /// cannot reach.
    pub fn from_file(file: &PoseGraphFile, init: Initialization) -> Result<Self, GraphBuildError> {
        let ids = file.pose_ids();
        let root = file
            .vertices
            .first()
            .map(|v| v.id)
            .or_else(|| ids.first().copied())
            .ok_or(GraphBuildError::Empty)?;
        let mut graph = FactorGraph::new();
        for e in &file.edges {
            let noise_err = |source| GraphBuildError::Noise {
                line: e.line,
                from: e.from,
                to: e.to,
                source,
            };
            let (i, j) = (pose_key(e.from), pose_key(e.to));
            match e.measurement {
                FilePose::Se2 { .. } => {
                    let z = se2_of(&e.measurement);
                    graph.add(BetweenSE2::new(i, j, z, &e.information).map_err(noise_err)?);
                }
                FilePose::Se3 { .. } => {
                    let z = se3_of(&e.measurement, e.line)?;
                    graph.add(BetweenSE3::new(i, j, z, &e.information).map_err(noise_err)?);
                }
            }
        }
        let use_vertices = match init {
            Initialization::Auto => !file.vertices.is_empty(),
            Initialization::Vertices => true,
            Initialization::Odometry | Initialization::Chordal => false,
        };
        if use_vertices {
            let by_id: BTreeMap<u64, &FileVertex> =
                file.vertices.iter().map(|v| (v.id, v)).collect();
            for e in &file.edges {
                for id in [e.from, e.to] {
                    if !by_id.contains_key(&id) {
                        return Err(GraphBuildError::MissingVertex { id, line: e.line });
                    }
                }
            }
            for v in &file.vertices {
                match v.pose {
                    FilePose::Se2 { .. } => {
                        graph.values.insert(pose_key(v.id), se2_of(&v.pose));
                    }
                    FilePose::Se3 { .. } => {
                        graph
                            .values
                            .insert(pose_key(v.id), se3_of(&v.pose, v.line)?);
                    }
                }
            }
        } else if init == Initialization::Chordal {
            graph.values = init::chordal(file, root)?;
        } else {
            graph.values = init::odometry(file, root)?;
        }
        if file.fixed.is_empty() {
            graph.fixed.insert(pose_key(root));
        } else {
            for &id in &file.fixed {
                if !ids.contains(&id) {
                    return Err(GraphBuildError::UnknownFixed { id });
                }
                graph.fixed.insert(pose_key(id));
            }
        }
        Ok(graph)
    }

    /// The file's vertices replaced by the current values of their poses (for writing the
    /// optimised graph back as g2o); poses without a vertex are appended in id order.
    #[must_use]
    pub fn to_file(&self, file: &PoseGraphFile) -> PoseGraphFile {
        let mut out = file.clone();
        let ids = file.pose_ids();
        out.vertices = ids
            .iter()
            .filter_map(|&id| {
                let key = pose_key(id);
                let line = file
                    .vertices
                    .iter()
                    .find(|v| v.id == id)
                    .map_or(0, |v| v.line);
                let pose = if let Ok(p) = self.values.get::<SE2, 3>(key) {
                    FilePose::Se2 {
                        x: p.x(),
                        y: p.y(),
                        theta: p.theta(),
                    }
                } else if let Ok(p) = self.values.get::<SE3, 6>(key) {
                    let q = p.rotation().quaternion();
                    let t = p.translation();
                    FilePose::Se3 {
                        translation: [t.x, t.y, t.z],
                        quaternion_xyzw: [q.i, q.j, q.k, q.w],
                    }
                } else {
                    return None;
                };
                Some(FileVertex { id, pose, line })
            })
            .collect();
        out
    }
}

/// The SE(2) element of a file pose (which must be `FilePose::Se2`; SE(3) input gives identity).
pub(crate) fn se2_of(pose: &FilePose) -> SE2 {
    match *pose {
        FilePose::Se2 { x, y, theta } => {
            SE2::from_parts(SO2::from_angle(theta), Vector2::new(x, y))
        }
        FilePose::Se3 { .. } => SE2::identity(),
    }
}

/// The SE(3) element of a file pose, normalising the quaternion (files carry ~6 digits).
pub(crate) fn se3_of(pose: &FilePose, line: usize) -> Result<SE3, GraphBuildError> {
    match *pose {
        FilePose::Se3 {
            translation: t,
            quaternion_xyzw: q,
        } => {
            let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
            if quat.norm().is_nan() || quat.norm() <= 0.0 {
                return Err(GraphBuildError::BadPose {
                    line,
                    reason: "zero quaternion".to_owned(),
                });
            }
            let rot = SO3::from_quaternion(UnitQuaternion::from_quaternion(quat));
            Ok(SE3::from_parts(rot, Vector3::new(t[0], t[1], t[2])))
        }
        FilePose::Se2 { .. } => Ok(SE3::identity()),
    }
}
