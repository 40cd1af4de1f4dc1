//! EPGO (seed 002, eq. 6): the quaternion-vector parameterisation's tangent Jacobian against
//! central differences, and LM reaching RPGO's minimum of the same cost at low noise.
#![allow(clippy::unwrap_used)]

use estimate_graph::epgo::{EpgoParams, epgo, rotation_of, tangent_jacobian, vector_part};
use estimate_graph::product_graph::{ProductGraph, Weighting};
use estimate_graph::rgd::{RgdParams, riemannian_gradient_descent};
use estimate_graph::sim::{SimParams, simulate};
use estimate_graph::{FactorGraph, Initialization};
use estimate_manifold::{LieGroup, SO3};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand::rngs::StdRng;

#[test]
fn vector_part_round_trips_and_tangent_jacobian_matches_differences() {
    for v in [
        Vector3::new(0.1, -0.2, 0.3),
        Vector3::new(0.6, 0.5, -0.4),
        Vector3::new(0.0, 0.0, 0.0),
    ] {
        let r = rotation_of(&v);
        assert!((vector_part(&r) - v).norm() < 1e-12);
        let m = tangent_jacobian(&v);
        let h = 1e-6;
        for a in 0..3 {
            let mut e = Vector3::zeros();
            e[a] = h;
            let d = rotation_of(&(v - e)).between(&rotation_of(&(v + e))).log() / (2.0 * h);
            // δ ≈ Log(R(v)⁻¹ R(v + dv)); the central difference is centred at v to O(h²)
            for b in 0..3 {
                assert!(
                    (m[(b, a)] - d[b]).abs() < 1e-6,
                    "{v:?} {a} {b}: {} {}",
                    m[(b, a)],
                    d[b]
                );
            }
        }
    }
    // w < 0 quaternions map to the w ≥ 0 representative
    let r = SO3::from_axis_angle(&Vector3::x(), 3.0);
    assert!((rotation_of(&vector_part(&r)).between(&r)).log().norm() < 1e-12);
}

#[test]
fn epgo_reaches_the_rgd_minimum_at_low_noise() {
    let mut rng = StdRng::seed_from_u64(11);
    let s = simulate(
        &SimParams {
            poses: 20,
            kappa: 1000.0,
            ..SimParams::default()
        },
        &mut rng,
    );
    let fg = FactorGraph::from_file(&s.file, Initialization::Vertices).unwrap();
    let mut a = ProductGraph::from_file(&s.file, &fg).unwrap();
    let mut b = a.clone();
    for w in [Weighting::Unweighted, Weighting::Information] {
        let ra = riemannian_gradient_descent(
            &mut a,
            &RgdParams {
                weighting: w,
                gradient_tolerance: 1e-9,
                ..RgdParams::default()
            },
        )
        .unwrap();
        let rb = epgo(
            &mut b,
            &EpgoParams {
                weighting: w,
                ..EpgoParams::default()
            },
        )
        .unwrap();
        assert!(rb.report.converged, "{:?}", rb.report.termination);
        let (fa, fb) = (ra.product_final_cost, rb.product_final_cost);
        assert!(
            (fa - fb).abs() < 1e-5 * fa.max(1e-9),
            "{w:?}: rgd {fa} epgo {fb}"
        );
        let mut dr: f64 = 0.0;
        let mut dt: f64 = 0.0;
        for i in 0..a.len() {
            dr = dr.max(a.rotations[i].between(&b.rotations[i]).log().norm());
            dt = dt.max((a.translations[i] - b.translations[i]).norm());
        }
        eprintln!(
            "{w:?}: rgd {fa} ({:?}, |g| {}) epgo {fb}; max drot {dr} dt {dt}",
            ra.report.termination, ra.gradient_norm
        );
        assert!(dr < 1e-3 && dt < 1e-3, "{dr} {dt}");
    }
}

/// Seed 002, Sec. V-B: RPGO beats EPGO at large rotation noise (small κ), EPGO is competitive
/// at small noise. Means over a handful of seeded trials, with wide margins.
#[test]
fn rpgo_beats_epgo_at_small_kappa_and_epgo_is_competitive_at_large_kappa() {
    use estimate_graph::sim::compare_trial;
    let mean = |kappa: f64| {
        let params = SimParams {
            poses: 20,
            kappa,
            ..SimParams::default()
        };
        let trials = 4;
        let mut rot = [0.0; 3];
        let mut pos = [0.0; 3];
        for t in 0..trials {
            let r = compare_trial(&params, Weighting::Unweighted, 500 + t).unwrap();
            for s in 0..3 {
                rot[s] += r[s].rotation_error / trials as f64;
                pos[s] += r[s].position_error / trials as f64;
            }
        }
        eprintln!("κ = {kappa}: rot {rot:?} pos {pos:?}");
        (rot, pos)
    };
    let (rot, pos) = mean(10.0);
    assert!(
        rot[0] < 0.9 * rot[1],
        "κ = 10: rgd {} vs epgo {}",
        rot[0],
        rot[1]
    );
    assert!(pos[0] < pos[1], "κ = 10: rgd {} vs epgo {}", pos[0], pos[1]);
    let (rot, pos) = mean(1000.0);
    assert!(
        rot[1] < 2.0 * rot[0],
        "κ = 1000: epgo {} vs rgd {}",
        rot[1],
        rot[0]
    );
    assert!(
        pos[1] < 2.0 * pos[0] + 0.05,
        "κ = 1000: epgo {} vs rgd {}",
        pos[1],
        pos[0]
    );
}
