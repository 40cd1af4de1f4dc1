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
//!
//! When the re-association flips between correspondence sets (a limit cycle, see
//! [`super::limit_cycle`]) the run continues from the cycle's lowest-cost iterate and reports it
//! in [`Alignment::limit_cycle`](super::Alignment::limit_cycle), or fails with
//! [`MatchError::NotConverged`] when the cycle is wider than
//! [`IcpConfig::max_cycle_spread`](super::IcpConfig::max_cycle_spread).

use estimate_manifold::{LieGroup, SE2};
use nalgebra::{Matrix3, Point2, RowVector3, Vector2, Vector3};
use parry2d_f64::shape::{CompositeShapeRef, Polyline, SegmentPointLocation};
use serde::{Deserialize, Serialize};

use super::covariance::{check_degeneracy, hessian_covariance};
use super::limit_cycle::{CycleDetector, CycleOutcome, Visit};
use super::{
    Alignment, IcpConfig, MatchError, ScanMatcher, check_inputs, converged, rms_radius, seed_pose,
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
    /// Corner rejection: a segment whose chain turns by more than this angle [rad] between the
    /// line fitted to the `CORNER_WINDOW` vertices before it and the one fitted to those after it
    /// gets no correspondence. Between two beams straddling a corner the polyline cuts the
    /// corner, so the point-to-line residual of a point near the corner is biased by up to the
    /// beam spacing times the corner's sagitta; that bias, not noise, made the Monte Carlo NEES
    /// of the covariance about 2× its χ² bound (see `tests/icp_covariance.rs`). `π` disables it.
    pub corner_angle: f64,
}

impl Default for PolylineConfig {
    fn default() -> Self {
        Self {
            break_distance: 0.3,
            break_relative: 0.1,
            corner_angle: 0.5,
        }
    }
}

/// The reference scan as a parry2d polyline through consecutive points.
#[derive(Debug, Clone)]
pub struct ReferencePolyline {
    polyline: Polyline,
    /// Per segment: the unit normal of the line fitted (principal axes) to the segment's
    /// vertices and up to `NORMAL_HALF_WINDOW` more on each side along the same chain; a single
    /// noisy segment between close beams has a badly tilted normal (1 cm noise on 3 cm spacing
    /// tilts it by ~0.3 rad), which would hide a corridor's degeneracy.
    normals: Vec<Vector2<f64>>,
    /// Per segment: whether it is usable (not at a corner, see [`PolylineConfig::corner_angle`]).
    usable: Vec<bool>,
    /// Per vertex: whether it ends a chain (a projection onto it is off the measured surface).
    chain_end: Vec<bool>,
}

/// Extra chain vertices on each side used for a segment's normal.
const NORMAL_HALF_WINDOW: usize = 2;

/// Chain vertices on each side of a segment fitted for the corner test.
const CORNER_WINDOW: usize = 4;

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
        // Chain id of every vertex: consecutive joined vertices share one.
        let mut chain = vec![usize::MAX; points.len()];
        let mut next_id = 0;
        for [a, b] in &indices {
            let (a, b) = (*a as usize, *b as usize);
            if chain[a] == usize::MAX {
                chain[a] = next_id;
                next_id += 1;
            }
            chain[b] = chain[a];
        }
        let normals = indices
            .iter()
            .map(|[a, b]| {
                let (a, b) = (*a as usize, *b as usize);
                let id = chain[a];
                let lo = a.saturating_sub(NORMAL_HALF_WINDOW);
                let hi = (b + NORMAL_HALF_WINDOW).min(points.len() - 1);
                let nb = (lo..=hi).filter(|i| chain[*i] == id).map(|i| points[i]);
                let d = points[b] - points[a];
                let raw = Vector2::new(-d.y, d.x) / d.norm();
                let fitted = fit_normal(nb).unwrap_or(raw);
                if fitted.dot(&raw) < 0.0 {
                    -fitted
                } else {
                    fitted
                }
            })
            .collect();
        let side = |range: core::ops::RangeInclusive<usize>, id: usize| -> Option<Vector2<f64>> {
            let pts = range.filter(|i| chain[*i] == id).map(|i| points[i]);
            (pts.clone().count() >= 3)
                .then(|| fit_normal(pts))
                .flatten()
        };
        let cos_limit = config.corner_angle.min(core::f64::consts::FRAC_PI_2).cos();
        let usable = indices
            .iter()
            .map(|[a, b]| {
                if config.corner_angle >= core::f64::consts::PI {
                    return true;
                }
                let (a, b) = (*a as usize, *b as usize);
                let id = chain[a];
                let before = side(a.saturating_sub(CORNER_WINDOW)..=a, id);
                let after = side(b..=(b + CORNER_WINDOW).min(points.len() - 1), id);
                match (before, after) {
                    // Undirected lines: |cos| of the angle between the two normals.
                    (Some(u), Some(v)) => u.dot(&v).abs() >= cos_limit,
                    _ => true,
                }
            })
            .collect();
        let mut degree = vec![0u8; points.len()];
        for [a, b] in &indices {
            degree[*a as usize] += 1;
            degree[*b as usize] += 1;
        }
        Ok(Self {
            polyline: Polyline::new(points.to_vec(), Some(indices)),
            normals,
            usable,
            chain_end: degree.iter().map(|d| *d == 1).collect(),
        })
    }

    /// The parry2d polyline.
    #[must_use]
    pub fn polyline(&self) -> &Polyline {
        &self.polyline
    }

    /// The closest segment to `p` within `max_dist`; with `strict`, `None` also when that
    /// segment is at a corner ([`PolylineConfig::corner_angle`]) or the closest point is the end
    /// of a chain (the point is beyond the measured surface).
    #[must_use]
    pub fn project(&self, p: &Point2<f64>, max_dist: f64, strict: bool) -> Option<LineMatch> {
        let (seg, (proj, loc)) = CompositeShapeRef(&self.polyline)
            .project_local_point_and_get_location(p, max_dist, false)?;
        if strict && !*self.usable.get(seg as usize)? {
            return None;
        }
        if let (true, SegmentPointLocation::OnVertex(v)) = (strict, loc) {
            let vertex = self.polyline.indices().get(seg as usize)?[v as usize];
            if *self.chain_end.get(vertex as usize)? {
                return None;
            }
        }
        let normal = *self.normals.get(seg as usize)?;
        Some(LineMatch {
            segment: seg,
            foot: proj.point,
            normal,
            distance: (proj.point - p).norm(),
        })
    }
}

/// Unit normal of the principal-axes line through `pts` (None for fewer than 2 distinct points).
/// Takes a cloneable iterator (two passes: mean, then scatter) so the callers need no buffer.
fn fit_normal(pts: impl Iterator<Item = Point2<f64>> + Clone) -> Option<Vector2<f64>> {
    let count = pts.clone().count();
    if count < 2 {
        return None;
    }
    let n = count as f64;
    let mean = pts.clone().map(|p| p.coords).sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let d = p.coords - mean;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    if sxx + syy <= 0.0 {
        return None;
    }
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some(Vector2::new(-phi.sin(), phi.cos()))
}

/// PL-ICP (Censi 2008). See the [module docs](self).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointToLineIcp {
    /// ICP options.
    pub config: IcpConfig,
    /// How the reference polyline is built.
    pub polyline: PolylineConfig,
    /// Which covariance is reported.
    pub covariance: CovarianceMode,
}

/// The covariance PL-ICP reports.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CovarianceMode {
    /// `σ̂² H⁻¹` from the residuals ([`super::covariance`]); treats the reference as exact and the
    /// residuals as independent, so it is optimistic (mean NEES 4.5–5.1 for 3 dof on the
    /// simulated room, see `tests/icp_covariance.rs`).
    #[default]
    Hessian,
    /// Censi's closed form ("An accurate closed-form estimate of ICP's covariance", ICRA 2007):
    /// `Cov = H⁻¹ (∂²J/∂x∂z) Σ_z (∂²J/∂x∂z)ᵀ H⁻¹` over the range readings `z` of *both* scans,
    /// with the correspondences fixed at the solution; each reading has variance `σ²`
    /// (`range_sigma`, or when `None` estimated from the residuals as
    /// `Σ wᵢ rᵢ² / ((N − 3)/N · Σᵢ wᵢ ‖∂rᵢ/∂z‖²)`, which the `D_max` gate biases low). With
    /// the true `σ` it is consistent on the simulated room (mean NEES 3.15 and 3.61 for 3 dof).
    Censi {
        /// Standard deviation of one range reading [m], if known.
        range_sigma: Option<f64>,
    },
}

impl PointToLineIcp {
    /// A matcher with these options and the default polyline construction.
    #[must_use]
    pub fn new(config: IcpConfig) -> Self {
        Self {
            config,
            polyline: PolylineConfig::default(),
            covariance: CovarianceMode::Hessian,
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
    w: Vec<f64>,
}

impl PointToLineIcp {
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &self,
        reference: &ReferencePolyline,
        current: &[Point2<f64>],
        pose: &SE2,
        dmax: &mut f64,
        (update_gate, strict): (bool, bool),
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
            let m = reference.project(&p, search, strict);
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
            w,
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
        let needed = check_inputs(cfg, reference, current, initial_guess)?;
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
        let mut iterations = 0;
        let mut cycle = None;
        // Two phases: all segments (the widest basin), then from that solution without the
        // corner segments and chain ends (see `PolylineConfig::corner_angle`) to remove their bias.
        for strict in [false, true] {
            let mut done_ok = false;
            let mut last_change = f64::INFINITY;
            let mut phase_iterations = 0;
            let mut visits = CycleDetector::default();
            cycle = None;
            while phase_iterations < cfg.max_iterations {
                iterations += 1;
                phase_iterations += 1;
                let pass = self.pass(
                    &polyline,
                    current,
                    &pose,
                    &mut dmax,
                    (true, strict),
                    &mut matches,
                    needed,
                )?;
                visits.record(Visit {
                    pose,
                    cost: pass.ss / pass.n as f64,
                    dmax,
                });
                check_degeneracy(&pass.h, ell, cfg.degeneracy_ratio)?;
                let Some(step) = pass.h.cholesky().map(|c| c.solve(&(-pass.g))) else {
                    return Err(MatchError::Degenerate {
                        eigenvalues: Vector3::zeros(),
                        direction: Vector3::zeros(),
                    });
                };
                pose = pose.compose(&SE2::exp(&step));
                let (done, change) = converged(
                    cfg,
                    phase_iterations,
                    step.fixed_rows::<2>(0).norm(),
                    step[2],
                    last_change,
                );
                last_change = change;
                if done {
                    done_ok = true;
                    break;
                }
                let at_cap = phase_iterations == cfg.max_iterations;
                let detected = visits
                    .revisit(cfg, &pose)
                    .or_else(|| at_cap.then(|| visits.stagnation(cfg)).flatten());
                match detected {
                    Some(CycleOutcome::Best(best, found)) => {
                        pose = best.pose;
                        dmax = best.dmax;
                        cycle = Some(found);
                        done_ok = true;
                        break;
                    }
                    Some(CycleOutcome::TooWide(spread)) => {
                        return Err(MatchError::NotConverged {
                            iterations,
                            last_change: spread,
                        });
                    }
                    None => {}
                }
            }
            if !done_ok {
                return Err(MatchError::NotConverged {
                    iterations,
                    last_change,
                });
            }
        }
        let pass = self.pass(
            &polyline,
            current,
            &pose,
            &mut dmax,
            (false, true),
            &mut matches,
            needed,
        )?;
        // The re-association loop may stop on a limit cycle up to `cycle_factor` × the
        // tolerances away from a minimum; with the final correspondences frozen the cost is a
        // fixed least-squares problem whose minimum the covariance describes: solve it.
        let (pose, pass) = refine_fixed(current, pose, &mut matches, pass);
        let eig = check_degeneracy(&pass.h, ell, cfg.degeneracy_ratio)?;
        let mut covariance = match self.covariance {
            CovarianceMode::Hessian => hessian_covariance(&pass.h, pass.ss, pass.n)?,
            CovarianceMode::Censi { range_sigma } => censi_covariance(
                &polyline,
                reference,
                current,
                &pose,
                &matches,
                &pass,
                range_sigma,
            )?,
        };
        if let Some(c) = &cycle {
            covariance += c.scatter;
        }
        Ok(Alignment {
            // Unit rotation: the guess may carry the rounding drift of a chain of compositions.
            pose: pose.normalized(),
            covariance,
            iterations,
            rms: (pass.ss_plain / pass.n as f64).sqrt(),
            inlier_fraction: pass.n as f64 / current.len() as f64,
            hessian_eigenvalues: eig,
            limit_cycle: cycle,
        })
    }
}

/// Gauss-Newton iterations (at most `REFINE_ITERATIONS`, until the step is below 1e-10) of the
/// point-to-line cost with the correspondences of `pass` held fixed (each current point to its
/// segment's line through `foot` with `normal`, weights kept); returns the pose and the system
/// at it, with the feet moved to the projections of the final points on their lines.
fn refine_fixed(
    current: &[Point2<f64>],
    mut pose: SE2,
    matches: &mut [Option<LineMatch>],
    pass: Pass,
) -> (SE2, Pass) {
    let system = |pose: &SE2, matches: &[Option<LineMatch>], w: &[f64]| {
        let rot = pose.rotation().to_matrix();
        let (mut h, mut g, mut ss, mut ss_plain) = (Matrix3::zeros(), Vector3::zeros(), 0.0, 0.0);
        for (i, m) in matches.iter().enumerate() {
            let (Some(m), wi) = (m, w[i]) else { continue };
            if wi <= 0.0 {
                continue;
            }
            let c = current[i];
            let p = Point2::from(pose.act(&c.coords));
            let r = m.normal.dot(&(p - m.foot));
            let nb = rot.transpose() * m.normal;
            let row = RowVector3::new(nb.x, nb.y, nb.x * -c.y + nb.y * c.x);
            h += row.transpose() * row * wi;
            g += row.transpose() * (wi * r);
            ss += wi * r * r;
            ss_plain += r * r;
        }
        (h, g, ss, ss_plain)
    };
    let mut accepted = pass;
    for _ in 0..REFINE_ITERATIONS {
        let Some(step) = accepted.h.cholesky().map(|c| c.solve(&(-accepted.g))) else {
            break;
        };
        let next = pose.compose(&SE2::exp(&step));
        let (h, g, ss, ss_plain) = system(&next, matches, &accepted.w);
        if ss > accepted.ss * (1.0 + 1e-12) {
            break;
        }
        pose = next;
        accepted = Pass {
            h,
            g,
            ss,
            ss_plain,
            ..accepted
        };
        if step.norm() < 1e-10 {
            break;
        }
    }
    for (i, m) in matches.iter_mut().enumerate() {
        if let Some(m) = m {
            let p = Point2::from(pose.act(&current[i].coords));
            m.foot = p - m.normal * m.normal.dot(&(p - m.foot));
        }
    }
    (pose, accepted)
}

/// Iteration cap of [`refine_fixed`] (Gauss-Newton on a fixed linear-in-translation problem
/// converges in a few steps).
const REFINE_ITERATIONS: usize = 10;

/// Censi's (2007) closed-form covariance for PL-ICP, see [`CovarianceMode::Censi`].
///
/// With `rᵢ = nᵢᵀ (X cᵢ − a)` and the segment `(q_j, q_{j+1})` hit at fraction `t`, the
/// first-order sensitivities to the ranges along the beams (`cᵢ = zᵢ uᵢ`, `q_j = ζ_j v_j`, sensors
/// at the frame origins) are `∂rᵢ/∂zᵢ = nᵢᵀ R uᵢ`, `∂rᵢ/∂ζ_j = −(1 − t) nᵢᵀ v_j` and
/// `∂rᵢ/∂ζ_{j+1} = −t nᵢᵀ v_{j+1}`; `∂²J/∂x∂z_k = Σᵢ wᵢ Jᵢᵀ ∂rᵢ/∂z_k` (the Gauss-Newton part).
fn censi_covariance(
    polyline: &ReferencePolyline,
    reference: &[Point2<f64>],
    current: &[Point2<f64>],
    pose: &SE2,
    matches: &[Option<LineMatch>],
    pass: &Pass,
    range_sigma: Option<f64>,
) -> Result<Matrix3<f64>, MatchError> {
    let rot = pose.rotation().to_matrix();
    let mut g_ref = vec![Vector3::zeros(); reference.len()];
    let mut s = Matrix3::zeros();
    let mut sens = 0.0;
    for (i, m) in matches.iter().enumerate() {
        let (Some(m), wi) = (m, pass.w[i]) else {
            continue;
        };
        if wi <= 0.0 {
            continue;
        }
        let c = current[i];
        let nb = rot.transpose() * m.normal;
        let jrow = Vector3::new(nb.x, nb.y, nb.x * -c.y + nb.y * c.x);
        let u = c.coords / c.coords.norm().max(1e-12);
        let dr_dz = m.normal.dot(&(rot * u));
        let g = jrow * (wi * dr_dz);
        s += g * g.transpose();
        let [ja, jb] = polyline.polyline.indices()[m.segment as usize];
        let (qa, qb) = (reference[ja as usize], reference[jb as usize]);
        let d = qb - qa;
        let t = ((m.foot - qa).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
        let va = qa.coords / qa.coords.norm().max(1e-12);
        let vb = qb.coords / qb.coords.norm().max(1e-12);
        let dra = -(1.0 - t) * m.normal.dot(&va);
        let drb = -t * m.normal.dot(&vb);
        g_ref[ja as usize] += jrow * (wi * dra);
        g_ref[jb as usize] += jrow * (wi * drb);
        sens += wi * (dr_dz * dr_dz + dra * dra + drb * drb);
    }
    for g in &g_ref {
        s += g * g.transpose();
    }
    let n = pass.n;
    if n <= 3 {
        return Err(MatchError::TooFewCorrespondences {
            found: n,
            needed: 4,
        });
    }
    let sigma2 = match range_sigma {
        Some(sig) => sig * sig,
        None => pass.ss / (sens * (n - 3) as f64 / n as f64).max(f64::MIN_POSITIVE),
    };
    let h_inv = pass.h.try_inverse().ok_or(MatchError::Degenerate {
        eigenvalues: Vector3::zeros(),
        direction: Vector3::zeros(),
    })?;
    let cov = h_inv * s * h_inv * sigma2;
    Ok(0.5 * (cov + cov.transpose()))
}
