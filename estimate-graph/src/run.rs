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
    /// RPGO: Riemannian gradient descent on `(SO(3) × R³)ⁿ` (seed 002, eq. 7).
    Rgd(crate::rgd::RgdParams),
    /// EPGO: LM on the quaternion-vector parameterisation (seed 002, eq. 6).
    Epgo(crate::epgo::EpgoParams),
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
    /// A robust kernel for the edges (`--robust huber:1.345`); `None` for plain least squares.
    /// With a kernel the reported costs are the robust cost `Σ ½ ρ(‖R r‖²)`.
    pub robust: Option<estimate_core::RobustConfig>,
    /// Which edges get the kernel: all, or only loop closures (edges between non-consecutive ids).
    pub robust_scope: crate::robust::RobustScope,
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
    /// The optimiser's report (`final_cost` is always the SE-Log cost of DESIGN.md).
    pub report: OptimizeReport,
    /// For `rgd`/`epgo`: the cost they minimise, `f = Σ g_e` (seed 002, eqs. 2 and 4), as
    /// `(initial, final)`; `None` for the SE-Log solvers.
    pub product_cost: Option<(f64, f64)>,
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
    /// The `rgd`/`epgo` solver rejected the problem.
    #[error("{file}: {reason}")]
    ProductSolver {
        /// The file.
        file: String,
        /// What went wrong.
        reason: String,
    },
    /// The robust kernel's parameter is invalid.
    #[error("{file}: {source}")]
    Robust {
        /// The file.
        file: String,
        /// The error.
        source: estimate_core::RobustError,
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
    if let Some(robust) = &options.robust {
        crate::robust::attach_robust(&mut graph, robust, options.robust_scope).map_err(
            |source| OptimizeFileError::Robust {
                file: name.clone(),
                source,
            },
        )?;
    }
    let mut product_cost = None;
    let report = match &options.solver {
        Solver::Lm(p) => levenberg_marquardt(&mut graph, p),
        Solver::Gn(p) => gauss_newton(&mut graph, p),
        Solver::Rgd(_) | Solver::Epgo(_) => {
            let (report, costs) =
                product_solve(&file, &mut graph, &options.solver).map_err(|reason| {
                    OptimizeFileError::ProductSolver {
                        file: name.clone(),
                        reason,
                    }
                })?;
            product_cost = Some(costs);
            Ok(report)
        }
    }
    .map_err(|source| OptimizeFileError::Optimize { file: name, source })?;
    Ok(FileOptimization {
        product_cost,
        poses: graph.values.len(),
        edges: file.edges.len(),
        file,
        graph,
        report,
    })
}

/// Runs `rgd`/`epgo` on the product-manifold view of `graph` and writes the poses back.
fn product_solve(
    file: &PoseGraphFile,
    graph: &mut FactorGraph,
    solver: &Solver,
) -> Result<(OptimizeReport, (f64, f64)), String> {
    let mut product =
        crate::product_graph::ProductGraph::from_file(file, graph).map_err(|e| e.to_string())?;
    let out = match solver {
        Solver::Rgd(p) => crate::rgd::riemannian_gradient_descent(&mut product, p)
            .map(|r| (r.report, (r.product_initial_cost, r.product_final_cost)))
            .map_err(|e| e.to_string())?,
        Solver::Epgo(p) => crate::epgo::epgo(&mut product, p)
            .map(|r| (r.report, (r.product_initial_cost, r.product_final_cost)))
            .map_err(|e| e.to_string())?,
        Solver::Lm(_) | Solver::Gn(_) => return Err("not a product-manifold solver".to_owned()),
    };
    product.write_values(&mut graph.values);
    Ok(out)
}
