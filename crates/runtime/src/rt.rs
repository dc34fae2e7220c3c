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
    /// SCHED_FIFO priority for the kernel's unbound workers, which carry every serial byte
    /// ([`boost_kernel_workers`]); 0 leaves them alone. Below `fifo_priority`.
    pub kernel_workers_priority: i32,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            fifo_priority: 0,
            cpu: -1,
            mlockall: false,
            kernel_workers_priority: 0,
        }
    }
}

/// A `[realtime]` value [`RealtimeConfig::check`] refuses; the message names the key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RealtimeError {
    /// `fifo_priority` outside 0 (off) and 1–99: the value given.
    #[error("realtime.fifo_priority must be 0 (off) or 1–99, got {0}")]
    FifoPriority(i32),
    /// `kernel_workers_priority` outside 0 and 1–99, or not below `fifo_priority`.
    #[error(
        "realtime.kernel_workers_priority must be 0 (off) or 1–99 and below realtime.fifo_priority ({fifo}), got {workers}"
    )]
    KernelWorkersPriority { workers: i32, fifo: i32 },
}

impl RealtimeConfig {
    /// Checks the values; the error names the key (`realtime.fifo_priority`).
    pub fn check(&self) -> Result<(), RealtimeError> {
        if !(0..=99).contains(&self.fifo_priority) {
            return Err(RealtimeError::FifoPriority(self.fifo_priority));
        }
        let w = self.kernel_workers_priority;
        let below = self.fifo_priority == 0 || w < self.fifo_priority;
        if !(0..=99).contains(&w) || (w > 0 && !below) {
            return Err(RealtimeError::KernelWorkersPriority {
                workers: w,
                fifo: self.fifo_priority,
            });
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

/// What one [`boost_kernel_workers`] pass did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct KernelWorkers {
    /// Workers found at a lower priority and raised.
    pub boosted: usize,
    /// Workers already at the priority or above.
    pub already: usize,
    /// Workers the OS would not let this process raise (no CAP_SYS_NICE).
    pub refused: usize,
}

/// Whether a kernel thread named `comm` is a worker of an unbound workqueue pool
/// (`kworker/u8:3-events_unbound`, `kworker/u9:0`).
pub fn is_unbound_kernel_worker(comm: &str) -> bool {
    comm.strip_prefix("kworker/u")
        .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_digit()))
}

/// Raises the kernel's unbound workqueue workers to SCHED_FIFO `priority`.
///
/// Why: on a kernel without PREEMPT_RT, every tty — a UART as much as the lab's ptys — hands
/// the bytes it receives to the line discipline in a work item on the unbound workqueue
/// (`tty_flip_buffer_push` → `flush_to_ldisc`), run by `kworker/u*` threads at normal priority.
/// A CPU hog at normal priority delays those threads by tens of milliseconds, and the arm
/// link's frames with them, however high the servo's own priority (measured on the 2-core lab
/// VM: 16 link losses in 25 s with a spinning process on each core and builds beside them;
/// none with the workers at SCHED_FIFO 60; scripts/bench-link-hog.sh). The pool starts new workers when it needs them, so call this again now and
/// then (the servo's supervisor does, every second).
pub fn boost_kernel_workers(priority: i32) -> KernelWorkers {
    let mut out = KernelWorkers::default();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let comm = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default();
        if !is_unbound_kernel_worker(comm.trim()) {
            continue;
        }
        let mut param = nix::libc::sched_param { sched_priority: 0 };
        // SAFETY: plain syscalls on a pid with a valid parameter block; a pid that has gone
        // meanwhile gives ESRCH, which counts as nothing done.
        let policy = unsafe { nix::libc::sched_getscheduler(pid) };
        let got = unsafe { nix::libc::sched_getparam(pid, &mut param) };
        if got == 0 && policy == nix::libc::SCHED_FIFO && param.sched_priority >= priority {
            out.already += 1;
            continue;
        }
        let param = nix::libc::sched_param {
            sched_priority: priority,
        };
        if unsafe { nix::libc::sched_setscheduler(pid, nix::libc::SCHED_FIFO, &param) } == 0 {
            out.boosted += 1;
        } else if nix::errno::Errno::last() != nix::errno::Errno::ESRCH {
            out.refused += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_setting_gives_one_clear_warning_and_the_rest_still_applies() {
        // No machine has CPU 4000: affinity is refused, the thread runs on unpinned.
        let cfg = RealtimeConfig {
            cpu: 4000,
            ..Default::default()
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
    fn unbound_kernel_workers_are_told_from_other_threads_by_name() {
        for w in [
            "kworker/u8:3-events_unbound",
            "kworker/u9:0",
            "kworker/u8:1",
        ] {
            assert!(is_unbound_kernel_worker(w), "{w}");
        }
        for other in [
            "kworker/1:2-events",
            "kworker/R-rcu_gp",
            "hmctr-servo",
            "kworker/usb",
        ] {
            assert!(!is_unbound_kernel_worker(other), "{other}");
        }
    }

    #[test]
    fn kernel_workers_must_stay_below_the_servo() {
        let cfg = |fifo, workers| RealtimeConfig {
            fifo_priority: fifo,
            kernel_workers_priority: workers,
            ..Default::default()
        };
        assert!(cfg(80, 60).check().is_ok());
        assert!(cfg(0, 60).check().is_ok());
        for (fifo, workers) in [(80, 80), (80, 90), (80, -1), (0, 100)] {
            let e = cfg(fifo, workers).check().unwrap_err().to_string();
            assert!(e.contains("realtime.kernel_workers_priority"), "{e}");
        }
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
