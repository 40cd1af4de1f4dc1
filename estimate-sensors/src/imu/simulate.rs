//! IMU simulation from a known motion: the ideal samples with the exact true states
//! ([`ideal_imu`]), and white noise plus bias random walks on top ([`ImuNoiseSampler`]).
//!
//! The motion is given per sample interval as a body rate `ω_k` and an ENU acceleration `a_k`,
//! both constant over the interval (the discretisation of [`super::preintegration`]). The truth
//! then has the closed form `R_{k+1} = R_k Exp(ω_k Δt)`, `v_{k+1} = v_k + a_k Δt`,
//! `p_{k+1} = p_k + v_k Δt + ½ a_k Δt²` in the world frame, and the ideal IMU reads
//! `ω̃_k = ω_k + b_g`, `ã_k = R_kᵀ (a_k − g) + b_a`.

use estimate_manifold::LieGroup;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, StandardNormal};

use super::{ImuNoise, ImuSample, NavParts, NavState};

/// The true states at the `n + 1` stamps `k Δt` and the `n` ideal samples of a motion of `n`
/// intervals `(ω_k body [rad/s], a_k ENU [m/s²])`, starting at `start` (whose biases the samples
/// carry), under gravity `g`.
///
/// # Example
/// ```
/// use estimate_sensors::imu::{NavParts, NavState, ideal_imu, gravity_enu};
/// use estimate_manifold::{LieGroup, SO3};
/// use estimate_manifold::nalgebra::Vector3;
/// let start = NavState::from_parts(SO3::identity(), Vector3::zeros(), Vector3::zeros(),
///     Vector3::zeros(), Vector3::zeros());
/// let motion = vec![(Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0)); 100];
/// let (truth, samples) = ideal_imu(&start, &motion, 0.01, &gravity_enu(9.8));
/// assert!((truth[100].position().x - 0.5).abs() < 1e-12); // ½ a t²
/// assert!((samples[0].accel - Vector3::new(1.0, 0.0, 9.8)).norm() < 1e-12);
/// ```
#[must_use]
pub fn ideal_imu(
    start: &NavState,
    motion: &[(Vector3<f64>, Vector3<f64>)],
    dt: f64,
    gravity: &Vector3<f64>,
) -> (Vec<NavState>, Vec<ImuSample>) {
    let mut truth = Vec::with_capacity(motion.len() + 1);
    let mut samples = Vec::with_capacity(motion.len());
    let mut x = *start;
    truth.push(x);
    let (bg, ba) = (start.gyro_bias(), start.accel_bias());
    for (w, a) in motion {
        let r = x.rotation();
        samples.push(ImuSample {
            gyro: w + bg,
            accel: r.matrix().transpose() * (a - gravity) + ba,
        });
        x = NavState::from_parts(
            r.compose(&estimate_manifold::SO3::exp(&(w * dt)))
                .normalized(),
            x.velocity() + a * dt,
            x.position() + x.velocity() * dt + a * (0.5 * dt * dt),
            bg,
            ba,
        );
        truth.push(x);
    }
    (truth, samples)
}

/// Adds IMU noise to ideal samples: white noise of density `σ` (standard deviation `σ/√Δt` per
/// sample) and biases drifting as random walks (`σ_b √Δt` per sample), drawn from `R` (a
/// `SmallRng` seeded by [`new`](ImuNoiseSampler::new), or any RNG by
/// [`with_rng`](ImuNoiseSampler::with_rng), e.g. a simulation's portable ChaCha stream).
#[derive(Debug, Clone)]
pub struct ImuNoiseSampler<R = SmallRng> {
    noise: ImuNoise,
    rng: R,
}

/// Noisy samples and the bias drift that corrupted them.
#[derive(Debug, Clone, PartialEq)]
pub struct NoisySamples {
    /// The corrupted samples.
    pub samples: Vec<ImuSample>,
    /// The bias offsets `(δb_g, δb_a)` from the ideal samples' biases at each of the `n + 1`
    /// stamps (sample `k` carries offset `k`; offset `n` is the end of the last interval).
    pub bias_drift: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl ImuNoiseSampler<SmallRng> {
    /// A sampler with densities `noise` and RNG seed `seed`.
    #[must_use]
    pub fn new(noise: ImuNoise, seed: u64) -> Self {
        Self::with_rng(noise, SmallRng::seed_from_u64(seed))
    }
}

impl<R: rand::Rng> ImuNoiseSampler<R> {
    /// A sampler with densities `noise` drawing from `rng`.
    #[must_use]
    pub fn with_rng(noise: ImuNoise, rng: R) -> Self {
        Self { noise, rng }
    }

    fn gaussian3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::from_fn(|_, _| {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            sigma * z
        })
    }

    /// `ideal` samples held over `dt` with noise and bias drift added.
    pub fn corrupt(&mut self, ideal: &[ImuSample], dt: f64) -> NoisySamples {
        let sd = dt.sqrt();
        let (sg, sa) = (self.noise.gyro / sd, self.noise.accel / sd);
        let (wg, wa) = (
            self.noise.gyro_bias_walk * sd,
            self.noise.accel_bias_walk * sd,
        );
        let mut drift = (Vector3::zeros(), Vector3::zeros());
        let mut bias_drift = Vec::with_capacity(ideal.len() + 1);
        let mut samples = Vec::with_capacity(ideal.len());
        for s in ideal {
            bias_drift.push(drift);
            samples.push(ImuSample {
                gyro: s.gyro + drift.0 + self.gaussian3(sg),
                accel: s.accel + drift.1 + self.gaussian3(sa),
            });
            drift.0 += self.gaussian3(wg);
            drift.1 += self.gaussian3(wa);
        }
        bias_drift.push(drift);
        NoisySamples {
            samples,
            bias_drift,
        }
    }
}
