//! Helpers for cross-process tests: unique lab instances, child processes that are killed when
//! the test ends, and waiting for a line a child prints.

use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

/// A fresh `HMCTR_INSTANCE` value so concurrent tests never share iceoryx2 services.
pub fn unique_instance(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let tag: String = tag.chars().filter(char::is_ascii_alphanumeric).take(8).collect();
    format!("t{}{}{}", tag, std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

/// A child process that is SIGKILLed when dropped (a failing test leaves nothing behind).
pub struct Proc {
    pub name: String,
    child: Child,
    lines: Option<mpsc::Receiver<String>>,
    seen: Vec<String>,
}

impl Proc {
    /// Starts `cmd` with its stdout captured line by line.
    pub fn spawn(name: &str, mut cmd: Command) -> Proc {
        cmd.stdout(Stdio::piped()).stdin(Stdio::null());
        let mut child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let stdout: ChildStdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc {
            name: name.into(),
            child,
            lines: Some(rx),
            seen: Vec::new(),
        }
    }

    pub fn pid(&self) -> Pid {
        Pid::from_raw(self.child.id() as i32)
    }

    /// Waits for a stdout line starting with `prefix`; returns it.
    pub fn wait_line(&mut self, prefix: &str, timeout: Duration) -> String {
        let rx = self.lines.as_ref().expect("stdout captured");
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(_) => panic!("{}: no line starting with {prefix:?} within {timeout:?}", self.name),
            }
        }
    }

    /// Every stdout line received so far.
    pub fn lines_so_far(&mut self) -> Vec<String> {
        if let Some(rx) = &self.lines {
            self.seen.extend(rx.try_iter());
        }
        self.seen.clone()
    }

    pub fn signal(&self, sig: Signal) {
        let _ = kill(self.pid(), sig);
    }

    /// Waits for the process to exit; returns its exit code (None if killed by a signal).
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status.code();
            }
            if std::time::Instant::now() > deadline {
                panic!("{} did not exit within {timeout:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A deterministic byte pattern for contract tests: byte `i` of the sample of topic `topic`.
pub fn pattern_byte(topic: usize, i: usize) -> u8 {
    let mut x = (topic as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i as u64);
    x ^= x >> 29;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    (x >> 32) as u8
}

/// Overwrites every byte of `v` after the 16-byte header (`seq`, `stamp_ns`) with the pattern.
///
/// # Safety
/// Every sample type of `shared_types` is plain old data with explicit padding: any byte
/// pattern is a valid value (enums travel as u8).
pub unsafe fn fill_pattern<T>(v: &mut T, topic: usize) {
    let bytes = core::slice::from_raw_parts_mut(v as *mut T as *mut u8, core::mem::size_of::<T>());
    for (i, b) in bytes.iter_mut().enumerate().skip(16) {
        *b = pattern_byte(topic, i);
    }
}

/// Whether `v` carries exactly the pattern of [`fill_pattern`].
pub fn has_pattern<T>(v: &T, topic: usize) -> bool {
    // SAFETY: reading the bytes of a plain-old-data value.
    let bytes =
        unsafe { core::slice::from_raw_parts(v as *const T as *const u8, core::mem::size_of::<T>()) };
    bytes.iter().enumerate().skip(16).all(|(i, b)| *b == pattern_byte(topic, i))
}

/// Calls `$m!(index, Type)` for every topic type, in `shared_types::topic_table` order.
#[macro_export]
macro_rules! for_each_topic {
    ($m:ident) => {
        $m!(0, shared_types::MasterState);
        $m!(1, shared_types::AssistedTwist);
        $m!(2, shared_types::AssistConfig);
        $m!(3, shared_types::ExecutiveMode);
        $m!(4, shared_types::Segment);
        $m!(5, shared_types::ServoState);
        $m!(6, shared_types::EstopRequest);
        $m!(7, shared_types::SensorHeadState);
        $m!(8, shared_types::StereoFrame);
        $m!(9, shared_types::PartList);
    };
}
