//! The executive's progress journal: the loaded plan and how far it got, in the state
//! directory, written atomically (write a temporary file, fsync, rename, fsync the directory),
//! as postcard. A restarted executive resumes at the action that did not finish; none runs
//! twice. A journal that cannot be read is set aside (renamed, never deleted) and reported.

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Bumped when the record changes shape; an unknown version is treated as corrupt.
pub const VERSION: u32 = 1;
const FILE: &str = "journal.bin";

/// An action that was issued and has not finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct InProgress {
    /// Index into the plan's steps.
    pub index: usize,
    /// The segment the servo runs for it (0 for teleop episodes).
    pub segment_id: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Journal {
    pub version: u32,
    /// Where the plan came from (for messages).
    pub plan_name: String,
    /// The plan's text, exactly as loaded.
    pub plan_text: String,
    /// Parsed with the legacy typo option.
    pub legacy: bool,
    /// Index of the next action to fetch.
    pub cursor: usize,
    pub in_progress: Option<InProgress>,
    /// Step numbers in the order they were issued (a resumed action is not issued again).
    pub issued: Vec<u32>,
    /// Step numbers in the order they finished.
    pub completed: Vec<u32>,
    /// Next segment id to hand out; ids never repeat across restarts.
    pub next_segment_id: u64,
}

/// A journal that could not be used; it was moved to `set_aside`.
#[derive(Debug)]
pub struct Corrupt {
    pub reason: String,
    pub set_aside: PathBuf,
}

impl Journal {
    pub fn new(plan_name: &str, plan_text: &str, legacy: bool, next_segment_id: u64) -> Self {
        Self {
            version: VERSION,
            plan_name: plan_name.into(),
            plan_text: plan_text.into(),
            legacy,
            next_segment_id,
            ..Default::default()
        }
    }

    /// Writes the journal atomically into `dir`.
    pub fn save(&self, dir: &Path) -> std::io::Result<()> {
        fs::create_dir_all(dir)?;
        let bytes = postcard::to_allocvec(self)
            .map_err(|e| std::io::Error::other(format!("encode journal: {e}")))?;
        hmctr_runtime::write_atomic(&dir.join(FILE), &bytes)
    }

    /// Reads the journal in `dir`: `Ok(None)` if there is none; a corrupt one is renamed aside
    /// and reported, never silently ignored.
    pub fn load(dir: &Path) -> Result<Option<Journal>, Corrupt> {
        let path = dir.join(FILE);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(set_aside(&path, format!("cannot read: {e}"))),
        };
        match postcard::from_bytes::<Journal>(&bytes) {
            Ok(j) if j.version == VERSION => Ok(Some(j)),
            Ok(j) => Err(set_aside(
                &path,
                format!("unknown journal version {}", j.version),
            )),
            Err(e) => Err(set_aside(&path, format!("cannot decode: {e}"))),
        }
    }

    /// Removes the journal (the plan was unloaded or finished and a new one replaces it).
    pub fn remove(dir: &Path) -> std::io::Result<()> {
        match fs::remove_file(dir.join(FILE)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }
}

fn set_aside(path: &Path, reason: String) -> Corrupt {
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let aside = path.with_file_name(format!("{FILE}.corrupt-{stamp}"));
    let _ = fs::rename(path, &aside);
    Corrupt {
        reason,
        set_aside: aside,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hmctr-journal-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn saves_and_loads_the_same_record() {
        let d = dir("rt");
        let mut j = Journal::new("fig3.plan", "1 move x 1 y 2 z 3", false, 7);
        j.cursor = 3;
        j.in_progress = Some(InProgress {
            index: 2,
            segment_id: 9,
        });
        j.issued = vec![1, 2, 3];
        j.completed = vec![1, 2];
        j.save(&d).unwrap();
        assert_eq!(Journal::load(&d).unwrap(), Some(j));
        assert!(!d.join("journal.bin.tmp").exists());
    }

    #[test]
    fn no_journal_is_none() {
        assert!(Journal::load(&dir("none")).unwrap().is_none());
    }

    #[test]
    fn a_corrupt_journal_is_reported_and_set_aside() {
        let d = dir("bad");
        fs::create_dir_all(&d).unwrap();
        fs::write(d.join(FILE), b"\xff\xff\xff not postcard").unwrap();
        let e = Journal::load(&d).unwrap_err();
        assert!(e.reason.contains("decode"), "{}", e.reason);
        assert!(e.set_aside.exists(), "kept for inspection");
        assert!(!d.join(FILE).exists());
        assert!(
            Journal::load(&d).unwrap().is_none(),
            "a fresh start after setting it aside"
        );
    }
}
