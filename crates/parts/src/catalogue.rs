//! The parts library (seed 5.2.2): standard piping parts and their dimensions.
//!
//! # Where the numbers come from
//!
//! The seed's only dimension tables are the menu functions of its OpenGL viewer
//! (appendix D2, `pipe_choice`, `tee_choice`, `elbow90_choice`, `elbow45_choice`), in inches:
//!
//! | NPS | pipe OD | tee A | tee H | tee E | 90° elbow A | 45° elbow C |
//! |---|---|---|---|---|---|---|
//! | 1   | 1.315 | 1.50 | 1.771 | 0.302 | 1.50 | 1.12 |
//! | 2   | 2.375 | 2.25 | 2.963 | 0.422 | 2.25 | 1.68 |
//! | 2½  | 2.875 | 2.70 | 3.589 | 0.478 | 2.70 | 1.95 |
//! | 3   | 3.5   | 3.08 | 4.285 | 0.548 | 3.08 | 2.17 |
//! | 4   | 4.5   | 3.79 | 5.401 | 0.661 | 3.79 | 2.61 |
//!
//! The tee is "American 150 Lb Standard Malleable-iron Screwed" (ASME B16.3 class 150): A is
//! centre-to-end of run and branch, H the outside diameter of the band, E the band width.
//! The viewer draws the tee's run (length 2A) and branch (length A) with radius H/2, and the
//! elbows as a torus of tube radius OD/2 and bend radius A (90°) or C·tan 67.5° (45°).
//!
//! Disagreements and gaps (each has a test):
//! * `pipe_choice` draws a pipe of diameter = the nominal size (1, 2, 2.5, 3, 4), with the
//!   real outside diameters (1.315 … 4.5, ASME B36.10) commented out beside it; the elbow
//!   menus of the same file use the real ODs. A part library is "a priori knowledge of the
//!   size and geometries" (5.2.2), so the real OD is used.
//! * The tee and elbow centre-to-end values are B16.3 screwed fittings, not the B16.9
//!   butt-welding fittings (B16.9 tee C: 1.50, 2.50, 3.00, 3.38, 4.12 in; long-radius 90°
//!   elbow: 1.5·NPS). The seed is clear, so its values are used.
//! * The seed draws the tee with the band OD H but the elbows with the pipe OD, though both
//!   are banded screwed fittings; each kind follows what the seed draws, since that is the
//!   surface the modeler's laser spots are matched to.
//! * `static GLdouble a … /* standard data of elbow45, also */`: `a` serves the tee and the
//!   90° elbow; the 45° elbow uses `c`. The initial `h = 1.77` differs from `tee_choice(1)`'s
//!   1.771; the menu value is used.
//! * The seed is silent on wall thickness, schedules other than 40 ("three inch schedule 40
//!   tee", 4.2.3) and flanges (`/* ??? need to draw the fladge */`). Wall thickness is the
//!   B36.10 pipe wall of the schedule (40 and 80); flanges are B16.5 (1996) class 150
//!   slip-on flanges, outside diameter O and thickness C.

use std::fmt;

use hmctr_domain::units::inch_to_m;

/// What a part is. The order is the catalogue order ([`Catalogue::index`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PartKind {
    Pipe,
    Tee,
    Elbow90,
    Elbow45,
    Flange,
}

impl PartKind {
    /// Every kind, in catalogue order.
    pub const ALL: [PartKind; 5] = [
        PartKind::Pipe,
        PartKind::Tee,
        PartKind::Elbow90,
        PartKind::Elbow45,
        PartKind::Flange,
    ];

    /// The word in model files and operator messages.
    pub const fn name(self) -> &'static str {
        match self {
            PartKind::Pipe => "pipe",
            PartKind::Tee => "tee",
            PartKind::Elbow90 => "elbow90",
            PartKind::Elbow45 => "elbow45",
            PartKind::Flange => "flange",
        }
    }

    /// Reads [`Self::name`] (case-insensitive).
    pub fn parse(word: &str) -> Result<Self, CatalogueError> {
        Self::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(word))
            .ok_or_else(|| CatalogueError::UnknownKind(word.to_string()))
    }
}

impl fmt::Display for PartKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Nominal pipe size (NPS), the seed's five menu sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum NominalSize {
    Nps1,
    Nps2,
    Nps2_5,
    Nps3,
    Nps4,
}

impl NominalSize {
    /// Every size, smallest first (catalogue order).
    pub const ALL: [NominalSize; 5] = [
        NominalSize::Nps1,
        NominalSize::Nps2,
        NominalSize::Nps2_5,
        NominalSize::Nps3,
        NominalSize::Nps4,
    ];

    /// The nominal size in inches (a name, not a length).
    pub const fn inches(self) -> f64 {
        match self {
            NominalSize::Nps1 => 1.0,
            NominalSize::Nps2 => 2.0,
            NominalSize::Nps2_5 => 2.5,
            NominalSize::Nps3 => 3.0,
            NominalSize::Nps4 => 4.0,
        }
    }

    /// The size called `inches` (exactly one of 1, 2, 2.5, 3, 4).
    pub fn from_inches(inches: f64) -> Result<Self, CatalogueError> {
        Self::ALL
            .into_iter()
            .find(|s| s.inches() == inches)
            .ok_or(CatalogueError::UnknownSize(inches))
    }

    const fn row(self) -> usize {
        self as usize
    }
}

impl fmt::Display for NominalSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} in", self.inches())
    }
}

/// Pipe schedule (wall thickness class, ASME B36.10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Schedule {
    Sch40,
    Sch80,
}

impl Schedule {
    /// Every schedule, in catalogue order.
    pub const ALL: [Schedule; 2] = [Schedule::Sch40, Schedule::Sch80];

    /// The schedule number.
    pub const fn number(self) -> u32 {
        match self {
            Schedule::Sch40 => 40,
            Schedule::Sch80 => 80,
        }
    }

    /// The schedule numbered `n` (40 or 80).
    pub fn from_number(n: u32) -> Result<Self, CatalogueError> {
        Self::ALL
            .into_iter()
            .find(|s| s.number() == n)
            .ok_or(CatalogueError::UnknownSchedule(n))
    }
}

impl fmt::Display for Schedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "schedule {}", self.number())
    }
}

/// The shape of a kind and its kind-specific dimensions, m and rad, in the part frame the
/// seed's viewer draws it in (appendix D2). A part's pose places this frame in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Form {
    /// Along +z from z = 0 (the base end) to z = the part's length.
    Pipe,
    /// Run along +z from z = 0 to z = 2·`center_to_end`; branch along +x from the run's
    /// middle (0, 0, `center_to_end`) to (`center_to_end`, 0, `center_to_end`).
    Tee {
        center_to_end: f64,
        /// Width of the band at each end (B16.3 E); the seed passes it but does not draw it.
        band_width: f64,
    },
    /// Base end at the origin heading +y, bending by `angle` towards +z about the centre of
    /// curvature (0, 0, `bend_radius`); the other end is at
    /// (0, R·sin angle, R·(1 − cos angle)) heading (0, cos angle, sin angle).
    Elbow {
        angle: f64,
        /// From the intersection of the two end axes to each end face.
        center_to_end: f64,
        /// Radius of the centre line: `center_to_end / tan(angle / 2)`.
        bend_radius: f64,
    },
    /// A disc along +z from z = 0 to z = `thickness`, bored for the pipe.
    Flange { thickness: f64 },
}

/// The dimensions of one catalogue entry, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dimensions {
    /// Outside diameter of the surface the model draws (and the laser sees): pipe and elbows
    /// the pipe OD, tee the band OD H, flange the flange OD.
    pub outer_diameter: f64,
    /// Outside diameter of the pipe that fits the part (B36.10).
    pub pipe_outer_diameter: f64,
    /// Pipe wall thickness of the schedule (B36.10).
    pub wall: f64,
    pub form: Form,
}

/// A kind, size or schedule the library lacks, or a catalogue index it does not know.
#[derive(Debug, Clone, PartialEq)]
pub enum CatalogueError {
    UnknownKind(String),
    UnknownSize(f64),
    UnknownSchedule(u32),
    UnknownIndex(u32),
}

impl fmt::Display for CatalogueError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CatalogueError::UnknownKind(w) => {
                let names: Vec<_> = PartKind::ALL.iter().map(|k| k.name()).collect();
                write!(
                    f,
                    "unknown part kind {w:?}, the library has {}",
                    names.join(", ")
                )
            }
            CatalogueError::UnknownSize(s) => {
                let sizes: Vec<_> = NominalSize::ALL
                    .iter()
                    .map(|s| s.inches().to_string())
                    .collect();
                write!(
                    f,
                    "no {s} in parts in the library (nominal sizes {} in)",
                    sizes.join(", ")
                )
            }
            CatalogueError::UnknownSchedule(n) => {
                write!(f, "no schedule {n} parts in the library (schedules 40, 80)")
            }
            CatalogueError::UnknownIndex(i) => write!(
                f,
                "unknown catalogue index {i} (0 … {})",
                Catalogue::LEN - 1
            ),
        }
    }
}

impl std::error::Error for CatalogueError {}

// Tables in inches, rows in `NominalSize` order. Seed tables: appendix D2.

/// B36.10 outside diameter; the seed's commented `pipe_choice` values and its elbow radii.
const PIPE_OD: [f64; 5] = [1.315, 2.375, 2.875, 3.5, 4.5];
/// B36.10 wall thickness, schedule 40 and 80 (seed silent).
const WALL: [[f64; 5]; 2] = [
    [0.133, 0.154, 0.203, 0.216, 0.237],
    [0.179, 0.218, 0.276, 0.300, 0.337],
];
/// Seed `tee_choice`: A (centre-to-end), H (band OD), E (band width). Also `elbow90_choice` A.
const TEE_A: [f64; 5] = [1.50, 2.25, 2.70, 3.08, 3.79];
const TEE_H: [f64; 5] = [1.771, 2.963, 3.589, 4.285, 5.401];
const TEE_E: [f64; 5] = [0.302, 0.422, 0.478, 0.548, 0.661];
/// Seed `elbow45_choice`: C (centre-to-end).
const ELBOW45_C: [f64; 5] = [1.12, 1.68, 1.95, 2.17, 2.61];
/// B16.5-1996 class 150: flange OD O and thickness C (seed silent).
const FLANGE_OD: [f64; 5] = [4.25, 6.00, 7.00, 7.50, 9.00];
const FLANGE_THICKNESS: [f64; 5] = [0.56, 0.75, 0.88, 0.94, 0.94];

/// The library: dimensions of every kind × size × schedule, and the compact catalogue index
/// that names an entry on the wire (`shared_types::samples::Part::kind`).
#[derive(Debug, Clone, Copy)]
pub struct Catalogue;

impl Catalogue {
    /// Number of entries; indices run 0 … LEN − 1.
    pub const LEN: u32 =
        (PartKind::ALL.len() * NominalSize::ALL.len() * Schedule::ALL.len()) as u32;

    /// The dimensions of one entry, SI.
    pub fn dimensions(kind: PartKind, size: NominalSize, schedule: Schedule) -> Dimensions {
        let row = size.row();
        let pipe_od = inch_to_m(PIPE_OD[row]);
        let wall = inch_to_m(WALL[schedule as usize][row]);
        let elbow = |angle: f64, center_to_end: f64| Form::Elbow {
            angle,
            center_to_end,
            bend_radius: center_to_end / (angle / 2.0).tan(),
        };
        let (outer_diameter, form) = match kind {
            PartKind::Pipe => (pipe_od, Form::Pipe),
            PartKind::Tee => (
                inch_to_m(TEE_H[row]),
                Form::Tee {
                    center_to_end: inch_to_m(TEE_A[row]),
                    band_width: inch_to_m(TEE_E[row]),
                },
            ),
            PartKind::Elbow90 => (
                pipe_od,
                elbow(std::f64::consts::FRAC_PI_2, inch_to_m(TEE_A[row])),
            ),
            PartKind::Elbow45 => (
                pipe_od,
                elbow(std::f64::consts::FRAC_PI_4, inch_to_m(ELBOW45_C[row])),
            ),
            PartKind::Flange => (
                inch_to_m(FLANGE_OD[row]),
                Form::Flange {
                    thickness: inch_to_m(FLANGE_THICKNESS[row]),
                },
            ),
        };
        Dimensions {
            outer_diameter,
            pipe_outer_diameter: pipe_od,
            wall,
            form,
        }
    }

    /// The entry's catalogue index: `(kind · sizes + size) · schedules + schedule`, each in
    /// its `ALL` order. The one place the wire numbering is defined; reordering or inserting
    /// a kind, size or schedule renumbers entries, so append only.
    pub const fn index(kind: PartKind, size: NominalSize, schedule: Schedule) -> u32 {
        ((kind as u32 * NominalSize::ALL.len() as u32) + size as u32) * Schedule::ALL.len() as u32
            + schedule as u32
    }

    /// The entry an index names.
    pub fn entry(index: u32) -> Result<(PartKind, NominalSize, Schedule), CatalogueError> {
        if index >= Self::LEN {
            return Err(CatalogueError::UnknownIndex(index));
        }
        let i = index as usize;
        let schedules = Schedule::ALL.len();
        let sizes = NominalSize::ALL.len();
        Ok((
            PartKind::ALL[i / (schedules * sizes)],
            NominalSize::ALL[(i / schedules) % sizes],
            Schedule::ALL[i % schedules],
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const IN: f64 = 0.0254;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn index_round_trips_for_every_entry_and_is_dense() {
        let mut seen = vec![false; Catalogue::LEN as usize];
        for kind in PartKind::ALL {
            for size in NominalSize::ALL {
                for schedule in Schedule::ALL {
                    let i = Catalogue::index(kind, size, schedule);
                    assert!(!seen[i as usize], "index {i} used twice");
                    seen[i as usize] = true;
                    assert_eq!(Catalogue::entry(i).unwrap(), (kind, size, schedule));
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(
            Catalogue::entry(Catalogue::LEN),
            Err(CatalogueError::UnknownIndex(Catalogue::LEN))
        );
    }

    #[test]
    fn wire_numbering_is_pinned() {
        // Other processes decode these numbers; a reorder must fail here first.
        use NominalSize::*;
        use Schedule::*;
        assert_eq!(Catalogue::index(PartKind::Pipe, Nps1, Sch40), 0);
        assert_eq!(Catalogue::index(PartKind::Pipe, Nps1, Sch80), 1);
        assert_eq!(Catalogue::index(PartKind::Pipe, Nps4, Sch80), 9);
        assert_eq!(Catalogue::index(PartKind::Tee, Nps3, Sch40), 16);
        assert_eq!(Catalogue::index(PartKind::Flange, Nps4, Sch80), 49);
        assert_eq!(Catalogue::LEN, 50);
    }

    #[test]
    fn seed_tee_and_elbow_tables() {
        // Appendix D2 tee_choice / elbow90_choice / elbow45_choice, case 1 … 5.
        let a = [1.50, 2.25, 2.70, 3.08, 3.79];
        let h = [1.771, 2.963, 3.589, 4.285, 5.401];
        let e = [0.302, 0.422, 0.478, 0.548, 0.661];
        let c = [1.12, 1.68, 1.95, 2.17, 2.61];
        let od = [1.315, 2.375, 2.875, 3.5, 4.5];
        for (i, size) in NominalSize::ALL.into_iter().enumerate() {
            let tee = Catalogue::dimensions(PartKind::Tee, size, Schedule::Sch40);
            assert!(close(tee.outer_diameter, h[i] * IN));
            let Form::Tee {
                center_to_end,
                band_width,
            } = tee.form
            else {
                panic!("tee form {:?}", tee.form)
            };
            assert!(close(center_to_end, a[i] * IN) && close(band_width, e[i] * IN));

            let e90 = Catalogue::dimensions(PartKind::Elbow90, size, Schedule::Sch40);
            let Form::Elbow {
                angle,
                center_to_end,
                bend_radius,
            } = e90.form
            else {
                panic!()
            };
            assert!(close(angle, std::f64::consts::FRAC_PI_2));
            // The seed calls elbow90(radius, a): bend radius = A.
            assert!(close(center_to_end, a[i] * IN) && close(bend_radius, a[i] * IN));
            assert!(close(e90.outer_diameter, od[i] * IN));

            let e45 = Catalogue::dimensions(PartKind::Elbow45, size, Schedule::Sch40);
            let Form::Elbow {
                angle,
                center_to_end,
                bend_radius,
            } = e45.form
            else {
                panic!()
            };
            assert!(close(angle, std::f64::consts::FRAC_PI_4));
            assert!(close(center_to_end, c[i] * IN));
            // The seed calls elbow45(radius, c * tan((90 - 22.5)/180 * M_PI)).
            let seed_r = c[i] * (67.5f64).to_radians().tan() * IN;
            assert!(
                (bend_radius - seed_r).abs() < 1e-9,
                "{bend_radius} vs {seed_r}"
            );
            assert!(close(e45.outer_diameter, od[i] * IN));
        }
    }

    #[test]
    fn pipe_od_is_the_real_od_not_the_nominal_size() {
        // Seed disagreement: pipe_choice draws radius = NPS/2 (diameter 1.0 in for NPS 1),
        // its comment and the elbow menus say 1.315 in. The library uses the real OD.
        let p = Catalogue::dimensions(PartKind::Pipe, NominalSize::Nps1, Schedule::Sch40);
        assert!(close(p.outer_diameter, 1.315 * IN));
        assert!(!close(p.outer_diameter, 1.0 * IN));
        for size in NominalSize::ALL {
            let pipe = Catalogue::dimensions(PartKind::Pipe, size, Schedule::Sch40);
            let elbow = Catalogue::dimensions(PartKind::Elbow90, size, Schedule::Sch40);
            assert!(close(pipe.outer_diameter, elbow.outer_diameter));
            assert!(pipe.outer_diameter > size.inches() * IN);
        }
    }

    #[test]
    fn seed_fittings_are_b16_3_not_b16_9() {
        // The seed's tee is a B16.3 class 150 screwed tee; B16.9 butt-weld tees are longer
        // from NPS 2 up. The seed is followed.
        let b16_9_tee = [1.50, 2.50, 3.00, 3.38, 4.12];
        for (i, size) in NominalSize::ALL.into_iter().enumerate() {
            let Form::Tee { center_to_end, .. } =
                Catalogue::dimensions(PartKind::Tee, size, Schedule::Sch40).form
            else {
                panic!()
            };
            assert_eq!(close(center_to_end, b16_9_tee[i] * IN), i == 0, "{size}");
        }
    }

    #[test]
    fn schedules_change_only_the_wall() {
        for kind in PartKind::ALL {
            for size in NominalSize::ALL {
                let s40 = Catalogue::dimensions(kind, size, Schedule::Sch40);
                let s80 = Catalogue::dimensions(kind, size, Schedule::Sch80);
                assert!(s80.wall > s40.wall);
                assert!(2.0 * s80.wall < s80.pipe_outer_diameter);
                assert_eq!(s40.outer_diameter, s80.outer_diameter);
                assert_eq!(s40.form, s80.form);
            }
        }
        let d = Catalogue::dimensions(PartKind::Pipe, NominalSize::Nps3, Schedule::Sch40);
        assert!(close(d.wall, 0.216 * IN));
    }

    #[test]
    fn flanges_come_from_b16_5() {
        let d = Catalogue::dimensions(PartKind::Flange, NominalSize::Nps4, Schedule::Sch40);
        assert!(close(d.outer_diameter, 9.0 * IN));
        assert_eq!(
            d.form,
            Form::Flange {
                thickness: 0.94 * IN
            }
        );
        for size in NominalSize::ALL {
            let f = Catalogue::dimensions(PartKind::Flange, size, Schedule::Sch40);
            assert!(f.outer_diameter >= 2.0 * f.pipe_outer_diameter);
        }
    }

    #[test]
    fn boundary_names_and_clear_errors() {
        assert_eq!(PartKind::parse("Elbow45"), Ok(PartKind::Elbow45));
        assert_eq!(NominalSize::from_inches(2.5), Ok(NominalSize::Nps2_5));
        assert_eq!(Schedule::from_number(80), Ok(Schedule::Sch80));
        let e = PartKind::parse("valve").unwrap_err().to_string();
        assert!(e.contains("\"valve\"") && e.contains("elbow90"), "{e}");
        let e = NominalSize::from_inches(1.5).unwrap_err().to_string();
        assert!(e.contains("1.5 in") && e.contains("2.5"), "{e}");
        let e = Schedule::from_number(160).unwrap_err().to_string();
        assert!(e.contains("160") && e.contains("40, 80"), "{e}");
    }
}
