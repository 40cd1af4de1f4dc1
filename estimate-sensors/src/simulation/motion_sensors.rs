//! The simulated motion sensors of a planar truth: a strapdown IMU ([`ImuSim`], through the IMU
//! simulator of [`crate::imu`]: [`ideal_imu`] and [`ImuNoiseSampler`]), a heading / compass
//! ([`HeadingSim`], through [`HeadingConfig::sample`]) and Ackermann speed + steering readings
//! ([`AckermannSim`], through [`Ackermann::sample_increment`]). Each draws from its own
//! [`SimRng`] stream.

use estimate_manifold::SO3;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::dataset::{SimPayload, SimRecord};
use super::truth::PlanarTruth;
use super::{SimRng, SimulationError, non_negative, positive};
use crate::heading::{HeadingConfig, HeadingConvention, HeadingState};
use crate::imu::{
    ImuNoise, ImuNoiseSampler, NavParts, NavState, STANDARD_GRAVITY, gravity_enu, ideal_imu,
};
use crate::odometry::ackermann::{Ackermann, AckermannReading};

fn standard_gravity() -> f64 {
    STANDARD_GRAVITY
}

/// A strapdown IMU at the body origin (body x forward, z up; the planar truth is level, at
/// height 0): gyro and accelerometer samples with white noise, bias random walks and initial
/// biases.
///
/// The motion it measures is that of [`ideal_imu`]: over each sample interval `Δt` a constant
/// body rate `ω_k = (0, 0, (θ_{k+1} − θ_k)/Δt)` (the truth's heading exactly at every sample)
/// and a constant ENU acceleration `a_k = (v_{k+1} − v_k)/Δt`, with the velocities `v_k` the
/// central differences of the truth positions (one-sided at the ends). Summed over the
/// intervals the central differences telescope: the IMU's path at sample `n` is
/// `p_n + ¼ (p_{n+1} − 2 p_n + p_{n−1})` (`≈ ¼ a Δt²`; exact at both ends) instead of drifting;
/// at rest the velocity is exactly zero. Sample `k` is stamped at the start of its
/// interval (the `imu` sensor's zero-order hold), so the last truth pose has no sample.
/// [`ImuNoiseSampler`] then adds the noise of `noise` and the bias random walks, drawing from
/// this sensor's stream. [`ImuSim::start_state`] is the true first navigation state (for an
/// `imu` sensor's `initial`).
///
/// ```toml
/// [scenario.imu]
/// channel = "imu"
/// rate_hz = 50.0            # must divide the truth rate
/// noise = { gyro = 1e-3, accel = 1e-2, gyro_bias_walk = 1e-5, accel_bias_walk = 1e-4 }
/// gyro_bias = [0.0, 0.0, 2e-3]      # rad/s, at t = 0
/// accel_bias = [0.02, -0.01, 0.0]   # m/s², at t = 0
/// gravity = 9.80665
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSim {
    /// Channel of the [`ImuSample`](crate::imu::ImuSample)s.
    pub channel: String,
    /// Sample rate [Hz]; must divide the truth rate.
    pub rate_hz: f64,
    /// White-noise densities and bias random walks.
    pub noise: ImuNoise,
    /// Gyro bias at `t = 0` [rad/s].
    #[serde(default)]
    pub gyro_bias: [f64; 3],
    /// Accelerometer bias at `t = 0` [m/s²].
    #[serde(default)]
    pub accel_bias: [f64; 3],
    /// Gravity magnitude [m/s²], ENU `(0, 0, −g)` (default 9.80665).
    #[serde(default = "standard_gravity")]
    pub gravity: f64,
}

/// Per sample interval: body rate [rad/s] and ENU acceleration [m/s²].
type Motion = Vec<(Vector3<f64>, Vector3<f64>)>;

impl ImuSim {
    /// The per-interval motion `(ω_k, a_k)` along `truth` decimated by `step`, and the first
    /// state's velocity (see the type docs).
    fn motion(truth: &PlanarTruth, step: usize) -> (Motion, Vector3<f64>) {
        let dt = step as f64 / truth.rate_hz;
        let poses: Vec<_> = truth.poses.iter().step_by(step).collect();
        let n = poses.len();
        let p = |j: usize| Vector3::new(poses[j].x, poses[j].y, 0.0);
        let v: Vec<Vector3<f64>> = (0..n)
            .map(|j| match j {
                _ if n < 2 => Vector3::zeros(),
                0 => (p(1) - p(0)) / dt,
                _ if j + 1 == n => (p(j) - p(j - 1)) / dt,
                _ => (p(j + 1) - p(j - 1)) / (2.0 * dt),
            })
            .collect();
        let motion = (0..n.saturating_sub(1))
            .map(|j| {
                let w = Vector3::new(0.0, 0.0, (poses[j + 1].z - poses[j].z) / dt);
                (w, (v[j + 1] - v[j]) / dt)
            })
            .collect();
        (motion, v.first().copied().unwrap_or_else(Vector3::zeros))
    }

    /// The true navigation state at `t = 0` (attitude, the velocity of the type docs, position
    /// and the initial biases).
    ///
    /// # Errors
    /// [`SimulationError`] for a rate that does not divide the truth's.
    pub fn start_state(&self, truth: &PlanarTruth) -> Result<NavState, SimulationError> {
        let step = truth.decimation("rate_hz", self.rate_hz)?;
        let (_, v0) = Self::motion(truth, step);
        let p0 = truth.poses.first().copied().unwrap_or_default();
        Ok(NavState::from_parts(
            SO3::from_rpy(0.0, 0.0, p0.z),
            v0,
            Vector3::new(p0.x, p0.y, 0.0),
            Vector3::from(self.gyro_bias),
            Vector3::from(self.accel_bias),
        ))
    }

    /// The samples along `truth`.
    ///
    /// # Errors
    /// [`SimulationError`] for an invalid rate, noise, bias or gravity.
    pub fn sample(
        &self,
        truth: &PlanarTruth,
        rng: &mut SimRng,
    ) -> Result<Vec<SimRecord>, SimulationError> {
        let step = truth.decimation("rate_hz", self.rate_hz)?;
        if let Some(field) = self.noise.invalid_field() {
            return Err(SimulationError::new(
                format!("noise.{field}"),
                "a finite positive noise density",
            ));
        }
        for (field, b) in [
            ("gyro_bias", self.gyro_bias),
            ("accel_bias", self.accel_bias),
        ] {
            if b.iter().any(|v| !v.is_finite()) {
                return Err(SimulationError::new(field, "three finite numbers"));
            }
        }
        let gravity = positive("gravity", self.gravity)?;
        let dt = step as f64 / truth.rate_hz;
        let (motion, _) = Self::motion(truth, step);
        let start = self.start_state(truth)?;
        let (_, ideal) = ideal_imu(&start, &motion, dt, &gravity_enu(gravity));
        let noisy = ImuNoiseSampler::with_rng(self.noise, &mut *rng).corrupt(&ideal, dt);
        Ok(noisy
            .samples
            .into_iter()
            .enumerate()
            .map(|(j, s)| SimRecord {
                stamp: truth.stamp(j * step),
                channel: self.channel.clone(),
                payload: SimPayload::Imu(s),
            })
            .collect())
    }
}

/// A heading sensor (an ENU yaw, or a compass heading clockwise from magnetic north with
/// declination `declination_deg`), sampled by the `heading` sensor's model
/// ([`HeadingConfig::sample`]: the true yaw plus `N(0, σ²)`, in the convention).
///
/// ```toml
/// [scenario.compass]
/// channel = "compass"
/// rate_hz = 5.0
/// sigma = 0.05              # rad
/// convention = "compass"    # or "enu"
/// declination_deg = 5.5     # compass only, east positive
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingSim {
    /// Channel of the [`Heading`](crate::heading::Heading)s.
    pub channel: String,
    /// Rate [Hz]; must divide the truth rate.
    pub rate_hz: f64,
    /// Standard deviation [rad].
    pub sigma: f64,
    /// `"enu"` (default) or `"compass"`.
    #[serde(default)]
    pub convention: HeadingConvention,
    /// Magnetic declination [deg], east positive (compass only).
    #[serde(default)]
    pub declination_deg: f64,
}

impl HeadingSim {
    /// The readings along `truth`.
    ///
    /// # Errors
    /// [`SimulationError`] for an invalid rate, sigma or declination.
    pub fn sample(
        &self,
        truth: &PlanarTruth,
        rng: &mut SimRng,
    ) -> Result<Vec<SimRecord>, SimulationError> {
        let step = truth.decimation("rate_hz", self.rate_hz)?;
        positive("sigma", self.sigma)?;
        if !(self.declination_deg.is_finite() && self.declination_deg.abs() <= 180.0) {
            return Err(SimulationError::new(
                "declination_deg",
                format!(
                    "a declination in [-180, 180] degrees, got {}",
                    self.declination_deg
                ),
            ));
        }
        let model = HeadingConfig {
            id: self.channel.clone(),
            channel: None,
            sigma: self.sigma,
            convention: self.convention,
            declination_deg: self.declination_deg,
            state: HeadingState::Se2,
            attach_within: 0.0,
            offset_state: None,
        };
        Ok((0..truth.poses.len())
            .step_by(step)
            .map(|k| SimRecord {
                stamp: truth.stamp(k),
                channel: self.channel.clone(),
                payload: SimPayload::Heading(model.sample(truth.poses[k].z, 0.0, &mut *rng)),
            })
            .collect())
    }
}

/// Ackermann (bicycle) speed and steering readings of the truth's motion, with the model's
/// noise ([`Ackermann::sample_increment`]: the exact arc through consecutive truth poses, plus
/// `N(0, σ_v²)` and `N(0, σ_δ²)`). A first reading of zero motion (`dt = 0`) at `t = 0`
/// anchors the odometry chain.
///
/// ```toml
/// [scenario.ackermann]
/// channel = "car"
/// rate_hz = 10.0
/// wheelbase = 2.7           # m
/// sigma_speed = 0.05        # m/s
/// sigma_steering = 0.01     # rad
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AckermannSim {
    /// Channel of the [`AckermannReading`]s.
    pub channel: String,
    /// Rate [Hz]; must divide the truth rate.
    pub rate_hz: f64,
    /// Wheelbase L [m].
    pub wheelbase: f64,
    /// Speed standard deviation [m/s].
    pub sigma_speed: f64,
    /// Steering standard deviation [rad].
    pub sigma_steering: f64,
}

impl AckermannSim {
    /// The readings along `truth`.
    ///
    /// # Errors
    /// [`SimulationError`] for an invalid rate, wheelbase or noise.
    pub fn sample(
        &self,
        truth: &PlanarTruth,
        rng: &mut SimRng,
    ) -> Result<Vec<SimRecord>, SimulationError> {
        let step = truth.decimation("rate_hz", self.rate_hz)?;
        positive("wheelbase", self.wheelbase)?;
        non_negative("sigma_speed", self.sigma_speed)?;
        non_negative("sigma_steering", self.sigma_steering)?;
        let model = Ackermann::new(self.wheelbase, self.sigma_speed, self.sigma_steering)
            .map_err(|e| SimulationError::new("", e.to_string()))?;
        let dt = step as f64 / truth.rate_hz;
        let record = |stamp: f64, r: AckermannReading| SimRecord {
            stamp,
            channel: self.channel.clone(),
            payload: SimPayload::Ackermann(r),
        };
        let mut out = vec![record(
            truth.stamp(0),
            AckermannReading {
                speed: 0.0,
                steering: 0.0,
                dt: 0.0,
            },
        )];
        let mut k = 0;
        while k + step < truth.poses.len() {
            let r = model
                .sample_increment(&truth.poses[k], &truth.poses[k + step], dt, &mut *rng)
                .map_err(|e| SimulationError::new("rate_hz", e.to_string()))?;
            k += step;
            out.push(record(truth.stamp(k), r));
        }
        Ok(out)
    }
}

/// The optional motion sensors of a scenario (each `None` when not configured).
#[derive(Debug, Clone, Copy)]
pub(crate) struct OptionalMotionSensors<'a> {
    /// `imu`.
    pub imu: Option<&'a ImuSim>,
    /// `heading`.
    pub heading: Option<&'a HeadingSim>,
    /// `ackermann`.
    pub ackermann: Option<&'a AckermannSim>,
}

impl OptionalMotionSensors<'_> {
    /// The records of the configured ones along `truth`: the IMU on sensor stream `first`, the
    /// heading on `first + 1`, Ackermann on `first + 2` (fixed whether or not the others are
    /// configured, so enabling one changes no other sensor's noise); errors name
    /// `imu.`/`heading.`/`ackermann.` fields.
    pub fn sample(
        &self,
        truth: &PlanarTruth,
        seed: u64,
        first: usize,
    ) -> Result<Vec<Vec<SimRecord>>, SimulationError> {
        let mut out = Vec::new();
        if let Some(s) = self.imu {
            out.push(
                s.sample(truth, &mut super::rng::for_sensor(seed, first))
                    .map_err(|e| e.within("imu"))?,
            );
        }
        if let Some(s) = self.heading {
            out.push(
                s.sample(truth, &mut super::rng::for_sensor(seed, first + 1))
                    .map_err(|e| e.within("heading"))?,
            );
        }
        if let Some(s) = self.ackermann {
            out.push(
                s.sample(truth, &mut super::rng::for_sensor(seed, first + 2))
                    .map_err(|e| e.within("ackermann"))?,
            );
        }
        Ok(out)
    }
}
