//! `estimate plugins [--json]`: every registered plugin type, by role.

use super::CliError;

/// Prints the registry: human-readable to stdout, or with `json` a JSON list of
/// `{name, role, summary, example}` objects (the example config, `type` first).
///
/// # Errors
/// Exit code 1 when the registry is inconsistent (duplicate names across linked crates, an
/// example without `type`): that is a build problem of the binary, reported with both modules.
pub fn run(json: bool) -> Result<(), CliError> {
    estimate_core::check_registry().map_err(|e| CliError {
        code: super::EXIT_FAILED,
        message: format!("the plugin registry of this binary is inconsistent: {e}"),
    })?;
    let plugins = estimate_core::plugins();
    if json {
        let list: Vec<serde_json::Value> = plugins
            .iter()
            .map(|p| {
                serde_json::json!({
                    "name": p.name,
                    "role": p.role.as_str(),
                    "summary": p.summary,
                    "example": p.example,
                })
            })
            .collect();
        println!("{}", serde_json::Value::Array(list));
        return Ok(());
    }
    let mut role = None;
    for p in plugins {
        if role != Some(p.role) {
            role = Some(p.role);
            println!("\n[{}]", p.role);
        }
        println!("  {:<24} {}", p.name, p.summary);
        let example = toml::to_string(&p.example).unwrap_or_else(|_| p.example.to_string());
        for line in example.lines() {
            println!("      {line}");
        }
    }
    Ok(())
}
