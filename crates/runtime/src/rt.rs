//! Real-time setup for a process's time-critical thread: memory locking, CPU pinning and
//! SCHED_FIFO, each refused setting reported as one warning so the process carries on without
//! it (a developer's machine may not permit them; the lab host's units do).

use serde::Deserialize;

/// The `[realtime]` table of a config file.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority 1–99; 0 keeps the default scheduler.
    pub fifo_priority: i32,
    /// CPU to pin the thread to; negative = no affinity.
    pub cpu: i32,
    /// Lock all memory (no page faults in the cycle).
    pub mlockall: bool,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            fifo_priority: 0,
            cpu: -1,
            mlockall: false,
        }
    }
}

/// A `[realtime]` value [`RealtimeConfig::check`] refuses; the message names the key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RealtimeError {
    /// `fifo_priority` outside 0 (off) and 1–99: the value given.
    #[error("realtime.fifo_priority must be 0 (off) or 1–99, got {0}")]
    FifoPriority(i32),
}

impl RealtimeConfig {
    /// Checks the values; the error names the key (`realtime.fifo_priority`).
    pub fn check(&self) -> Result<(), RealtimeError> {
        if !(0..=99).contains(&self.fifo_priority) {
            return Err(RealtimeError::FifoPriority(self.fifo_priority));
        }
        Ok(())
    }

    /// Applies what the config asks for to the calling thread (and, for `mlockall`, the
    /// process); returns one warning per thing the OS refused.
    pub fn apply(&self) -> Vec<String> {
        let mut warnings = Vec::new();
        if self.mlockall {
            use nix::sys::mman::{mlockall, MlockAllFlags};
            if let Err(e) = mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
                warnings.push(format!(
                    "mlockall refused ({e}): page faults may delay cycles"
                ));
            }
        }
        if self.cpu >= 0 {
            let mut set = nix::sched::CpuSet::new();
            let pinned = set
                .set(self.cpu as usize)
                .and_then(|_| nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set));
            if let Err(e) = pinned {
                warnings.push(format!(
                    "CPU affinity to CPU {} refused ({e}): running unpinned",
                    self.cpu
                ));
            }
        }
        if self.fifo_priority > 0 {
            let param = nix::libc::sched_param {
                sched_priority: self.fifo_priority,
            };
            // SAFETY: plain syscall on the calling thread with a valid parameter block.
            let rc = unsafe { nix::libc::sched_setscheduler(0, nix::libc::SCHED_FIFO, &param) };
            if rc != 0 {
                let e = nix::errno::Errno::last();
                warnings.push(format!(
                    "SCHED_FIFO priority {} refused ({e}): running with the normal scheduler",
                    self.fifo_priority
                ));
            }
        }
        warnings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_setting_gives_one_clear_warning_and_the_rest_still_applies() {
        // No machine has CPU 4000: affinity is refused, the thread runs on unpinned.
        let cfg = RealtimeConfig {
            fifo_priority: 0,
            cpu: 4000,
            mlockall: false,
        };
        let w = cfg.apply();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("CPU 4000") && w[0].contains("unpinned"),
            "{}",
            w[0]
        );
        assert!(RealtimeConfig::default().apply().is_empty());
    }

    #[test]
    fn priorities_outside_1_to_99_are_refused_by_name() {
        for bad in [-1, 100, 120] {
            let e = RealtimeConfig {
                fifo_priority: bad,
                ..Default::default()
            }
            .check()
            .unwrap_err();
            assert_eq!(e, RealtimeError::FifoPriority(bad));
            let e = e.to_string();
            assert!(
                e.contains("realtime.fifo_priority") && e.contains(&bad.to_string()),
                "{e}"
            );
        }
        assert!(RealtimeConfig::default().check().is_ok());
    }
}
