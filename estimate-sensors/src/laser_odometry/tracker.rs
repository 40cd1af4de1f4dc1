//! [`KeyframeTracker`]: scan-to-keyframe / scan-to-local-map matching, the front-end of the
//! `laser_odometry` sensor and of the laser SLAM front-end in `estimate-graph`.
//!
//! Each scan is matched to the current *keyframe* (or to a *local map*: the keyframe plus the
//! points of up to `local_map_keyframes − 1` earlier keyframes, moved into the keyframe's frame
//! with the tracker's own keyframe poses), not to the previous scan. Matching every scan to the
//! same reference until the robot has moved `keyframe_translation` / turned
//! `keyframe_rotation` makes the error of those scans' poses that of one match instead of a sum
//! of many: the drift grows per keyframe, not per scan. With both thresholds 0 every scan is a
//! keyframe and the tracker is scan-to-scan matching.
//!
//! The tracker reports the increment from the previous scan, `Z_{p,j} = Z_{k,p}⁻¹ Z_{k,j}`
//! (`k` the keyframe, `p` the previous scan), so the factors it feeds link consecutive states
//! and a filter can use them; composing the increments telescopes back to `Z_{k,j}`, so the
//! chain's poses are the scan-to-keyframe ones exactly. The increment's covariance is the
//! covariance of `Z_{k,j}` (a right perturbation of `Z_{k,j}` is the same right perturbation of
//! the increment); the error of `Z_{k,p}`, which is mostly shared with `Z_{k,j}`, is left out,
//! which is the conservative choice (the increment is more certain than `Z_{k,j}`).
//!
//! [`KeyframeTracker::track_odometry`] takes the latest wheel-odometry *pose* `O_j` instead of an
//! increment. By default its guess is the increment between consecutive readings, `O_p⁻¹ O_j`.
//! With [`TrackerConfig::anchor_stale_odometry`] it copes with stale odometry: odometry embedded
//! in the laser lines can repeat and then jump (in the MIT-CSAIL log 87 of the 1 987 FLASER lines
//! repeat the previous line's odometry pose, once 32 in a row, and the next pose then holds the
//! whole motion at once). Taking the increment between consecutive readings counts that motion
//! twice: the laser already tracked it during the stale scans, and the odometry then adds it
//! again as the guess of one scan, far outside the ICP basin. So the guess is anchored:
//! `X_p⁻¹ X_a O_a⁻¹ O_j`, with `a` the scan where the odometry took its previous value `O_a` (the
//! previous scan when the odometry is fresh, which is the plain increment `O_p⁻¹ O_j`), and while
//! the reading repeats exactly, the previous scan's matched increment (constant velocity).
//!
//! The anchoring is an option, off by default, because a repeated reading is not always stale:
//! with odometry on its own channel (the Intel and ACES logs' ODOM lines, zero-order held at the
//! scan stamps) most repeats are a robot standing still (ACES: 2 561 of 7 374 scans, Intel 439
//! of 13 631), where the zero increment is the right guess, and the others (ACES 189, Intel 370)
//! are scans with no new ODOM line since the previous one. Measured with the laser SLAM pipelines
//! (`bench/icp_laser_slam_table.py`, Kümmerle relation error): anchoring took MIT-CSAIL's SLAM
//! from 1.70 to 0.24 m but Intel's from 0.088 to 0.72 m and ACES's laser odometry from 0.48 to
//! 0.61 m (which repeats caused that was not isolated), so only the MIT-CSAIL pipeline turns it
//! on.

use std::collections::VecDeque;

use estimate_manifold::{LieGroup, SE2};
use nalgebra::{Matrix3, Point2};
use serde::{Deserialize, Serialize};

use crate::scan_matching::{
    Alignment, IcpConfig, MatchError, PointToLineIcp, PointToPointIcp, ScanMatcher,
};

/// Which scan matcher a tracker uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MatcherKind {
    /// PL-ICP ([`PointToLineIcp`], Censi 2008).
    #[default]
    PointToLine,
    /// Closest-point ICP ([`PointToPointIcp`]).
    PointToPoint,
}

impl MatcherKind {
    /// The matcher with `icp` options.
    #[must_use]
    pub fn build(self, icp: IcpConfig) -> Box<dyn ScanMatcher> {
        match self {
            Self::PointToLine => Box::new(PointToLineIcp::new(icp)),
            Self::PointToPoint => Box::new(PointToPointIcp::new(icp)),
        }
    }
}

/// Options of a [`KeyframeTracker`].
///
/// ```toml
/// matcher = "point_to_line"
/// keyframe_translation = 0.5     # new keyframe after 0.5 m ...
/// keyframe_rotation = 0.35       # ... or 0.35 rad from the current one (0, 0: scan-to-scan)
/// local_map_keyframes = 3        # match against the last 3 keyframes' points (1: keyframe only)
/// icp = { max_iterations = 60 }
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// The scan matcher.
    pub matcher: MatcherKind,
    /// ICP options.
    pub icp: IcpConfig,
    /// A scan whose pose is this far [m] from the current keyframe becomes the new keyframe.
    pub keyframe_translation: f64,
    /// ... or whose heading differs from the keyframe's by this much [rad].
    pub keyframe_rotation: f64,
    /// Keyframes whose points make the reference (the current one and the ones before it).
    pub local_map_keyframes: usize,
    /// [`KeyframeTracker::track_odometry`]: anchor the guess where the odometry reading last
    /// changed, for odometry that repeats stale readings and then jumps (see the
    /// [module docs](self)); `false` (default): the increment between consecutive readings.
    pub anchor_stale_odometry: bool,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            matcher: MatcherKind::PointToLine,
            icp: IcpConfig::default(),
            keyframe_translation: 0.0,
            keyframe_rotation: 0.0,
            local_map_keyframes: 1,
            anchor_stale_odometry: false,
        }
    }
}

impl TrackerConfig {
    /// Check the options.
    ///
    /// # Errors
    /// The name of the bad field and what it should be.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        self.icp.validate().map_err(|e| ("icp", e.to_string()))?;
        if !(self.keyframe_translation >= 0.0 && self.keyframe_translation.is_finite()) {
            return Err(("keyframe_translation", "a finite number >= 0".into()));
        }
        if !(self.keyframe_rotation >= 0.0 && self.keyframe_rotation.is_finite()) {
            return Err(("keyframe_rotation", "a finite number >= 0".into()));
        }
        if self.local_map_keyframes == 0 {
            return Err(("local_map_keyframes", "at least 1".into()));
        }
        Ok(())
    }
}

/// A keyframe: its points (sensor frame) and its pose in the tracker's odometry frame.
#[derive(Debug, Clone)]
struct Keyframe {
    pose: SE2,
    points: Vec<Point2<f64>>,
}

/// What [`KeyframeTracker::track`] found for one scan.
#[derive(Debug, Clone)]
pub struct Tracked {
    /// The pose of this scan in the previous scan's frame (the matched one, or the guess when
    /// the match failed).
    pub increment: SE2,
    /// The match (of this scan against the keyframe / local map), or why it failed; the first
    /// scan has nothing to match and reports [`MatchError::InvalidInput`].
    pub alignment: Result<Alignment, MatchError>,
    /// Whether this scan became the new keyframe.
    pub new_keyframe: bool,
    /// The scan's pose in the tracker's odometry frame (first scan at the identity).
    pub pose: SE2,
}

/// Scan-to-keyframe / local-map tracking. See the [module docs](self).
pub struct KeyframeTracker {
    config: TrackerConfig,
    matcher: Box<dyn ScanMatcher>,
    keyframes: VecDeque<Keyframe>,
    /// The reference points of the current keyframe / local map, in the keyframe frame.
    reference: Vec<Point2<f64>>,
    /// Pose of the previous scan in the current keyframe's frame.
    previous: SE2,
    /// [`Self::track_odometry`]'s state.
    odometry: Option<OdometryAnchor>,
}

/// The odometry anchor of [`KeyframeTracker::track_odometry`].
#[derive(Debug, Clone, Copy)]
struct OdometryAnchor {
    /// Tracker-frame pose of the scan where the odometry took its current value.
    pose: SE2,
    /// That value.
    odometry: SE2,
    /// Tracker-frame pose of the previous scan.
    previous_pose: SE2,
    /// The previous scan's increment.
    previous_increment: SE2,
}

impl core::fmt::Debug for KeyframeTracker {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("KeyframeTracker")
            .field("config", &self.config)
            .field("keyframes", &self.keyframes.len())
            .finish()
    }
}

impl KeyframeTracker {
    /// A tracker with no scan yet (`config` not validated: see [`TrackerConfig::validate`]).
    #[must_use]
    pub fn new(config: TrackerConfig) -> Self {
        Self {
            matcher: config.matcher.build(config.icp),
            config,
            keyframes: VecDeque::new(),
            reference: Vec::new(),
            previous: SE2::identity(),
            odometry: None,
        }
    }

    /// The matcher's name.
    #[must_use]
    pub fn matcher_name(&self) -> &'static str {
        self.matcher.name()
    }

    /// Whether a scan has been tracked (the first one only becomes the keyframe).
    #[must_use]
    pub fn started(&self) -> bool {
        !self.keyframes.is_empty()
    }

    /// Track one scan: `points` in its sensor frame, `odometry` the odometry increment from the
    /// previous scan (the initial guess; identity when `None`). The first scan becomes the
    /// keyframe at the identity and returns an identity increment.
    pub fn track(&mut self, points: Vec<Point2<f64>>, odometry: Option<SE2>) -> Tracked {
        let Some(keyframe) = self.keyframes.back() else {
            self.push_keyframe(SE2::identity(), points);
            return Tracked {
                increment: SE2::identity(),
                alignment: Err(MatchError::InvalidInput("first scan".into())),
                new_keyframe: true,
                pose: SE2::identity(),
            };
        };
        let kf_pose = keyframe.pose;
        let guess = self
            .previous
            .compose(&odometry.unwrap_or_else(SE2::identity));
        let alignment = self.matcher.align(&self.reference, &points, &guess);
        // Renormalised: the poses feed back into the next guesses, so the rounding drift of the
        // rotation's unit complex number would otherwise grow geometrically.
        let in_keyframe = alignment.as_ref().map_or(guess, |a| a.pose).normalized();
        let increment = self.previous.inverse().compose(&in_keyframe).normalized();
        let pose = kf_pose.compose(&in_keyframe).normalized();
        // A failed match makes the scan the keyframe (the freshest data to match against).
        let moved = in_keyframe.x().hypot(in_keyframe.y()) >= self.config.keyframe_translation
            || in_keyframe.theta().abs() >= self.config.keyframe_rotation;
        let new_keyframe = moved || alignment.is_err();
        if new_keyframe {
            if alignment.is_err() {
                self.keyframes.clear();
            }
            self.push_keyframe(pose, points);
        } else {
            self.previous = in_keyframe;
        }
        Tracked {
            increment,
            alignment,
            new_keyframe,
            pose,
        }
    }

    /// Track one scan given the latest odometry pose `odometry` (any fixed odometry frame) instead
    /// of an increment: the guess is the increment from the previous scan's reading, or, with
    /// [`TrackerConfig::anchor_stale_odometry`], anchored where the odometry last changed, a
    /// reading that repeats the previous scan's exactly (stale) giving the previous increment as
    /// the guess. See the [module docs](self). Without odometry (this scan's or the previous
    /// one's) the guess is the identity, as in [`Self::track`]; do not mix the two methods on one
    /// tracker.
    pub fn track_odometry(&mut self, points: Vec<Point2<f64>>, odometry: Option<SE2>) -> Tracked {
        let anchor = self.config.anchor_stale_odometry;
        let guess = match (odometry, self.odometry) {
            // The anchor's reading is the previous scan's: it is replaced whenever it changes.
            (Some(o), Some(a)) if !anchor => Some(a.odometry.inverse().compose(&o).normalized()),
            (Some(o), Some(a)) if same_pose(&o, &a.odometry) => Some(a.previous_increment),
            (Some(o), Some(a)) => Some(
                a.previous_pose
                    .inverse()
                    .compose(&a.pose)
                    .compose(&a.odometry.inverse().compose(&o))
                    .normalized(),
            ),
            _ => None,
        };
        let tracked = self.track(points, guess);
        self.odometry = odometry.map(|o| match self.odometry {
            Some(a) if same_pose(&o, &a.odometry) => OdometryAnchor {
                previous_pose: tracked.pose,
                previous_increment: tracked.increment,
                ..a
            },
            _ => OdometryAnchor {
                pose: tracked.pose,
                odometry: o,
                previous_pose: tracked.pose,
                previous_increment: tracked.increment,
            },
        });
        tracked
    }

    fn push_keyframe(&mut self, pose: SE2, points: Vec<Point2<f64>>) {
        self.keyframes.push_back(Keyframe { pose, points });
        while self.keyframes.len() > self.config.local_map_keyframes {
            self.keyframes.pop_front();
        }
        self.previous = SE2::identity();
        let inv = pose.inverse();
        self.reference.clear();
        // The current keyframe's points first, then the older ones, each in beam order: the
        // point-to-line matcher's polyline joins consecutive points, so within a scan it follows
        // the beams; the one joint between the end of a scan and the start of the next is broken
        // by the range-jump test unless the two points happen to be close.
        for kf in self.keyframes.iter().rev() {
            let t = inv.compose(&kf.pose);
            self.reference
                .extend(kf.points.iter().map(|p| Point2::from(t.act(&p.coords))));
        }
    }
}

/// Whether two odometry readings are the same value (a stale reading is repeated bit for bit).
fn same_pose(a: &SE2, b: &SE2) -> bool {
    a.x() == b.x() && a.y() == b.y() && a.theta() == b.theta()
}

/// `cov` of the right perturbation of `a` carried to the right perturbation of `a · b`:
/// `Ad(b⁻¹) cov Ad(b⁻¹)ᵀ`.
#[must_use]
pub fn transport_covariance(cov: &Matrix3<f64>, b: &SE2) -> Matrix3<f64> {
    let ad = b.inverse().adjoint();
    ad * cov * ad.transpose()
}
