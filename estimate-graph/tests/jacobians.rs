//! The analytic Jacobians of the pose-graph between factors against central differences, and the
//! whitened linearisation through the `Factor` trait.
#![allow(clippy::unwrap_used)]

use estimate_core::{Factor, Key, Values};
use estimate_graph::{BetweenSE2, BetweenSE3};
use estimate_manifold::{LieGroup, SE2, SE3, SO3, numerical};
use nalgebra::{DMatrix, SMatrix, SVector, Vector3};

fn se3(t: [f64; 3], axis: [f64; 3], angle: f64) -> SE3 {
    SE3::from_parts(
        SO3::from_axis_angle(&Vector3::from(axis).normalize(), angle),
        Vector3::from(t),
    )
}

fn info<const D: usize>() -> DMatrix<f64> {
    let a = SMatrix::<f64, D, D>::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 * 0.1);
    let m = a * a.transpose() + SMatrix::<f64, D, D>::identity() * 2.0;
    DMatrix::from_column_slice(D, D, m.as_slice())
}

fn check<G: LieGroup<D>, const D: usize>(f: &estimate_graph::PoseBetween<G, D>, xi: G, xj: G) {
    let (_, ji, jj) = f.residual_jacobians(&xi, &xj);
    let step = numerical::DEFAULT_STEP;
    let ni = numerical::jacobian_to_vector(|x: &G| f.residual(x, &xj), &xi, step);
    let nj = numerical::jacobian_to_vector(|x: &G| f.residual(&xi, x), &xj, step);
    assert!((ji - ni).abs().max() < 1e-7, "dr/dxi\n{ji}\nvs\n{ni}");
    assert!((jj - nj).abs().max() < 1e-7, "dr/dxj\n{jj}\nvs\n{nj}");
}

#[test]
fn se2_jacobians_match_central_differences() {
    let cases = [
        (
            SE2::new(0.0, 0.0, 0.0),
            SE2::new(1.0, 0.0, 0.0),
            SE2::new(1.0, 0.0, 0.0),
        ),
        (
            SE2::new(1.0, -2.0, 0.7),
            SE2::new(-0.3, 0.4, 2.9),
            SE2::new(0.5, 0.1, -0.4),
        ),
        (
            SE2::new(3.0, 1.0, -3.0),
            SE2::new(2.5, 1.5, 3.0),
            SE2::new(0.2, -0.1, 1e-9),
        ),
        (
            SE2::new(0.1, 0.2, 1.5),
            SE2::new(0.1, 0.2, -1.5),
            SE2::new(0.0, 0.0, 3.1),
        ),
    ];
    for (xi, xj, z) in cases {
        let f = BetweenSE2::new(Key::new('x', 0), Key::new('x', 1), z, &info::<3>()).unwrap();
        check(&f, xi, xj);
    }
}

#[test]
fn se3_jacobians_match_central_differences() {
    let cases = [
        (
            SE3::identity(),
            se3([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0),
            se3([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0),
        ),
        (
            se3([1.0, -2.0, 0.5], [1.0, 2.0, 3.0], 0.7),
            se3([-0.3, 0.4, 2.0], [-1.0, 0.5, 0.2], 2.5),
            se3([0.5, 0.1, -0.4], [0.3, -0.2, 1.0], 0.4),
        ),
        (
            se3([0.0, 1.0, 0.0], [0.0, 1.0, 0.0], 3.0),
            se3([0.2, 1.0, 0.3], [0.0, 1.0, 0.1], -2.9),
            se3([0.1, 0.0, 0.0], [1.0, 0.0, 0.0], 1e-9),
        ),
    ];
    for (xi, xj, z) in cases {
        let f = BetweenSE3::new(Key::new('x', 0), Key::new('x', 1), z, &info::<6>()).unwrap();
        check(&f, xi, xj);
    }
}

#[test]
fn factor_trait_linearization_is_whitened_and_cost_matches() {
    let (xi, xj, z) = (
        se3([1.0, -2.0, 0.5], [1.0, 2.0, 3.0], 0.7),
        se3([-0.3, 0.4, 2.0], [-1.0, 0.5, 0.2], 2.5),
        se3([0.5, 0.1, -0.4], [0.3, -0.2, 1.0], 0.4),
    );
    let omega = info::<6>();
    let (a, b) = (Key::new('x', 0), Key::new('x', 1));
    let f = BetweenSE3::new(a, b, z, &omega).unwrap();
    let mut values = Values::new();
    values.insert(a, xi);
    values.insert(b, xj);
    let r: SVector<f64, 6> = z.between(&xi.between(&xj)).log();
    let rd = nalgebra::DVector::from_column_slice(r.as_slice());
    let expected = 0.5 * (rd.transpose() * &omega * &rd)[(0, 0)];
    assert!((f.error(&values).unwrap() - expected).abs() < 1e-12 * expected.max(1.0));
    let lin = f.linearize(&values).unwrap();
    assert!((0.5 * lin.residual.norm_squared() - expected).abs() < 1e-10 * expected.max(1.0));
    // AᵀA = JᵀΩJ for the second key
    let (_, _, jj) = f.residual_jacobians(&xi, &xj);
    let jj = DMatrix::from_column_slice(6, 6, jj.as_slice());
    let h = lin.jacobians[1].transpose() * &lin.jacobians[1];
    assert!((h - jj.transpose() * &omega * &jj).abs().max() < 1e-9);
}
