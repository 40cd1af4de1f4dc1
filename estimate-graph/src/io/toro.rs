//! The TORO formats (Grisetti et al. 2007, "A tree parameterization for efficiently computing
//! maximum likelihood maps using gradient descent"; TORO's `treeoptimizer2` and `posegraph3`
//! loaders):
//!
//! - 2D: `VERTEX2 id x y θ` and `EDGE2 i j dx dy dθ I_xx I_xy I_yy I_θθ I_xθ I_yθ`;
//! - 3D: `VERTEX3 id x y z roll pitch yaw` and `EDGE3 i j x y z roll pitch yaw` followed by the 21
//!   upper-triangular entries, row by row, of the 6×6 information matrix over those six
//!   parameters in that order.
//!
//! **2D information order.** TORO's is not g2o's: after the three diagonal-and-xy entries it gives
//! the θθ entry before the two cross terms (`xx xy yy tt xt yt`, the order TORO's own loader reads
//! and the one GTSAM's `readG2o` applies to `EDGE2` lines). It is permuted here into the
//! project's symmetric `(x, y, θ)` matrix, and back by [`format_toro`].
//!
//! **3D conventions**, from TORO's source (`posegraph3.cpp`, `TreePoseGraph3::load` / `save`, and
//! `transformation3.hxx`): the angles give `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (TORO's
//! `Quaternion(phi, theta, psi)` builds exactly this matrix; `toAngles` inverts it with
//! `roll = atan2(r₂₁, r₂₂)`, `pitch = atan2(−r₂₀, √(r₂₁² + r₂₂²))`, `yaw = atan2(r₁₀, r₀₀)`,
//! the angles nalgebra's `euler_angles` returns, computing the pitch with an arcsine); the
//! information entries are read as `m[i][j]` for `0 ≤ i ≤ j < 6` over the file's parameters
//! `p = (x, y, z, roll, pitch, yaw)`. That matrix weighs errors of the *parameters*, not of the
//! project's tangent `ξ = (ρ, φ)` of the residual `r = Log(Z⁻¹ Xi⁻¹ Xj)`, so it is carried over
//! by the Jacobian of the parameterisation, as g2o's `EdgeSE3Euler` (its reader of `EDGE3`) does:
//! with `Z · Exp(ξ)` the perturbed measurement, `δp = M ξ` to first order where
//! `M = diag(R, E⁻¹)` — the translation moves by `R ρ`, and the Euler rates map to the body
//! angular velocity by
//!
//! ```text
//!     E(roll, pitch) = [1    0        −sin p      ]      φ = E · (δroll, δpitch, δyaw)
//!                      [0    cos r    sin r cos p ]
//!                      [0   −sin r    cos r cos p ]
//! ```
//!
//! (derived from `Rᵀ dR = [φ]×`; `det E = cos p`), so the cost `½ δpᵀ Ω_file δp` becomes
//! `½ ξᵀ (Mᵀ Ω_file M) ξ`. [`format_toro`] applies the inverse, `Ω_file = M⁻ᵀ Ω M⁻¹`, so a
//! graph read back gives the same cost to rounding. Both directions refuse a pitch at gimbal
//! lock (`|cos p| < 1e-9`), where the roll-pitch-yaw parameterisation, and with it the file's
//! information, is singular.

use std::fmt::Write as _;

use nalgebra::{DMatrix, Matrix3, Matrix6, Quaternion, UnitQuaternion};

use super::{Fields, FileEdge, FilePose, FileVertex, GraphIoError, PoseGraphFile, Record};

pub(crate) const VERTEX2: &str = "VERTEX2";
pub(crate) const EDGE2: &str = "EDGE2";
pub(crate) const VERTEX3: &str = "VERTEX3";
pub(crate) const EDGE3: &str = "EDGE3";

/// `|cos pitch|` below this is gimbal lock: the roll-pitch-yaw information cannot be converted.
const GIMBAL_LOCK: f64 = 1e-9;

/// Parses the fields after a TORO tag.
pub(crate) fn parse_line(tag: &str, f: &mut Fields<'_>) -> Result<Record, GraphIoError> {
    let line = f.line();
    match tag {
        VERTEX2 => Ok(Record::Vertex(FileVertex {
            id: f.id("id")?,
            pose: pose2(f)?,
            line,
        })),
        VERTEX3 => Ok(Record::Vertex(FileVertex {
            id: f.id("id")?,
            pose: pose3(f)?.0,
            line,
        })),
        EDGE3 => {
            let (from, to) = (f.id("id1")?, f.id("id2")?);
            let (measurement, rotation, [roll, pitch, _]) = pose3(f)?;
            let m = parameter_jacobian(&rotation, roll, pitch).ok_or_else(|| {
                f.error(
                    "pitch",
                    "a pitch away from ±π/2 (the roll-pitch-yaw information is singular at \
                     gimbal lock)",
                    &pitch.to_string(),
                )
            })?;
            let file_info = Matrix6::from_iterator(f.upper_triangular(6)?.iter().copied());
            let info = m.transpose() * file_info * m;
            Ok(Record::Edge(FileEdge {
                from,
                to,
                measurement,
                information: DMatrix::from_column_slice(6, 6, info.as_slice()),
                line,
            }))
        }
        _ => {
            let (from, to) = (f.id("id1")?, f.id("id2")?);
            let measurement = pose2(f)?;
            let xx = f.f64("I_xx")?;
            let xy = f.f64("I_xy")?;
            let yy = f.f64("I_yy")?;
            let tt = f.f64("I_tt")?;
            let xt = f.f64("I_xt")?;
            let yt = f.f64("I_yt")?;
            let information = DMatrix::from_row_slice(3, 3, &[xx, xy, xt, xy, yy, yt, xt, yt, tt]);
            Ok(Record::Edge(FileEdge {
                from,
                to,
                measurement,
                information,
                line,
            }))
        }
    }
}

fn pose2(f: &mut Fields<'_>) -> Result<FilePose, GraphIoError> {
    Ok(FilePose::Se2 {
        x: f.finite("x")?,
        y: f.finite("y")?,
        theta: f.finite("theta")?,
    })
}

/// `x y z roll pitch yaw` as a file pose, with its rotation matrix and the angles.
fn pose3(f: &mut Fields<'_>) -> Result<(FilePose, Matrix3<f64>, [f64; 3]), GraphIoError> {
    let translation = [f.finite("x")?, f.finite("y")?, f.finite("z")?];
    let angles = [f.finite("roll")?, f.finite("pitch")?, f.finite("yaw")?];
    let q = UnitQuaternion::from_euler_angles(angles[0], angles[1], angles[2]);
    let pose = FilePose::Se3 {
        translation,
        quaternion_xyzw: [q.i, q.j, q.k, q.w],
    };
    Ok((pose, q.to_rotation_matrix().into_inner(), angles))
}

/// `M = ∂p/∂ξ = diag(R, E⁻¹)` (see the module doc), `None` at gimbal lock.
fn parameter_jacobian(rotation: &Matrix3<f64>, roll: f64, pitch: f64) -> Option<Matrix6<f64>> {
    let e_inv = euler_rate_matrix(roll, pitch)?.try_inverse()?;
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(rotation);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&e_inv);
    Some(m)
}

/// `E(roll, pitch)`: body angular velocity per Euler-angle rate, `None` at gimbal lock.
fn euler_rate_matrix(roll: f64, pitch: f64) -> Option<Matrix3<f64>> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    if cp.abs() < GIMBAL_LOCK {
        return None;
    }
    Some(Matrix3::new(
        1.0,
        0.0,
        -sp,
        0.0,
        cr,
        sr * cp,
        0.0,
        -sr,
        cr * cp,
    ))
}

/// The TORO text of `graph`: `VERTEX2`/`EDGE2` for a planar graph (the information in TORO's
/// `xx xy yy tt xt yt` order), `VERTEX3`/`EDGE3` for a spatial one (roll-pitch-yaw angles and
/// the information over them, see the module doc), then a g2o `FIX` line when vertices are
/// fixed, which [`parse`](super::parse) reads back and TORO's loaders skip. Every number is in
/// Rust's shortest round-trip form, so reading a planar graph back gives exactly the same values
/// and a spatial one the same poses and costs to rounding (the angles and the information are
/// converted).
///
/// # Errors
/// [`GraphIoError::Unsupported`] for an SE(3) pose at gimbal lock (`|cos pitch| < 1e-9`), whose
/// information TORO's parameters cannot express, or a zero quaternion.
pub fn format_toro(graph: &PoseGraphFile) -> Result<String, GraphIoError> {
    let mut s = String::new();
    for v in &graph.vertices {
        match v.pose {
            FilePose::Se2 { x, y, theta } => {
                let _ = writeln!(s, "{VERTEX2} {} {x:?} {y:?} {theta:?}", v.id);
            }
            FilePose::Se3 {
                translation: t,
                quaternion_xyzw: q,
            } => {
                let (_, [r, p, y]) = rpy(q, v.line)?;
                let _ = writeln!(
                    s,
                    "{VERTEX3} {} {:?} {:?} {:?} {r:?} {p:?} {y:?}",
                    v.id, t[0], t[1], t[2]
                );
            }
        }
    }
    for e in &graph.edges {
        let i = &e.information;
        match e.measurement {
            FilePose::Se2 { x, y, theta } => {
                let _ = writeln!(
                    s,
                    "{EDGE2} {} {} {x:?} {y:?} {theta:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                    e.from,
                    e.to,
                    i[(0, 0)],
                    i[(0, 1)],
                    i[(1, 1)],
                    i[(2, 2)],
                    i[(0, 2)],
                    i[(1, 2)]
                );
            }
            FilePose::Se3 {
                translation: t,
                quaternion_xyzw: q,
            } => {
                let (rotation, [r, p, y]) = rpy(q, e.line)?;
                let m = parameter_jacobian(&rotation, r, p)
                    .and_then(Matrix6::try_inverse)
                    .ok_or_else(|| gimbal_lock(e.line))?;
                let info = Matrix6::from_iterator(i.iter().copied());
                let file_info = m.transpose() * info * m;
                let _ = write!(
                    s,
                    "{EDGE3} {} {} {:?} {:?} {:?} {r:?} {p:?} {y:?}",
                    e.from, e.to, t[0], t[1], t[2]
                );
                for row in 0..6 {
                    for col in row..6 {
                        // the converted matrix is symmetric up to rounding: write its mean
                        let v = 0.5 * (file_info[(row, col)] + file_info[(col, row)]);
                        let _ = write!(s, " {v:?}");
                    }
                }
                s.push('\n');
            }
        }
    }
    if !graph.fixed.is_empty() {
        s.push_str(super::g2o::FIX);
        for id in &graph.fixed {
            let _ = write!(s, " {id}");
        }
        s.push('\n');
    }
    Ok(s)
}

/// The rotation matrix and roll-pitch-yaw angles of a file quaternion `(x, y, z, w)`.
fn rpy(q: [f64; 4], line: usize) -> Result<(Matrix3<f64>, [f64; 3]), GraphIoError> {
    let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
    let norm = quat.norm();
    if norm.is_nan() || norm <= 0.0 {
        return Err(GraphIoError::Unsupported {
            format: "TORO",
            reason: format!("the pose from source line {line} has a zero quaternion"),
        });
    }
    let unit = UnitQuaternion::from_quaternion(quat);
    let (r, p, y) = unit.euler_angles();
    if p.cos().abs() < GIMBAL_LOCK {
        return Err(gimbal_lock(line));
    }
    Ok((unit.to_rotation_matrix().into_inner(), [r, p, y]))
}

fn gimbal_lock(line: usize) -> GraphIoError {
    GraphIoError::Unsupported {
        format: "TORO",
        reason: format!(
            "the pose from source line {line} (0 when not read from a file) has a pitch of ±π/2, \
             where TORO's roll-pitch-yaw angles cannot carry its information: use .g2o"
        ),
    }
}
