//! Correspondences: closest-point search ([`KdTree2`]), Zhang's adaptive distance gate
//! ([`ZhangRejection`]) and robust weighting ([`Kernel`]).

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::MatchError;

/// A static 2-D k-d tree over a point set (median splits, stored implicitly in one array), for
/// the closest-point queries of ICP step 1 (seed 001).
#[derive(Debug, Clone)]
pub struct KdTree2 {
    /// The points, permuted into k-d order; `index[i]` is the original index of `points[i]`.
    points: Vec<Point2<f64>>,
    index: Vec<u32>,
}

impl KdTree2 {
    /// Build the tree (O(n log² n)).
    #[must_use]
    pub fn new(points: &[Point2<f64>]) -> Self {
        let mut items: Vec<(Point2<f64>, u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (*p, i as u32))
            .collect();
        build(&mut items, 0);
        let (points, index) = items.into_iter().unzip();
        Self { points, index }
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the tree holds no point.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The closest point to `q` within distance `max_dist`: `(original index, distance)`.
    #[must_use]
    pub fn nearest(&self, q: &Point2<f64>, max_dist: f64) -> Option<(usize, f64)> {
        let mut best = (usize::MAX, max_dist * max_dist);
        self.search(q, 0, self.points.len(), 0, &mut best);
        (best.0 != usize::MAX).then(|| (self.index[best.0] as usize, best.1.sqrt()))
    }

    /// The original indices of the `k` closest points to `q` (nearest first), at most `k`.
    #[must_use]
    pub fn k_nearest(&self, q: &Point2<f64>, k: usize) -> Vec<usize> {
        let mut heap: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        self.search_k(q, 0, self.points.len(), 0, k, &mut heap);
        heap.into_iter()
            .map(|(_, i)| self.index[i] as usize)
            .collect()
    }

    fn search(&self, q: &Point2<f64>, lo: usize, hi: usize, depth: usize, best: &mut (usize, f64)) {
        if hi <= lo {
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let p = &self.points[mid];
        let d2 = (p - q).norm_squared();
        if d2 < best.1 {
            *best = (mid, d2);
        }
        let diff = if depth % 2 == 0 { q.x - p.x } else { q.y - p.y };
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(q, near.0, near.1, depth + 1, best);
        if diff * diff < best.1 {
            self.search(q, far.0, far.1, depth + 1, best);
        }
    }

    /// The `k` nearest in `heap`, kept sorted by squared distance (so the worst is the last).
    fn search_k(
        &self,
        q: &Point2<f64>,
        lo: usize,
        hi: usize,
        depth: usize,
        k: usize,
        heap: &mut Vec<(f64, usize)>,
    ) {
        if hi <= lo || k == 0 {
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let p = &self.points[mid];
        let d2 = (p - q).norm_squared();
        let worst = |h: &Vec<(f64, usize)>| {
            if h.len() < k {
                f64::INFINITY
            } else {
                h[k - 1].0
            }
        };
        if d2 < worst(heap) {
            let at = heap.partition_point(|e| e.0 <= d2);
            heap.insert(at, (d2, mid));
            heap.truncate(k);
        }
        let diff = if depth % 2 == 0 { q.x - p.x } else { q.y - p.y };
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search_k(q, near.0, near.1, depth + 1, k, heap);
        if diff * diff < worst(heap) {
            self.search_k(q, far.0, far.1, depth + 1, k, heap);
        }
    }
}

fn build(items: &mut [(Point2<f64>, u32)], depth: usize) {
    if items.len() <= 1 {
        return;
    }
    let mid = items.len() / 2;
    let axis = depth % 2;
    items.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
    let (left, right) = items.split_at_mut(mid);
    build(left, depth + 1);
    build(&mut right[1..], depth + 1);
}

/// Zhang's adaptive maximum tolerable distance `D_max` (Z. Zhang, "Iterative point matching for
/// registration of free-form curves and surfaces", IJCV 13(2), 1994, Sec. 4.2; used by seed 001,
/// eq. 6: a pair with `d_i > D_max` gets weight 0).
///
/// From the mean `μ` and standard deviation `σ` of the distances of the pairs accepted in the
/// previous iteration (`d_i ≤ D_max`), with `D` the data resolution:
///
/// - `μ < D` (registration quite good): `D_max = μ + 3σ`;
/// - `μ < 3D` (still good): `D_max = μ + 2σ`;
/// - `μ < 6D` (not too bad): `D_max = μ + σ`;
/// - otherwise (bad): `D_max = ξ`. Zhang picks `ξ` at the valley of the distance histogram; here
///   `ξ` is the median of the accepted distances (a documented simplification).
///
/// The first iteration uses `initial_dmax` (Zhang suggests `20 D`). `D_max` is never below
/// `min_dmax`, so a noise-free perfect match does not gate itself to nothing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZhangRejection {
    /// `D`, the resolution of the data [m] (about the spacing of neighbouring scan points).
    pub resolution: f64,
    /// `D_max` of the first iteration [m].
    pub initial_dmax: f64,
    /// Floor of `D_max` [m].
    pub min_dmax: f64,
}

impl Default for ZhangRejection {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            initial_dmax: 1.0,
            min_dmax: 0.02,
        }
    }
}

impl ZhangRejection {
    /// Check the options.
    ///
    /// # Errors
    /// [`MatchError::InvalidInput`] when a distance is not positive.
    pub fn validate(&self) -> Result<(), MatchError> {
        if self.resolution > 0.0 && self.initial_dmax > 0.0 && self.min_dmax > 0.0 {
            Ok(())
        } else {
            Err(MatchError::InvalidInput(
                "rejection distances must be positive".to_owned(),
            ))
        }
    }

    /// The next `D_max` from the distances of the current pairs (those `≤ dmax` are used).
    #[must_use]
    pub fn update(&self, distances: &[f64], dmax: f64) -> f64 {
        let accepted = || distances.iter().copied().filter(|d| *d <= dmax);
        let count = accepted().count();
        if count < 2 {
            return dmax;
        }
        let n = count as f64;
        let mu = accepted().sum::<f64>() / n;
        let var = accepted().map(|d| (d - mu) * (d - mu)).sum::<f64>() / (n - 1.0);
        let sigma = var.sqrt();
        let d = self.resolution;
        let next = if mu < d {
            mu + 3.0 * sigma
        } else if mu < 3.0 * d {
            mu + 2.0 * sigma
        } else if mu < 6.0 * d {
            mu + sigma
        } else {
            let mut sorted: Vec<f64> = accepted().collect();
            let mid = sorted.len() / 2;
            let (_, m, _) = sorted.select_nth_unstable_by(mid, f64::total_cmp);
            *m
        };
        next.max(self.min_dmax)
    }
}

/// Extra weighting of the gated correspondences (iteratively reweighted least squares).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Kernel {
    /// Weight 1 for every gated pair (plain seed-001 eq. 6 with 0/1 weights).
    #[default]
    None,
    /// Keep only the best `keep` fraction of the gated pairs (trimmed ICP, Chetverikov et al.
    /// 2002).
    Trimmed {
        /// Fraction kept, in `(0, 1]`.
        keep: f64,
    },
    /// Huber: `w = 1` for `|r| ≤ k`, else `k / |r|` (Huber 1964).
    Huber {
        /// Threshold [m].
        k: f64,
    },
    /// Cauchy: `w = 1 / (1 + (r / k)²)`.
    Cauchy {
        /// Scale [m].
        k: f64,
    },
}

impl Kernel {
    /// Check the parameter.
    ///
    /// # Errors
    /// [`MatchError::InvalidInput`] when it is out of range.
    pub fn validate(&self) -> Result<(), MatchError> {
        let ok = match *self {
            Kernel::None => true,
            Kernel::Trimmed { keep } => keep > 0.0 && keep <= 1.0,
            Kernel::Huber { k } | Kernel::Cauchy { k } => k > 0.0,
        };
        if ok {
            Ok(())
        } else {
            Err(MatchError::InvalidInput(format!(
                "bad kernel parameter {self:?}"
            )))
        }
    }

    /// Weights for residual magnitudes `r` of pairs already gated by `D_max` (`gated[i]` false
    /// means weight 0). Returns the weights and how many are non-zero.
    #[must_use]
    pub fn weights(&self, r: &[f64], gated: &[bool]) -> (Vec<f64>, usize) {
        let mut w: Vec<f64> = gated.iter().map(|g| if *g { 1.0 } else { 0.0 }).collect();
        match *self {
            Kernel::None => {}
            Kernel::Trimmed { keep } => {
                let mut idx: Vec<usize> = (0..r.len()).filter(|i| gated[*i]).collect();
                let n_keep = ((idx.len() as f64) * keep).ceil() as usize;
                if n_keep < idx.len() {
                    idx.select_nth_unstable_by(n_keep, |a, b| r[*a].abs().total_cmp(&r[*b].abs()));
                    for &i in &idx[n_keep..] {
                        w[i] = 0.0;
                    }
                }
            }
            Kernel::Huber { k } => {
                for (wi, ri) in w.iter_mut().zip(r) {
                    if *wi > 0.0 && ri.abs() > k {
                        *wi = k / ri.abs();
                    }
                }
            }
            Kernel::Cauchy { k } => {
                for (wi, ri) in w.iter_mut().zip(r) {
                    if *wi > 0.0 {
                        let u = ri / k;
                        *wi = 1.0 / (1.0 + u * u);
                    }
                }
            }
        }
        let n = w.iter().filter(|x| **x > 0.0).count();
        (w, n)
    }
}
