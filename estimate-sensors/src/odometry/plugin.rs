//! The odometry models as registered sensor plugins: `diff_drive_odometry`,
//! `skid_steer_odometry`, `ackermann_odometry`, `logged_pose_odometry` and `ins_odometry`.
//!
//! Each turns a reading payload on its channel ([`WheelReading`] for the wheel and track models,
//! [`AckermannReading`] for Ackermann; a reading is the motion *since the previous reading on the
//! channel*; for logged poses ([`OdometryPose`]) the reading is the difference to the previous
//! logged pose; for INS poses ([`InsPose`]) the same on their planar parts) into a between factor from the state of the previous reading to the state at the
//! measurement's stamp (both through [`SensorContext::state_at`]), with the initial guess
//! `X_{k-1} · Z` for the new state (from the estimator's current value of `X_{k-1}`, or from the
//! sensor's own dead reckoning when the estimator has none). The first reading only anchors the
//! chain: it creates its state (with the identity as initial guess if nobody gave one) and its
//! increment, which covers an unknown interval, is dropped. A reading at the stamp of the
//! previous one (same state) is dropped too.
//!
//! With `scale_state = "odom_scale"` the translation scale of the increments is estimated: each
//! increment becomes a [`ScaledOdometryFactor`] over `(X_k-1, X_k, s)` (same measurement and
//! noise; the factor name is `odometry_scaled`), `s` the `Rⁿ` state of that name which the
//! estimator declares (`[estimator] augment = [{ name = "odom_scale", dim = 1, prior = [1.0],
//! sigma = [0.05] }]`, the `ekf` and `ukf` estimators), and the initial guess is
//! `X_k-1 · Z(ŝ)`. A name the estimator does not declare stops the run at the first reading
//! with [`AugmentedStateError`](crate::augmented::AugmentedStateError).

use estimate_core::{
    BuildContext, ConfigError, Factor, Gaussian, Key, Measurement, Sensor, SensorConfig,
    SensorContext, SensorError, SensorOutput, submit_plugin,
};
use estimate_manifold::{Erased, LieGroup, SE2};
use serde::{Deserialize, Serialize};

use super::ackermann::{Ackermann, AckermannReading};
use super::diff_drive::{DiffDrive, Integration, WheelReading};
use super::logged_pose::{LoggedPoseOdometry, MotionNoise};
use super::skid_steer::SkidSteer;
use super::{
    CovarianceMode, DEFAULT_FACTOR_FLOOR, OdometryError, OdometryFactor, TwoTrackModel, WheelNoise,
    default_factor_floor,
};
use super::{Pose2, predict_state};
use crate::augmented::{ScaledOdometryFactor, StateRef};
use crate::ins::InsPose;
use crate::readers::OdometryPose;

/// What the generic odometry sensor needs from a model.
trait OdometryPluginModel: Send + 'static {
    /// The measurement payload on the channel.
    type Payload: core::any::Any + core::fmt::Debug;
    /// The motion since the previous payload.
    type Reading;
    /// The reading a payload gives (`None` when it only anchors, e.g. the first logged pose).
    fn reading(&mut self, payload: &Self::Payload) -> Result<Option<Self::Reading>, OdometryError>;
    fn between(&self, a: Key, b: Key, r: &Self::Reading) -> Result<OdometryFactor, OdometryError>;
    fn predict(&self, prev: &SE2, r: &Self::Reading) -> SE2;
}

/// The reading of a model whose payload is already the motion since the previous one.
macro_rules! reading_is_payload {
    () => {
        fn reading(
            &mut self,
            payload: &Self::Payload,
        ) -> Result<Option<Self::Reading>, OdometryError> {
            Ok(Some(*payload))
        }
    };
}

impl OdometryPluginModel for DiffDrive {
    type Payload = WheelReading;
    type Reading = WheelReading;
    reading_is_payload!();
    fn between(&self, a: Key, b: Key, r: &WheelReading) -> Result<OdometryFactor, OdometryError> {
        self.between_factor(a, b, r)
    }
    fn predict(&self, prev: &SE2, r: &WheelReading) -> SE2 {
        self.predict_state(prev, r)
    }
}

impl OdometryPluginModel for SkidSteer {
    type Payload = WheelReading;
    type Reading = WheelReading;
    reading_is_payload!();
    fn between(&self, a: Key, b: Key, r: &WheelReading) -> Result<OdometryFactor, OdometryError> {
        self.between_factor(a, b, r)
    }
    fn predict(&self, prev: &SE2, r: &WheelReading) -> SE2 {
        self.predict_state(prev, r)
    }
}

impl OdometryPluginModel for Ackermann {
    type Payload = AckermannReading;
    type Reading = AckermannReading;
    reading_is_payload!();
    fn between(
        &self,
        a: Key,
        b: Key,
        r: &AckermannReading,
    ) -> Result<OdometryFactor, OdometryError> {
        self.between_factor(a, b, r)
    }
    fn predict(&self, prev: &SE2, r: &AckermannReading) -> SE2 {
        self.predict_state(prev, r)
    }
}

/// [`LoggedPoseOdometry`] with the previous logged pose it differences against.
struct LoggedPoseModel {
    model: LoggedPoseOdometry,
    previous: Option<SE2>,
}

impl OdometryPluginModel for LoggedPoseModel {
    type Payload = OdometryPose;
    type Reading = Pose2;
    fn reading(&mut self, payload: &OdometryPose) -> Result<Option<Pose2>, OdometryError> {
        let increment = match &self.previous {
            None => None,
            Some(prev) => Some(LoggedPoseOdometry::increment_between(prev, &payload.pose)?),
        };
        self.previous = Some(payload.pose);
        Ok(increment)
    }
    fn between(&self, a: Key, b: Key, r: &Pose2) -> Result<OdometryFactor, OdometryError> {
        self.model.between_factor(a, b, r)
    }
    fn predict(&self, prev: &SE2, r: &Pose2) -> SE2 {
        predict_state(prev, r)
    }
}

/// [`LoggedPoseOdometry`] over the dead-reckoned poses of an INS ([`InsPose`], Balakirsky et
/// al., eqs. 1-4), projected on the plane: `(x, y, yaw)`.
struct InsPoseModel {
    model: LoggedPoseOdometry,
    previous: Option<SE2>,
}

impl OdometryPluginModel for InsPoseModel {
    type Payload = InsPose;
    type Reading = Pose2;
    fn reading(&mut self, payload: &InsPose) -> Result<Option<Pose2>, OdometryError> {
        let pose = SE2::new(payload.position.x, payload.position.y, payload.attitude.z);
        let increment = match &self.previous {
            None => None,
            Some(prev) => Some(LoggedPoseOdometry::increment_between(prev, &pose)?),
        };
        self.previous = Some(pose);
        Ok(increment)
    }
    fn between(&self, a: Key, b: Key, r: &Pose2) -> Result<OdometryFactor, OdometryError> {
        self.model.between_factor(a, b, r)
    }
    fn predict(&self, prev: &SE2, r: &Pose2) -> SE2 {
        predict_state(prev, r)
    }
}

/// The runtime sensor shared by the odometry plugins.
struct OdometrySensor<M> {
    id: String,
    channel: String,
    model: M,
    last: Option<Key>,
    dead_reckoned: SE2,
    /// The estimated translation scale (`scale_state`), if any.
    scale: Option<StateRef>,
}

impl<M: OdometryPluginModel> OdometrySensor<M> {
    /// The sensor `id` on `channel`; `scale_state` is validated (a non-empty name).
    fn build(
        ctx: &BuildContext,
        id: &str,
        channel: &Option<String>,
        scale_state: &Option<String>,
        model: M,
    ) -> Result<Box<dyn Sensor>, ConfigError> {
        let scale = match scale_state.as_deref() {
            Some("") => {
                return Err(ctx.invalid(
                    "scale_state",
                    "the name of a state declared in [estimator] augment",
                ));
            }
            Some(name) => Some(StateRef::new(id, "scale_state", name, 1)),
            None => None,
        };
        Ok(Box::new(Self {
            id: id.to_owned(),
            channel: channel.clone().unwrap_or_else(|| id.to_owned()),
            model,
            last: None,
            dead_reckoned: SE2::identity(),
            scale,
        }))
    }
}

impl<M: OdometryPluginModel> Sensor for OdometrySensor<M> {
    fn id(&self) -> &str {
        &self.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == self.channel && m.payload.is::<M::Payload>()
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let payload = m.payload_as::<M::Payload>().ok_or_else(|| {
            SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}` expects a {} payload, got {}",
                    self.id,
                    core::any::type_name::<M::Payload>(),
                    m.payload.type_name()
                ),
            )
        })?;
        let reading = self
            .model
            .reading(payload)
            .map_err(|e| SensorError::data(&m.origin, e.to_string()))?;
        let scale = match &self.scale {
            Some(s) => Some(
                s.current::<1>(ctx.current())
                    .map_err(|e| SensorError::data(&m.origin, e.to_string()))?
                    .0[0],
            ),
            None => None,
        };
        let key = ctx.state_at(m.stamp);
        let mut out = SensorOutput::new();
        match (self.last, reading) {
            (None, _) => {
                if !ctx.current().contains(key) {
                    out = out.with_initial(key, Box::new(Erased(SE2::identity())));
                }
                if let Ok(x) = ctx.current().get::<SE2, 3>(key) {
                    self.dead_reckoned = *x;
                }
            }
            (Some(prev), _) if prev == key => return Ok(out),
            // No motion to report (the model re-anchored): the chain continues from here.
            (Some(_), None) => {}
            (Some(prev), Some(reading)) => {
                let factor = self
                    .model
                    .between(prev, key, &reading)
                    .map_err(|e| match e {
                        OdometryError::NonFiniteReading { .. } => {
                            SensorError::data(&m.origin, e.to_string())
                        }
                        other => SensorError::Failed(format!("sensor `{}`: {other}", self.id)),
                    })?;
                let base = ctx
                    .current()
                    .get::<SE2, 3>(prev)
                    .copied()
                    .unwrap_or(self.dead_reckoned);
                let mut guess = self.model.predict(&base, &reading);
                self.dead_reckoned = self.model.predict(&self.dead_reckoned, &reading);
                if let (Some(state), Some(s)) = (&self.scale, scale) {
                    let failed = |e: &dyn core::fmt::Display| {
                        SensorError::Failed(format!("sensor `{}`: {e}", self.id))
                    };
                    let noise = Gaussian::from_covariance(&factor.noise().covariance())
                        .map_err(|e| failed(&e))?;
                    let scaled = ScaledOdometryFactor::new(
                        *factor.residual().measured(),
                        prev,
                        key,
                        state.key,
                        Box::new(noise),
                    )
                    .map_err(|e| failed(&e))?;
                    guess = base.compose(&scaled.scaled(s));
                    out.factors.push(Box::new(scaled));
                } else {
                    out = out.with_factor(factor);
                }
                out = out.with_initial(key, Box::new(Erased(guess)));
            }
        }
        self.last = Some(key);
        Ok(out)
    }
}

fn invalid(ctx: &BuildContext, e: &OdometryError) -> ConfigError {
    match e {
        OdometryError::NonPositiveParameter { name, value } => {
            ctx.invalid(name, format!("a finite positive number, got {value}"))
        }
        OdometryError::InvalidNoise { name, value } => {
            ctx.invalid(name, format!("a finite non-negative number, got {value}"))
        }
        other => ctx.invalid("", other.to_string()),
    }
}

/// Config of the `diff_drive_odometry` sensor (differential drive, [`DiffDrive`]).
///
/// ```toml
/// [[sensors]]
/// type = "diff_drive_odometry"
/// id = "wheels"
/// wheel_base = 0.33
/// covariance = "exact_moments"    # or "linearised"
/// noise = { per_metre = 1e-4, floor = 1e-3 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffDriveOdometryConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel of the [`WheelReading`] payloads (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The name of an estimated translation-scale state (`[estimator] augment`, dim 1): the
    /// increments become scale-aware factors over it (see the [module docs](self)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_state: Option<String>,
    /// Wheel separation b (m).
    pub wheel_base: f64,
    /// `"exact_moments"` (default) or `"linearised"`.
    #[serde(default)]
    pub covariance: CovarianceMode,
    /// `"midpoint"` (default) or `"euler"`.
    #[serde(default)]
    pub integration: Integration,
    /// Noise of both wheels (unless overridden per wheel).
    #[serde(default)]
    pub noise: WheelNoise,
    /// Noise of the right wheel, if different.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_right: Option<WheelNoise>,
    /// Noise of the left wheel, if different.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_left: Option<WheelNoise>,
    /// Standard deviation added to each component of the factor noise (m, rad).
    #[serde(default = "default_factor_floor")]
    pub factor_floor: f64,
}

impl DiffDriveOdometryConfig {
    /// The model this config describes.
    pub fn model(&self) -> Result<DiffDrive, OdometryError> {
        let model = DiffDrive {
            wheel_base: self.wheel_base,
            noise_right: self.noise_right.unwrap_or(self.noise),
            noise_left: self.noise_left.unwrap_or(self.noise),
            integration: self.integration,
            covariance: self.covariance,
            factor_floor: self.factor_floor,
        };
        model.validate()?;
        Ok(model)
    }
}

#[typetag::serde(name = "diff_drive_odometry")]
impl SensorConfig for DiffDriveOdometryConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let model = self.model().map_err(|e| invalid(ctx, &e))?;
        OdometrySensor::build(ctx, &self.id, &self.channel, &self.scale_state, model)
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    DiffDriveOdometryConfig,
    "Differential-drive wheel odometry: between factors with exact-moments (Mirats Tur) or linearised covariance",
    example = DiffDriveOdometryConfig {
        id: "wheels".into(),
        channel: None,
        scale_state: None,
        wheel_base: 0.33,
        covariance: CovarianceMode::ExactMoments,
        integration: Integration::Midpoint,
        noise: WheelNoise {
            per_metre: 1e-4,
            floor: 1e-3
        },
        noise_right: None,
        noise_left: None,
        factor_floor: DEFAULT_FACTOR_FLOOR,
    }
);

/// Config of the `skid_steer_odometry` sensor ([`SkidSteer`], Balakirsky et al. eq. 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkidSteerOdometryConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel of the [`WheelReading`] payloads (track displacements; defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The name of an estimated translation-scale state (`[estimator] augment`, dim 1): the
    /// increments become scale-aware factors over it (see the [module docs](self)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_state: Option<String>,
    /// Effective track separation ℓ (m).
    pub track: f64,
    /// Noise of both tracks (unless overridden per track).
    #[serde(default)]
    pub noise: WheelNoise,
    /// Noise of the right track, if different.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_right: Option<WheelNoise>,
    /// Noise of the left track, if different.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_left: Option<WheelNoise>,
    /// Standard deviation added to each component of the factor noise (m, rad).
    #[serde(default = "default_factor_floor")]
    pub factor_floor: f64,
}

impl SkidSteerOdometryConfig {
    /// The model this config describes.
    pub fn model(&self) -> Result<SkidSteer, OdometryError> {
        let model = SkidSteer {
            track: self.track,
            noise_right: self.noise_right.unwrap_or(self.noise),
            noise_left: self.noise_left.unwrap_or(self.noise),
            factor_floor: self.factor_floor,
        };
        model.validate()?;
        Ok(model)
    }
}

#[typetag::serde(name = "skid_steer_odometry")]
impl SensorConfig for SkidSteerOdometryConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let model = self.model().map_err(|e| invalid(ctx, &e))?;
        OdometrySensor::build(ctx, &self.id, &self.channel, &self.scale_state, model)
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    SkidSteerOdometryConfig,
    "Skid-steer (tracked) odometry from track displacements (Balakirsky eq. 5), linearised covariance",
    example = SkidSteerOdometryConfig {
        id: "tracks".into(),
        channel: None,
        scale_state: None,
        track: 0.55,
        noise: WheelNoise {
            per_metre: 4e-4,
            floor: 2e-3
        },
        noise_right: None,
        noise_left: None,
        factor_floor: DEFAULT_FACTOR_FLOOR,
    }
);

/// Config of the `ackermann_odometry` sensor ([`Ackermann`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AckermannOdometryConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel of the [`AckermannReading`] payloads (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The name of an estimated translation-scale state (`[estimator] augment`, dim 1): the
    /// increments become scale-aware factors over it (see the [module docs](self)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_state: Option<String>,
    /// Wheelbase L (m).
    pub wheelbase: f64,
    /// Standard deviation of the speed (m/s).
    pub sigma_speed: f64,
    /// Standard deviation of the steering angle (rad).
    pub sigma_steering: f64,
    /// Standard deviation added to each component of the factor noise (m, rad).
    #[serde(default = "default_factor_floor")]
    pub factor_floor: f64,
}

impl AckermannOdometryConfig {
    /// The model this config describes.
    pub fn model(&self) -> Result<Ackermann, OdometryError> {
        let mut model = Ackermann::new(self.wheelbase, self.sigma_speed, self.sigma_steering)?;
        model.factor_floor = self.factor_floor;
        model.validate()?;
        Ok(model)
    }
}

#[typetag::serde(name = "ackermann_odometry")]
impl SensorConfig for AckermannOdometryConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let model = self.model().map_err(|e| invalid(ctx, &e))?;
        OdometrySensor::build(ctx, &self.id, &self.channel, &self.scale_state, model)
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    AckermannOdometryConfig,
    "Ackermann / bicycle odometry from speed and steering angle (exact arc), linearised covariance",
    example = AckermannOdometryConfig {
        id: "car".into(),
        channel: None,
        scale_state: None,
        wheelbase: 2.7,
        sigma_speed: 0.05,
        sigma_steering: 0.01,
        factor_floor: DEFAULT_FACTOR_FLOOR,
    }
);

/// Config of the `logged_pose_odometry` sensor: between factors from consecutive logged
/// odometry poses ([`OdometryPose`], e.g. carmen `ODOM` lines or a CSV `pose` payload) with the
/// odometry motion model of Thrun et al. (2005) ([`LoggedPoseOdometry`]).
///
/// ```toml
/// [[sensors]]
/// type = "logged_pose_odometry"
/// id = "odom"
/// noise = { rot_from_rot = 0.01, rot_from_trans = 0.001, trans_from_trans = 0.01, trans_from_rot = 0.001 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggedPoseOdometryConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel of the [`OdometryPose`] payloads (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The name of an estimated translation-scale state (`[estimator] augment`, dim 1): the
    /// increments become scale-aware factors over it (see the [module docs](self)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_state: Option<String>,
    /// The motion noise `α₁ … α₄`.
    pub noise: MotionNoise,
    /// Standard deviation added to each component of the factor noise (m, rad).
    #[serde(default = "default_factor_floor")]
    pub factor_floor: f64,
}

impl LoggedPoseOdometryConfig {
    /// The model this config describes.
    ///
    /// # Errors
    /// [`OdometryError::InvalidNoise`] for a negative or non-finite parameter.
    pub fn model(&self) -> Result<LoggedPoseOdometry, OdometryError> {
        let model = LoggedPoseOdometry {
            noise: self.noise,
            factor_floor: self.factor_floor,
        };
        model.validate()?;
        Ok(model)
    }
}

#[typetag::serde(name = "logged_pose_odometry")]
impl SensorConfig for LoggedPoseOdometryConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let model = self.model().map_err(|e| invalid(ctx, &e))?;
        OdometrySensor::build(
            ctx,
            &self.id,
            &self.channel,
            &self.scale_state,
            LoggedPoseModel {
                model,
                previous: None,
            },
        )
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    LoggedPoseOdometryConfig,
    "Odometry from logged poses (carmen ODOM, CSV): between factors with the Thrun et al. (2005) motion model",
    example = LoggedPoseOdometryConfig {
        id: "odom".into(),
        channel: None,
        scale_state: None,
        noise: MotionNoise {
            rot_from_rot: 0.01,
            rot_from_trans: 0.001,
            trans_from_trans: 0.01,
            trans_from_rot: 0.001,
        },
        factor_floor: DEFAULT_FACTOR_FLOOR,
    }
);

/// Config of the `ins_odometry` sensor: the dead-reckoned [`InsPose`]s of an INS (the simulated
/// INS of Balakirsky et al., eqs. 1-4, see [`crate::ins`]) as between factors of their planar
/// increments `(x, y, yaw)`, with the motion model of [`LoggedPoseOdometry`] (Thrun et al. 2005,
/// Table 5.6) as their noise. For the multiplicative INS errors `G(μ, σ)` of eqs. 2-3,
/// `rot_from_rot = σ_rate²` and `trans_from_trans = σ_distance² + (μ_distance − 1)²` (the bias as
/// a per-step variance) describe one step; the INS has no rotation noise from translation.
///
/// ```toml
/// [[sensors]]
/// type = "ins_odometry"
/// id = "ins"
/// noise = { rot_from_rot = 4e-4, rot_from_trans = 0.0, trans_from_trans = 2.6e-3, trans_from_rot = 0.0 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InsOdometryConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel of the [`InsPose`] payloads (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The motion noise `α₁ … α₄`.
    pub noise: MotionNoise,
    /// Standard deviation added to each component of the factor noise (m, rad).
    #[serde(default = "default_factor_floor")]
    pub factor_floor: f64,
}

#[typetag::serde(name = "ins_odometry")]
impl SensorConfig for InsOdometryConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let model = LoggedPoseOdometry {
            noise: self.noise,
            factor_floor: self.factor_floor,
        };
        model.validate().map_err(|e| invalid(ctx, &e))?;
        OdometrySensor::build(
            ctx,
            &self.id,
            &self.channel,
            &None,
            InsPoseModel {
                model,
                previous: None,
            },
        )
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    InsOdometryConfig,
    "INS dead reckoning (Balakirsky et al. eqs. 1-4 poses): between factors of the planar increments with the Thrun et al. (2005) motion model",
    example = InsOdometryConfig {
        id: "ins".into(),
        channel: None,
        noise: MotionNoise {
            rot_from_rot: 4e-4,
            rot_from_trans: 0.0,
            trans_from_trans: 2.6e-3,
            trans_from_rot: 0.0,
        },
        factor_floor: DEFAULT_FACTOR_FLOOR,
    }
);
