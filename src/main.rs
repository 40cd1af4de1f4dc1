//! The `estimate` command-line tool: see `estimate --help` and the README.

fn main() -> std::process::ExitCode {
    estimate::cli::main()
}
