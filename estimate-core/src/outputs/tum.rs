//! The `tum` output: the estimated trajectory as a TUM file (`t x y z qx qy qz qw`), with the
//! covariance side file `<path>.cov` when asked for and available.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::extract::extract_trajectory;
use crate::{
    BuildContext, ConfigError, Output, OutputConfig, OutputReport, RunResult, WriteError,
    submit_plugin,
};

/// Config of the `tum` output.
///
/// ```toml
/// [[outputs]]
/// type = "tum"
/// path = "out/estimate.tum"   # relative to the config file
/// covariance = true           # also write out/estimate.tum.cov (default true)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TumOutput {
    /// The TUM file to write.
    pub path: PathBuf,
    /// Whether to write the covariance side file `<path>.cov` (when the estimator gave
    /// covariances for every pose).
    #[serde(default = "default_true")]
    pub covariance: bool,
}

fn default_true() -> bool {
    true
}

/// The runtime `tum` writer.
#[derive(Debug, Clone)]
struct TumWriter {
    path: PathBuf,
    covariance: bool,
}

#[typetag::serde(name = "tum")]
impl OutputConfig for TumOutput {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
        Ok(Box::new(TumWriter {
            path: ctx.resolve(&self.path),
            covariance: self.covariance,
        }))
    }
    fn clone_box(&self) -> Box<dyn OutputConfig> {
        Box::new(self.clone())
    }
}

impl Output for TumWriter {
    fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
        let extracted = extract_trajectory(result)?;
        let mut trajectory = extracted.trajectory.clone();
        if !self.covariance {
            trajectory.covariances = None;
        }
        trajectory
            .write_tum(&self.path)
            .map_err(super::trajectory_write_error)?;
        let mut metrics = extracted.summary();
        metrics.insert(
            "covariance_file".into(),
            trajectory.covariances.is_some().into(),
        );
        Ok(OutputReport {
            path: Some(self.path.clone()),
            metrics,
        })
    }
}

submit_plugin!(
    output,
    TumOutput,
    "The estimated trajectory as a TUM file (t x y z qx qy qz qw), covariances in <path>.cov",
    example = TumOutput {
        path: "out/estimate.tum".into(),
        covariance: true,
    }
);
