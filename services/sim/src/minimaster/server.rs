//! The simulated mini-master's I/O loop: pty, optional control socket,
//! optional operator terminal.
//!
//! One thread, one `poll()` with a 2 ms timeout. Each round first brings the
//! state to "now" (the script plays, held keys release), then answers every
//! poll that arrived with a sample of that state, applies screen lines,
//! serves the control socket and the operator's keys, and redraws the
//! operator's screen if something changed.

use std::os::fd::AsFd;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use hmctr_master_link::{encode_sample, Decoder, Message, MAX_FRAME, SAMPLE_FRAME_LEN};
use nix::errno::Errno;
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use tracing::{debug, info, warn};

use super::control::{self, Command};
use super::interactive::{self, KeyParser, Terminal, UiKey};
use super::model::{MasterModel, DEFAULT_KEY_HOLD_S};
use super::script::{Player, Script};
use super::MiniMasterConfig;
use crate::endpoint::{Endpoint, Stall, TxQueue};
use crate::rng::Rng;
use crate::BoxError;
use hmctr_runtime::signals;

/// Poll timeout: script and key-release resolution.
const IDLE_POLL: Duration = Duration::from_millis(2);
/// Transmit queue limit, a few dozen replies.
const TX_LIMIT: usize = 64 * MAX_FRAME;
const READ_CHUNK: usize = 4096;
/// Bound on read() calls per round, so a flooding host cannot starve the
/// control socket.
const MAX_READS_PER_ROUND: usize = 16;
/// Operator screen refresh limit (a script move changes joints every round).
const REDRAW_EVERY: Duration = Duration::from_millis(40);

/// Who moves the handle.
#[derive(Clone, Debug)]
pub enum Operator {
    /// Nobody: only the control socket changes the state.
    None,
    Script(Script),
    /// A person at this terminal.
    Interactive,
}

/// What `hmctr-sim minimaster` was asked to do.
#[derive(Clone, Debug)]
pub struct MiniMasterOptions {
    pub config: MiniMasterConfig,
    /// Symlink to create to the pty slave.
    pub link: PathBuf,
    /// Optional unix datagram socket for fault injection and driving.
    pub control: Option<PathBuf>,
    pub operator: Operator,
}

/// Counters, logged at exit and reported by `status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Valid polls received.
    pub polls: u64,
    /// Valid screen lines received.
    pub screens: u64,
    /// Rejected frames: CRC errors, bad lengths, unknown types, fields out
    /// of range, and samples sent by the host.
    pub bad_frames: u64,
    /// Bytes the decoder skipped.
    pub bytes_skipped: u64,
    /// Replies queued for the host (including truncated ones).
    pub replies_sent: u64,
    /// Replies dropped because the host was not reading.
    pub replies_lost: u64,
    /// Replies cut short on purpose (`truncate N`).
    pub replies_truncated: u64,
    /// Random bytes sent on purpose (`garbage N`).
    pub garbage_bytes_sent: u64,
}

#[derive(Debug, Default)]
struct Faults {
    garbage: usize,
    truncate: u32,
    stall: Stall,
}

struct Server {
    endpoint: Endpoint,
    model: MasterModel,
    player: Option<Player>,
    dec: Decoder,
    start: Instant,
    faults: Faults,
    counters: Counters,
    unexpected_samples: u64,
    tx: TxQueue,
    rng: Rng,
    /// Operator terminal, its key parser, and whether the screen is stale.
    terminal: Option<(Terminal, KeyParser)>,
    dirty: bool,
    last_draw: Option<Instant>,
    /// Without a terminal the LCD goes to the log when it changes (at most every
    /// `REDRAW_EVERY`), so a scripted demo shows what the host wrote.
    logged_lcd: String,
    quit: bool,
    /// When [`Server::advance`] last ran (since `start`).
    advanced: Duration,
}

/// Run until SIGTERM/SIGINT/SIGHUP (or `q` in interactive mode). Prints
/// `MINIMASTER_SIM_READY <slave>` on stdout once the pty, the symlink and
/// the control socket exist.
pub fn run(opts: &MiniMasterOptions) -> Result<Counters, BoxError> {
    let (player, interactive) = match &opts.operator {
        Operator::None => (None, false),
        Operator::Script(s) => (Some(Player::new(s.clone())), false),
        Operator::Interactive => (None, true),
    };
    let endpoint = Endpoint::open(&opts.link, opts.control.as_deref(), "MINIMASTER_SIM_READY")?;
    // After READY: the terminal is the operator's from here on.
    let terminal = if interactive {
        Some((Terminal::open()?, KeyParser::default()))
    } else {
        None
    };
    let mut server = Server {
        endpoint,
        model: MasterModel::new(&opts.config),
        player,
        dec: Decoder::new(),
        start: Instant::now(),
        faults: Faults::default(),
        counters: Counters::default(),
        unexpected_samples: 0,
        tx: TxQueue::new(TX_LIMIT),
        rng: Rng::seeded(),
        terminal,
        dirty: true,
        last_draw: None,
        logged_lcd: String::new(),
        quit: false,
        advanced: Duration::ZERO,
    };
    let result = server.run_loop();
    // Restore the terminal before logging.
    server.terminal = None;
    let c = server.counters();
    info!(
        polls = c.polls,
        screens = c.screens,
        bad_frames = c.bad_frames,
        bytes_skipped = c.bytes_skipped,
        replies_sent = c.replies_sent,
        replies_lost = c.replies_lost,
        replies_truncated = c.replies_truncated,
        garbage_bytes_sent = c.garbage_bytes_sent,
        "minimaster sim exiting"
    );
    result.map(|()| c)
}

impl Server {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }

    fn run_loop(&mut self) -> Result<(), BoxError> {
        let mut readbuf = [0u8; READ_CHUNK];
        while !signals::stop_requested() && !self.quit {
            let now = Instant::now();
            let (stalled, timeout) = self.faults.stall.poll(now, IDLE_POLL);
            let timeout_ms = timeout.as_micros().div_ceil(1000) as u16;

            let (master_ready, control_ready, tty_ready) = {
                let mut fds = Vec::with_capacity(3);
                // Slots: master, control, tty; absent ones are not polled.
                let mut slots = [None; 3];
                if !stalled {
                    let mut ev = PollFlags::POLLIN;
                    if !self.tx.is_empty() {
                        ev |= PollFlags::POLLOUT;
                    }
                    slots[0] = Some(fds.len());
                    fds.push(PollFd::new(self.endpoint.pty.master().as_fd(), ev));
                }
                if let Some(c) = &self.endpoint.control {
                    slots[1] = Some(fds.len());
                    fds.push(PollFd::new(c.as_fd(), PollFlags::POLLIN));
                }
                if let Some((t, _)) = &self.terminal {
                    slots[2] = Some(fds.len());
                    fds.push(PollFd::new(t.as_fd(), PollFlags::POLLIN));
                }
                match poll(&mut fds, PollTimeout::from(timeout_ms)) {
                    Ok(_) => {}
                    Err(Errno::EINTR) => continue,
                    Err(e) => return Err(e.into()),
                }
                let ready = |slot: Option<usize>| {
                    slot.and_then(|i| fds.get(i))
                        .and_then(|f| f.revents())
                        .is_some_and(|r| !r.is_empty())
                };
                (ready(slots[0]), ready(slots[1]), ready(slots[2]))
            };

            self.advance();
            if master_ready {
                self.read_master(&mut readbuf)?;
            }
            if !stalled {
                self.tx.flush(&self.endpoint.pty)?;
            }
            if control_ready {
                self.serve_control();
            }
            if tty_ready {
                self.read_terminal()?;
            }
            self.redraw()?;
        }
        Ok(())
    }

    /// Bring the state to now: play the script, release keys.
    fn advance(&mut self) {
        let now = self.now();
        // The hand follows the interactive keys at its own rate.
        let dt = now.saturating_sub(self.advanced);
        self.advanced = now;
        self.dirty |= self.model.follow_hand(dt);
        if let Some(p) = &mut self.player {
            self.dirty |= p.step(now, &mut self.model);
        }
        self.dirty |= self.model.release_keys(now);
    }

    fn read_master(&mut self, buf: &mut [u8]) -> Result<(), Errno> {
        for _ in 0..MAX_READS_PER_ROUND {
            let Some(n) = self.endpoint.pty.read_some(buf)? else {
                break;
            };
            let mut bytes = &buf[..n];
            while !bytes.is_empty() {
                let k = self.dec.push(bytes);
                bytes = &bytes[k..];
                while let Some(msg) = self.dec.next_message() {
                    self.on_message(msg);
                }
            }
            self.tx.flush(&self.endpoint.pty)?;
        }
        Ok(())
    }

    fn on_message(&mut self, msg: Message) {
        match msg {
            Message::Poll { seq } => {
                self.counters.polls += 1;
                self.reply(seq);
            }
            Message::Screen { screen, .. } => {
                self.counters.screens += 1;
                debug!(line = screen.line, text = %screen.as_str().trim_end(), "screen");
                self.model.apply_screen(&screen);
                self.dirty = true;
                // A wait-screen may be satisfied now; the reply to the next
                // poll should already show what the script does next.
                self.advance();
            }
            Message::Sample { seq, .. } => {
                self.unexpected_samples += 1;
                debug!(seq, "host sent a sample frame; ignored");
            }
        }
    }

    fn reply(&mut self, seq: u16) {
        let sample = self.model.sample(self.now(), &mut self.rng);
        if self.faults.garbage > 0 {
            let n = std::mem::take(&mut self.faults.garbage);
            let junk: Vec<u8> = (0..n).map(|_| self.rng.next_u8()).collect();
            if self.tx.push(&junk) {
                self.counters.garbage_bytes_sent += n as u64;
            }
        }
        let mut frame = [0u8; MAX_FRAME];
        let mut len = encode_sample(&sample, seq, &mut frame);
        if self.faults.truncate > 0 {
            self.faults.truncate -= 1;
            // Header and half the payload: the host's decoder waits for the
            // rest, takes the next frame's bytes for it, fails the CRC and
            // resynchronises.
            len = SAMPLE_FRAME_LEN / 2;
            self.counters.replies_truncated += 1;
        }
        if self.tx.push(&frame[..len]) {
            self.counters.replies_sent += 1;
        } else {
            self.counters.replies_lost += 1;
            debug!(seq, "host not reading; reply dropped");
        }
    }

    fn counters(&self) -> Counters {
        let s = self.dec.stats();
        Counters {
            bad_frames: s.bad_frames() + self.dec.invalid_fields() + self.unexpected_samples,
            bytes_skipped: s.bytes_skipped,
            ..self.counters
        }
    }

    fn serve_control(&mut self) {
        let Some(control) = self.endpoint.control.take() else {
            return;
        };
        control.serve(|text| match control::parse(text) {
            Ok(Command::Status) => self.status_line(),
            Ok(Command::Screen) => self.model.lcd().joined(),
            Ok(cmd) => {
                info!(command = %text.trim(), "control");
                self.apply(cmd)
            }
            Err(e) => {
                warn!(command = %text.trim(), "control: {e}");
                format!("error: {e}")
            }
        });
        self.endpoint.control = Some(control);
    }

    fn apply(&mut self, cmd: Command) -> String {
        let now = self.now();
        match cmd {
            Command::Garbage(n) => self.faults.garbage = n,
            Command::Truncate(n) => self.faults.truncate = n,
            Command::Stall(ms) => self.faults.stall.start(Duration::from_millis(ms)),
            Command::Key { key, hold_s } => {
                self.model
                    .press_key(key, Duration::from_secs_f64(hold_s), now)
            }
            Command::Joints(q) => {
                let ranges = self.model.ranges_deg();
                if let Some((i, (lo, hi))) = ranges
                    .iter()
                    .enumerate()
                    .find(|(i, (lo, hi))| !(*lo..=*hi).contains(&q[*i]))
                {
                    return format!(
                        "error: `joints`: J{} = {} is outside the master's range {lo}..={hi} degrees",
                        i + 1,
                        q[i]
                    );
                }
                self.model.set_joints_deg(q);
            }
            Command::Freeze(on) => self.model.set_freeze(on),
            Command::Squeeze(s) => self.model.set_squeeze(s),
            Command::Status => return self.status_line(),
            Command::Screen => return self.model.lcd().joined(),
        }
        self.dirty = true;
        "ok".into()
    }

    fn status_line(&self) -> String {
        let c = self.counters();
        let q: Vec<String> = self
            .model
            .joints_deg()
            .iter()
            .map(|q| format!("{q:.3}"))
            .collect();
        let (script, line, timeouts, repeats) = match &self.player {
            Some(p) => (p.state().name(), p.line(), p.wait_timeouts, p.key_repeats),
            None => ("none", 0, 0, 0),
        };
        format!(
            "ok polls={} screens={} bad_frames={} bytes_skipped={} replies_sent={} \
             replies_lost={} replies_truncated={} garbage_bytes_sent={} script={script} \
             script_line={line} wait_timeouts={timeouts} key_repeats={repeats} joints_deg={} keys=0x{:04x} freeze={} squeeze={}",
            c.polls,
            c.screens,
            c.bad_frames,
            c.bytes_skipped,
            c.replies_sent,
            c.replies_lost,
            c.replies_truncated,
            c.garbage_bytes_sent,
            q.join(","),
            self.model.keys(self.now()),
            u8::from(self.model.freeze()),
            self.model.squeeze().wire(),
        )
    }

    fn read_terminal(&mut self) -> std::io::Result<()> {
        let Some((term, parser)) = &mut self.terminal else {
            return Ok(());
        };
        let keys = parser.feed(&term.read_input()?);
        let now = self.now();
        for key in keys {
            match key {
                UiKey::Function(k) => {
                    self.model
                        .press_key(k, Duration::from_secs_f64(DEFAULT_KEY_HOLD_S), now)
                }
                UiKey::Joint(j, step) => self.model.nudge_joint(j, step),
                UiKey::ToggleFreeze => self.model.set_freeze(!self.model.freeze()),
                UiKey::Squeeze(s) => self.model.set_squeeze(s),
                UiKey::Quit => self.quit = true,
            }
            self.dirty = true;
        }
        Ok(())
    }

    fn log_lcd(&mut self) {
        if self.terminal.is_some() || self.last_draw.is_some_and(|t| t.elapsed() < REDRAW_EVERY) {
            return;
        }
        let text: Vec<&str> = self.model.lcd().lines().map(str::trim_end).collect();
        let text = text.join("\n");
        if text != self.logged_lcd {
            info!("LCD\n{text}");
            self.logged_lcd = text;
            self.last_draw = Some(Instant::now());
        }
    }

    fn redraw(&mut self) -> std::io::Result<()> {
        self.log_lcd();
        if !self.dirty || self.terminal.is_none() {
            return Ok(());
        }
        if self.last_draw.is_some_and(|t| t.elapsed() < REDRAW_EVERY) {
            return Ok(());
        }
        let c = self.counters();
        let status = format!(
            "link {}   polls {}   screens {}   bad frames {}",
            self.endpoint.link.path().display(),
            c.polls,
            c.screens,
            c.bad_frames
        );
        let text = interactive::render(&self.model, self.now(), &status);
        if let Some((term, _)) = &mut self.terminal {
            term.draw(&text)?;
        }
        self.dirty = false;
        self.last_draw = Some(Instant::now());
        Ok(())
    }
}
