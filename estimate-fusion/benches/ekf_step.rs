//! One EKF predict + update step for an SE(2) pose with a GNSS position fix: through the
//! generic backend (factors, `Values`, dynamic layout) against a hand-written fixed-size
//! nalgebra EKF (`Matrix3`) of the same model and the same equations (prediction
//! `P ← Ad(Z⁻¹) P Ad(Z⁻¹)ᵀ + Q`, Joseph-form update, χ² gate, covariance reset `J_r(δ)`).
//!
//! `cargo bench -p estimate-fusion --bench ekf_step -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use estimate_core::{
    BetweenResidual, BinaryFactor, Diagonal, Estimator, Factor, Key, Residual1, SensorOutput,
    UnaryFactor,
};
use estimate_fusion::{Ekf, EkfConfig};
use estimate_manifold::{Erased, LieGroup, SE2};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix, SVector, Vector2, Vector3};
use std::hint::black_box;

#[derive(Debug, Clone)]
struct GnssPosition {
    z: Vector2<f64>,
}

impl Residual1<3, 2> for GnssPosition {
    type A = SE2;
    fn name(&self) -> &str {
        "gnss_position"
    }
    fn residual(&self, x: &SE2) -> SVector<f64, 2> {
        x.translation() - self.z
    }
    fn jacobian(&self, x: &SE2) -> Option<SMatrix<f64, 2, 3>> {
        let (s, c) = x.theta().sin_cos();
        Some(SMatrix::<f64, 2, 3>::new(c, -s, 0.0, s, c, 0.0))
    }
}

const ODO_SIGMA: [f64; 3] = [0.02, 0.01, 0.005];
const GNSS_SIGMA: f64 = 0.5;

fn odometry() -> SE2 {
    SE2::new(0.1, 0.0, 0.01)
}

fn fix() -> Vector2<f64> {
    Vector2::new(0.12, 0.01)
}

/// One step's keys and factors.
type Step = (Key, Key, Box<dyn Factor>, Box<dyn Factor>);

/// The generic filter after its first state, and the factors of `n` steps.
fn generic_batch(n: u64) -> (Ekf, Vec<Step>) {
    let config = EkfConfig {
        initial_sigma: Some(vec![0.5, 0.5, 0.05]),
        ..EkfConfig::default()
    };
    let mut ekf = Ekf::new(&config).unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(Key::new('x', 0), Box::new(Erased(SE2::identity()))),
    )
    .unwrap();
    let mut truth = SE2::identity();
    let steps = (0..n)
        .map(|k| {
            let (prev, x) = (Key::new('x', k), Key::new('x', k + 1));
            truth = truth.compose(&odometry());
            let odo: Box<dyn Factor> = Box::new(
                BinaryFactor::new(
                    BetweenResidual::new(odometry()),
                    prev,
                    x,
                    Box::new(Diagonal::from_sigmas(&ODO_SIGMA).unwrap()),
                )
                .unwrap(),
            );
            let gnss: Box<dyn Factor> = Box::new(
                UnaryFactor::new(
                    GnssPosition {
                        z: truth.translation() + fix() - Vector2::new(0.1, 0.0),
                    },
                    x,
                    Box::new(Diagonal::from_sigmas(&[GNSS_SIGMA, GNSS_SIGMA]).unwrap()),
                )
                .unwrap(),
            );
            (prev, x, odo, gnss)
        })
        .collect();
    (ekf, steps)
}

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
    // Steady state: batches of `BATCH` consecutive steps on one filter; the factors are built
    // (and the filter created) outside the timed region.
    const BATCH: u64 = 500;
    group.bench_function("generic", |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            let mut done = 0;
            while done < iters {
                let n = BATCH.min(iters - done);
                let (mut ekf, steps) = generic_batch(n);
                let start = std::time::Instant::now();
                for (k, (prev, x, odo, gnss)) in steps.into_iter().enumerate() {
                    let t = 0.1 * (k + 1) as f64;
                    // As a sensor does: the initial guess from the filter's current estimate.
                    let guess = ekf
                        .current()
                        .get::<SE2, 3>(prev)
                        .unwrap()
                        .compose(&odometry());
                    let mut predict = SensorOutput::new().with_initial(x, Box::new(Erased(guess)));
                    predict.factors.push(odo);
                    ekf.add(t, predict).unwrap();
                    let mut update = SensorOutput::new();
                    update.factors.push(gnss);
                    ekf.add(t, update).unwrap();
                }
                total += start.elapsed();
                black_box(&ekf);
                done += n;
            }
            total
        });
    });
    let q = Matrix3::from_diagonal(&Vector3::from_iterator(ODO_SIGMA.iter().map(|s| s * s)));
    let r = Matrix2::identity() * GNSS_SIGMA * GNSS_SIGMA;
    let gate = estimate_core::metrics::chi2::chi2_quantile(2.0, 0.99);
    group.bench_function("hand_written_matrix3", |b| {
        let mut f = Fixed {
            x: SE2::identity(),
            p: Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.0025)),
        };
        b.iter(|| {
            let z = f.x.compose(&odometry()).translation() + fix() - Vector2::new(0.1, 0.0);
            f.step(black_box(&odometry()), &q, &z, &r, gate);
            black_box(&f);
        });
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
