//! Running pipelines on the seed-000 P-path scenario (Mirats Tur & Albores Borja 2007: wheel
//! odometry + DGPS with Gauss-Markov errors), shared by the Gauss-Markov GNSS tests.

use std::path::PathBuf;

use estimate_core::{BuildContext, ConfigFormat, RunOutcome, Runner};

/// The scenario file, `examples/scenarios/mirats_tur_2007.toml`.
pub fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/scenarios/mirats_tur_2007.toml")
}

/// A build context in the temp dir with the run seed `seed`.
pub fn context(seed: u64) -> BuildContext {
    // Link both plugin crates (a crate nothing names is not linked, nor its registrations).
    let _ = estimate_fusion::EkfConfig::default();
    let _ = estimate_sensors::augmented::state_key("");
    BuildContext::in_dir(std::env::temp_dir(), "<p-path>").with_seed(seed)
}

/// Builds and runs the TOML pipeline `text` with seed `seed`; a config or run error as its text.
pub fn run(text: &str, seed: u64) -> Result<RunOutcome, String> {
    Runner::from_str(text, ConfigFormat::Toml, context(seed))
        .map_err(|e| e.to_string())?
        .run()
        .map_err(|e| e.to_string())
}
