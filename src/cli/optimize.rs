//! `estimate optimize GRAPH`: pose-graph optimisation of a g2o or TORO file.

use std::path::Path;

use estimate_graph::{
    CertifyParams, EpgoParams, Initialization, OptimizeFileError, OptimizeOptions, ProductGraph,
    RgdParams, RobustScope, Solver, certify, optimize_file,
};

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
    /// "all" or "loop_closures": which edges get the robust kernel.
    pub robust_scope: &'a str,
    /// "odometry" or "chordal"; none keeps the file's vertices.
    pub init: Option<&'a str>,
    /// Check global optimality with the SE-Sync dual certificate.
    pub certify: bool,
    /// Where to write the optimised graph; the extension picks the format (`.g2o`, or TORO
    /// 2D/3D for `.graph` / `.toro`).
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
    if let Some(out) = args.out {
        estimate_graph::io::Format::from_path(out)
            .map_err(|e| CliError::bad_input(format!("--out: {e}")))?;
    }
    let solver = match args.solver {
        "lm" => Solver::Lm(Default::default()),
        "gn" => Solver::Gn(Default::default()),
        "rgd" => Solver::Rgd(RgdParams::default()),
        "epgo" => Solver::Epgo(EpgoParams::default()),
        other => {
            return Err(CliError::bad_input(format!(
                "--solver {other}: expected one of lm, gn, rgd, epgo"
            )));
        }
    };
    let init = match args.init {
        None => Initialization::Auto,
        Some("odometry") => Initialization::Odometry,
        Some("chordal") => Initialization::Chordal,
        Some(other) => {
            return Err(CliError::bad_input(format!(
                "--init {other}: expected odometry or chordal"
            )));
        }
    };
    let robust = args
        .robust
        .map(|r| {
            r.parse::<estimate_core::RobustConfig>()
                .map_err(|e| CliError::bad_input(format!("--robust {r}: {e}")))
        })
        .transpose()?;
    if robust.is_some() && matches!(args.solver, "rgd" | "epgo") {
        return Err(CliError::bad_input(format!(
            "--robust applies to the lm and gn solvers; --solver {} optimises the unweighted \
             product-manifold cost of Knuth & Barooah without kernels",
            args.solver
        )));
    }
    let robust_scope = match args.robust_scope {
        "all" => RobustScope::All,
        "loop_closures" => RobustScope::LoopClosures,
        other => {
            return Err(CliError::bad_input(format!(
                "--robust-scope {other}: expected all or loop_closures"
            )));
        }
    };
    let options = OptimizeOptions {
        solver,
        init,
        robust,
        robust_scope,
    };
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
        estimate_graph::io::write(out, &result.graph.to_file(&result.file))
            .map_err(|e| CliError::bad_input(e.to_string()))?;
    }
    let report = &result.report;
    let mut value = serde_json::json!({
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
    if let Some((initial, final_cost)) = result.product_cost {
        value["product_initial_cost"] = serde_json::json!(initial);
        value["product_final_cost"] = serde_json::json!(final_cost);
    }
    if args.certify {
        let started = std::time::Instant::now();
        let certificate = ProductGraph::from_file(&result.file, &result.graph)
            .map_err(|e| CliError::bad_input(format!("--certify: {e}")))
            .and_then(|product| {
                certify(&product, &CertifyParams::default())
                    .map_err(|e| CliError::bad_input(format!("--certify: {e}")))
            })?;
        value["certify_seconds"] = serde_json::json!(started.elapsed().as_secs_f64());
        value["certified"] = serde_json::json!(certificate.certified);
        value["certificate"] = serde_json::to_value(&certificate).unwrap_or_default();
    }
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
