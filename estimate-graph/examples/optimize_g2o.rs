//! Optimises g2o/TORO pose graphs with Levenberg-Marquardt (or Gauss-Newton) and prints one line
//! per file: poses, edges, initial and final cost, iterations, solve seconds, termination.
//!
//! ```text
//! cargo run --release -p estimate-graph --example optimize_g2o -- [--gn] [--init auto|vertices|odometry] [--json] FILE...
//! ```
//!
//! `seconds` is the solve only (graph construction and file reading excluded), the number the
//! GTSAM comparison in `bench/gtsam_vs_estimate.py` uses.

use std::process::ExitCode;

use estimate_graph::{GnParams, Initialization, LmParams, OptimizeOptions, Solver, optimize_file};

fn main() -> ExitCode {
    let mut options = OptimizeOptions::default();
    let mut json = false;
    let mut files = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--gn" => options.solver = Solver::Gn(GnParams::default()),
            "--lm" => options.solver = Solver::Lm(LmParams::default()),
            "--json" => json = true,
            "--init" => {
                options.init = match args.next().as_deref() {
                    Some("auto") => Initialization::Auto,
                    Some("vertices") => Initialization::Vertices,
                    Some("odometry") => Initialization::Odometry,
                    other => {
                        eprintln!("--init expects auto|vertices|odometry, found {other:?}");
                        return ExitCode::from(2);
                    }
                }
            }
            _ => files.push(arg),
        }
    }
    let mut status = ExitCode::SUCCESS;
    for path in &files {
        match optimize_file(path, &options) {
            Ok(run) => {
                for w in &run.file.warnings {
                    eprintln!("warning: {w}");
                }
                let r = &run.report;
                if json {
                    println!(
                        "{{\"file\":{:?},\"poses\":{},\"edges\":{},\"initial_cost\":{:e},\"final_cost\":{:.12e},\"iterations\":{},\"seconds\":{},\"converged\":{},\"solver\":{:?}}}",
                        path,
                        run.poses,
                        run.edges,
                        r.initial_cost,
                        r.final_cost,
                        r.iterations,
                        r.seconds,
                        r.converged,
                        r.solver
                    );
                } else {
                    println!(
                        "{path}: poses {} edges {} cost {:.6e} -> {:.10} in {} iterations, {:.4} s, {:?}",
                        run.poses,
                        run.edges,
                        r.initial_cost,
                        r.final_cost,
                        r.iterations,
                        r.seconds,
                        r.termination
                    );
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                status = ExitCode::from(2);
            }
        }
    }
    status
}
