//! The TORO 2D format (Grisetti et al. 2007): `VERTEX2 id x y θ` and
//! `EDGE2 i j dx dy dθ I_xx I_xy I_yy I_θθ I_xθ I_yθ`.
//!
//! TORO's information order is **not** g2o's: after the three diagonal-and-xy entries it gives
//! the θθ entry before the two cross terms (`xx xy yy tt xt yt`, the order TORO's own loader reads
//! and the one GTSAM's `readG2o` applies to `EDGE2` lines). It is permuted here into the
//! project's symmetric `(x, y, θ)` matrix. TORO's 3D format (`VERTEX3`/`EDGE3`) is not supported
//! (such lines are reported as unknown).

use nalgebra::DMatrix;

use super::{Fields, FileEdge, FilePose, FileVertex, GraphIoError, Record};

pub(crate) const VERTEX2: &str = "VERTEX2";
pub(crate) const EDGE2: &str = "EDGE2";

/// Parses the fields after a TORO tag.
pub(crate) fn parse_line(tag: &str, f: &mut Fields<'_>) -> Result<Record, GraphIoError> {
    let line = f.line();
    if tag == VERTEX2 {
        return Ok(Record::Vertex(FileVertex {
            id: f.id("id")?,
            pose: pose(f)?,
            line,
        }));
    }
    let (from, to) = (f.id("id1")?, f.id("id2")?);
    let measurement = pose(f)?;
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

fn pose(f: &mut Fields<'_>) -> Result<FilePose, GraphIoError> {
    Ok(FilePose::Se2 {
        x: f.finite("x")?,
        y: f.finite("y")?,
        theta: f.finite("theta")?,
    })
}
