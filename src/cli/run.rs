//! `estimate run [PIPELINE] [--json]`: run a pipeline file, or without one the embedded default
//! pipeline ([`DEFAULT_PIPELINE`]: Victoria Park odometry + GPS through the EKF, paths from the
//! working directory, i.e. the root of a clone).
//!
//! Human-readable text goes to stderr; with `--json` stdout gets exactly one JSON object:
//!
//! ```json
//! { "pipeline": "<embedded default pipeline>",
//!   "estimator": { "name": "...", "metrics": { ... } },
//!   "outputs": [ { "type": "tum", "path": "out/x.tum", "metrics": { ... } }, ... ],
//!   "written": ["out/x.tum", ...],
//!   "stats": { "measurements": 0, "unused": 0, "factors": 0, "states": 0, "seconds": 0.0,
//!              "per_channel": { ... } } }
//! ```
//!
//! A progress bar (indicatif) is drawn on stderr only when stderr is a terminal and the run has
//! lasted more than a second. Exit codes come from [`RunError::exit_code`].

use std::io::IsTerminal;
use std::path::Path;
use std::time::{Duration, Instant};

use estimate_core::{
    BuildContext, ConfigFormat, PipelineConfig, Progress, RunError, RunOutcome, Runner,
};
use serde_json::{Map, Value, json};

use super::CliError;

/// The embedded default pipeline (TOML): what `estimate run` runs without an argument.
pub const DEFAULT_PIPELINE: &str = include_str!("../default_pipeline.toml");

/// The origin label of the embedded default pipeline in messages.
pub const DEFAULT_PIPELINE_ORIGIN: &str = "<embedded default pipeline>";

/// The embedded default pipeline, parsed.
///
/// # Errors
/// A [`estimate_core::ConfigError`] (only if a plugin it names is not linked).
pub fn default_pipeline() -> Result<PipelineConfig, estimate_core::ConfigError> {
    PipelineConfig::from_str(
        DEFAULT_PIPELINE,
        ConfigFormat::Toml,
        DEFAULT_PIPELINE_ORIGIN,
    )
}

/// The runner for `pipeline`, or for the embedded default (paths resolved against the working
/// directory) when `None`.
///
/// # Errors
/// [`RunError::Config`] for a missing or malformed file.
pub fn runner<'a>(pipeline: Option<&Path>) -> Result<Runner<'a>, RunError> {
    match pipeline {
        Some(path) => Runner::from_file(path),
        None => {
            let config = default_pipeline()?;
            Ok(Runner::new(
                config,
                BuildContext::in_dir(".", DEFAULT_PIPELINE_ORIGIN),
            ))
        }
    }
}

/// Creates the parent directories of the outputs' `path`s (a fresh clone has no `out/`), resolved
/// like the outputs resolve them.
///
/// # Errors
/// A bad-input [`CliError`] naming the directory.
pub fn create_output_dirs(config: &PipelineConfig, ctx: &BuildContext) -> Result<(), CliError> {
    for (i, o) in config.outputs.iter().enumerate() {
        let Some(path) = serde_json::to_value(o)
            .ok()
            .and_then(|v| v.get("path").and_then(Value::as_str).map(str::to_owned))
        else {
            continue;
        };
        let resolved = ctx.resolve(&path);
        if let Some(dir) = resolved.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                CliError::bad_input(format!(
                    "outputs[{i}].path: cannot create the directory `{}`: {e}",
                    dir.display()
                ))
            })?;
        }
    }
    Ok(())
}

fn error(e: &RunError) -> CliError {
    CliError {
        code: u8::try_from(e.exit_code()).unwrap_or(super::EXIT_FAILED),
        message: e.to_string(),
    }
}

/// The names (`type`) of the config's outputs, in order.
fn output_types(config: &PipelineConfig) -> Vec<String> {
    config
        .outputs
        .iter()
        .map(|o| {
            serde_json::to_value(o)
                .ok()
                .and_then(|v| v.get("type").and_then(Value::as_str).map(str::to_owned))
                .unwrap_or_else(|| "output".to_owned())
        })
        .collect()
}

/// The JSON report of a finished run (see the module documentation).
#[must_use]
pub fn report(origin: &str, estimator: &str, outcome: &RunOutcome, types: &[String]) -> Value {
    let result = &outcome.result;
    let mut outputs = Vec::new();
    let mut written = Vec::new();
    for (i, r) in outcome.reports.iter().enumerate() {
        let path = r.path.as_ref().map(|p| p.display().to_string());
        if let Some(p) = &path {
            written.push(Value::from(p.clone()));
        }
        outputs.push(json!({
            "type": types.get(i).cloned().unwrap_or_else(|| "output".to_owned()),
            "path": path,
            "metrics": Value::Object(r.metrics.clone()),
        }));
    }
    let stats = &result.stats;
    let per_channel: Map<String, Value> = stats
        .per_channel
        .iter()
        .map(|(k, v)| (k.clone(), Value::from(*v)))
        .collect();
    json!({
        "pipeline": origin,
        "estimator": {
            "name": estimator,
            "metrics": Value::Object(result.estimate.metrics.clone()),
        },
        "outputs": outputs,
        "written": written,
        "stats": {
            "measurements": stats.measurements,
            "unused": stats.unused,
            "factors": stats.factors,
            "states": result.timeline.len(),
            "seconds": stats.seconds,
            "per_channel": per_channel,
        },
    })
}

/// A progress bar that appears only after a second, and only on a terminal.
struct Bar {
    start: Instant,
    enabled: bool,
    bar: Option<indicatif::ProgressBar>,
    last_draw: Instant,
}

impl Bar {
    fn new() -> Self {
        let now = Instant::now();
        Self {
            start: now,
            enabled: std::io::stderr().is_terminal(),
            bar: None,
            last_draw: now,
        }
    }

    fn bar(&mut self) -> Option<&indicatif::ProgressBar> {
        if !self.enabled || self.start.elapsed() < Duration::from_secs(1) {
            return None;
        }
        if self.bar.is_none() {
            let bar = indicatif::ProgressBar::new_spinner();
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {pos} measurements {msg}",
            ) {
                bar.set_style(style);
            }
            self.bar = Some(bar);
        }
        self.bar.as_ref()
    }

    fn update(&mut self, p: Progress) {
        let now = Instant::now();
        match p {
            Progress::Measurement { count, stamp } => {
                if now.duration_since(self.last_draw) < Duration::from_millis(100) {
                    return;
                }
                self.last_draw = now;
                if let Some(bar) = self.bar() {
                    bar.set_position(count as u64);
                    bar.set_message(format!("(t = {stamp:.1} s)"));
                }
            }
            Progress::Finishing => {
                if let Some(bar) = self.bar() {
                    bar.set_message("finishing the estimator");
                }
            }
            Progress::Writing => {
                if let Some(bar) = self.bar() {
                    bar.set_message("writing the outputs");
                }
            }
            _ => {}
        }
    }

    fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

/// Runs `pipeline` (or the embedded default): the human summary on stderr, with `json` one JSON
/// object on stdout.
///
/// # Errors
/// A [`CliError`] with the exit code of [`RunError::exit_code`] (2 bad input, 1 failed
/// estimation) and the message naming the file, line or field.
pub fn run(pipeline: Option<&Path>, json: bool) -> Result<(), CliError> {
    let origin = pipeline.map_or_else(
        || DEFAULT_PIPELINE_ORIGIN.to_owned(),
        |p| p.display().to_string(),
    );
    let runner = runner(pipeline).map_err(|e| error(&e))?;
    let ctx = pipeline.map_or_else(
        || BuildContext::in_dir(".", DEFAULT_PIPELINE_ORIGIN),
        BuildContext::for_file,
    );
    let types = output_types(runner.config());
    let estimator = serde_json::to_value(&runner.config().estimator)
        .ok()
        .and_then(|v| v.get("type").and_then(Value::as_str).map(str::to_owned))
        .unwrap_or_else(|| "estimator".to_owned());
    eprintln!("running {origin} (estimator `{estimator}`)");
    create_output_dirs(runner.config(), &ctx)?;
    let bar = std::cell::RefCell::new(Bar::new());
    let outcome = runner
        .on_progress(|p| bar.borrow_mut().update(p))
        .run()
        .map_err(|e| {
            bar.borrow_mut().finish();
            error(&e)
        })?;
    bar.borrow_mut().finish();
    let report = report(&origin, &estimator, &outcome, &types);
    let stats = &outcome.result.stats;
    eprintln!(
        "{} measurements ({} unused), {} factors, {} states in {:.2} s",
        stats.measurements,
        stats.unused,
        stats.factors,
        outcome.result.timeline.len(),
        stats.seconds
    );
    for (k, v) in &outcome.result.estimate.metrics {
        if !v.is_array() && !v.is_object() {
            eprintln!("  {estimator}.{k} = {v}");
        }
    }
    for (i, r) in outcome.reports.iter().enumerate() {
        let name = types.get(i).map_or("output", String::as_str);
        match &r.path {
            Some(p) => eprintln!("wrote {} ({name})", p.display()),
            None => eprintln!("{name}: nothing written"),
        }
    }
    if json {
        println!("{report}");
    }
    Ok(())
}
