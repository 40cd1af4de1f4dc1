//! The `csv` output: the estimated trajectory as CSV with a header row.
//!
//! Columns: `t,x,y,z,qx,qy,qz,qw`; for a planar run (every state SE2) also `theta`, and, when
//! covariances exist, `sigma_x,sigma_y,sigma_theta` (square roots of the `(x, y, θ)` diagonal).
//! For a 3D run with covariances the standard deviations of the six SE(3) tangent components
//! follow instead: `sigma_x,sigma_y,sigma_z,sigma_rx,sigma_ry,sigma_rz` (`(ρ, φ)`, at the pose).
//! Numbers are written in Rust's shortest round-trip form.

use std::io::Write;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::extract::{Extracted, extract_trajectory};
use crate::{
    BuildContext, ConfigError, Output, OutputConfig, OutputReport, RunResult, WriteError,
    submit_plugin, write_atomic,
};

/// Config of the `csv` output.
///
/// ```toml
/// [[outputs]]
/// type = "csv"
/// path = "out/estimate.csv"
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvOutput {
    /// The CSV file to write.
    pub path: PathBuf,
}

/// The runtime `csv` writer.
#[derive(Debug, Clone)]
struct CsvWriter {
    path: PathBuf,
}

#[typetag::serde(name = "csv")]
impl OutputConfig for CsvOutput {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
        Ok(Box::new(CsvWriter {
            path: ctx.resolve(&self.path),
        }))
    }
    fn clone_box(&self) -> Box<dyn OutputConfig> {
        Box::new(self.clone())
    }
}

/// The header columns for a trajectory of this kind.
#[must_use]
pub fn csv_columns(planar: bool, covariances: bool) -> Vec<&'static str> {
    let mut cols = vec!["t", "x", "y", "z", "qx", "qy", "qz", "qw"];
    match (planar, covariances) {
        (true, false) => cols.push("theta"),
        (true, true) => cols.extend(["theta", "sigma_x", "sigma_y", "sigma_theta"]),
        (false, true) => cols.extend([
            "sigma_x", "sigma_y", "sigma_z", "sigma_rx", "sigma_ry", "sigma_rz",
        ]),
        (false, false) => {}
    }
    cols
}

fn write_csv(w: &mut dyn Write, e: &Extracted) -> std::io::Result<()> {
    let traj = &e.trajectory;
    writeln!(
        w,
        "{}",
        csv_columns(e.planar, e.has_covariances()).join(",")
    )?;
    for (i, (t, p)) in traj.stamps.iter().zip(&traj.poses).enumerate() {
        let x = p.translation();
        let q = p.rotation().quaternion();
        write!(
            w,
            "{t},{},{},{},{},{},{},{}",
            x.x, x.y, x.z, q.i, q.j, q.k, q.w
        )?;
        if e.planar {
            // The yaw of a rotation about z: 2 atan2(q_z, q_w), wrapped to (−π, π].
            let theta = q.k.atan2(q.w) * 2.0;
            let theta = (theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            write!(w, ",{theta}")?;
        }
        if let Some(c) = traj.covariances.as_ref().and_then(|c| c.get(i)) {
            let idx: &[usize] = if e.planar {
                &[0, 1, 5]
            } else {
                &[0, 1, 2, 3, 4, 5]
            };
            for &k in idx {
                write!(w, ",{}", c[(k, k)].max(0.0).sqrt())?;
            }
        }
        writeln!(w)?;
    }
    Ok(())
}

impl Output for CsvWriter {
    fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
        let extracted = extract_trajectory(result)?;
        write_atomic(&self.path, |w| write_csv(w, &extracted))?;
        Ok(OutputReport {
            path: Some(self.path.clone()),
            metrics: extracted.summary(),
        })
    }
}

submit_plugin!(
    output,
    CsvOutput,
    "The estimated trajectory as CSV: t,x,y,z,qx,qy,qz,qw (+ theta and sigmas for planar runs)",
    example = CsvOutput {
        path: "out/estimate.csv".into(),
    }
);
