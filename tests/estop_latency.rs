//! E-stop latency measured at the wire (issue #13): from an e-stop request's publish (its
//! `stamp_ns`, on `hmctr/safety/estop` as `hmctl estop` and the mini-master's Estop key send
//! it) to the Titan II simulator's read of the first setpoint frame carrying BRAKE (the sim's
//! `brake-edge` control command, stamped on the same CLOCK_MONOTONIC).
//!
//! A trial pauses for a random part of a servo cycle, publishes the e-stop, waits for a
//! rising brake edge newer than the request, then resets (as `hmctl reset`) and waits until
//! the servo's state shows the e-stop clear and the sim reads frames without BRAKE again. The
//! reset clears the servo's latch in its next cycle, and that cycle's setpoint (DRIVE |
//! RESET_FAULT) clears the controller's, so a trial takes a few servo cycles:
//! `link.reset_confirm_ms` only bounds how long a controller that refuses the reset is given,
//! and a trial never waits for it.
//!
//! Shared, through `#[path]`, by the bench `hmctr-estop-latency` (tests/bin/estop_latency.rs)
//! and the cross-process tests `servo::the_estop_reaches_the_wire_within_a_bound` and
//! `faults::the_estop_reaches_the_wire_through_the_storm`.

use std::fmt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use hmctr_ipc::{Ipc, TopicPublisher, TopicSubscriber};
use shared_types::{monotonic_ns, EstopAction, EstopRequest, EstopSource, ServoState, Text};

/// The requests' reason, which also tells our own requests from other publishers' ones.
const REASON: &str = "e-stop latency bench";

/// Between two looks at the sim or the servo. The latencies are the sim's stamps, so this only
/// bounds the trial rate; it also keeps the queries from crowding the sim's loop.
const POLL: Duration = Duration::from_micros(500);

/// Before each e-stop, a pseudo-random pause shorter than this: one cycle of the 1 kHz servo.
/// An operator's e-stop comes at any point of the servo's cycle, while back-to-back trials
/// would start in step with it (each as soon as the last reset shows on the wire).
const PHASE_SPREAD_NS: u64 = 1_000_000;

/// The sim's answer to `brake-edge`.
#[derive(Debug, Clone, Copy)]
struct BrakeEdges {
    /// When the last frame raising BRAKE was read, CLOCK_MONOTONIC ns (0: none yet).
    rise_ns: u64,
    /// Whether the last frame read carried BRAKE.
    braking: bool,
}

/// A client of the Titan II simulator's control socket.
struct SimControl {
    sock: UnixDatagram,
    /// Our socket's path: the sim answers only a sender bound to one.
    own: PathBuf,
    sim: PathBuf,
}

impl SimControl {
    fn open(sim: &Path) -> anyhow::Result<SimControl> {
        static N: AtomicU32 = AtomicU32::new(0);
        let own = std::env::temp_dir().join(format!(
            "hmctr-estop-latency-{}-{}.sock",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_file(&own);
        let sock = UnixDatagram::bind(&own).with_context(|| format!("bind {}", own.display()))?;
        sock.set_read_timeout(Some(Duration::from_secs(1)))?;
        Ok(SimControl {
            sock,
            own,
            sim: sim.to_owned(),
        })
    }

    fn brake_edges(&self) -> anyhow::Result<BrakeEdges> {
        self.sock
            .send_to(b"brake-edge", &self.sim)
            .with_context(|| format!("the Titan II simulator at {}", self.sim.display()))?;
        let mut buf = [0u8; 128];
        let n = self
            .sock
            .recv(&mut buf)
            .context("the Titan II simulator did not answer `brake-edge`")?;
        let reply = String::from_utf8_lossy(&buf[..n]);
        let fields: Vec<&str> = reply.split_whitespace().collect();
        match fields[..] {
            ["ok", rise, _fall, brake @ ("0" | "1")] => Ok(BrakeEdges {
                rise_ns: rise
                    .parse()
                    .with_context(|| format!("brake-edge: {reply}"))?,
                braking: brake == "1",
            }),
            _ => bail!("unexpected answer to brake-edge: {reply:?}"),
        }
    }
}

impl Drop for SimControl {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.own);
    }
}

/// E-stop trials against one lab: its servo (through iceoryx2) and its Titan II simulator
/// (through the simulator's control socket).
pub struct EstopBench {
    estop: TopicPublisher<EstopRequest>,
    /// Our own requests as every subscriber receives them: their `stamp_ns`.
    echo: TopicSubscriber<EstopRequest>,
    state: TopicSubscriber<ServoState>,
    sim: SimControl,
    timeout: Duration,
    /// State of the pauses' pseudo-random sequence.
    phase: u64,
    /// When the last reset was seen done (the servo clear, the frames not braking).
    cleared_ns: u64,
}

/// What a series of trials measured.
#[derive(Debug, Clone, Default)]
pub struct Run {
    /// Request's `stamp_ns` to the read of the first braking frame, ns, one per trial that
    /// saw it.
    pub latencies_ns: Vec<u64>,
    /// Trials whose braking frame did not come within the timeout: an e-stop lost or stuck.
    pub timeouts: usize,
    /// Trials whose frames were already braking when the request went out, though they were
    /// not when the reset before it was done: the servo latched an e-stop of its own in
    /// between (no latency to measure; a spurious latch, not a lost e-stop).
    pub braked_before: usize,
    pub elapsed: Duration,
}

/// What one trial saw.
enum Trial {
    Latency(u64),
    TimedOut,
    BrakedBefore,
}

impl EstopBench {
    /// Trials in the lab of `ipc`, whose Titan II simulator listens on `sim_control`; every wait
    /// is bounded by `timeout`. Starts from a reset e-stop.
    pub fn new(ipc: &Ipc, sim_control: &Path, timeout: Duration) -> anyhow::Result<EstopBench> {
        let mut bench = EstopBench {
            echo: ipc.subscriber()?,
            state: ipc.subscriber()?,
            estop: ipc.publisher()?,
            sim: SimControl::open(sim_control)?,
            timeout,
            phase: monotonic_ns(),
            cleared_ns: 0,
        };
        // As `hmctl estop`: the servo's subscriber has to notice a new publisher first.
        std::thread::sleep(Duration::from_millis(50));
        bench.reset()?;
        Ok(bench)
    }

    /// `trials` e-stops, each reset before the next.
    pub fn run(&mut self, trials: usize) -> anyhow::Result<Run> {
        let start = Instant::now();
        let mut run = Run::default();
        for _ in 0..trials {
            run.add(self.trial()?);
        }
        run.elapsed = start.elapsed();
        Ok(run)
    }

    /// E-stops, each reset before the next, for as long as `more` says.
    pub fn run_while(&mut self, more: impl Fn() -> bool) -> anyhow::Result<Run> {
        let start = Instant::now();
        let mut run = Run::default();
        while more() {
            run.add(self.trial()?);
        }
        run.elapsed = start.elapsed();
        Ok(run)
    }

    /// One e-stop and its reset.
    fn trial(&mut self) -> anyhow::Result<Trial> {
        let pause = splitmix64(&mut self.phase) % PHASE_SPREAD_NS;
        std::thread::sleep(Duration::from_nanos(pause));
        let stamp = self.publish(EstopAction::Stop)?;
        let rise = self.wait(|b| {
            let e = b.sim.brake_edges()?;
            Ok((e.rise_ns > stamp).then_some(e.rise_ns))
        })?;
        let outcome = match rise {
            Some(rise) => Trial::Latency(rise - stamp),
            None => {
                let e = self.sim.brake_edges()?;
                if e.braking && e.rise_ns > self.cleared_ns {
                    Trial::BrakedBefore
                } else {
                    Trial::TimedOut
                }
            }
        };
        self.reset()?;
        Ok(outcome)
    }

    /// Resets the e-stop; waits until the servo reports it clear and the sim reads frames
    /// without BRAKE.
    fn reset(&mut self) -> anyhow::Result<()> {
        let stamp = self.publish(EstopAction::Reset)?;
        let cleared = self.wait(|b| {
            let servo_clear = b
                .state
                .latest(monotonic_ns())
                .is_some_and(|l| l.sample.stamp_ns > stamp && l.sample.estop_latched == 0);
            Ok((servo_clear && !b.sim.brake_edges()?.braking).then_some(()))
        })?;
        self.cleared_ns = monotonic_ns();
        cleared.ok_or_else(|| {
            anyhow!(
                "the e-stop is not clear {:?} after a reset (servo state or braking frames)",
                self.timeout
            )
        })
    }

    /// Publishes a request as `hmctl` does; returns its `stamp_ns`.
    fn publish(&mut self, action: EstopAction) -> anyhow::Result<u64> {
        let seq = self
            .estop
            .publish(EstopRequest {
                action: action as u8,
                source: EstopSource::Hmctl as u8,
                reason: Text::new(REASON),
                ..Default::default()
            })
            .map_err(|e| anyhow!("publish e-stop request: {e:?}"))?;
        // The stamp the publisher gave it, read back as the servo receives it.
        let mut stamp = None;
        self.echo.drain(|r| {
            if r.seq == seq && r.reason == Text::new(REASON) {
                stamp = Some(r.stamp_ns);
            }
        });
        stamp.ok_or_else(|| anyhow!("our own e-stop request did not arrive on the topic"))
    }

    /// Polls `look` until it gives a value (`Some`) or the timeout passes (`None`).
    fn wait<T>(
        &mut self,
        mut look: impl FnMut(&mut Self) -> anyhow::Result<Option<T>>,
    ) -> anyhow::Result<Option<T>> {
        let end = Instant::now() + self.timeout;
        loop {
            if let Some(v) = look(self)? {
                return Ok(Some(v));
            }
            if Instant::now() >= end {
                return Ok(None);
            }
            std::thread::sleep(POLL);
        }
    }
}

/// The next number of SplitMix64 (Steele, Lea, Flood 2014): plenty for spreading pauses.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The nearest-rank percentile `p` (0–100) of sorted, non-empty `v`.
fn percentile(v: &[u64], p: f64) -> u64 {
    let rank = (p / 100.0 * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

impl Run {
    fn add(&mut self, t: Trial) {
        match t {
            Trial::Latency(ns) => self.latencies_ns.push(ns),
            Trial::TimedOut => self.timeouts += 1,
            Trial::BrakedBefore => self.braked_before += 1,
        }
    }
}

impl fmt::Display for Run {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut v = self.latencies_ns.clone();
        v.sort_unstable();
        let trials = v.len() + self.timeouts + self.braked_before;
        write!(f, "{} trials, {} timed out", trials, self.timeouts)?;
        if self.braked_before > 0 {
            write!(f, ", {} braked before the request", self.braked_before)?;
        }
        if !v.is_empty() {
            let ms = |ns: u64| ns as f64 / 1e6;
            write!(
                f,
                "; latency p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
                ms(percentile(&v, 50.0)),
                ms(percentile(&v, 99.0)),
                ms(percentile(&v, 100.0)),
            )?;
        }
        write!(
            f,
            "; {:.0} trials/s",
            trials as f64 / self.elapsed.as_secs_f64().max(1e-9)
        )
    }
}
