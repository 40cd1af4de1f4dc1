//! The cost of the initial values equals an independent computation: a hand-written SE(2)
//! logarithm for intel.g2o, and estimate-core's generic `BetweenResidual` factors for the SE(3)
//! files (which also exercises the generic `Factor::linearize` path of the optimiser).
#![allow(clippy::unwrap_used)]

use estimate_core::{BetweenResidual, BinaryFactor, Gaussian};
use estimate_graph::io::{self, FilePose};
use estimate_graph::{FactorGraph, Initialization, LmParams, levenberg_marquardt, pose_key};
use estimate_manifold::SE3;

fn data(name: &str) -> String {
    format!("{}/../data/g2o/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// `Log` of SE(2) by hand: θ, and `V(θ)⁻¹ t` with `V = [[s/θ, −(1−c)/θ], [(1−c)/θ, s/θ]]`.
fn se2_log(x: f64, y: f64, th: f64) -> [f64; 3] {
    let th = (th.sin()).atan2(th.cos());
    if th.abs() < 1e-10 {
        return [x, y, th];
    }
    let (a, b) = (th.sin() / th, (1.0 - th.cos()) / th);
    let det = a * a + b * b;
    [(a * x + b * y) / det, (-b * x + a * y) / det, th]
}

/// `(x, y, θ)` of `A⁻¹ B`.
fn between(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (c, s) = (a[2].cos(), a[2].sin());
    [c * dx + s * dy, -s * dx + c * dy, b[2] - a[2]]
}

#[test]
fn intel_initial_cost_matches_hand_computation() {
    let file = io::read(data("intel.g2o")).unwrap();
    let pose = |id: u64| {
        let v = file.vertices.iter().find(|v| v.id == id).unwrap();
        match v.pose {
            FilePose::Se2 { x, y, theta } => [x, y, theta],
            FilePose::Se3 { .. } => unreachable!(),
        }
    };
    let mut expected = 0.0;
    for e in &file.edges {
        let FilePose::Se2 { x, y, theta } = e.measurement else {
            unreachable!()
        };
        // E = Z⁻¹ (Xi⁻¹ Xj)
        let rel = between(pose(e.from), pose(e.to));
        let r = se2_log_of_between([x, y, theta], rel);
        let mut q = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                q += r[i] * e.information[(i, j)] * r[j];
            }
        }
        expected += 0.5 * q;
    }
    let graph = FactorGraph::from_file(&file, Initialization::Vertices).unwrap();
    let cost = graph.cost().unwrap();
    assert!(
        (cost - expected).abs() < 1e-9 * expected,
        "{cost} vs {expected}"
    );
}

fn se2_log_of_between(z: [f64; 3], rel: [f64; 3]) -> [f64; 3] {
    let e = between(z, rel);
    se2_log(e[0], e[1], e[2])
}

/// The same graph built from estimate-core's generic between factor.
fn generic_graph(name: &str) -> FactorGraph {
    let file = io::read(data(name)).unwrap();
    let reference = FactorGraph::from_file(&file, Initialization::Vertices).unwrap();
    let mut graph = FactorGraph::new();
    graph.values = reference.values.clone();
    graph.fixed = reference.fixed.clone();
    for e in &file.edges {
        let FilePose::Se3 {
            translation: t,
            quaternion_xyzw: q,
        } = e.measurement
        else {
            unreachable!()
        };
        let rot =
            estimate_manifold::SO3::from_quaternion(nalgebra::UnitQuaternion::from_quaternion(
                nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]),
            ));
        let z = SE3::from_parts(rot, nalgebra::Vector3::new(t[0], t[1], t[2]));
        let noise = Gaussian::from_information(&e.information.clone()).unwrap();
        graph.add(
            BinaryFactor::<_, 6, 6, 6>::new(
                BetweenResidual::<SE3, 6>::new(z),
                pose_key(e.from),
                pose_key(e.to),
                Box::new(noise),
            )
            .unwrap(),
        );
    }
    graph
}

#[test]
fn se3_cost_and_optimum_match_generic_core_factors() {
    for name in ["tinyGrid3D.g2o", "smallGrid3D.g2o"] {
        let file = io::read(data(name)).unwrap();
        let mut ours = FactorGraph::from_file(&file, Initialization::Vertices).unwrap();
        let mut generic = generic_graph(name);
        let (a, b) = (ours.cost().unwrap(), generic.cost().unwrap());
        assert!((a - b).abs() < 1e-9 * a, "{name}: {a} vs {b}");
        let ra = levenberg_marquardt(&mut ours, &LmParams::default()).unwrap();
        let rb = levenberg_marquardt(&mut generic, &LmParams::default()).unwrap();
        assert!(
            (ra.final_cost - rb.final_cost).abs() < 1e-8 * ra.final_cost,
            "{name}: {ra:?} vs {rb:?}"
        );
    }
}
