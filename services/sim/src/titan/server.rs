//! The simulated controller's I/O loop: pty + optional control socket.
//!
//! One thread, one `poll()` with a 2 ms timeout over the pty master, the
//! control socket and (when replies are queued) master writability. Each
//! valid setpoint advances the [`HydraulicArm`] to "now" (`Instant`, which is
//! CLOCK_MONOTONIC on Linux), is applied, and is answered immediately with one
//! feedback frame. When the host is silent the timeout still advances the
//! model so the watchdog trips on time.
//!
//! Replies go through a small transmit queue: the master is non-blocking and
//! a host that stops reading fills the pty buffer; then whole replies are
//! dropped (counted as `replies_lost`) rather than half-written.
//!
//! The BRAKE flag of the setpoints read is watched for edges, each stamped on
//! CLOCK_MONOTONIC right after the read that brought its frame: the
//! `brake-edge` command, the wire end of the e-stop latency (issue #13).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use hmctr_titan_link::{
    encode_feedback, Decoder, DecoderStats, Frame, Setpoint, SetpointFlags, HEADER_LEN, MAX_FRAME,
};
use nix::errno::Errno;
use shared_types::monotonic_ns;
use tracing::{debug, info, warn};

use super::contact::ContactModel;
use super::control::{self, Command};
use super::{HydraulicArm, TitanConfig};
use crate::control_socket::ControlSocket;
use crate::endpoint::{Endpoint, Stall, TxQueue};
use crate::pty::Pty;
use crate::rng::Rng;
use crate::BoxError;
use hmctr_runtime::signals;

/// Poll timeout while idle: model advance and watchdog resolution.
const IDLE_POLL: Duration = Duration::from_millis(2);

/// Transmit queue limit: a few dozen replies. Beyond it the host is not
/// reading and new replies are dropped.
const TX_LIMIT: usize = 64 * MAX_FRAME;

/// Bytes read from the master per read() call.
const READ_CHUNK: usize = 4096;

/// Bound on read() calls per poll round, so a flooding host cannot starve
/// the control socket.
const MAX_READS_PER_ROUND: usize = 16;

/// What `hmctr-sim titan` was asked to do.
#[derive(Clone, Debug)]
pub struct TitanOptions {
    pub config: TitanConfig,
    /// Symlink to create to the pty slave.
    pub link: PathBuf,
    /// Optional unix datagram socket for fault injection.
    pub control: Option<PathBuf>,
}

/// Counters, logged at exit and reported by the `status` command.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Valid setpoint frames received (including dropped ones).
    pub setpoints_ok: u64,
    /// Setpoints ignored because of `drop N`.
    pub setpoints_dropped: u64,
    /// Rejected frames: CRC errors, bad lengths, unknown types, and
    /// feedback frames sent by the host.
    pub bad_frames: u64,
    /// Bytes the decoder skipped (garbage, rejected candidates).
    pub bytes_skipped: u64,
    /// Replies queued for the host.
    pub replies_sent: u64,
    /// Replies dropped because the host was not reading (pty full).
    pub replies_lost: u64,
    /// Replies corrupted on purpose (`corrupt N`).
    pub replies_corrupted: u64,
    /// Replies cut short on purpose (`truncate N`).
    pub replies_truncated: u64,
    /// Random bytes sent on purpose (`garbage N`).
    pub garbage_bytes_sent: u64,
}

/// Pending fault injections.
#[derive(Debug, Default)]
struct Faults {
    drop: u32,
    garbage: usize,
    corrupt: u32,
    truncate: u32,
    stall: Stall,
}

/// When setpoint frames began and stopped carrying BRAKE (the `brake-edge` command): the
/// wire end of the e-stop latency (issue #13).
#[derive(Debug)]
struct BrakeEdges {
    /// Whether the last setpoint read carried BRAKE. The model starts braked (its initial
    /// command is BRAKE), so a host that starts with braking frames raises no edge.
    braking: bool,
    /// CLOCK_MONOTONIC ns of the read that brought the last raising / dropping frame; 0: none.
    rise_ns: u64,
    fall_ns: u64,
}

impl BrakeEdges {
    fn new() -> Self {
        Self {
            braking: true,
            rise_ns: 0,
            fall_ns: 0,
        }
    }

    fn observe(&mut self, brake: bool, read_ns: u64) {
        if brake != self.braking {
            self.braking = brake;
            if brake {
                self.rise_ns = read_ns;
            } else {
                self.fall_ns = read_ns;
            }
        }
    }
}

struct Server {
    contact: Option<ContactModel>,
    /// The surface the tool touches now (for the log).
    touching: Option<usize>,
    pty: Pty,
    arm: HydraulicArm,
    dec: Decoder,
    start: Instant,
    faults: Faults,
    counters: Counters,
    unexpected_feedback: u64,
    last_stats: DecoderStats,
    tx: TxQueue,
    reply_seq: u16,
    rng: Rng,
    timed_out: bool,
    brake: BrakeEdges,
}

/// Run the simulator until SIGTERM/SIGINT. Prints `TITAN_SIM_READY <slave>`
/// on stdout once the pty, the symlink and the control socket exist.
pub fn run(opts: &TitanOptions) -> Result<Counters, BoxError> {
    let Endpoint { pty, link, control } =
        Endpoint::open(&opts.link, opts.control.as_deref(), "TITAN_SIM_READY")?;
    // The plant's loop is this thread; where the OS refuses, the warning says so once.
    for w in opts.config.realtime.apply() {
        tracing::warn!("simulated controller: {w}");
    }

    let contact = match &opts.config.contact {
        Some(c) => Some(c.model()?),
        None => None,
    };
    if let Some(c) = &contact {
        info!(surfaces = c.scene().surfaces().len(), "contact model on");
    }
    let mut server = Server {
        contact,
        touching: None,
        pty,
        arm: HydraulicArm::new(opts.config.plant()),
        dec: Decoder::new(),
        start: Instant::now(),
        faults: Faults::default(),
        counters: Counters::default(),
        unexpected_feedback: 0,
        last_stats: DecoderStats::default(),
        tx: TxQueue::new(TX_LIMIT),
        reply_seq: 0,
        rng: Rng::seeded(),
        timed_out: false,
        brake: BrakeEdges::new(),
    };
    let result = server.run_loop(control.as_ref());
    let c = server.counters();
    info!(
        setpoints_ok = c.setpoints_ok,
        setpoints_dropped = c.setpoints_dropped,
        bad_frames = c.bad_frames,
        bytes_skipped = c.bytes_skipped,
        replies_sent = c.replies_sent,
        replies_lost = c.replies_lost,
        replies_corrupted = c.replies_corrupted,
        replies_truncated = c.replies_truncated,
        garbage_bytes_sent = c.garbage_bytes_sent,
        "titan sim exiting"
    );
    drop(control);
    drop(link);
    result.map(|()| c)
}

impl Server {
    fn run_loop(&mut self, control: Option<&ControlSocket>) -> Result<(), BoxError> {
        let mut readbuf = [0u8; READ_CHUNK];
        while !signals::stop_requested() {
            let now = Instant::now();
            let (stalled, timeout) = self.faults.stall.poll(now, IDLE_POLL);
            let Some(ready) =
                crate::endpoint::wait(&self.pty, control, stalled, !self.tx.is_empty(), timeout)?
            else {
                continue;
            };
            let (master_ready, writable, control_ready) =
                (ready.readable, ready.writable, ready.control);

            if master_ready {
                self.read_master(&mut readbuf)?;
            }
            if !stalled && (writable || !self.tx.is_empty()) {
                self.flush_tx()?;
            }
            if control_ready {
                if let Some(c) = control {
                    self.serve_control(c);
                }
            }
            self.arm.advance_to(self.start.elapsed());
            self.feel_contact();
            self.watch_host();
        }
        Ok(())
    }

    fn read_master(&mut self, buf: &mut [u8]) -> Result<(), Errno> {
        for _ in 0..MAX_READS_PER_ROUND {
            let Some(n) = self.pty.read_some(buf)? else {
                break;
            };
            // Every frame completed by this read arrived with it.
            let read_ns = monotonic_ns();
            self.feed(&buf[..n], read_ns);
            // Answer right away (and keep the queue short when a backlog
            // arrives after a stall).
            self.flush_tx()?;
        }
        self.log_decoder_errors();
        Ok(())
    }

    fn feed(&mut self, mut bytes: &[u8], read_ns: u64) {
        while !bytes.is_empty() {
            let n = self.dec.push(bytes);
            bytes = &bytes[n..];
            while let Some(frame) = self.dec.next_frame() {
                match frame {
                    Frame::Setpoint { seq, setpoint } => {
                        self.brake
                            .observe(setpoint.flags.contains(SetpointFlags::BRAKE), read_ns);
                        self.on_setpoint(&setpoint, seq);
                    }
                    Frame::Feedback { seq, .. } => {
                        self.unexpected_feedback += 1;
                        debug!(seq, "host sent a feedback frame; ignored");
                    }
                }
            }
        }
    }

    fn on_setpoint(&mut self, sp: &Setpoint, seq: u16) {
        self.counters.setpoints_ok += 1;
        if self.faults.drop > 0 {
            self.faults.drop -= 1;
            self.counters.setpoints_dropped += 1;
            debug!(seq, "setpoint dropped (fault injection)");
            return;
        }
        self.arm.apply_setpoint(sp, seq, self.start.elapsed());

        if self.faults.garbage > 0 {
            let n = std::mem::take(&mut self.faults.garbage);
            let junk: Vec<u8> = (0..n).map(|_| self.rng.next_u8()).collect();
            if self.tx.push(&junk) {
                self.counters.garbage_bytes_sent += n as u64;
            }
        }

        let mut frame = [0u8; MAX_FRAME];
        let mut len = encode_feedback(&self.arm.feedback(), self.reply_seq, &mut frame);
        self.reply_seq = self.reply_seq.wrapping_add(1);
        if self.faults.corrupt > 0 {
            self.faults.corrupt -= 1;
            // A payload bit: the header stays plausible, so the host's
            // decoder counts a CRC error (not just garbage).
            frame[HEADER_LEN + 3] ^= 0x01;
            self.counters.replies_corrupted += 1;
        }
        if self.faults.truncate > 0 {
            self.faults.truncate -= 1;
            // Header and half the payload: the host's decoder takes the next frame's bytes
            // for the rest, fails the CRC and resynchronises.
            len /= 2;
            self.counters.replies_truncated += 1;
        }
        if self.tx.push(&frame[..len]) {
            self.counters.replies_sent += 1;
        } else {
            self.counters.replies_lost += 1;
            debug!(seq, "host not reading; reply dropped");
        }
    }

    fn flush_tx(&mut self) -> Result<(), Errno> {
        self.tx.flush(&self.pty)
    }

    fn log_decoder_errors(&mut self) {
        let s = self.dec.stats();
        let l = self.last_stats;
        if (s.crc_errors, s.bad_length, s.unknown_type, s.bytes_skipped)
            != (l.crc_errors, l.bad_length, l.unknown_type, l.bytes_skipped)
        {
            debug!(
                crc_errors = s.crc_errors - l.crc_errors,
                bad_length = s.bad_length - l.bad_length,
                unknown_type = s.unknown_type - l.unknown_type,
                bytes_skipped = s.bytes_skipped - l.bytes_skipped,
                "bad bytes from host"
            );
        }
        self.last_stats = s;
    }

    /// Log watchdog transitions; on a trip, clear a stale TIOCEXCL so a
    /// restarting host can reopen the port.
    fn watch_host(&mut self) {
        let timed_out = self.arm.setpoint_timed_out();
        if timed_out != self.timed_out {
            self.timed_out = timed_out;
            if timed_out {
                warn!("setpoint timeout: host silent, brakes engaged");
                self.pty.clear_exclusive();
            } else {
                info!("setpoints resumed");
            }
        }
    }

    fn counters(&self) -> Counters {
        let s = self.dec.stats();
        Counters {
            bad_frames: s.crc_errors + s.bad_length + s.unknown_type + self.unexpected_feedback,
            bytes_skipped: s.bytes_skipped,
            ..self.counters
        }
    }

    fn serve_control(&mut self, control: &ControlSocket) {
        control.serve(|text| match control::parse(text) {
            // Queries, polled by benches and tests: not logged.
            Ok(cmd @ (Command::Status | Command::BrakeEdge)) => self.apply(cmd),
            Ok(cmd) => {
                info!(command = %text.trim(), "control");
                self.apply(cmd)
            }
            Err(e) => {
                warn!(command = %text.trim(), "control: {e}");
                format!("error: {e}")
            }
        });
    }

    fn apply(&mut self, cmd: Command) -> String {
        match cmd {
            Command::Drop(n) => self.faults.drop = n,
            Command::Garbage(n) => self.faults.garbage = n,
            Command::Corrupt(n) => self.faults.corrupt = n,
            Command::Truncate(n) => self.faults.truncate = n,
            Command::GripStop(percent) => self.arm.set_gripper_stop(f64::from(percent) / 100.0),
            Command::Stall(ms) => self.faults.stall.start(Duration::from_millis(ms)),
            Command::Status => return self.status_line(),
            Command::BrakeEdge => {
                let b = &self.brake;
                return format!("ok {} {} {}", b.rise_ns, b.fall_ns, u8::from(b.braking));
            }
        }
        "ok".into()
    }

    /// The F/T sensor's wrench for the arm's present pose.
    fn feel_contact(&mut self) {
        let Some(c) = &self.contact else { return };
        let t = c.touch(&self.arm.q());
        self.arm.set_wrench(t.wrench);
        if t.surface != self.touching {
            match t.surface {
                Some(i) => info!(surface = %c.scene().surfaces()[i].name, "tool touches"),
                None => info!("tool free"),
            }
            self.touching = t.surface;
        }
    }

    fn status_line(&self) -> String {
        let c = self.counters();
        let q: Vec<String> = self
            .arm
            .q()
            .iter()
            .map(|q| format!("{:.3}", q.to_degrees()))
            .collect();
        format!(
            "ok setpoints_ok={} setpoints_dropped={} bad_frames={} bytes_skipped={} \
             replies_sent={} replies_lost={} replies_corrupted={} replies_truncated={} \
             garbage_bytes_sent={} status=0x{:04x} q_deg={} wrench={}",
            c.setpoints_ok,
            c.setpoints_dropped,
            c.bad_frames,
            c.bytes_skipped,
            c.replies_sent,
            c.replies_lost,
            c.replies_corrupted,
            c.replies_truncated,
            c.garbage_bytes_sent,
            self.arm.status().bits(),
            q.join(","),
            self.arm
                .feedback()
                .wrench
                .iter()
                .map(|w| format!("{w:.2}"))
                .collect::<Vec<_>>()
                .join(","),
        )
    }
}
