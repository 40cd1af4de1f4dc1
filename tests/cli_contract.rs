//! The command-line contract of DESIGN.md: subcommands, exit codes, and `--json` printing only
//! JSON on stdout.

use std::process::{Command, Output};

fn estimate(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_estimate"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot start the estimate binary: {e}"))
}

#[test]
fn help_lists_every_subcommand() {
    let out = estimate(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in [
        "run",
        "plugins",
        "optimize",
        "eval",
        "eval-relations",
        "simulate",
    ] {
        assert!(text.contains(sub), "`{sub}` missing from --help:\n{text}");
    }
}

#[test]
fn bad_arguments_exit_2() {
    let out = estimate(&["optimize"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "missing GRAPH must be bad input"
    );
    let out = estimate(&["optimize", "g.g2o", "--solver", "newton"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "an unknown solver must be bad input"
    );
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("lm"), "the message lists the solvers: {text}");
}
