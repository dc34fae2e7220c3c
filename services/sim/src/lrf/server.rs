//! The simulated AccuRange 4000's I/O loop: pty + optional control socket.
//!
//! One thread, one `poll()` with a 2 ms timeout over the pty master, the control socket and
//! (when bytes are queued) master writability. Each round feeds what the host sent to the
//! [`LrfModel`], advances it to now (`Instant`, CLOCK_MONOTONIC) and queues the samples it
//! produced. The sensor streams whether or not a host listens; a host that does not read
//! fills the pty, and then whole records are dropped (counted) rather than half-written.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use hmctr_scene::Scene;
use nix::errno::Errno;
use tracing::{info, warn};

use super::control::{self, Command};
use super::{LrfConfig, LrfModel};
use crate::control_socket::ControlSocket;
use crate::endpoint::{Endpoint, Stall, TxQueue};
use crate::pty::Pty;
use crate::rng::Rng;
use crate::BoxError;
use hmctr_runtime::signals;

/// Poll timeout while idle: sample timing resolution.
const IDLE_POLL: Duration = Duration::from_millis(2);
/// Transmit queue limit: a few hundred records.
const TX_LIMIT: usize = 4096;
const READ_CHUNK: usize = 1024;
/// Bound on read() calls per round, so a flooding host cannot starve the control socket.
const MAX_READS_PER_ROUND: usize = 16;

/// What `hmctr-sim lrf` was asked to do.
#[derive(Clone, Debug)]
pub struct LrfOptions {
    pub config: LrfConfig,
    pub scene: Scene,
    /// Symlink to create to the pty slave.
    pub link: PathBuf,
    /// Optional unix datagram socket for fault injection and aiming.
    pub control: Option<PathBuf>,
}

/// Server counters (the model keeps its own), logged at exit and reported by `status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Bytes queued for the host.
    pub bytes_sent: u64,
    /// Bytes dropped: produced during a stall, or the host was not reading.
    pub bytes_dropped: u64,
    /// Random bytes sent on purpose (`garbage N`).
    pub garbage_bytes_sent: u64,
}

struct Server {
    pty: Pty,
    model: LrfModel,
    tx: TxQueue,
    stall: Stall,
    garbage: usize,
    counters: Counters,
    rng: Rng,
    last: Instant,
}

/// Run the simulator until SIGTERM/SIGINT. Prints `LRF_SIM_READY <slave>` on stdout once
/// the pty, the symlink and the control socket exist.
pub fn run(opts: &LrfOptions) -> Result<Counters, BoxError> {
    let dir = opts
        .config
        .beam_direction()
        .ok_or("beam direction is not a usable vector")?;
    let mut model = LrfModel::new(opts.config.params(), opts.scene.clone());
    model.set_beam(opts.config.beam_origin(), dir);

    let Endpoint { pty, link, control } =
        Endpoint::open(&opts.link, opts.control.as_deref(), "LRF_SIM_READY")?;
    let mut server = Server {
        pty,
        model,
        tx: TxQueue::new(TX_LIMIT),
        stall: Stall::default(),
        garbage: 0,
        counters: Counters::default(),
        rng: Rng::seeded(),
        last: Instant::now(),
    };
    let result = server.run_loop(control.as_ref());
    info!(status = %server.status_line(), "lrf sim exiting");
    let c = server.counters;
    drop(control);
    drop(link);
    result.map(|()| c)
}

impl Server {
    fn run_loop(&mut self, control: Option<&ControlSocket>) -> Result<(), BoxError> {
        let mut readbuf = [0u8; READ_CHUNK];
        while !signals::stop_requested() {
            let (stalled, timeout) = self.stall.poll(Instant::now(), IDLE_POLL);
            let Some(ready) =
                crate::endpoint::wait(&self.pty, control, stalled, !self.tx.is_empty(), timeout)?
            else {
                continue;
            };
            let (master_ready, control_ready) = (ready.readable, ready.control);

            if master_ready {
                self.read_master(&mut readbuf)?;
            }
            let now = Instant::now();
            let out = self.model.advance(now - self.last);
            self.last = now;
            if !out.is_empty() {
                self.send_samples(&out, stalled);
            }
            if !stalled {
                self.tx.flush(&self.pty)?;
            }
            if control_ready {
                if let Some(c) = control {
                    self.serve_control(c);
                }
            }
        }
        Ok(())
    }

    fn read_master(&mut self, buf: &mut [u8]) -> Result<(), Errno> {
        for _ in 0..MAX_READS_PER_ROUND {
            let Some(n) = self.pty.read_some(buf)? else {
                break;
            };
            let replies = self.model.feed(&buf[..n]);
            if !replies.is_empty() {
                self.queue(&replies);
            }
        }
        Ok(())
    }

    fn send_samples(&mut self, out: &[u8], stalled: bool) {
        if stalled {
            self.counters.bytes_dropped += out.len() as u64;
            return;
        }
        if self.garbage > 0 {
            let n = std::mem::take(&mut self.garbage);
            let junk: Vec<u8> = (0..n).map(|_| self.rng.next_u8()).collect();
            if self.tx.push(&junk) {
                self.counters.garbage_bytes_sent += n as u64;
            }
        }
        self.queue(out);
    }

    fn queue(&mut self, bytes: &[u8]) {
        if self.tx.push(bytes) {
            self.counters.bytes_sent += bytes.len() as u64;
        } else {
            self.counters.bytes_dropped += bytes.len() as u64;
            // A host that stopped reading may have been killed holding TIOCEXCL.
            self.pty.clear_exclusive();
        }
    }

    fn serve_control(&mut self, control: &ControlSocket) {
        control.serve(|text| match control::parse(text) {
            Ok(Command::Status) => self.status_line(),
            Ok(cmd) => {
                info!(command = %text.trim(), "control");
                match cmd {
                    Command::Garbage(n) => self.garbage = n,
                    Command::Stall(ms) => self.stall.start(Duration::from_millis(ms)),
                    Command::Aim(origin, dir) => self.model.set_beam(origin, dir),
                    Command::Status => unreachable!("answered above"),
                }
                "ok".into()
            }
            Err(e) => {
                warn!(command = %text.trim(), "control: {e}");
                format!("error: {e}")
            }
        });
    }

    fn status_line(&self) -> String {
        let m = self.model.counters();
        let s = self.model.settings();
        let c = self.counters;
        let (o, d) = self.model.beam();
        let true_mm = self
            .model
            .true_hit()
            .map_or("none".to_string(), |h| format!("{:.3}", h.distance * 1e3));
        format!(
            "ok samples={} samples_skipped={} commands={} bad_commands={} bytes_sent={} \
             bytes_dropped={} garbage_bytes_sent={} interval_us={} max_range_in={} output={} \
             true_mm={true_mm} beam={:.3},{:.3},{:.3},{:.6},{:.6},{:.6}",
            m.samples,
            m.samples_skipped,
            m.commands,
            m.bad_commands,
            c.bytes_sent,
            c.bytes_dropped,
            c.garbage_bytes_sent,
            s.interval_us,
            s.max_range_in,
            s.mode.name(),
            o.x * 1e3,
            o.y * 1e3,
            o.z * 1e3,
            d.x,
            d.y,
            d.z,
        )
    }
}
