//! Errors that name the file, the line and the field they are about.

use std::fmt;

/// A problem in a spec or config file: `file:line: field: message`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Located {
    /// The file as the caller named it.
    pub file: String,
    /// 1-based line, 0 when the problem is the file as a whole.
    pub line: usize,
    /// The key the problem is in (`cut[2].offset_mm`), empty when none.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl Located {
    pub(crate) fn from_toml(file: &str, text: &str, e: &toml::de::Error) -> Self {
        Self {
            file: file.into(),
            line: e.span().map_or(0, |s| line_of(text, s.start)),
            field: String::new(),
            message: e.message().trim().to_string(),
        }
    }
}

impl fmt::Display for Located {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.file)?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        f.write_str(": ")?;
        if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for Located {}

/// The 1-based line of byte `offset` in `text`.
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}
