//! [`ConfigError`]: everything that can be wrong with a pipeline config, each naming the file,
//! the line and column where known, the key path and what was expected.

use std::path::PathBuf;

use crate::Role;

/// Where in a config an error is: the file, 1-based line and column (0 = unknown, then only the
/// file is printed), the key path (`sensors[1].sigma`) and the offending source line with a caret.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Location {
    /// The file (as given), or a label such as `"<embedded>"`.
    pub file: String,
    /// 1-based line, 0 if unknown.
    pub line: usize,
    /// 1-based column (in characters), 0 if unknown.
    pub column: usize,
    /// The key path, empty at the top level or for syntax errors.
    pub path: String,
    /// The offending line with a caret under the column, rustc style; empty if unknown.
    pub snippet: String,
}

impl core::fmt::Display for Location {
    /// `file:line:column`, `file:line` or `file` (the path and snippet are printed by the
    /// error).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match (self.line, self.column) {
            (0, _) => write!(f, "{}", self.file),
            (l, 0) => write!(f, "{}:{l}", self.file),
            (l, c) => write!(f, "{}:{l}:{c}", self.file),
        }
    }
}

/// A bad pipeline config. Every variant is bad input (exit code 2).
///
/// The `Display` form is one line `file:line:column: key.path: message`, followed, where the
/// source text is known, by the offending line with a caret under the column.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read config: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file extension does not say which format it is.
    #[error("{}: unknown config format {extension:?}; expected .toml, .yaml, .yml or .json", .path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// Its extension (empty if none).
        extension: String,
    },
    /// The text is not valid TOML / YAML / JSON.
    #[error("{at}: syntax error: {message}{}", snippet_suffix(&.at.snippet))]
    Syntax {
        /// Where.
        at: Box<Location>,
        /// The parser's message.
        message: String,
    },
    /// Valid syntax, but a value has the wrong type or a required key is missing.
    #[error("{at}: {}{message}{}", path_prefix(&.at.path), snippet_suffix(&.at.snippet))]
    Schema {
        /// Where, with the key path (`sensors[1].sigma`).
        at: Box<Location>,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A `type = "..."` that no linked plugin of this role has.
    #[error(
        "{at}: {}unknown {role} type {found:?}{}{}",
        path_prefix(&.at.path),
        choices(.suggestion, "known", .known),
        snippet_suffix(&.at.snippet)
    )]
    UnknownType {
        /// Where, with the key path (`sensors[1].type`).
        at: Box<Location>,
        /// The role of the section.
        role: Role,
        /// The name given.
        found: String,
        /// Every registered name for this role, sorted.
        known: Vec<String>,
        /// The closest known name, if one is close.
        suggestion: Option<String>,
    },
    /// A key the section does not have.
    #[error(
        "{at}: {}unknown key {key:?}{}{}",
        path_prefix(&.at.path),
        choices(.suggestion, "expected one of", .expected),
        snippet_suffix(&.at.snippet)
    )]
    UnknownKey {
        /// Where, with the key path of the unknown key (`sensors[0].sigmaa`).
        at: Box<Location>,
        /// The key.
        key: String,
        /// The keys the section accepts.
        expected: Vec<String>,
        /// The closest accepted key, if one is close.
        suggestion: Option<String>,
    },
    /// A value that parsed but is not acceptable (found by `validate` or a plugin's `build`).
    #[error("{file}: {field}: expected {expected}")]
    Invalid {
        /// The config file.
        file: String,
        /// The key path (`sensors[1].wheel_base`).
        field: String,
        /// What was expected ("a positive number of metres").
        expected: String,
    },
}

impl ConfigError {
    /// The exit code of the command-line tool for this error: always 2 (bad input).
    #[must_use]
    pub fn exit_code(&self) -> i32 {
        2
    }

    /// Where the error is, if it has a position.
    #[must_use]
    pub fn location(&self) -> Option<&Location> {
        match self {
            Self::Syntax { at, .. }
            | Self::Schema { at, .. }
            | Self::UnknownType { at, .. }
            | Self::UnknownKey { at, .. } => Some(at),
            _ => None,
        }
    }

    /// The key path the error is about, if any.
    #[must_use]
    pub fn key_path(&self) -> Option<&str> {
        match self {
            Self::Schema { at, .. } | Self::UnknownType { at, .. } | Self::UnknownKey { at, .. } => {
                Some(&at.path)
            }
            Self::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

fn path_prefix(path: &str) -> String {
    if path.is_empty() {
        String::new()
    } else {
        format!("{path}: ")
    }
}

fn snippet_suffix(snippet: &str) -> String {
    if snippet.is_empty() {
        String::new()
    } else {
        format!("\n{snippet}")
    }
}

/// `; did you mean "x"? known: a, b` or `; known: a, b`.
fn choices(suggestion: &Option<String>, label: &str, list: &[String]) -> String {
    let list = if list.is_empty() {
        "(none)".to_owned()
    } else {
        list.join(", ")
    };
    match suggestion {
        Some(s) => format!("; did you mean {s:?}? {label}: {list}"),
        None => format!("; {label}: {list}"),
    }
}

/// The closest of `candidates` to `found`, if it is close enough to be a likely typo
/// (Jaro-Winkler ≥ 0.8 or at most 2 edits).
#[must_use]
pub fn suggest<'a>(found: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let mut best: Option<(f64, &str)> = None;
    for c in candidates {
        let score = strsim::jaro_winkler(found, c);
        if best.is_none_or(|(b, _)| score > b) {
            best = Some((score, c));
        }
    }
    let (score, name) = best?;
    (score >= 0.8 || strsim::levenshtein(found, name) <= 2).then(|| name.to_owned())
}
