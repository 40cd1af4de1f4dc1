//! The command-line interface (contract in the project's DESIGN.md): argument parsing and the
//! dispatch to one module per subcommand.
//!
//! Exit codes: 0 success, 1 the estimation failed (with a reason), 2 bad input (config, file,
//! arguments) with a message naming the file, line/column or field and what was expected.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod eval;
pub mod optimize;
pub mod plugins;
pub mod report;
pub mod run;
pub mod simulate;
pub mod team;

/// The exit code for a failed estimation (did not converge, diverged, ...).
pub const EXIT_FAILED: u8 = 1;
/// The exit code for bad input: config, files or arguments.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Robot state estimation: fuse odometry, GNSS, IMU, laser and inter-robot measurements with
/// interchangeable backends (EKF, correlated fusion, pose-graph optimisation).
#[derive(Debug, Parser)]
#[command(name = "estimate", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a pipeline declared in a config file (TOML, YAML or JSON); without a file, run the
    /// embedded default pipeline. A team pipeline (with a `[distributed]` table) runs the whole
    /// robot team in this process, or with `--robot ID` only that robot, talking to the other
    /// robots' processes.
    Run {
        /// The pipeline file.
        pipeline: Option<PathBuf>,
        /// Run only this robot of a team pipeline (its index), as its own process.
        #[arg(long)]
        robot: Option<u64>,
        /// Print the run's metrics as one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// List every registered plugin type by role, with its summary and example config.
    Plugins {
        /// Print a JSON list of `{name, role, summary, example}` objects.
        #[arg(long)]
        json: bool,
    },
    /// Optimise a pose graph (g2o or TORO).
    Optimize {
        /// The graph file.
        graph: PathBuf,
        /// The solver.
        #[arg(long, default_value = "lm", value_parser = ["lm", "gn", "rgd", "epgo"])]
        solver: String,
        /// A robust kernel on the edges, as KIND:PARAM (huber, cauchy, geman_mcclure, tukey,
        /// welsch, dcs; e.g. huber:1.345).
        #[arg(long)]
        robust: Option<String>,
        /// Which edges get the robust kernel.
        #[arg(long, default_value = "all", value_parser = ["all", "loop_closures"])]
        robust_scope: String,
        /// Initialisation when the file has no vertices (or to override them).
        #[arg(long, value_parser = ["odometry", "chordal"])]
        init: Option<String>,
        /// Where to write the optimised graph (`.g2o`, or TORO 2D/3D for `.graph` / `.toro`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Check global optimality with the SE-Sync dual certificate (of the SE-Sync problem
        /// with isotropic weights projected from the information matrices).
        #[arg(long)]
        certify: bool,
        /// Print a JSON report on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Compare an estimated trajectory with a reference (ATE, RPE; evo's definitions).
    Eval {
        /// The reference trajectory (TUM).
        #[arg(long)]
        reference: PathBuf,
        /// The estimated trajectory (TUM).
        #[arg(long)]
        estimate: PathBuf,
        /// Alignment of the estimate to the reference before the ATE.
        #[arg(long, default_value = "none", value_parser = ["none", "se2", "se3", "sim3"])]
        align: String,
        /// Print the metrics as one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Relation-based error of Kümmerle et al. (2009) against a `.relations` file.
    EvalRelations {
        /// The relations file.
        #[arg(long)]
        relations: PathBuf,
        /// The estimated trajectory (TUM).
        #[arg(long)]
        estimate: PathBuf,
        /// Print the metrics as one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Run pipelines (experiments or plain) and write a Markdown results page from their
    /// metrics: mean ± std per variant, paired differences, links to the plots.
    Report {
        /// The pipeline files, in page order.
        #[arg(required = true)]
        pipelines: Vec<PathBuf>,
        /// The page to write (atomically).
        #[arg(long, default_value = "docs/results.md")]
        out: PathBuf,
    },
    /// Write a synthetic dataset described by a scenario file, in the formats the readers read.
    Simulate {
        /// The scenario file (TOML, YAML or JSON).
        scenario: PathBuf,
        /// The seed (default: the file's `seed`, else 0).
        #[arg(long)]
        seed: Option<u64>,
        /// The output directory (default `out/<scenario stem>-seed<N>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the dataset's manifest as one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

/// Parses `std::env::args` and runs the command; the entry point of the `estimate` binary and
/// of downstream binaries that link extra plugins.
#[must_use]
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", err.message);
            ExitCode::from(err.code)
        }
    }
}

/// A failed command: the message for stderr and the exit code.
#[derive(Debug)]
pub struct CliError {
    /// The exit code ([`EXIT_FAILED`] or [`EXIT_BAD_INPUT`]).
    pub code: u8,
    /// What went wrong, naming the file, line/column or field.
    pub message: String,
}

impl CliError {
    /// A bad-input error (exit code 2).
    pub fn bad_input(message: impl Into<String>) -> Self {
        Self {
            code: EXIT_BAD_INPUT,
            message: message.into(),
        }
    }
}

fn dispatch(command: Command) -> Result<(), CliError> {
    match command {
        Command::Run {
            pipeline,
            robot,
            json,
        } => run::run_any(pipeline.as_deref(), robot, json),
        Command::Plugins { json } => plugins::run(json),
        Command::Optimize {
            graph,
            solver,
            robust,
            robust_scope,
            init,
            out,
            certify,
            json,
        } => optimize::run(&optimize::Args {
            graph: &graph,
            solver: &solver,
            robust: robust.as_deref(),
            robust_scope: &robust_scope,
            init: init.as_deref(),
            certify,
            out: out.as_deref(),
            json,
        }),
        Command::Eval {
            reference,
            estimate,
            align,
            json,
        } => eval::run(&reference, &estimate, &align, json),
        Command::EvalRelations {
            relations,
            estimate,
            json,
        } => eval::relations(&relations, &estimate, json),
        Command::Report { pipelines, out } => report::run(&pipelines, &out),
        Command::Simulate {
            scenario,
            seed,
            out,
            json,
        } => simulate::run(&simulate::Args {
            scenario: &scenario,
            seed,
            out: out.as_deref(),
            json,
        }),
    }
}
