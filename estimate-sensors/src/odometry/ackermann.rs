//! Ackermann (bicycle) odometry from speed and steering angle, integrated exactly along the arc.
//!
//! Bicycle model about the rear-axle centre with wheelbase `L`: `θ̇ = v tan δ / L`. Over a step
//! of duration `dt` with constant `v` and `δ` the path is a circular arc of length `d = v dt` and
//! curvature `κ = tan δ / L`, so `Δθ = κ d` and, in the previous pose's frame,
//! `Δx = d sin(Δθ)/Δθ`, `Δy = d (1 − cos Δθ)/Δθ` (the straight line in the limit `Δθ → 0`,
//! evaluated by series near zero). This is the SE(2) exponential of the twist `(d, 0, Δθ)`.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use serde::{Deserialize, Serialize};

use super::{
    OdometryError, Pose2, PoseWithCovariance, check_finite, check_noise, check_positive,
    relative_pose, rot3, std_normal,
};

/// One Ackermann reading: speed and steering angle held over `dt`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AckermannReading {
    /// Longitudinal speed of the rear-axle centre (m/s).
    pub speed: f64,
    /// Steering angle δ of the virtual front wheel (rad, positive left).
    pub steering: f64,
    /// Duration of the step (s).
    pub dt: f64,
}

impl AckermannReading {
    /// Checks the reading is finite and `dt ≥ 0`.
    pub fn validate(&self) -> Result<(), OdometryError> {
        check_finite("speed", self.speed)?;
        check_finite("steering", self.steering)?;
        check_noise("dt", self.dt)?;
        if self.steering.abs() >= std::f64::consts::FRAC_PI_2 {
            return Err(OdometryError::NonFiniteReading {
                name: "steering",
                value: self.steering,
            });
        }
        Ok(())
    }
}

/// `sin x / x`, `(1 − cos x)/x` and their derivatives, by series near zero.
pub(crate) fn arc_functions(x: f64) -> (f64, f64, f64, f64) {
    if x.abs() < 1e-3 {
        let x2 = x * x;
        let a = 1.0 - x2 / 6.0 + x2 * x2 / 120.0;
        let da = -x / 3.0 + x * x2 / 30.0;
        let b = x / 2.0 - x * x2 / 24.0 + x * x2 * x2 / 720.0;
        let db = 0.5 - x2 / 8.0 + x2 * x2 / 144.0;
        (a, da, b, db)
    } else {
        let (s, c) = x.sin_cos();
        (
            s / x,
            (x * c - s) / (x * x),
            (1.0 - c) / x,
            (x * s - (1.0 - c)) / (x * x),
        )
    }
}

/// An Ackermann / bicycle odometry model with Gaussian noise on speed and steering.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ackermann {
    /// Wheelbase L (m).
    pub wheelbase: f64,
    /// Standard deviation of the speed reading (m/s).
    pub sigma_speed: f64,
    /// Standard deviation of the steering reading (rad).
    pub sigma_steering: f64,
    /// Standard deviation added to each tangent component of the between factor's noise
    /// (see [`super::between_factor`]).
    #[serde(default = "super::default_factor_floor")]
    pub factor_floor: f64,
}

impl Ackermann {
    /// A model with wheelbase `L` (m) and noise standard deviations.
    pub fn new(
        wheelbase: f64,
        sigma_speed: f64,
        sigma_steering: f64,
    ) -> Result<Self, OdometryError> {
        let m = Self {
            wheelbase,
            sigma_speed,
            sigma_steering,
            factor_floor: super::DEFAULT_FACTOR_FLOOR,
        };
        m.validate()?;
        Ok(m)
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), OdometryError> {
        check_positive("wheelbase", self.wheelbase)?;
        check_noise("sigma_speed", self.sigma_speed)?;
        check_noise("sigma_steering", self.sigma_steering)?;
        check_noise("factor_floor", self.factor_floor)?;
        Ok(())
    }

    /// Covariance of `(speed, steering)`.
    pub fn input_covariance(&self) -> Matrix2<f64> {
        Matrix2::new(
            self.sigma_speed.powi(2),
            0.0,
            0.0,
            self.sigma_steering.powi(2),
        )
    }

    /// The increment `(Δx, Δy, Δθ)` in the previous pose's frame (exact arc).
    pub fn increment(&self, r: &AckermannReading) -> Pose2 {
        let d = r.speed * r.dt;
        let dth = d * r.steering.tan() / self.wheelbase;
        let (a, _, b, _) = arc_functions(dth);
        Vector3::new(d * a, d * b, dth)
    }

    /// The new pose `prev ⊕ increment`.
    pub fn propagate(&self, prev: &Pose2, r: &AckermannReading) -> Pose2 {
        prev + rot3(prev.z) * self.increment(r)
    }

    /// ∂P_k/∂P_{k-1}.
    pub fn jacobian_pose(&self, prev: &Pose2, r: &AckermannReading) -> Matrix3<f64> {
        let inc = self.increment(r);
        let (s, c) = prev.z.sin_cos();
        let dx = -s * inc.x - c * inc.y;
        let dy = c * inc.x - s * inc.y;
        Matrix3::new(1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0)
    }

    /// ∂P_k/∂(speed, steering).
    pub fn jacobian_input(&self, prev: &Pose2, r: &AckermannReading) -> Matrix3x2<f64> {
        let l = self.wheelbase;
        let t = r.steering.tan();
        let d = r.speed * r.dt;
        let dth = d * t / l;
        let (a, da, b, db) = arc_functions(dth);
        // ∂(d, Δθ)/∂(v, δ)
        let dd_dv = r.dt;
        let dth_dv = r.dt * t / l;
        let dth_dd = d * (1.0 + t * t) / l;
        // local increment (d A(Δθ), d B(Δθ), Δθ)
        let local = Matrix3x2::new(
            dd_dv * a + d * da * dth_dv,
            d * da * dth_dd,
            dd_dv * b + d * db * dth_dv,
            d * db * dth_dd,
            dth_dv,
            dth_dd,
        );
        rot3(prev.z) * local
    }

    /// First-order covariance of the increment in the previous pose's frame, `G Q Gᵀ`.
    pub fn increment_covariance(&self, r: &AckermannReading) -> Matrix3<f64> {
        let g = self.jacobian_input(&Vector3::zeros(), r);
        g * self.input_covariance() * g.transpose()
    }

    /// The new pose and its first-order covariance `F Σ Fᵀ + G Q Gᵀ`.
    pub fn propagate_with_covariance(
        &self,
        prev: &PoseWithCovariance,
        r: &AckermannReading,
    ) -> Result<PoseWithCovariance, OdometryError> {
        r.validate()?;
        self.validate()?;
        let f = self.jacobian_pose(&prev.mean, r);
        let g = self.jacobian_input(&prev.mean, r);
        let cov = f * prev.covariance * f.transpose() + g * self.input_covariance() * g.transpose();
        Ok(PoseWithCovariance {
            mean: self.propagate(&prev.mean, r),
            covariance: 0.5 * (cov + cov.transpose()),
        })
    }

    /// The noise-free reading for the motion `prev → next` over `dt` seconds: the arc through
    /// both poses (chord `c`, `d = c · (Δθ/2)/sin(Δθ/2)`, signed by the forward displacement),
    /// `v = d/dt`, `δ = atan(L Δθ/d)`. Exact for motions that follow the model.
    pub fn reading_between(
        &self,
        prev: &Pose2,
        next: &Pose2,
        dt: f64,
    ) -> Result<AckermannReading, OdometryError> {
        check_positive("dt", dt)?;
        let rel = relative_pose(prev, next);
        let chord = rel.xy().norm();
        let half = 0.5 * rel.z;
        let (a_half, _, _, _) = arc_functions(half);
        let d = (chord / a_half).copysign(rel.x * half.cos() + rel.y * half.sin());
        let steering = if d.abs() < 1e-12 {
            0.0
        } else {
            (self.wheelbase * rel.z / d).atan()
        };
        Ok(AckermannReading {
            speed: d / dt,
            steering,
            dt,
        })
    }

    /// Adds this model's noise to a reading.
    pub fn sample_reading<R: rand::Rng + ?Sized>(
        &self,
        r: &AckermannReading,
        rng: &mut R,
    ) -> AckermannReading {
        AckermannReading {
            speed: r.speed + self.sigma_speed * std_normal(rng),
            steering: r.steering + self.sigma_steering * std_normal(rng),
            dt: r.dt,
        }
    }

    /// A noisy reading for the ground-truth motion `truth_prev → truth_next` over `dt`.
    pub fn sample_increment<R: rand::Rng + ?Sized>(
        &self,
        truth_prev: &Pose2,
        truth_next: &Pose2,
        dt: f64,
        rng: &mut R,
    ) -> Result<AckermannReading, OdometryError> {
        Ok(self.sample_reading(&self.reading_between(truth_prev, truth_next, dt)?, rng))
    }

    /// Noisy readings for every step of a stamped ground-truth trajectory (`stamps[k]` is the
    /// time of `truth[k]`; stamps must increase).
    pub fn sample_trajectory<R: rand::Rng + ?Sized>(
        &self,
        truth: &[Pose2],
        stamps: &[f64],
        rng: &mut R,
    ) -> Result<Vec<AckermannReading>, OdometryError> {
        if truth.len() != stamps.len() {
            return Err(OdometryError::Degenerate(format!(
                "{} poses for {} stamps",
                truth.len(),
                stamps.len()
            )));
        }
        truth
            .windows(2)
            .zip(stamps.windows(2))
            .map(|(p, t)| self.sample_increment(&p[0], &p[1], t[1] - t[0], rng))
            .collect()
    }

    /// The between factor `X_{k-1} → X_k` for a reading (first-order increment covariance
    /// mapped to the tangent space at the measurement).
    pub fn between_factor(
        &self,
        key_prev: estimate_core::Key,
        key_next: estimate_core::Key,
        reading: &AckermannReading,
    ) -> Result<super::OdometryFactor, OdometryError> {
        reading.validate()?;
        self.validate()?;
        super::between_factor(
            key_prev,
            key_next,
            &self.increment(reading),
            &self.increment_covariance(reading),
            self.factor_floor,
            "ackermann_odometry",
        )
    }

    /// The initial guess of the new state, `X_{k-1} · Z`.
    pub fn predict_state(
        &self,
        prev: &estimate_manifold::SE2,
        reading: &AckermannReading,
    ) -> estimate_manifold::SE2 {
        super::predict_state(prev, &self.increment(reading))
    }
}

fn one() -> f64 {
    1.0
}

/// Column names of an Ackermann CSV (`payload = { kind = "ackermann", ... }` of the `csv`
/// source): a stamp, the speed and the steering angle, and optionally the duration each reading
/// is held over (default: the time since the previous row, 0 for the first, which only anchors
/// the odometry chain).
///
/// ```toml
/// [[sources]]
/// type = "csv"
/// path = "car.csv"
/// channel = "car"
/// payload = { kind = "ackermann", stamp = "stamp_s", speed = "speed_mps",
///             steering = "steering_rad", dt = "dt_s" }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvAckermannColumns {
    /// Stamp column.
    pub stamp: String,
    /// Multiplier taking the stamp column to seconds (default 1).
    #[serde(default = "one")]
    pub stamp_scale: f64,
    /// Speed column.
    pub speed: String,
    /// Multiplier taking the speed column to m/s (default 1).
    #[serde(default = "one")]
    pub speed_scale: f64,
    /// Steering-angle column.
    pub steering: String,
    /// Multiplier taking the steering column to radians (default 1; `π/180` for degrees).
    #[serde(default = "one")]
    pub steering_scale: f64,
    /// Duration column [s], if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<String>,
}

impl CsvAckermannColumns {
    /// The readings of a table.
    ///
    /// # Errors
    /// [`ReaderError::Parse`] naming the file, line and column of a missing column, a malformed
    /// number or an invalid reading (a steering angle of ±90° or more, a negative duration).
    ///
    /// # Example
    /// ```
    /// use estimate_sensors::odometry::ackermann::CsvAckermannColumns;
    /// use estimate_sensors::readers::csv::{CsvOptions, CsvTable};
    /// let text = "t,v,delta\n0.0,0.0,0.0\n0.1,2.0,0.05\n";
    /// let mut table = CsvTable::parse(text, "car.csv", &CsvOptions::default())?;
    /// let columns = CsvAckermannColumns { stamp: "t".into(), stamp_scale: 1.0, speed: "v".into(),
    ///     speed_scale: 1.0, steering: "delta".into(), steering_scale: 1.0, dt: None };
    /// let r = columns.read(&mut table)?;
    /// assert_eq!((r[1].value.speed, r[1].value.steering), (2.0, 0.05));
    /// assert!((r[1].value.dt - 0.1).abs() < 1e-15 && r[0].value.dt == 0.0);
    /// # Ok::<(), estimate_sensors::readers::ReaderError>(())
    /// ```
    pub fn read(
        &self,
        table: &mut crate::readers::csv::CsvTable,
    ) -> Result<Vec<crate::readers::csv::Stamped<AckermannReading>>, crate::readers::ReaderError>
    {
        use crate::readers::ReaderError;
        use crate::readers::csv::Stamped;
        table.check_scales(&[
            ("stamp_scale", self.stamp_scale),
            ("speed_scale", self.speed_scale),
            ("steering_scale", self.steering_scale),
        ])?;
        let st = table.column(&self.stamp)?;
        let sp = table.column(&self.speed)?;
        let de = table.column(&self.steering)?;
        let dt = match &self.dt {
            Some(name) => Some((table.column(name)?, name.as_str())),
            None => None,
        };
        let mut previous: Option<f64> = None;
        table.map_rows(|t, row| {
            let stamp = t.number(row, st, &self.stamp)? * self.stamp_scale;
            let duration = match dt {
                Some((c, name)) => t.number(row, c, name)?,
                None => previous.map_or(0.0, |p| stamp - p),
            };
            let value = AckermannReading {
                speed: t.number(row, sp, &self.speed)? * self.speed_scale,
                steering: t.number(row, de, &self.steering)? * self.steering_scale,
                dt: duration,
            };
            value.validate().map_err(|e| {
                let (field, expected) = if duration < 0.0 {
                    (
                        self.dt.as_deref().unwrap_or(&self.stamp),
                        "a non-negative duration (stamps not decreasing)",
                    )
                } else {
                    (self.steering.as_str(), "a steering angle within ±90°")
                };
                ReaderError::parse(&t.file, row.line, field, expected, e.to_string())
            })?;
            previous = Some(stamp);
            Ok(Stamped {
                stamp,
                line: row.line,
                value,
            })
        })
    }
}
