//! The `gnss` sensor plugin: GNSS fixes ([`GnssFix`], WGS-84) or local positions
//! ([`PositionEnu`]) → position factors on the state at the fix's stamp.
//!
//! ```toml
//! [[sensors]]
//! type = "gnss"
//! id = "dgps"
//! channel = "gps"                                   # default: the id
//! noise = { kind = "gauss_markov", sigma = 0.4, tau = 30.0 }   # or { kind = "white", sigma = 0.9 }
//! lever_arm = [0.0, 0.0, 0.5]                       # antenna in the body frame [m]
//! datum = { lat = 42.375812, lon = -71.147395, alt = 7.3 }     # optional [deg, deg, m]
//! gate = { chi2 = 11.34 }                           # optional
//! state = "se2"                                     # or "se3", "imu"
//! withhold = [[610.0, 640.0]]                       # optional: artificial outages [s]
//! ```
//!
//! - Datum: from config, else the first valid fix (reported once on stderr); see [`Datum`].
//! - Covariance: the fix's own when it reports one (`use_reported_covariance`, default true),
//!   else `diag(σ², σ², σ_up²)` (`sigma_up` defaults to `2σ`). With `state = "se2"` only east
//!   and north are used.
//! - `white`: one unary [`GnssPositionResidual`] factor per fix.
//! - `gauss_markov`: the first fix gives a unary factor of variance σ², every later fix a binary
//!   [`GnssGaussMarkovResidual`] factor with its predecessor, of variance `σ² (1 − ρ²)`,
//!   `ρ = e^{−Δt/τ}` — the exact whitening of first-order Gauss-Markov errors (see
//!   [`super::factor`]). The config sigmas apply (a reported covariance is ignored, since the
//!   process is stationary by assumption).
//! - Gate: when the estimator already has the state, a fix whose `rᵀ C⁻¹ r` (`r = h(X̂) − z`,
//!   measurement covariance only: the context exposes no state covariance) exceeds `chi2` is
//!   dropped; the Gauss-Markov chain then links the next fix to the last accepted one.
//! - Initial guess for a new state: antenna position minus the rotated lever arm, with the
//!   heading of the newest state estimated before the fix (0 if none).
//! - `state = "imu"`: the fix constrains the position of an IMU navigation state
//!   ([`NavState`], the `imu` sensor's chain) and never creates a state (a state the IMU chain
//!   does not reach would have no motion factor). It goes on the newest state, which the `imu`
//!   sensor created at most one `period` before the fix, predicted to the fix's stamp at the
//!   state's velocity with the lever arm rotated by its attitude: `h(X) = p + v Δt + R l`,
//!   `Δt = t_fix − t_state` ([`AntennaPose::antenna_after`]). With `attach_within > 0` a fix
//!   further than that from the newest state is dropped; fixes before the first IMU state are
//!   dropped too (both counted by [`GnssSensor::unattached`], reported once on stderr).
//!   Gauss-Markov factors link the states of consecutive fixes, which a filter has usually
//!   marginalised: with the EKF use `white` noise, with a `bias_state` for coloured errors;
//!   either with the graph.
//! - `lever_arm_state = "gnss_lever_arm"` (planar states, white noise): the lever arm is not
//!   configured but estimated, the `Rⁿ` state (dim 2) of that name which the estimator declares
//!   (`[estimator] augment = [{ name = "gnss_lever_arm", dim = 2, prior = [0.0, 0.0],
//!   sigma = [0.5] }]`, the `ekf` and `ukf` estimators): each fix is a binary factor
//!   [`LeverArmGnssResidual`] over `(X, l)` (name `gnss_lever_arm`), and the gate and the
//!   initial guess use the current estimate `l̂`. A name the estimator does not declare stops the
//!   run at the first fix with [`AugmentedStateError`](crate::augmented::AugmentedStateError).
//! - `withhold = [[t0, t1], ...]`: artificial outages for an evaluation without ground truth. A
//!   fix with `t0 ≤ stamp ≤ t1` adds nothing (no factor, no state) and is recorded, in this
//!   sensor's ENU datum with its lever arm, as a [`WithheldPosition`]
//!   ([`SensorContext::withhold`]); the `fix_evaluation` output reports the estimate's error at
//!   these fixes per outage and outage length. (A source's own `withhold` moves the fixes to
//!   another channel instead, hiding them from every sensor.)
//! - `bias_state = "gnss_bias"` (white noise; any `state`): Gauss-Markov errors in a filter.
//!   The coloured part `b` of the error is the estimator's augmented state of that name, a
//!   first-order Gauss-Markov process (`[estimator] augment = [{ name = "gnss_bias", dim = 2,
//!   prior = [0.0, 0.0], sigma = [0.4], gauss_markov = { tau = 30.0 } }]`, dim 2 for
//!   `state = "se2"`, 3 for `"se3"` and `"imu"`; the shaping-filter augmentation, see
//!   `estimate_fusion`'s `augment`): each fix is a binary factor
//!   [`GnssBiasResidual`](crate::augmented::GnssBiasResidual) over `(X, b)`, `r = h(X) + b − z`
//!   (name `gnss_bias`), and `noise` (or the fix's reported covariance) is only the white
//!   receiver part, which must be positive. The gate and the initial guess use the current
//!   estimate `b̂` (the gate's `C` is then only the white part: gate in the estimator, whose
//!   innovation covariance includes the state's and the bias's). This is what a filter can
//!   use where the `gauss_markov` kind's factors, which link the previous fix's (marginalised)
//!   state, fail. `bias_state` with
//!   `noise.kind = "gauss_markov"` is a config error (field `bias_state`): the coloured error
//!   would be modelled twice, by the state and by the chained factors; so is `bias_state` with
//!   `lever_arm_state`. A name the estimator does not declare, or declares with another dim,
//!   stops the run at the first fix with
//!   [`AugmentedStateError`](crate::augmented::AugmentedStateError).

use estimate_core::{
    BinaryFactor, BuildContext, ConfigError, Factor, Gaussian, Key, Measurement, Sensor,
    SensorConfig, SensorContext, SensorError, SensorOutput, UnaryFactor, WithheldPosition,
    submit_plugin,
};
use estimate_manifold::{Erased, LieGroup, SE2, SE3, SO3};
use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::factor::{AntennaPose, GnssGaussMarkovResidual, GnssPositionResidual};
use super::{Datum, DatumSource, GaussMarkov, GnssFix, PositionEnu};
use crate::augmented::{GnssBiasResidual, LeverArmGnssResidual, StateRef};
use crate::geodesy::Geodetic;
use crate::imu::NavState;

/// The noise model of a GNSS sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GnssNoiseKind {
    /// Independent errors from fix to fix.
    #[default]
    White,
    /// First-order Gauss-Markov (coloured) errors with correlation time `tau`.
    GaussMarkov,
}

/// `noise = { kind, sigma, tau, sigma_up }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssNoiseConfig {
    /// `"white"` or `"gauss_markov"`.
    pub kind: GnssNoiseKind,
    /// Horizontal standard deviation σ [m].
    pub sigma: f64,
    /// Correlation time τ [s] (required for `gauss_markov`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    /// Vertical standard deviation [m] (default 2σ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_up: Option<f64>,
}

/// `datum = { lat, lon, alt }` in degrees and metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatumConfig {
    /// Latitude [deg].
    pub lat: f64,
    /// Longitude [deg].
    pub lon: f64,
    /// Ellipsoidal height [m].
    #[serde(default)]
    pub alt: f64,
}

/// `gate = { chi2 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateConfig {
    /// Threshold on the squared Mahalanobis distance (e.g. 11.34 = χ²₃ at 99 %).
    pub chi2: f64,
}

/// The state type the factors are written on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GnssStateKind {
    /// Planar SE(2) states; east/north are used.
    #[default]
    Se2,
    /// SE(3) states; east/north/up are used.
    Se3,
    /// IMU navigation states ([`NavState`]): the newest one, extrapolated to the fix.
    Imu,
}

fn default_true() -> bool {
    true
}

/// Config of the `gnss` sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// Noise model.
    pub noise: GnssNoiseConfig,
    /// Antenna position in the body frame [m].
    #[serde(default)]
    pub lever_arm: [f64; 3],
    /// ENU datum; default: the first valid fix.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub datum: Option<DatumConfig>,
    /// Innovation gate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate: Option<GateConfig>,
    /// `"se2"` (default), `"se3"` or `"imu"`.
    #[serde(default)]
    pub state: GnssStateKind,
    /// Use a fix's reported covariance when it has one (white noise only).
    #[serde(default = "default_true")]
    pub use_reported_covariance: bool,
    /// Apply a fix to the newest state when that state is at most this many seconds older than
    /// the fix, instead of creating a state at the fix's own stamp (default `0`: never). For
    /// odometry that cannot split its increments at fixes (logged poses at a fixed rate): a
    /// filter then sees one chain of odometry states. The position error this makes is at most
    /// the speed times the tolerance (0.1 m at 1 m/s for 10 Hz odometry and `0.1`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub attach_within: f64,
    /// The name of an estimated lever-arm state (`[estimator] augment`, dim 2), replacing
    /// `lever_arm` (see the [module docs](self)); `state = "se2"` and white noise only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever_arm_state: Option<String>,
    /// Intervals `[t0, t1]` (fix stamps, seconds) whose fixes are withheld from the estimator and
    /// recorded for the `fix_evaluation` output (see the [module docs](self)).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub withhold: Vec<[f64; 2]>,
    /// The name of an estimated coloured-error state (`[estimator] augment`, a Gauss-Markov
    /// state of dim 2 for `state = "se2"`, 3 otherwise): the fix is `z = h(X) + b + v`, `noise`
    /// its white part (see the [module docs](self)); `noise.kind = "white"` only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias_state: Option<String>,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl GnssConfig {
    fn validate(&self, ctx: &BuildContext) -> Result<(), ConfigError> {
        let n = &self.noise;
        if !(n.sigma.is_finite() && n.sigma > 0.0) {
            return Err(ctx.invalid(
                "noise.sigma",
                format!("a finite positive number, got {}", n.sigma),
            ));
        }
        if let Some(s) = n.sigma_up {
            if !(s.is_finite() && s > 0.0) {
                return Err(ctx.invalid(
                    "noise.sigma_up",
                    format!("a finite positive number, got {s}"),
                ));
            }
        }
        match (n.kind, n.tau) {
            (GnssNoiseKind::GaussMarkov, Some(t)) if t.is_finite() && t > 0.0 => {}
            (GnssNoiseKind::GaussMarkov, t) => {
                return Err(ctx.invalid("noise.tau", format!("a finite positive correlation time [s] for kind = \"gauss_markov\", got {t:?}")));
            }
            _ => {}
        }
        if self.lever_arm.iter().any(|v| !v.is_finite()) {
            return Err(ctx.invalid("lever_arm", "three finite numbers [m]"));
        }
        if !(self.attach_within.is_finite() && self.attach_within >= 0.0) {
            return Err(ctx.invalid(
                "attach_within",
                format!("a finite non-negative time [s], got {}", self.attach_within),
            ));
        }
        if let Some(name) = &self.lever_arm_state {
            if name.is_empty() {
                return Err(ctx.invalid(
                    "lever_arm_state",
                    "the name of a state declared in [estimator] augment",
                ));
            }
            if self.state != GnssStateKind::Se2 || n.kind != GnssNoiseKind::White {
                return Err(ctx.invalid(
                    "lever_arm_state",
                    "state = \"se2\" and noise.kind = \"white\" (the estimated lever arm is planar)",
                ));
            }
            if self.lever_arm[..2].iter().any(|v| *v != 0.0) {
                return Err(ctx.invalid(
                    "lever_arm",
                    "no horizontal lever arm with lever_arm_state (its prior is the augmented \
                     state's, in [estimator] augment)",
                ));
            }
        }
        if let Some((i, w)) = self
            .withhold
            .iter()
            .enumerate()
            .find(|(_, w)| !(w[0].is_finite() && w[1].is_finite() && w[0] < w[1]))
        {
            return Err(ctx.invalid(
                &format!("withhold[{i}]"),
                format!("an interval [t0, t1] of finite stamps with t0 < t1, got {w:?}"),
            ));
        }
        if let Some(name) = &self.bias_state {
            if name.is_empty() {
                return Err(ctx.invalid(
                    "bias_state",
                    "the name of a state declared in [estimator] augment",
                ));
            }
            if n.kind != GnssNoiseKind::White {
                return Err(ctx.invalid(
                    "bias_state",
                    "noise.kind = \"white\" (with bias_state the coloured part of the error is \
                     the estimated state, its sigma and tau those of its `gauss_markov` in \
                     [estimator] augment, and `noise` is the white receiver part; \
                     kind = \"gauss_markov\" would model the coloured error twice)",
                ));
            }
            if self.lever_arm_state.is_some() {
                return Err(ctx.invalid(
                    "bias_state",
                    "no lever_arm_state with bias_state (one estimated state per fix: configure \
                     `lever_arm` with the bias)",
                ));
            }
        }
        if let Some(g) = self.gate {
            if !(g.chi2.is_finite() && g.chi2 > 0.0) {
                return Err(ctx.invalid(
                    "gate.chi2",
                    format!("a finite positive threshold, got {}", g.chi2),
                ));
            }
        }
        Ok(())
    }
}

/// The pose state of a fix at `stamp` (the newest state when it is at most `within` seconds
/// older, else the state at the fix's stamp), and then the newest state *before* this call
/// (whose estimated heading the initial guess takes). The newest state is read first: once
/// [`SensorContext::state_at`] has created the fix's state, that state is the newest and has no
/// estimate yet.
fn pose_target(ctx: &mut SensorContext<'_>, stamp: f64, within: f64) -> (Key, Option<Key>) {
    let latest = ctx.latest_state();
    let key = match latest {
        Some((t, key)) if t <= stamp && stamp - t <= within => key,
        _ => ctx.state_at(stamp),
    };
    (key, latest.map(|(_, k)| k))
}

#[derive(Debug, Clone, Copy)]
struct LastFix {
    key: Key,
    stamp: f64,
    z: Vector3<f64>,
    /// The fix's stamp minus its state's.
    dt: f64,
}

/// The runtime `gnss` sensor.
#[derive(Debug)]
pub struct GnssSensor {
    config: GnssConfig,
    channel: String,
    datum: Datum,
    last: Option<LastFix>,
    rejected: usize,
    unattached: usize,
    /// The estimated lever arm (`lever_arm_state`), if any.
    lever_state: Option<StateRef>,
    /// The estimated coloured error (`bias_state`), if any.
    bias_state: Option<StateRef>,
}

impl GnssSensor {
    /// The sensor for a config (validated by [`SensorConfig::build`]).
    pub fn new(config: GnssConfig, datum: Datum) -> Self {
        let channel = config.channel.clone().unwrap_or_else(|| config.id.clone());
        let lever_state = config
            .lever_arm_state
            .as_deref()
            .map(|name| StateRef::new(&config.id, "lever_arm_state", name, 2));
        let bias_dim = if config.state == GnssStateKind::Se2 {
            2
        } else {
            3
        };
        let bias_state = config
            .bias_state
            .as_deref()
            .map(|name| StateRef::new(&config.id, "bias_state", name, bias_dim));
        Self {
            config,
            channel,
            datum,
            last: None,
            rejected: 0,
            unattached: 0,
            lever_state,
            bias_state,
        }
    }

    /// The datum in force (unset until the first fix when not configured).
    pub fn datum(&self) -> &Datum {
        &self.datum
    }

    /// How many fixes the gate has rejected.
    pub fn rejected(&self) -> usize {
        self.rejected
    }

    /// How many fixes (`state = "imu"`) found no IMU state to attach to.
    pub fn unattached(&self) -> usize {
        self.unattached
    }

    /// A fix on the newest IMU state, extrapolated from its stamp (see the module docs).
    fn on_imu_state(
        &mut self,
        stamp: f64,
        z: Vector3<f64>,
        cov: Matrix3<f64>,
        ctx: &SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let within = self.config.attach_within;
        let target = ctx
            .latest_state()
            .filter(|(ts, _)| within == 0.0 || (stamp - ts).abs() <= within)
            .and_then(|(ts, key)| {
                let x = *ctx.current().get::<NavState, 15>(key).ok()?;
                Some((ts, key, x))
            });
        let Some((ts, key, x)) = target else {
            if self.unattached == 0 {
                eprintln!(
                    "sensor `{}`: fix at t = {stamp} s has no IMU state to attach to{} (dropped;                      later ones are counted silently)",
                    self.config.id,
                    if within > 0.0 {
                        format!(" within attach_within = {within} s")
                    } else {
                        String::new()
                    }
                );
            }
            self.unattached += 1;
            return Ok(SensorOutput::new());
        };
        // The state has a value, so the guess (that value) is not used.
        let lever = Vector3::from(self.config.lever_arm);
        self.factors::<NavState, 15, 3>(key, (stamp, stamp - ts), (z, cov), lever, ctx, |_, _| x)
    }

    fn config_covariance(&self) -> Matrix3<f64> {
        let s = self.config.noise.sigma;
        let u = self.config.noise.sigma_up.unwrap_or(2.0 * s);
        Matrix3::from_diagonal(&Vector3::new(s * s, s * s, u * u))
    }

    /// ENU position and covariance of a measurement.
    fn measurement(
        &mut self,
        m: &Measurement,
    ) -> Result<(Vector3<f64>, Option<Matrix3<f64>>), SensorError> {
        if let Some(fix) = m.payload_as::<GnssFix>() {
            if !fix.is_valid() {
                return Err(SensorError::data(
                    &m.origin,
                    format!("invalid GNSS fix lat {} lon {}", fix.lat, fix.lon),
                ));
            }
            if !self.datum.is_set() {
                let g = fix.geodetic();
                let origin = if fix.has_alt() {
                    g
                } else {
                    Geodetic::new(g.lat, g.lon, 0.0)
                };
                if let Some(msg) = self
                    .datum
                    .init_from_fix(origin, m.stamp)
                    .map_err(|e| SensorError::Failed(format!("sensor `{}`: {e}", self.config.id)))?
                {
                    eprintln!("{msg} (sensor `{}`, {})", self.config.id, m.origin);
                }
            }
            let Some(frame) = self.datum.frame() else {
                return Err(SensorError::Failed(format!(
                    "sensor `{}`: datum not set",
                    self.config.id
                )));
            };
            let mut g = fix.geodetic();
            if !fix.has_alt() {
                g.alt = frame.origin().alt;
            }
            return Ok((frame.to_enu(&g), fix.covariance_matrix()));
        }
        if let Some(p) = m.payload_as::<PositionEnu>() {
            if p.enu.iter().any(|v| !v.is_finite()) {
                return Err(SensorError::data(&m.origin, "non-finite ENU position"));
            }
            return Ok((p.enu, p.covariance));
        }
        Err(SensorError::data(
            &m.origin,
            format!(
                "sensor `{}` expects a GnssFix or PositionEnu payload, got {}",
                self.config.id,
                m.payload.type_name()
            ),
        ))
    }

    /// The factor of the fix `(z3, cov3)` at `stamp` of the antenna at `lever3` in the body
    /// frame, `dt` after the state `key` (`state = "imu"`; 0 for pose states).
    fn factors<X, const D: usize, const M: usize>(
        &mut self,
        key: Key,
        (stamp, dt): (f64, f64),
        (z3, cov3): (Vector3<f64>, Matrix3<f64>),
        lever3: Vector3<f64>,
        ctx: &SensorContext<'_>,
        guess: impl Fn(&SVector<f64, M>, &SVector<f64, M>) -> X,
    ) -> Result<SensorOutput, SensorError>
    where
        X: AntennaPose<D, M> + LieGroup<D> + core::fmt::Debug,
    {
        let z: SVector<f64, M> = z3.fixed_rows::<M>(0).into_owned();
        let lever: SVector<f64, M> = lever3.fixed_rows::<M>(0).into_owned();
        let lever_key = self.lever_state.as_ref().map(|s| s.key);
        let cov: SMatrix<f64, M, M> = cov3.fixed_view::<M, M>(0, 0).into_owned();
        let failed = |e: &dyn std::fmt::Display| {
            SensorError::Failed(format!("sensor `{}`: {e}", self.config.id))
        };
        // The estimated coloured error: its key and current estimate `b̂`.
        let bias = match &self.bias_state {
            Some(state) => Some((
                state.key,
                state
                    .current::<M>(ctx.current())
                    .map_err(|e| SensorError::Failed(e.to_string()))?
                    .0,
            )),
            None => None,
        };
        let b_hat = bias.map_or_else(SVector::<f64, M>::zeros, |(_, b)| b);
        // Gate on the current estimate, when there is one.
        if let (Some(g), Ok(x)) = (self.config.gate, ctx.current().get::<X, D>(key)) {
            let r = x.antenna_after(&lever, dt).0 + b_hat - z;
            let d2 = cov.try_inverse().map(|ci| (r.transpose() * ci * r)[(0, 0)]);
            if d2.is_some_and(|d2| d2 > g.chi2) {
                self.rejected += 1;
                return Ok(SensorOutput::new());
            }
        }
        let mut out = SensorOutput::new();
        let previous = self.last.filter(|l| l.key != key);
        let factor: Box<dyn Factor> = match (self.config.noise.kind, previous, lever_key, bias) {
            // An estimated coloured error: validated to white noise and no lever-arm state.
            (_, _, _, Some((b, _))) => {
                let c = DMatrix::from_column_slice(M, M, cov.as_slice());
                let noise = Gaussian::from_covariance(&c).map_err(|e| failed(&e))?;
                let residual = GnssBiasResidual::<X, D, M>::new(z, lever, dt);
                Box::new(
                    BinaryFactor::new(residual, key, b, Box::new(noise)).map_err(|e| failed(&e))?,
                )
            }
            // An estimated lever arm: validated to planar states and white noise.
            (_, _, Some(l), None) => {
                let c = DMatrix::from_column_slice(M, M, cov.as_slice());
                let noise = Gaussian::from_covariance(&c).map_err(|e| failed(&e))?;
                let residual = LeverArmGnssResidual {
                    z: Vector2::new(z[0], z[1]),
                };
                Box::new(
                    BinaryFactor::new(residual, key, l, Box::new(noise)).map_err(|e| failed(&e))?,
                )
            }
            (GnssNoiseKind::GaussMarkov, Some(prev), None, None) => {
                let gm = GaussMarkov::new(1.0, self.config.noise.tau.unwrap_or(0.0));
                let rho = gm.rho(stamp - prev.stamp);
                let scale = 1.0 - rho * rho;
                if scale < 1e-12 {
                    return Ok(out);
                }
                let c = DMatrix::from_column_slice(M, M, (cov * scale).as_slice());
                let noise = Gaussian::from_covariance(&c).map_err(|e| failed(&e))?;
                let zp: SVector<f64, M> = prev.z.fixed_rows::<M>(0).into_owned();
                let residual = GnssGaussMarkovResidual::<X, D, M>::new(zp, z, lever, rho)
                    .with_offsets(prev.dt, dt);
                Box::new(
                    BinaryFactor::new(residual, prev.key, key, Box::new(noise))
                        .map_err(|e| failed(&e))?,
                )
            }
            _ => {
                let c = DMatrix::from_column_slice(M, M, cov.as_slice());
                let noise = Gaussian::from_covariance(&c).map_err(|e| failed(&e))?;
                let residual = GnssPositionResidual::<X, D, M>::new(z, lever).with_offset(dt);
                Box::new(UnaryFactor::new(residual, key, Box::new(noise)).map_err(|e| failed(&e))?)
            }
        };
        out.factors.push(factor);
        if !ctx.current().contains(key) {
            out = out.with_initial(key, Box::new(Erased(guess(&(z - b_hat), &lever))));
        }
        self.last = Some(LastFix {
            key,
            stamp,
            z: z3,
            dt,
        });
        Ok(out)
    }
}

impl Sensor for GnssSensor {
    fn id(&self) -> &str {
        &self.config.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == self.channel && (m.payload.is::<GnssFix>() || m.payload.is::<PositionEnu>())
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let (z, reported) = self.measurement(m)?;
        let cov = match (self.config.noise.kind, reported) {
            (GnssNoiseKind::White, Some(c)) if self.config.use_reported_covariance => c,
            _ => self.config_covariance(),
        };
        let within = self.config.attach_within;
        let mut lever = Vector3::from(self.config.lever_arm);
        if let Some(state) = &self.lever_state {
            let l = state
                .current::<2>(ctx.current())
                .map_err(|e| SensorError::data(&m.origin, e.to_string()))?;
            lever.x = l.0.x;
            lever.y = l.0.y;
        }
        if let Some(&interval) = self
            .config
            .withhold
            .iter()
            .find(|w| w[0] <= m.stamp && m.stamp <= w[1])
        {
            ctx.withhold(WithheldPosition {
                sensor: self.config.id.clone(),
                stamp: m.stamp,
                position: z,
                lever_arm: lever,
                horizontal: self.config.state == GnssStateKind::Se2,
                interval,
            });
            return Ok(SensorOutput::new());
        }
        match self.config.state {
            GnssStateKind::Imu => self.on_imu_state(m.stamp, z, cov, ctx),
            GnssStateKind::Se2 => {
                let (key, latest) = pose_target(ctx, m.stamp, within);
                let heading = latest
                    .and_then(|k| ctx.current().get::<SE2, 3>(k).ok())
                    .map_or(0.0, SE2::theta);
                self.factors::<SE2, 3, 2>(key, (m.stamp, 0.0), (z, cov), lever, ctx, |z, l| {
                    let r = nalgebra::Rotation2::new(heading);
                    let t: Vector2<f64> = z - r * l;
                    SE2::new(t.x, t.y, heading)
                })
            }
            GnssStateKind::Se3 => {
                let (key, latest) = pose_target(ctx, m.stamp, within);
                let rot = latest
                    .and_then(|k| ctx.current().get::<SE3, 6>(k).ok())
                    .map_or_else(SO3::identity, SE3::rotation);
                self.factors::<SE3, 6, 3>(key, (m.stamp, 0.0), (z, cov), lever, ctx, |z, l| {
                    SE3::from_parts(rot, z - rot.matrix() * l)
                })
            }
        }
    }
}

#[typetag::serde(name = "gnss")]
impl SensorConfig for GnssConfig {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        self.validate(ctx)?;
        let datum = match self.datum {
            Some(d) => {
                let mut datum = Datum::unset();
                let msg = datum
                    .set(
                        Geodetic::from_degrees(d.lat, d.lon, d.alt),
                        DatumSource::Config,
                    )
                    .map_err(|e| ctx.invalid("datum", format!("a valid WGS-84 position ({e})")))?;
                eprintln!("{msg} (sensor `{}`)", self.id);
                datum
            }
            None => Datum::unset(),
        };
        Ok(Box::new(GnssSensor::new(self.clone(), datum)))
    }

    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    GnssConfig,
    "GNSS/DGPS position in a local ENU frame (WGS-84 datum, lever arm, white or Gauss-Markov noise, chi2 gate)",
    example = GnssConfig {
        id: "dgps".into(),
        channel: Some("gps".into()),
        noise: GnssNoiseConfig {
            kind: GnssNoiseKind::GaussMarkov,
            sigma: 0.4,
            tau: Some(30.0),
            sigma_up: None,
        },
        lever_arm: [0.0, 0.0, 0.5],
        datum: None,
        gate: Some(GateConfig { chi2: 11.34 }),
        state: GnssStateKind::Se2,
        use_reported_covariance: true,
        attach_within: 0.0,
        lever_arm_state: None,
        withhold: Vec::new(),
        bias_state: None,
    }
);
