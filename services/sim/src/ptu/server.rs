//! The simulated PTU's I/O loop: pty + optional control socket.
//!
//! One thread, one `poll()` with a 2 ms timeout over the pty master, the control socket and
//! (when replies are queued) master writability. Every round advances the [`PtuModel`] to
//! "now" (so `A` and `R` are answered on time), then feeds it what the host sent and queues
//! its replies.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use nix::errno::Errno;
use tracing::{info, warn};

use super::control::{self, Command};
use super::{PtuConfig, PtuModel};
use crate::control_socket::ControlSocket;
use crate::endpoint::{Endpoint, Stall, TxQueue};
use crate::pty::Pty;
use crate::rng::Rng;
use crate::BoxError;
use hmctr_runtime::signals;

/// Poll timeout while idle: model time resolution.
const IDLE_POLL: Duration = Duration::from_millis(2);

/// Transmit queue limit. Beyond it the host is not reading and replies are dropped.
const TX_LIMIT: usize = 16 * 1024;

/// Bytes read from the master per read() call.
const READ_CHUNK: usize = 1024;

/// Bound on read() calls per poll round, so a flooding host cannot starve the control socket.
const MAX_READS_PER_ROUND: usize = 16;

/// What `hmctr-sim ptu` was asked to do.
#[derive(Clone, Debug)]
pub struct PtuOptions {
    pub config: PtuConfig,
    /// Symlink to create to the pty slave.
    pub link: PathBuf,
    /// Optional unix datagram socket for fault injection.
    pub control: Option<PathBuf>,
}

/// I/O counters, logged at exit and reported by `status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Bytes received from the host.
    pub bytes_in: u64,
    /// Reply bytes queued for the host.
    pub bytes_out: u64,
    /// Reply chunks dropped because the host was not reading.
    pub replies_lost: u64,
    /// Random bytes sent on purpose (`garbage N`).
    pub garbage_bytes_sent: u64,
}

struct Server {
    pty: Pty,
    ptu: PtuModel,
    garbage: usize,
    stall: Stall,
    counters: Counters,
    tx: TxQueue,
    rng: Rng,
    last: Instant,
}

/// Run the simulator until SIGTERM/SIGINT. Prints `PTU_SIM_READY <slave>` on stdout once the
/// pty, the symlink and the control socket exist.
pub fn run(opts: &PtuOptions) -> Result<Counters, BoxError> {
    let Endpoint { pty, link, control } =
        Endpoint::open(&opts.link, opts.control.as_deref(), "PTU_SIM_READY")?;
    let mut server = Server {
        pty,
        ptu: PtuModel::new(opts.config.params()),
        garbage: 0,
        stall: Stall::default(),
        counters: Counters::default(),
        tx: TxQueue::new(TX_LIMIT),
        rng: Rng::seeded(),
        last: Instant::now(),
    };
    let result = server.run_loop(control.as_ref());
    let c = server.counters;
    let m = server.ptu.counters();
    info!(
        commands = m.commands,
        refused = m.refused,
        resets = m.resets,
        bytes_in = c.bytes_in,
        bytes_out = c.bytes_out,
        replies_lost = c.replies_lost,
        garbage_bytes_sent = c.garbage_bytes_sent,
        "ptu sim exiting"
    );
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

            // The unit keeps moving through a stall; its replies wait in the queue.
            let now = Instant::now();
            let out = self.ptu.advance((now - self.last).as_secs_f64());
            self.last = now;
            self.send(&out);
            if master_ready {
                self.read_master(&mut readbuf)?;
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
            self.counters.bytes_in += n as u64;
            let out = self.ptu.feed(&buf[..n]);
            self.send(&out);
            self.tx.flush(&self.pty)?;
        }
        Ok(())
    }

    /// Queue reply bytes, preceded by injected garbage if any is pending.
    fn send(&mut self, out: &[u8]) {
        if out.is_empty() {
            return;
        }
        if self.garbage > 0 {
            let n = std::mem::take(&mut self.garbage);
            let junk: Vec<u8> = (0..n).map(|_| self.rng.next_u8()).collect();
            if self.tx.push(&junk) {
                self.counters.garbage_bytes_sent += n as u64;
            }
        }
        if self.tx.push(out) {
            self.counters.bytes_out += out.len() as u64;
        } else {
            self.counters.replies_lost += 1;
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
                    Command::Status => {}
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
        let c = self.counters;
        let m = self.ptu.counters();
        let (pan, tilt) = self.ptu.true_pan_tilt();
        format!(
            "ok commands={} refused={} resets={} input_dropped={} bytes_in={} bytes_out={} \
             replies_lost={} garbage_bytes_sent={} busy={} echo={} feedback={} mode={} \
             pan_deg={:.4} tilt_deg={:.4}",
            m.commands,
            m.refused,
            m.resets,
            m.input_dropped,
            c.bytes_in,
            c.bytes_out,
            c.replies_lost,
            c.garbage_bytes_sent,
            self.ptu.busy(),
            if self.ptu.echo() { "on" } else { "off" },
            if self.ptu.terse() { "terse" } else { "verbose" },
            if self.ptu.slaved() {
                "slaved"
            } else {
                "immediate"
            },
            pan.to_degrees(),
            tilt.to_degrees(),
        )
    }
}
