//! Absolute-deadline sleeping and cycle timing (the scheduling setup is
//! `hmctr_runtime::rt`, shared with the simulated controller).

use nix::sys::time::TimeSpec;
use nix::time::{clock_nanosleep, ClockId, ClockNanosleepFlags};

use shared_types::LoopTiming;

/// CLOCK_MONOTONIC now, ns.
pub fn now_ns() -> u64 {
    shared_types::monotonic_ns()
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns`.
pub fn sleep_until(deadline_ns: u64) {
    let ts = TimeSpec::new(
        (deadline_ns / 1_000_000_000) as i64,
        (deadline_ns % 1_000_000_000) as i64,
    );
    // EINTR: sleep again toward the same absolute deadline.
    while let Err(nix::errno::Errno::EINTR) = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &ts,
    ) {}
}

/// Histogram resolution and range of wake-up lateness: 1 µs bins up to 20 ms.
const BINS: usize = 20_000;

/// Wake-up lateness and compute time of every cycle, kept without allocation.
pub struct CycleTiming {
    pub period_ns: u64,
    /// What `servo/state` reports.
    pub now: LoopTiming,
    lateness_us: Box<[u32; BINS]>,
    beyond: u64,
}

/// Percentiles of wake-up lateness, µs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatenessSummary {
    pub cycles: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub late_over_period: u64,
}

impl CycleTiming {
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            now: LoopTiming::default(),
            lateness_us: Box::new([0; BINS]),
            beyond: 0,
        }
    }

    /// Records a wake-up `late_ns` after its deadline.
    pub fn woke(&mut self, late_ns: i64) {
        let t = &mut self.now;
        t.cycles += 1;
        t.period_error_ns = late_ns;
        t.worst_period_error_ns = t.worst_period_error_ns.max(late_ns);
        if late_ns > self.period_ns as i64 {
            t.overruns += 1;
        }
        let us = (late_ns.max(0) / 1000) as usize;
        match self.lateness_us.get_mut(us) {
            Some(bin) => *bin = bin.saturating_add(1),
            None => self.beyond += 1,
        }
    }

    /// Records the compute time of the cycle just run.
    pub fn computed(&mut self, ns: u64) {
        self.now.cycle_ns = ns;
        self.now.worst_cycle_ns = self.now.worst_cycle_ns.max(ns);
    }

    pub fn summary(&self) -> LatenessSummary {
        let n: u64 = self.lateness_us.iter().map(|c| *c as u64).sum::<u64>() + self.beyond;
        let pct = |p: f64| -> f64 {
            if n == 0 {
                return 0.0;
            }
            let rank = ((p * n as f64).ceil() as u64).max(1);
            let mut seen = 0;
            for (us, c) in self.lateness_us.iter().enumerate() {
                seen += *c as u64;
                if seen >= rank {
                    return us as f64;
                }
            }
            BINS as f64
        };
        LatenessSummary {
            cycles: self.now.cycles,
            p50_us: pct(0.50),
            p99_us: pct(0.99),
            p999_us: pct(0.999),
            max_us: self.now.worst_period_error_ns.max(0) as f64 / 1000.0,
            late_over_period: self.now.overruns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_overruns() {
        let mut t = CycleTiming::new(1_000_000);
        for i in 0..1000 {
            t.woke(if i < 990 { 20_000 } else { 2_500_000 });
        }
        let s = t.summary();
        assert_eq!(s.p50_us, 20.0);
        assert_eq!(s.p999_us, 2500.0);
        assert_eq!(s.late_over_period, 10);
        assert_eq!(s.max_us, 2500.0);
    }

    #[test]
    fn sleep_until_waits_for_the_deadline() {
        let start = now_ns();
        sleep_until(start + 2_000_000);
        assert!(now_ns() >= start + 2_000_000);
    }
}
