use std::fmt;

/// A refused assist definition: which field, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AssistError {
    /// The offending field, in [`hmctr_domain::AssistDefinition`]'s or the seed's names
    /// (`"goal"`, `"p1"`, `"lp1/lp2"`, `"mip"`, `"reference_wrench"`, …).
    pub field: &'static str,
    pub reason: &'static str,
}

impl AssistError {
    pub(crate) fn new(field: &'static str, reason: &'static str) -> Self {
        Self { field, reason }
    }

    pub(crate) fn non_finite(field: &'static str) -> Self {
        Self::new(field, "is not finite (NaN or infinite)")
    }
}

impl fmt::Display for AssistError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "assist definition refused: {} {}",
            self.field, self.reason
        )
    }
}

impl std::error::Error for AssistError {}
