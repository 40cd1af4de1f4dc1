//! The full `estimate` command line with this crate's plugins (`uwb_labyrinth`, `uwb_range`)
//! linked: `cargo run -p estimate-plugin-uwb -- run examples/plugin-uwb/labyrinth.toml`.

use estimate_plugin_uwb as _;

fn main() -> std::process::ExitCode {
    estimate::cli::main()
}
