//! Parse errors and the did-you-mean helper.

use std::fmt;

/// A plan file the parser refuses, pointing at the offending token.
///
/// Displays as `file:line:column: message (hint)`, e.g.
/// `plan.txt:18:4: unknown action "teleoop_assist", expected move, teleop_manual or
/// teleop_assist (did you mean "teleop_assist"?)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlanError {
    /// File name as given in [`crate::ParseOptions::file_name`].
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column (in characters) of the offending token.
    pub column: usize,
    /// What is wrong.
    pub message: String,
    /// How to fix it, when there is a likely fix.
    pub hint: Option<String>,
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.file, self.line, self.column, self.message
        )?;
        if let Some(hint) = &self.hint {
            write!(f, " ({hint})")?;
        }
        Ok(())
    }
}

impl std::error::Error for PlanError {}

/// Levenshtein distance (insertions, deletions, substitutions) between two strings,
/// counted in characters.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    // One row of the DP table: row[j] = distance(a[..i], b[..j]).
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0]; // distance(a[..i], b[..0])
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

/// The candidate closest to `word` (ignoring case), if it is close enough to be a
/// plausible typo: a third of the candidate's length, but exact (up to case) for one-
/// and two-letter candidates, where any letter is one edit from any other.
pub fn did_you_mean(word: &str, candidates: &[&'static str]) -> Option<&'static str> {
    // A very long token is no typo of a short keyword; skip the quadratic work.
    if word.chars().count() > 40 {
        return None;
    }
    let word = word.to_lowercase();
    candidates
        .iter()
        .map(|&c| (edit_distance(&word, &c.to_lowercase()), c))
        .filter(|&(d, c)| {
            let n = c.chars().count();
            let allowed = if n <= 2 { 0 } else { n.div_ceil(3) };
            d <= allowed
        })
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances() {
        assert_eq!(edit_distance("", ""), 0);
        assert_eq!(edit_distance("abc", ""), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("teleoop_assist", "teleop_assist"), 1);
        assert_eq!(edit_distance("TimeDuraton", "TimeDuration"), 1);
        assert_eq!(edit_distance("Griper", "Gripper"), 1);
        assert_eq!(edit_distance("mvoe", "move"), 2);
    }

    #[test]
    fn suggestions() {
        let actions = ["move", "teleop_manual", "teleop_assist"];
        assert_eq!(
            did_you_mean("teleoop_assist", &actions),
            Some("teleop_assist")
        );
        assert_eq!(did_you_mean("mvoe", &actions), Some("move"));
        assert_eq!(did_you_mean("MOVE", &actions), Some("move"));
        assert_eq!(did_you_mean("drill", &actions), None);
        let keys = ["x", "y", "z", "Gripper", "TimeDuration", "TimeDur"];
        assert_eq!(did_you_mean("Griper", &keys), Some("Gripper"));
        assert_eq!(did_you_mean("TimeDuraton", &keys), Some("TimeDuration"));
        assert_eq!(did_you_mean("timedur", &keys), Some("TimeDur"));
        assert_eq!(did_you_mean("X", &keys), Some("x"));
        assert_eq!(did_you_mean("q", &keys), None);
    }
}
