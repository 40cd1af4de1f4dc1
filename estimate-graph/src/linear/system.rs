//! Assembly of the Gauss-Newton normal equations `H δ = −g`, `H = Σ AₖᵀAₖ`, `g = Σ Aₖᵀbₖ`, block-
//! sparse over the free variables.
//!
//! Storage is faer's compressed sparse column layout of the **upper** triangle, with one twist
//! that makes assembly cache-friendly: the diagonal blocks are stored whole (their strictly-lower
//! entries are present but ignored by the Cholesky, which reads `Side::Upper` only). Every column of
//! variable `j` then has the same row structure — the variables `i ≤ j` that share a factor with
//! `j`, each a dense run of `dim(i)` rows — so the columns of `j` form one dense column-major
//! *panel* of `len(j) × dim(j)` values, and block `(i, j)` sits at a fixed offset inside it. The
//! pattern is computed once from the factors' keys; each factor knows the base offsets of its
//! blocks, and accumulation is a sequence of small dense `JᵢᵀJⱼ` products written straight into
//! the panel, with no search and no allocation.

use std::collections::BTreeMap;

use estimate_core::Key;

/// The free variables of a problem in solve order: key, tangent dimension and the offset of its
/// first scalar column.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct VariableLayout {
    keys: Vec<Key>,
    dims: Vec<usize>,
    offsets: Vec<usize>,
    index: BTreeMap<Key, usize>,
    total: usize,
}

impl VariableLayout {
    /// A layout of `(key, dim)` pairs in the given order.
    #[must_use]
    pub fn new(variables: impl IntoIterator<Item = (Key, usize)>) -> Self {
        let mut layout = Self::default();
        for (key, dim) in variables {
            if layout.index.contains_key(&key) {
                continue;
            }
            layout.index.insert(key, layout.keys.len());
            layout.keys.push(key);
            layout.dims.push(dim);
            layout.offsets.push(layout.total);
            layout.total += dim;
        }
        layout
    }

    /// The number of variables.
    #[must_use]
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether there are no variables.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The total scalar dimension `Σ dim`.
    #[must_use]
    pub fn total_dim(&self) -> usize {
        self.total
    }

    /// The index of `key`, if it is a variable of this layout.
    #[must_use]
    pub fn index_of(&self, key: Key) -> Option<usize> {
        self.index.get(&key).copied()
    }

    /// The key of variable `index`.
    #[must_use]
    pub fn key(&self, index: usize) -> Key {
        self.keys[index]
    }

    /// The keys in order.
    #[must_use]
    pub fn keys(&self) -> &[Key] {
        &self.keys
    }

    /// The dimension of variable `index`.
    #[must_use]
    pub fn dim(&self, index: usize) -> usize {
        self.dims[index]
    }

    /// The first scalar column of variable `index`.
    #[must_use]
    pub fn offset(&self, index: usize) -> usize {
        self.offsets[index]
    }

    /// The variable owning scalar column `column`.
    #[must_use]
    pub fn variable_of_column(&self, column: usize) -> Option<usize> {
        if column >= self.total {
            return None;
        }
        Some(self.offsets.partition_point(|&o| o <= column) - 1)
    }
}

/// The compressed-sparse-column pattern of the upper triangle (plus whole diagonal blocks) of
/// `H`, as faer reads it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SparsePattern {
    /// The matrix dimension.
    pub dim: usize,
    /// Column pointers (`dim + 1` entries).
    pub col_ptr: Vec<usize>,
    /// Row indices, sorted within each column.
    pub row_idx: Vec<usize>,
}

/// The normal equations `H δ = −g` over a [`VariableLayout`], with the per-factor block offsets
/// precomputed.
#[derive(Debug, Clone)]
pub struct NormalEquations {
    pattern: SparsePattern,
    /// Values of `H`, aligned with `pattern.row_idx`.
    values: Vec<f64>,
    /// `g = Aᵀ b`.
    gradient: Vec<f64>,
    /// Start of variable `j`'s panel in `values`.
    panel_base: Vec<usize>,
    /// Rows per column in variable `j`'s panel.
    panel_len: Vec<usize>,
    /// Positions of the diagonal entries of `H` in `values`.
    diagonal: Vec<usize>,
    /// Per factor: the free-variable index of each key (`usize::MAX` for fixed keys).
    factor_vars: Vec<Vec<usize>>,
    /// Per factor: for each ordered key pair `(p, q)` (row-major `p * k + q`), the base position of
    /// block `(var p, var q)` when `var p ≤ var q`, else `usize::MAX`.
    factor_blocks: Vec<Vec<usize>>,
    dims: Vec<usize>,
    offsets: Vec<usize>,
}

const NONE: usize = usize::MAX;

impl NormalEquations {
    /// The pattern of `H` for factors touching the given variables: `factor_vars[f]` lists, per
    /// key of factor `f` in its key order, the variable index in `layout` or `None` for a fixed
    /// (or otherwise eliminated) variable.
    #[must_use]
    pub fn new(layout: &VariableLayout, factor_vars: &[Vec<Option<usize>>]) -> Self {
        let n_vars = layout.len();
        // Neighbours i <= j of every variable j (including j itself).
        let mut upper: Vec<Vec<usize>> = (0..n_vars).map(|j| vec![j]).collect();
        for vars in factor_vars {
            for a in vars.iter().flatten() {
                for b in vars.iter().flatten() {
                    if a < b {
                        upper[*b].push(*a);
                    }
                }
            }
        }
        for list in &mut upper {
            list.sort_unstable();
            list.dedup();
        }
        let dim = layout.total_dim();
        let mut col_ptr = Vec::with_capacity(dim + 1);
        let mut row_idx = Vec::new();
        let mut panel_base = Vec::with_capacity(n_vars);
        let mut panel_len = Vec::with_capacity(n_vars);
        // row offset of block (i, j) inside j's panel column
        let mut row_offset: Vec<BTreeMap<usize, usize>> = Vec::with_capacity(n_vars);
        col_ptr.push(0);
        for (j, list) in upper.iter().enumerate() {
            let len: usize = list.iter().map(|&i| layout.dim(i)).sum();
            panel_base.push(row_idx.len());
            panel_len.push(len);
            let mut offsets = BTreeMap::new();
            let mut off = 0;
            for &i in list {
                offsets.insert(i, off);
                off += layout.dim(i);
            }
            row_offset.push(offsets);
            for _ in 0..layout.dim(j) {
                for &i in list {
                    let o = layout.offset(i);
                    row_idx.extend(o..o + layout.dim(i));
                }
                col_ptr.push(row_idx.len());
            }
        }
        let mut diagonal = Vec::with_capacity(dim);
        for j in 0..n_vars {
            let r = row_offset[j].get(&j).copied().unwrap_or(0);
            for c in 0..layout.dim(j) {
                diagonal.push(panel_base[j] + c * panel_len[j] + r + c);
            }
        }
        let mut fv = Vec::with_capacity(factor_vars.len());
        let mut fb = Vec::with_capacity(factor_vars.len());
        for vars in factor_vars {
            let k = vars.len();
            let mut blocks = vec![NONE; k * k];
            for (p, a) in vars.iter().enumerate() {
                for (q, b) in vars.iter().enumerate() {
                    if let (Some(a), Some(b)) = (a, b) {
                        if a <= b {
                            let r = row_offset[*b].get(a).copied().unwrap_or(0);
                            blocks[p * k + q] = panel_base[*b] + r;
                        }
                    }
                }
            }
            fv.push(vars.iter().map(|v| v.unwrap_or(NONE)).collect());
            fb.push(blocks);
        }
        let nnz = row_idx.len();
        Self {
            pattern: SparsePattern {
                dim,
                col_ptr,
                row_idx,
            },
            values: vec![0.0; nnz],
            gradient: vec![0.0; dim],
            panel_base,
            panel_len,
            diagonal,
            factor_vars: fv,
            factor_blocks: fb,
            dims: (0..n_vars).map(|i| layout.dim(i)).collect(),
            offsets: (0..n_vars).map(|i| layout.offset(i)).collect(),
        }
    }

    /// The sparsity pattern (fixed for the life of the problem).
    #[must_use]
    pub fn pattern(&self) -> &SparsePattern {
        &self.pattern
    }

    /// The values of `H` aligned with [`pattern`](Self::pattern)`.row_idx`.
    #[must_use]
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The gradient `g = Aᵀ b` (the step solves `H δ = −g`).
    #[must_use]
    pub fn gradient(&self) -> &[f64] {
        &self.gradient
    }

    /// The positions of the diagonal entries of `H` in [`values`](Self::values).
    #[must_use]
    pub fn diagonal_positions(&self) -> &[usize] {
        &self.diagonal
    }

    /// The diagonal entries of `H`.
    pub fn diagonal(&self) -> impl Iterator<Item = f64> + '_ {
        self.diagonal.iter().map(|&p| self.values[p])
    }

    /// The entry `H[(r, c)]` of the full symmetric matrix (a search; for tests and diagnostics).
    #[must_use]
    pub fn get(&self, r: usize, c: usize) -> f64 {
        let (r, c) = if r <= c { (r, c) } else { (c, r) };
        let col = &self.pattern.row_idx[self.pattern.col_ptr[c]..self.pattern.col_ptr[c + 1]];
        col.binary_search(&r)
            .map_or(0.0, |i| self.values[self.pattern.col_ptr[c] + i])
    }

    /// Resets `H` and `g` to zero before an assembly.
    pub fn clear(&mut self) {
        self.values.fill(0.0);
        self.gradient.fill(0.0);
    }

    /// Adds factor `factor`'s whitened linearisation: residual `b` (length `m`) and one Jacobian
    /// per key, each `m × dim(key)` in column-major order (nalgebra's layout). Jacobians of fixed
    /// keys are ignored.
    ///
    /// # Panics
    /// If `factor` is out of range or the slices do not match the dimensions given at
    /// construction (a programming error of the caller, never of user data).
    pub fn add_factor(&mut self, factor: usize, residual: &[f64], jacobians: &[&[f64]]) {
        // the pose-graph cases — square Jacobians of SE(2) or SE(3) blocks — with loop bounds
        // known at compile time, which the compiler unrolls and vectorises
        match residual.len() {
            3 if self.all_dims(factor, 3) => {
                return self.add_factor_square::<3>(factor, residual, jacobians);
            }
            6 if self.all_dims(factor, 6) => {
                return self.add_factor_square::<6>(factor, residual, jacobians);
            }
            _ => {}
        }
        let m = residual.len();
        let vars = &self.factor_vars[factor];
        let blocks = &self.factor_blocks[factor];
        let k = vars.len();
        for (p, &a) in vars.iter().enumerate() {
            if a == NONE {
                continue;
            }
            let jp = jacobians[p];
            let da = self.dims[a];
            let g = &mut self.gradient[self.offsets[a]..self.offsets[a] + da];
            for (c, gc) in g.iter_mut().enumerate() {
                let col = &jp[c * m..(c + 1) * m];
                *gc += dot(col, residual);
            }
            for (q, &b) in vars.iter().enumerate() {
                let base = blocks[p * k + q];
                if b == NONE || base == NONE {
                    continue;
                }
                let jq = jacobians[q];
                let len = self.panel_len[b];
                for c in 0..self.dims[b] {
                    let colq = &jq[c * m..(c + 1) * m];
                    let dst = &mut self.values[base + c * len..base + c * len + da];
                    for (r, d) in dst.iter_mut().enumerate() {
                        *d += dot(&jp[r * m..(r + 1) * m], colq);
                    }
                }
            }
        }
    }

    /// Whether every free variable of `factor` has dimension `d`.
    fn all_dims(&self, factor: usize, d: usize) -> bool {
        self.factor_vars[factor]
            .iter()
            .all(|&a| a == NONE || self.dims[a] == d)
    }

    /// [`add_factor`](Self::add_factor) for an `N`-dimensional residual and `N × N` Jacobians.
    fn add_factor_square<const N: usize>(
        &mut self,
        factor: usize,
        residual: &[f64],
        jacobians: &[&[f64]],
    ) {
        let Ok(b) = <&[f64; N]>::try_from(residual) else {
            return;
        };
        let vars = &self.factor_vars[factor];
        let blocks = &self.factor_blocks[factor];
        let k = vars.len();
        for (p, &a) in vars.iter().enumerate() {
            if a == NONE {
                continue;
            }
            let jp = columns::<N>(jacobians[p]);
            let g = &mut self.gradient[self.offsets[a]..self.offsets[a] + N];
            for (gc, col) in g.iter_mut().zip(&jp) {
                *gc += dot_n(col, b);
            }
            for (q, &bq) in vars.iter().enumerate() {
                let base = blocks[p * k + q];
                if bq == NONE || base == NONE {
                    continue;
                }
                let jq = columns::<N>(jacobians[q]);
                let len = self.panel_len[bq];
                for (c, colq) in jq.iter().enumerate() {
                    let dst = &mut self.values[base + c * len..base + c * len + N];
                    for (d, colp) in dst.iter_mut().zip(&jp) {
                        *d += dot_n(colp, colq);
                    }
                }
            }
        }
    }

    /// The variable dimension of `index`.
    #[must_use]
    pub fn variable_dim(&self, index: usize) -> usize {
        self.dims[index]
    }

    /// The panel of variable `j`: base position and rows per column (for diagnostics).
    #[must_use]
    pub fn panel(&self, j: usize) -> (usize, usize) {
        (self.panel_base[j], self.panel_len[j])
    }
}

/// The `N` columns of a column-major `N × N` matrix (zeros if the slice is too short, which
/// the callers' dimension checks rule out).
#[inline]
fn columns<const N: usize>(m: &[f64]) -> [[f64; N]; N] {
    let mut out = [[0.0; N]; N];
    for (c, col) in out.iter_mut().enumerate() {
        if let Some(src) = m.get(c * N..(c + 1) * N) {
            col.copy_from_slice(src);
        }
    }
    out
}

#[inline]
fn dot_n<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
