//! The plain HMCTR domain definitions: what the math crates (`hmctr-plan`, `hmctr-parts`,
//! `hmctr-assist`) and the contract (`shared_types`) both need, without the IPC engine.
//!
//! - [`units`]: conversions at the file and wire boundaries (inside, everything is SI);
//! - [`assist_fn`]: the assist function bits;
//! - [`AssistPhase`]: the phase of a position assist;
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

/// Bits of the assist functions (`AssistedTwist::active`, `AssistConfig::functions`,
/// [`AssistDefinition::functions`]).
pub mod assist_fn {
    pub const FORCE: u8 = 1 << 0;
    pub const PLANAR: u8 = 1 << 1;
    pub const LINEAR: u8 = 1 << 2;
    pub const VELOCITY: u8 = 1 << 3;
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
}
