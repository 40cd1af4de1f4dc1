//! Optimises g2o/TORO pose graphs with Levenberg-Marquardt (or Gauss-Newton) and prints one line
//! per file: poses, edges, initial and final cost, iterations, solve seconds, termination.
//!
//! ```text
//! cargo run --release -p estimate-graph --example optimize_g2o -- [--gn] [--init auto|vertices|odometry] [--json] [--trace] [--lm-params JSON] FILE...
//! ```
//!
//! `--lm-params '{"damping":"diagonal","initial_lambda":1e-4}'` overrides fields of
//! [`LmParams`] (the others keep their defaults).
//!
//! `--trace` prints every iteration (cost before and after, damping, step norm, gain ratio,
//! accepted) on stderr.
//!
//! `seconds` is the solve only (graph construction and file reading excluded), the number the
//! GTSAM comparison in `bench/gtsam_vs_estimate.py` uses.

use std::process::ExitCode;

use estimate_graph::{GnParams, Initialization, LmParams, OptimizeOptions, Solver, optimize_file};

fn main() -> ExitCode {
    let mut options = OptimizeOptions::default();
    let mut json = false;
    let mut trace = false;
    let mut files = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--gn" => options.solver = Solver::Gn(GnParams::default()),
            "--lm" => options.solver = Solver::Lm(LmParams::default()),
            "--json" => json = true,
            "--trace" => trace = true,
            "--lm-params" => {
                let text = args.next().unwrap_or_default();
                match serde_json::from_str::<LmParams>(&text) {
                    Ok(p) => options.solver = Solver::Lm(p),
                    Err(e) => {
                        eprintln!("--lm-params: {e}");
                        return ExitCode::from(2);
                    }
                }
            }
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
                if trace {
                    for s in &r.steps {
                        eprintln!(
                            "{path}: iteration {:>3}: cost {:.12e} -> {:.12e}, lambda {:.1e}, \
                             step {:.3e}, gain ratio {:.4}, {}",
                            s.iteration,
                            s.cost_before,
                            s.cost_after,
                            s.lambda,
                            s.step_norm,
                            s.gain_ratio,
                            if s.accepted { "accepted" } else { "rejected" }
                        );
                    }
                }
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
