//! Laser odometry: scan-to-scan or scan-to-keyframe / local-map matching as a sensor plugin,
//! `type = "laser_odometry"`.
//!
//! Each [`LaserScan`] on the laser channel is matched with the configured
//! [`ScanMatcher`](crate::scan_matching::ScanMatcher) by a [`KeyframeTracker`]: to the previous
//! scan (default), or, with `keyframe_translation` / `keyframe_rotation` set, to the current
//! keyframe or the local map of the last `local_map_keyframes` keyframes (see [`tracker`]), which
//! reduces the drift. The result is the pose of the current scan in the frame of the previous
//! one. A successful match becomes a between factor
//! (`BinaryFactor<BetweenResidual<SE2, 3>, 3, 3, 3>`, named `"laser_odometry"`) from the state at
//! the previous scan's stamp to the state at this scan's stamp, with the matcher's covariance plus
//! a diagonal floor ([`LaserOdometryConfig::covariance_floor`]) as its noise, and the initial guess
//! `X_prev · Z` for the new state (`X_prev` from the estimator's current values, or the sensor's
//! own dead reckoning).
//!
//! When `odom_channel` is set, the sensor also consumes the [`OdometryPose`] payloads of that
//! channel: the relative odometry pose between the two scans (latest odometry pose at or before
//! each scan, a zero-order hold; with `anchor_stale_odometry`, anchored where the odometry last
//! changed so stale readings are not counted twice: [`KeyframeTracker::track_odometry`]) is ICP's
//! initial guess, and the keyframe thresholds (`min_translation`, `min_rotation`) skip scans
//! taken before the odometry moved enough.
//!
//! A typed match failure ([`MatchError`]: degenerate geometry, too few correspondences, no
//! convergence, bad input) never produces a laser factor. The new state gets the odometry-only
//! guess instead (identity increment without odometry), and, only if `fallback_sigma` is set and
//! odometry is available, an odometry between factor named `"laser_odometry_fallback"` with that
//! diagonal noise so a filter can still predict. Failures are counted and reported on stderr
//! (every 1000 scans and when the sensor is dropped).
//!
//! The laser is taken to be at the robot's origin (true for the Freiburg logs, offset 0).

use estimate_core::{
    BetweenResidual, BinaryFactor, BuildContext, ConfigError, Gaussian, Key, Measurement, Sensor,
    SensorConfig, SensorContext, SensorError, SensorOutput, submit_plugin,
};
use estimate_manifold::{Erased, LieGroup, SE2};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::laser::LaserScan;
use crate::readers::OdometryPose;
use crate::scan_matching::{IcpConfig, MatchError};

pub mod tracker;

pub use tracker::{KeyframeTracker, MatcherKind, Tracked, TrackerConfig, transport_covariance};

/// The laser-odometry between factor type.
pub type LaserOdometryFactor = BinaryFactor<BetweenResidual<SE2, 3>, 3, 3, 3>;

fn default_laser_channel() -> String {
    "laser".into()
}

fn one() -> usize {
    1
}

fn default_covariance_floor() -> [f64; 3] {
    DEFAULT_COVARIANCE_FLOOR
}

/// Default [`LaserOdometryConfig::covariance_floor`]: 1 cm, 1 cm, 0.2° (standard deviations).
pub const DEFAULT_COVARIANCE_FLOOR: [f64; 3] = [0.01, 0.01, 0.0035];

/// Config of the `laser_odometry` sensor.
///
/// ```toml
/// [[sensors]]
/// type = "laser_odometry"
/// id = "laser_odometry"
/// channel = "laser"
/// matcher = "point_to_line"        # or "point_to_point"
/// keyframe_translation = 0.5       # scan-to-keyframe: new keyframe after 0.5 m or 0.35 rad
/// keyframe_rotation = 0.35         # (both 0, the default: scan-to-scan)
/// local_map_keyframes = 3          # reference = the last 3 keyframes (default 1)
/// anchor_stale_odometry = false    # true for odometry that repeats stale readings, then jumps
/// odom_channel = "odom"            # optional: ICP initial guess and keyframe test
/// min_translation = 0.0            # skip thresholds [m], [rad] (need odom_channel)
/// min_rotation = 0.0
/// covariance_floor = [0.01, 0.01, 0.0035]
/// icp = { max_iterations = 60 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserOdometryConfig {
    /// Sensor id.
    pub id: String,
    /// Channel of the [`LaserScan`] payloads (default `"laser"`).
    #[serde(default = "default_laser_channel")]
    pub channel: String,
    /// The scan matcher (default `"point_to_line"`).
    #[serde(default)]
    pub matcher: MatcherKind,
    /// ICP options (iterations, tolerances, rejection, degeneracy threshold, ...).
    #[serde(default)]
    pub icp: IcpConfig,
    /// Scan-to-keyframe: a scan this far [m] from the current keyframe becomes the next one
    /// ([`TrackerConfig::keyframe_translation`]); 0 with `keyframe_rotation` 0: scan-to-scan.
    #[serde(default)]
    pub keyframe_translation: f64,
    /// Scan-to-keyframe rotation threshold [rad] ([`TrackerConfig::keyframe_rotation`]).
    #[serde(default)]
    pub keyframe_rotation: f64,
    /// Keyframes in the local map matched against ([`TrackerConfig::local_map_keyframes`]).
    #[serde(default = "one")]
    pub local_map_keyframes: usize,
    /// Anchor the odometry guess where the reading last changed, for stale odometry that
    /// repeats and then jumps ([`TrackerConfig::anchor_stale_odometry`]; default `false`).
    #[serde(default)]
    pub anchor_stale_odometry: bool,
    /// Skipping: with odometry, a scan is matched only once the odometry translated
    /// at least this far [m] (or rotated `min_rotation`) since the previous key scan; other scans
    /// are skipped (no state). 0 (default) matches every scan.
    #[serde(default)]
    pub min_translation: f64,
    /// Skip threshold on rotation [rad], see `min_translation`.
    #[serde(default)]
    pub min_rotation: f64,
    /// Standard deviations (x [m], y [m], θ [rad]) added in quadrature to the matcher's
    /// covariance, so the factor noise is never singular nor absurdly confident.
    #[serde(default = "default_covariance_floor")]
    pub covariance_floor: [f64; 3],
    /// Channel of [`OdometryPose`] payloads, if any (initial guess, keyframes, fallback).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odom_channel: Option<String>,
    /// When set (standard deviations x, y, θ), a failed match with odometry available emits an
    /// odometry between factor with this noise instead of nothing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback_sigma: Option<[f64; 3]>,
}

/// Counts of what the sensor did with the scans.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LaserOdometryCounts {
    /// Scans received.
    pub scans: usize,
    /// Scans matched successfully (one laser factor each).
    pub matched: usize,
    /// Scans skipped by the odometry thresholds (`min_translation`, `min_rotation`).
    pub skipped: usize,
    /// Matched scans that became a new keyframe.
    pub keyframes: usize,
    /// Failures: degenerate geometry.
    pub degenerate: usize,
    /// Failures: too few correspondences.
    pub too_few: usize,
    /// Failures: not converged.
    pub not_converged: usize,
    /// Failures: invalid input (e.g. an empty scan).
    pub invalid: usize,
    /// Odometry fallback factors emitted.
    pub fallback_factors: usize,
}

impl LaserOdometryCounts {
    /// All match failures.
    pub fn failures(&self) -> usize {
        self.degenerate + self.too_few + self.not_converged + self.invalid
    }
}

impl core::fmt::Display for LaserOdometryCounts {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} scans, {} matched ({} keyframes), {} skipped, {} failed (degenerate {}, too few correspondences {}, not converged {}, invalid {}), {} odometry fallback factors",
            self.scans,
            self.matched,
            self.keyframes,
            self.skipped,
            self.failures(),
            self.degenerate,
            self.too_few,
            self.not_converged,
            self.invalid,
            self.fallback_factors
        )
    }
}

/// The previous (matched or not) scan: its state and odometry pose.
struct Previous {
    key: Key,
    odom: Option<SE2>,
}

/// The runtime `laser_odometry` sensor (built from [`LaserOdometryConfig`]).
pub struct LaserOdometrySensor {
    config: LaserOdometryConfig,
    tracker: KeyframeTracker,
    last: Option<Previous>,
    odom: Option<SE2>,
    dead_reckoned: SE2,
    counts: LaserOdometryCounts,
}

impl core::fmt::Debug for LaserOdometrySensor {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("LaserOdometrySensor")
            .field("id", &self.config.id)
            .field("matcher", &self.tracker.matcher_name())
            .field("counts", &self.counts)
            .finish()
    }
}

impl LaserOdometrySensor {
    /// The sensor for a config (not validated; see [`LaserOdometryConfig::build`]).
    pub fn new(config: LaserOdometryConfig) -> Self {
        Self {
            tracker: KeyframeTracker::new(config.tracker()),
            config,
            last: None,
            odom: None,
            dead_reckoned: SE2::identity(),
            counts: LaserOdometryCounts::default(),
        }
    }

    /// What the sensor did so far.
    pub fn counts(&self) -> LaserOdometryCounts {
        self.counts
    }

    fn is_odom(&self, m: &Measurement) -> bool {
        self.config.odom_channel.as_deref() == Some(m.channel.as_str())
            && m.payload.is::<OdometryPose>()
    }

    fn log(&self) {
        eprintln!("laser_odometry `{}`: {}", self.config.id, self.counts);
    }

    fn factor(
        &self,
        prev: Key,
        key: Key,
        z: SE2,
        cov: Matrix3<f64>,
        name: &str,
    ) -> Result<LaserOdometryFactor, SensorError> {
        let cov = 0.5 * (cov + cov.transpose());
        let noise = Gaussian::from_covariance_fixed(cov)
            .map_err(|e| SensorError::Failed(format!("sensor `{}`: {e}", self.config.id)))?;
        BinaryFactor::new(
            BetweenResidual::new(z).with_name(name),
            prev,
            key,
            Box::new(noise),
        )
        .map_err(|e| SensorError::Failed(format!("sensor `{}`: {e}", self.config.id)))
    }

    fn floor(&self) -> Matrix3<f64> {
        let f = self.config.covariance_floor;
        Matrix3::from_diagonal(&nalgebra::Vector3::new(
            f[0] * f[0],
            f[1] * f[1],
            f[2] * f[2],
        ))
    }
}

impl Drop for LaserOdometrySensor {
    fn drop(&mut self) {
        if self.counts.scans > 0 {
            self.log();
        }
    }
}

impl Sensor for LaserOdometrySensor {
    fn id(&self) -> &str {
        &self.config.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        (m.channel == self.config.channel && m.payload.is::<LaserScan>()) || self.is_odom(m)
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        if self.is_odom(m) {
            if let Some(o) = m.payload_as::<OdometryPose>() {
                self.odom = Some(o.pose);
            }
            return Ok(SensorOutput::new());
        }
        let scan = m.payload_as::<LaserScan>().ok_or_else(|| {
            SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}` expects a LaserScan payload, got {}",
                    self.config.id,
                    m.payload.type_name()
                ),
            )
        })?;
        self.counts.scans += 1;
        if self.counts.scans % 1000 == 0 {
            self.log();
        }
        // The odometry increment since the key scan, when both poses are known.
        let odom_rel = match (self.last.as_ref().and_then(|l| l.odom), self.odom) {
            (Some(a), Some(b)) => Some(a.inverse().compose(&b)),
            _ => None,
        };
        if let (Some(_), Some(rel)) = (&self.last, odom_rel) {
            let keyframe = self.config.min_translation > 0.0 || self.config.min_rotation > 0.0;
            let moved = rel.x().hypot(rel.y()) >= self.config.min_translation
                || rel.theta().abs() >= self.config.min_rotation;
            if keyframe && !moved {
                self.counts.skipped += 1;
                return Ok(SensorOutput::new());
            }
        }
        let key = ctx.state_at(m.stamp);
        let mut out = SensorOutput::new();
        let Some(last) = self.last.take() else {
            if !ctx.current().contains(key) {
                out = out.with_initial(key, Box::new(Erased(SE2::identity())));
            }
            if let Ok(x) = ctx.current().get::<SE2, 3>(key) {
                self.dead_reckoned = *x;
            }
            let _ = self.tracker.track_odometry(scan.points(), self.odom);
            self.last = Some(Previous {
                key,
                odom: self.odom,
            });
            return Ok(out);
        };
        if last.key == key {
            self.last = Some(last);
            return Ok(out);
        }
        let base = ctx
            .current()
            .get::<SE2, 3>(last.key)
            .copied()
            .unwrap_or(self.dead_reckoned);
        let tracked = self.tracker.track_odometry(scan.points(), self.odom);
        let increment = tracked.increment;
        match tracked.alignment {
            Ok(al) => {
                self.counts.matched += 1;
                if tracked.new_keyframe {
                    self.counts.keyframes += 1;
                }
                let cov = al.covariance + self.floor();
                out = out.with_factor(self.factor(
                    last.key,
                    key,
                    increment,
                    cov,
                    "laser_odometry",
                )?);
            }
            Err(e) => {
                match e {
                    MatchError::Degenerate { .. } => self.counts.degenerate += 1,
                    MatchError::TooFewCorrespondences { .. } => self.counts.too_few += 1,
                    MatchError::NotConverged { .. } => self.counts.not_converged += 1,
                    MatchError::InvalidInput(_) => self.counts.invalid += 1,
                }
                // The increment of a failed match is the odometry guess.
                if let (Some(s), Some(_)) = (self.config.fallback_sigma, odom_rel) {
                    let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(
                        s[0] * s[0],
                        s[1] * s[1],
                        s[2] * s[2],
                    ));
                    out = out.with_factor(self.factor(
                        last.key,
                        key,
                        increment,
                        cov,
                        "laser_odometry_fallback",
                    )?);
                    self.counts.fallback_factors += 1;
                }
            }
        }
        out = out.with_initial(key, Box::new(Erased(base.compose(&increment))));
        self.dead_reckoned = self.dead_reckoned.compose(&increment);
        self.last = Some(Previous {
            key,
            odom: self.odom,
        });
        Ok(out)
    }
}

impl LaserOdometryConfig {
    /// The options of the sensor's [`KeyframeTracker`].
    #[must_use]
    pub fn tracker(&self) -> TrackerConfig {
        TrackerConfig {
            matcher: self.matcher,
            icp: self.icp,
            keyframe_translation: self.keyframe_translation,
            keyframe_rotation: self.keyframe_rotation,
            local_map_keyframes: self.local_map_keyframes,
            anchor_stale_odometry: self.anchor_stale_odometry,
        }
    }

    /// Check the options.
    ///
    /// # Errors
    /// The name of the bad field and what it should be.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        self.tracker().validate()?;
        if !(self.min_translation >= 0.0 && self.min_translation.is_finite()) {
            return Err(("min_translation", "a finite number >= 0".into()));
        }
        if !(self.min_rotation >= 0.0 && self.min_rotation.is_finite()) {
            return Err(("min_rotation", "a finite number >= 0".into()));
        }
        if !self
            .covariance_floor
            .iter()
            .all(|s| *s > 0.0 && s.is_finite())
        {
            return Err(("covariance_floor", "three finite positive numbers".into()));
        }
        if let Some(s) = &self.fallback_sigma
            && !s.iter().all(|s| *s > 0.0 && s.is_finite())
        {
            return Err(("fallback_sigma", "three finite positive numbers".into()));
        }
        Ok(())
    }
}

#[typetag::serde(name = "laser_odometry")]
impl SensorConfig for LaserOdometryConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        self.validate().map_err(|(f, e)| ctx.invalid(f, e))?;
        Ok(Box::new(LaserOdometrySensor::new(self.clone())))
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    LaserOdometryConfig,
    "Laser odometry: scan-to-scan ICP (point-to-line or point-to-point) between factors with the ICP covariance",
    example = LaserOdometryConfig {
        id: "laser_odometry".into(),
        channel: "laser".into(),
        matcher: MatcherKind::PointToLine,
        icp: IcpConfig::default(),
        keyframe_translation: 0.0,
        keyframe_rotation: 0.0,
        local_map_keyframes: 1,
        anchor_stale_odometry: false,
        min_translation: 0.0,
        min_rotation: 0.0,
        covariance_floor: DEFAULT_COVARIANCE_FLOOR,
        odom_channel: Some("odom".into()),
        fallback_sigma: None,
    }
);
