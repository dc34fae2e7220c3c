//! The AccuRange 4000 serial protocol, without I/O: command bytes, and a stream parser for the
//! sample records the sensor sends. Units here are the wire's (µs, inches, 0.01 in, 0.1 mm);
//! everything the parser hands out is SI (m).
//!
//! From the AR4000 User's Manual (LLL004001 rev 2.7, §9 "Serial Communications" and §13.1
//! "Command Quick Reference"):
//!
//! * 8 data bits, no parity, 1 stop bit; 9600 baud by default.
//! * `S<interval>` — sample interval in µs, 20 ..= 9 999 999 (default `S200000`, 5 samples/s).
//! * `F<max range>` — maximum range in inches, 0 ..= 99 999 (default 650 in).
//! * `A<mode>` — enable serial output: mode 1 calibrated in inches (the default), 2
//!   uncalibrated (raw range, signal amplitude, ambient light, temperature), 3 flow control,
//!   4 calibrated in millimetres. The mode is sent as the ASCII digit (`"1"`) or as the byte
//!   value (`1`); we read the manual's "“1” or 1" as: an ASCII digit selects ASCII output, a
//!   byte value binary output (*assumption*: the manual's sentence saying so was not found).
//! * `V1234` — show the firmware revision.
//! * ASCII calibrated output in inches: `[DD]D.DD<CR><LF>`, one line per sample.
//! * In binary, multi-byte values go most significant byte first.
//! * A reading whose signal is out of the valid amplitude window is sent as distance zero; we
//!   send every no-return reading that way (*assumption*: the manual describes the zero for the
//!   amplitude window; beyond the maximum range and into empty space it is our choice).
//!
//! Where the manual's exact bytes were not found, the closest documented form is used and
//! marked *assumption* (the simulator, `hmctr-sim lrf`, implements the same choices
//! independently):
//!
//! * Commands with a numeric argument end with CR (`S20000\r`); `A` is two bytes, no CR.
//! * ASCII calibrated in millimetres: `[DDDD]D.D<CR><LF>` (0.1 mm).
//! * ASCII uncalibrated: `<range counts> <amplitude> <ambient> <temperature><CR><LF>`, decimal.
//! * Binary records are 7 bits per byte so a reader can resynchronise after line noise: the
//!   first byte has bit 7 set, the rest have it clear. First byte: bit 6 = uncalibrated, bit 5
//!   = millimetres (calibrated only; 0 for uncalibrated), bits 4..0 = the top bits of the
//!   distance. Calibrated: 3 bytes, a 19-bit distance in 0.01 in or 0.1 mm. Uncalibrated:
//!   9 bytes, 19-bit range counts, then amplitude, ambient, temperature as 14-bit pairs.
//! * Uncalibrated range counts span the maximum range (`F`): one count is
//!   max range / [`UNCALIBRATED_FULL_SCALE`] (the manual: "the size of the sensor count units
//!   … will depend on the maximum range and sample rate"; the sample rate is left out here).
//! * `V1234` is answered by one line `V<revision>`.

use std::collections::VecDeque;
use std::time::Duration;

/// One inch, m (exact).
pub const INCH: f64 = 0.0254;

/// Default line rate.
pub const DEFAULT_BAUD: u32 = 9600;

/// `S` bounds, µs.
pub const MIN_SAMPLE_INTERVAL_US: u32 = 20;
pub const MAX_SAMPLE_INTERVAL_US: u32 = 9_999_999;
/// `F` bound, inches.
pub const MAX_MAX_RANGE_IN: u32 = 99_999;
/// Factory defaults.
pub const DEFAULT_SAMPLE_INTERVAL_US: u32 = 200_000;
pub const DEFAULT_MAX_RANGE_IN: u32 = 650;

/// Largest value of a 19-bit binary field (and the uncalibrated full-scale count).
pub const UNCALIBRATED_FULL_SCALE: u32 = (1 << 19) - 1;
/// Largest amplitude the sensor reports (the manual's maximum valid amplitude default).
pub const MAX_AMPLITUDE: u16 = 1023;
/// Largest value of a 14-bit binary field.
const MAX_14: u16 = (1 << 14) - 1;

/// Bytes of the binary records.
pub const BINARY_CALIBRATED_LEN: usize = 3;
pub const BINARY_UNCALIBRATED_LEN: usize = 9;

/// Longest ASCII line accepted (the longest valid one, uncalibrated, is 30 bytes).
const MAX_LINE: usize = 40;

/// What the sensor sends each sample (the `A` mode values 1, 2, 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Output {
    /// Calibrated distance in inches (mode 1, the default).
    Inches,
    /// Raw range, amplitude, ambient light, temperature (mode 2).
    Uncalibrated,
    /// Calibrated distance in millimetres (mode 4).
    Millimetres,
}

impl Output {
    fn code(self) -> u8 {
        match self {
            Output::Inches => 1,
            Output::Uncalibrated => 2,
            Output::Millimetres => 4,
        }
    }
}

/// ASCII lines or binary records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    Ascii,
    Binary,
}

/// An output selection (one `A` command).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OutputMode {
    pub output: Output,
    pub format: Format,
}

impl OutputMode {
    /// Factory default: ASCII, calibrated, inches.
    pub const DEFAULT: OutputMode = OutputMode {
        output: Output::Inches,
        format: Format::Ascii,
    };

    pub const fn new(output: Output, format: Format) -> Self {
        Self { output, format }
    }

    /// All six selections this driver knows.
    pub fn all() -> [OutputMode; 6] {
        let mut out = [Self::DEFAULT; 6];
        let mut i = 0;
        for format in [Format::Ascii, Format::Binary] {
            for output in [Output::Inches, Output::Millimetres, Output::Uncalibrated] {
                out[i] = OutputMode { output, format };
                i += 1;
            }
        }
        out
    }
}

impl Default for OutputMode {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A setting outside what the sensor takes (the command is not built).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error(
        "sample interval {0:?} is outside {MIN_SAMPLE_INTERVAL_US} ..= {MAX_SAMPLE_INTERVAL_US} µs"
    )]
    SampleInterval(Duration),
    /// Metres.
    #[error("maximum range {0} m is outside 0 ..= {MAX_MAX_RANGE_IN} in")]
    MaxRange(f64),
}

/// A command to the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// `S`: sample interval, µs.
    SampleInterval(u32),
    /// `F`: maximum range, inches.
    MaxRange(u32),
    /// `A`: output selection.
    Output(OutputMode),
    /// `V1234`: firmware revision.
    Version,
}

impl Command {
    /// `S` for `interval`, refused (with the reason) outside 20 µs ..= 9.999999 s.
    pub fn sample_interval(interval: Duration) -> Result<Self, CommandError> {
        let us = interval.as_micros();
        if !(u128::from(MIN_SAMPLE_INTERVAL_US)..=u128::from(MAX_SAMPLE_INTERVAL_US)).contains(&us)
        {
            return Err(CommandError::SampleInterval(interval));
        }
        Ok(Command::SampleInterval(us as u32))
    }

    /// `F` for `max_range` metres (rounded to whole inches), refused outside 0 ..= 99 999 in.
    pub fn max_range(max_range: f64) -> Result<Self, CommandError> {
        let inches = (max_range / INCH).round();
        if !(0.0..=f64::from(MAX_MAX_RANGE_IN)).contains(&inches) {
            return Err(CommandError::MaxRange(max_range));
        }
        Ok(Command::MaxRange(inches as u32))
    }

    /// The bytes on the wire.
    pub fn encode(&self) -> Vec<u8> {
        match *self {
            Command::SampleInterval(us) => format!("S{us}\r").into_bytes(),
            Command::MaxRange(inches) => format!("F{inches}\r").into_bytes(),
            Command::Output(mode) => {
                let code = mode.output.code();
                let byte = match mode.format {
                    Format::Ascii => b'0' + code,
                    Format::Binary => code,
                };
                vec![b'A', byte]
            }
            Command::Version => b"V1234".to_vec(),
        }
    }
}

/// A calibrated reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// Distance from the sensor's zero point, m.
    Distance(f64),
    /// No usable return: nothing within the maximum range, or too weak a signal (sent as 0).
    NoReturn,
}

impl Range {
    pub fn distance(&self) -> Option<f64> {
        match *self {
            Range::Distance(d) => Some(d),
            Range::NoReturn => None,
        }
    }
}

/// An uncalibrated sample, in the sensor's own units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Raw {
    /// Uncorrected range, counts of max range / [`UNCALIBRATED_FULL_SCALE`]; 0 = no return.
    pub counts: u32,
    /// Reflected signal amplitude, 0 ..= 1023.
    pub amplitude: u16,
    /// Background light level, sensor units.
    pub ambient: u16,
    /// Sensor temperature, sensor units.
    pub temperature: u16,
}

impl Raw {
    /// The range in metres for a sensor whose maximum range is `max_range` m, if any return.
    pub fn distance(&self, max_range: f64) -> Option<f64> {
        (self.counts > 0)
            .then(|| f64::from(self.counts) * max_range / f64::from(UNCALIBRATED_FULL_SCALE))
    }
}

/// One sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    Calibrated(Range),
    Uncalibrated(Raw),
}

/// What the parser found in the stream.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// A sample, with the output selection it was sent in.
    Sample { sample: Sample, mode: OutputMode },
    /// The answer to `V1234`.
    Version(String),
    /// Bytes that are no record (line noise, a record cut short); skipped.
    Garbled,
}

/// Parser counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParserStats {
    /// Valid records (samples and version lines).
    pub records: u64,
    /// Garbled records skipped.
    pub garbled: u64,
    /// Bytes before the first record boundary (a record may have been cut by the open).
    pub skipped_bytes: u64,
}

/// Splits the byte stream into records, whatever the output selection: ASCII bytes are below
/// 0x80 and binary records start with a byte at or above it, so the stream describes itself.
///
/// An ASCII line counts only if it began right after a line feed: a line that follows line
/// noise or a binary record may be the tail of a record whose head was eaten, and the tail
/// of `123.45` is the valid-looking `3.45`.
#[derive(Debug, Default)]
pub struct Parser {
    line: Vec<u8>,
    /// The line in progress began after a LF.
    line_synced: bool,
    /// The line in progress grew beyond [`MAX_LINE`]; it is skipped up to its LF.
    line_overflow: bool,
    binary: Vec<u8>,
    /// A boundary (LF or binary start byte) has been seen since the start or the last reset.
    started: bool,
    records: VecDeque<Record>,
    stats: ParserStats,
}

impl Parser {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget everything in progress (after a reconnect); counters are kept.
    pub fn reset(&mut self) {
        *self = Self {
            stats: self.stats,
            ..Self::default()
        };
    }

    pub fn stats(&self) -> ParserStats {
        self.stats
    }

    /// Takes bytes as they arrived (any split is fine).
    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.byte(b);
        }
    }

    /// The next complete record, oldest first.
    pub fn next_record(&mut self) -> Option<Record> {
        self.records.pop_front()
    }

    fn emit(&mut self, record: Record) {
        match record {
            Record::Garbled => self.stats.garbled += 1,
            _ => self.stats.records += 1,
        }
        self.records.push_back(record);
    }

    fn byte(&mut self, b: u8) {
        if b & 0x80 != 0 {
            // A binary start byte ends whatever was in progress.
            self.abandon_line();
            if !self.binary.is_empty() {
                self.binary.clear();
                self.emit(Record::Garbled);
            }
            self.started = true;
            self.line_synced = false;
            self.binary.push(b);
            self.finish_binary_if_complete();
            return;
        }
        if !self.binary.is_empty() {
            self.binary.push(b);
            self.finish_binary_if_complete();
            return;
        }
        match b {
            b'\n' => {
                self.end_line();
                self.started = true;
                self.line_synced = true;
            }
            _ if self.line_overflow => {}
            _ if self.line.len() >= MAX_LINE => {
                self.line.clear();
                self.line_overflow = true;
            }
            _ => self.line.push(b),
        }
    }

    /// A line interrupted by a binary start byte: garbage, or a record cut short.
    fn abandon_line(&mut self) {
        if self.line.is_empty() && !self.line_overflow {
            return;
        }
        let n = self.line.len() as u64;
        self.line.clear();
        if !self.started {
            self.stats.skipped_bytes += n;
        } else {
            self.emit(Record::Garbled);
        }
        self.line_overflow = false;
    }

    fn end_line(&mut self) {
        let mut line = std::mem::take(&mut self.line);
        let overflow = std::mem::replace(&mut self.line_overflow, false);
        if !self.started {
            self.stats.skipped_bytes += line.len() as u64 + 1;
            return;
        }
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        if line.is_empty() && !overflow {
            // A bare line end carries nothing (a CR LF split from its record by noise).
            return;
        }
        let record = if overflow || !self.line_synced {
            Record::Garbled
        } else {
            parse_line(&line).unwrap_or(Record::Garbled)
        };
        self.emit(record);
    }

    fn finish_binary_if_complete(&mut self) {
        let start = self.binary[0];
        let len = if start & 0x40 != 0 {
            BINARY_UNCALIBRATED_LEN
        } else {
            BINARY_CALIBRATED_LEN
        };
        if self.binary.len() < len {
            return;
        }
        let record = parse_binary(&self.binary).unwrap_or(Record::Garbled);
        self.binary.clear();
        self.emit(record);
    }
}

/// One ASCII line, CR LF removed.
fn parse_line(line: &[u8]) -> Option<Record> {
    let text = std::str::from_utf8(line).ok()?;
    if let Some(rev) = text.strip_prefix('V') {
        let printable = rev.bytes().all(|c| c.is_ascii_graphic() || c == b' ');
        return (!rev.is_empty() && printable).then(|| Record::Version(rev.to_owned()));
    }
    if text.contains(' ') {
        let mut fields = text.split(' ');
        let mut field = |digits: usize, max: u32| {
            fields
                .next()
                .and_then(|f| decimal(f, digits))
                .filter(|&v| v <= max)
        };
        let counts = field(7, UNCALIBRATED_FULL_SCALE)?;
        let amplitude = field(4, MAX_AMPLITUDE.into())? as u16;
        let ambient = field(5, MAX_14.into())? as u16;
        let temperature = field(5, MAX_14.into())? as u16;
        if fields.next().is_some() {
            return None;
        }
        let raw = Raw {
            counts,
            amplitude,
            ambient,
            temperature,
        };
        return Some(sample(
            Sample::Uncalibrated(raw),
            Output::Uncalibrated,
            Format::Ascii,
        ));
    }
    let (int, frac) = text.split_once('.')?;
    let (output, int_digits, unit) = match frac.len() {
        2 => (Output::Inches, 3, 0.01 * INCH),
        1 => (Output::Millimetres, 5, 1e-4),
        _ => return None,
    };
    let whole = decimal(int, int_digits)?;
    let value = whole * 10u32.pow(frac.len() as u32) + decimal(frac, frac.len())?;
    Some(calibrated(value, unit, output, Format::Ascii))
}

/// 1 ..= `max_digits` decimal digits, nothing else.
fn decimal(s: &str, max_digits: usize) -> Option<u32> {
    if s.is_empty() || s.len() > max_digits || !s.bytes().all(|c| c.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

fn parse_binary(rec: &[u8]) -> Option<Record> {
    let start = rec[0];
    let top = u32::from(start & 0x1f);
    let seven = |i: usize| u32::from(rec[i]);
    let value19 = (top << 14) | (seven(1) << 7) | seven(2);
    if start & 0x40 == 0 {
        let (output, unit) = if start & 0x20 != 0 {
            (Output::Millimetres, 1e-4)
        } else {
            (Output::Inches, 0.01 * INCH)
        };
        return Some(calibrated(value19, unit, output, Format::Binary));
    }
    if start & 0x20 != 0 {
        return None; // no millimetre flag on uncalibrated records
    }
    let pair = |i: usize| ((seven(i) << 7) | seven(i + 1)) as u16;
    let raw = Raw {
        counts: value19,
        amplitude: pair(3),
        ambient: pair(5),
        temperature: pair(7),
    };
    if raw.amplitude > MAX_AMPLITUDE {
        return None;
    }
    Some(sample(
        Sample::Uncalibrated(raw),
        Output::Uncalibrated,
        Format::Binary,
    ))
}

fn calibrated(value: u32, unit: f64, output: Output, format: Format) -> Record {
    let range = if value == 0 {
        Range::NoReturn
    } else {
        Range::Distance(f64::from(value) * unit)
    };
    sample(Sample::Calibrated(range), output, format)
}

fn sample(sample: Sample, output: Output, format: Format) -> Record {
    Record::Sample {
        sample,
        mode: OutputMode { output, format },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_all(chunks: &[&[u8]]) -> (Vec<Record>, ParserStats) {
        let mut p = Parser::new();
        let mut out = Vec::new();
        for c in chunks {
            p.push(c);
            while let Some(r) = p.next_record() {
                out.push(r);
            }
        }
        (out, p.stats())
    }

    fn distance(r: &Record) -> f64 {
        match r {
            Record::Sample {
                sample: Sample::Calibrated(Range::Distance(d)),
                ..
            } => *d,
            other => panic!("not a distance: {other:?}"),
        }
    }

    /// What the simulator's encoder does, written again here from the format description.
    fn binary_calibrated(value: u32, mm: bool) -> [u8; 3] {
        [
            0x80 | if mm { 0x20 } else { 0 } | (value >> 14) as u8,
            ((value >> 7) & 0x7f) as u8,
            (value & 0x7f) as u8,
        ]
    }

    #[test]
    fn commands_encode_as_the_manual_writes_them() {
        let s = Command::sample_interval(Duration::from_millis(200)).unwrap();
        assert_eq!(s.encode(), b"S200000\r");
        assert_eq!(
            Command::max_range(650.0 * INCH).unwrap().encode(),
            b"F650\r"
        );
        // 2.0 m = 78.74 in → 79 in.
        assert_eq!(Command::max_range(2.0).unwrap(), Command::MaxRange(79));
        let a = |output, format| Command::Output(OutputMode { output, format }).encode();
        assert_eq!(a(Output::Inches, Format::Ascii), b"A1");
        assert_eq!(a(Output::Uncalibrated, Format::Ascii), b"A2");
        assert_eq!(a(Output::Millimetres, Format::Ascii), b"A4");
        assert_eq!(a(Output::Inches, Format::Binary), [b'A', 1]);
        assert_eq!(a(Output::Millimetres, Format::Binary), [b'A', 4]);
        assert_eq!(Command::Version.encode(), b"V1234");
    }

    #[test]
    fn out_of_range_arguments_are_refused_with_the_reason() {
        let e = Command::sample_interval(Duration::from_micros(19)).unwrap_err();
        assert_eq!(e, CommandError::SampleInterval(Duration::from_micros(19)));
        assert_eq!(
            e.to_string(),
            "sample interval 19µs is outside 20 ..= 9999999 µs"
        );
        assert!(Command::sample_interval(Duration::from_secs(10)).is_err());
        assert!(Command::sample_interval(Duration::from_micros(20)).is_ok());
        assert!(Command::max_range(-1.0).is_err());
        assert!(Command::max_range(100_000.0 * INCH).is_err());
        assert!(Command::max_range(f64::NAN).is_err());
        assert_eq!(Command::max_range(0.0), Ok(Command::MaxRange(0)));
    }

    #[test]
    fn ascii_inches_and_millimetres() {
        let (r, s) = parse_all(&[b"\n94.50\r\n0.00\r\n2400.3\r\n5.5\r\n"]);
        assert_eq!(r.len(), 4, "{r:?}");
        assert!((distance(&r[0]) - 94.50 * INCH).abs() < 1e-12);
        assert!(matches!(
            r[0],
            Record::Sample {
                mode: OutputMode::DEFAULT,
                ..
            }
        ));
        assert_eq!(
            r[1],
            Record::Sample {
                sample: Sample::Calibrated(Range::NoReturn),
                mode: OutputMode::DEFAULT
            }
        );
        assert!((distance(&r[2]) - 2.4003).abs() < 1e-12);
        assert!((distance(&r[3]) - 0.0055).abs() < 1e-12);
        assert!(matches!(
            r[3],
            Record::Sample {
                mode: OutputMode {
                    output: Output::Millimetres,
                    format: Format::Ascii
                },
                ..
            }
        ));
        assert_eq!(s.garbled, 0);
        assert_eq!(s.records, 4);
    }

    #[test]
    fn a_line_split_across_reads_is_one_record() {
        let (r, s) = parse_all(&[b"\n9", b"4.", b"5", b"0\r", b"\n", b"1", b"2.00\r\n"]);
        assert_eq!(r.len(), 2);
        assert!((distance(&r[0]) - 94.5 * INCH).abs() < 1e-12);
        assert!((distance(&r[1]) - 12.0 * INCH).abs() < 1e-12);
        assert_eq!(s.garbled, 0);
    }

    #[test]
    fn bytes_before_the_first_boundary_are_skipped_not_garbled() {
        // Opened mid-record: "4.50\r\n" is the tail of "94.50".
        let (r, s) = parse_all(&[b"4.50\r\n94.51\r\n"]);
        assert_eq!(r.len(), 1);
        assert!((distance(&r[0]) - 94.51 * INCH).abs() < 1e-12);
        assert_eq!((s.garbled, s.skipped_bytes), (0, 6));
    }

    #[test]
    fn malformed_lines_are_garbled_and_later_lines_fine() {
        let bad: [&[u8]; 9] = [
            b"94.5\r\n",       // one decimal is millimetres: "94.5" is fine…
            b"1234.56\r\n",    // …but inches have at most three integer digits
            b"94.567\r\n",     // three decimals: neither
            b"9x.50\r\n",      // not a digit
            b".50\r\n",        // no integer digit
            b"94,50\r\n",      // no point
            b"1 2 3\r\n",      // uncalibrated needs four fields
            b"1 2000 3 4\r\n", // amplitude above 1023
            b"V\r\n",          // version without text
        ];
        let mut chunks: Vec<&[u8]> = vec![b"\n"];
        chunks.extend(bad);
        chunks.push(b"12.34\r\n");
        let (r, s) = parse_all(&chunks);
        assert_eq!(s.garbled, 8, "{r:?}");
        assert!((distance(&r[0]) - 0.0945).abs() < 1e-12);
        assert!((distance(r.last().unwrap()) - 12.34 * INCH).abs() < 1e-12);
    }

    #[test]
    fn random_noise_never_panics_and_the_stream_recovers() {
        // Deterministic pseudo-random noise, every byte value.
        let mut x: u32 = 12345;
        let noise: Vec<u8> = (0..5000)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as u8
            })
            .collect();
        let mut p = Parser::new();
        p.push(b"\n");
        for chunk in noise.chunks(7) {
            p.push(chunk);
        }
        let before = p.stats();
        assert!(before.garbled > 10, "{before:?}");
        while p.next_record().is_some() {}
        // After noise: a binary start byte resynchronises, then a line end.
        p.push(&binary_calibrated(1234, false));
        p.push(b"\r\n12.34\r\n");
        let mut good = Vec::new();
        while let Some(r) = p.next_record() {
            // What the noise left in progress is cut by the start byte.
            if r != Record::Garbled {
                good.push(r);
            }
        }
        assert_eq!(good.len(), 2, "{good:?}");
        assert!((distance(&good[0]) - 12.34 * INCH).abs() < 1e-12);
        assert!((distance(&good[1]) - 12.34 * INCH).abs() < 1e-12);
    }

    #[test]
    fn the_tail_of_an_eaten_record_is_not_believed() {
        // Noise ending in a binary start byte eats "12" of "123.45"; "3.45" is left.
        let (r, s) = parse_all(&[b"\n", &[b'x', 0x9c], b"123.45\r\n", b"123.45\r\n"]);
        // "x" cut by the start byte, the start byte + "12" read as a (wrong-looking) binary
        // record, then "3.45" not synced: garbled; the next full line is fine.
        assert_eq!(s.garbled, 2, "{r:?}");
        assert!(matches!(
            r[1],
            Record::Sample {
                mode: OutputMode {
                    format: Format::Binary,
                    ..
                },
                ..
            }
        ));
        assert_eq!(r[2], Record::Garbled);
        assert!((distance(&r[3]) - 123.45 * INCH).abs() < 1e-12);
    }

    #[test]
    fn overlong_lines_are_one_garbled_record() {
        let long = vec![b'7'; 500];
        let (r, s) = parse_all(&[b"\n", &long, b"\r\n1.00\r\n"]);
        assert_eq!(s.garbled, 1);
        assert_eq!(r.len(), 2);
    }

    #[test]
    fn binary_calibrated_inches_and_millimetres() {
        let mut bytes = Vec::new();
        bytes.extend(binary_calibrated(9450, false)); // 94.50 in
        bytes.extend(binary_calibrated(24_003, true)); // 2400.3 mm
        bytes.extend(binary_calibrated(0, false));
        bytes.extend(binary_calibrated(UNCALIBRATED_FULL_SCALE, false));
        // Split every which way.
        let chunks: Vec<&[u8]> = bytes.chunks(2).collect();
        let (r, s) = parse_all(&chunks);
        assert_eq!(s.garbled, 0);
        assert!((distance(&r[0]) - 94.5 * INCH).abs() < 1e-12);
        assert!((distance(&r[1]) - 2.4003).abs() < 1e-12);
        assert!(matches!(
            r[1],
            Record::Sample {
                mode: OutputMode {
                    output: Output::Millimetres,
                    format: Format::Binary
                },
                ..
            }
        ));
        assert!(matches!(
            r[2],
            Record::Sample {
                sample: Sample::Calibrated(Range::NoReturn),
                ..
            }
        ));
        assert!((distance(&r[3]) - 5242.87 * INCH).abs() < 1e-9);
    }

    #[test]
    fn binary_cut_short_is_garbled_and_the_next_start_byte_resyncs() {
        let full = binary_calibrated(9450, false);
        let (r, s) = parse_all(&[&full[..2], &full, b"\x05\x06", &full]);
        // The cut record, then a good one, then two stray continuation bytes (a line that
        // the next start byte cuts), then a good one.
        assert_eq!(s.garbled, 2, "{r:?}");
        assert_eq!(r.len(), 4);
        assert!((distance(&r[1]) - 94.5 * INCH).abs() < 1e-12);
        assert!((distance(&r[3]) - 94.5 * INCH).abs() < 1e-12);
    }

    #[test]
    fn uncalibrated_ascii_and_binary() {
        let (r, s) = parse_all(&[b"\n", b"123456 800 12 345\r\n", b"0 0 12 345\r\n"]);
        assert_eq!(s.garbled, 0);
        let raw = |r: &Record| match r {
            Record::Sample {
                sample: Sample::Uncalibrated(raw),
                ..
            } => *raw,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            raw(&r[0]),
            Raw {
                counts: 123_456,
                amplitude: 800,
                ambient: 12,
                temperature: 345
            }
        );
        assert_eq!(raw(&r[1]).distance(10.0), None);
        let d = raw(&r[0]).distance(650.0 * INCH).unwrap();
        assert!((d - 123_456.0 * 650.0 * INCH / 524_287.0).abs() < 1e-12);

        let c = 300_000u32;
        let rec = [
            0xc0 | (c >> 14) as u8,
            ((c >> 7) & 0x7f) as u8,
            (c & 0x7f) as u8,
            (1000 >> 7) as u8,
            (1000 & 0x7f) as u8,
            0,
            77,
            (4000 >> 7) as u8,
            (4000 & 0x7f) as u8,
        ];
        let (r, s) = parse_all(&[&rec[..4], &rec[4..]]);
        assert_eq!(s.garbled, 0);
        assert_eq!(
            raw(&r[0]),
            Raw {
                counts: c,
                amplitude: 1000,
                ambient: 77,
                temperature: 4000
            }
        );
        assert!(matches!(
            r[0],
            Record::Sample {
                mode: OutputMode {
                    output: Output::Uncalibrated,
                    format: Format::Binary
                },
                ..
            }
        ));
        // Millimetre flag on an uncalibrated record, amplitude above 1023: garbled.
        let mut bad = rec;
        bad[0] |= 0x20;
        let mut loud = rec;
        loud[3] = 0x7f;
        let (_, s) = parse_all(&[&bad, &loud]);
        assert_eq!(s.garbled, 2);
    }

    #[test]
    fn version_line() {
        let (r, _) = parse_all(&[b"\n", b"V2.7\r\n"]);
        assert_eq!(r, vec![Record::Version("2.7".into())]);
    }

    #[test]
    fn reset_forgets_partial_records_keeps_counters() {
        let mut p = Parser::new();
        p.push(b"\nxx\r\n12.3");
        assert_eq!(p.stats().garbled, 1);
        p.reset();
        // "4" is the tail of the cut "12.34": skipped up to the first line end.
        p.push(b"4\r\n1.00\r\n");
        let r: Vec<_> = std::iter::from_fn(|| p.next_record()).collect();
        assert_eq!(r.len(), 1, "{r:?}");
        assert!((distance(&r[0]) - INCH).abs() < 1e-12);
        let s = p.stats();
        assert_eq!(s.garbled, 1);
        assert_eq!(s.skipped_bytes, 1 + 3); // the first LF, then "4\r\n"
    }
}
