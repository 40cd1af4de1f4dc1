//! Correlative scan matching (E. Olson, "Real-time correlative scan matching", ICRA 2009): an
//! exhaustive search over a window of `(x, y, θ)` around the initial guess, scoring each pose by
//! the sum of a likelihood field of the reference at the moved current points. It finds the
//! global best in the window regardless of the initial error, so it seeds ICP when the odometry
//! guess is outside ICP's basin of convergence.
//!
//! As in Olson's multi-resolution variant (Sec. IV-B): the fine likelihood grid `L` (cell
//! `resolution`, value `exp(−d²/2σ²)` with `d` the distance to the nearest reference point) is
//! max-pooled into a coarse grid `L_k[i, j] = max_{0≤a,b<k} L[i+a, j+b]`, so the coarse score of a
//! block of `k × k` translations bounds every fine score in it. Blocks are evaluated at every
//! rotation, then refined best-first at full resolution until the best fine score is at least
//! the next block's bound: the result is the exact maximum over the fine search grid. The angular
//! step is `resolution / r_max` (`r_max` the largest range of the current scan) so that no point
//! moves more than one cell between rotations.

use estimate_manifold::SE2;
use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use super::{MatchError, check_points, check_pose};

/// Half-widths of the search window around the initial guess.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchWindow {
    /// ± x [m].
    pub x: f64,
    /// ± y [m].
    pub y: f64,
    /// ± θ [rad].
    pub theta: f64,
}

impl SearchWindow {
    /// Check the window.
    ///
    /// # Errors
    /// [`MatchError::InvalidInput`] for negative or non-finite widths or `θ > π`.
    pub fn validate(&self) -> Result<(), MatchError> {
        let ok = [self.x, self.y, self.theta]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
            && self.theta <= core::f64::consts::PI;
        if ok {
            Ok(())
        } else {
            Err(MatchError::InvalidInput(format!(
                "bad search window {self:?}"
            )))
        }
    }
}

/// Grid options of the correlative search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorrelativeConfig {
    /// Fine cell size [m].
    pub resolution: f64,
    /// Standard deviation of the likelihood field [m].
    pub sigma: f64,
    /// Coarse blocks are `coarse_factor × coarse_factor` fine cells.
    pub coarse_factor: usize,
    /// At most this many current points are scored (evenly subsampled).
    pub max_points: usize,
}

impl Default for CorrelativeConfig {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            sigma: 0.08,
            coarse_factor: 6,
            max_points: 200,
        }
    }
}

impl CorrelativeConfig {
    /// Check the options.
    ///
    /// # Errors
    /// [`MatchError::InvalidInput`] for non-positive values.
    pub fn validate(&self) -> Result<(), MatchError> {
        if self.resolution > 0.0
            && self.sigma > 0.0
            && self.coarse_factor >= 1
            && self.max_points >= 3
        {
            Ok(())
        } else {
            Err(MatchError::InvalidInput(format!(
                "bad correlative options {self:?}"
            )))
        }
    }
}

/// The best pose of a correlative search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrelativeResult {
    /// The pose taking current points into the reference frame.
    pub pose: SE2,
    /// Mean likelihood per scored point, in `[0, 1]`.
    pub score: f64,
}

/// A row-major grid of `f32` values.
struct Grid {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Grid {
    #[inline]
    fn at(&self, i: isize, j: isize) -> f32 {
        if i < 0 || j < 0 || i as usize >= self.w || j as usize >= self.h {
            0.0
        } else {
            self.v[j as usize * self.w + i as usize]
        }
    }

    /// `out[i, j] = max_{0≤a,b<k} self[i+a, j+b]` (separable sliding maximum).
    fn max_pool(&self, k: usize) -> Grid {
        let mut tmp = vec![0.0f32; self.v.len()];
        for j in 0..self.h {
            for i in 0..self.w {
                let mut m = 0.0f32;
                for a in 0..k.min(self.w - i) {
                    m = m.max(self.v[j * self.w + i + a]);
                }
                tmp[j * self.w + i] = m;
            }
        }
        let mut out = vec![0.0f32; self.v.len()];
        for j in 0..self.h {
            for i in 0..self.w {
                let mut m = 0.0f32;
                for b in 0..k.min(self.h - j) {
                    m = m.max(tmp[(j + b) * self.w + i]);
                }
                out[j * self.w + i] = m;
            }
        }
        Grid {
            w: self.w,
            h: self.h,
            v: out,
        }
    }
}

/// Search the window around `initial_guess` for the pose maximising the likelihood of `current`
/// in the field of `reference`. See the [module docs](self).
///
/// # Errors
/// [`MatchError::InvalidInput`] for bad points, guess or options, or a grid that would be too
/// large (more than 16 M cells).
pub fn correlative_search(
    reference: &[Point2<f64>],
    current: &[Point2<f64>],
    initial_guess: &SE2,
    window: &SearchWindow,
    config: &CorrelativeConfig,
) -> Result<CorrelativeResult, MatchError> {
    window.validate()?;
    config.validate()?;
    check_points("reference", reference)?;
    check_points("current", current)?;
    check_pose(initial_guess)?;
    let res = config.resolution;
    let sigma = config.sigma;
    let pad = 3.0 * sigma;
    let (mut lo, mut hi) = (reference[0].coords, reference[0].coords);
    for p in reference {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    lo -= Vector2::repeat(pad);
    hi += Vector2::repeat(pad);
    let w = ((hi.x - lo.x) / res).ceil() as usize + 1;
    let h = ((hi.y - lo.y) / res).ceil() as usize + 1;
    if w.saturating_mul(h) > 16_000_000 {
        return Err(MatchError::InvalidInput(format!(
            "correlative grid of {w}×{h} cells is too large; raise the resolution"
        )));
    }
    // Fine likelihood field by stamping a Gaussian patch around each reference point.
    let mut fine = Grid {
        w,
        h,
        v: vec![0.0; w * h],
    };
    let rad = (pad / res).ceil() as isize;
    for p in reference {
        let ci = ((p.x - lo.x) / res).floor() as isize;
        let cj = ((p.y - lo.y) / res).floor() as isize;
        for dj in -rad..=rad {
            let j = cj + dj;
            if j < 0 || j as usize >= h {
                continue;
            }
            let y = lo.y + (j as f64 + 0.5) * res;
            for di in -rad..=rad {
                let i = ci + di;
                if i < 0 || i as usize >= w {
                    continue;
                }
                let x = lo.x + (i as f64 + 0.5) * res;
                let d2 = (x - p.x).powi(2) + (y - p.y).powi(2);
                let val = (-d2 / (2.0 * sigma * sigma)).exp() as f32;
                let cell = &mut fine.v[j as usize * w + i as usize];
                if val > *cell {
                    *cell = val;
                }
            }
        }
    }
    let k = config.coarse_factor;
    let coarse = fine.max_pool(k);

    // Subsample the current points.
    let stride = current.len().div_ceil(config.max_points).max(1);
    let pts: Vec<Point2<f64>> = current.iter().step_by(stride).copied().collect();
    let r_max = pts.iter().map(|p| p.coords.norm()).fold(res, f64::max);
    let dtheta = (res / r_max).min(window.theta.max(1e-9));
    let n_theta = (window.theta / dtheta).floor() as isize;
    let wx = (window.x / res).round() as isize;
    let wy = (window.y / res).round() as isize;
    let t0 = initial_guess.translation();
    let th0 = initial_guess.theta();

    // Cell indices of the points at each rotation, translation = guess.
    let mut cells: Vec<Vec<(isize, isize)>> = Vec::with_capacity((2 * n_theta + 1) as usize);
    for a in -n_theta..=n_theta {
        let th = th0 + a as f64 * dtheta;
        let (s, c) = th.sin_cos();
        cells.push(
            pts.iter()
                .map(|p| {
                    let x = c * p.x - s * p.y + t0.x;
                    let y = s * p.x + c * p.y + t0.y;
                    (
                        ((x - lo.x) / res).floor() as isize,
                        ((y - lo.y) / res).floor() as isize,
                    )
                })
                .collect(),
        );
    }
    let score = |grid: &Grid, cs: &[(isize, isize)], ox: isize, oy: isize| -> f32 {
        cs.iter().map(|(i, j)| grid.at(i + ox, j + oy)).sum()
    };
    // Coarse blocks: (bound, rotation index, block start ox, oy).
    let kk = k as isize;
    let mut blocks: Vec<(f32, usize, isize, isize)> = Vec::new();
    for (ai, cs) in cells.iter().enumerate() {
        let mut ox = -wx;
        while ox <= wx {
            let mut oy = -wy;
            while oy <= wy {
                blocks.push((score(&coarse, cs, ox, oy), ai, ox, oy));
                oy += kk;
            }
            ox += kk;
        }
    }
    blocks.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = (f32::NEG_INFINITY, 0usize, 0isize, 0isize);
    for &(bound, ai, bx, by) in &blocks {
        if bound <= best.0 {
            break;
        }
        let cs = &cells[ai];
        for ox in bx..(bx + kk).min(wx + 1) {
            for oy in by..(by + kk).min(wy + 1) {
                let s = score(&fine, cs, ox, oy);
                if s > best.0 {
                    best = (s, ai, ox, oy);
                }
            }
        }
    }
    let (s, ai, ox, oy) = best;
    let theta = th0 + (ai as isize - n_theta) as f64 * dtheta;
    Ok(CorrelativeResult {
        pose: SE2::new(t0.x + ox as f64 * res, t0.y + oy as f64 * res, theta),
        score: f64::from(s) / pts.len() as f64,
    })
}
