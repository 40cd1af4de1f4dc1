//! PL-ICP: ICP with the point-to-line metric (A. Censi, "An ICP variant using a point-to-line
//! metric", ICRA 2008), solved by Gauss-Newton on SE(2).
//!
//! The reference scan becomes a parry2d [`Polyline`] joining consecutive beams
//! ([`ReferencePolyline`]), broken where the range jumps (occlusion edges). Each current point
//! `cᵢ`, moved by the running estimate `X`, is projected onto the polyline with parry's BVH
//! (`project_local_point_and_get_location`, the distance-bounded sibling of
//! `project_local_point_and_get_feature`, which also yields the segment); the residual is its
//! signed distance to the segment's line, `rᵢ = nᵢᵀ (X cᵢ − aᵢ)`, `nᵢ` the unit normal and `aᵢ`
//! the projection. Pairs are gated by Zhang's adaptive `D_max` on the Euclidean distance to the
//! segment (as in [`super::point_to_point`]) and optionally reweighted by a
//! [`Kernel`](super::Kernel).
//!
//! Gauss-Newton: with the right perturbation `X · Exp(ξ)`,
//! `∂rᵢ/∂ξ = nᵢᵀ R [I | J cᵢ]`, `J = [[0, −1], [1, 0]]`; each iteration solves
//! `(Σ wᵢ Jᵢᵀ Jᵢ) ξ = −Σ wᵢ Jᵢᵀ rᵢ` and sets `X ← X · Exp(ξ)`. Censi solves the same metric in
//! closed form with a Lagrange multiplier; Gauss-Newton with re-association each step has the
//! same quadratic convergence near the solution.

use estimate_manifold::{LieGroup, SE2};
use nalgebra::{Matrix3, Point2, RowVector3, Vector2, Vector3};
use parry2d_f64::shape::{CompositeShapeRef, Polyline, SegmentPointLocation};
use serde::{Deserialize, Serialize};

use super::covariance::{check_degeneracy, hessian_covariance};
use super::{
    Alignment, IcpConfig, MatchError, ScanMatcher, check_points, check_pose, rms_radius,
    seed_pose,
};

/// How the reference points are joined into segments.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolylineConfig {
    /// Consecutive points farther apart than `break_distance + break_relative · r` are not
    /// joined (`r` the larger of their ranges) [m].
    pub break_distance: f64,
    /// Range-proportional part of the break threshold [m per m].
    pub break_relative: f64,
}

impl Default for PolylineConfig {
    fn default() -> Self {
        Self {
            break_distance: 0.3,
            break_relative: 0.1,
        }
    }
}

/// The reference scan as a parry2d polyline through consecutive points.
#[derive(Debug, Clone)]
pub struct ReferencePolyline {
    polyline: Polyline,
}

/// One point-to-line correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineMatch {
    /// Index of the segment in the polyline.
    pub segment: u32,
    /// The projection of the query point on the segment.
    pub foot: Point2<f64>,
    /// Unit normal of the segment's line.
    pub normal: Vector2<f64>,
    /// Euclidean distance from the query point to the segment [m].
    pub distance: f64,
}

impl ReferencePolyline {
    /// Join consecutive points (beam order) closer than the break threshold.
    ///
    /// # Errors
    /// [`MatchError::TooFewCorrespondences`] when fewer than 2 segments result.
    pub fn new(points: &[Point2<f64>], config: &PolylineConfig) -> Result<Self, MatchError> {
        let mut indices = Vec::with_capacity(points.len());
        for i in 1..points.len() {
            let (a, b) = (points[i - 1], points[i]);
            let d = (b - a).norm();
            let r = a.coords.norm().max(b.coords.norm());
            if d > 1e-9 && d <= config.break_distance + config.break_relative * r {
                indices.push([(i - 1) as u32, i as u32]);
            }
        }
        if indices.len() < 2 {
            return Err(MatchError::TooFewCorrespondences {
                found: indices.len(),
                needed: 2,
            });
        }
        Ok(Self {
            polyline: Polyline::new(points.to_vec(), Some(indices)),
        })
    }

    /// The parry2d polyline.
    #[must_use]
    pub fn polyline(&self) -> &Polyline {
        &self.polyline
    }

    /// The closest segment to `p` within `max_dist`.
    #[must_use]
    pub fn project(&self, p: &Point2<f64>, max_dist: f64) -> Option<LineMatch> {
        let (seg, (proj, _loc)) =
            CompositeShapeRef(&self.polyline).project_local_point_and_get_location(p, max_dist, false)?;
        let _: SegmentPointLocation = _loc;
        let s = self.polyline.segment(seg);
        let dir = s.b - s.a;
        let len = dir.norm();
        if len <= 0.0 {
            return None;
        }
        let normal = Vector2::new(-dir.y, dir.x) / len;
        Some(LineMatch {
            segment: seg,
            foot: proj.point,
            normal,
            distance: (proj.point - p).norm(),
        })
    }
}

/// PL-ICP (Censi 2008). See the [module docs](self).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointToLineIcp {
    /// ICP options.
    pub config: IcpConfig,
    /// How the reference polyline is built.
    pub polyline: PolylineConfig,
}

impl PointToLineIcp {
    /// A matcher with these options and the default polyline construction.
    #[must_use]
    pub fn new(config: IcpConfig) -> Self {
        Self {
            config,
            polyline: PolylineConfig::default(),
        }
    }
}

/// The linear system of one pass at `pose`.
struct Pass {
    h: Matrix3<f64>,
    g: Vector3<f64>,
    ss: f64,
    ss_plain: f64,
    n: usize,
}

impl PointToLineIcp {
    fn pass(
        &self,
        reference: &ReferencePolyline,
        current: &[Point2<f64>],
        pose: &SE2,
        dmax: &mut f64,
        update_gate: bool,
        matches: &mut Vec<Option<LineMatch>>,
        needed: usize,
    ) -> Result<Pass, MatchError> {
        let cfg = &self.config;
        let search = 2.0 * dmax.max(cfg.rejection.initial_dmax);
        matches.clear();
        let rot = pose.rotation().to_matrix();
        let mut dist = Vec::with_capacity(current.len());
        let mut res = Vec::with_capacity(current.len());
        for c in current {
            let p = Point2::from(pose.act(&c.coords));
            let m = reference.project(&p, search);
            dist.push(m.map_or(f64::INFINITY, |m| m.distance));
            res.push(m.map_or(f64::INFINITY, |m| m.normal.dot(&(p - m.foot))));
            matches.push(m);
        }
        if update_gate {
            *dmax = cfg.rejection.update(&dist, *dmax);
        }
        let gated: Vec<bool> = dist.iter().map(|d| *d <= *dmax).collect();
        let (w, n) = cfg.kernel.weights(&res, &gated);
        if n < needed {
            return Err(MatchError::TooFewCorrespondences { found: n, needed });
        }
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        let (mut ss, mut ss_plain) = (0.0, 0.0);
        for (i, m) in matches.iter().enumerate() {
            let (Some(m), wi) = (m, w[i]) else { continue };
            if wi <= 0.0 {
                continue;
            }
            let c = current[i];
            let nb = rot.transpose() * m.normal;
            let row = RowVector3::new(nb.x, nb.y, nb.x * -c.y + nb.y * c.x);
            let r = res[i];
            h += row.transpose() * row * wi;
            g += row.transpose() * (wi * r);
            ss += wi * r * r;
            ss_plain += r * r;
        }
        Ok(Pass {
            h,
            g,
            ss,
            ss_plain,
            n,
        })
    }
}

impl ScanMatcher for PointToLineIcp {
    fn name(&self) -> &'static str {
        "point_to_line"
    }

    fn align(
        &self,
        reference: &[Point2<f64>],
        current: &[Point2<f64>],
        initial_guess: &SE2,
    ) -> Result<Alignment, MatchError> {
        let cfg = &self.config;
        cfg.validate()?;
        check_points("reference", reference)?;
        check_points("current", current)?;
        check_pose(initial_guess)?;
        let needed = cfg
            .min_correspondences
            .max((cfg.min_inlier_fraction * current.len() as f64).ceil() as usize)
            .max(3);
        if current.len() < needed {
            return Err(MatchError::TooFewCorrespondences {
                found: current.len(),
                needed,
            });
        }
        let polyline = ReferencePolyline::new(reference, &self.polyline)?;
        let ell = rms_radius(current);
        let mut pose = seed_pose(cfg, reference, current, initial_guess)?;
        let mut dmax = cfg.rejection.initial_dmax;
        let mut matches = Vec::with_capacity(current.len());
        let mut converged = false;
        let mut last_change = f64::INFINITY;
        let mut iterations = 0;
        while iterations < cfg.max_iterations {
            iterations += 1;
            let pass = self.pass(&polyline, current, &pose, &mut dmax, true, &mut matches, needed)?;
            check_degeneracy(&pass.h, ell, cfg.degeneracy_ratio)?;
            let Some(step) = pass.h.cholesky().map(|c| c.solve(&(-pass.g))) else {
                return Err(MatchError::Degenerate {
                    eigenvalues: Vector3::zeros(),
                    direction: Vector3::zeros(),
                });
            };
            pose = pose.compose(&SE2::exp(&step));
            last_change = (step.fixed_rows::<2>(0).norm() / cfg.translation_tolerance)
                .max(step[2].abs() / cfg.rotation_tolerance);
            if last_change <= 1.0 {
                converged = true;
                break;
            }
        }
        if !converged {
            return Err(MatchError::NotConverged {
                iterations,
                last_change,
            });
        }
        let pass = self.pass(&polyline, current, &pose, &mut dmax, false, &mut matches, needed)?;
        let eig = check_degeneracy(&pass.h, ell, cfg.degeneracy_ratio)?;
        let covariance = hessian_covariance(&pass.h, pass.ss, pass.n)?;
        Ok(Alignment {
            pose,
            covariance,
            iterations,
            rms: (pass.ss_plain / pass.n as f64).sqrt(),
            inlier_fraction: pass.n as f64 / current.len() as f64,
            hessian_eigenvalues: eig,
        })
    }
}
