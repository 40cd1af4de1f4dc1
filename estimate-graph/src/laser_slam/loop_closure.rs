//! Loop closures of the laser SLAM front-end: the [`KeyframeGraph`] (keyframe poses, scans and
//! edges), candidate search by distance with the chain uncertainty, verification by correlative
//! search + PL-ICP, and the re-optimisation of the keyframe graph: plain LM, or graduated
//! non-convexity over the loop closures ([`ClosureConsistency::Gnc`]), which decides the verified
//! closures jointly and gives the ones inconsistent with the rest weight 0. See the
//! [parent module](super).

use std::collections::BTreeSet;
use std::sync::Arc;

use estimate_core::{Key, RobustConfig, Values};
use estimate_manifold::{LieGroup, SE2};
use estimate_sensors::scan_matching::{
    IcpConfig, MatchError, PointToLineIcp, ScanMatcher, SearchWindow,
};
use nalgebra::{DMatrix, Matrix3, Point2};
use serde::{Deserialize, Serialize};

use crate::gnc::{GncParams, SharedFactor, SharedWeight, WeightedFactor, chi2_99, gnc};
use crate::graph::FactorGraph;
use crate::optimizer::{LmParams, levenberg_marquardt};
use crate::pose_between::BetweenSE2;
use crate::robust::{RobustScope, attach_robust};

/// How the keyframe graph's re-optimisation treats the verified loop closures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClosureConsistency {
    /// Every verified closure is an inlier: LM over all edges (with the optional `robust`
    /// kernel on the closures).
    #[default]
    None,
    /// Graduated non-convexity with the truncated-least-squares loss over the loop-closure
    /// edges only, the odometry chain a known inlier (Yang, Antonante, Tzoumas & Carlone 2020,
    /// "Graduated Non-Convexity for Robust Spatial Perception", IEEE RA-L, Sec. IV, with the
    /// odometry edges as known inliers as in their pose-graph experiments; [`gnc`]), inlier
    /// threshold the χ² 0.99 quantile of 3 dof. A closure whose whitened residual exceeds it at
    /// the solution gets weight 0, in the keyframe graph and in the factor emitted to the
    /// backend ([`Closure::weight`]); each re-optimisation decides all closures again, so a
    /// rejected closure comes back when later closures agree with it.
    Gnc,
}

/// Loop-closure options of the `laser_slam` sensor.
///
/// ```toml
/// loop_closure = { enabled = true, min_keyframe_gap = 20, search_radius = 2.0, max_candidates = 3 }
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopClosureConfig {
    /// Whether to look for closures at all (`false`: laser odometry only).
    pub enabled: bool,
    /// Candidates are at least this many keyframes older than the new one.
    pub min_keyframe_gap: usize,
    /// Base radius of the candidate search [m] (the sensor's overlap range).
    pub search_radius: f64,
    /// The candidate gate and the correlative window grow by this many standard deviations of
    /// the chain uncertainty.
    pub sigma_scale: f64,
    /// Cap of the candidate gate [m].
    pub max_search_radius: f64,
    /// At most this many candidates (nearest first) are verified per keyframe.
    pub max_candidates: usize,
    /// Keyframes on each side of a candidate added to its submap (the ICP reference).
    pub submap_keyframes: usize,
    /// Smallest correlative window (half-widths) around the predicted relative pose.
    pub min_window: SearchWindow,
    /// Largest correlative window.
    pub max_window: SearchWindow,
    /// Accept only when at least this fraction of the scan's points are ICP inliers.
    pub min_inlier_fraction: f64,
    /// Accept only when the inliers' RMS residual is at most this [m].
    pub max_rms: f64,
    /// PL-ICP options of the verification (its `search` is set from the window).
    pub icp: IcpConfig,
    /// Standard deviations (x [m], y [m], θ [rad]) added in quadrature to a closure's ICP
    /// covariance.
    pub covariance_floor: [f64; 3],
    /// Levenberg-Marquardt options of the keyframe-graph re-optimisation.
    pub lm: LmParams,
    /// A robust kernel on the keyframe graph's loop closures, if any (only with
    /// `consistency = "none"`).
    pub robust: Option<RobustConfig>,
    /// How the verified closures are decided: `"none"` (all inliers) or `"gnc"` (jointly, by
    /// graduated non-convexity; see [`ClosureConsistency`]).
    pub consistency: ClosureConsistency,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_keyframe_gap: 20,
            search_radius: 2.0,
            sigma_scale: 3.0,
            max_search_radius: 8.0,
            max_candidates: 3,
            submap_keyframes: 2,
            min_window: SearchWindow {
                x: 0.3,
                y: 0.3,
                theta: 0.15,
            },
            max_window: SearchWindow {
                x: 2.0,
                y: 2.0,
                theta: 0.6,
            },
            min_inlier_fraction: 0.7,
            max_rms: 0.05,
            icp: IcpConfig::default(),
            covariance_floor: [0.02, 0.02, 0.005],
            lm: LmParams {
                max_iterations: 30,
                ..LmParams::default()
            },
            robust: None,
            consistency: ClosureConsistency::None,
        }
    }
}

impl LoopClosureConfig {
    /// Check the options.
    ///
    /// # Errors
    /// The name of the bad field and what it should be.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let finite_pos = |v: f64| v > 0.0 && v.is_finite();
        if !finite_pos(self.search_radius) {
            return Err(("search_radius", "a finite number > 0".into()));
        }
        if !(self.sigma_scale >= 0.0 && self.sigma_scale.is_finite()) {
            return Err(("sigma_scale", "a finite number >= 0".into()));
        }
        if !(self.max_search_radius >= self.search_radius && self.max_search_radius.is_finite()) {
            return Err((
                "max_search_radius",
                "a finite number >= search_radius".into(),
            ));
        }
        if self.min_keyframe_gap == 0 {
            return Err(("min_keyframe_gap", "at least 1".into()));
        }
        self.min_window
            .validate()
            .map_err(|e| ("min_window", e.to_string()))?;
        self.max_window
            .validate()
            .map_err(|e| ("max_window", e.to_string()))?;
        if !(0.0..=1.0).contains(&self.min_inlier_fraction) {
            return Err(("min_inlier_fraction", "a number in [0, 1]".into()));
        }
        if !finite_pos(self.max_rms) {
            return Err(("max_rms", "a finite number > 0".into()));
        }
        self.icp.validate().map_err(|e| ("icp", e.to_string()))?;
        if !self.covariance_floor.iter().all(|v| finite_pos(*v)) {
            return Err(("covariance_floor", "three finite positive numbers".into()));
        }
        self.lm.validate().map_err(|e| ("lm", e.to_string()))?;
        if let Some(r) = &self.robust {
            r.build().map_err(|e| ("robust", e.to_string()))?;
            if self.consistency != ClosureConsistency::None {
                return Err((
                    "robust",
                    "no kernel with consistency = \"gnc\" (GNC weights the closures)".into(),
                ));
            }
        }
        Ok(())
    }
}

/// One edge of the keyframe graph: `measurement ≈ X_from⁻¹ X_to` (keyframe indices).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeEdge {
    /// Older keyframe.
    pub from: usize,
    /// Newer keyframe.
    pub to: usize,
    /// The relative pose.
    pub measurement: SE2,
    /// Its covariance (right tangent of `measurement`).
    pub covariance: Matrix3<f64>,
    /// Whether it is a loop closure (else the odometry chain).
    pub loop_closure: bool,
    /// The weight of the last re-optimisation: 1 for the chain and for inlier closures, 0 for
    /// closures rejected by [`ClosureConsistency::Gnc`].
    pub weight: f64,
}

/// A keyframe: its state key, optimised pose and scan.
#[derive(Debug, Clone)]
pub struct Keyframe {
    /// The state of the keyframe's scan.
    pub key: Key,
    /// The pose, updated by every re-optimisation.
    pub pose: SE2,
    /// The scan's points in its sensor frame.
    pub points: Vec<Point2<f64>>,
    /// Path length along the chain from the first keyframe [m].
    pub path: f64,
    /// Accumulated chain variance of the position [m²] (trace of the xy block, summed).
    pub var_xy: f64,
    /// Accumulated chain variance of the heading [rad²].
    pub var_theta: f64,
}

/// The keyframes and their edges.
#[derive(Debug, Clone, Default)]
pub struct KeyframeGraph {
    /// Keyframes in time order.
    pub keyframes: Vec<Keyframe>,
    /// Chain and loop-closure edges.
    pub edges: Vec<KeyframeEdge>,
}

/// A verified loop closure between two keyframe states.
#[derive(Debug, Clone)]
pub struct Closure {
    /// The older keyframe's state.
    pub from: Key,
    /// The newer keyframe's state.
    pub to: Key,
    /// `X_from⁻¹ X_to`.
    pub measurement: SE2,
    /// Covariance (ICP plus the floor).
    pub covariance: Matrix3<f64>,
    /// Its current weight (1 inlier, 0 rejected), updated by every later re-optimisation of
    /// the keyframe graph; the sensor emits the closure as a [`WeightedFactor`] with it, so the
    /// backend's solve uses the latest decision. Always 1 with `consistency = "none"`.
    pub weight: SharedWeight,
}

/// What the loop closer did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopClosureCounts {
    /// Keyframes.
    pub keyframes: usize,
    /// Candidates verified.
    pub candidates: usize,
    /// Closures accepted by the ICP checks.
    pub accepted: usize,
    /// Of `accepted`: closures the last re-optimisation rejected ([`ClosureConsistency::Gnc`]).
    pub rejected: usize,
    /// Candidates rejected by a typed ICP failure.
    pub icp_failed: usize,
    /// Of `icp_failed`: degenerate geometry ([`MatchError::Degenerate`], e.g. a corridor).
    pub degenerate: usize,
    /// Of `icp_failed`: too few correspondences or inliers.
    pub too_few: usize,
    /// Candidates rejected by the overlap or RMS test.
    pub poor_fit: usize,
    /// Keyframe-graph re-optimisations.
    pub optimisations: usize,
}

impl core::fmt::Display for LoopClosureCounts {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} keyframes, {} loop-closure candidates, {} accepted ({} rejected as inconsistent), {} ICP failures ({} degenerate, {} too few correspondences), {} poor fits, {} re-optimisations",
            self.keyframes,
            self.candidates,
            self.accepted,
            self.rejected,
            self.icp_failed,
            self.degenerate,
            self.too_few,
            self.poor_fit,
            self.optimisations
        )
    }
}

/// Loop-closure detection, verification and keyframe-graph optimisation.
#[derive(Debug)]
pub struct LoopCloser {
    config: LoopClosureConfig,
    graph: KeyframeGraph,
    /// The shared weight of every loop-closure edge, by edge index.
    weights: Vec<(usize, SharedWeight)>,
    counts: LoopClosureCounts,
}

fn clamp_window(w: f64, lo: f64, hi: f64) -> f64 {
    w.max(lo).min(hi)
}

impl LoopCloser {
    /// An empty closer (`config` not validated: see [`LoopClosureConfig::validate`]).
    #[must_use]
    pub fn new(config: LoopClosureConfig) -> Self {
        Self {
            config,
            graph: KeyframeGraph::default(),
            weights: Vec::new(),
            counts: LoopClosureCounts::default(),
        }
    }

    /// The keyframe graph.
    #[must_use]
    pub fn graph(&self) -> &KeyframeGraph {
        &self.graph
    }

    /// The counts so far.
    #[must_use]
    pub fn counts(&self) -> LoopClosureCounts {
        self.counts
    }

    /// The (optimised) pose of the newest keyframe (identity before the first).
    #[must_use]
    pub fn last_pose(&self) -> SE2 {
        self.graph
            .keyframes
            .last()
            .map_or_else(SE2::identity, |k| k.pose)
    }

    /// Add a keyframe: `pose` its initial pose; `edge` the relative pose from the previous
    /// keyframe and its covariance (`None` for the first). Returns the accepted closures (already
    /// in the keyframe graph, which is re-optimised when there are any).
    pub fn add_keyframe(
        &mut self,
        key: Key,
        pose: SE2,
        points: Vec<Point2<f64>>,
        edge: Option<(SE2, Matrix3<f64>)>,
    ) -> Vec<Closure> {
        let n = self.graph.keyframes.len();
        let (path, var_xy, var_theta) = match (self.graph.keyframes.last(), &edge) {
            (Some(prev), Some((z, c))) => (
                prev.path + z.x().hypot(z.y()),
                prev.var_xy + c[(0, 0)] + c[(1, 1)],
                prev.var_theta + c[(2, 2)],
            ),
            _ => (0.0, 0.0, 0.0),
        };
        if let (Some((z, c)), true) = (edge, n > 0) {
            self.graph.edges.push(KeyframeEdge {
                from: n - 1,
                to: n,
                measurement: z,
                covariance: c,
                loop_closure: false,
                weight: 1.0,
            });
        }
        self.graph.keyframes.push(Keyframe {
            key,
            pose,
            points,
            path,
            var_xy,
            var_theta,
        });
        self.counts.keyframes += 1;
        if !self.config.enabled {
            return Vec::new();
        }
        let closures = self.detect(n);
        if !closures.is_empty() {
            self.optimise();
        }
        closures
    }

    /// The chain standard deviations (position [m], heading [rad]) between keyframes `i < k`:
    /// summed increment variances, the heading variance levered by the path length between.
    fn chain_sigma(&self, i: usize, k: usize) -> (f64, f64) {
        let (a, b) = (&self.graph.keyframes[i], &self.graph.keyframes[k]);
        let vt = (b.var_theta - a.var_theta).max(0.0);
        let lever = b.path - a.path;
        (
            ((b.var_xy - a.var_xy).max(0.0) + vt * lever * lever).sqrt(),
            vt.sqrt(),
        )
    }

    fn detect(&mut self, k: usize) -> Vec<Closure> {
        let cfg = self.config;
        if k < cfg.min_keyframe_gap {
            return Vec::new();
        }
        let current = self.graph.keyframes[k].pose;
        let mut candidates: Vec<(f64, usize, f64, f64)> = (0..=k - cfg.min_keyframe_gap)
            .filter_map(|i| {
                let p = self.graph.keyframes[i].pose;
                let d = (p.x() - current.x()).hypot(p.y() - current.y());
                let (s_xy, s_th) = self.chain_sigma(i, k);
                let gate = (cfg.search_radius + cfg.sigma_scale * s_xy).min(cfg.max_search_radius);
                (d <= gate).then_some((d, i, s_xy, s_th))
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut accepted = Vec::new();
        let mut tried: BTreeSet<usize> = BTreeSet::new();
        for (_, i, s_xy, s_th) in candidates {
            if tried.len() >= cfg.max_candidates {
                break;
            }
            // Neighbouring candidates share a submap: verify one per neighbourhood.
            if tried.iter().any(|t| t.abs_diff(i) <= cfg.submap_keyframes) {
                continue;
            }
            tried.insert(i);
            self.counts.candidates += 1;
            if let Some(c) = self.verify(i, k, s_xy, s_th) {
                accepted.push(c);
            }
        }
        accepted
    }

    /// Match keyframe `k`'s scan against the submap around keyframe `i`.
    fn verify(&mut self, i: usize, k: usize, s_xy: f64, s_th: f64) -> Option<Closure> {
        let cfg = self.config;
        let kfs = &self.graph.keyframes;
        let base = kfs[i].pose;
        let inv = base.inverse();
        let lo = i.saturating_sub(cfg.submap_keyframes);
        // Only keyframes older than the gap: the submap must not contain the current scan's
        // own neighbourhood.
        let hi = (i + cfg.submap_keyframes).min(k.saturating_sub(cfg.min_keyframe_gap));
        let mut reference = Vec::new();
        for kf in kfs.iter().take(hi + 1).skip(lo) {
            let t = inv.compose(&kf.pose);
            reference.extend(kf.points.iter().map(|p| Point2::from(t.act(&p.coords))));
        }
        let guess = inv.compose(&kfs[k].pose);
        let w = cfg.sigma_scale * s_xy;
        let window = SearchWindow {
            x: clamp_window(w, cfg.min_window.x, cfg.max_window.x),
            y: clamp_window(w, cfg.min_window.y, cfg.max_window.y),
            theta: clamp_window(
                cfg.sigma_scale * s_th,
                cfg.min_window.theta,
                cfg.max_window.theta,
            ),
        };
        let matcher = PointToLineIcp::new(IcpConfig {
            search: Some(window),
            ..cfg.icp
        });
        let result = matcher.align(&reference, &kfs[k].points, &guess);
        match result {
            Ok(al) if al.inlier_fraction >= cfg.min_inlier_fraction && al.rms <= cfg.max_rms => {
                let f = cfg.covariance_floor;
                let cov = al.covariance
                    + Matrix3::from_diagonal(&nalgebra::Vector3::new(
                        f[0] * f[0],
                        f[1] * f[1],
                        f[2] * f[2],
                    ));
                Some(self.push_closure(i, k, al.pose, cov))
            }
            Ok(_) => {
                self.counts.poor_fit += 1;
                None
            }
            Err(e) => {
                self.counts.icp_failed += 1;
                match e {
                    MatchError::Degenerate { .. } => self.counts.degenerate += 1,
                    MatchError::TooFewCorrespondences { .. } => self.counts.too_few += 1,
                    MatchError::NotConverged { .. } | MatchError::InvalidInput(_) => {}
                }
                None
            }
        }
    }

    /// Add the verified closure `z ≈ X_i⁻¹ X_k` (keyframe indices) to the keyframe graph.
    fn push_closure(&mut self, i: usize, k: usize, z: SE2, covariance: Matrix3<f64>) -> Closure {
        let weight = SharedWeight::new(1.0);
        self.weights.push((self.graph.edges.len(), weight.clone()));
        self.graph.edges.push(KeyframeEdge {
            from: i,
            to: k,
            measurement: z,
            covariance,
            loop_closure: true,
            weight: 1.0,
        });
        self.counts.accepted += 1;
        Closure {
            from: self.graph.keyframes[i].key,
            to: self.graph.keyframes[k].key,
            measurement: z,
            covariance,
            weight,
        }
    }

    /// Re-optimise the keyframe poses (first keyframe fixed): LM, or with
    /// [`ClosureConsistency::Gnc`] the closures decided jointly. A failed solve keeps the
    /// previous poses and decisions.
    fn optimise(&mut self) {
        let key = |i: usize| Key::new('k', i as u64);
        let mut values = Values::new();
        for (i, kf) in self.graph.keyframes.iter().enumerate() {
            values.insert(key(i), kf.pose);
        }
        // (edge index, factor) for every edge with an invertible covariance
        let mut factors: Vec<(usize, Arc<dyn estimate_core::Factor>)> = Vec::new();
        for (index, e) in self.graph.edges.iter().enumerate() {
            let Some(info) = e.covariance.try_inverse() else {
                continue;
            };
            let info = DMatrix::from_fn(3, 3, |r, c| 0.5 * (info[(r, c)] + info[(c, r)]));
            if let Ok(f) = BetweenSE2::new(key(e.from), key(e.to), e.measurement, &info) {
                factors.push((index, Arc::new(f)));
            }
        }
        let fixed = BTreeSet::from([key(0)]);
        let solved = match self.config.consistency {
            ClosureConsistency::None => self.solve_lm(&factors, values, fixed),
            ClosureConsistency::Gnc => self.solve_gnc(&factors, values, fixed),
        };
        let Some(values) = solved else {
            return;
        };
        self.counts.optimisations += 1;
        for (i, kf) in self.graph.keyframes.iter_mut().enumerate() {
            if let Ok(p) = values.get::<SE2, 3>(key(i)) {
                kf.pose = *p;
            }
        }
        for (index, w) in &self.weights {
            if let Some(e) = self.graph.edges.get_mut(*index) {
                e.weight = w.get();
            }
        }
        self.counts.rejected = self.weights.iter().filter(|(_, w)| w.get() < 0.5).count();
    }

    /// LM over every edge (with the optional robust kernel on the closures).
    fn solve_lm(
        &self,
        factors: &[(usize, Arc<dyn estimate_core::Factor>)],
        values: Values,
        fixed: BTreeSet<Key>,
    ) -> Option<Values> {
        let mut graph = FactorGraph {
            factors: factors
                .iter()
                .map(|(_, f)| {
                    Box::new(SharedFactor(Arc::clone(f))) as Box<dyn estimate_core::Factor>
                })
                .collect(),
            values,
            fixed,
        };
        if let Some(r) = &self.config.robust {
            attach_robust(&mut graph, r, RobustScope::LoopClosures).ok()?;
        }
        levenberg_marquardt(&mut graph, &self.config.lm).ok()?;
        Some(graph.values)
    }

    /// The closures decided jointly. First LM with the previous decisions (new closures as
    /// inliers); if every inlier closure's squared whitened residual is within the χ² 0.99
    /// threshold and every rejected one's beyond it, the decision is a fixed point of the TLS
    /// weight update at convergence (`μ → ∞`: weight 1 iff within the threshold) and is kept.
    /// Otherwise GNC-TLS ([`gnc`]) decides all closures again from the LM solution with every
    /// closure an inlier, as Yang et al. (2020, Alg. 1) start. The decisions go to the shared
    /// weights.
    fn solve_gnc(
        &self,
        factors: &[(usize, Arc<dyn estimate_core::Factor>)],
        values: Values,
        fixed: BTreeSet<Key>,
    ) -> Option<Values> {
        let threshold = chi2_99(3)?;
        // `weights` is in edge order
        let weight_of = |index: usize| {
            self.weights
                .binary_search_by_key(&index, |(i, _)| *i)
                .ok()
                .and_then(|j| self.weights.get(j))
                .map(|(_, w)| w.clone())
        };
        let closure_weights: Vec<Option<SharedWeight>> =
            factors.iter().map(|(i, _)| weight_of(*i)).collect();
        let mut graph = FactorGraph {
            factors: factors
                .iter()
                .zip(&closure_weights)
                .map(|((_, f), w)| match w {
                    Some(w) => Box::new(WeightedFactor::new(Arc::clone(f), w.clone()))
                        as Box<dyn estimate_core::Factor>,
                    None => Box::new(SharedFactor(Arc::clone(f))) as Box<dyn estimate_core::Factor>,
                })
                .collect(),
            values,
            fixed,
        };
        levenberg_marquardt(&mut graph, &self.config.lm).ok()?;
        let mut consistent = true;
        for ((_, f), w) in factors.iter().zip(&closure_weights) {
            if let Some(w) = w {
                let within = 2.0 * f.error(&graph.values).ok()? <= threshold;
                if within != (w.get() >= 0.5) {
                    consistent = false;
                    break;
                }
            }
        }
        if consistent {
            return Some(graph.values);
        }
        let mut plain = FactorGraph {
            factors: factors
                .iter()
                .map(|(_, f)| {
                    Box::new(SharedFactor(Arc::clone(f))) as Box<dyn estimate_core::Factor>
                })
                .collect(),
            values: graph.values,
            fixed: graph.fixed,
        };
        let report = gnc(
            &mut plain,
            &GncParams {
                threshold: Some(threshold),
                scope: RobustScope::LoopClosures,
                lm: self.config.lm,
                ..GncParams::default()
            },
        )
        .ok()?;
        for (w, r) in closure_weights.iter().zip(&report.weights) {
            if let Some(w) = w {
                w.set(if *r >= 0.5 { 1.0 } else { 0.0 });
            }
        }
        Some(plain.values)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// Two laps of a 40-keyframe circle (radius 4 m): the odometry chain has a heading bias
    /// within its covariance, the second lap has six true closures to the first and one wrong
    /// one (1.5 m, 0.4 rad off). Returns the closer after the re-optimisation, the true poses
    /// and the wrong closure's edge index.
    fn two_laps(consistency: ClosureConsistency) -> (LoopCloser, Vec<SE2>, usize) {
        let n = 80_u32;
        let truth: Vec<SE2> = (0..n)
            .map(|i| {
                let a = 2.0 * core::f64::consts::PI * f64::from(i) / 40.0;
                SE2::new(4.0 * a.sin(), 4.0 * (1.0 - a.cos()), a)
            })
            .collect();
        let mut closer = LoopCloser::new(LoopClosureConfig {
            enabled: false,
            consistency,
            ..LoopClosureConfig::default()
        });
        let sigma = Matrix3::from_diagonal(&nalgebra::Vector3::new(4e-4, 4e-4, 1e-4));
        let mut pose = SE2::identity();
        for (i, t) in truth.iter().enumerate() {
            let edge = (i > 0).then(|| {
                let z = truth[i - 1].inverse().compose(t);
                // heading bias 0.006 rad per edge (0.6 σ), alternating lateral error 1 cm
                let s = if i % 2 == 0 { 0.01 } else { -0.01 };
                (SE2::new(z.x(), z.y() + s, z.theta() + 0.006), sigma)
            });
            if let Some((z, _)) = &edge {
                pose = pose.compose(z);
            }
            closer.add_keyframe(Key::new('x', i as u64), pose, Vec::new(), edge);
        }
        let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(4e-4, 4e-4, 2.5e-5));
        for i in [2, 8, 15, 22, 29, 36] {
            let z = truth[i].inverse().compose(&truth[i + 40]);
            closer.push_closure(i, i + 40, z, cov);
        }
        let wrong = closer.graph.edges.len();
        let z = truth[10].inverse().compose(&truth[52]);
        closer.push_closure(10, 52, SE2::new(z.x() + 1.5, z.y(), z.theta() + 0.4), cov);
        closer.optimise();
        (closer, truth, wrong)
    }

    fn max_position_error(closer: &LoopCloser, truth: &[SE2]) -> f64 {
        closer
            .graph
            .keyframes
            .iter()
            .zip(truth)
            .map(|(k, t)| (k.pose.x() - t.x()).hypot(k.pose.y() - t.y()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn gnc_rejects_an_injected_wrong_closure_and_keeps_the_true_ones() {
        let (gnc, truth, wrong) = two_laps(ClosureConsistency::Gnc);
        let (plain, _, _) = two_laps(ClosureConsistency::None);
        for (index, e) in gnc.graph.edges.iter().enumerate() {
            let expected = if index == wrong { 0.0 } else { 1.0 };
            assert_eq!(e.weight, expected, "edge {index}: {e:?}");
        }
        assert_eq!(gnc.counts().rejected, 1);
        assert_eq!(gnc.counts().accepted, 7);
        // the emitted factor's weight is the decision
        assert_eq!(
            gnc.weights
                .iter()
                .find(|(i, _)| *i == wrong)
                .unwrap()
                .1
                .get(),
            0.0
        );
        // without the consistency check the wrong closure bends the map
        assert_eq!(plain.counts().rejected, 0);
        let (e_gnc, e_plain) = (
            max_position_error(&gnc, &truth),
            max_position_error(&plain, &truth),
        );
        println!("max position error: gnc {e_gnc:.3} m, none {e_plain:.3} m");
        assert!(e_gnc < 0.25, "{e_gnc}");
        assert!(e_plain > 3.0 * e_gnc, "{e_plain} vs {e_gnc}");
    }
}
