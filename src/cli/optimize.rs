//! `estimate optimize GRAPH`: pose-graph optimisation of a g2o or TORO file.

use std::path::Path;

use estimate_graph::{Initialization, OptimizeFileError, OptimizeOptions, Solver, optimize_file};

use super::{CliError, EXIT_FAILED};

/// The command-line options of `estimate optimize`.
#[derive(Debug, Clone)]
pub struct Args<'a> {
    /// The graph file.
    pub graph: &'a Path,
    /// "lm", "gn", "rgd" or "epgo".
    pub solver: &'a str,
    /// `KIND:PARAM`, e.g. "huber:1.345".
    pub robust: Option<&'a str>,
    /// "odometry" or "chordal"; none keeps the file's vertices.
    pub init: Option<&'a str>,
    /// Where to write the optimised graph.
    pub out: Option<&'a Path>,
    /// Print the JSON report on stdout.
    pub json: bool,
}

/// Optimises the graph and reports `poses, edges, initial_cost, final_cost, iterations,
/// seconds, converged, solver` (DESIGN.md).
///
/// # Errors
/// Exit code 2 for bad files or options, 1 when the optimiser did not converge (the report is
/// still printed and the result still written).
pub fn run(args: &Args<'_>) -> Result<(), CliError> {
    let solver = match args.solver {
        "lm" => Solver::Lm(Default::default()),
        "gn" => Solver::Gn(Default::default()),
        other => {
            return Err(CliError::bad_input(format!(
                "--solver {other}: not yet available in this build (available: lm, gn)"
            )));
        }
    };
    let init = match args.init {
        None => Initialization::Auto,
        Some("odometry") => Initialization::Odometry,
        Some(other) => {
            return Err(CliError::bad_input(format!(
                "--init {other}: not yet available in this build (available: odometry)"
            )));
        }
    };
    if let Some(robust) = args.robust {
        return Err(CliError::bad_input(format!(
            "--robust {robust}: robust kernels on the command line are not yet available in this build"
        )));
    }
    let options = OptimizeOptions { solver, init };
    let result = optimize_file(args.graph, &options).map_err(|e| match e {
        OptimizeFileError::Optimize { .. } => CliError {
            code: EXIT_FAILED,
            message: e.to_string(),
        },
        _ => CliError::bad_input(e.to_string()),
    })?;
    for warning in &result.file.warnings {
        eprintln!("warning: {warning}");
    }
    if let Some(out) = args.out {
        estimate_graph::io::write_g2o(out, &result.graph.to_file(&result.file))
            .map_err(|e| CliError::bad_input(e.to_string()))?;
    }
    let report = &result.report;
    let value = serde_json::json!({
        "poses": result.poses,
        "edges": result.edges,
        "initial_cost": report.initial_cost,
        "final_cost": report.final_cost,
        "iterations": report.iterations,
        "seconds": report.seconds,
        "converged": report.converged,
        "solver": report.solver,
        "termination": report.termination,
    });
    if args.json {
        println!("{value}");
    } else {
        eprintln!(
            "{}: {} poses, {} edges; cost {:.9} -> {:.9} in {} iterations ({:.3} s, {})",
            args.graph.display(),
            result.poses,
            result.edges,
            report.initial_cost,
            report.final_cost,
            report.iterations,
            report.seconds,
            if report.converged {
                "converged"
            } else {
                "not converged"
            }
        );
    }
    if report.converged {
        Ok(())
    } else {
        Err(CliError {
            code: EXIT_FAILED,
            message: format!("the optimiser did not converge: {:?}", report.termination),
        })
    }
}
