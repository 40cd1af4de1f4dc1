//! Coloured DGPS noise as a first-order Gauss-Markov process, and the estimation of its
//! correlation time from a static log.
//!
//! Mirats Tur & Albores Borja (2007), Appendix C, find the DGPS latitude/longitude errors of a
//! static receiver autocorrelated (not white) and model them as coloured noise
//! `e_k = Φ e_{k−1} + w_k`, with `Φ` fitted by ordinary least squares from consecutive errors.
//! Here that is the stationary first-order Gauss-Markov process (EQUATIONS.md, "where B comes
//! from"): `e_k = ρ e_{k−1} + √(1 − ρ²) σ w_k`, `w_k ~ N(0, 1)`, `ρ = e^{−Δt/τ}`, whose
//! autocorrelation is `ρ(lag) = e^{−|lag|/τ}` and variance `σ²` at every step.
//! [`estimate_correlation_time`] reads `τ` off the sample autocorrelation (the lag where it falls
//! below `1/e`, refined by a log-linear fit over the initial decay);
//! [`estimate_correlation_time_ar1`] is the paper's OLS route (`ρ̂` from lag-1 pairs).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// A stationary first-order Gauss-Markov process with standard deviation `sigma` and
/// correlation time `tau`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaussMarkov {
    /// Stationary standard deviation σ.
    pub sigma: f64,
    /// Correlation time τ [s] (> 0).
    pub tau: f64,
}

impl GaussMarkov {
    /// The process with the given σ and τ.
    pub fn new(sigma: f64, tau: f64) -> Self {
        Self { sigma, tau }
    }

    /// Correlation between samples `dt` apart: `ρ = e^{−|Δt|/τ}` (0 for τ ≤ 0, i.e. white).
    pub fn rho(&self, dt: f64) -> f64 {
        if self.tau > 0.0 {
            (-dt.abs() / self.tau).exp()
        } else {
            0.0
        }
    }

    /// Covariance between samples `dt` apart: `σ² ρ(Δt)`.
    pub fn covariance(&self, dt: f64) -> f64 {
        self.sigma * self.sigma * self.rho(dt)
    }

    /// Standard deviation of the driving noise over a step `dt`: `σ √(1 − ρ²)`.
    pub fn step_sigma(&self, dt: f64) -> f64 {
        let r = self.rho(dt);
        self.sigma * (1.0 - r * r).max(0.0).sqrt()
    }

    /// A sampler started from the stationary distribution.
    pub fn sampler<R: Rng + ?Sized>(&self, rng: &mut R) -> GaussMarkovSampler {
        let z: f64 = StandardNormal.sample(rng);
        GaussMarkovSampler {
            process: *self,
            state: self.sigma * z,
        }
    }
}

/// A running sample path of a [`GaussMarkov`] process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkovSampler {
    process: GaussMarkov,
    state: f64,
}

impl GaussMarkovSampler {
    /// The current value.
    pub fn value(&self) -> f64 {
        self.state
    }

    /// Advance by `dt` seconds and return the new value:
    /// `e ← ρ e + σ √(1 − ρ²) w`, exact for any `dt` (not an Euler step).
    pub fn step<R: Rng + ?Sized>(&mut self, dt: f64, rng: &mut R) -> f64 {
        let z: f64 = StandardNormal.sample(rng);
        self.state = self.process.rho(dt) * self.state + self.process.step_sigma(dt) * z;
        self.state
    }

    /// `n` samples `dt` apart, the first being the current value.
    pub fn path<R: Rng + ?Sized>(&mut self, n: usize, dt: f64, rng: &mut R) -> Vec<f64> {
        let mut out = Vec::with_capacity(n);
        if n > 0 {
            out.push(self.state);
        }
        while out.len() < n {
            out.push(self.step(dt, rng));
        }
        out
    }
}

/// Why a correlation time could not be estimated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorrelationTimeError {
    /// Fewer than 8 samples, a non-positive or non-finite `dt`, or a non-finite sample.
    #[error("need at least 8 finite samples and dt > 0 (got {n} samples, dt = {dt})")]
    BadInput {
        /// Number of samples given.
        n: usize,
        /// The sample spacing given.
        dt: f64,
    },
    /// The log is constant: no autocorrelation is defined.
    #[error("the samples have zero variance")]
    ZeroVariance,
    /// The autocorrelation never fell below 1/e within a quarter of the record: the log is too
    /// short for its correlation time.
    #[error("the autocorrelation stays above 1/e up to lag {max_lag}: the log is too short")]
    NoDecay {
        /// The largest lag examined.
        max_lag: usize,
    },
    /// The estimate is longer than a twentieth of the record: the mean removal biases the
    /// sample autocorrelation by about `2τ/T`, so such an estimate cannot be trusted.
    #[error("estimated tau = {tau:.3} s from a {duration:.3} s log: need a log of at least 20 tau")]
    TooShort {
        /// The (untrustworthy) estimate [s].
        tau: f64,
        /// Duration of the log [s].
        duration: f64,
    },
    /// The lag-1 correlation is not in (0, 1): the data are not a first-order process.
    #[error("lag-1 correlation {rho} is not in (0, 1)")]
    NotPositivelyCorrelated {
        /// The estimated lag-1 correlation.
        rho: f64,
    },
}

fn check(samples: &[f64], dt: f64) -> Result<(Vec<f64>, f64), CorrelationTimeError> {
    if samples.len() < 8 || !(dt.is_finite() && dt > 0.0) || samples.iter().any(|x| !x.is_finite())
    {
        return Err(CorrelationTimeError::BadInput {
            n: samples.len(),
            dt,
        });
    }
    let mean = samples.iter().sum::<f64>() / samples.len() as f64;
    let centred: Vec<f64> = samples.iter().map(|x| x - mean).collect();
    let c0 = centred.iter().map(|x| x * x).sum::<f64>();
    if c0 <= 0.0 {
        return Err(CorrelationTimeError::ZeroVariance);
    }
    Ok((centred, c0))
}

/// The sample autocorrelation `r(k) = Σ x_i x_{i+k} / Σ x_i²` of the mean-removed samples for
/// lags `0..=max_lag` (the biased estimator, which is positive semi-definite).
pub fn autocorrelation(samples: &[f64], max_lag: usize) -> Vec<f64> {
    let n = samples.len();
    if n == 0 {
        return Vec::new();
    }
    let mean = samples.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = samples.iter().map(|v| v - mean).collect();
    let c0 = x.iter().map(|v| v * v).sum::<f64>();
    (0..=max_lag.min(n - 1))
        .map(|k| {
            if c0 > 0.0 {
                x[..n - k]
                    .iter()
                    .zip(&x[k..])
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    / c0
            } else {
                0.0
            }
        })
        .collect()
}

/// Correlation time τ [s] of a static log sampled every `dt` seconds, from its autocorrelation.
///
/// 1. The sample ACF `r(k)` of the mean-removed samples, lag by lag, until it first drops below
///    `1/e` at lag `k*` (searched up to a quarter of the record).
/// 2. The log-linear fit through the origin of `ln r(k) = −k Δt / τ` over the initial decay
///    `k = 1..=k*`: `τ = −Σ (k Δt)² / Σ (k Δt) ln r(k)`.
///
/// For a first-order Gauss-Markov process `r(k) = e^{−k Δt/τ}`, so both the crossing and the fit
/// give τ; the fit uses every lag of the decay instead of one noisy crossing. Estimates longer
/// than a twentieth of the record are refused ([`CorrelationTimeError::TooShort`]).
pub fn estimate_correlation_time(samples: &[f64], dt: f64) -> Result<f64, CorrelationTimeError> {
    let (x, c0) = check(samples, dt)?;
    let n = x.len();
    let max_lag = n / 4;
    let threshold = (-1.0_f64).exp();
    let mut num = 0.0;
    let mut den = 0.0;
    for k in 1..=max_lag {
        let r = x[..n - k]
            .iter()
            .zip(&x[k..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / c0;
        if r <= 0.0 {
            // Fell past zero before 1/e was seen on a sampled lag (τ < Δt): use what we have.
            return if den < 0.0 {
                long_enough(-num / den, n, dt)
            } else {
                Err(CorrelationTimeError::NotPositivelyCorrelated { rho: r })
            };
        }
        let t = k as f64 * dt;
        num += t * t;
        den += t * r.ln();
        if r < threshold {
            return long_enough(-num / den, n, dt);
        }
    }
    Err(CorrelationTimeError::NoDecay { max_lag })
}

fn long_enough(tau: f64, n: usize, dt: f64) -> Result<f64, CorrelationTimeError> {
    let duration = n as f64 * dt;
    if duration < 20.0 * tau {
        Err(CorrelationTimeError::TooShort { tau, duration })
    } else {
        Ok(tau)
    }
}

/// Correlation time τ [s] by the paper's OLS route (Mirats Tur & Albores Borja, Appendix C):
/// `ρ̂ = Σ x_k x_{k−1} / Σ x_{k−1}²` over consecutive mean-removed samples, `τ = −Δt / ln ρ̂`.
pub fn estimate_correlation_time_ar1(
    samples: &[f64],
    dt: f64,
) -> Result<f64, CorrelationTimeError> {
    let (x, _) = check(samples, dt)?;
    let num: f64 = x.windows(2).map(|w| w[0] * w[1]).sum();
    let den: f64 = x[..x.len() - 1].iter().map(|v| v * v).sum();
    let rho = if den > 0.0 { num / den } else { 0.0 };
    if !(rho > 0.0 && rho < 1.0) {
        return Err(CorrelationTimeError::NotPositivelyCorrelated { rho });
    }
    long_enough(-dt / rho.ln(), x.len(), dt)
}
