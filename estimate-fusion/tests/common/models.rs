//! Test-only factors for the EKF tests: linear models on `Rn`, a GNSS position fix on SE(2),
//! and the unicycle / range-bearing models of the FilterPy golden run on `Rn<3>`.
#![allow(dead_code)]

use estimate_core::{
    BetweenResidual, BinaryFactor, Factor, Gaussian, Key, PriorResidual, Residual1, Residual2,
    UnaryFactor,
};
use estimate_manifold::{LieGroup, Rn, SE2};
use nalgebra::{DMatrix, Matrix2, SMatrix, SVector, Vector2, Vector3};

/// A Gaussian noise model from a covariance.
pub fn noise(cov: &DMatrix<f64>) -> Box<dyn estimate_core::NoiseModel> {
    Box::new(Gaussian::from_covariance(&cov.clone()).unwrap())
}

/// `r = x_b − F x_a` on `Rn<N>` (a linear motion model, noise `w ~ N(0, Q)`).
#[derive(Debug, Clone)]
pub struct LinearMotion<const N: usize> {
    pub f: SMatrix<f64, N, N>,
}

impl<const N: usize> Residual2<N, N, N> for LinearMotion<N> {
    type A = Rn<N>;
    type B = Rn<N>;
    fn name(&self) -> &str {
        "linear_motion"
    }
    fn residual(&self, a: &Rn<N>, b: &Rn<N>) -> SVector<f64, N> {
        b.0 - self.f * a.0
    }
    fn jacobians(
        &self,
        _a: &Rn<N>,
        _b: &Rn<N>,
    ) -> Option<(SMatrix<f64, N, N>, SMatrix<f64, N, N>)> {
        Some((-self.f, SMatrix::identity()))
    }
}

/// `r = H x − z` on `Rn<N>` with an `M × N` observation matrix.
#[derive(Debug, Clone)]
pub struct LinearObservation<const N: usize, const M: usize> {
    pub h: SMatrix<f64, M, N>,
    pub z: SVector<f64, M>,
    pub name: &'static str,
}

impl<const N: usize, const M: usize> Residual1<N, M> for LinearObservation<N, M> {
    type A = Rn<N>;
    fn name(&self) -> &str {
        self.name
    }
    fn residual(&self, a: &Rn<N>) -> SVector<f64, M> {
        self.h * a.0 - self.z
    }
    fn jacobian(&self, _a: &Rn<N>) -> Option<SMatrix<f64, M, N>> {
        Some(self.h)
    }
}

/// A GNSS position fix on an SE(2) pose: `r = t − z`, `∂r/∂δ = [R(θ), 0]`.
#[derive(Debug, Clone)]
pub struct GnssPosition {
    pub z: Vector2<f64>,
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
        let r = x.rotation().to_matrix();
        Some(SMatrix::<f64, 2, 3>::new(
            r[(0, 0)],
            r[(0, 1)],
            0.0,
            r[(1, 0)],
            r[(1, 1)],
            0.0,
        ))
    }
}

pub fn gnss(key: Key, z: Vector2<f64>, sigma: f64) -> Box<dyn Factor> {
    let cov = DMatrix::from_diagonal_element(2, 2, sigma * sigma);
    Box::new(UnaryFactor::new(GnssPosition { z }, key, noise(&cov)).unwrap())
}

pub fn between_se2(a: Key, b: Key, z: SE2, cov: &DMatrix<f64>) -> Box<dyn Factor> {
    Box::new(BinaryFactor::new(BetweenResidual::new(z), a, b, noise(cov)).unwrap())
}

pub fn prior_se2(a: Key, z: SE2, cov: &DMatrix<f64>) -> Box<dyn Factor> {
    Box::new(UnaryFactor::new(PriorResidual::new(z), a, noise(cov)).unwrap())
}

pub fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}

/// The unicycle of the FilterPy run on `Rn<3>`: `r = x_b − f(x_a, u)`.
#[derive(Debug, Clone)]
pub struct Unicycle {
    pub v: f64,
    pub w: f64,
    pub dt: f64,
}

impl Unicycle {
    pub fn f(&self, x: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            x[0] + self.v * self.dt * x[2].cos(),
            x[1] + self.v * self.dt * x[2].sin(),
            x[2] + self.w * self.dt,
        )
    }
}

impl Residual2<3, 3, 3> for Unicycle {
    type A = Rn<3>;
    type B = Rn<3>;
    fn name(&self) -> &str {
        "unicycle"
    }
    fn residual(&self, a: &Rn<3>, b: &Rn<3>) -> SVector<f64, 3> {
        b.0 - self.f(&a.0)
    }
    fn jacobians(&self, a: &Rn<3>, _b: &Rn<3>) -> Option<(SMatrix<f64, 3, 3>, SMatrix<f64, 3, 3>)> {
        let th = a.0[2];
        let f = SMatrix::<f64, 3, 3>::new(
            1.0,
            0.0,
            -self.v * self.dt * th.sin(),
            0.0,
            1.0,
            self.v * self.dt * th.cos(),
            0.0,
            0.0,
            1.0,
        );
        Some((-f, SMatrix::identity()))
    }
}

/// Range and bearing to a known landmark from an `Rn<3>` (x, y, θ) state; bearing wrapped.
#[derive(Debug, Clone)]
pub struct RangeBearing {
    pub landmark: Vector2<f64>,
    pub z: Vector2<f64>,
}

impl Residual1<3, 2> for RangeBearing {
    type A = Rn<3>;
    fn name(&self) -> &str {
        "range_bearing"
    }
    fn residual(&self, x: &Rn<3>) -> SVector<f64, 2> {
        let d = self.landmark - x.0.xy();
        Vector2::new(
            d.norm() - self.z[0],
            wrap(d.y.atan2(d.x) - x.0[2] - self.z[1]),
        )
    }
    fn jacobian(&self, x: &Rn<3>) -> Option<SMatrix<f64, 2, 3>> {
        let d = self.landmark - x.0.xy();
        let q = d.norm_squared();
        let r = q.sqrt();
        Some(SMatrix::<f64, 2, 3>::new(
            -d.x / r,
            -d.y / r,
            0.0,
            d.y / q,
            -d.x / q,
            -1.0,
        ))
    }
}

/// `[[c, −s], [s, c]]`.
pub fn rot(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// The SE(2) pose as an `(x, y, θ)` vector.
pub fn se2_vec(x: &SE2) -> Vector3<f64> {
    Vector3::new(x.x(), x.y(), x.theta())
}

/// Whether `m` is finite, symmetric and positive definite.
pub fn finite_pd(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
        && (m - m.transpose()).amax() <= 1e-12 * (1.0 + m.amax())
        && m.clone().cholesky().is_some()
}

pub fn se2_log(x: &SE2) -> Vector3<f64> {
    x.log()
}
