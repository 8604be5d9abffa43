//! Reading scenario files, with one-line errors naming the line and key.

use std::path::Path;

use super::Scenario;

/// Why a scenario was rejected. Every variant displays as one line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("scenario {path}: {reason}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// TOML syntax, an unknown or missing key, or a value of the wrong type.
    #[error("scenario {origin}{}: {message}", location(*line, key.as_deref()))]
    Syntax {
        /// Where the text came from.
        origin: String,
        /// 1-based line of the offending text, when known.
        line: Option<usize>,
        /// The key on that line, or the table header.
        key: Option<String>,
        /// What is wrong (from the TOML parser, on one line).
        message: String,
    },
    /// A value outside its range, or a combination that makes no sense.
    #[error("scenario {origin}: {key}: {reason}")]
    Invalid {
        /// Where the text came from.
        origin: String,
        /// Dotted key, with 1-based indices for arrays of tables (`fault[2].fraction`).
        key: String,
        /// What is wrong.
        reason: String,
    },
}

fn location(line: Option<usize>, key: Option<&str>) -> String {
    match (line, key) {
        (Some(l), Some(k)) => format!(" line {l}, {k}"),
        (Some(l), None) => format!(" line {l}"),
        (None, Some(k)) => format!(", {k}"),
        (None, None) => String::new(),
    }
}

impl ScenarioError {
    /// A check failure for `key`; the origin is filled in by [`parse`].
    pub(super) fn invalid(key: impl Into<String>, reason: impl Into<String>) -> Self {
        ScenarioError::Invalid {
            origin: String::new(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    fn with_origin(self, o: &str) -> Self {
        match self {
            ScenarioError::Invalid { key, reason, .. } => ScenarioError::Invalid {
                origin: o.to_string(),
                key,
                reason,
            },
            other => other,
        }
    }
}

pub(super) fn from_file(path: &Path) -> Result<Scenario, ScenarioError> {
    let origin = path.display().to_string();
    let text = crate::can::file::read_capped_to_string(path, crate::can::file::MAX_TOML_BYTES)
        .map_err(|e| ScenarioError::Io {
            path: origin.clone(),
            reason: e.to_string(),
        })?;
    parse(&text, &origin)
}

pub(super) fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
    let scenario: Scenario = toml::from_str(text).map_err(|e| syntax(text, origin, &e))?;
    scenario.check().map_err(|e| e.with_origin(origin))?;
    Ok(scenario)
}

fn syntax(text: &str, origin: &str, e: &toml::de::Error) -> ScenarioError {
    let message = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    let (line, key) = match e.span() {
        Some(span) => {
            let start = span.start.min(text.len());
            let line_no = text[..start].matches('\n').count() + 1;
            let line_text = text.lines().nth(line_no - 1).unwrap_or("");
            let key = key_of(line_text);
            let header = line_text.trim_start().starts_with('[');
            if message.starts_with("missing field") && !header {
                // The span is the whole (root) table: its first line says nothing.
                (None, None)
            } else {
                (Some(line_no), key)
            }
        }
        None => (None, None),
    };
    ScenarioError::Syntax {
        origin: origin.to_string(),
        line,
        key,
        message,
    }
}

/// The key of a `key = value` line, or the header of a `[table]` line.
fn key_of(line: &str) -> Option<String> {
    let t = line.trim();
    if t.starts_with('[') {
        return Some(format!("table {}", t.split('#').next().unwrap_or(t).trim()));
    }
    let (k, _) = t.split_once('=')?;
    let k = k.trim();
    (!k.is_empty()).then(|| format!("key `{k}`"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_of_lines() {
        assert_eq!(key_of("  duration_s = 3"), Some("key `duration_s`".into()));
        assert_eq!(key_of("[[fault]] # x"), Some("table [[fault]]".into()));
        assert_eq!(key_of("   "), None);
    }
}
