//! 2-D laser SLAM front-end as a sensor plugin, `type = "laser_slam"`: scan-to-keyframe laser
//! odometry, loop closures between keyframes found by distance and verified by ICP, and a
//! keyframe pose graph optimised with [`levenberg_marquardt`] after every accepted closure.
//!
//! It lives in `estimate-graph` because it needs both the matchers of `estimate-sensors` and the
//! optimiser of this crate (the dependency points `graph → sensors`, never back). It is a
//! *sensor*, not an estimator, so the pipeline stays the usual composition: its factors go to any
//! backend (normally `[estimator] type = "graph"`, which runs the final batch solve over every
//! scan state, with `robust_scope = "loop_closures"` if a kernel is wanted), and the map outputs
//! of `estimate-sensors` draw the scans at the estimated states.
//!
//! Per scan on the laser channel:
//! 1. [`KeyframeTracker`] matches it to the current keyframe / local map (`odometry` options,
//!    ICP initial guess from the odometry channel); a between factor `"laser_odometry"` links the
//!    previous scan's state to this one's (as the `laser_odometry` sensor does), or, after a
//!    failed match and with `fallback_sigma`, an odometry factor `"laser_odometry_fallback"`.
//! 2. When the scan becomes a keyframe, the keyframe graph gets the edge from the previous
//!    keyframe, and [`LoopCloser`] looks for closures: past keyframes at least
//!    `min_keyframe_gap` keyframes back whose (optimised) position is within
//!    `search_radius + sigma_scale · σ` of the new one, `σ` the standard deviation of the
//!    relative position accumulated along the odometry chain between them (capped by
//!    `max_search_radius`); the nearest `max_candidates` are verified by a correlative search
//!    (window `sigma_scale · σ`, clamped to `[min_window, max_window]`) followed by PL-ICP of the
//!    keyframe's scan against the candidate's submap (its scan and `submap_keyframes` neighbours
//!    on each side). A closure is accepted when ICP succeeds (typed failures reject it) with an
//!    inlier fraction ≥ `min_inlier_fraction` and an RMS residual ≤ `max_rms`; it becomes a
//!    between factor `"laser_loop_closure"` (ICP covariance plus `covariance_floor`) between the
//!    two keyframes' states, emitted to the backend and added to the keyframe graph, which is
//!    then re-optimised, so later candidates are searched around corrected poses. With
//!    `loop_closure.consistency = "none"` the re-optimisation is LM (optional robust kernel on
//!    its loop closures) and every verified closure counts; with `"gnc"` the verified closures
//!    are only candidates, decided jointly by graduated non-convexity (TLS) over the closure
//!    edges with the odometry chain a known inlier (Yang et al. 2020): a closure inconsistent
//!    with the chain and the other closures gets weight 0. The factor emitted to the backend
//!    carries that weight ([`WeightedFactor`](crate::gnc::WeightedFactor)), updated by every
//!    later re-optimisation, so the backend's final solve uses the last decision.
//! 3. Each scan's initial guess is its keyframe's optimised pose composed with the tracked
//!    offset, so states after a closure start near the corrected trajectory.
//!
//! Counts (scans, keyframes, candidates, accepted closures, failures) are printed on stderr when
//! the sensor is dropped.

use estimate_core::typetag;
use estimate_core::{
    BetweenResidual, BinaryFactor, BuildContext, ConfigError, Gaussian, Key, Measurement, Sensor,
    SensorConfig, SensorContext, SensorError, SensorOutput, submit_plugin,
};
use std::sync::Arc;

use estimate_manifold::{Erased, LieGroup, SE2};
use estimate_sensors::laser::LaserScan;
use estimate_sensors::laser_odometry::{KeyframeTracker, TrackerConfig};
use estimate_sensors::readers::OdometryPose;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

pub mod loop_closure;

pub use loop_closure::{
    ClosureConsistency, KeyframeGraph, LoopCloser, LoopClosureConfig, LoopClosureCounts,
};

use crate::gnc::WeightedFactor;

/// The laser SLAM factors (odometry, fallback and loop closures).
pub type LaserSlamFactor = BinaryFactor<BetweenResidual<SE2, 3>, 3, 3, 3>;

fn default_channel() -> String {
    "laser".into()
}

fn default_floor() -> [f64; 3] {
    [0.01, 0.01, 0.0035]
}

fn default_tracker() -> TrackerConfig {
    TrackerConfig {
        keyframe_translation: 0.5,
        keyframe_rotation: 0.35,
        local_map_keyframes: 3,
        ..TrackerConfig::default()
    }
}

/// Config of the `laser_slam` sensor.
///
/// ```toml
/// [[sensors]]
/// type = "laser_slam"
/// id = "laser_slam"
/// channel = "laser"
/// odom_channel = "odom"                 # optional: ICP initial guess
/// covariance_floor = [0.01, 0.01, 0.0035]
/// fallback_sigma = [0.05, 0.05, 0.05]   # optional: odometry factor when a match fails
/// odometry = { keyframe_translation = 0.5, keyframe_rotation = 0.35, local_map_keyframes = 3 }
/// loop_closure = { search_radius = 2.0, min_keyframe_gap = 20 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserSlamConfig {
    /// Sensor id.
    pub id: String,
    /// Channel of the [`LaserScan`] payloads (default `"laser"`).
    #[serde(default = "default_channel")]
    pub channel: String,
    /// Channel of [`OdometryPose`] payloads, if any (ICP initial guess, fallback factors).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odom_channel: Option<String>,
    /// Standard deviations (x [m], y [m], θ [rad]) added in quadrature to each laser-odometry
    /// match's covariance.
    #[serde(default = "default_floor")]
    pub covariance_floor: [f64; 3],
    /// When set, a failed match with odometry available emits an odometry between factor with
    /// these standard deviations (and the keyframe graph uses them for that edge).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback_sigma: Option<[f64; 3]>,
    /// The scan-to-keyframe tracker (default: keyframes every 0.5 m / 0.35 rad, local map of 3).
    #[serde(default = "default_tracker")]
    pub odometry: TrackerConfig,
    /// Loop-closure detection and verification.
    #[serde(default)]
    pub loop_closure: LoopClosureConfig,
}

impl LaserSlamConfig {
    /// Check the options.
    ///
    /// # Errors
    /// The name of the bad field and what it should be.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.odometry
            .validate()
            .map_err(|(f, e)| (format!("odometry.{f}"), e))?;
        self.loop_closure
            .validate()
            .map_err(|(f, e)| (format!("loop_closure.{f}"), e))?;
        let positive = |s: &[f64; 3]| s.iter().all(|v| *v > 0.0 && v.is_finite());
        if !positive(&self.covariance_floor) {
            return Err((
                "covariance_floor".into(),
                "three finite positive numbers".into(),
            ));
        }
        if let Some(s) = &self.fallback_sigma
            && !positive(s)
        {
            return Err((
                "fallback_sigma".into(),
                "three finite positive numbers".into(),
            ));
        }
        Ok(())
    }
}

#[typetag::serde(name = "laser_slam")]
impl SensorConfig for LaserSlamConfig {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        self.validate().map_err(|(f, e)| ctx.invalid(&f, e))?;
        Ok(Box::new(LaserSlamSensor::new(self.clone())))
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    LaserSlamConfig,
    "Laser SLAM front-end: scan-to-keyframe PL-ICP odometry, loop closures by distance verified \
     by correlative search + PL-ICP, keyframe pose graph re-optimised with LM",
    example = LaserSlamConfig {
        id: "laser_slam".into(),
        channel: "laser".into(),
        odom_channel: Some("odom".into()),
        covariance_floor: default_floor(),
        fallback_sigma: Some([0.05, 0.05, 0.05]),
        odometry: default_tracker(),
        loop_closure: LoopClosureConfig::default(),
    }
);

/// The previous scan: its state, odometry pose and pose in the tracker's frame.
struct Previous {
    key: Key,
    odom: Option<SE2>,
}

/// The runtime `laser_slam` sensor.
pub struct LaserSlamSensor {
    config: LaserSlamConfig,
    tracker: KeyframeTracker,
    closer: LoopCloser,
    last: Option<Previous>,
    odom: Option<SE2>,
    /// Tracker-frame pose of the current keyframe.
    keyframe_tracker_pose: SE2,
    scans: usize,
    failures: usize,
}

impl core::fmt::Debug for LaserSlamSensor {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("LaserSlamSensor")
            .field("id", &self.config.id)
            .field("scans", &self.scans)
            .field("closures", &self.closer.counts())
            .finish()
    }
}

impl LaserSlamSensor {
    /// The sensor for `config` (not validated: [`SensorConfig::build`] does that).
    #[must_use]
    pub fn new(config: LaserSlamConfig) -> Self {
        Self {
            tracker: KeyframeTracker::new(config.odometry),
            closer: LoopCloser::new(config.loop_closure),
            config,
            last: None,
            odom: None,
            keyframe_tracker_pose: SE2::identity(),
            scans: 0,
            failures: 0,
        }
    }

    /// The keyframe graph built so far (keyframe states, poses, edges).
    #[must_use]
    pub fn keyframes(&self) -> &KeyframeGraph {
        self.closer.graph()
    }

    /// What the loop closer did so far.
    #[must_use]
    pub fn closure_counts(&self) -> LoopClosureCounts {
        self.closer.counts()
    }

    fn is_odom(&self, m: &Measurement) -> bool {
        self.config.odom_channel.as_deref() == Some(m.channel.as_str())
            && m.payload.is::<OdometryPose>()
    }

    fn diag(s: [f64; 3]) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(s[0] * s[0], s[1] * s[1], s[2] * s[2]))
    }

    fn factor(
        &self,
        a: Key,
        b: Key,
        z: SE2,
        cov: Matrix3<f64>,
        name: &str,
    ) -> Result<LaserSlamFactor, SensorError> {
        let fail = |e: String| SensorError::Failed(format!("sensor `{}`: {e}", self.config.id));
        let noise = Gaussian::from_covariance_fixed(0.5 * (cov + cov.transpose()))
            .map_err(|e| fail(e.to_string()))?;
        BinaryFactor::new(
            BetweenResidual::new(z).with_name(name),
            a,
            b,
            Box::new(noise),
        )
        .map_err(|e| fail(e.to_string()))
    }
}

impl Drop for LaserSlamSensor {
    fn drop(&mut self) {
        if self.scans > 0 {
            eprintln!(
                "laser_slam `{}`: {} scans, {} failed matches, {}",
                self.config.id,
                self.scans,
                self.failures,
                self.closer.counts()
            );
        }
    }
}

impl Sensor for LaserSlamSensor {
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
        let key = ctx.state_at(m.stamp);
        if self.last.as_ref().is_some_and(|l| l.key == key) {
            return Ok(SensorOutput::new());
        }
        self.scans += 1;
        let points = scan.points();
        let mut out = SensorOutput::new();
        let odom_rel = match (self.last.as_ref().and_then(|l| l.odom), self.odom) {
            (Some(a), Some(b)) => Some(a.inverse().compose(&b)),
            _ => None,
        };
        let tracked = self.tracker.track_odometry(points.clone(), self.odom);
        let Some(last) = self.last.take() else {
            let start = ctx
                .current()
                .get::<SE2, 3>(key)
                .copied()
                .unwrap_or_else(|_| SE2::identity());
            if !ctx.current().contains(key) {
                out = out.with_initial(key, Box::new(Erased(start)));
            }
            self.closer.add_keyframe(key, start, points, None);
            self.keyframe_tracker_pose = tracked.pose;
            self.last = Some(Previous {
                key,
                odom: self.odom,
            });
            return Ok(out);
        };
        let edge_cov = match &tracked.alignment {
            Ok(al) => {
                let cov = al.covariance + Self::diag(self.config.covariance_floor);
                out = out.with_factor(self.factor(
                    last.key,
                    key,
                    tracked.increment,
                    cov,
                    "laser_odometry",
                )?);
                Some(cov)
            }
            Err(_) => {
                self.failures += 1;
                // The increment of a failed match is the odometry guess.
                match (self.config.fallback_sigma, odom_rel) {
                    (Some(s), Some(_)) => {
                        out = out.with_factor(self.factor(
                            last.key,
                            key,
                            tracked.increment,
                            Self::diag(s),
                            "laser_odometry_fallback",
                        )?);
                        Some(Self::diag(s))
                    }
                    _ => None,
                }
            }
        };
        // The scan's offset from its keyframe in the tracker frame, and its guess from the
        // keyframe's optimised pose.
        let offset = self.keyframe_tracker_pose.inverse().compose(&tracked.pose);
        let guess = self.closer.last_pose().compose(&offset);
        if tracked.new_keyframe {
            let closures = self.closer.add_keyframe(
                key,
                guess,
                points,
                Some((
                    offset,
                    edge_cov.unwrap_or_else(|| Self::diag([1.0, 1.0, 1.0])),
                )),
            );
            for c in closures {
                let f = self.factor(
                    c.from,
                    c.to,
                    c.measurement,
                    c.covariance,
                    "laser_loop_closure",
                )?;
                out = match self.config.loop_closure.consistency {
                    ClosureConsistency::None => out.with_factor(f),
                    ClosureConsistency::Gnc => {
                        out.with_factor(WeightedFactor::new(Arc::new(f), c.weight))
                    }
                };
            }
            self.keyframe_tracker_pose = tracked.pose;
        }
        let initial = if tracked.new_keyframe {
            self.closer.last_pose()
        } else {
            guess
        };
        out = out.with_initial(key, Box::new(Erased(initial)));
        self.last = Some(Previous {
            key,
            odom: self.odom,
        });
        Ok(out)
    }
}
