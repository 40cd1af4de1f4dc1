//! The `pose_prior` and `position_prior` sensor plugins.
//!
//! ```toml
//! [[sensors]]
//! type = "pose_prior"
//! id = "start"
//! channel = "wheels"            # the first measurement on this channel gets the prior ...
//! # stamp = 0.0                 # ... or the state at this stamp (with both: the first
//! #                             #     measurement on the channel at or after the stamp)
//! state = "se2"                 # or "se3"
//! pose = [1.18, 1.18, -3.12]    # se2: x, y, θ; se3: x, y, z, roll, pitch, yaw [m, rad]
//! sigmas = [1.0, 1.0, 0.3]      # tangent at the mean: se2 (x, y, θ); se3 (ρ, φ), 6 values
//!
//! [[sensors]]
//! type = "position_prior"
//! id = "surveyed"
//! stamp = 12.5
//! state = "se3"                 # "se2" (2 values), "se3" or "imu" (3 values)
//! position = [10.0, 4.0, 0.0]
//! sigmas = [0.05, 0.05, 0.1]
//! ```
//!
//! The prior is applied once. The state at the target stamp gets the mean as its initial guess
//! when the estimator has none yet (a position prior: the position with the identity rotation,
//! zero velocity and biases for an IMU state).

use estimate_core::{
    BuildContext, ConfigError, Diagonal, Measurement, PriorResidual, Sensor, SensorConfig,
    SensorContext, SensorError, SensorOutput, Timeline, UnaryFactor, submit_plugin,
};
use estimate_manifold::{
    DynManifold, Erased, LieGroup, ManifoldError, SE2, SE3, SO3, sample_gaussian,
};
use nalgebra::{SMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::PositionPriorResidual;
use crate::imu::{NavParts, NavState};

/// The state type a prior is written on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PriorState {
    /// Planar SE(2) poses.
    #[default]
    Se2,
    /// SE(3) poses.
    Se3,
    /// IMU navigation states ([`NavState`]; `position_prior` only).
    Imu,
}

/// When a prior applies: the first accepted measurement (on `channel`, if given, at or after
/// `stamp`, if given); the prior goes on the state at `stamp`, or at the measurement's stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct PriorTrigger {
    channel: Option<String>,
    stamp: Option<f64>,
    done: bool,
}

impl PriorTrigger {
    /// A trigger on `channel` and/or `stamp`.
    #[must_use]
    pub fn new(channel: Option<String>, stamp: Option<f64>) -> Self {
        Self {
            channel,
            stamp,
            done: false,
        }
    }

    /// Whether `m` fires the (not yet applied) prior.
    #[must_use]
    pub fn fires(&self, m: &Measurement) -> bool {
        !self.done
            && self.channel.as_ref().is_none_or(|c| *c == m.channel)
            && self
                .stamp
                .is_none_or(|s| m.stamp >= s - Timeline::TOLERANCE)
    }

    /// Marks the prior applied and returns the stamp of its state.
    pub fn fire(&mut self, m: &Measurement) -> f64 {
        self.done = true;
        self.stamp.unwrap_or(m.stamp)
    }

    fn validate(&self, ctx: &BuildContext) -> Result<(), ConfigError> {
        if self.channel.is_none() && self.stamp.is_none() {
            return Err(ctx.invalid(
                "channel",
                "a channel or a stamp (or both) saying when the prior applies",
            ));
        }
        if self.stamp.is_some_and(|s| !s.is_finite()) {
            return Err(ctx.invalid("stamp", "a finite stamp [s]"));
        }
        Ok(())
    }
}

fn check_values(
    ctx: &BuildContext,
    field: &str,
    v: &[f64],
    n: usize,
    what: &str,
    positive: bool,
) -> Result<(), ConfigError> {
    let ok = v.len() == n && v.iter().all(|x| x.is_finite() && (!positive || *x > 0.0));
    if ok {
        Ok(())
    } else {
        Err(ctx.invalid(
            field,
            format!(
                "{n} finite{} numbers ({what}), got {v:?}",
                if positive { " positive" } else { "" }
            ),
        ))
    }
}

fn failed(id: &str, e: &dyn core::fmt::Display) -> SensorError {
    SensorError::Failed(format!("sensor `{id}`: {e}"))
}

/// The prior factor, with the mean as initial guess if the state has no value yet.
fn prior_output<F: estimate_core::Factor + 'static>(
    factor: F,
    key: estimate_core::Key,
    guess: Box<dyn DynManifold>,
    ctx: &SensorContext<'_>,
) -> SensorOutput {
    let out = SensorOutput::new().with_factor(factor);
    if ctx.current().contains(key) {
        out
    } else {
        out.with_initial(key, guess)
    }
}

/// Config of the `pose_prior` sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PosePriorConfig {
    /// Sensor id.
    pub id: String,
    /// The channel whose first measurement (any payload) triggers the prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The stamp of the state that gets the prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp: Option<f64>,
    /// `"se2"` (default) or `"se3"`.
    #[serde(default)]
    pub state: PriorState,
    /// The mean: `[x, y, θ]` (se2) or `[x, y, z, roll, pitch, yaw]` (se3).
    pub pose: Vec<f64>,
    /// Standard deviations in the tangent at the mean (3 for se2, 6 for se3: ρ then φ).
    pub sigmas: Vec<f64>,
}

/// `diag(sigmas²)` as a `D × D` tangent covariance (NaN where `sigmas` is short, which
/// [`sample_gaussian`] rejects).
fn diagonal_covariance<const D: usize>(sigmas: &[f64]) -> SMatrix<f64, D, D> {
    SMatrix::from_fn(|i, j| {
        if i == j {
            sigmas.get(i).map_or(f64::NAN, |s| s * s)
        } else {
            0.0
        }
    })
}

impl PosePriorConfig {
    /// The model's sampler: this prior with a noisy mean for the ground-truth pose `truth`,
    /// `Z = X ⊕ ε = X · Exp(ε)`, `ε ~ N(0, diag(sigmas²))` in the tangent (seeded by `rng`), so
    /// the factor's residual at the truth, `Log(Z⁻¹ X) = −ε`, has the claimed covariance.
    /// `state = "se2"`.
    ///
    /// # Errors
    /// [`ManifoldError::NotPositiveDefinite`] when `sigmas` are not three finite positive values.
    ///
    /// # Example
    /// ```
    /// use estimate_manifold::SE2;
    /// use estimate_sensors::priors::{PosePriorConfig, PriorState};
    /// use rand::SeedableRng;
    /// let c = PosePriorConfig { id: "start".into(), channel: Some("wheels".into()), stamp: None,
    ///     state: PriorState::Se2, pose: vec![0.0; 3], sigmas: vec![0.1, 0.1, 0.05] };
    /// let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
    /// let noisy = c.sample_se2(&SE2::new(2.0, 1.0, 0.5), &mut rng)?;
    /// assert!((noisy.pose[0] - 2.0).abs() < 1.0 && (noisy.pose[2] - 0.5).abs() < 0.5);
    /// # Ok::<(), estimate_manifold::ManifoldError>(())
    /// ```
    pub fn sample_se2<R: rand::Rng + ?Sized>(
        &self,
        truth: &SE2,
        rng: &mut R,
    ) -> Result<Self, ManifoldError> {
        let z = sample_gaussian(truth, &diagonal_covariance::<3>(&self.sigmas), rng)?;
        Ok(Self {
            pose: vec![z.x(), z.y(), z.theta()],
            ..self.clone()
        })
    }

    /// [`sample_se2`](Self::sample_se2) for `state = "se3"`: `pose = [x, y, z, roll, pitch,
    /// yaw]` of `Z = X · Exp(ε)`, `ε = (ρ, φ)`.
    ///
    /// # Errors
    /// [`ManifoldError::NotPositiveDefinite`] when `sigmas` are not six finite positive values.
    pub fn sample_se3<R: rand::Rng + ?Sized>(
        &self,
        truth: &SE3,
        rng: &mut R,
    ) -> Result<Self, ManifoldError> {
        let z = sample_gaussian(truth, &diagonal_covariance::<6>(&self.sigmas), rng)?;
        let (roll, pitch, yaw) =
            nalgebra::Rotation3::from_matrix_unchecked(z.rotation().matrix()).euler_angles();
        let t = z.translation();
        Ok(Self {
            pose: vec![t.x, t.y, t.z, roll, pitch, yaw],
            ..self.clone()
        })
    }
}

struct PosePrior {
    config: PosePriorConfig,
    trigger: PriorTrigger,
}

impl Sensor for PosePrior {
    fn id(&self) -> &str {
        &self.config.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        self.trigger.fires(m)
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let key = ctx.state_at(self.trigger.fire(m));
        let id = self.config.id.as_str();
        let noise = Diagonal::from_sigmas(&self.config.sigmas).map_err(|e| failed(id, &e))?;
        let p = &self.config.pose;
        Ok(match self.config.state {
            PriorState::Se2 => {
                let mean = SE2::new(p[0], p[1], p[2]);
                let f = UnaryFactor::new(
                    PriorResidual::new(mean).with_name("pose_prior"),
                    key,
                    Box::new(noise),
                )
                .map_err(|e| failed(id, &e))?;
                prior_output(f, key, Box::new(Erased(mean)), ctx)
            }
            PriorState::Se3 | PriorState::Imu => {
                let mean = SE3::from_parts(
                    SO3::from_rpy(p[3], p[4], p[5]),
                    Vector3::new(p[0], p[1], p[2]),
                );
                let f = UnaryFactor::new(
                    PriorResidual::new(mean).with_name("pose_prior"),
                    key,
                    Box::new(noise),
                )
                .map_err(|e| failed(id, &e))?;
                prior_output(f, key, Box::new(Erased(mean)), ctx)
            }
        })
    }
}

#[typetag::serde(name = "pose_prior")]
impl SensorConfig for PosePriorConfig {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let trigger = PriorTrigger::new(self.channel.clone(), self.stamp);
        trigger.validate(ctx)?;
        match self.state {
            PriorState::Se2 => {
                check_values(ctx, "pose", &self.pose, 3, "x, y, theta", false)?;
                check_values(ctx, "sigmas", &self.sigmas, 3, "x, y, theta", true)?;
            }
            PriorState::Se3 => {
                check_values(
                    ctx,
                    "pose",
                    &self.pose,
                    6,
                    "x, y, z, roll, pitch, yaw",
                    false,
                )?;
                check_values(
                    ctx,
                    "sigmas",
                    &self.sigmas,
                    6,
                    "the SE(3) tangent ρ, φ",
                    true,
                )?;
            }
            PriorState::Imu => {
                return Err(ctx.invalid("state", "\"se2\" or \"se3\" (for an IMU state use `position_prior`, or the `imu` sensor's `initial`)"));
            }
        }
        Ok(Box::new(PosePrior {
            config: self.clone(),
            trigger,
        }))
    }

    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    PosePriorConfig,
    "A prior N(pose, diag(sigma²)) on the SE2 or SE3 state of the first measurement on a channel or at a given stamp (known start pose)",
    example = PosePriorConfig {
        id: "start".into(),
        channel: Some("wheels".into()),
        stamp: None,
        state: PriorState::Se2,
        pose: vec![1.18, 1.18, -3.12],
        sigmas: vec![1.0, 1.0, 0.3],
    }
);

/// Config of the `position_prior` sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionPriorConfig {
    /// Sensor id.
    pub id: String,
    /// The channel whose first measurement (any payload) triggers the prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The stamp of the state that gets the prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp: Option<f64>,
    /// `"se2"` (default), `"se3"` or `"imu"`.
    #[serde(default)]
    pub state: PriorState,
    /// The position: `[x, y]` (se2) or `[x, y, z]` (se3, imu) [m].
    pub position: Vec<f64>,
    /// Standard deviations per axis [m].
    pub sigmas: Vec<f64>,
}

impl PositionPriorConfig {
    /// The model's sampler: this prior with a noisy position for the ground-truth position
    /// `truth` (`[x, y]` for se2, `[x, y, z]` otherwise; extra entries are ignored), `z = t + σ ⊙
    /// n`, `n ~ N(0, I)`, so the residual at the truth, `t − z`, has the claimed covariance
    /// `diag(sigmas²)`.
    ///
    /// ```
    /// use estimate_sensors::priors::{PositionPriorConfig, PriorState};
    /// use rand::SeedableRng;
    /// let c = PositionPriorConfig { id: "surveyed".into(), channel: None, stamp: Some(0.0),
    ///     state: PriorState::Se3, position: vec![0.0; 3], sigmas: vec![0.05, 0.05, 0.1] };
    /// let mut rng = rand::rngs::SmallRng::seed_from_u64(5);
    /// let noisy = c.sample(&[10.0, 4.0, 0.0], &mut rng);
    /// assert!((noisy.position[0] - 10.0).abs() < 0.5 && noisy.position.len() == 3);
    /// ```
    pub fn sample<R: rand::Rng + ?Sized>(&self, truth: &[f64], rng: &mut R) -> Self {
        let position = truth
            .iter()
            .zip(&self.sigmas)
            .map(|(t, s)| t + s * crate::odometry::std_normal(rng))
            .collect();
        Self {
            position,
            ..self.clone()
        }
    }
}

struct PositionPrior {
    config: PositionPriorConfig,
    trigger: PriorTrigger,
}

impl Sensor for PositionPrior {
    fn id(&self) -> &str {
        &self.config.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        self.trigger.fires(m)
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let key = ctx.state_at(self.trigger.fire(m));
        let id = self.config.id.as_str();
        let noise =
            Box::new(Diagonal::from_sigmas(&self.config.sigmas).map_err(|e| failed(id, &e))?);
        let p = &self.config.position;
        Ok(match self.config.state {
            PriorState::Se2 => {
                let z = Vector2::new(p[0], p[1]);
                let f = UnaryFactor::new(PositionPriorResidual::<SE2, 3, 2>::new(z), key, noise)
                    .map_err(|e| failed(id, &e))?;
                prior_output(f, key, Box::new(Erased(SE2::new(z.x, z.y, 0.0))), ctx)
            }
            PriorState::Se3 => {
                let z = Vector3::new(p[0], p[1], p[2]);
                let f = UnaryFactor::new(PositionPriorResidual::<SE3, 6, 3>::new(z), key, noise)
                    .map_err(|e| failed(id, &e))?;
                prior_output(
                    f,
                    key,
                    Box::new(Erased(SE3::from_parts(SO3::identity(), z))),
                    ctx,
                )
            }
            PriorState::Imu => {
                let z = Vector3::new(p[0], p[1], p[2]);
                let f =
                    UnaryFactor::new(PositionPriorResidual::<NavState, 15, 3>::new(z), key, noise)
                        .map_err(|e| failed(id, &e))?;
                let guess = NavState::from_parts(
                    SO3::identity(),
                    Vector3::zeros(),
                    z,
                    Vector3::zeros(),
                    Vector3::zeros(),
                );
                prior_output(f, key, Box::new(Erased(guess)), ctx)
            }
        })
    }
}

#[typetag::serde(name = "position_prior")]
impl SensorConfig for PositionPriorConfig {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let trigger = PriorTrigger::new(self.channel.clone(), self.stamp);
        trigger.validate(ctx)?;
        let n = if self.state == PriorState::Se2 { 2 } else { 3 };
        let what = if n == 2 { "x, y" } else { "x, y, z" };
        check_values(ctx, "position", &self.position, n, what, false)?;
        check_values(ctx, "sigmas", &self.sigmas, n, what, true)?;
        Ok(Box::new(PositionPrior {
            config: self.clone(),
            trigger,
        }))
    }

    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    PositionPriorConfig,
    "A prior N(position, diag(sigma²)) on the position of an SE2, SE3 or IMU state (first measurement on a channel or a given stamp)",
    example = PositionPriorConfig {
        id: "surveyed".into(),
        channel: None,
        stamp: Some(12.5),
        state: PriorState::Se3,
        position: vec![10.0, 4.0, 0.0],
        sigmas: vec![0.05, 0.05, 0.1],
    }
);
