//! Benchmarks of the SO(3) and SE(3) operations against nalgebra's `UnitQuaternion` and
//! `Isometry3` on the same seeded random inputs.
//!
//! Each measurement runs one operation over a batch of `BATCH` inputs (throughput is reported per
//! element). Run with
//! `cargo bench -p estimate-manifold --bench lie -- --warm-up-time 1 --measurement-time 2`.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use estimate_manifold::nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3, Vector6};
use estimate_manifold::{LieGroup, SE3, SO3, UniformRotation};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const BATCH: usize = 256;

fn random_vec3(rng: &mut StdRng, scale: f64) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-scale..scale),
        rng.random_range(-scale..scale),
        rng.random_range(-scale..scale),
    )
}

struct Inputs {
    rot_vecs: Vec<Vector3<f64>>,
    so3: Vec<SO3>,
    quats: Vec<UnitQuaternion<f64>>,
    points: Vec<Vector3<f64>>,
    nalgebra_points: Vec<Point3<f64>>,
    tangents: Vec<Vector6<f64>>,
    se3: Vec<SE3>,
    isos: Vec<Isometry3<f64>>,
}

fn inputs() -> Inputs {
    let mut rng = StdRng::seed_from_u64(0x5e3);
    let rot_vecs: Vec<_> = (0..BATCH).map(|_| random_vec3(&mut rng, 1.5)).collect();
    let so3: Vec<_> = (0..BATCH).map(|_| SO3::sample_uniform(&mut rng)).collect();
    let quats = so3.iter().map(SO3::quaternion).collect();
    let points: Vec<_> = (0..BATCH).map(|_| random_vec3(&mut rng, 10.0)).collect();
    let nalgebra_points = points.iter().map(|p| Point3::from(*p)).collect();
    let tangents = (0..BATCH)
        .map(|_| {
            let r = random_vec3(&mut rng, 3.0);
            let p = random_vec3(&mut rng, 1.5);
            Vector6::new(r.x, r.y, r.z, p.x, p.y, p.z)
        })
        .collect();
    let se3: Vec<_> = so3
        .iter()
        .map(|r| SE3::from_parts(*r, random_vec3(&mut rng, 10.0)))
        .collect();
    let isos = se3.iter().map(SE3::to_isometry).collect();
    Inputs {
        rot_vecs,
        so3,
        quats,
        points,
        nalgebra_points,
        tangents,
        se3,
        isos,
    }
}

/// Benchmarks `op` over every element of `xs`.
macro_rules! bench_map {
    ($group:expr, $name:expr, $xs:expr, $op:expr) => {
        $group.bench_function($name, |b| {
            b.iter(|| {
                for x in $xs.iter() {
                    black_box($op(black_box(x)));
                }
            })
        });
    };
}

/// Benchmarks `op` over consecutive pairs of `xs`.
macro_rules! bench_pairs {
    ($group:expr, $name:expr, $xs:expr, $ys:expr, $op:expr) => {
        $group.bench_function($name, |b| {
            b.iter(|| {
                for (x, y) in $xs.iter().zip($ys.iter()) {
                    black_box($op(black_box(x), black_box(y)));
                }
            })
        });
    };
}

fn so3(c: &mut Criterion) {
    let inp = inputs();
    let shifted_so3: Vec<SO3> = inp
        .so3
        .iter()
        .cycle()
        .skip(1)
        .take(BATCH)
        .copied()
        .collect();
    let shifted_q: Vec<UnitQuaternion<f64>> = shifted_so3.iter().map(SO3::quaternion).collect();
    let mut g = c.benchmark_group("so3");
    g.throughput(Throughput::Elements(BATCH as u64));

    bench_map!(g, "exp/ours", inp.rot_vecs, |v: &Vector3<f64>| SO3::exp(v));
    bench_map!(g, "exp/nalgebra", inp.rot_vecs, |v: &Vector3<f64>| {
        UnitQuaternion::from_scaled_axis(*v)
    });
    bench_map!(g, "log/ours", inp.so3, |r: &SO3| r.log());
    bench_map!(g, "log/nalgebra", inp.quats, |q: &UnitQuaternion<f64>| q
        .scaled_axis());
    bench_pairs!(
        g,
        "compose/ours",
        inp.so3,
        shifted_so3,
        |a: &SO3, b: &SO3| a.compose(b)
    );
    bench_pairs!(
        g,
        "compose/nalgebra",
        inp.quats,
        shifted_q,
        |a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>| a * b
    );
    bench_pairs!(
        g,
        "act/ours",
        inp.so3,
        inp.points,
        |r: &SO3, p: &Vector3<f64>| r.act(p)
    );
    bench_pairs!(
        g,
        "act/nalgebra",
        inp.quats,
        inp.points,
        |q: &UnitQuaternion<f64>, p: &Vector3<f64>| q * p
    );
    bench_map!(g, "adjoint/ours", inp.so3, |r: &SO3| r.adjoint());
    bench_map!(g, "adjoint/nalgebra", inp.quats, |q: &UnitQuaternion<
        f64,
    >| q
        .to_rotation_matrix());
    g.finish();
}

fn se3(c: &mut Criterion) {
    let inp = inputs();
    let shifted_se3: Vec<SE3> = inp
        .se3
        .iter()
        .cycle()
        .skip(1)
        .take(BATCH)
        .copied()
        .collect();
    let shifted_iso: Vec<Isometry3<f64>> = shifted_se3.iter().map(SE3::to_isometry).collect();
    let mut g = c.benchmark_group("se3");
    g.throughput(Throughput::Elements(BATCH as u64));

    bench_map!(g, "exp/ours", inp.tangents, |v: &Vector6<f64>| SE3::exp(v));
    bench_map!(g, "log/ours", inp.se3, |x: &SE3| x.log());
    bench_pairs!(
        g,
        "compose/ours",
        inp.se3,
        shifted_se3,
        |a: &SE3, b: &SE3| a.compose(b)
    );
    bench_pairs!(
        g,
        "compose/nalgebra",
        inp.isos,
        shifted_iso,
        |a: &Isometry3<f64>, b: &Isometry3<f64>| a * b
    );
    bench_pairs!(
        g,
        "act/ours",
        inp.se3,
        inp.points,
        |x: &SE3, p: &Vector3<f64>| x.act(p)
    );
    bench_pairs!(
        g,
        "act/nalgebra",
        inp.isos,
        inp.nalgebra_points,
        |x: &Isometry3<f64>, p: &Point3<f64>| x * p
    );
    bench_map!(g, "adjoint/ours", inp.se3, |x: &SE3| x.adjoint());
    g.finish();
}

criterion_group!(benches, so3, se3);
criterion_main!(benches);
