//! The PTU-46-70 driver: the [`protocol`](crate::protocol) over a serial device opened with
//! [`hmctr_serial`], in SI units.
//!
//! One command at a time, each answered before the next is sent, every wait bounded. At
//! connect the driver puts the unit in terse mode with echo off and queries what it must not
//! assume: both resolutions (arc-seconds per position) and the four position limits, plus the
//! speed bounds. Commands beyond the limits are refused here, before anything is sent.
//!
//! Line noise: bytes waiting before a command is sent, and lines that are not the awaited
//! reply, are counted ([`Stats`]) and skipped. A reply that did not come in time may still
//! come; it is consumed as stale (in order) before the next command's own reply.
//!
//! Unplugged device: a read or write that finds the device gone closes it and returns
//! [`Error::Gone`]; the next call (or [`Ptu::reconnect`]) reopens the same path and runs the
//! connect sequence again, so a restarted unit is picked up without restarting the host.

use std::collections::VecDeque;
use std::f64::consts::PI;
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hmctr_serial::{read_now, wait_readable, write_now, Read};

use crate::protocol::{
    classify, looks_like_reply, Axis, Command, ExecutionMode, Feedback, Line, LineReader, Reply,
    SpeedParam, Value,
};

/// Radians per arc-second.
const RAD_PER_ARCSEC: f64 = PI / (180.0 * 3600.0);

/// How long a reply that timed out is still expected: normal replies come within a reply
/// timeout or not at all; `A` and `R` can come much later.
const LATE_REPLY: Duration = Duration::from_secs(2);
const LATE_LONG_REPLY: Duration = Duration::from_secs(60);

/// Longest single wait for input, so a deadline is noticed promptly.
const POLL_SLICE: Duration = Duration::from_millis(50);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// No reply to `command` within the timeout.
    #[error("PTU: no reply to `{command}` within {after:?}")]
    Timeout { command: String, after: Duration },
    /// The unit answered `command` with `! text`.
    #[error("PTU refused `{command}`: {text}")]
    Refused { command: String, text: String },
    /// Only unparseable lines came back; the last one, lossily decoded.
    #[error("PTU: garbled reply {0:?}")]
    Garbled(String),
    /// The device is gone (unplugged, simulator killed) or could not be opened.
    #[error("PTU device gone: {0}")]
    Gone(String),
    /// A command the driver refused to send: `value` is outside `min..=max` (SI units).
    #[error("PTU {axis} {quantity} {value} is outside {min}..={max}; not sent")]
    OutOfRange {
        axis: Axis,
        quantity: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// What the unit said about one axis at connect (or after reset / a limit change). Positions
/// and positions/s as the unit counts them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisInfo {
    /// `PR`: arc-seconds per position.
    pub resolution_arcsec: f64,
    /// `PN`, `PX`.
    pub min_position: i32,
    pub max_position: i32,
    /// `PL`, `PU`: bounds of target speed commands.
    pub lower_speed: i32,
    pub upper_speed: i32,
}

impl AxisInfo {
    /// Radians per position.
    pub fn rad_per_position(&self) -> f64 {
        self.resolution_arcsec * RAD_PER_ARCSEC
    }

    pub fn to_rad(&self, positions: f64) -> f64 {
        positions * self.rad_per_position()
    }

    /// Position limits in radians.
    pub fn limits(&self) -> (f64, f64) {
        (
            self.to_rad(self.min_position.into()),
            self.to_rad(self.max_position.into()),
        )
    }

    /// Target speed bounds in rad/s.
    pub fn speed_limits(&self) -> (f64, f64) {
        (
            self.to_rad(self.lower_speed.into()),
            self.to_rad(self.upper_speed.into()),
        )
    }

    /// The position nearest `rad`, refused if outside the unit's limits.
    pub fn position_for(&self, axis: Axis, rad: f64) -> Result<i32, Error> {
        let p = (rad / self.rad_per_position()).round();
        if !(p >= self.min_position.into() && p <= self.max_position.into()) {
            let (min, max) = self.limits();
            return Err(Error::OutOfRange {
                axis,
                quantity: "position (rad)",
                value: rad,
                min,
                max,
            });
        }
        Ok(p as i32)
    }

    /// Positions/s nearest `rad_s`, refused outside `lo..=hi` positions/s.
    fn rate_for(
        &self,
        axis: Axis,
        quantity: &'static str,
        rad_s: f64,
        lo: i32,
        hi: i32,
    ) -> Result<i32, Error> {
        let p = (rad_s / self.rad_per_position()).round();
        if !(p >= lo.into() && p <= hi.into()) {
            return Err(Error::OutOfRange {
                axis,
                quantity,
                value: rad_s,
                min: self.to_rad(lo.into()),
                max: self.to_rad(hi.into()),
            });
        }
        Ok(p as i32)
    }
}

/// Counters the caller can read: what was skipped on the line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Lines that were not the awaited reply (noise, unsolicited text).
    pub garbled_lines: u64,
    /// Bytes skipped: garbled lines, noise before a reply, unfinished lines flushed.
    pub garbage_bytes: u64,
    /// Late replies of timed-out commands, consumed before the next reply.
    pub stale_replies: u64,
    /// `!P` / `!T` limit hits reported outside a reply.
    pub limit_hits: u64,
    /// Successful (re)connects, the first one included.
    pub connects: u64,
}

/// An open serial device and what has been read from it.
struct Port {
    fd: OwnedFd,
    lines: LineReader,
}

/// A Directed Perception PTU-46-70 on a serial device.
pub struct Ptu {
    path: PathBuf,
    baud: u32,
    reply_timeout: Duration,
    port: Option<Port>,
    axes: [AxisInfo; 2],
    stats: Stats,
    /// Deadlines of replies still owed by commands that timed out, oldest first.
    stale: VecDeque<Instant>,
}

impl Ptu {
    /// Open `path` at `baud` and run the connect sequence. `reply_timeout` bounds every
    /// ordinary command; [`await_motion`](Self::await_motion) and [`reset`](Self::reset) take
    /// their own.
    pub fn open(path: &Path, baud: u32, reply_timeout: Duration) -> Result<Ptu, Error> {
        let empty = AxisInfo {
            resolution_arcsec: 0.0,
            min_position: 0,
            max_position: 0,
            lower_speed: 0,
            upper_speed: 0,
        };
        let mut ptu = Ptu {
            path: path.to_owned(),
            baud,
            reply_timeout,
            port: None,
            axes: [empty; 2],
            stats: Stats::default(),
            stale: VecDeque::new(),
        };
        ptu.reconnect()?;
        Ok(ptu)
    }

    /// Close and reopen the device, then: terse feedback, echo off, and query resolutions,
    /// position limits and speed bounds.
    pub fn reconnect(&mut self) -> Result<(), Error> {
        self.port = None;
        self.stale.clear();
        let fd =
            hmctr_serial::open(&self.path, self.baud).map_err(|e| Error::Gone(e.to_string()))?;
        self.port = Some(Port {
            fd,
            lines: LineReader::new(),
        });
        let result = self.connect_sequence();
        match result {
            Ok(()) => self.stats.connects += 1,
            // Half-known unit: start over on the next call.
            Err(_) => self.port = None,
        }
        result
    }

    fn connect_sequence(&mut self) -> Result<(), Error> {
        // The unit may be in any mode (factory default: verbose with echo): both parse.
        self.expect_ack(&Command::SetFeedback(Feedback::Terse))?;
        self.expect_ack(&Command::SetEcho(false))?;
        for axis in Axis::BOTH {
            self.query_axis(axis)?;
        }
        Ok(())
    }

    pub fn is_connected(&self) -> bool {
        self.port.is_some()
    }

    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// What the unit reported for `axis`.
    pub fn axis(&self, axis: Axis) -> &AxisInfo {
        &self.axes[axis.index()]
    }

    /// Radians per position, as queried.
    pub fn resolution(&self, axis: Axis) -> f64 {
        self.axis(axis).rad_per_position()
    }

    /// Position limits (rad), as queried.
    pub fn limits(&self, axis: Axis) -> (f64, f64) {
        self.axis(axis).limits()
    }

    /// Target speed bounds (rad/s), as queried.
    pub fn speed_limits(&self, axis: Axis) -> (f64, f64) {
        self.axis(axis).speed_limits()
    }

    // --- motion -------------------------------------------------------------------------

    /// Command the pan angle (rad). In slaved mode it waits for [`await_motion`](Self::await_motion).
    pub fn set_pan(&mut self, rad: f64) -> Result<(), Error> {
        self.set_axis(Axis::Pan, rad)
    }

    pub fn set_tilt(&mut self, rad: f64) -> Result<(), Error> {
        self.set_axis(Axis::Tilt, rad)
    }

    /// Both axes; neither is sent unless both are within limits.
    pub fn set_pan_tilt(&mut self, pan: f64, tilt: f64) -> Result<(), Error> {
        let p = self.axis(Axis::Pan).position_for(Axis::Pan, pan)?;
        let t = self.axis(Axis::Tilt).position_for(Axis::Tilt, tilt)?;
        self.expect_ack(&Command::SetPosition(Axis::Pan, p))?;
        self.expect_ack(&Command::SetPosition(Axis::Tilt, t))
    }

    pub fn set_axis(&mut self, axis: Axis, rad: f64) -> Result<(), Error> {
        let p = self.axis(axis).position_for(axis, rad)?;
        self.expect_ack(&Command::SetPosition(axis, p))
    }

    /// Move `axis` by `rad` from where it is now (`PO`). The resulting angle is checked
    /// against the limits first, from a fresh position query.
    pub fn offset(&mut self, axis: Axis, rad: f64) -> Result<(), Error> {
        let now = self.query_number(&Command::QueryPosition(axis))?;
        let info = *self.axis(axis);
        let goal = info.position_for(axis, info.to_rad(now) + rad)?;
        self.expect_ack(&Command::SetOffset(axis, goal - now.round() as i32))
    }

    /// Current (pan, tilt), rad.
    pub fn position(&mut self) -> Result<(f64, f64), Error> {
        Ok((
            self.angle(&Command::QueryPosition(Axis::Pan), Axis::Pan)?,
            self.angle(&Command::QueryPosition(Axis::Tilt), Axis::Tilt)?,
        ))
    }

    /// Desired (pan, tilt), rad.
    pub fn target(&mut self) -> Result<(f64, f64), Error> {
        Ok((
            self.angle(&Command::QueryTarget(Axis::Pan), Axis::Pan)?,
            self.angle(&Command::QueryTarget(Axis::Tilt), Axis::Tilt)?,
        ))
    }

    /// Speed `axis` is moving at now (rad/s, magnitude).
    pub fn current_speed(&mut self, axis: Axis) -> Result<f64, Error> {
        self.angle(&Command::QueryCurrentSpeed(axis), axis)
    }

    /// `A`: returns once every commanded position is reached (in slaved mode it first starts
    /// the pending ones), or `Timeout` after `timeout` (the unit keeps moving).
    pub fn await_motion(&mut self, timeout: Duration) -> Result<(), Error> {
        self.expect_ack_within(&Command::Await, timeout)
    }

    /// `H`: both axes decelerate to a stop; pending slaved commands are dropped.
    pub fn halt(&mut self) -> Result<(), Error> {
        self.expect_ack(&Command::Halt(None))
    }

    /// `HP` / `HT`.
    pub fn halt_axis(&mut self, axis: Axis) -> Result<(), Error> {
        self.expect_ack(&Command::Halt(Some(axis)))
    }

    /// `R`: reset with self-calibration. The unit sweeps both axes to their stops and back to
    /// 0; `timeout` must cover the sweep. Limits and resolutions are queried again after.
    pub fn reset(&mut self, timeout: Duration) -> Result<(), Error> {
        self.expect_ack_within(&Command::Reset, timeout)?;
        for axis in Axis::BOTH {
            self.query_axis(axis)?;
        }
        Ok(())
    }

    pub fn set_execution_mode(&mut self, mode: ExecutionMode) -> Result<(), Error> {
        self.expect_ack(&Command::Execution(mode))
    }

    // --- speeds (rad/s, rad/s²) ---------------------------------------------------------

    /// Target speed of `axis`; refused outside the queried speed bounds.
    pub fn set_speed(&mut self, axis: Axis, rad_s: f64) -> Result<(), Error> {
        let info = *self.axis(axis);
        let n = info.rate_for(
            axis,
            "speed (rad/s)",
            rad_s,
            info.lower_speed,
            info.upper_speed,
        )?;
        self.expect_ack(&Command::Set(axis, SpeedParam::Target, n))
    }

    pub fn speed(&mut self, axis: Axis) -> Result<f64, Error> {
        self.angle(&Command::Query(axis, SpeedParam::Target), axis)
    }

    /// Acceleration (rad/s², > 0). Not on the fly on the real unit.
    pub fn set_acceleration(&mut self, axis: Axis, rad_s2: f64) -> Result<(), Error> {
        let info = *self.axis(axis);
        let n = info.rate_for(axis, "acceleration (rad/s²)", rad_s2, 1, i32::MAX)?;
        self.expect_ack(&Command::Set(axis, SpeedParam::Acceleration, n))
    }

    pub fn acceleration(&mut self, axis: Axis) -> Result<f64, Error> {
        self.angle(&Command::Query(axis, SpeedParam::Acceleration), axis)
    }

    /// Base (start-up) speed, reached without ramping; at most the upper speed bound.
    pub fn set_base_speed(&mut self, axis: Axis, rad_s: f64) -> Result<(), Error> {
        let info = *self.axis(axis);
        let n = info.rate_for(axis, "base speed (rad/s)", rad_s, 0, info.upper_speed)?;
        self.expect_ack(&Command::Set(axis, SpeedParam::Base, n))
    }

    pub fn base_speed(&mut self, axis: Axis) -> Result<f64, Error> {
        self.angle(&Command::Query(axis, SpeedParam::Base), axis)
    }

    /// Bounds of target speed commands (rad/s). The unit refuses bounds beyond its hardware;
    /// the cached bounds are queried again either way.
    pub fn set_speed_limits(&mut self, axis: Axis, lower: f64, upper: f64) -> Result<(), Error> {
        let info = *self.axis(axis);
        // Also refuses NaN.
        if lower.partial_cmp(&upper).is_none_or(|o| o.is_gt()) {
            return Err(Error::OutOfRange {
                axis,
                quantity: "lower speed limit (rad/s)",
                value: lower,
                min: 0.0,
                max: upper,
            });
        }
        let lo = info.rate_for(axis, "lower speed limit (rad/s)", lower, 0, i32::MAX)?;
        let hi = info.rate_for(axis, "upper speed limit (rad/s)", upper, 0, i32::MAX)?;
        // Raise the upper bound first, so the lower one never crosses it on the way.
        let order = if lo > info.upper_speed {
            [(SpeedParam::Upper, hi), (SpeedParam::Lower, lo)]
        } else {
            [(SpeedParam::Lower, lo), (SpeedParam::Upper, hi)]
        };
        let mut result = Ok(());
        for (param, n) in order {
            result = self.expect_ack(&Command::Set(axis, param, n));
            if result.is_err() {
                break;
            }
        }
        let requery = self.query_axis(axis);
        result.and(requery)
    }

    // --- feedback and echo --------------------------------------------------------------

    /// `FT` / `FV`. Both are parsed; terse is shorter on the wire.
    pub fn set_feedback(&mut self, mode: Feedback) -> Result<(), Error> {
        self.expect_ack(&Command::SetFeedback(mode))
    }

    pub fn feedback(&mut self) -> Result<Feedback, Error> {
        match self.exchange(&Command::QueryFeedback, self.reply_timeout)? {
            Value::Feedback(f) => Ok(f),
            other => Err(Error::Garbled(format!("{other:?}"))),
        }
    }

    /// `EE` / `ED`. Echoed commands are recognised and stripped.
    pub fn set_echo(&mut self, on: bool) -> Result<(), Error> {
        self.expect_ack(&Command::SetEcho(on))
    }

    pub fn echo(&mut self) -> Result<bool, Error> {
        match self.exchange(&Command::QueryEcho, self.reply_timeout)? {
            Value::Echo(e) => Ok(e),
            other => Err(Error::Garbled(format!("{other:?}"))),
        }
    }

    /// Send any command and return the unit's reply as it is (a refusal is `Ok(Refused)`).
    /// No limit checks: this is how the unit's own refusals are exercised.
    pub fn command(&mut self, command: &Command, timeout: Duration) -> Result<Reply, Error> {
        self.transact(command, timeout)
    }

    // --- internals ----------------------------------------------------------------------

    fn query_axis(&mut self, axis: Axis) -> Result<(), Error> {
        let resolution_arcsec = self.query_number(&Command::QueryResolution(axis))?;
        if !(resolution_arcsec.is_finite() && resolution_arcsec > 0.0) {
            return Err(Error::Garbled(format!(
                "{axis} resolution {resolution_arcsec} arc-seconds per position"
            )));
        }
        let int = |v: f64| v.round() as i32;
        let info = AxisInfo {
            resolution_arcsec,
            min_position: int(self.query_number(&Command::QueryMin(axis))?),
            max_position: int(self.query_number(&Command::QueryMax(axis))?),
            lower_speed: int(self.query_number(&Command::Query(axis, SpeedParam::Lower))?),
            upper_speed: int(self.query_number(&Command::Query(axis, SpeedParam::Upper))?),
        };
        self.axes[axis.index()] = info;
        Ok(())
    }

    fn angle(&mut self, command: &Command, axis: Axis) -> Result<f64, Error> {
        let n = self.query_number(command)?;
        Ok(self.axis(axis).to_rad(n))
    }

    fn query_number(&mut self, command: &Command) -> Result<f64, Error> {
        match self.exchange(command, self.reply_timeout)? {
            Value::Number(n) => Ok(n),
            other => Err(Error::Garbled(format!("{other:?}"))),
        }
    }

    fn expect_ack(&mut self, command: &Command) -> Result<(), Error> {
        self.expect_ack_within(command, self.reply_timeout)
    }

    fn expect_ack_within(&mut self, command: &Command, timeout: Duration) -> Result<(), Error> {
        match self.transact(command, timeout)? {
            Reply::Ack => Ok(()),
            Reply::Refused(text) => Err(refused(command, text)),
            Reply::Value(v) => Err(Error::Garbled(format!("{v:?}"))),
        }
    }

    /// A query: its value, or the unit's refusal as an error.
    fn exchange(&mut self, command: &Command, timeout: Duration) -> Result<Value, Error> {
        match self.transact(command, timeout)? {
            Reply::Value(v) => Ok(v),
            Reply::Refused(text) => Err(refused(command, text)),
            Reply::Ack => Err(Error::Garbled("*".into())),
        }
    }

    /// Send `command` and wait at most `timeout` for its reply.
    fn transact(&mut self, command: &Command, timeout: Duration) -> Result<Reply, Error> {
        if self.port.is_none() {
            self.reconnect()?;
        }
        let wire = command.wire();
        self.drain(command)?;
        let start = Instant::now();
        let deadline = start + timeout;
        self.write_all(wire.as_bytes(), deadline, timeout)?;
        let mut last_garbled: Option<Vec<u8>> = None;
        loop {
            while let Some(line) = self.port_mut().lines.next_line() {
                if let Some(reply) = self.take_line(&line, command, &mut last_garbled) {
                    return Ok(reply);
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(match last_garbled {
                    // Our reply was probably the garbled line: nothing more to expect.
                    Some(line) => Error::Garbled(String::from_utf8_lossy(&line).into_owned()),
                    None => {
                        let late = if command.is_long() {
                            LATE_LONG_REPLY
                        } else {
                            LATE_REPLY
                        };
                        self.stale.push_back(now + late);
                        Error::Timeout {
                            command: wire.trim().to_owned(),
                            after: timeout,
                        }
                    }
                });
            }
            self.read_some((deadline - now).min(POLL_SLICE))?;
        }
    }

    /// One complete line while `command` awaits its reply.
    fn take_line(
        &mut self,
        line: &[u8],
        command: &Command,
        last_garbled: &mut Option<Vec<u8>>,
    ) -> Option<Reply> {
        self.prune_stale();
        if !self.stale.is_empty() && looks_like_reply(line) {
            // Replies come in order: an owed one comes before ours.
            self.stale.pop_front();
            self.stats.stale_replies += 1;
            return None;
        }
        match classify(line, command) {
            Line::Reply { reply, junk } => {
                if junk > 0 {
                    self.stats.garbled_lines += 1;
                    self.stats.garbage_bytes += junk as u64;
                }
                Some(reply)
            }
            Line::LimitHits(n) => {
                self.stats.limit_hits += u64::from(n);
                None
            }
            Line::Other => {
                self.stats.garbled_lines += 1;
                self.stats.garbage_bytes += line.len() as u64;
                *last_garbled = Some(line.to_vec());
                None
            }
        }
    }

    /// Before sending: take in whatever is waiting. Owed replies are consumed; the rest is
    /// noise, counted and dropped.
    fn drain(&mut self, command: &Command) -> Result<(), Error> {
        loop {
            let mut buf = [0u8; 512];
            match read_now(self.port_mut().fd.as_fd(), &mut buf) {
                Read::Bytes(n) => self.port_mut().lines.push(&buf[..n]),
                Read::Nothing => break,
                Read::Gone => return Err(self.gone("read: device closed")),
            }
        }
        while let Some(line) = self.port_mut().lines.next_line() {
            self.prune_stale();
            if !self.stale.is_empty() && looks_like_reply(&line) {
                self.stale.pop_front();
                self.stats.stale_replies += 1;
            } else if let Line::LimitHits(n) = classify(&line, command) {
                self.stats.limit_hits += u64::from(n);
            } else {
                self.stats.garbled_lines += 1;
                self.stats.garbage_bytes += line.len() as u64;
            }
        }
        // An unfinished line may be the start of an owed reply; otherwise it is noise that
        // would merge with our reply.
        self.prune_stale();
        if self.stale.is_empty() {
            let port = self.port_mut();
            let n = port.lines.discard_partial() as u64
                + std::mem::take(&mut port.lines.overflow_bytes);
            self.stats.garbage_bytes += n;
        }
        Ok(())
    }

    fn prune_stale(&mut self) {
        let now = Instant::now();
        while self.stale.front().is_some_and(|&d| d <= now) {
            self.stale.pop_front();
        }
    }

    fn read_some(&mut self, wait: Duration) -> Result<(), Error> {
        if !wait_readable(self.port_mut().fd.as_fd(), wait) {
            return Ok(());
        }
        let mut buf = [0u8; 512];
        match read_now(self.port_mut().fd.as_fd(), &mut buf) {
            Read::Bytes(n) => {
                self.port_mut().lines.push(&buf[..n]);
                Ok(())
            }
            Read::Nothing => Ok(()),
            Read::Gone => Err(self.gone("read: device closed")),
        }
    }

    fn write_all(
        &mut self,
        bytes: &[u8],
        deadline: Instant,
        timeout: Duration,
    ) -> Result<(), Error> {
        let command = String::from_utf8_lossy(bytes).trim().to_owned();
        let mut bytes = bytes;
        while !bytes.is_empty() {
            match write_now(self.port_mut().fd.as_fd(), bytes) {
                Ok(0) => {
                    // The device is not taking bytes (a stalled unit's input buffer is full).
                    if Instant::now() >= deadline {
                        return Err(Error::Timeout {
                            command,
                            after: timeout,
                        });
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Ok(n) => bytes = &bytes[n..],
                Err(e) => return Err(self.gone(&format!("write: {e}"))),
            }
        }
        Ok(())
    }

    fn gone(&mut self, why: &str) -> Error {
        self.port = None;
        self.stale.clear();
        Error::Gone(format!("{}: {why}", self.path.display()))
    }

    fn port_mut(&mut self) -> &mut Port {
        self.port.as_mut().expect("transact opens the port first")
    }
}

fn refused(command: &Command, text: String) -> Error {
    Error::Refused {
        command: command.wire().trim().to_owned(),
        text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ptu_46_70() -> AxisInfo {
        AxisInfo {
            resolution_arcsec: 46.2857,
            min_position: -12444,
            max_position: 12444,
            lower_speed: 39,
            upper_speed: 4667,
        }
    }

    #[test]
    fn positions_convert_with_the_queried_resolution() {
        let a = ptu_46_70();
        // 46.2857 arc-seconds = 0.0128571°.
        assert!((a.rad_per_position().to_degrees() - 0.012_857_14).abs() < 1e-8);
        assert_eq!(a.position_for(Axis::Pan, 30f64.to_radians()).unwrap(), 2333);
        // The manual's 46-17.5 example: 21.3° at 185.1428"/position is 414 positions.
        let b = AxisInfo {
            resolution_arcsec: 185.1428,
            ..a
        };
        assert_eq!(
            b.position_for(Axis::Pan, 21.3f64.to_radians()).unwrap(),
            414
        );
        let (lo, hi) = a.limits();
        assert!((hi.to_degrees() - 160.0).abs() < 0.01 && (lo + hi).abs() < 1e-12);
    }

    #[test]
    fn beyond_limits_is_refused_with_the_numbers() {
        let a = ptu_46_70();
        let err = a.position_for(Axis::Tilt, 161f64.to_radians()).unwrap_err();
        match err {
            Error::OutOfRange {
                axis,
                value,
                min,
                max,
                ..
            } => {
                assert_eq!(axis, Axis::Tilt);
                assert_eq!(value, 161f64.to_radians());
                assert!(min < 0.0 && max < value);
            }
            e => panic!("{e:?}"),
        }
        assert!(a.position_for(Axis::Pan, f64::NAN).is_err());
        assert!(a.position_for(Axis::Pan, f64::INFINITY).is_err());
        // The limit itself is allowed.
        assert_eq!(a.position_for(Axis::Pan, a.limits().1).unwrap(), 12444);
        let msg = a.position_for(Axis::Pan, 4.0).unwrap_err().to_string();
        assert!(msg.contains("Pan position (rad) 4"), "{msg}");
    }

    #[test]
    fn speeds_are_checked_against_the_queried_bounds() {
        let a = ptu_46_70();
        let ok = a
            .rate_for(
                Axis::Pan,
                "speed",
                30f64.to_radians(),
                a.lower_speed,
                a.upper_speed,
            )
            .unwrap();
        assert_eq!(ok, 2333);
        assert!(a
            .rate_for(
                Axis::Pan,
                "speed",
                61f64.to_radians(),
                a.lower_speed,
                a.upper_speed
            )
            .is_err());
        assert!(a
            .rate_for(Axis::Pan, "speed", 0.0, a.lower_speed, a.upper_speed)
            .is_err());
    }

    #[test]
    fn opening_a_missing_device_is_gone() {
        let err = Ptu::open(
            Path::new("/nonexistent/ptu"),
            9600,
            Duration::from_millis(100),
        )
        .err()
        .unwrap();
        assert!(matches!(err, Error::Gone(_)), "{err:?}");
    }
}
