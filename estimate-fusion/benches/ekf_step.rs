//! One EKF predict + update step for an SE(2) pose with a GNSS position fix: through the
//! generic backend (factors, `Values`, dynamic layout) against a hand-written fixed-size
//! nalgebra EKF (`Matrix3`) of the same model and the same equations (prediction
//! `P ← Ad(Z⁻¹) P Ad(Z⁻¹)ᵀ + Q`, Joseph-form update, χ² gate, covariance reset `J_r(δ)`).
//!
//! After criterion's report the generic/hand-written ratio is printed from interleaved rounds of
//! both (so both see the same machine load).
//!
//! `cargo bench -p estimate-fusion --bench ekf_step -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs, clippy::unwrap_used)]

#[path = "common/se2_gnss.rs"]
mod se2_gnss;

use criterion::{Criterion, criterion_group, criterion_main};
use estimate_fusion::{Ekf, EkfConfig};
use estimate_manifold::{LieGroup, SE2};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};
use se2_gnss::{GNSS_SIGMA, INITIAL_SIGMA, ODO_SIGMA, fix, odometry};
use std::hint::black_box;
use std::time::{Duration, Instant};

/// The hand-written filter.
#[derive(Clone, Copy)]
struct Fixed {
    x: SE2,
    p: Matrix3<f64>,
}

impl Fixed {
    fn step(&mut self, z: &SE2, q: &Matrix3<f64>, fix: &Vector2<f64>, r: &Matrix2<f64>, gate: f64) {
        // Predict: X ← X Z, δ' = Ad(Z⁻¹) δ + w.
        self.x = self.x.compose(z);
        let f = z.inverse().adjoint();
        self.p = f * self.p * f.transpose() + q;
        // Update.
        let (s, c) = self.x.theta().sin_cos();
        let h = Matrix2x3::new(c, -s, 0.0, s, c, 0.0);
        let res = self.x.translation() - fix;
        let pht = self.p * h.transpose();
        let smat = h * pht + r;
        let Some(chol) = smat.cholesky() else { return };
        let d2 = res.dot(&chol.solve(&res));
        if d2 > gate {
            return;
        }
        let k = chol.solve(&pht.transpose()).transpose();
        let delta: Vector3<f64> = -(k * res);
        let ikh = Matrix3::identity() - k * h;
        let p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        self.x = self.x.compose(&SE2::exp(&delta));
        let j = SE2::right_jacobian(&delta);
        let p = j * p * j.transpose();
        self.p = (p + p.transpose()) * 0.5;
    }
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("ekf_step_se2_gnss");
    // Steady state: batches of consecutive steps on one filter; the factors are built (and
    // the filter created) outside the timed region.
    let config = EkfConfig {
        initial_sigma: Some(INITIAL_SIGMA.to_vec()),
        ..EkfConfig::default()
    };
    group.bench_function("generic", |b| {
        b.iter_custom(|iters| se2_gnss::timed(iters, &|| Ekf::new(&config).unwrap()));
    });
    let q = Matrix3::from_diagonal(&Vector3::from_iterator(ODO_SIGMA.iter().map(|s| s * s)));
    let r = Matrix2::identity() * GNSS_SIGMA * GNSS_SIGMA;
    let gate = estimate_core::metrics::chi2::chi2_quantile(2.0, 0.99);
    let hand_written = |iters: u64| {
        let mut f = Fixed {
            x: SE2::identity(),
            p: Matrix3::from_diagonal(&Vector3::from_iterator(INITIAL_SIGMA.iter().map(|s| s * s))),
        };
        let start = Instant::now();
        for _ in 0..iters {
            let z = f.x.compose(&odometry()).translation() + fix() - Vector2::new(0.1, 0.0);
            f.step(black_box(&odometry()), &q, &z, &r, gate);
            black_box(&f);
        }
        start.elapsed()
    };
    group.bench_function("hand_written_matrix3", |b| {
        b.iter_custom(hand_written);
    });
    group.finish();
    // The ratio from interleaved rounds (each 5000 steps).
    let (mut t_generic, mut t_fixed) = (Duration::ZERO, Duration::ZERO);
    for _ in 0..20 {
        t_generic += se2_gnss::timed(5000, &|| Ekf::new(&config).unwrap());
        t_fixed += hand_written(5000);
    }
    println!(
        "ekf_step_se2_gnss: generic {:.3} µs/step, hand-written {:.3} µs/step, ratio {:.2} (20 interleaved rounds of 5000 steps)",
        t_generic.as_secs_f64() / 100_000.0 * 1e6,
        t_fixed.as_secs_f64() / 100_000.0 * 1e6,
        t_generic.as_secs_f64() / t_fixed.as_secs_f64()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
