//! The capture interface every backend (simulator, image files, a real camera) implements.

use std::path::PathBuf;

use crate::file::FileProblem;

/// One stereo pair taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaptureInfo {
    /// The source's number of this pair: the simulator counts from 0, a file source gives
    /// the `NNNN` of the files.
    pub frame: u64,
    /// CLOCK_MONOTONIC at exposure, ns.
    pub stamp_ns: u64,
}

/// Why no pair was captured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CaptureError {
    /// A caller buffer does not have the image's size.
    #[error("{which} image buffer has {len} bytes, expected {expected}")]
    Buffer {
        which: &'static str,
        len: usize,
        expected: usize,
    },
    /// An image file or directory cannot be used: which one and what is wrong.
    #[error("{}: {problem}", path.display())]
    File { path: PathBuf, problem: FileProblem },
    /// A file source set to play once has delivered its last pair.
    #[error("the image sequence ended after {pairs} pairs")]
    Ended { pairs: usize },
    /// A camera behind a socket did not deliver: which socket and why.
    #[error("camera {}: {problem}", path.display())]
    Stream {
        path: PathBuf,
        problem: crate::stream::StreamProblem,
    },
}

/// A stereo camera. `capture` writes the left and right images (row-major, 8-bit grey, top
/// row first) into the caller's buffers of exactly width × height bytes — the service hands
/// it a loaned shared-memory sample, so nothing is copied or allocated per frame.
pub trait StereoSource {
    /// Takes one pair.
    fn capture(&mut self, left: &mut [u8], right: &mut [u8]) -> Result<CaptureInfo, CaptureError>;
}

pub(crate) fn check_buffers(
    left: &[u8],
    right: &[u8],
    expected: usize,
) -> Result<(), CaptureError> {
    for (which, len) in [("left", left.len()), ("right", right.len())] {
        if len != expected {
            return Err(CaptureError::Buffer {
                which,
                len,
                expected,
            });
        }
    }
    Ok(())
}

/// CLOCK_MONOTONIC now, ns (the system's time base for every stamp).
pub fn now_ns() -> u64 {
    // Cannot fail on Linux; 0 would read as "very old", never as fresh.
    nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}
