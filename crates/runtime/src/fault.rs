//! Fault injection into a running process, for the isolation tests (issue #13), as PX4's
//! `failure` command does for its modules: `HMCTR_INJECT_FAULT` names the process and what
//! goes wrong in it, and [`crate::main`] starts it. Nothing happens without the variable; a
//! process that has it says so loudly at start.
//!
//! `HMCTR_INJECT_FAULT=<binary>:<fault>@<start_s>[+<for_s>][,…]`, e.g.
//! `hmctr-autoscan:hog-cpu@12+8,hmctr-autoscan:hog-memory@25`:
//! - `hog-cpu`: [`HOG_THREADS`] threads spin for `for_s` (default 10 s), each named `hog-cpu`;
//!   what contains them is the process's CPU affinity and nice (its unit, the lab's limits);
//! - `hog-memory`: a thread (`hog-memory`) allocates and touches 16 MiB every 10 ms until an
//!   allocation is refused, prints how far it got (`HOG_MEMORY_REFUSED <n> MiB` on stderr)
//!   and ends the process with SIGKILL, as the kernel's OOM killer ends it under its unit's
//!   `MemoryMax=`; what contains it is the process's memory limit (the lab's `memory_mb`,
//!   RLIMIT_DATA). `for_s` does not apply. (Another thread may meet the limit first: then the
//!   process aborts on that allocation, which ends it as well.)
//!
//! The start is counted from the process's start: a restarted process injects again.

use std::time::Duration;

/// The variable that asks for a fault.
pub const ENV: &str = "HMCTR_INJECT_FAULT";
/// Threads a `hog-cpu` spins: more than any lab host has CPUs for a process.
pub const HOG_THREADS: usize = 8;
/// What `hog-memory` takes at a time.
const HOG_CHUNK: usize = 16 << 20;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    HogCpu,
    HogMemory,
}

/// One fault for one process.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    pub binary: String,
    pub fault: Fault,
    pub start: Duration,
    pub duration: Duration,
}

/// Parses the variable's value; the error names the entry that is wrong and why.
pub fn parse(value: &str) -> Result<Vec<Injection>, String> {
    let mut out = Vec::new();
    for entry in value.split(',').map(str::trim).filter(|e| !e.is_empty()) {
        let bad = |why: &str| {
            format!(
                "{ENV}: {entry:?}: {why} (want <binary>:<hog-cpu|hog-memory>@<start_s>[+<for_s>])"
            )
        };
        let (binary, rest) = entry.split_once(':').ok_or_else(|| bad("no ':'"))?;
        let (fault, times) = rest.split_once('@').ok_or_else(|| bad("no '@'"))?;
        let fault = match fault {
            "hog-cpu" => Fault::HogCpu,
            "hog-memory" => Fault::HogMemory,
            _ => return Err(bad("unknown fault")),
        };
        let (start, duration) = match times.split_once('+') {
            Some((s, d)) => (s, Some(d)),
            None => (times, None),
        };
        let seconds = |s: &str| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .map(Duration::from_secs_f64)
                .ok_or_else(|| bad("a time is not a number of seconds"))
        };
        out.push(Injection {
            binary: binary.to_string(),
            fault,
            start: seconds(start)?,
            duration: duration
                .map(seconds)
                .transpose()?
                .unwrap_or(Duration::from_secs(10)),
        });
    }
    Ok(out)
}

/// Starts the faults the environment asks of `binary` (each on a thread of its own).
pub fn inject_from_env(binary: &str) -> Result<(), String> {
    let Ok(value) = std::env::var(ENV) else {
        return Ok(());
    };
    for i in parse(&value)?.into_iter().filter(|i| i.binary == binary) {
        tracing::warn!(
            "fault injection ({ENV}): {:?} in {:.1} s for {:.1} s",
            i.fault,
            i.start.as_secs_f64(),
            i.duration.as_secs_f64()
        );
        std::thread::Builder::new()
            .name("fault".into())
            .spawn(move || {
                std::thread::sleep(i.start);
                match i.fault {
                    Fault::HogCpu => hog_cpu(i.duration),
                    Fault::HogMemory => hog_memory(),
                }
            })
            .map_err(|e| format!("{ENV}: cannot start the fault's thread: {e}"))?;
    }
    Ok(())
}

fn hog_cpu(duration: Duration) {
    tracing::warn!("fault injection: {HOG_THREADS} threads spinning");
    let spinners: Vec<_> = (0..HOG_THREADS)
        .filter_map(|_| {
            std::thread::Builder::new()
                .name("hog-cpu".into())
                .spawn(move || {
                    let end = std::time::Instant::now() + duration;
                    let mut x = 0u64;
                    while std::time::Instant::now() < end {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
                .ok()
        })
        .collect();
    for s in spinners {
        let _ = s.join();
    }
    tracing::warn!("fault injection: the spinning stopped");
}

fn hog_memory() -> ! {
    tracing::warn!("fault injection: taking memory until refused");
    let mut held: Vec<Vec<u8>> = Vec::new();
    loop {
        let mut chunk = Vec::new();
        if chunk.try_reserve_exact(HOG_CHUNK).is_err() {
            let mib = held.len() * (HOG_CHUNK >> 20);
            tracing::error!("fault injection: memory refused after {mib} MiB; ending");
            eprintln!("HOG_MEMORY_REFUSED {mib} MiB");
            // SIGKILL, as the OOM killer sends: no unwinding, no core.
            let _ = nix::sys::signal::raise(nix::sys::signal::Signal::SIGKILL);
            unreachable!("SIGKILL cannot be caught");
        }
        // Touched, so the pages are the process's for real.
        chunk.resize(HOG_CHUNK, 1);
        held.push(chunk);
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_faults_of_each_process() {
        let v = parse("hmctr-autoscan:hog-cpu@12+8, hmctr-sensor-head:hog-memory@2.5").unwrap();
        assert_eq!(
            v,
            vec![
                Injection {
                    binary: "hmctr-autoscan".into(),
                    fault: Fault::HogCpu,
                    start: Duration::from_secs(12),
                    duration: Duration::from_secs(8),
                },
                Injection {
                    binary: "hmctr-sensor-head".into(),
                    fault: Fault::HogMemory,
                    start: Duration::from_millis(2500),
                    duration: Duration::from_secs(10),
                },
            ]
        );
        assert_eq!(parse("").unwrap(), vec![]);
    }

    #[test]
    fn a_wrong_entry_is_named_with_what_is_wrong() {
        for (value, why) in [
            ("hmctr-autoscan", "no ':'"),
            ("hmctr-autoscan:hog-cpu", "no '@'"),
            ("hmctr-autoscan:hog-disk@1", "unknown fault"),
            ("hmctr-autoscan:hog-cpu@soon", "not a number"),
            ("hmctr-autoscan:hog-cpu@1+-2", "not a number"),
        ] {
            let e = parse(value).unwrap_err();
            assert!(e.contains(value) && e.contains(why), "{value}: {e}");
        }
    }
}
