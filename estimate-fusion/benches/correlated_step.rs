//! The hot path of the `correlated_fusion` backend: one partial-state correlated update
//! (Mirats Tur & Albores Borja 2007, eqs. 11-14 with `H ≠ I`) and one full estimator step
//! (odometry prediction + GNSS fix through the `Estimator` trait).
#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_main};
use estimate_core::{
    BetweenResidual, BinaryFactor, Diagonal, Estimator, Isotropic, Key, Residual1, SensorOutput,
    UnaryFactor,
};
use estimate_fusion::{CorrelatedFusionConfig, correlated};
use estimate_manifold::{Erased, LieGroup, SE2};
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector2};

/// `r = t(X) − z`, `∂r/∂δ = [R, 0]`.
#[derive(Debug)]
struct GnssPosition(Vector2<f64>);

impl Residual1<3, 2> for GnssPosition {
    type A = SE2;
    fn name(&self) -> &str {
        "gnss_position"
    }
    fn residual(&self, x: &SE2) -> SVector<f64, 2> {
        x.translation() - self.0
    }
    fn jacobian(&self, x: &SE2) -> Option<SMatrix<f64, 2, 3>> {
        let mut h = SMatrix::<f64, 2, 3>::zeros();
        h.fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&x.rotation().matrix());
        Some(h)
    }
}

fn bench(c: &mut Criterion) {
    let a = DMatrix::from_row_slice(3, 3, &[0.3, 0.02, 0.01, 0.02, 0.25, 0.0, 0.01, 0.0, 0.01]);
    let b = DMatrix::from_row_slice(3, 2, &[0.05, 0.01, 0.0, 0.04, 0.001, 0.002]);
    let cov = DMatrix::identity(2, 2) * 0.16;
    let h = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let nu = DVector::from_vec(vec![0.3, -0.2]);
    c.bench_function("correlated::fuse_observed 3x2", |bch| {
        bch.iter(|| {
            correlated::fuse_observed(black_box(&a), &b, &cov, &h, black_box(&nu)).unwrap()
        });
    });

    c.bench_function("correlated_fusion step (odometry + GNSS fix)", |bch| {
        let (x0, x1) = (Key::new('x', 0), Key::new('x', 1));
        // A fresh filter per iteration (setup not timed), so memory stays constant.
        let setup = || {
            let mut est = CorrelatedFusionConfig::new(30.0).estimator().unwrap();
            let first = UnaryFactor::new(
                GnssPosition(Vector2::zeros()),
                x0,
                Box::new(Isotropic::from_sigma(2, 0.4).unwrap()),
            )
            .unwrap();
            est.add(
                0.0,
                SensorOutput::new()
                    .with_initial(x0, Box::new(Erased(SE2::identity())))
                    .with_factor(first),
            )
            .unwrap();
            let odometry = BinaryFactor::new(
                BetweenResidual::new(SE2::new(1.0, 0.0, 0.01)),
                x0,
                x1,
                Box::new(Diagonal::from_sigmas(&[0.02, 0.01, 0.005]).unwrap()),
            )
            .unwrap();
            let fix = UnaryFactor::new(
                GnssPosition(Vector2::new(1.0, 0.0)),
                x1,
                Box::new(Isotropic::from_sigma(2, 0.4).unwrap()),
            )
            .unwrap();
            (
                est,
                SensorOutput::new().with_factor(odometry).with_factor(fix),
            )
        };
        bch.iter_batched(
            setup,
            |(mut est, out)| {
                est.add(1.0, out).unwrap();
                est
            },
            BatchSize::SmallInput,
        );
    });
}

/// The criterion group (the macro's function has no doc comment of its own).
mod group {
    #![allow(missing_docs)]
    criterion::criterion_group!(benches, super::bench);
}

criterion_main!(group::benches);
