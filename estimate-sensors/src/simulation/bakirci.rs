//! Seed 003 (Bakirci et al.): a differential-drive robot on a straight 300 m route, commanded at
//! 6 m/s, stopping 10 s at 1, 2, 3 or 5 stop-and-go points; GNSS (a NEO-8M, "2 to 2.5 m") at
//! 5 Hz and wheel encoders at 10 Hz.
//!
//! The speed follows the first-order motor model of eqs. 16-17 ([`FirstOrderMotor`]): after a
//! go command from rest `v(t) = G u (1 − e^{−t/τ↑})` (eq. 17), after a stop command
//! `v(t) = v₀ e^{−t/τ↓}` (eq. 16, the free response), with the time constants of Table 1 at
//! 6 m/s (tests 19-20: τ = 0.423/0.431 s towards the command, 0.387/0.384 s towards 0; the
//! means are used for both wheels). The free response never reaches zero: the robot halts when
//! its speed falls below `halt_speed` (static friction), and the stop command of each leg is
//! timed (by bisection) so that it halts exactly at the stop point. Positions are the exact
//! integrals of those speeds; the heading is constant (east).
//!
//! Chosen (not in the paper): the stop points, equally spaced (`300 k / (n + 1)`) unless given;
//! the gain G = 1 (velocity mode, whose measured gains of 1.04-1.06 are the controller's
//! open-loop response: the robot "oscillates around the commanded speed"); `halt_speed` =
//! 1 cm/s; the wheel separation (0.45 m); the encoder noise; the GNSS noise, white with
//! σ = 2.25 m per horizontal axis (the middle of the manufacturer's 2-2.5 m); the datum.

use serde::{Deserialize, Serialize};

use super::motion_sensors::{AckermannSim, HeadingSim, ImuSim, OptionalMotionSensors};
use super::sensors::{EncoderSim, GnssSim};
use super::truth::PlanarTruth;
use super::{ScenarioConfig, SimulatedDataset, SimulationError, non_negative, positive, rng};
use crate::gnss::plugin::{DatumConfig, GnssNoiseConfig, GnssNoiseKind};
use crate::motor::FirstOrderMotor;
use crate::odometry::diff_drive::DiffDrive;
use crate::odometry::{Pose2, WheelNoise};

/// The motor's first-order response (eqs. 16-17, Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorSim {
    /// Static gain G.
    pub gain: f64,
    /// Time constant towards a non-zero command [s].
    pub tau_rise: f64,
    /// Time constant towards zero (the free response) [s].
    pub tau_fall: f64,
}

impl Default for MotorSim {
    fn default() -> Self {
        Self {
            gain: 1.0,
            tau_rise: 0.427,
            tau_fall: 0.3855,
        }
    }
}

/// The `bakirci_stop_and_go` scenario (see the [module docs](self)).
///
/// ```toml
/// [scenario]
/// type = "bakirci_stop_and_go"
/// stops = 5
/// stop_duration = 10.0
/// route_length = 300.0
/// speed = 6.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopAndGoScenario {
    /// Route length [m].
    #[serde(default = "d_length")]
    pub route_length: f64,
    /// Commanded speed u [m/s].
    #[serde(default = "d_speed")]
    pub speed: f64,
    /// Number of stop-and-go points, equally spaced (ignored when `stop_positions` is given).
    #[serde(default = "d_stops")]
    pub stops: usize,
    /// Explicit stop positions along the route [m], increasing, inside (0, route_length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_positions: Option<Vec<f64>>,
    /// Standing time at each stop [s].
    #[serde(default = "d_stop_duration")]
    pub stop_duration: f64,
    /// The motor model.
    #[serde(default)]
    pub motor: MotorSim,
    /// Speed below which the robot halts [m/s].
    #[serde(default = "d_halt")]
    pub halt_speed: f64,
    /// Truth rate [Hz].
    #[serde(default = "d_rate")]
    pub rate_hz: f64,
    /// Wheel separation d [m].
    #[serde(default = "d_wheel_base")]
    pub wheel_base: f64,
    /// The wheel encoders.
    #[serde(default = "d_encoders")]
    pub encoders: EncoderSim,
    /// The GNSS receiver.
    #[serde(default = "d_gnss")]
    pub gnss: GnssSim,
    /// An IMU (off by default; see [`ImuSim`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imu: Option<ImuSim>,
    /// A heading / compass (off by default; see [`HeadingSim`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<HeadingSim>,
    /// Ackermann speed + steering readings (off by default; see [`AckermannSim`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ackermann: Option<AckermannSim>,
}

fn d_length() -> f64 {
    300.0
}
fn d_speed() -> f64 {
    6.0
}
fn d_stops() -> usize {
    1
}
fn d_stop_duration() -> f64 {
    10.0
}
fn d_halt() -> f64 {
    0.01
}
fn d_rate() -> f64 {
    10.0
}
fn d_wheel_base() -> f64 {
    0.45
}
fn d_encoders() -> EncoderSim {
    EncoderSim {
        channel: "wheels".into(),
        rate_hz: 10.0,
        noise: WheelNoise {
            per_metre: 1e-5,
            floor: 1e-4,
        },
        scale_right: 1.0,
        scale_left: 1.0,
        pose_channel: None,
    }
}
fn d_gnss() -> GnssSim {
    GnssSim {
        channel: "gnss".into(),
        rate_hz: 5.0,
        noise: GnssNoiseConfig {
            kind: GnssNoiseKind::White,
            sigma: 2.25,
            tau: None,
            sigma_up: None,
        },
        outages: Vec::new(),
        datum: DatumConfig {
            lat: 39.9,
            lon: 41.25,
            alt: 1850.0,
        },
    }
}

impl Default for StopAndGoScenario {
    fn default() -> Self {
        Self {
            route_length: d_length(),
            speed: d_speed(),
            stops: d_stops(),
            stop_positions: None,
            stop_duration: d_stop_duration(),
            motor: MotorSim::default(),
            halt_speed: d_halt(),
            rate_hz: d_rate(),
            wheel_base: d_wheel_base(),
            encoders: d_encoders(),
            gnss: d_gnss(),
            imu: None,
            heading: None,
            ackermann: None,
        }
    }
}

/// One phase of the speed profile, from `t0` (inclusive) for `duration` seconds, starting at
/// position `x0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    /// Start [s].
    pub t0: f64,
    /// Duration [s].
    pub duration: f64,
    /// Position at the start [m].
    pub x0: f64,
    /// What the robot does.
    pub kind: PhaseKind,
}

/// What the robot does in a [`Phase`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PhaseKind {
    /// From rest towards the command (eq. 17).
    Go,
    /// Free decay from the speed `v0` (eq. 16), until the halt speed.
    Brake {
        /// Speed at the stop command [m/s].
        v0: f64,
    },
    /// At rest.
    Rest,
}

impl StopAndGoScenario {
    fn motor(&self, tau: f64) -> FirstOrderMotor {
        FirstOrderMotor {
            gain: self.motor.gain,
            tau,
        }
    }

    /// The stop points [m].
    ///
    /// # Errors
    /// [`SimulationError`] for positions outside the route or not increasing.
    pub fn stop_points(&self) -> Result<Vec<f64>, SimulationError> {
        let l = positive("route_length", self.route_length)?;
        let points = match &self.stop_positions {
            Some(p) => p.clone(),
            None => (1..=self.stops)
                .map(|k| l * k as f64 / (self.stops + 1) as f64)
                .collect(),
        };
        let mut prev = 0.0;
        for (i, &p) in points.iter().enumerate() {
            if !(p.is_finite() && p > prev && p < l) {
                return Err(SimulationError::new(
                    format!("stop_positions[{i}]"),
                    format!("increasing positions inside (0, {l}) m, got {p}"),
                ));
            }
            prev = p;
        }
        Ok(points)
    }

    /// Position [m] after `t` seconds of a go phase from rest: `G u (t − τ↑ (1 − e^{−t/τ↑}))`,
    /// the integral of eq. 17.
    fn go_distance(&self, t: f64) -> f64 {
        let tau = self.motor.tau_rise;
        self.motor.gain * self.speed * (t - tau * (1.0 - (-t / tau).exp()))
    }

    /// Position [m] after `t` seconds of braking from `v0`: `v₀ τ↓ (1 − e^{−t/τ↓})`.
    fn brake_distance(&self, v0: f64, t: f64) -> f64 {
        let tau = self.motor.tau_fall;
        v0 * tau * (1.0 - (-t / tau).exp())
    }

    /// Braking time from `v0` to the halt speed [s].
    fn brake_time(&self, v0: f64) -> f64 {
        if v0 > self.halt_speed {
            self.motor.tau_fall * (v0 / self.halt_speed).ln()
        } else {
            0.0
        }
    }

    /// The speed profile: for each leg a go phase, a brake phase timed to halt at the leg's end,
    /// and (between legs) a rest of `stop_duration`.
    ///
    /// # Errors
    /// [`SimulationError`] for invalid parameters.
    pub fn phases(&self) -> Result<Vec<Phase>, SimulationError> {
        positive("speed", self.speed)?;
        positive("motor.gain", self.motor.gain)?;
        positive("motor.tau_rise", self.motor.tau_rise)?;
        positive("motor.tau_fall", self.motor.tau_fall)?;
        positive("halt_speed", self.halt_speed)?;
        non_negative("stop_duration", self.stop_duration)?;
        if self.halt_speed >= self.motor.gain * self.speed {
            return Err(SimulationError::new(
                "halt_speed",
                "a speed below the cruise speed gain × speed",
            ));
        }
        let mut ends = self.stop_points()?;
        ends.push(self.route_length);
        let rise = self.motor(self.motor.tau_rise);
        let (mut t, mut x) = (0.0, 0.0);
        let mut phases = Vec::new();
        for (i, &end) in ends.iter().enumerate() {
            let d = end - x;
            // Stop-command time: go distance + braking distance = leg length (monotone in t).
            let reach = |t_off: f64| {
                let v = rise.step_response(self.speed, t_off);
                self.go_distance(t_off) + self.brake_distance(v, self.brake_time(v))
            };
            let (mut lo, mut hi) = (
                0.0,
                d / (self.motor.gain * self.speed)
                    + 10.0 * (self.motor.tau_rise + self.motor.tau_fall),
            );
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if reach(mid) < d {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let t_off = 0.5 * (lo + hi);
            let v0 = rise.step_response(self.speed, t_off);
            phases.push(Phase {
                t0: t,
                duration: t_off,
                x0: x,
                kind: PhaseKind::Go,
            });
            let x_brake = x + self.go_distance(t_off);
            t += t_off;
            let t_brake = self.brake_time(v0);
            phases.push(Phase {
                t0: t,
                duration: t_brake,
                x0: x_brake,
                kind: PhaseKind::Brake { v0 },
            });
            t += t_brake;
            x = end;
            if i + 1 < ends.len() {
                phases.push(Phase {
                    t0: t,
                    duration: self.stop_duration,
                    x0: x,
                    kind: PhaseKind::Rest,
                });
                t += self.stop_duration;
            }
        }
        Ok(phases)
    }

    /// Position and speed at `t` in `phases` (at rest at the end after the last phase).
    pub fn state_at(&self, phases: &[Phase], t: f64) -> (f64, f64) {
        let Some(p) = phases
            .iter()
            .rev()
            .find(|p| t >= p.t0)
            .or_else(|| phases.first())
        else {
            return (0.0, 0.0);
        };
        let dt = (t - p.t0).clamp(0.0, p.duration);
        match p.kind {
            PhaseKind::Go => (
                p.x0 + self.go_distance(dt),
                self.motor(self.motor.tau_rise)
                    .step_response(self.speed, dt),
            ),
            PhaseKind::Brake { v0 } if t - p.t0 < p.duration => (
                p.x0 + self.brake_distance(v0, dt),
                self.motor(self.motor.tau_fall).free_response(v0, dt),
            ),
            PhaseKind::Brake { v0 } => (p.x0 + self.brake_distance(v0, dt), 0.0),
            PhaseKind::Rest => (p.x0, 0.0),
        }
    }

    /// The ground truth: the profile sampled at `rate_hz` from 0 to the final halt (east, on
    /// the x axis).
    ///
    /// # Errors
    /// [`SimulationError`] for invalid parameters.
    pub fn truth(&self) -> Result<PlanarTruth, SimulationError> {
        let rate = positive("rate_hz", self.rate_hz)?;
        let phases = self.phases()?;
        let end = phases.last().map_or(0.0, |p| p.t0 + p.duration);
        let n = (end * rate).ceil() as usize + 1;
        let poses = (0..n)
            .map(|k| Pose2::new(self.state_at(&phases, k as f64 / rate).0, 0.0, 0.0))
            .collect();
        Ok(PlanarTruth {
            rate_hz: rate,
            poses,
        })
    }
}

#[typetag::serde(name = "bakirci_stop_and_go")]
impl ScenarioConfig for StopAndGoScenario {
    fn generate(&self, seed: u64) -> Result<SimulatedDataset, SimulationError> {
        let truth = self.truth()?;
        let model = DiffDrive::new(self.wheel_base)
            .map_err(|e| SimulationError::new("wheel_base", e.to_string()))?
            .with_noise(self.encoders.noise);
        let wheels = self
            .encoders
            .sample(&model, &truth, &mut rng::for_sensor(seed, 0))
            .map_err(|e| e.within("encoders"))?;
        let fixes = self
            .gnss
            .sample(&truth, &mut rng::for_sensor(seed, 1))
            .map_err(|e| e.within("gnss"))?;
        let mut sensors = vec![wheels, fixes];
        let optional = OptionalMotionSensors {
            imu: self.imu.as_ref(),
            heading: self.heading.as_ref(),
            ackermann: self.ackermann.as_ref(),
        };
        sensors.extend(optional.sample(&truth, seed, 2)?);
        Ok(SimulatedDataset::merge(
            "bakirci_stop_and_go",
            seed,
            truth.to_trajectory()?,
            sensors,
            Some(self.gnss.origin()),
        ))
    }

    fn clone_box(&self) -> Box<dyn ScenarioConfig> {
        Box::new(self.clone())
    }
}
