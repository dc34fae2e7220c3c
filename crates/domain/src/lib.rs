//! The plain HMCTR domain definitions: what the math crates (`hmctr-plan`, `hmctr-parts`,
//! `hmctr-assist`) and the contract (`shared_types`) both need, without the IPC engine.
//!
//! - [`units`]: conversions at the file and wire boundaries (inside, everything is SI);
//! - [`assist_fn`]: the assist function bits;
//! - [`AssistPhase`]: the phase of a position assist, and [`PhaseAxis`] with
//!   [`phase_progress`]: what it is waiting for, in the words the operator reads;
//! - [`AssistDefinition`]: an assist definition as the assist math reads it.
//!
//! This crate has no dependencies, and must not gain iceoryx2: `shared_types` depends on it
//! and re-exports these items, so a process sees one type; the zero-copy samples and their
//! conversions (`From<&shared_types::AssistConfig> for AssistDefinition`) live there.
//! `tests/math_without_ipc.rs` checks that no math crate reaches iceoryx2.

pub mod units;

/// Defines a `#[repr(u8)]` enumeration that travels as a `u8`: `ALL`, `from_u8` (decoding,
/// never transmuting: a peer is not trusted to write a valid Rust enum), `as_u8`, `name`.
/// One definition for this crate's enumerations and `shared_types`' wire enumerations.
#[doc(hidden)]
#[macro_export]
macro_rules! wire_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $n:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum $name { $($(#[$vm])* $v = $n),+ }
        impl $name {
            /// Every value, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$v),+];
            /// Decodes a wire byte; `None` for a value this build does not know.
            pub const fn from_u8(v: u8) -> Option<Self> {
                match v { $($n => Some($name::$v),)+ _ => None }
            }
            /// The wire byte.
            pub const fn as_u8(self) -> u8 { self as u8 }
            /// The name operators see.
            pub const fn name(self) -> &'static str {
                match self { $($name::$v => stringify!($v)),+ }
            }
        }
    };
}

wire_enum!(
    /// The phase of a position assist (seed 2.4.1).
    AssistPhase { Off = 0, Approach = 1, Align = 2, Task = 3 }
);

wire_enum!(
    /// What a position assist's phase waits for (`AssistedTwist::phase_axis`): the approach,
    /// the tool's distance to the plane or line (m); the alignment, the angle being turned
    /// (rad), in the seed's order roll, pitch, yaw. `None` in the task phase and without a
    /// plane or line.
    PhaseAxis { None = 0, Distance = 1, Roll = 2, Pitch = 3, Yaw = 4 }
);

/// The operator's line for a phase that waits: `APPROACH 42.0 mm > 5.0 mm`,
/// `ALIGN pitch 7.3° > 3.4°`; the phase's name alone when it waits for nothing (`TASK`).
/// `error` and `tolerance` are in the axis's SI unit (m or rad).
pub fn phase_progress(phase: AssistPhase, axis: PhaseAxis, error: f64, tolerance: f64) -> String {
    let name = phase.name().to_uppercase();
    match axis {
        PhaseAxis::None => name,
        PhaseAxis::Distance => format!("{name} {:.1} mm > {:.1} mm", error * 1e3, tolerance * 1e3),
        angle => format!(
            "{name} {} {:.1}° > {:.1}°",
            angle.name().to_lowercase(),
            units::rad_to_deg(error),
            units::rad_to_deg(tolerance)
        ),
    }
}

/// Bits of the assist functions (`AssistedTwist::active`, `AssistConfig::functions`,
/// [`AssistDefinition::functions`]).
pub mod assist_fn {
    pub const FORCE: u8 = 1 << 0;
    pub const PLANAR: u8 = 1 << 1;
    pub const LINEAR: u8 = 1 << 2;
    pub const VELOCITY: u8 = 1 << 3;

    /// Each bit and the name an operator reads, in the seed's order of application.
    pub const NAMES: [(u8, &str); 4] = [
        (FORCE, "force"),
        (PLANAR, "planar"),
        (LINEAR, "linear"),
        (VELOCITY, "velocity"),
    ];

    /// The names of the bits set in `bits`.
    pub fn list(bits: u8) -> impl Iterator<Item = &'static str> {
        NAMES
            .into_iter()
            .filter(move |(bit, _)| bits & bit != 0)
            .map(|(_, n)| n)
    }

    /// `planar+velocity`; `none` for no bit. Unknown bits are named by their value.
    pub fn names(bits: u8) -> String {
        let mut s: Vec<String> = list(bits).map(str::to_string).collect();
        let unknown = bits & !NAMES.iter().fold(0, |a, (b, _)| a | b);
        if unknown != 0 {
            s.push(format!("{unknown:#04x}"));
        }
        if s.is_empty() {
            "none".into()
        } else {
            s.join("+")
        }
    }
}

/// The six axes of a force-assist reference, `[fx fy fz mx my mz]` in the constraint frame,
/// as bits of [`AssistDefinition::force_axes`]: which axes force assist scales.
pub mod force_axis {
    /// The axes' names, bit i for name i.
    pub const NAMES: [&str; 6] = ["fx", "fy", "fz", "mx", "my", "mz"];

    /// Every axis: the seed's force assist (§2.4.3.1), where a zero reference means "keep
    /// this force at zero".
    pub const ALL: u8 = 0x3f;

    /// `fz+mx`; `all` for every axis, `none` for none.
    pub fn names(bits: u8) -> String {
        match bits & ALL {
            ALL => "all".into(),
            0 => "none".into(),
            b => NAMES
                .iter()
                .enumerate()
                .filter(|(i, _)| b & (1 << i) != 0)
                .map(|(_, n)| *n)
                .collect::<Vec<_>>()
                .join("+"),
        }
    }

    /// The bit of one axis name.
    pub fn bit(name: &str) -> Option<u8> {
        NAMES.iter().position(|n| *n == name).map(|i| 1 << i)
    }
}

/// An assist definition as the assist math reads it (`hmctr_assist::AssistChain`): the
/// fields of the `hmctr/assist/config` sample without its header and padding. SI units,
/// world frame. `Default` is all zeros, like the sample's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AssistDefinition {
    /// [`assist_fn`] bits; 0 = no assist.
    pub functions: u8,
    /// Goal point GP (planar) or task location (velocity), m.
    pub goal: [f64; 3],
    /// PP1 (planar) or LP1 (linear), m.
    pub p1: [f64; 3],
    /// PP2 (planar) or LP2 (linear), m.
    pub p2: [f64; 3],
    /// Reference wrench in the constraint frame (force assist), N and N·m.
    pub reference_wrench: [f64; 6],
    /// [`force_axis`] bits: the axes force assist scales (a zero reference on one of them
    /// holds that force at zero); the others it leaves alone. A plan's definition that
    /// names none gets [`force_axis::ALL`], as the seed.
    pub force_axes: u8,
    /// Velocity assist safe distance, m.
    pub safe_distance: f64,
    /// Scale of the constrained linear axes (seed: 0.1).
    pub linear_scale: f64,
    /// Scale of the constrained rotations (seed: 0.1).
    pub angular_scale: f64,
    /// Position accuracy of the approach phase, m.
    pub position_accuracy: f64,
    /// Rotation accuracy of the alignment phase, rad (seed: 0.06).
    pub rotation_accuracy: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assist_bits_are_distinct_and_phases_decode_only_known_values() {
        let bits = [
            assist_fn::FORCE,
            assist_fn::PLANAR,
            assist_fn::LINEAR,
            assist_fn::VELOCITY,
        ];
        assert_eq!(bits.iter().fold(0, |a, b| a | b).count_ones(), 4);
        for p in AssistPhase::ALL {
            assert_eq!(AssistPhase::from_u8(p.as_u8()), Some(*p));
        }
        assert_eq!(AssistPhase::from_u8(4), None);
        assert_eq!(AssistPhase::Task.name(), "Task");
    }

    #[test]
    fn function_bits_read_as_names() {
        assert_eq!(assist_fn::names(0), "none");
        assert_eq!(
            assist_fn::names(assist_fn::PLANAR | assist_fn::VELOCITY),
            "planar+velocity"
        );
        assert_eq!(assist_fn::names(assist_fn::FORCE | 0x40), "force+0x40");
    }

    #[test]
    fn a_waiting_phase_says_what_it_waits_for_in_mm_and_degrees() {
        assert_eq!(
            phase_progress(AssistPhase::Align, PhaseAxis::Pitch, 0.1274, 0.0593),
            "ALIGN pitch 7.3° > 3.4°"
        );
        assert_eq!(
            phase_progress(AssistPhase::Approach, PhaseAxis::Distance, 0.042, 0.005),
            "APPROACH 42.0 mm > 5.0 mm"
        );
        assert_eq!(
            phase_progress(AssistPhase::Task, PhaseAxis::None, 0.0, 0.0),
            "TASK"
        );
    }
}
