//! INS dead reckoning as a simulator-side error model (Balakirsky et al., eqs. 1-4).
//!
//! From consecutive ground-truth poses the simulator computes the angular rates
//! (eq. 1, `ω = (a_{k+1} − a_k)/Δt`, with the angle difference wrapped to (−π, π], which the
//! paper leaves implicit), integrates them into the estimated attitude with a multiplicative
//! Gaussian noise `G(μ, σ)` per axis (eq. 2), scales the true distance travelled by another
//! `G(μ, σ)` (eq. 3) and advances the estimated position along the *estimated* heading and pitch
//! (eq. 4).
//!
//! Conventions and corrections: attitude is `(roll, pitch, yaw)` = the paper's `(θ, ψ, φ)`;
//! yaw is counter-clockwise from the x (east) axis and pitch is the elevation angle (positive
//! nose up), so eq. 4 reads `Δp = D (cos φ cos ψ, sin φ cos ψ, sin ψ)`. The extracted eq. 4
//! prints `sin φ̂` (the yaw) for the vertical component, which cannot be right (a vehicle
//! driving north would climb); the pitch is used. The paper calls σ a variance; here `sigma` is
//! the standard deviation of `G`.
//!
//! [`InsErrorModel::step_moments`] gives the exact mean and covariance of one simulated step
//! given the previous estimate: the angle noise is Gaussian, so every moment of the direction
//! cosines follows from `E[e^{ikX}] = e^{ikm − k²v/2}`, and Stein's lemma gives the
//! position-attitude cross terms.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::odometry::{OdometryError, check_noise, check_positive, std_normal, wrap_angle};

/// A multiplicative Gaussian factor `G(μ, σ)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MultiplicativeNoise {
    /// Mean μ (1 for an unbiased sensor; 1.01 for a 1 % scale-factor error).
    pub mean: f64,
    /// Standard deviation σ.
    pub sigma: f64,
}

impl MultiplicativeNoise {
    /// Draws one factor.
    pub fn sample<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        self.mean + self.sigma * std_normal(rng)
    }
}

/// A 3-D pose as position and `(roll, pitch, yaw)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct InsPose {
    /// Position (m), ENU.
    pub position: Vector3<f64>,
    /// `(roll, pitch, yaw)` (rad).
    pub attitude: Vector3<f64>,
}

impl InsPose {
    /// The pose as the 6-vector `(x, y, z, roll, pitch, yaw)`.
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.position.x,
            self.position.y,
            self.position.z,
            self.attitude.x,
            self.attitude.y,
            self.attitude.z,
        )
    }
}

/// The INS error model of eqs. 1-4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InsErrorModel {
    /// Noise on the angular rates (eq. 2), one independent draw per axis and step.
    pub rate_noise: MultiplicativeNoise,
    /// Noise on the distance travelled (eq. 3).
    pub distance_noise: MultiplicativeNoise,
}

/// Moments of a Gaussian angle `X ~ N(m, v)`.
struct AngleMoments {
    c: f64,
    s: f64,
    cc: f64,
    ss: f64,
    sc: f64,
    v: f64,
}

impl AngleMoments {
    fn new(m: f64, v: f64) -> Self {
        let e1 = (-0.5 * v).exp();
        let e2 = (-2.0 * v).exp();
        let (s2, c2) = (2.0 * m).sin_cos();
        Self {
            c: m.cos() * e1,
            s: m.sin() * e1,
            cc: 0.5 + 0.5 * c2 * e2,
            ss: 0.5 - 0.5 * c2 * e2,
            sc: 0.5 * s2 * e2,
            v,
        }
    }
}

impl InsErrorModel {
    /// Checks the noise parameters.
    pub fn validate(&self) -> Result<(), OdometryError> {
        check_noise("rate_noise.sigma", self.rate_noise.sigma)?;
        check_noise("distance_noise.sigma", self.distance_noise.sigma)?;
        Ok(())
    }

    /// Eq. 1: the angular rates between two ground-truth attitudes.
    pub fn rates(
        truth_prev: &InsPose,
        truth_next: &InsPose,
        dt: f64,
    ) -> Result<Vector3<f64>, OdometryError> {
        check_positive("dt", dt)?;
        Ok((truth_next.attitude - truth_prev.attitude).map(wrap_angle) / dt)
    }

    /// Eqs. 1-4: one simulated step of the INS estimate.
    pub fn step<R: rand::Rng + ?Sized>(
        &self,
        estimate: &InsPose,
        truth_prev: &InsPose,
        truth_next: &InsPose,
        dt: f64,
        rng: &mut R,
    ) -> Result<InsPose, OdometryError> {
        let w = Self::rates(truth_prev, truth_next, dt)?;
        let g = Vector3::from_fn(|_, _| self.rate_noise.sample(rng));
        let attitude = estimate.attitude + w.component_mul(&g) * dt; // eq. 2
        let dist =
            (truth_next.position - truth_prev.position).norm() * self.distance_noise.sample(rng); // eq. 3
        let (pitch, yaw) = (attitude.y, attitude.z);
        let position = estimate.position
            + dist
                * Vector3::new(
                    yaw.cos() * pitch.cos(),
                    yaw.sin() * pitch.cos(),
                    pitch.sin(),
                ); // eq. 4
        Ok(InsPose { position, attitude })
    }

    /// Runs eqs. 1-4 along a whole ground-truth trajectory sampled every `dt` seconds, starting
    /// from the true first pose: the simulated INS output, one pose per truth pose.
    pub fn simulate<R: rand::Rng + ?Sized>(
        &self,
        truth: &[InsPose],
        dt: f64,
        rng: &mut R,
    ) -> Result<Vec<InsPose>, OdometryError> {
        let Some(first) = truth.first() else {
            return Ok(Vec::new());
        };
        let mut out = Vec::with_capacity(truth.len());
        out.push(*first);
        let mut est = *first;
        for w in truth.windows(2) {
            est = self.step(&est, &w[0], &w[1], dt, rng)?;
            out.push(est);
        }
        Ok(out)
    }

    /// Exact mean and covariance (order `x, y, z, roll, pitch, yaw`) of [`Self::step`] from a
    /// known previous estimate.
    pub fn step_moments(
        &self,
        estimate: &InsPose,
        truth_prev: &InsPose,
        truth_next: &InsPose,
        dt: f64,
    ) -> Result<(Vector6<f64>, Matrix6<f64>), OdometryError> {
        let w = Self::rates(truth_prev, truth_next, dt)? * dt;
        let (mu, sg) = (self.rate_noise.mean, self.rate_noise.sigma);
        let att_mean = estimate.attitude + w * mu;
        let att_var = w.map(|x| (x * sg).powi(2));
        let d = (truth_next.position - truth_prev.position).norm();
        let ed = d * self.distance_noise.mean;
        let ed2 = d * d * (self.distance_noise.mean.powi(2) + self.distance_noise.sigma.powi(2));
        let p = AngleMoments::new(att_mean.y, att_var.y);
        let y = AngleMoments::new(att_mean.z, att_var.z);
        let eu = Vector3::new(y.c * p.c, y.s * p.c, p.s);
        let euu = Matrix3::new(
            y.cc * p.cc,
            y.sc * p.cc,
            y.c * p.sc,
            y.sc * p.cc,
            y.ss * p.cc,
            y.s * p.sc,
            y.c * p.sc,
            y.s * p.sc,
            p.ss,
        );
        let mean_p = estimate.position + ed * eu;
        let cov_p = ed2 * euu - (ed * eu) * (ed * eu).transpose();
        // Stein: E[(X − m) cos X] = −v E[sin X], E[(X − m) sin X] = v E[cos X].
        let cross_pitch = ed * Vector3::new(-y.c * p.v * p.s, -y.s * p.v * p.s, p.v * p.c);
        let cross_yaw = ed * Vector3::new(-y.v * y.s * p.c, y.v * y.c * p.c, 0.0);
        let mut cov = Matrix6::zeros();
        cov.fixed_view_mut::<3, 3>(0, 0).copy_from(&cov_p);
        for i in 0..3 {
            cov[(i, 4)] = cross_pitch[i];
            cov[(4, i)] = cross_pitch[i];
            cov[(i, 5)] = cross_yaw[i];
            cov[(5, i)] = cross_yaw[i];
            cov[(3 + i, 3 + i)] = att_var[i];
        }
        let mean = Vector6::new(
            mean_p.x, mean_p.y, mean_p.z, att_mean.x, att_mean.y, att_mean.z,
        );
        Ok((mean, cov))
    }
}
