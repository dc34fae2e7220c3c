//! The servo's timing as the isolation tests measure it: every cycle's wake-up lateness from
//! `hmctr/servo/state` (the servo measures it itself and publishes it every cycle), the servo's
//! own late-cycle counter, and a cyclictest-like thread beside it on the servo's CPU that sees
//! the host's own stalls. Windows of the same run are compared: a baseline against a fault.
//!
//! The thread wakes four times per servo period, so a stall long enough to make a servo cycle
//! late by a period (1 ms) delays one of its wake-ups by at least three quarters of one,
//! whatever the two phases: such a wake-up is a host stall.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use shared_types::{monotonic_ns, ServoState};

/// One cycle as the servo reported it.
#[derive(Clone, Copy, Debug)]
struct Cycle {
    stamp_ns: u64,
    period_error_ns: i64,
    overruns: u64,
    seq: u64,
}

/// A wake-up of the cyclictest thread: when it woke and how late.
#[derive(Clone, Copy, Debug)]
struct Wake {
    at_ns: u64,
    late_ns: i64,
}

#[derive(Default)]
struct Log {
    cycles: Vec<Cycle>,
    wakes: Vec<Wake>,
}

/// The servo's timing over a window of the run.
#[derive(Clone, Copy, Debug, Default)]
pub struct Window {
    pub seconds: f64,
    /// Cycles the servo counted as woken more than one period late.
    pub late_cycles: u64,
    /// Cycles reported in the window, and how many of its state samples this watch missed.
    pub cycles_seen: u64,
    pub cycles_missed: u64,
    pub p50_ns: i64,
    pub p999_ns: i64,
    pub max_ns: i64,
    /// Stalls the cyclictest thread saw (runs of wake-ups late by over 0.75 ms), and the p99.9
    /// of its worst lateness in each servo period (of its four wake-ups), so that the host's
    /// distribution has one sample a period, as the servo's does.
    pub host_stalls: u64,
    pub host_p999_ns: i64,
}

impl std::fmt::Display for Window {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1} s: {} late cycles, lateness p50 {:.1} µs p99.9 {:.1} µs max {:.1} µs \
             ({} cycles seen, {} missed); host: {} stalls, p99.9 {:.1} µs",
            self.seconds,
            self.late_cycles,
            self.p50_ns as f64 / 1e3,
            self.p999_ns as f64 / 1e3,
            self.max_ns as f64 / 1e3,
            self.cycles_seen,
            self.cycles_missed,
            self.host_stalls,
            self.host_p999_ns as f64 / 1e3,
        )
    }
}

/// Watches lab `instance`'s servo until dropped.
pub struct ServoWatch {
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<Log>>,
    threads: Vec<JoinHandle<()>>,
    /// Whether the cyclictest thread got SCHED_FIFO on the servo's CPU (else it only runs).
    pub host_thread_realtime: bool,
}

/// The servo's CPU and priority (config/servo.toml); the cyclictest thread runs just below.
const SERVO_CPU: usize = 1;
const HOST_THREAD_PRIORITY: i32 = 75;
const PERIOD_NS: u64 = 1_000_000;
/// The cyclictest thread's period, and the lateness that counts as a host stall.
pub const HOST_PERIOD_NS: u64 = PERIOD_NS / 4;
const HOST_STALL_NS: i64 = (PERIOD_NS - HOST_PERIOD_NS) as i64;

impl ServoWatch {
    pub fn start(instance: &str) -> ServoWatch {
        let stop = Arc::new(AtomicBool::new(false));
        let log = Arc::new(Mutex::new(Log::default()));
        let ipc = hmctr_ipc::Ipc::open_instance("servo_watch", instance).unwrap();
        let (s, l) = (stop.clone(), log.clone());
        let reader = std::thread::spawn(move || {
            let mut sub = ipc.subscriber::<ServoState>().unwrap();
            // The state's buffer holds 8 cycles: polling every 2 ms sees them all.
            while !s.load(Ordering::Relaxed) {
                let mut got = Vec::new();
                sub.drain(|st| {
                    got.push(Cycle {
                        stamp_ns: st.stamp_ns,
                        period_error_ns: st.timing.period_error_ns,
                        overruns: st.timing.overruns,
                        seq: st.seq,
                    })
                });
                l.lock().unwrap().cycles.extend(got);
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        let (s, l) = (stop.clone(), log.clone());
        let (tx, rx) = std::sync::mpsc::channel();
        let host = std::thread::spawn(move || {
            let rt = hmctr_runtime::rt::RealtimeConfig {
                fifo_priority: HOST_THREAD_PRIORITY,
                cpu: SERVO_CPU as i32,
                ..Default::default()
            };
            let _ = tx.send(rt.apply().is_empty());
            let mut next = monotonic_ns() + HOST_PERIOD_NS;
            let mut wakes = Vec::with_capacity(4096);
            while !s.load(Ordering::Relaxed) {
                let ts = nix::libc::timespec {
                    tv_sec: (next / 1_000_000_000) as i64,
                    tv_nsec: (next % 1_000_000_000) as i64,
                };
                // SAFETY: plain syscall with a valid timespec; a signal only ends it early.
                unsafe {
                    nix::libc::clock_nanosleep(
                        nix::libc::CLOCK_MONOTONIC,
                        nix::libc::TIMER_ABSTIME,
                        &ts,
                        std::ptr::null_mut(),
                    )
                };
                let now = monotonic_ns();
                wakes.push(Wake {
                    at_ns: now,
                    late_ns: now as i64 - next as i64,
                });
                if wakes.len() == wakes.capacity() {
                    l.lock().unwrap().wakes.append(&mut wakes);
                }
                next += HOST_PERIOD_NS;
                // After a stall longer than a period, go on from now (as the servo does).
                if next < now {
                    next = now + HOST_PERIOD_NS;
                }
            }
            l.lock().unwrap().wakes.append(&mut wakes);
        });
        let host_thread_realtime = rx.recv().unwrap_or(false);
        ServoWatch {
            stop,
            log,
            threads: vec![reader, host],
            host_thread_realtime,
        }
    }

    /// The servo's timing between two instants (CLOCK_MONOTONIC ns). The cyclictest thread's
    /// wake-ups reach the log every second: ask about a window that ended at least a second ago.
    pub fn window(&self, from_ns: u64, to_ns: u64) -> Window {
        let log = self.log.lock().unwrap();
        let cycles: Vec<&Cycle> = log
            .cycles
            .iter()
            .filter(|c| (from_ns..to_ns).contains(&c.stamp_ns))
            .collect();
        let mut w = Window {
            seconds: (to_ns - from_ns) as f64 * 1e-9,
            ..Window::default()
        };
        if let (Some(a), Some(b)) = (cycles.first(), cycles.last()) {
            w.late_cycles = b.overruns.saturating_sub(a.overruns);
            w.cycles_seen = cycles.len() as u64;
            w.cycles_missed = (b.seq - a.seq + 1).saturating_sub(w.cycles_seen);
        }
        let mut late: Vec<i64> = cycles.iter().map(|c| c.period_error_ns).collect();
        (w.p50_ns, w.p999_ns, w.max_ns) = quantiles(&mut late);
        let host: Vec<i64> = log
            .wakes
            .iter()
            .filter(|k| (from_ns..to_ns).contains(&k.at_ns))
            .map(|k| k.late_ns)
            .collect();
        // One stall may delay a few wake-ups in a row: count the runs.
        w.host_stalls = host
            .windows(2)
            .filter(|p| p[1] > HOST_STALL_NS && p[0] <= HOST_STALL_NS)
            .count() as u64
            + u64::from(host.first().is_some_and(|l| *l > HOST_STALL_NS));
        let per_period = (PERIOD_NS / HOST_PERIOD_NS) as usize;
        let mut host: Vec<i64> = host
            .chunks(per_period)
            .map(|c| c.iter().copied().max().unwrap_or(0))
            .collect();
        (_, w.host_p999_ns, _) = quantiles(&mut host);
        w
    }
}

/// p50, p99.9 and max of `v` (zeros when empty).
fn quantiles(v: &mut [i64]) -> (i64, i64, i64) {
    if v.is_empty() {
        return (0, 0, 0);
    }
    v.sort_unstable();
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    (q(0.5), q(0.999), v[v.len() - 1])
}

impl Drop for ServoWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
