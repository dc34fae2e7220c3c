//! A camera behind a stream socket: the capture interface a camera process (the simulated
//! head's renderer, or a site's adapter for its frame grabber) serves, and the
//! [`StreamCamera`] the sensor-head service opens like a device.
//!
//! The Bumblebee is triggered by software (seed 4.1.5: the camera grabs on demand at up to
//! 30 Hz), so the protocol is a trigger and its pair, one at a time, on a Unix stream socket:
//!
//! ```text
//! client → camera   "TRIG"                                      4 bytes
//! camera → client   "PAIR" version:u16 0:u16 width:u32 height:u32
//!                   frame:u64 stamp_ns:u64                      32 bytes, little endian
//!                   left image, then right image                width × height bytes each
//!              or   "FAIL" length:u32 message                   8 + length bytes (UTF-8)
//! ```
//!
//! `stamp_ns` is CLOCK_MONOTONIC at exposure. A camera that cannot take a pair says why with
//! `FAIL` and stays connected. Every read and write is bounded by a timeout; after any error
//! the client drops the connection and the next capture connects again, so a camera process
//! that restarts is picked up without restarting the service.

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::source::{check_buffers, CaptureError, CaptureInfo, StereoSource};

/// The trigger a client sends.
pub const TRIGGER: [u8; 4] = *b"TRIG";
const PAIR: [u8; 4] = *b"PAIR";
const FAIL: [u8; 4] = *b"FAIL";
/// Protocol version in every `PAIR` header.
pub const VERSION: u16 = 1;
/// Bytes of a `PAIR` header.
pub const HEADER_BYTES: usize = 32;
/// Longest `FAIL` message read; a longer one is a protocol error.
const MAX_MESSAGE: usize = 4096;

/// What went wrong on the camera stream.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamProblem {
    #[error("cannot connect: {0}")]
    Connect(String),
    #[error("{0}")]
    Io(String),
    #[error("no pair within {0:?}")]
    Timeout(Duration),
    #[error("not a camera stream (header starts {0:?})")]
    Protocol([u8; 4]),
    #[error("protocol version {0}, this build speaks {VERSION}")]
    Version(u16),
    #[error("the camera sends {got_w}×{got_h} images, expected {want_w}×{want_h}")]
    Size {
        got_w: u32,
        got_h: u32,
        want_w: usize,
        want_h: usize,
    },
    /// The camera answered the trigger with `FAIL`: its reason.
    #[error("the camera could not take a pair: {0}")]
    Camera(String),
}

/// The header of one pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairHeader {
    pub width: u32,
    pub height: u32,
    pub frame: u64,
    pub stamp_ns: u64,
}

impl PairHeader {
    pub fn encode(&self) -> [u8; HEADER_BYTES] {
        let mut b = [0u8; HEADER_BYTES];
        b[0..4].copy_from_slice(&PAIR);
        b[4..6].copy_from_slice(&VERSION.to_le_bytes());
        b[8..12].copy_from_slice(&self.width.to_le_bytes());
        b[12..16].copy_from_slice(&self.height.to_le_bytes());
        b[16..24].copy_from_slice(&self.frame.to_le_bytes());
        b[24..32].copy_from_slice(&self.stamp_ns.to_le_bytes());
        b
    }

    fn decode(b: &[u8; HEADER_BYTES]) -> Result<Self, StreamProblem> {
        let version = u16::from_le_bytes([b[4], b[5]]);
        if version != VERSION {
            return Err(StreamProblem::Version(version));
        }
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let u64_at = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&b[i..i + 8]);
            u64::from_le_bytes(w)
        };
        Ok(Self {
            width: u32_at(8),
            height: u32_at(12),
            frame: u64_at(16),
            stamp_ns: u64_at(24),
        })
    }
}

/// The camera side's answer to a trigger that cannot be served: `FAIL` and the reason.
pub fn encode_failure(message: &str) -> Vec<u8> {
    let text = &message.as_bytes()[..message.len().min(MAX_MESSAGE)];
    let mut b = Vec::with_capacity(8 + text.len());
    b.extend_from_slice(&FAIL);
    b.extend_from_slice(&(text.len() as u32).to_le_bytes());
    b.extend_from_slice(text);
    b
}

/// A [`StereoSource`] reading pairs from a camera process's socket.
#[derive(Debug)]
pub struct StreamCamera {
    path: PathBuf,
    width: usize,
    height: usize,
    timeout: Duration,
    stream: Option<UnixStream>,
}

impl StreamCamera {
    /// A camera at `path` sending `width` × `height` images; each capture waits at most
    /// `timeout` for its pair. Nothing is connected until the first capture.
    pub fn new(path: impl AsRef<Path>, width: usize, height: usize, timeout: Duration) -> Self {
        Self {
            path: path.as_ref().to_path_buf(),
            width,
            height,
            timeout,
            stream: None,
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn connected(&mut self) -> Result<&mut UnixStream, StreamProblem> {
        if self.stream.is_none() {
            let s = UnixStream::connect(&self.path)
                .map_err(|e| StreamProblem::Connect(e.to_string()))?;
            let io = |e: std::io::Error| StreamProblem::Io(e.to_string());
            s.set_read_timeout(Some(self.timeout)).map_err(io)?;
            s.set_write_timeout(Some(self.timeout)).map_err(io)?;
            self.stream = Some(s);
        }
        // Just set when it was None.
        self.stream
            .as_mut()
            .ok_or_else(|| StreamProblem::Io("not connected".into()))
    }

    fn exchange(&mut self, left: &mut [u8], right: &mut [u8]) -> Result<PairHeader, StreamProblem> {
        let (want_w, want_h, timeout) = (self.width, self.height, self.timeout);
        let s = self.connected()?;
        let io = |e: std::io::Error| match e.kind() {
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
                StreamProblem::Timeout(timeout)
            }
            _ => StreamProblem::Io(e.to_string()),
        };
        s.write_all(&TRIGGER).map_err(io)?;
        let mut head = [0u8; HEADER_BYTES];
        s.read_exact(&mut head[..8]).map_err(io)?;
        let magic = [head[0], head[1], head[2], head[3]];
        if magic == FAIL {
            let n = u32::from_le_bytes([head[4], head[5], head[6], head[7]]) as usize;
            if n > MAX_MESSAGE {
                return Err(StreamProblem::Protocol(magic));
            }
            let mut text = vec![0u8; n];
            s.read_exact(&mut text).map_err(io)?;
            return Err(StreamProblem::Camera(
                String::from_utf8_lossy(&text).into_owned(),
            ));
        }
        if magic != PAIR {
            return Err(StreamProblem::Protocol(magic));
        }
        s.read_exact(&mut head[8..]).map_err(io)?;
        let h = PairHeader::decode(&head)?;
        if h.width as usize != want_w || h.height as usize != want_h {
            return Err(StreamProblem::Size {
                got_w: h.width,
                got_h: h.height,
                want_w,
                want_h,
            });
        }
        s.read_exact(left).map_err(io)?;
        s.read_exact(right).map_err(io)?;
        Ok(h)
    }
}

impl StereoSource for StreamCamera {
    fn capture(&mut self, left: &mut [u8], right: &mut [u8]) -> Result<CaptureInfo, CaptureError> {
        check_buffers(left, right, self.width * self.height)?;
        match self.exchange(left, right) {
            Ok(h) => Ok(CaptureInfo {
                frame: h.frame,
                stamp_ns: h.stamp_ns,
            }),
            Err(problem) => {
                // A FAIL leaves the stream in step; anything else may not have.
                if !matches!(problem, StreamProblem::Camera(_)) {
                    self.stream = None;
                }
                Err(CaptureError::Stream {
                    path: self.path.clone(),
                    problem,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::net::UnixListener;

    fn socket(tag: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("hmctr-stream-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_file(&p);
        p
    }

    /// A camera that answers `answers` triggers with the given bytes, one connection.
    fn camera(path: &Path, answers: Vec<Vec<u8>>) -> std::thread::JoinHandle<()> {
        let listener = UnixListener::bind(path).unwrap();
        std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            for a in answers {
                let mut t = [0u8; 4];
                if s.read_exact(&mut t).is_err() {
                    return;
                }
                assert_eq!(t, TRIGGER);
                let _ = s.write_all(&a);
            }
        })
    }

    fn pair(w: u32, h: u32, frame: u64, fill: u8) -> Vec<u8> {
        let mut b = PairHeader {
            width: w,
            height: h,
            frame,
            stamp_ns: 77,
        }
        .encode()
        .to_vec();
        b.extend(std::iter::repeat_n(fill, (w * h) as usize));
        b.extend(std::iter::repeat_n(fill + 1, (w * h) as usize));
        b
    }

    #[test]
    fn pairs_failures_and_protocol_errors() {
        let path = socket("pairs");
        let t = camera(
            &path,
            vec![
                pair(4, 2, 9, 5),
                encode_failure("lens cap on"),
                pair(4, 2, 10, 7),
                pair(3, 2, 11, 1),
            ],
        );
        let mut cam = StreamCamera::new(&path, 4, 2, Duration::from_secs(5));
        let (mut l, mut r) = ([0u8; 8], [0u8; 8]);
        let info = cam.capture(&mut l, &mut r).unwrap();
        assert_eq!((info.frame, info.stamp_ns, l[0], r[7]), (9, 77, 5, 6));
        let e = cam.capture(&mut l, &mut r).unwrap_err().to_string();
        assert!(e.contains("lens cap on"), "{e}");
        // Still in step after a FAIL.
        assert_eq!(cam.capture(&mut l, &mut r).unwrap().frame, 10);
        let e = cam.capture(&mut l, &mut r).unwrap_err().to_string();
        assert!(e.contains("3×2 images, expected 4×2"), "{e}");
        // Wrong buffers are refused before anything is sent.
        let e = cam.capture(&mut l[..7], &mut r).unwrap_err();
        assert!(matches!(e, CaptureError::Buffer { .. }), "{e}");
        t.join().unwrap();
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_silent_camera_times_out_and_a_missing_one_is_named() {
        let path = socket("silent");
        let listener = UnixListener::bind(&path).unwrap();
        let mut cam = StreamCamera::new(&path, 4, 2, Duration::from_millis(100));
        let (mut l, mut r) = ([0u8; 8], [0u8; 8]);
        let e = cam.capture(&mut l, &mut r).unwrap_err().to_string();
        assert!(e.contains("no pair within"), "{e}");
        drop(listener);
        let _ = std::fs::remove_file(&path);
        let e = cam.capture(&mut l, &mut r).unwrap_err().to_string();
        assert!(
            e.contains("cannot connect") && e.contains("hmctr-stream-silent"),
            "{e}"
        );
    }

    #[test]
    fn garbage_is_a_protocol_error() {
        let path = socket("garbage");
        let t = camera(&path, vec![b"HTTP/1.1 200 OK\r\n\r\n".to_vec()]);
        let mut cam = StreamCamera::new(&path, 4, 2, Duration::from_secs(5));
        let (mut l, mut r) = ([0u8; 8], [0u8; 8]);
        let e = cam.capture(&mut l, &mut r).unwrap_err().to_string();
        assert!(e.contains("not a camera stream"), "{e}");
        t.join().unwrap();
        let _ = std::fs::remove_file(&path);
    }
}
