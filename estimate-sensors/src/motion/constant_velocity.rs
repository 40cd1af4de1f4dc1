//! Planar constant-velocity motion model: state = pose `(x, y, θ)` (world frame) and body
//! velocity `(v_x, v_y, ω)`; the body twist is held over a step, so the pose follows the SE(2)
//! exponential `X_k = X · Exp(dt · (v_x, v_y, ω))` (a circular arc), and the velocity changes only
//! through white acceleration noise of power spectral density `q = (q_x, q_y, q_ω)`
//! (m²/s³, m²/s³, rad²/s³) in the body frame.
//!
//! The process noise is the exact discretisation of the *linearised* continuous model,
//! `Q_d = ∫₀^dt Φ(dt − τ) L diag(q) Lᵀ Φ(dt − τ)ᵀ dτ` with `L = [0; I]` and `Φ(h)` the Jacobian
//! of the h-second prediction at the nominal state at τ, evaluated by composite Simpson
//! quadrature. For a straight motion it reduces to the textbook white-acceleration blocks
//! `q [[dt³/3, dt²/2], [dt²/2, dt]]` (tested).

use nalgebra::{Matrix2x3, Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::odometry::ackermann::arc_functions;
use crate::odometry::{OdometryError, check_noise, rot3, std_normal};

/// The state `(x, y, θ, v_x, v_y, ω)`.
pub type CvState = Vector6<f64>;

/// Number of Simpson intervals used for the process noise (even).
const QUADRATURE_INTERVALS: usize = 16;

/// The constant-velocity model with white body-frame acceleration noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstantVelocity {
    /// Acceleration noise PSD `(q_x, q_y, q_ω)` (m²/s³, m²/s³, rad²/s³).
    pub accel_psd: Vector3<f64>,
}

impl ConstantVelocity {
    /// A model with acceleration noise PSD `(q_x, q_y, q_ω)`.
    pub fn new(q_x: f64, q_y: f64, q_omega: f64) -> Result<Self, OdometryError> {
        check_noise("q_x", q_x)?;
        check_noise("q_y", q_y)?;
        check_noise("q_omega", q_omega)?;
        Ok(Self {
            accel_psd: Vector3::new(q_x, q_y, q_omega),
        })
    }

    /// The pose increment `Exp(dt · v)` in the body frame, `(V(φ) ρ, φ)` with `φ = ω dt`.
    fn local_increment(state: &CvState, dt: f64) -> Vector3<f64> {
        let phi = state[5] * dt;
        let (a, _, b, _) = arc_functions(phi);
        let (vx, vy) = (state[3] * dt, state[4] * dt);
        Vector3::new(a * vx - b * vy, b * vx + a * vy, phi)
    }

    /// The state after `dt` seconds without noise.
    pub fn predict(&self, state: &CvState, dt: f64) -> CvState {
        let inc = rot3(state[2]) * Self::local_increment(state, dt);
        let mut next = *state;
        next[0] += inc.x;
        next[1] += inc.y;
        next[2] += inc.z;
        next
    }

    /// ∂predict/∂state.
    pub fn jacobian(&self, state: &CvState, dt: f64) -> Matrix6<f64> {
        let (vx, vy, w) = (state[3], state[4], state[5]);
        let phi = w * dt;
        let (a, da, b, db) = arc_functions(phi);
        let inc = Self::local_increment(state, dt);
        let r = rot3(state[2]);
        let (s, c) = state[2].sin_cos();
        let mut f = Matrix6::identity();
        f[(0, 2)] = -s * inc.x - c * inc.y;
        f[(1, 2)] = c * inc.x - s * inc.y;
        // ∂(local increment)/∂(v_x, v_y, ω)
        let dl = Matrix3::new(
            dt * a,
            -dt * b,
            dt * dt * (da * vx - db * vy),
            dt * b,
            dt * a,
            dt * dt * (db * vx + da * vy),
            0.0,
            0.0,
            dt,
        );
        f.fixed_view_mut::<3, 3>(0, 3).copy_from(&(r * dl));
        f
    }

    /// The process noise `Q_d` over `dt` from `state` (see the module documentation).
    pub fn process_noise(&self, state: &CvState, dt: f64) -> Matrix6<f64> {
        if dt <= 0.0 {
            return Matrix6::zeros();
        }
        let n = QUADRATURE_INTERVALS;
        let h = dt / n as f64;
        let q = Matrix3::from_diagonal(&self.accel_psd);
        let mut acc = Matrix6::zeros();
        for k in 0..=n {
            let tau = k as f64 * h;
            let at_tau = self.predict(state, tau);
            let phi = self.jacobian(&at_tau, dt - tau);
            let l = phi.fixed_view::<6, 3>(0, 3);
            let term = l * q * l.transpose();
            let wgt = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            acc += term * wgt;
        }
        let qd = acc * (h / 3.0);
        0.5 * (qd + qd.transpose())
    }

    /// The predicted state and covariance `F P Fᵀ + Q_d`.
    pub fn predict_with_covariance(
        &self,
        state: &CvState,
        cov: &Matrix6<f64>,
        dt: f64,
    ) -> (CvState, Matrix6<f64>) {
        let f = self.jacobian(state, dt);
        let p = f * cov * f.transpose() + self.process_noise(state, dt);
        (self.predict(state, dt), 0.5 * (p + p.transpose()))
    }

    /// Simulates `dt` seconds of the continuous model with a random acceleration: `substeps`
    /// sub-intervals, each with a velocity increment `N(0, q h)` and the pose advanced with the
    /// mean velocity of the sub-interval (exact for the piecewise-linear velocity).
    pub fn sample<R: rand::Rng + ?Sized>(
        &self,
        state: &CvState,
        dt: f64,
        substeps: usize,
        rng: &mut R,
    ) -> CvState {
        let n = substeps.max(1);
        let h = dt / n as f64;
        let mut x = *state;
        for _ in 0..n {
            let dv = Vector3::from_fn(|i, _| (self.accel_psd[i] * h).sqrt() * std_normal(rng));
            let mut mid = x;
            for i in 0..3 {
                mid[3 + i] += 0.5 * dv[i];
            }
            let moved = self.predict(&mid, h);
            x[0] = moved[0];
            x[1] = moved[1];
            x[2] = moved[2];
            for i in 0..3 {
                x[3 + i] += dv[i];
            }
        }
        x
    }

    /// The body velocity `(v_x, v_y, ω)` that carries pose `prev` to `next` in `dt` (the SE(2)
    /// logarithm of the relative pose divided by `dt`): the velocity part of a state from
    /// ground truth.
    pub fn velocity_between(
        prev: &Vector3<f64>,
        next: &Vector3<f64>,
        dt: f64,
    ) -> Result<Vector3<f64>, OdometryError> {
        crate::odometry::check_positive("dt", dt)?;
        let rel = crate::odometry::relative_pose(prev, next);
        let (a, _, b, _) = arc_functions(rel.z);
        let det = a * a + b * b;
        // V⁻¹ = [[a, b], [-b, a]] / det
        let vinv = Matrix2x3::new(a, b, 0.0, -b, a, 0.0) / det;
        let rho = vinv * rel;
        Ok(Vector3::new(rho.x / dt, rho.y / dt, rel.z / dt))
    }
}
