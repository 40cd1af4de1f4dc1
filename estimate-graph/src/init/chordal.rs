//! Chordal initialisation: rotations from the linear chordal relaxation projected onto SO(n),
//! then translations by linear least squares with the rotations fixed.
//!
//! This is the two-stage method of Martinec & Pajdla 2007 ("Robust rotation and translation
//! estimation in multiview reconstruction", CVPR) as surveyed and evaluated for SLAM by Carlone,
//! Tron, Daniilidis & Dellaert 2015 ("Initialization techniques for 3D SLAM: a survey on rotation
//! estimation and its use in pose graph optimization", ICRA; the "chordal relaxation"):
//!
//! 1. **Rotation relaxation.** Drop the constraint `Rᵢ ∈ SO(n)` and solve the linear least
//!    squares problem `min Σ wᵢⱼ ‖Rⱼ − Rᵢ Zᵢⱼ‖²_F` over unconstrained `n × n` matrices, with the
//!    fixed pose's rotation held at the identity. Row `k` of `Rⱼ − Rᵢ Zᵢⱼ` involves only row `k`
//!    of `Rᵢ` and `Rⱼ`, so the `n²` unknowns per pose split into `n` independent problems with
//!    the same normal matrix: with `xᵢ = Rᵢᵀ eₖ`, the residual is `xⱼ − Zᵢⱼᵀ xᵢ`. We assemble that
//!    block-sparse normal matrix once (`n × n` blocks), factorise it once with the crate's sparse
//!    Cholesky, and solve for the `n` right-hand sides.
//! 2. **Projection.** Each `R̂ᵢ` is replaced by the nearest rotation in the Frobenius norm,
//!    `U diag(1, …, det(UVᵀ)) Vᵀ` from the SVD `R̂ᵢ = U S Vᵀ` (the orthogonal Procrustes
//!    projection used by Carlone et al. 2015).
//! 3. **Translations.** With the rotations fixed, `tⱼ − tᵢ = Rᵢ tᵢⱼ` is linear in the
//!    translations; we solve it by least squares whitened with the edge's translation
//!    information expressed in the measurement frame, `Sₜ Zᵀ (Rᵢᵀ(tⱼ − tᵢ) − tᵢⱼ)` (the
//!    first-order translation part of `Log(Z⁻¹ Xᵢ⁻¹ Xⱼ)`), with the fixed pose at the origin.
//!
//! The rotation weight `wᵢⱼ` is the isotropic part of the edge's rotation information
//! (`Ω_θθ` in SE(2), `tr(Ω_φφ)/3` in SE(3)): the chordal cost `‖Rⱼ − RᵢZ‖²_F ≈ 2‖φ‖²` for small
//! errors, so this weights each edge like the geodesic cost up to a common factor.
//!
//! SE(2) uses `n = 2` (the rotation's columns are its `(cos, sin)` pairs), SE(3) `n = 3`.

use std::collections::BTreeMap;

use estimate_core::{Key, Values};
use estimate_manifold::{LieGroup, SE2, SE3, SO2, SO3};
use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};

use crate::graph::{GraphBuildError, pose_key, se3_of};
use crate::init::odometry;
use crate::io::{FilePose, PoseGraphFile};
use crate::linear::{
    LinearSolver, LinearSolverError, NormalEquations, SparseCholesky, VariableLayout,
};

/// One edge in the form the relaxation needs.
struct Edge {
    from: usize,
    to: usize,
    /// `Z`'s rotation matrix (`n × n`).
    rotation: DMatrix<f64>,
    /// `Z`'s translation (`n`).
    translation: DVector<f64>,
    /// Rotation weight `w`.
    weight: f64,
    /// Square-root translation information `Sₜ` (`n × n`, `SₜᵀSₜ = Ω_tt`).
    sqrt_translation: DMatrix<f64>,
}

/// Chordal-initialised values for every pose of `file`, with `root` at the identity.
///
/// # Errors
/// [`GraphBuildError::Disconnected`] when some pose is not connected to `root` (found by the
/// same breadth-first search as [`odometry`](crate::init::odometry)),
/// [`GraphBuildError::BadPose`] for an invalid quaternion or an information matrix whose
/// translation or rotation block is not positive definite, or when the relaxation's normal
/// equations are singular.
pub fn chordal(file: &PoseGraphFile, root: u64) -> Result<Values, GraphBuildError> {
    // connectivity (and the same errors) as odometry composition; cheap, linear.
    odometry(file, root)?;
    let ids = file.pose_ids();
    let se3 = file.pose_dim() == Some(6);
    let n = if se3 { 3 } else { 2 };
    // free variables: every id but the root, in id order
    let mut index: BTreeMap<u64, usize> = BTreeMap::new();
    let mut free_ids = Vec::new();
    for &id in &ids {
        if id != root {
            index.insert(id, free_ids.len());
            free_ids.push(id);
        }
    }
    let root_index = usize::MAX;
    let var = |id: u64| index.get(&id).copied().unwrap_or(root_index);
    let mut edges = Vec::with_capacity(file.edges.len());
    for e in &file.edges {
        if e.from == e.to {
            continue;
        }
        let bad = |reason: &str| GraphBuildError::BadPose {
            line: e.line,
            reason: format!("chordal initialisation: {reason}"),
        };
        let (rotation, translation) = match e.measurement {
            FilePose::Se2 { x, y, theta } => {
                let r = SO2::from_angle(theta).matrix();
                (
                    DMatrix::from_column_slice(2, 2, r.as_slice()),
                    DVector::from_column_slice(Vector2::new(x, y).as_slice()),
                )
            }
            FilePose::Se3 { .. } => {
                let z = se3_of(&e.measurement, e.line)?;
                let r: Matrix3<f64> = z.rotation().matrix();
                let t: Vector3<f64> = z.translation();
                (
                    DMatrix::from_column_slice(3, 3, r.as_slice()),
                    DVector::from_column_slice(t.as_slice()),
                )
            }
        };
        if rotation.nrows() != n {
            return Err(bad("edge dimension differs from the file's poses"));
        }
        let dim = e.information.nrows();
        if dim != if se3 { 6 } else { 3 } || e.information.ncols() != dim {
            return Err(bad("information matrix has the wrong size"));
        }
        let omega_t = e.information.view((0, 0), (n, n)).into_owned();
        let omega_r = e.information.view((n, n), (dim - n, dim - n)).into_owned();
        let weight = omega_r.trace() / (dim - n) as f64;
        if !(weight.is_finite() && weight > 0.0) {
            return Err(bad("rotation information is not positive"));
        }
        let chol = omega_t
            .cholesky()
            .ok_or_else(|| bad("translation information is not positive definite"))?;
        // SₜᵀSₜ = Ω with Sₜ = Lᵀ
        let sqrt_translation = chol.l().transpose();
        edges.push(Edge {
            from: var(e.from),
            to: var(e.to),
            rotation,
            translation,
            weight,
            sqrt_translation,
        });
    }
    let layout = VariableLayout::new(free_ids.iter().map(|&id| (pose_key(id), n)));
    let factor_vars: Vec<Vec<Option<usize>>> = edges
        .iter()
        .map(|e| {
            [e.from, e.to]
                .iter()
                .map(|&v| (v != root_index).then_some(v))
                .collect()
        })
        .collect();
    let singular = |what: &str, err: LinearSolverError| GraphBuildError::BadPose {
        line: 0,
        reason: format!("chordal initialisation: the {what} system is singular ({err})"),
    };

    // 1. rotation relaxation
    let mut normal = NormalEquations::new(&layout, &factor_vars);
    let zero = vec![0.0; n];
    for (k, e) in edges.iter().enumerate() {
        let s = e.weight.sqrt();
        let ji = -(e.rotation.transpose() * s);
        let jj = DMatrix::<f64>::identity(n, n) * s;
        normal.add_factor(k, &zero, &[ji.as_slice(), jj.as_slice()]);
    }
    let mut solver = SparseCholesky::new();
    solver
        .analyze(normal.pattern())
        .map_err(|err| singular("rotation", err))?;
    solver
        .factorize(normal.values())
        .map_err(|err| singular("rotation", err))?;
    let total = layout.total_dim();
    // columns[k][v*n..v*n+n] = R̂_vᵀ e_k (row k of R̂_v)
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(n);
    for k in 0..n {
        // gradient at x_free = 0, x_root = e_k: g = Σ Jᵀ r0, r0 = √w (x_j − Zᵀ x_i)
        let mut rhs = vec![0.0; total];
        let mut ek = DVector::<f64>::zeros(n);
        ek[k] = 1.0;
        let origin = DVector::<f64>::zeros(n);
        for e in &edges {
            if e.from != root_index && e.to != root_index {
                continue;
            }
            let xi = if e.from == root_index { &ek } else { &origin };
            let xj = if e.to == root_index { &ek } else { &origin };
            let r0 = (xj - e.rotation.transpose() * xi) * e.weight.sqrt();
            let s = e.weight.sqrt();
            if e.from != root_index {
                let g = -(&e.rotation * &r0) * s;
                add_to(&mut rhs, e.from * n, &g);
            }
            if e.to != root_index {
                add_to(&mut rhs, e.to * n, &(&r0 * s));
            }
        }
        for v in &mut rhs {
            *v = -*v;
        }
        solver
            .solve_in_place(&mut rhs)
            .map_err(|err| singular("rotation", err))?;
        rows.push(rhs);
    }
    let mut rotations: Vec<DMatrix<f64>> = Vec::with_capacity(free_ids.len());
    for v in 0..free_ids.len() {
        let approx = DMatrix::from_fn(n, n, |r, c| rows[r][v * n + c]);
        rotations.push(project_to_rotation(&approx));
    }

    // 2. translations with the rotations fixed
    let mut normal = NormalEquations::new(&layout, &factor_vars);
    let identity = DMatrix::<f64>::identity(n, n);
    for (k, e) in edges.iter().enumerate() {
        let ri = if e.from == root_index {
            &identity
        } else {
            &rotations[e.from]
        };
        let w = &e.sqrt_translation * e.rotation.transpose();
        let jj = &w * ri.transpose();
        let ji = -&jj;
        let b = -(&w * &e.translation);
        normal.add_factor(k, b.as_slice(), &[ji.as_slice(), jj.as_slice()]);
    }
    solver
        .analyze(normal.pattern())
        .map_err(|err| singular("translation", err))?;
    solver
        .factorize(normal.values())
        .map_err(|err| singular("translation", err))?;
    let mut t: Vec<f64> = normal.gradient().iter().map(|g| -g).collect();
    solver
        .solve_in_place(&mut t)
        .map_err(|err| singular("translation", err))?;

    let mut values = Values::new();
    let non_finite = |id: u64| GraphBuildError::BadPose {
        line: 0,
        reason: format!("chordal initialisation: pose {id} is not finite"),
    };
    if se3 {
        values.insert(pose_key(root), SE3::identity());
    } else {
        values.insert(pose_key(root), SE2::identity());
    }
    for (v, &id) in free_ids.iter().enumerate() {
        let r = &rotations[v];
        let tv = &t[v * n..v * n + n];
        if !(r.iter().chain(tv).all(|x| x.is_finite())) {
            return Err(non_finite(id));
        }
        let key: Key = pose_key(id);
        if se3 {
            let m = Matrix3::from_fn(|a, b| r[(a, b)]);
            values.insert(
                key,
                SE3::from_parts(
                    SO3::from_matrix_unchecked(&m),
                    Vector3::new(tv[0], tv[1], tv[2]),
                ),
            );
        } else {
            let theta = r[(1, 0)].atan2(r[(0, 0)]);
            values.insert(
                key,
                SE2::from_parts(SO2::from_angle(theta), Vector2::new(tv[0], tv[1])),
            );
        }
    }
    Ok(values)
}

fn add_to(dst: &mut [f64], offset: usize, src: &DVector<f64>) {
    for (d, s) in dst[offset..offset + src.len()].iter_mut().zip(src.iter()) {
        *d += s;
    }
}

/// The rotation nearest to `m` in the Frobenius norm: `U diag(1, …, 1, det(UVᵀ)) Vᵀ` from the
/// SVD `m = U S Vᵀ` (the classical orthogonal Procrustes solution with the determinant fixed
/// to +1, flipping the direction of the smallest singular value). A rank-deficient `m` still gives a rotation.
#[must_use]
pub fn project_to_rotation(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let svd = m.clone().svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return DMatrix::identity(n, n);
    };
    let det = (&u * &v_t).determinant();
    let mut d = DMatrix::<f64>::identity(n, n);
    if det < 0.0 {
        // flip the direction of the smallest singular value
        let smallest = svd
            .singular_values
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(n - 1, |(i, _)| i);
        d[(smallest, smallest)] = -1.0;
    }
    u * d * v_t
}
