//! Synthetic pose graphs for the tests: known truth, measurements with chosen noise, as a
//! [`PoseGraphFile`] (edges only unless vertices are asked for).
#![allow(dead_code, clippy::unwrap_used)]

use estimate_graph::io::{FileEdge, FilePose, FileVertex, PoseGraphFile};
use estimate_manifold::{LieGroup, SE2, SE3, SO3};
use nalgebra::{DMatrix, SVector, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// A seeded random generator.
pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// A standard normal sample.
pub fn normal(rng: &mut StdRng) -> f64 {
    rng.sample(StandardNormal)
}

/// A file pose of an SE(2) element.
pub fn file_se2(p: &SE2) -> FilePose {
    FilePose::Se2 {
        x: p.x(),
        y: p.y(),
        theta: p.theta(),
    }
}

/// A file pose of an SE(3) element.
pub fn file_se3(p: &SE3) -> FilePose {
    let q = p.rotation().quaternion();
    let t = p.translation();
    FilePose::Se3 {
        translation: [t.x, t.y, t.z],
        quaternion_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// An edge `from → to` with measurement `z` and diagonal information `1/σ²`.
pub fn edge(from: u64, to: u64, z: FilePose, sigmas: &[f64]) -> FileEdge {
    let info = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        sigmas.len(),
        sigmas.iter().map(|s| 1.0 / (s * s)),
    ));
    FileEdge {
        from,
        to,
        measurement: z,
        information: info,
        line: 0,
    }
}

/// A file from edges (and vertices if given).
pub fn file(vertices: Vec<FileVertex>, edges: Vec<FileEdge>) -> PoseGraphFile {
    PoseGraphFile {
        vertices,
        edges,
        ..Default::default()
    }
}

/// `Z = Xi⁻¹ Xj · Exp(σ ⊙ n)` for SE(2), σ = (σt, σt, σr).
pub fn measure_se2(xi: &SE2, xj: &SE2, st: f64, sr: f64, rng: &mut StdRng) -> SE2 {
    let n = SVector::<f64, 3>::new(st * normal(rng), st * normal(rng), sr * normal(rng));
    xi.between(xj).compose(&SE2::exp(&n))
}

/// `Z = Xi⁻¹ Xj · Exp(σ ⊙ n)` for SE(3), σ = (σt ×3, σr ×3).
pub fn measure_se3(xi: &SE3, xj: &SE3, st: f64, sr: f64, rng: &mut StdRng) -> SE3 {
    let n = SVector::<f64, 6>::from_fn(|k, _| if k < 3 { st } else { sr } * normal(rng));
    xi.between(xj).compose(&SE3::exp(&n))
}

/// A snake path over a `side × side` grid with unit spacing, headings along the motion; pose
/// ids in path order, pose 0 at the identity.
pub fn grid_truth_se2(side: usize) -> Vec<SE2> {
    let mut out = Vec::new();
    for r in 0..side {
        for c in 0..side {
            let (cc, heading) = if r % 2 == 0 {
                (c, 0.0)
            } else {
                (side - 1 - c, std::f64::consts::PI)
            };
            out.push(SE2::new(cc as f64, r as f64, heading));
        }
    }
    out
}

/// Pairs `(i, j)`, `i < j − 1`, of grid poses in adjacent rows at the same column.
pub fn grid_closures(side: usize) -> Vec<(usize, usize)> {
    let id = |r: usize, c: usize| {
        if r % 2 == 0 {
            r * side + c
        } else {
            r * side + side - 1 - c
        }
    };
    let mut out = Vec::new();
    for r in 1..side {
        for c in 0..side {
            let (a, b) = (id(r - 1, c), id(r, c));
            if b > a + 1 {
                out.push((a, b));
            }
        }
    }
    out
}

/// The SE(2) grid graph: odometry with (σt, σr) = `odo`, closures with `closure`.
pub fn grid_se2(
    side: usize,
    odo: (f64, f64),
    closure: (f64, f64),
    seed: u64,
) -> (PoseGraphFile, Vec<SE2>) {
    let truth = grid_truth_se2(side);
    let mut rng = rng(seed);
    let mut edges = Vec::new();
    for k in 1..truth.len() {
        let z = measure_se2(&truth[k - 1], &truth[k], odo.0, odo.1, &mut rng);
        edges.push(edge(
            k as u64 - 1,
            k as u64,
            file_se2(&z),
            &[odo.0, odo.0, odo.1],
        ));
    }
    for (i, j) in grid_closures(side) {
        let z = measure_se2(&truth[i], &truth[j], closure.0, closure.1, &mut rng);
        edges.push(edge(
            i as u64,
            j as u64,
            file_se2(&z),
            &[closure.0, closure.0, closure.1],
        ));
    }
    (file(Vec::new(), edges), truth)
}

/// The grid lifted to SE(3) with a tilt about x per row (so it is not planar), same edges.
pub fn grid_se3(
    side: usize,
    odo: (f64, f64),
    closure: (f64, f64),
    seed: u64,
) -> (PoseGraphFile, Vec<SE3>) {
    let planar = grid_truth_se2(side);
    let truth: Vec<SE3> = planar
        .iter()
        .map(|p| {
            let tilt = SO3::from_rpy(0.3 * p.y().sin(), 0.2 * p.x().cos(), p.theta());
            let t = Vector3::new(p.x(), p.y(), 0.3 * (p.x() * 0.7).sin());
            SE3::from_parts(tilt, t)
        })
        .collect();
    let x0 = truth[0].inverse();
    let truth: Vec<SE3> = truth.iter().map(|p| x0.compose(p)).collect();
    let mut rng = rng(seed);
    let s = |t: f64, r: f64| [t, t, t, r, r, r];
    let mut edges = Vec::new();
    for k in 1..truth.len() {
        let z = measure_se3(&truth[k - 1], &truth[k], odo.0, odo.1, &mut rng);
        edges.push(edge(k as u64 - 1, k as u64, file_se3(&z), &s(odo.0, odo.1)));
    }
    for (i, j) in grid_closures(side) {
        let z = measure_se3(&truth[i], &truth[j], closure.0, closure.1, &mut rng);
        edges.push(edge(
            i as u64,
            j as u64,
            file_se3(&z),
            &s(closure.0, closure.1),
        ));
    }
    (file(Vec::new(), edges), truth)
}

/// Random SE(2) poses (pose 0 the identity) in a 10 m box with arbitrary headings.
pub fn random_se2(n: usize, rng: &mut StdRng) -> Vec<SE2> {
    (0..n)
        .map(|k| {
            if k == 0 {
                SE2::identity()
            } else {
                SE2::new(
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-3.1..3.1),
                )
            }
        })
        .collect()
}

/// Random SE(3) poses (pose 0 the identity) with arbitrary orientations.
pub fn random_se3(n: usize, rng: &mut StdRng) -> Vec<SE3> {
    (0..n)
        .map(|k| {
            if k == 0 {
                SE3::identity()
            } else {
                let phi = Vector3::new(normal(rng), normal(rng), normal(rng)) * 1.5;
                let t = Vector3::new(
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                );
                SE3::from_parts(SO3::exp(&phi), t)
            }
        })
        .collect()
}

/// The translation RMS between two SE(2) trajectories (same gauge, no alignment).
pub fn ate_se2(a: &[SE2], b: &[SE2]) -> f64 {
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p.translation() - q.translation()).norm_squared())
        .sum();
    (s / a.len() as f64).sqrt()
}

/// Unused helper kept for symmetry.
pub fn v2(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}
