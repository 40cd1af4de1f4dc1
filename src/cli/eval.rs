//! `estimate eval` (ATE/RPE with evo's definitions) and `estimate eval-relations` (the relation
//! error of Kümmerle et al. 2009).

use std::path::Path;

use estimate_core::metrics::{read_relations, relation_errors};
use estimate_core::{Alignment, EvalOptions, Trajectory, evaluate};

use super::CliError;

fn read(path: &Path) -> Result<Trajectory, CliError> {
    Trajectory::read_tum(path).map_err(|e| CliError::bad_input(e.to_string()))
}

fn print(json: bool, value: &serde_json::Value) {
    if json {
        println!("{value}");
    } else if let Some(map) = value.as_object() {
        for (k, v) in map {
            eprintln!("{k:>24}: {v}");
        }
    }
}

/// Compares `estimate` with `reference` after `align` and prints the DESIGN.md keys.
///
/// # Errors
/// Exit code 2 for unreadable or malformed files, an unknown alignment, or stamps that do not
/// associate.
pub fn run(reference: &Path, estimate: &Path, align: &str, json: bool) -> Result<(), CliError> {
    let align: Alignment = serde_json::from_value(serde_json::Value::String(align.to_owned()))
        .map_err(|_| {
            CliError::bad_input(format!(
                "--align {align}: expected one of none, se2, se3, sim3"
            ))
        })?;
    let reference = read(reference)?;
    let estimate = read(estimate)?;
    let options = EvalOptions {
        align,
        ..EvalOptions::default()
    };
    let summary = evaluate(&reference, &estimate, &options)
        .map_err(|e| CliError::bad_input(e.to_string()))?;
    let value = serde_json::to_value(&summary)
        .map_err(|e| CliError::bad_input(format!("cannot serialise the metrics: {e}")))?;
    print(json, &value);
    Ok(())
}

/// The Kümmerle relation error of `estimate` against a `.relations` file.
///
/// # Errors
/// Exit code 2 for unreadable or malformed files or when no relation matches the estimate.
pub fn relations(relations: &Path, estimate: &Path, json: bool) -> Result<(), CliError> {
    let rel = read_relations(relations).map_err(|e| CliError::bad_input(e.to_string()))?;
    let estimate = read(estimate)?;
    let summary = relation_errors(&estimate, &rel).map_err(|e| {
        CliError::bad_input(format!(
            "{}: no relation has both stamps in the estimate ({e})",
            relations.display()
        ))
    })?;
    let value = serde_json::to_value(&summary)
        .map_err(|e| CliError::bad_input(format!("cannot serialise the metrics: {e}")))?;
    print(json, &value);
    Ok(())
}
