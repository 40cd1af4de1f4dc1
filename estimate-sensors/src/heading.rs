//! Heading / compass measurements: the `heading` sensor plugin, the [`Heading`] payload, the yaw
//! residual with angle wrap on SE(2), SE(3) and IMU navigation states, and the CSV column
//! mapping.
//!
//! A heading is either an ENU yaw (counter-clockwise from east, the convention of the states) or
//! a compass heading `ψ_m` (clockwise from magnetic north). With magnetic declination `δ` (east
//! positive: true north = magnetic north rotated by `δ` clockwise) the true heading is
//! `ψ = ψ_m + δ`, and the ENU yaw `z = π/2 − ψ`. The residual is `r = wrap(yaw(X) − z)` in
//! `(−π, π]`, so a measurement of 359° against a state at 1° is a 2° error, not 358°.
//!
//! `yaw(X)` is `θ` for SE(2) and `atan2(R₁₀, R₀₀)` (the heading of the body x axis) for SE(3)
//! and IMU states; under the right perturbation `R Exp(φ)`, `d(R e₀) = −R [e₀]× φ`, so
//! `∂yaw/∂φ = (R₀₀ ∂R₁₀ − R₁₀ ∂R₀₀) / (R₀₀² + R₁₀²)` with `∂R_{i0}/∂φ = (0, −R_{i2}, R_{i1})`
//! (rows of `−R [e₀]×`). It is singular when the x axis points straight up or down (the
//! Jacobian then falls back to central differences and the measurement carries no information).
//!
//! ```toml
//! [[sensors]]
//! type = "heading"
//! id = "compass"
//! channel = "compass"           # default: the id
//! sigma = 0.05                  # rad
//! convention = "compass"        # or "enu" (default)
//! declination_deg = 4.6         # compass only; east positive
//! state = "se2"                 # or "se3", "imu"
//! attach_within = 0.05          # s: apply to the newest state when at most this much older
//! offset_state = "imu_yaw_offset"  # se2: the reference's yaw offset is an estimated state
//! ```
//!
//! With `offset_state` the measurement is `z = yaw(X) + b`, `b` the `Rⁿ` state (dim 1) of that
//! name which the estimator declares (`[estimator] augment`, see
//! [`crate::augmented::HeadingOffsetResidual`]): an IMU whose yaw reference is not ENU (or a
//! compass with an unknown declination). `attach_within` is as the `gnss` sensor's: for a
//! heading faster than odometry that cannot split its increments (logged poses), each heading
//! goes to the newest state instead of creating one between two odometry states.
//!
//! The CSV payload (`kind = "heading"`) reads a heading column, or an orientation quaternion of
//! the sensor frame (an IMU's) with the rotation of the sensor in the body frame
//! (`mount_rpy`): the heading is then the yaw of the body, `yaw(R_sensor · R_mountᵀ)`.

use estimate_core::{
    BinaryFactor, BuildContext, ConfigError, Diagonal, Measurement, Residual1, Sensor,
    SensorConfig, SensorContext, SensorError, SensorOutput, UnaryFactor, submit_plugin,
};
use estimate_manifold::{LieGroup, Manifold, SE2, SE3, SO3};
use nalgebra::{Matrix3, SMatrix, SVector, Vector1};
use serde::{Deserialize, Serialize};

use crate::augmented::{HeadingOffsetResidual, StateRef};
use crate::imu::{NavParts, NavState};
use crate::readers::ReaderError;
use crate::readers::csv::{CsvTable, Stamped};

/// A heading measurement (a typed payload) [rad], in the sensor's convention.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Heading {
    /// The measured angle [rad].
    pub angle: f64,
}

/// `a` wrapped into `(−π, π]` (through `atan2(sin a, cos a)`, exact at the seam).
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.sin().atan2(a.cos());
    if w <= -core::f64::consts::PI {
        core::f64::consts::PI
    } else {
        w
    }
}

/// A state whose yaw can be measured: `D` its tangent dimension.
pub trait Yaw<const D: usize>: Manifold<D> {
    /// The yaw (ENU, counter-clockwise from east) and its right Jacobian, `None` where the yaw
    /// is singular.
    fn yaw(&self) -> (f64, Option<SMatrix<f64, 1, D>>);
}

impl Yaw<3> for SE2 {
    fn yaw(&self) -> (f64, Option<SMatrix<f64, 1, 3>>) {
        (self.theta(), Some(SMatrix::<f64, 1, 3>::new(0.0, 0.0, 1.0)))
    }
}

/// Yaw of a rotation matrix and its Jacobian with respect to `φ` (see the module docs).
fn rotation_yaw(r: &Matrix3<f64>) -> (f64, Option<SMatrix<f64, 1, 3>>) {
    let (c, s) = (r[(0, 0)], r[(1, 0)]);
    let n2 = c * c + s * s;
    let yaw = s.atan2(c);
    if n2 < 1e-12 {
        return (yaw, None);
    }
    let d_c = SMatrix::<f64, 1, 3>::new(0.0, -r[(0, 2)], r[(0, 1)]);
    let d_s = SMatrix::<f64, 1, 3>::new(0.0, -r[(1, 2)], r[(1, 1)]);
    (yaw, Some((d_s * c - d_c * s) / n2))
}

impl Yaw<6> for SE3 {
    fn yaw(&self) -> (f64, Option<SMatrix<f64, 1, 6>>) {
        let (yaw, j) = rotation_yaw(&self.rotation().matrix());
        (
            yaw,
            j.map(|j| {
                let mut full = SMatrix::<f64, 1, 6>::zeros();
                full.fixed_view_mut::<1, 3>(0, 3).copy_from(&j);
                full
            }),
        )
    }
}

impl Yaw<15> for NavState {
    fn yaw(&self) -> (f64, Option<SMatrix<f64, 1, 15>>) {
        let (yaw, j) = rotation_yaw(&self.rotation().matrix());
        (
            yaw,
            j.map(|j| {
                let mut full = SMatrix::<f64, 1, 15>::zeros();
                full.fixed_view_mut::<1, 3>(0, 0).copy_from(&j);
                full
            }),
        )
    }
}

/// `r = wrap(yaw(X) − z)`, `z` the ENU yaw [rad].
///
/// # Example
/// ```
/// use estimate_core::{Isotropic, Key, Residual1, UnaryFactor, Values, testing::check_factor_jacobians};
/// use estimate_sensors::heading::HeadingResidual;
/// use estimate_manifold::{SE3, SO3};
/// use estimate_manifold::nalgebra::Vector3;
/// let pose = SE3::from_parts(SO3::from_rpy(0.2, -0.3, 3.1), Vector3::zeros());
/// // A measurement across the ±π seam is a small error.
/// let r = HeadingResidual::<SE3, 6>::new(-3.1).residual(&pose);
/// assert!((r[0] - (3.1 - (2.0 * std::f64::consts::PI - 3.1))).abs() < 1e-12);
/// let x = Key::new('x', 0);
/// let f = UnaryFactor::new(HeadingResidual::<SE3, 6>::new(-3.1), x, Box::new(Isotropic::from_sigma(1, 0.1)?))?;
/// let mut values = Values::new();
/// values.insert(x, pose);
/// check_factor_jacobians(&f, &values, 1e-7)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingResidual<X, const D: usize> {
    z: f64,
    _state: core::marker::PhantomData<fn() -> X>,
}

impl<X, const D: usize> HeadingResidual<X, D> {
    /// The residual of ENU yaw `z` [rad].
    #[must_use]
    pub fn new(z: f64) -> Self {
        Self {
            z,
            _state: core::marker::PhantomData,
        }
    }
}

impl<X: Yaw<D> + core::fmt::Debug, const D: usize> Residual1<D, 1> for HeadingResidual<X, D> {
    type A = X;

    fn name(&self) -> &str {
        "heading"
    }

    fn residual(&self, a: &X) -> SVector<f64, 1> {
        Vector1::new(wrap_angle(a.yaw().0 - self.z))
    }

    fn jacobian(&self, a: &X) -> Option<SMatrix<f64, 1, D>> {
        a.yaw().1
    }
}

/// The angle convention of a heading source.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadingConvention {
    /// ENU yaw: counter-clockwise from east (the states' convention).
    #[default]
    Enu,
    /// Compass heading: clockwise from (magnetic) north.
    Compass,
}

/// The ENU yaw [rad] of a measured `angle` [rad] in `convention`, with declination `decl` [rad]
/// (compass only, east positive).
///
/// ```
/// use estimate_sensors::heading::{HeadingConvention, enu_yaw};
/// use std::f64::consts::FRAC_PI_2;
/// // Compass east (90°) is ENU yaw 0; with 10° east declination, magnetic 80° is true east.
/// assert!(enu_yaw(FRAC_PI_2, HeadingConvention::Compass, 0.0).abs() < 1e-15);
/// assert!(enu_yaw(80f64.to_radians(), HeadingConvention::Compass, 10f64.to_radians()).abs() < 1e-15);
/// ```
#[must_use]
pub fn enu_yaw(angle: f64, convention: HeadingConvention, decl: f64) -> f64 {
    match convention {
        HeadingConvention::Enu => wrap_angle(angle),
        HeadingConvention::Compass => wrap_angle(core::f64::consts::FRAC_PI_2 - (angle + decl)),
    }
}

/// The measured angle [rad] in `convention` of an ENU yaw `yaw` (the inverse of [`enu_yaw`]),
/// wrapped into `(−π, π]`.
///
/// ```
/// use estimate_sensors::heading::{HeadingConvention, enu_yaw, measured_angle};
/// let decl = 4.6f64.to_radians();
/// let a = measured_angle(0.3, HeadingConvention::Compass, decl);
/// assert!((enu_yaw(a, HeadingConvention::Compass, decl) - 0.3).abs() < 1e-15);
/// ```
#[must_use]
pub fn measured_angle(yaw: f64, convention: HeadingConvention, decl: f64) -> f64 {
    match convention {
        HeadingConvention::Enu => wrap_angle(yaw),
        HeadingConvention::Compass => wrap_angle(core::f64::consts::FRAC_PI_2 - yaw - decl),
    }
}

/// The state type of the `heading` sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadingState {
    /// SE(2) poses.
    #[default]
    Se2,
    /// SE(3) poses.
    Se3,
    /// IMU navigation states.
    Imu,
}

/// Config of the `heading` sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// Standard deviation [rad].
    pub sigma: f64,
    /// `"enu"` (default) or `"compass"`.
    #[serde(default)]
    pub convention: HeadingConvention,
    /// Magnetic declination [deg], east positive (compass convention only).
    #[serde(default)]
    pub declination_deg: f64,
    /// `"se2"` (default), `"se3"` or `"imu"`.
    #[serde(default)]
    pub state: HeadingState,
    /// Apply a heading to the newest state when that state is at most this many seconds older
    /// (default `0`: a state at the heading's own stamp).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub attach_within: f64,
    /// The name of an estimated yaw-offset state (`[estimator] augment`, dim 1; `state =
    /// "se2"`): the measurement is `yaw(X) + b`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_state: Option<String>,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl HeadingConfig {
    /// A noisy reading of this sensor for a ground-truth state of ENU yaw `yaw` [rad] (the
    /// sampler of the model, for simulation and Monte Carlo tests): the ENU yaw `yaw + σ n`,
    /// `n ~ N(0, 1)`, in the configured convention and declination ([`measured_angle`]), so the
    /// factor's residual at the truth is `−σ n`, of the claimed variance `σ²`. With an
    /// `offset_state`, `b` is the true offset: the reading is `yaw + b + σ n`.
    ///
    /// ```
    /// use estimate_sensors::heading::{HeadingConfig, HeadingConvention, HeadingState, enu_yaw};
    /// use rand::SeedableRng;
    /// let c = HeadingConfig { id: "compass".into(), channel: None, sigma: 0.05,
    ///     convention: HeadingConvention::Compass, declination_deg: 4.6, state: HeadingState::Se2,
    ///     attach_within: 0.0, offset_state: None };
    /// let mut rng = rand::rngs::SmallRng::seed_from_u64(1);
    /// let h = c.sample(1.0, 0.0, &mut rng);
    /// let yaw = enu_yaw(h.angle, c.convention, c.declination_deg.to_radians());
    /// assert!((yaw - 1.0).abs() < 5.0 * 0.05);
    /// ```
    pub fn sample<R: rand::Rng + ?Sized>(&self, yaw: f64, offset: f64, rng: &mut R) -> Heading {
        let z = yaw + offset + self.sigma * crate::odometry::std_normal(rng);
        Heading {
            angle: measured_angle(z, self.convention, self.declination_deg.to_radians()),
        }
    }

    /// [`sample`](Self::sample) of the yaw of a state (SE(2), SE(3) or IMU), no offset.
    pub fn sample_state<X: Yaw<D>, const D: usize, R: rand::Rng + ?Sized>(
        &self,
        truth: &X,
        rng: &mut R,
    ) -> Heading {
        self.sample(truth.yaw().0, 0.0, rng)
    }
}

struct HeadingSensor {
    config: HeadingConfig,
    channel: String,
    offset: Option<StateRef>,
}

impl HeadingSensor {
    fn factor<X: Yaw<D> + core::fmt::Debug + 'static, const D: usize>(
        &self,
        key: estimate_core::Key,
        z: f64,
    ) -> Result<SensorOutput, SensorError> {
        let fail = |e: &dyn core::fmt::Display| {
            SensorError::Failed(format!("sensor `{}`: {e}", self.config.id))
        };
        let noise = Diagonal::from_sigmas(&[self.config.sigma]).map_err(|e| fail(&e))?;
        let f = UnaryFactor::new(HeadingResidual::<X, D>::new(z), key, Box::new(noise))
            .map_err(|e| fail(&e))?;
        Ok(SensorOutput::new().with_factor(f))
    }
}

impl Sensor for HeadingSensor {
    fn id(&self) -> &str {
        &self.config.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == self.channel && m.payload.is::<Heading>()
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let Some(h) = m.payload_as::<Heading>() else {
            return Err(SensorError::data(&m.origin, "expected a Heading payload"));
        };
        if !h.angle.is_finite() {
            return Err(SensorError::data(
                &m.origin,
                format!("sensor `{}`: non-finite heading", self.config.id),
            ));
        }
        let z = enu_yaw(
            h.angle,
            self.config.convention,
            self.config.declination_deg.to_radians(),
        );
        let key = match ctx.latest_state() {
            Some((stamp, key))
                if stamp <= m.stamp && m.stamp - stamp <= self.config.attach_within =>
            {
                key
            }
            _ => ctx.state_at(m.stamp),
        };
        if let Some(state) = &self.offset {
            let b = state
                .current::<1>(ctx.current())
                .map_err(|e| SensorError::data(&m.origin, e.to_string()))?
                .0[0];
            let fail = |e: &dyn core::fmt::Display| {
                SensorError::Failed(format!("sensor `{}`: {e}", self.config.id))
            };
            let noise = Diagonal::from_sigmas(&[self.config.sigma]).map_err(|e| fail(&e))?;
            let f = BinaryFactor::new(HeadingOffsetResidual { z }, key, state.key, Box::new(noise))
                .map_err(|e| fail(&e))?;
            let mut out = SensorOutput::new().with_factor(f);
            if !ctx.current().contains(key) {
                let t = ctx
                    .latest_state()
                    .map(|(_, k)| k)
                    .filter(|k| *k != key)
                    .and_then(|k| ctx.current().get::<SE2, 3>(k).ok())
                    .map_or_else(Default::default, SE2::translation);
                out = out.with_initial(
                    key,
                    Box::new(estimate_manifold::Erased(SE2::new(
                        t.x,
                        t.y,
                        wrap_angle(z - b),
                    ))),
                );
            }
            return Ok(out);
        }
        let mut out = match self.config.state {
            HeadingState::Se2 => self.factor::<SE2, 3>(key, z)?,
            HeadingState::Se3 => self.factor::<SE3, 6>(key, z)?,
            HeadingState::Imu => self.factor::<NavState, 15>(key, z)?,
        };
        // A heading alone cannot place a new state: its guess is the newest estimated pose with
        // the measured yaw.
        if !ctx.current().contains(key) {
            let latest = ctx.latest_state().map(|(_, k)| k).filter(|k| *k != key);
            let current = ctx.current();
            let guess: Option<Box<dyn estimate_manifold::DynManifold>> = match self.config.state {
                HeadingState::Se2 => {
                    let t = latest
                        .and_then(|k| current.get::<SE2, 3>(k).ok())
                        .map_or_else(Default::default, SE2::translation);
                    Some(Box::new(estimate_manifold::Erased(SE2::new(t.x, t.y, z))))
                }
                HeadingState::Se3 => {
                    let t = latest
                        .and_then(|k| current.get::<SE3, 6>(k).ok())
                        .map_or_else(Default::default, SE3::translation);
                    Some(Box::new(estimate_manifold::Erased(SE3::from_parts(
                        SO3::from_rpy(0.0, 0.0, z),
                        t,
                    ))))
                }
                HeadingState::Imu => None,
            };
            if let Some(g) = guess {
                out = out.with_initial(key, g);
            }
        }
        Ok(out)
    }
}

#[typetag::serde(name = "heading")]
impl SensorConfig for HeadingConfig {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(ctx.invalid(
                "sigma",
                format!(
                    "a finite positive standard deviation [rad], got {}",
                    self.sigma
                ),
            ));
        }
        if !self.declination_deg.is_finite() || self.declination_deg.abs() > 180.0 {
            return Err(ctx.invalid(
                "declination_deg",
                format!(
                    "a declination in [-180, 180] degrees, got {}",
                    self.declination_deg
                ),
            ));
        }
        if self.convention == HeadingConvention::Enu && self.declination_deg != 0.0 {
            return Err(ctx.invalid("declination_deg", "0 with convention = \"enu\" (a declination applies to compass headings; set convention = \"compass\")"));
        }
        if !(self.attach_within.is_finite() && self.attach_within >= 0.0) {
            return Err(ctx.invalid(
                "attach_within",
                format!("a finite non-negative time [s], got {}", self.attach_within),
            ));
        }
        let offset = match self.offset_state.as_deref() {
            Some("") => {
                return Err(ctx.invalid(
                    "offset_state",
                    "the name of a state declared in [estimator] augment",
                ));
            }
            Some(_) if self.state != HeadingState::Se2 => {
                return Err(ctx.invalid(
                    "offset_state",
                    "state = \"se2\" (the estimated offset is planar)",
                ));
            }
            Some(name) => Some(StateRef::new(&self.id, "offset_state", name, 1)),
            None => None,
        };
        let channel = self.channel.clone().unwrap_or_else(|| self.id.clone());
        Ok(Box::new(HeadingSensor {
            config: self.clone(),
            channel,
            offset,
        }))
    }

    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    HeadingConfig,
    "Heading / compass yaw measurement (ENU yaw or compass heading with magnetic declination, angle wrap) on SE2, SE3 or IMU states",
    example = HeadingConfig {
        id: "compass".into(),
        channel: None,
        sigma: 0.05,
        convention: HeadingConvention::Compass,
        declination_deg: 4.6,
        state: HeadingState::Se2,
        attach_within: 0.0,
        offset_state: None,
    }
);

fn one() -> f64 {
    1.0
}

/// Column names of a heading CSV (`payload = { kind = "heading", stamp, heading, scale }`), or
/// of an orientation CSV (`payload = { kind = "heading", stamp, quaternion = [qx, qy, qz, qw],
/// mount_rpy = [roll, pitch, yaw] }`: the sensor's orientation, the heading the body's yaw).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvHeadingColumns {
    /// Stamp column.
    pub stamp: String,
    /// Multiplier taking the stamp column to seconds (default 1).
    #[serde(default = "one")]
    pub stamp_scale: f64,
    /// Heading column (or `quaternion`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<String>,
    /// Multiplier taking the heading column to radians (default 1; `π/180` for degrees).
    #[serde(default = "one")]
    pub scale: f64,
    /// Columns `[qx, qy, qz, qw]` of the sensor frame's orientation `R_s` (instead of
    /// `heading`); the heading is `yaw(R_s · R_mountᵀ)`, the ENU yaw of the body's x axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion: Option<[String; 4]>,
    /// The rotation of the sensor frame in the body frame, `R_mount = Rz(yaw) Ry(pitch)
    /// Rx(roll)` [rad] (default none). ROS's `static_transform_publisher x y z yaw pitch roll
    /// base_link imu_link` gives `[roll, pitch, yaw]` in that order here.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount_rpy: Option<[f64; 3]>,
}

impl CsvHeadingColumns {
    /// The headings of a table.
    ///
    /// # Errors
    /// [`ReaderError::Parse`] naming the file, line and column of a missing column, a malformed
    /// number, a quaternion that is not a rotation, or a mapping with both or neither of
    /// `heading` and `quaternion`.
    pub fn read(&self, table: &mut CsvTable) -> Result<Vec<Stamped<Heading>>, ReaderError> {
        let st = table.column(&self.stamp)?;
        let source = match (&self.heading, &self.quaternion) {
            (Some(h), None) => Ok(table.column(h)?),
            (None, Some(names)) => {
                let mut cols = [0usize; 4];
                for (c, n) in cols.iter_mut().zip(names) {
                    *c = table.column(n)?;
                }
                Err(cols)
            }
            (h, q) => {
                return Err(ReaderError::parse(
                    &table.file,
                    1,
                    "heading",
                    "exactly one of a `heading` column and `quaternion` columns",
                    format!("heading {h:?}, quaternion {q:?}"),
                ));
            }
        };
        let mount_t = self
            .mount_rpy
            .map_or_else(SO3::identity, |[r, p, y]| SO3::from_rpy(r, p, y))
            .inverse();
        table.map_rows(|t, row| {
            let angle = match &source {
                Ok(h) => {
                    t.number(row, *h, self.heading.as_deref().unwrap_or_default())? * self.scale
                }
                Err(cols) => {
                    let names = self.quaternion.as_ref().map_or(&[][..], |n| &n[..]);
                    let mut q = [0.0; 4];
                    for ((v, c), n) in q.iter_mut().zip(cols).zip(names) {
                        *v = t.number(row, *c, n)?;
                    }
                    let r = SO3::from_quaternion_wxyz_normalize(q[3], q[0], q[1], q[2]).map_err(
                        |e| {
                            ReaderError::parse(
                                &t.file,
                                row.line,
                                names.last().map_or("quaternion", String::as_str),
                                "a non-zero finite quaternion",
                                e.to_string(),
                            )
                        },
                    )?;
                    rotation_yaw(&r.compose(&mount_t).matrix()).0
                }
            };
            Ok(Stamped {
                stamp: t.number(row, st, &self.stamp)? * self.stamp_scale,
                line: row.line,
                value: Heading { angle },
            })
        })
    }
}
