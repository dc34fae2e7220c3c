//! The AccuRange 4000 driver: the [`protocol`](crate::protocol) over a serial device opened
//! with [`hmctr_serial`], in SI units, every wait bounded.
//!
//! The sensor streams one sample per sample interval and answers no command, so the driver
//! only writes commands and reads samples. At every (re)connect it flushes what waited in the
//! input buffer and sends its whole configuration (`S`, `F`, `A`): a restarted sensor starts
//! from its factory defaults.
//!
//! After an output selection is sent, samples of the previous selection may still be on the
//! way: until the first sample in the new selection arrives they (and any garbled bytes) are
//! counted as *stale*, not as garbled. Afterwards a sample in another selection, or bytes
//! that are no record, are counted as *garbled* and skipped.
//!
//! The sensor sends no reading beyond its maximum range (`F`), so a calibrated distance
//! beyond it is line noise that looked like a record (binary records carry no checksum) and is
//! counted as garbled, or, just after the maximum range was lowered, stale.
//!
//! Unplugged device: a read or write that finds the device gone closes it and returns
//! [`Error::Gone`]; later calls reopen the same path (at most once per reconnect interval),
//! so a sensor (or simulator) that comes back is picked up without restarting the host.

use std::collections::VecDeque;
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hmctr_serial::{read_now, wait_readable, write_now, Read};

use crate::protocol::{
    Command, CommandError, Output, OutputMode, Parser, Range, Record, Sample, DEFAULT_MAX_RANGE_IN,
    DEFAULT_SAMPLE_INTERVAL_US, INCH,
};

/// Longest single wait for input, so a deadline is noticed promptly.
const POLL_SLICE: Duration = Duration::from_millis(50);
/// A command is a few bytes; if the device does not take them in this time it is stuck.
const WRITE_TIMEOUT: Duration = Duration::from_millis(500);
/// Default pause between reopen attempts.
const RECONNECT_EVERY: Duration = Duration::from_millis(250);
/// After a settings change, samples measured before it may still arrive for this long.
const SETTLE: Duration = Duration::from_secs(1);
/// Slack on the maximum range for a plausible reading (the reading's own error).
const RANGE_SLACK: f64 = INCH;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// Nothing arrived within the timeout (the sensor is silent).
    #[error("LRF: no sample within {0:?}")]
    Timeout(Duration),
    /// Bytes arrived within the timeout, but only garbled records (this many).
    #[error("LRF: only garbled records ({0}) within the timeout")]
    Garbled(u64),
    /// The device is gone (unplugged, simulator killed) or could not be opened.
    #[error("LRF device gone: {0}")]
    Gone(String),
    /// A request the driver refused to send, and why.
    #[error("LRF: refused, not sent: {0}")]
    Refused(String),
}

/// A setting the sensor does not take is refused before anything is sent.
impl From<CommandError> for Error {
    fn from(e: CommandError) -> Self {
        Error::Refused(e.to_string())
    }
}

/// What the driver keeps the sensor set to, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    pub sample_interval: Duration,
    /// Maximum range, m (sent in whole inches).
    pub max_range: f64,
    pub output: OutputMode,
}

impl Default for Settings {
    /// The factory defaults: 5 samples/s, 650 in, ASCII calibrated inches.
    fn default() -> Self {
        Self {
            sample_interval: Duration::from_micros(DEFAULT_SAMPLE_INTERVAL_US.into()),
            max_range: f64::from(DEFAULT_MAX_RANGE_IN) * INCH,
            output: OutputMode::DEFAULT,
        }
    }
}

impl Settings {
    /// The commands that establish these settings, or why one cannot be sent.
    fn commands(&self) -> Result<[Command; 3], Error> {
        Ok([
            Command::sample_interval(self.sample_interval)?,
            Command::max_range(self.max_range)?,
            Command::Output(self.output),
        ])
    }
}

/// One sample as it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub sample: Sample,
    /// When the driver read it.
    pub at: Instant,
}

/// Counters since the driver was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Samples in the selected output.
    pub samples: u64,
    /// Garbled records, samples in an output that was not selected, and distances beyond the
    /// maximum range: skipped.
    pub garbled: u64,
    /// Records of a previous selection (or garbled) before the new one showed, skipped.
    pub stale: u64,
    /// Bytes of a record cut by an open, skipped.
    pub skipped_bytes: u64,
    /// Times the device was opened.
    pub opened: u64,
}

/// An AccuRange 4000 on a serial device.
pub struct Lrf {
    device: PathBuf,
    baud: u32,
    settings: Settings,
    fd: Option<OwnedFd>,
    /// What `device` resolved to when it was opened (it may be a symlink to a pty).
    opened_target: Option<PathBuf>,
    parser: Parser,
    /// A sample in `settings.output` arrived since the selection was last sent.
    confirmed: bool,
    /// Samples not yet handed out by `read_sample`.
    fresh: VecDeque<Reading>,
    latest: Option<Reading>,
    version: Option<String>,
    reconnect_every: Duration,
    last_attempt: Option<Instant>,
    /// When the maximum range was last changed.
    range_changed: Option<Instant>,
    stats: Stats,
}

impl Lrf {
    /// A driver for `device` that opens it on first use (and again after it is lost).
    /// Settings the sensor cannot take are refused here.
    pub fn new(device: impl Into<PathBuf>, baud: u32, settings: Settings) -> Result<Self, Error> {
        settings.commands()?;
        Ok(Self {
            device: device.into(),
            baud,
            settings,
            fd: None,
            opened_target: None,
            parser: Parser::new(),
            confirmed: false,
            fresh: VecDeque::new(),
            latest: None,
            version: None,
            reconnect_every: RECONNECT_EVERY,
            last_attempt: None,
            range_changed: None,
            stats: Stats::default(),
        })
    }

    /// [`Lrf::new`], then open the device and configure the sensor now.
    pub fn open(device: impl Into<PathBuf>, baud: u32, settings: Settings) -> Result<Self, Error> {
        let mut lrf = Self::new(device, baud, settings)?;
        lrf.connect()?;
        Ok(lrf)
    }

    pub fn device(&self) -> &Path {
        &self.device
    }

    pub fn is_open(&self) -> bool {
        self.fd.is_some()
    }

    pub fn settings(&self) -> Settings {
        self.settings
    }

    pub fn stats(&self) -> Stats {
        Stats {
            skipped_bytes: self.parser.stats().skipped_bytes,
            ..self.stats
        }
    }

    /// Pause between reopen attempts while the device is gone.
    pub fn set_reconnect_interval(&mut self, every: Duration) {
        self.reconnect_every = every;
    }

    /// `S`. The setting is kept and re-sent at every reconnect, even if sending fails now.
    pub fn set_sample_interval(&mut self, interval: Duration) -> Result<(), Error> {
        let cmd = Command::sample_interval(interval)?;
        self.settings.sample_interval = interval;
        self.send(&cmd)
    }

    /// `F`, in metres (sent in whole inches). Kept like [`Lrf::set_sample_interval`].
    pub fn set_max_range(&mut self, max_range: f64) -> Result<(), Error> {
        let cmd = Command::max_range(max_range)?;
        self.settings.max_range = max_range;
        self.range_changed = Some(Instant::now());
        self.send(&cmd)
    }

    /// `A`. Kept like [`Lrf::set_sample_interval`].
    pub fn set_output(&mut self, output: OutputMode) -> Result<(), Error> {
        self.settings.output = output;
        self.confirmed = false;
        self.fresh.clear();
        self.send(&Command::Output(output))
    }

    /// All three settings.
    pub fn configure(&mut self, settings: Settings) -> Result<(), Error> {
        settings.commands()?;
        self.set_sample_interval(settings.sample_interval)?;
        self.set_max_range(settings.max_range)?;
        self.set_output(settings.output)
    }

    /// Reads whatever has arrived, without waiting (reopening the device if it is due).
    pub fn poll(&mut self) -> Result<(), Error> {
        self.ensure_open()?;
        self.read_available()
    }

    /// The newest sample in the selected output, and when it arrived (call [`Lrf::poll`] or a
    /// `read_*` first). Kept while the device is gone: judge it by its age.
    pub fn latest(&self) -> Option<Reading> {
        self.latest
    }

    /// The first sample that arrives after this call (what was already waiting is older),
    /// within `timeout`.
    pub fn read_sample(&mut self, timeout: Duration) -> Result<Reading, Error> {
        let deadline = Instant::now() + timeout;
        self.poll()?;
        self.fresh.clear();
        let garbled_before = self.stats.garbled;
        loop {
            if let Some(r) = self.fresh.pop_front() {
                return Ok(r);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                self.check_target();
                return Err(match self.stats.garbled - garbled_before {
                    0 => Error::Timeout(timeout),
                    n => Error::Garbled(n),
                });
            }
            self.wait(left)?;
        }
    }

    /// A fresh calibrated range (see [`Lrf::read_sample`]). Refused while the output is
    /// uncalibrated: raw counts are no calibrated range.
    pub fn read_range(&mut self, timeout: Duration) -> Result<Range, Error> {
        if self.settings.output.output == Output::Uncalibrated {
            return Err(Error::Refused(
                "the output is uncalibrated; read_sample gives the raw samples".into(),
            ));
        }
        match self.read_sample(timeout)?.sample {
            Sample::Calibrated(range) => Ok(range),
            // Only samples in the selected output reach `fresh`.
            Sample::Uncalibrated(_) => unreachable!("uncalibrated sample in calibrated output"),
        }
    }

    /// `V1234`: the firmware revision, within `timeout`.
    pub fn version(&mut self, timeout: Duration) -> Result<String, Error> {
        let deadline = Instant::now() + timeout;
        self.poll()?;
        self.version = None;
        self.send(&Command::Version)?;
        loop {
            if let Some(v) = self.version.take() {
                return Ok(v);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                self.check_target();
                return Err(Error::Timeout(timeout));
            }
            self.wait(left)?;
        }
    }

    /// Waits for input at most `left` (one slice), then reads it.
    fn wait(&mut self, left: Duration) -> Result<(), Error> {
        self.ensure_open()?;
        if let Some(fd) = &self.fd {
            wait_readable(fd.as_fd(), left.min(POLL_SLICE));
        }
        self.read_available()
    }

    fn read_available(&mut self) -> Result<(), Error> {
        let mut buf = [0u8; 512];
        loop {
            let Some(fd) = self.fd.as_ref() else {
                return Err(self.gone("not open"));
            };
            match read_now(fd.as_fd(), &mut buf) {
                Read::Bytes(n) => {
                    self.parser.push(&buf[..n]);
                    while let Some(record) = self.parser.next_record() {
                        self.handle(record);
                    }
                }
                Read::Nothing => return Ok(()),
                Read::Gone => {
                    self.close();
                    return Err(self.gone("closed by the far end"));
                }
            }
        }
    }

    fn handle(&mut self, record: Record) {
        match record {
            Record::Sample {
                sample: Sample::Calibrated(Range::Distance(d)),
                ..
            } if d > self.settings.max_range + RANGE_SLACK => {
                let settling = self.range_changed.is_some_and(|t| t.elapsed() < SETTLE);
                if self.confirmed && !settling {
                    self.stats.garbled += 1;
                } else {
                    self.stats.stale += 1;
                }
            }
            Record::Sample { sample, mode } if mode == self.settings.output => {
                self.confirmed = true;
                self.stats.samples += 1;
                let reading = Reading {
                    sample,
                    at: Instant::now(),
                };
                self.latest = Some(reading);
                self.fresh.push_back(reading);
            }
            Record::Sample { .. } | Record::Garbled => {
                if self.confirmed {
                    self.stats.garbled += 1;
                } else {
                    self.stats.stale += 1;
                }
            }
            Record::Version(v) => self.version = Some(v),
        }
    }

    /// After a silence: if the device path now leads elsewhere (a restarted simulator's new
    /// pty; the old one's number may have been taken by another pty meanwhile), reopen it.
    fn check_target(&mut self) {
        if self.fd.is_some() && std::fs::canonicalize(&self.device).ok() != self.opened_target {
            tracing::warn!("{} now leads elsewhere; reopening", self.device.display());
            self.close();
        }
    }

    fn ensure_open(&mut self) -> Result<(), Error> {
        if self.fd.is_some() {
            return Ok(());
        }
        if let Some(t) = self.last_attempt {
            let since = t.elapsed();
            if since < self.reconnect_every {
                return Err(self.gone(&format!(
                    "not open; next attempt in {:?}",
                    self.reconnect_every - since
                )));
            }
        }
        self.connect()
    }

    /// Opens the device, drops what waited in its input buffer, sends the settings.
    fn connect(&mut self) -> Result<(), Error> {
        self.fd = None;
        self.last_attempt = Some(Instant::now());
        let target = std::fs::canonicalize(&self.device).ok();
        let fd =
            hmctr_serial::open(&self.device, self.baud).map_err(|e| Error::Gone(e.to_string()))?;
        self.opened_target = target;
        // Samples that waited in the buffer were measured before we came.
        let _ = nix::sys::termios::tcflush(&fd, nix::sys::termios::FlushArg::TCIFLUSH);
        self.fd = Some(fd);
        self.parser.reset();
        self.confirmed = false;
        self.fresh.clear();
        self.stats.opened += 1;
        tracing::info!("LRF opened {}", self.device.display());
        for cmd in self.settings.commands()? {
            self.send(&cmd)?;
        }
        Ok(())
    }

    fn close(&mut self) {
        if self.fd.take().is_some() {
            tracing::warn!("LRF lost: {}", self.device.display());
        }
        self.parser.reset();
        self.confirmed = false;
        self.fresh.clear();
    }

    fn gone(&self, why: &str) -> Error {
        Error::Gone(format!("{}: {why}", self.device.display()))
    }

    /// Writes a command whole, within [`WRITE_TIMEOUT`].
    fn send(&mut self, cmd: &Command) -> Result<(), Error> {
        self.ensure_open()?;
        let bytes = cmd.encode();
        let deadline = Instant::now() + WRITE_TIMEOUT;
        let mut done = 0;
        while done < bytes.len() {
            let Some(fd) = self.fd.as_ref() else {
                return Err(self.gone("not open"));
            };
            match write_now(fd.as_fd(), &bytes[done..]) {
                Ok(n) => done += n,
                Err(e) => {
                    self.close();
                    return Err(self.gone(&format!("write: {e}")));
                }
            }
            if done < bytes.len() {
                if Instant::now() >= deadline {
                    return Err(Error::Timeout(WRITE_TIMEOUT));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_the_sensor_cannot_take_are_refused_before_any_io() {
        let bad = Settings {
            sample_interval: Duration::from_micros(5),
            ..Settings::default()
        };
        // The device does not exist: the refusal comes first.
        let e = Lrf::new("/nonexistent/lrf", 9600, bad).err().unwrap();
        assert!(
            matches!(e, Error::Refused(ref m) if m.contains("sample interval")),
            "{e}"
        );
        let bad = Settings {
            max_range: -1.0,
            ..Settings::default()
        };
        assert!(matches!(
            Lrf::new("/nonexistent/lrf", 9600, bad),
            Err(Error::Refused(_))
        ));
    }

    #[test]
    fn a_missing_device_is_gone_and_retried_only_when_due() {
        let mut lrf = Lrf::new("/nonexistent/lrf", 9600, Settings::default()).unwrap();
        lrf.set_reconnect_interval(Duration::from_secs(3600));
        let t = Instant::now();
        let e = lrf.read_range(Duration::from_secs(5)).unwrap_err();
        assert!(
            matches!(e, Error::Gone(ref m) if m.contains("/nonexistent/lrf")),
            "{e}"
        );
        // No waiting for a device that is not there, and no retry before it is due.
        let e = lrf.read_range(Duration::from_secs(5)).unwrap_err();
        assert!(
            matches!(e, Error::Gone(ref m) if m.contains("next attempt")),
            "{e}"
        );
        assert!(t.elapsed() < Duration::from_secs(1));
        assert_eq!(lrf.stats().opened, 0);
        // A setting made meanwhile is kept for the reconnect.
        assert!(matches!(lrf.set_max_range(3.0), Err(Error::Gone(_))));
        assert_eq!(lrf.settings().max_range, 3.0);
        assert!(matches!(lrf.set_max_range(1e9), Err(Error::Refused(_))));
        assert_eq!(lrf.settings().max_range, 3.0);
    }

    #[test]
    fn uncalibrated_output_gives_no_calibrated_range() {
        let settings = Settings {
            output: OutputMode::new(Output::Uncalibrated, crate::Format::Binary),
            ..Settings::default()
        };
        let mut lrf = Lrf::new("/nonexistent/lrf", 9600, settings).unwrap();
        assert!(matches!(
            lrf.read_range(Duration::from_millis(10)),
            Err(Error::Refused(_))
        ));
    }
}
