//! Length limits of every free-text value the store keeps (names, descriptions,
//! comments, reasons, labels, JSON parameters). Each write function checks its text
//! through [`check`] before it touches the database, so the REST API, the dashboards,
//! the CLI and the job kinds share one set of limits and one error message.

use crate::StoreError;

/// The kinds of text the store keeps, each with its largest accepted size in bytes
/// (UTF-8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextKind {
    /// Names of projects, objects, constraints, grasp sets, tokens, benchmark runs.
    Name,
    /// A project's description.
    Description,
    /// Annotation and review comments, a rejection's reason.
    Comment,
    /// Short machine-ish labels: methods, formats, verdicts.
    Label,
    /// A JSON document stored beside a row (a grasp set's params, a simulated outcome),
    /// measured serialised.
    Json,
}

impl TextKind {
    /// The largest accepted size in bytes.
    pub const fn max_bytes(self) -> usize {
        match self {
            Self::Name => 200,
            Self::Description => 4_000,
            Self::Comment => 10_000,
            Self::Label => 64,
            Self::Json => 64 * 1024,
        }
    }
}

/// Refuse `value` for `field` when it is longer than its kind allows, or holds control
/// characters other than tab and newline (comments and descriptions may be multi-line;
/// names and labels are one line).
pub fn check(field: &str, kind: TextKind, value: &str) -> Result<(), StoreError> {
    let max = kind.max_bytes();
    if value.len() > max {
        return Err(StoreError::Invalid(format!(
            "{field} is {} bytes; at most {max} are accepted",
            value.len()
        )));
    }
    let multi_line = matches!(kind, TextKind::Description | TextKind::Comment);
    let bad = value
        .chars()
        .find(|&c| c.is_control() && !(c == '\t' || (multi_line && matches!(c, '\n' | '\r'))));
    if let Some(c) = bad {
        return Err(StoreError::Invalid(format!(
            "{field} contains the control character U+{:04X}",
            u32::from(c)
        )));
    }
    Ok(())
}

/// [`check`] for an optional value (a PATCH that leaves the field alone passes).
pub fn check_opt(field: &str, kind: TextKind, value: Option<&str>) -> Result<(), StoreError> {
    value.map_or(Ok(()), |v| check(field, kind, v))
}

/// The serialised size of a JSON document against [`TextKind::Json`].
pub fn check_json(field: &str, value: &serde_json::Value) -> Result<(), StoreError> {
    let len = value.to_string().len();
    let max = TextKind::Json.max_bytes();
    if len > max {
        return Err(StoreError::Invalid(format!(
            "{field} is {len} bytes of JSON; at most {max} are accepted"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_are_bytes_and_refuse_control_characters() {
        assert!(check("name", TextKind::Name, &"a".repeat(200)).is_ok());
        let e = check("name", TextKind::Name, &"a".repeat(201)).unwrap_err();
        assert!(e.to_string().contains("at most 200"), "{e}");
        // 100 two-byte characters are 200 bytes.
        assert!(check("name", TextKind::Name, &"é".repeat(100)).is_ok());
        assert!(check("name", TextKind::Name, &"é".repeat(101)).is_err());
        assert!(check("name", TextKind::Name, "two\nlines").is_err());
        assert!(check("comment", TextKind::Comment, "two\nlines\tok").is_ok());
        assert!(check("comment", TextKind::Comment, "bell\u{7}").is_err());
        assert!(check_opt("comment", TextKind::Comment, None).is_ok());
        let big = serde_json::json!({ "x": "a".repeat(70_000) });
        assert!(check_json("params", &big).is_err());
        assert!(check_json("params", &serde_json::json!({"n": 1})).is_ok());
    }
}
