//! Model files: the master part list as text (seed 4.2.2 "RTSA model files").
//!
//! ```text
//! hmctr-model 1
//! # comments start with '#', anywhere; blank lines are ignored
//! pipe size 3 schedule 40 position 1200 -300 800 orientation 0 0 0 1 length 600
//! tee size 3 schedule 40 position 1800 -300 800 orientation 0 0.7071068 0 0.7071068
//! ```
//!
//! * Line 1 is the version, `hmctr-model 1`.
//! * Then one part per line: the kind (`pipe`, `tee`, `elbow90`, `elbow45`, `flange`), then
//!   the fields in any order, each once: `size` (nominal, inches: 1 2 2.5 3 4), `schedule`
//!   (40 80), `position` x y z (mm, world frame: the origin of the part frame, see
//!   [`crate::Form`]), `orientation` qx qy qz qw (unit quaternion of the part frame in the
//!   world; within 1e-3 of unit, normalised on reading), and for pipes only `length` (mm).
//! * Millimetres are written as the exact decimal shift of the metre value, so a save →
//!   load round trip gives the same bits.
//!
//! Why not TOML, like the config files: a model file is data the system writes (the master
//! part list, saved on every change, hundreds of parts on a real site), not settings a person
//! writes once. One line per part keeps a site's model diffable and greppable part by part
//! (`grep tee site.model`), an error names the part's line and field, and a line shows the
//! whole part. TOML's `[[part]]` tables would spread each part over seven lines for no gain
//! in checking: the parser here is as strict (every field once, units fixed, unknown keys
//! refused).

use std::path::Path;

use nalgebra::Point3;

use crate::catalogue::{CatalogueError, NominalSize, PartKind, Schedule};
use crate::part::{unit_quaternion, Part, PartError, PartList};

/// The first line of every model file this build writes and reads.
pub const VERSION_LINE: &str = "hmctr-model 1";

/// A model file that could not be read or written: `file[:line]: [field: ]problem`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{file}{}: {}{problem}",
    line.map(|l| format!(":{l}")).unwrap_or_default(),
    field.as_ref().map(|f| format!("{f}: ")).unwrap_or_default()
)]
pub struct FileError {
    /// The file as named to `load`/`save` (or `parse`).
    pub file: String,
    /// 1-based line, when the error is in the text.
    pub line: Option<usize>,
    /// The field at fault (`kind`, `size`, `position`, …), when there is one.
    pub field: Option<String>,
    pub problem: FileProblem,
}

/// What is wrong with a model file (or a part line in it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FileProblem {
    /// The OS error's text.
    #[error("cannot read: {0}")]
    Read(String),
    /// The OS error's text.
    #[error("cannot save: {0}")]
    Save(String),
    /// `hmctr-model <version>` of another version.
    #[error("model file version {0} is not readable by this build (it reads `{VERSION_LINE}`)")]
    Version(String),
    /// No version line: what the first line is instead.
    #[error("expected `{VERSION_LINE}` as the first line, found {0:?}")]
    FirstLine(String),
    #[error("unknown field {key:?}, expected one of {}", field_names())]
    UnknownField { key: String },
    #[error("given twice")]
    GivenTwice,
    #[error("needs {needs} number(s), found {found}")]
    NumberCount { needs: usize, found: usize },
    /// The word given for a number.
    #[error("{0:?} is not a finite number")]
    NotANumber(String),
    #[error("missing")]
    Missing,
    /// A schedule number the library lacks (or not a whole number).
    #[error("no schedule {0} parts in the library (schedules 40, 80)")]
    Schedule(f64),
    #[error(transparent)]
    Catalogue(#[from] CatalogueError),
    #[error(transparent)]
    Part(#[from] PartError),
}

fn field_names() -> String {
    FIELDS.map(|(name, _)| name).join(", ")
}

/// Fields of a part line and how many numbers each takes.
const FIELDS: [(&str, usize); 5] = [
    ("size", 1),
    ("schedule", 1),
    ("position", 3),
    ("orientation", 4),
    ("length", 1),
];

impl PartList {
    /// Parses model text into a new list; `name` is used in error messages.
    pub fn parse(text: &str, name: &str) -> Result<PartList, FileError> {
        let err = |line: usize, field: Option<&str>, problem: FileProblem| FileError {
            file: name.to_string(),
            line: Some(line),
            field: field.map(str::to_string),
            problem,
        };
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        let first = lines.next().map_or("", |(_, l)| l).trim();
        if first != VERSION_LINE {
            let problem = match first.strip_prefix("hmctr-model") {
                Some(v) if !v.is_empty() && v.starts_with(char::is_whitespace) => {
                    FileProblem::Version(v.trim().into())
                }
                _ => FileProblem::FirstLine(first.into()),
            };
            return Err(err(1, Some("version"), problem));
        }
        let mut parts = Vec::new();
        for (number, line) in lines {
            let content = line.split('#').next().unwrap_or("");
            let mut words = content.split_whitespace();
            let Some(kind_word) = words.next() else {
                continue;
            };
            let part = parse_part(kind_word, words)
                .map_err(|(field, problem)| err(number, field, problem))?;
            parts.push(part);
        }
        Ok(PartList::from_parts(parts).expect("parse_part checks every part"))
    }

    /// The model as text (the format above), one part per line in list order.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        out.push_str(VERSION_LINE);
        out.push('\n');
        out.push_str(
            "# HMCTR master part list (seed 4.2.2 model file). One part per line:\n\
             #   <kind> size <NPS, in> schedule <40|80> position <x y z, mm> \
             orientation <qx qy qz qw> [length <mm>]\n\
             # kind: pipe, tee, elbow90, elbow45, flange. position: origin of the part frame in\n\
             # the world frame, mm; orientation: unit quaternion of the part frame (x y z w);\n\
             # length: pipes only, mm. Part frames: hmctr_parts::Form.\n",
        );
        for p in self.parts() {
            let q = p.orientation.quaternion();
            out.push_str(&format!(
                "{} size {} schedule {} position {} {} {} orientation {} {} {} {}",
                p.kind.name(),
                p.size.inches(),
                p.schedule.number(),
                mm_text(p.position.x),
                mm_text(p.position.y),
                mm_text(p.position.z),
                q.i,
                q.j,
                q.k,
                q.w,
            ));
            if let Some(l) = p.length {
                out.push_str(&format!(" length {}", mm_text(l)));
            }
            out.push('\n');
        }
        out
    }

    /// Reads a model file into a new list.
    pub fn read(path: impl AsRef<Path>) -> Result<PartList, FileError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FileError {
            file: name.clone(),
            line: None,
            field: None,
            problem: FileProblem::Read(e.to_string()),
        })?;
        PartList::parse(&text, &name)
    }

    /// Retrieves a model (seed 4.2.2): parses the whole file, and only if all of it is good
    /// erases this list and puts the file's parts in its place. On error the list is as it
    /// was.
    pub fn load(&mut self, path: impl AsRef<Path>) -> Result<(), FileError> {
        let new = PartList::read(path)?;
        self.replace_all(new);
        Ok(())
    }

    /// Saves the model atomically ([`hmctr_runtime::write_atomic`]: a crash leaves the old
    /// file or the new one, never half).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), FileError> {
        let path = path.as_ref();
        hmctr_runtime::write_atomic(path, self.to_text().as_bytes()).map_err(|e| FileError {
            file: path.display().to_string(),
            line: None,
            field: None,
            problem: FileProblem::Save(e.to_string()),
        })
    }
}

/// One part line after its kind word. Errors carry the field at fault.
fn parse_part<'a>(
    kind_word: &str,
    mut words: impl Iterator<Item = &'a str>,
) -> Result<Part, (Option<&'static str>, FileProblem)> {
    let kind = PartKind::parse(kind_word).map_err(|e| (Some("kind"), e.into()))?;
    let mut values: [Option<Vec<f64>>; FIELDS.len()] = Default::default();
    while let Some(key) = words.next() {
        let Some(slot) = FIELDS.iter().position(|(name, _)| *name == key) else {
            return Err((None, FileProblem::UnknownField { key: key.into() }));
        };
        let (field, count) = FIELDS[slot];
        if values[slot].is_some() {
            return Err((Some(field), FileProblem::GivenTwice));
        }
        let mut numbers = Vec::with_capacity(count);
        for _ in 0..count {
            let Some(word) = words.next() else {
                return Err((
                    Some(field),
                    FileProblem::NumberCount {
                        needs: count,
                        found: numbers.len(),
                    },
                ));
            };
            let value = if field == "position" || field == "length" {
                parse_mm(word)
            } else {
                word.parse::<f64>().ok()
            };
            match value {
                Some(v) if v.is_finite() => numbers.push(v),
                _ => return Err((Some(field), FileProblem::NotANumber(word.into()))),
            }
        }
        values[slot] = Some(numbers);
    }
    let [size, schedule, position, orientation, length] = values;
    let missing = |field: &'static str| (Some(field), FileProblem::Missing);
    let size = size.ok_or_else(|| missing("size"))?[0];
    let size = NominalSize::from_inches(size).map_err(|e| (Some("size"), e.into()))?;
    let schedule = schedule.ok_or_else(|| missing("schedule"))?[0];
    let schedule = (schedule.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&schedule))
        .then(|| Schedule::from_number(schedule as u32).ok())
        .flatten()
        .ok_or((Some("schedule"), FileProblem::Schedule(schedule)))?;
    let p = position.ok_or_else(|| missing("position"))?;
    let q = orientation.ok_or_else(|| missing("orientation"))?;
    let orientation =
        unit_quaternion([q[0], q[1], q[2], q[3]]).map_err(|e| (Some("orientation"), e.into()))?;
    let length = match (kind, length) {
        (PartKind::Pipe, None) => return Err(missing("length")),
        (PartKind::Pipe, Some(l)) => Some(l[0]),
        (_, None) => None,
        (k, Some(_)) => {
            return Err((Some("length"), PartError::LengthOnFitting(k).into()));
        }
    };
    let part = Part {
        kind,
        size,
        schedule,
        position: Point3::new(p[0], p[1], p[2]),
        orientation,
        length,
    };
    part.check().map_err(|e| {
        let field = match e {
            PartError::BadLength(_) => Some("length"),
            _ => None,
        };
        (field, e.into())
    })?;
    Ok(part)
}

/// Metres as millimetres: the shortest decimal that reads back as `m` (Rust's `{}`), with
/// the decimal point moved three places right. Exact, unlike formatting `m * 1000`.
fn mm_text(m: f64) -> String {
    let s = format!("{m}");
    let (sign, digits) = match s.strip_prefix('-') {
        Some(d) => ("-", d),
        None => ("", s.as_str()),
    };
    let (int, frac) = digits.split_once('.').unwrap_or((digits, ""));
    let mut frac = frac.to_string();
    while frac.len() < 3 {
        frac.push('0');
    }
    let (moved, rest) = frac.split_at(3);
    let int = format!("{int}{moved}");
    let int = int.trim_start_matches('0');
    let int = if int.is_empty() { "0" } else { int };
    let rest = rest.trim_end_matches('0');
    if rest.is_empty() {
        format!("{sign}{int}")
    } else {
        format!("{sign}{int}.{rest}")
    }
}

/// Millimetres to metres, rounded once: `1200.5` reads as the decimal `1200.5e-3`.
fn parse_mm(word: &str) -> Option<f64> {
    let (mantissa, exponent) = match word.find(['e', 'E']) {
        Some(i) => (&word[..i], word[i + 1..].parse::<i32>().ok()?),
        None => (word, 0),
    };
    // Refuse what f64 would take but is not a decimal number ("inf", "NaN", "1e").
    if mantissa.is_empty()
        || !mantissa
            .trim_start_matches(['-', '+'])
            .chars()
            .all(|c| c.is_ascii_digit() || c == '.')
    {
        return None;
    }
    format!("{mantissa}e{}", exponent.checked_sub(3)?)
        .parse()
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;

    fn sample_list() -> PartList {
        PartList::from_parts(vec![
            Part::pipe(
                NominalSize::Nps3,
                Schedule::Sch40,
                Point3::new(1.2, -0.3, 0.8),
                UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
                0.6,
            )
            .unwrap(),
            Part::fitting(
                PartKind::Elbow45,
                NominalSize::Nps2_5,
                Schedule::Sch80,
                Point3::new(-0.0123456789, 1e-7, 2.5),
                UnitQuaternion::from_euler_angles(0.3, -1.1, 2.9),
            )
            .unwrap(),
        ])
        .unwrap()
    }

    #[test]
    fn millimetres_are_exact_shifts() {
        assert_eq!(mm_text(1.2005), "1200.5");
        assert_eq!(mm_text(-0.0012), "-1.2");
        assert_eq!(mm_text(0.8), "800");
        assert_eq!(mm_text(0.0), "0");
        assert_eq!(mm_text(1e-7), "0.0001");
        assert_eq!(mm_text(12.0), "12000");
        assert_eq!(parse_mm("1200.5"), Some(1.2005));
        assert_eq!(parse_mm("-1.2"), Some(-0.0012));
        assert_eq!(parse_mm("1.2e3"), Some(1.2));
        assert_eq!(parse_mm("inf"), None);
        assert_eq!(parse_mm("NaN"), None);
        assert_eq!(parse_mm("12mm"), None);
        // The naive conversion is not exact: 0.0041 * 1000 prints as 4.1000000000000005.
        assert_ne!(format!("{}", 0.0041 * 1e3), "4.1");
        assert_eq!(mm_text(0.0041), "4.1");
    }

    #[test]
    fn text_round_trip_is_identical() {
        let list = sample_list();
        let text = list.to_text();
        assert!(text.starts_with("hmctr-model 1\n"));
        assert!(text.contains("pipe size 3 schedule 40 position 1200 -300 800 "));
        assert!(text.contains("length 600\n"));
        assert_eq!(PartList::parse(&text, "t.model"), Ok(list));
    }

    #[test]
    fn save_then_load_is_identical_and_atomic() {
        let dir = tempdir("save");
        let path = dir.join("mockup.model");
        let list = sample_list();
        list.save(&path).unwrap();
        let mut loaded = PartList::new();
        loaded.load(&path).unwrap();
        assert_eq!(loaded, list);
        // Saving over an existing model replaces it and leaves no temporary behind.
        PartList::new().save(&path).unwrap();
        loaded.load(&path).unwrap();
        assert!(loaded.is_empty());
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("mockup.model")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_bad_file_names_line_and_field_and_leaves_the_list_alone() {
        let dir = tempdir("bad");
        let path = dir.join("broken.model");
        let good = sample_list().to_text();
        let bad = format!("{good}tee size 3 schedule 60 position 0 0 0 orientation 0 0 0 1\n");
        std::fs::write(&path, &bad).unwrap();
        let bad_line = bad.lines().count();
        let mut list = sample_list();
        list.remove(0).unwrap();
        let before = list.clone();
        let e = list.load(&path).unwrap_err();
        assert_eq!(list, before, "a failed load must not touch the list");
        assert_eq!(e.line, Some(bad_line));
        assert_eq!(e.field.as_deref(), Some("schedule"));
        let shown = e.to_string();
        assert!(
            shown.starts_with(&format!("{}:{bad_line}: schedule: ", path.display())),
            "{shown}"
        );
        assert!(shown.contains("60"), "{shown}");
        let e = list.load(dir.join("missing.model")).unwrap_err();
        assert!(
            e.line.is_none() && e.problem.to_string().contains("cannot read"),
            "{e}"
        );
        assert_eq!(list, before);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn errors_point_at_the_field() {
        let cases: &[(&str, usize, Option<&str>, &str)] = &[
            ("", 1, Some("version"), "expected `hmctr-model 1`"),
            ("hmctr-model 2\n", 1, Some("version"), "version 2"),
            ("hmctr-model 1\n\nvalve size 3\n", 3, Some("kind"), "\"valve\""),
            (
                "hmctr-model 1\ntee size 1.5 schedule 40 position 0 0 0 orientation 0 0 0 1\n",
                2,
                Some("size"),
                "1.5 in",
            ),
            (
                "hmctr-model 1\ntee size 2 schedule 40 position 0 0 orientation 0 0 0 1\n",
                2,
                Some("position"),
                "\"orientation\" is not a finite number",
            ),
            (
                "hmctr-model 1\ntee size 2 schedule 40 position 0 0 0 orientation 0 0 0 0.5\n",
                2,
                Some("orientation"),
                "norm 0.5",
            ),
            (
                "hmctr-model 1\ntee size 2 schedule 40 position 0 0 0\n",
                2,
                Some("orientation"),
                "missing",
            ),
            (
                "hmctr-model 1\npipe size 2 schedule 40 position 0 0 0 orientation 0 0 0 1\n",
                2,
                Some("length"),
                "missing",
            ),
            (
                "hmctr-model 1\npipe size 2 schedule 40 position 0 0 0 orientation 0 0 0 1 length -5\n",
                2,
                Some("length"),
                "not positive",
            ),
            (
                "hmctr-model 1\ntee size 2 schedule 40 position 0 0 0 orientation 0 0 0 1 length 5\n",
                2,
                Some("length"),
                "takes no length",
            ),
            (
                "hmctr-model 1\ntee size 2 size 3\n",
                2,
                Some("size"),
                "given twice",
            ),
            (
                "hmctr-model 1\ntee size 2 colour red\n",
                2,
                None,
                "unknown field \"colour\"",
            ),
        ];
        for &(text, line, field, needle) in cases {
            let e = PartList::parse(text, "m.model").unwrap_err();
            assert_eq!(e.line, Some(line), "{text:?}: {e}");
            assert_eq!(e.field.as_deref(), field, "{text:?}: {e}");
            assert!(e.problem.to_string().contains(needle), "{text:?}: {e}");
        }
    }

    #[test]
    fn comments_blank_lines_and_field_order_are_free() {
        let text = "hmctr-model 1\n# a comment\n\n  elbow90 orientation 0 0 0 1 position 1 2 3 \
                    schedule 80 size 4   # trailing comment\n";
        let list = PartList::parse(text, "m.model").unwrap();
        assert_eq!(list.len(), 1);
        let p = list.parts()[0];
        assert_eq!(
            (p.kind, p.size, p.schedule),
            (PartKind::Elbow90, NominalSize::Nps4, Schedule::Sch80)
        );
        assert_eq!(p.position, Point3::new(0.001, 0.002, 0.003));
    }

    #[test]
    fn example_model_file_loads() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/models/mockup.model"
        );
        let list = PartList::read(path).unwrap();
        // The mock-up's two pipes (tests/sensor_head.rs checks them against the scene).
        assert_eq!(list.len(), 2);
        assert!(list.parts().iter().all(|p| p.kind == PartKind::Pipe));
    }

    /// Part frames and ends compose: a 3 in line of flange, pipe, tee, riser, elbow and pipes
    /// written end to end meets end to end.
    #[test]
    fn a_line_written_end_to_end_meets_end_to_end() {
        let text = "hmctr-model 1\n\
            flange size 3 schedule 40 position 876.124 -400 800 orientation 0 0.7071067811865476 0 0.7071067811865476\n\
            pipe size 3 schedule 40 position 900 -400 800 orientation 0 0.7071067811865476 0 0.7071067811865476 length 500\n\
            tee size 3 schedule 40 position 1400 -400 800 orientation 0.7071067811865476 0 0.7071067811865476 0\n\
            pipe size 3 schedule 40 position 1556.464 -400 800 orientation 0 0.7071067811865476 0 0.7071067811865476 length 400\n\
            pipe size 3 schedule 40 position 1478.232 -400 878.232 orientation 0 0 0 1 length 300\n\
            elbow90 size 3 schedule 40 position 1478.232 -400 1178.232 orientation 0 0.7071067811865476 0.7071067811865476 0\n\
            pipe size 3 schedule 40 position 1478.232 -321.768 1256.464 orientation -0.7071067811865476 0 0 0.7071067811865476 length 250\n";
        let list = PartList::parse(text, "line.model").unwrap();
        let kinds: Vec<_> = list.parts().iter().map(|p| p.kind).collect();
        for k in [PartKind::Pipe, PartKind::Tee, PartKind::Elbow90] {
            assert!(kinds.contains(&k), "no {k} in the line");
        }
        // It is one connected line: every part has an end that meets another part's end
        // face to face (within 0.1 mm), and every fitting's ends all meet something.
        let ends: Vec<_> = list.parts().iter().map(Part::ends).collect();
        for (i, part_ends) in ends.iter().enumerate() {
            let met = part_ends
                .iter()
                .filter(|(p, d)| {
                    ends.iter().enumerate().any(|(j, other)| {
                        j != i
                            && other
                                .iter()
                                .any(|(q, e)| (p - q).norm() < 1e-4 && d.dot(e) < -0.999_999)
                    })
                })
                .count();
            let kind = list.parts()[i].kind;
            assert!(met >= 1, "part {i} ({kind}) meets nothing");
            if matches!(kind, PartKind::Tee | PartKind::Elbow90) {
                assert_eq!(met, part_ends.len(), "part {i} ({kind}) has an open end");
            }
        }
    }

    fn tempdir(tag: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hmctr-parts-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn any_part() -> impl Strategy<Value = Part> {
        (
            0..PartKind::ALL.len(),
            0..NominalSize::ALL.len(),
            0..Schedule::ALL.len(),
            prop::array::uniform3(-5.0f64..5.0),
            prop::array::uniform4(-1.0f64..1.0),
            1e-3f64..10.0,
        )
            .prop_filter_map("degenerate quaternion", |(k, s, sch, p, q, l)| {
                let q = nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]);
                (q.norm() > 0.1).then(|| {
                    let kind = PartKind::ALL[k];
                    Part {
                        kind,
                        size: NominalSize::ALL[s],
                        schedule: Schedule::ALL[sch],
                        position: Point3::from(p),
                        orientation: UnitQuaternion::from_quaternion(q),
                        length: (kind == PartKind::Pipe).then_some(l),
                    }
                })
            })
    }

    proptest! {
        #[test]
        fn any_list_round_trips_exactly(parts in prop::collection::vec(any_part(), 0..8)) {
            let list = PartList::from_parts(parts).unwrap();
            prop_assert_eq!(PartList::parse(&list.to_text(), "p.model").unwrap(), list);
        }

        #[test]
        fn any_metre_value_round_trips_through_mm(m in prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO) {
            prop_assert_eq!(parse_mm(&mm_text(m)), Some(m));
        }
    }
}
