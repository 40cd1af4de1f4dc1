//! [`optimize_file`]: read a g2o/TORO file, build the graph, optimise — the library call behind
//! `estimate optimize`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::graph::{FactorGraph, GraphBuildError, Initialization};
use crate::io::{self, GraphIoError, PoseGraphFile};
use crate::optimizer::{
    GnParams, LmParams, OptimizeError, OptimizeReport, gauss_newton, levenberg_marquardt,
};

/// Which optimiser to run, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Solver {
    /// Levenberg-Marquardt.
    Lm(LmParams),
    /// Gauss-Newton.
    Gn(GnParams),
}

impl Default for Solver {
    fn default() -> Self {
        Solver::Lm(LmParams::default())
    }
}

/// Options of [`optimize_file`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizeOptions {
    /// The optimiser.
    pub solver: Solver,
    /// How to initialise the poses.
    pub init: Initialization,
}

/// The result of [`optimize_file`].
#[derive(Debug)]
pub struct FileOptimization {
    /// The parsed file (with its warnings about unknown lines).
    pub file: PoseGraphFile,
    /// The optimised graph.
    pub graph: FactorGraph,
    /// The number of poses.
    pub poses: usize,
    /// The number of edges.
    pub edges: usize,
    /// The optimiser's report.
    pub report: OptimizeReport,
}

/// Why [`optimize_file`] failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OptimizeFileError {
    /// The file could not be read or parsed.
    #[error(transparent)]
    Io(#[from] GraphIoError),
    /// The graph could not be built.
    #[error("{file}: {source}")]
    Build {
        /// The file.
        file: String,
        /// The error.
        source: GraphBuildError,
    },
    /// The optimiser rejected the problem.
    #[error("{file}: {source}")]
    Optimize {
        /// The file.
        file: String,
        /// The error.
        source: OptimizeError,
    },
}

/// Reads `path`, builds its pose graph and optimises it.
///
/// # Errors
/// [`OptimizeFileError`] for unreadable files, bad graphs or rejected problems; not converging
/// is reported in [`OptimizeReport::converged`].
pub fn optimize_file(
    path: impl AsRef<Path>,
    options: &OptimizeOptions,
) -> Result<FileOptimization, OptimizeFileError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let file = io::read(path)?;
    let mut graph =
        FactorGraph::from_file(&file, options.init).map_err(|source| OptimizeFileError::Build {
            file: name.clone(),
            source,
        })?;
    let report = match &options.solver {
        Solver::Lm(p) => levenberg_marquardt(&mut graph, p),
        Solver::Gn(p) => gauss_newton(&mut graph, p),
    }
    .map_err(|source| OptimizeFileError::Optimize { file: name, source })?;
    Ok(FileOptimization {
        poses: graph.values.len(),
        edges: file.edges.len(),
        file,
        graph,
        report,
    })
}
