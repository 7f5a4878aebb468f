//! Scene errors: every problem names its field path (`probes[1].at`) or its line and column.

use std::fmt;

/// One problem with one field of a scene.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FieldError {
    /// Path of the field, as `probes[1].at`; empty for the scene as a whole.
    pub path: String,
    /// What is wrong, with the value and the allowed range where there is one.
    pub message: String,
}

impl FieldError {
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            path: path.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not well-formed TOML/JSON, or a value has the wrong type.
    #[error("{format} error{}{}: {message}", location_suffix(*line, *column), path_suffix(path))]
    Syntax {
        format: &'static str,
        /// 1-based line, when known.
        line: Option<usize>,
        /// 1-based column, when known.
        column: Option<usize>,
        /// Field path, when known.
        path: Option<String>,
        message: String,
    },
    /// The scene parsed but some values are wrong; every problem found is listed.
    #[error("{}", list_errors(.0))]
    Invalid(Vec<FieldError>),
}

impl SceneError {
    /// The problems as field errors, one per line of the message.
    pub fn field_errors(&self) -> Vec<FieldError> {
        match self {
            SceneError::Invalid(errors) => errors.clone(),
            SceneError::Syntax { path, .. } => {
                vec![FieldError::new(
                    path.clone().unwrap_or_default(),
                    self.to_string(),
                )]
            }
            SceneError::Io { .. } => vec![FieldError::new("", self.to_string())],
        }
    }
}

fn location_suffix(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(" at line {l}, column {c}"),
        (Some(l), None) => format!(" at line {l}"),
        _ => String::new(),
    }
}

fn path_suffix(path: &Option<String>) -> String {
    match path {
        Some(p) if !p.is_empty() && p != "." => format!(" in `{p}`"),
        _ => String::new(),
    }
}

fn list_errors(errors: &[FieldError]) -> String {
    let mut s = format!(
        "the scene has {} problem{}:",
        errors.len(),
        if errors.len() == 1 { "" } else { "s" }
    );
    for e in errors {
        s.push_str("\n  - ");
        s.push_str(&e.to_string());
    }
    s
}

/// 1-based line and column of a byte offset in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_column_counts_from_one() {
        let text = "a = 1\nbb = 2\n";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 6), (2, 1));
        assert_eq!(line_column(text, 9), (2, 4));
    }

    #[test]
    fn invalid_lists_every_problem() {
        let e = SceneError::Invalid(vec![
            FieldError::new("duration", "must be > 0 s, got -1"),
            FieldError::new("probes[0].at", "outside"),
        ]);
        let s = e.to_string();
        assert!(s.contains("2 problems"), "{s}");
        assert!(s.contains("duration: must be > 0 s"), "{s}");
        assert!(s.contains("probes[0].at: outside"), "{s}");
    }
}
