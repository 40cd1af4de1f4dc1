//! First-order motor model and its identification from a step response (Bakirci et al.,
//! eqs. 16-17).
//!
//! The motor is the first-order system `G/(τ s + 1)`: with no input its output decays as
//! `x(t) = x(0) e^{−t/τ}` (eq. 16), and for a step input `u` at `t = 0` from rest the output
//! (wheel speed) is `x(t) = G u (1 − e^{−t/τ})` (eq. 17). [`identify_step_response`] fits `G` and
//! `τ` by least squares: a log-linear initial guess (`G₀` from the settled tail,
//! `ln(1 − x/(G₀u)) = −t/τ` fitted through the origin) refined by Gauss-Newton on `(G, τ)` with
//! step halving.

use nalgebra::{Matrix2, Vector2};

use crate::odometry::std_normal;

/// Errors of the identification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotorError {
    /// Times and samples differ in length, or there are too few samples.
    #[error(
        "need at least 4 (time, value) samples of equal length, got {times} times and {values} values"
    )]
    Shape {
        /// Number of times.
        times: usize,
        /// Number of values.
        values: usize,
    },
    /// The input step or a sample is zero or not finite.
    #[error("invalid data: {0}")]
    Invalid(String),
    /// The data do not determine `(G, τ)` (no transient, no settling).
    #[error("the step response does not determine G and tau: {0}")]
    Degenerate(String),
}

/// A first-order motor `G/(τ s + 1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrderMotor {
    /// Static gain G.
    pub gain: f64,
    /// Time constant τ (s).
    pub tau: f64,
}

/// The result of [`identify_step_response`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorFit {
    /// The identified motor.
    pub motor: FirstOrderMotor,
    /// The log-linear initial guess.
    pub initial: FirstOrderMotor,
    /// Gauss-Newton iterations used.
    pub iterations: usize,
    /// Root-mean-square residual of the fit.
    pub rms: f64,
}

impl FirstOrderMotor {
    /// Eq. 17: the response at time `t ≥ 0` to a step `u` applied at `t = 0`.
    pub fn step_response(&self, u: f64, t: f64) -> f64 {
        if t <= 0.0 {
            0.0
        } else {
            self.gain * u * (1.0 - (-t / self.tau).exp())
        }
    }

    /// Eq. 16: the free response at time `t ≥ 0` from the initial value `x0`.
    pub fn free_response(&self, x0: f64, t: f64) -> f64 {
        x0 * (-t.max(0.0) / self.tau).exp()
    }

    /// A noisy step response sampled at `times` (additive Gaussian noise of std `sigma`).
    pub fn sample_step_response<R: rand::Rng + ?Sized>(
        &self,
        u: f64,
        times: &[f64],
        sigma: f64,
        rng: &mut R,
    ) -> Vec<f64> {
        times
            .iter()
            .map(|&t| self.step_response(u, t) + sigma * std_normal(rng))
            .collect()
    }
}

fn sse(times: &[f64], x: &[f64], u: f64, g: f64, tau: f64) -> f64 {
    let m = FirstOrderMotor { gain: g, tau };
    times
        .iter()
        .zip(x)
        .map(|(&t, &v)| (v - m.step_response(u, t)).powi(2))
        .sum()
}

/// Identifies `(G, τ)` from a step response `x(tᵢ)` to the step `u` applied at `t = 0`.
pub fn identify_step_response(times: &[f64], x: &[f64], u: f64) -> Result<MotorFit, MotorError> {
    if times.len() != x.len() || times.len() < 4 {
        return Err(MotorError::Shape {
            times: times.len(),
            values: x.len(),
        });
    }
    if !(u.is_finite() && u != 0.0) {
        return Err(MotorError::Invalid(format!("step input u = {u}")));
    }
    if times.iter().chain(x).any(|v| !v.is_finite()) {
        return Err(MotorError::Invalid("a time or sample is not finite".into()));
    }
    // Initial gain from the settled last 10 % of the record.
    let n = times.len();
    let tail = (n / 10).max(1);
    let g0 = x[n - tail..].iter().sum::<f64>() / tail as f64 / u;
    if !(g0.is_finite() && g0 != 0.0) {
        return Err(MotorError::Degenerate(
            "the response does not settle away from zero".into(),
        ));
    }
    // Log-linear fit of ln(1 − x/(G₀u)) = −t/τ over the transient.
    let (mut sty, mut stt) = (0.0, 0.0);
    for (&t, &v) in times.iter().zip(x) {
        let ratio = v / (g0 * u);
        if t > 0.0 && ratio > 0.05 && ratio < 0.9 {
            let yv = (1.0 - ratio).ln();
            sty += t * yv;
            stt += t * t;
        }
    }
    if stt <= 0.0 || sty >= 0.0 || sty.is_nan() {
        return Err(MotorError::Degenerate(
            "no samples in the transient (5 %-90 % of the final value)".into(),
        ));
    }
    let tau0 = -stt / sty;
    let initial = FirstOrderMotor {
        gain: g0,
        tau: tau0,
    };
    // Gauss-Newton on (G, τ) with step halving.
    let (mut g, mut tau) = (g0, tau0);
    let mut cost = sse(times, x, u, g, tau);
    let mut iterations = 0;
    for _ in 0..50 {
        iterations += 1;
        let mut jtj = Matrix2::zeros();
        let mut jtr = Vector2::zeros();
        for (&t, &v) in times.iter().zip(x) {
            if t <= 0.0 {
                continue;
            }
            let e = (-t / tau).exp();
            let r = v - g * u * (1.0 - e);
            // ∂model/∂(G, τ)
            let j = Vector2::new(u * (1.0 - e), -g * u * e * t / (tau * tau));
            jtj += j * j.transpose();
            jtr += j * r;
        }
        let step = jtj.try_inverse().ok_or_else(|| {
            MotorError::Degenerate("singular Gauss-Newton normal equations".into())
        })? * jtr;
        let mut alpha = 1.0;
        let mut improved = false;
        for _ in 0..30 {
            let (gn, tn) = (g + alpha * step.x, tau + alpha * step.y);
            if tn > 0.0 {
                let c = sse(times, x, u, gn, tn);
                if c <= cost {
                    let rel = (cost - c) / cost.max(f64::MIN_POSITIVE);
                    g = gn;
                    tau = tn;
                    cost = c;
                    improved = rel > 1e-14;
                    break;
                }
            }
            alpha *= 0.5;
        }
        if !improved || step.norm() < 1e-12 * (g.abs() + tau) {
            break;
        }
    }
    Ok(MotorFit {
        motor: FirstOrderMotor { gain: g, tau },
        initial,
        iterations,
        rms: (cost / n as f64).sqrt(),
    })
}
