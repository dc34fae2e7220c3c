//! The HMCTR contract: every sample that crosses a process boundary, defined once.
//!
//! Like PX4's uORB topic definitions, this crate is the only place a topic's layout, name and
//! quality of service are written. Processes meet only through these types (via `hmctr-ipc`).
//!
//! # Conventions
//! - Every sample is `#[repr(C)]`, fixed size, [`ZeroCopySend`], with explicit padding, and
//!   starts with `seq: u64` (per publisher, from 1) and `stamp_ns: u64` (CLOCK_MONOTONIC).
//! - Units are SI: metres, radians, seconds, newtons, newton-metres. The seed's mm, inches and
//!   degrees exist only at file and wire boundaries.
//! - Vectors are in the world (slave base mount) frame unless a field says otherwise. A twist
//!   is `[vx, vy, vz, wx, wy, wz]`, a wrench `[fx, fy, fz, mx, my, mz]`, a quaternion
//!   `[x, y, z, w]`.
//! - Enumerations travel as `u8` and are decoded with `from_u8`, never transmuted: a peer
//!   process is not trusted to write a valid Rust enum into shared memory.
//! - The iceoryx2 type name carries a layout version (`hmctr.ServoState.v2`). iceoryx2 compares
//!   name, size and alignment when a service is opened, so an old and a new process refuse to
//!   meet. [`LAYOUTS`] pins each version's size: changing a struct without bumping its version
//!   fails the `layout_is_pinned` test.

pub use iceoryx2::prelude::{PlacementDefault, ZeroCopySend};

mod samples;
mod topics;
/// Conversions at the file and wire boundaries (defined in `hmctr-domain`).
pub use hmctr_domain::units;

pub use samples::*;
pub use topics::*;

/// The current CLOCK_MONOTONIC time in nanoseconds: the time base of every `stamp_ns`.
pub fn monotonic_ns() -> u64 {
    // CLOCK_MONOTONIC cannot fail on Linux; a zero stamp would read as "very old", never as fresh.
    nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}
