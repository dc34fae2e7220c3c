//! The sensor's side of the AccuRange 4000 serial protocol: reading commands byte by byte
//! and encoding sample records. Written from the manual independently of the host driver
//! (`hmctr-lrf`), so the tests that join them check both; the choices where the manual's
//! exact bytes were not found (*assumptions*) are the same ones, listed in
//! `crates/lrf/src/protocol.rs`:
//!
//! * `S<µs>` and `F<inches>` end at CR, LF or the next command letter; `F` alone takes the
//!   present measured distance (the manual: an omitted optional parameter takes the present
//!   internally measured value).
//! * `A<mode>`: an ASCII digit selects ASCII output, a byte value binary output; modes 1
//!   (inches), 2 (uncalibrated), 4 (millimetres); 3 (flow control) is accepted and has no
//!   effect here (a pseudo-terminal has no DTR).
//! * `V1234` is answered by `V<revision><CR><LF>`.
//! * Records: ASCII `[DD]D.DD`, `[DDDD]D.D`, `counts amplitude ambient temperature`, each
//!   with CR LF; binary 7 bits per byte, start byte bit 7 set, bit 6 uncalibrated, bit 5
//!   millimetres, 19-bit distance (0.01 in, 0.1 mm) or counts, then 14-bit pairs.
//! * No return is distance 0 (counts 0, amplitude 0).

/// `S` bounds, µs.
pub const MIN_INTERVAL_US: u32 = 20;
pub const MAX_INTERVAL_US: u32 = 9_999_999;
/// `F` bound, inches.
pub const MAX_RANGE_IN: u32 = 99_999;
/// 19-bit fields (and the uncalibrated full scale).
pub const FULL_SCALE_19: u32 = (1 << 19) - 1;
const MAX_14: u32 = (1 << 14) - 1;

/// What each sample carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    Inches,
    Uncalibrated,
    Millimetres,
}

/// An output selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mode {
    pub output: Output,
    pub binary: bool,
}

impl Mode {
    /// Factory default: ASCII inches.
    pub const DEFAULT: Mode = Mode {
        output: Output::Inches,
        binary: false,
    };

    /// For the status line: `ascii-inches`, `binary-uncalibrated`, …
    pub fn name(&self) -> &'static str {
        match (self.binary, self.output) {
            (false, Output::Inches) => "ascii-inches",
            (false, Output::Millimetres) => "ascii-mm",
            (false, Output::Uncalibrated) => "ascii-uncalibrated",
            (true, Output::Inches) => "binary-inches",
            (true, Output::Millimetres) => "binary-mm",
            (true, Output::Uncalibrated) => "binary-uncalibrated",
        }
    }
}

/// A command the sensor understood.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceCommand {
    SampleInterval(u32),
    /// None: take the present measured distance.
    MaxRange(Option<u32>),
    Output(Mode),
    FlowControl,
    Version,
}

/// Bytes the sensor did not understand (counted and logged, never fatal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BadCommand {
    /// `A` followed by a byte that is neither an ASCII digit nor a mode value.
    #[error("A: mode byte 0x{0:02x} is no mode")]
    ModeByte(u8),
    #[error("A: unknown mode {0}")]
    UnknownMode(u8),
    #[error("V must be followed by 1234")]
    Version,
    #[error("unknown command byte 0x{0:02x}")]
    UnknownByte(u8),
    #[error("S needs an interval")]
    NoInterval,
    /// `S` or `F` (`letter`) with a value outside its range (or too many digits).
    #[error("{}{value}: out of range", char::from(*letter))]
    OutOfRange { letter: u8, value: u64 },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Idle,
    Number {
        letter: u8,
        value: u64,
        digits: usize,
    },
    ModeByte,
    /// How many of "1234" after `V` have matched.
    Version(usize),
}

/// Command bytes → commands; anything else is reported, never fatal.
#[derive(Debug)]
pub struct CommandReader {
    state: State,
}

impl Default for CommandReader {
    fn default() -> Self {
        Self { state: State::Idle }
    }
}

impl CommandReader {
    pub fn new() -> Self {
        Self::default()
    }

    /// One byte from the host; commands (or what was wrong) go to `out`.
    pub fn push(&mut self, b: u8, out: &mut Vec<Result<DeviceCommand, BadCommand>>) {
        match self.state {
            State::Idle => self.start(b, out),
            State::Number {
                letter,
                value,
                digits,
            } => {
                if b.is_ascii_digit() {
                    self.state = State::Number {
                        letter,
                        value: (value * 10 + u64::from(b - b'0')).min(u64::from(u32::MAX)),
                        digits: digits + 1,
                    };
                    return;
                }
                self.state = State::Idle;
                out.push(finish_number(letter, value, digits));
                // The byte that ended the number may begin the next command.
                if !matches!(b, b'\r' | b'\n') {
                    self.start(b, out);
                }
            }
            State::ModeByte => {
                self.state = State::Idle;
                let (code, binary) = match b {
                    b'0'..=b'9' => (b - b'0', false),
                    0..=9 => (b, true),
                    _ => {
                        out.push(Err(BadCommand::ModeByte(b)));
                        return;
                    }
                };
                let output = match code {
                    1 => Output::Inches,
                    2 => Output::Uncalibrated,
                    3 => return out.push(Ok(DeviceCommand::FlowControl)),
                    4 => Output::Millimetres,
                    _ => return out.push(Err(BadCommand::UnknownMode(code))),
                };
                out.push(Ok(DeviceCommand::Output(Mode { output, binary })));
            }
            State::Version(matched) => {
                if b == b"1234"[matched] {
                    if matched == 3 {
                        self.state = State::Idle;
                        out.push(Ok(DeviceCommand::Version));
                    } else {
                        self.state = State::Version(matched + 1);
                    }
                    return;
                }
                self.state = State::Idle;
                out.push(Err(BadCommand::Version));
                self.start(b, out);
            }
        }
    }

    fn start(&mut self, b: u8, out: &mut Vec<Result<DeviceCommand, BadCommand>>) {
        self.state = match b {
            b'S' | b'F' => State::Number {
                letter: b,
                value: 0,
                digits: 0,
            },
            b'A' => State::ModeByte,
            b'V' => State::Version(0),
            b'\r' | b'\n' | b' ' => State::Idle,
            _ => {
                out.push(Err(BadCommand::UnknownByte(b)));
                State::Idle
            }
        };
    }
}

fn finish_number(letter: u8, value: u64, digits: usize) -> Result<DeviceCommand, BadCommand> {
    match (letter, digits) {
        (b'S', 0) => Err(BadCommand::NoInterval),
        (b'S', 1..=7)
            if (u64::from(MIN_INTERVAL_US)..=u64::from(MAX_INTERVAL_US)).contains(&value) =>
        {
            Ok(DeviceCommand::SampleInterval(value as u32))
        }
        (b'F', 0) => Ok(DeviceCommand::MaxRange(None)),
        (b'F', 1..=5) => Ok(DeviceCommand::MaxRange(Some(value as u32))),
        _ => Err(BadCommand::OutOfRange { letter, value }),
    }
}

/// One sample to encode: a distance (m) or no return, amplitude, ambient, temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleValue {
    pub distance: Option<f64>,
    pub amplitude: u16,
    pub ambient: u16,
    pub temperature: u16,
}

/// The record for `sample` in `mode`, for a sensor set to `max_range_in`.
pub fn encode(sample: &SampleValue, mode: Mode, max_range_in: u32) -> Vec<u8> {
    const INCH: f64 = 0.0254;
    let quantised = |unit: f64| {
        sample.distance.map_or(0, |d| {
            ((d / unit).round().max(0.0) as u32).min(FULL_SCALE_19)
        })
    };
    match mode.output {
        Output::Inches | Output::Millimetres => {
            let mm = mode.output == Output::Millimetres;
            let v = quantised(if mm { 1e-4 } else { 0.01 * INCH });
            if mode.binary {
                binary(if mm { 0x20 } else { 0 }, v, &[])
            } else if mm {
                format!("{}.{}\r\n", v / 10, v % 10).into_bytes()
            } else {
                format!("{}.{:02}\r\n", v / 100, v % 100).into_bytes()
            }
        }
        Output::Uncalibrated => {
            let max_range = f64::from(max_range_in) * INCH;
            let counts = match sample.distance {
                Some(d) if max_range > 0.0 => ((d / max_range * f64::from(FULL_SCALE_19)).round()
                    as u32)
                    .clamp(1, FULL_SCALE_19),
                _ => 0,
            };
            let amplitude = if counts == 0 {
                0
            } else {
                sample.amplitude.min(1023)
            };
            let fields = [
                u32::from(amplitude),
                u32::from(sample.ambient).min(MAX_14),
                u32::from(sample.temperature).min(MAX_14),
            ];
            if mode.binary {
                binary(0x40, counts, &fields)
            } else {
                format!("{counts} {} {} {}\r\n", fields[0], fields[1], fields[2]).into_bytes()
            }
        }
    }
}

/// Start byte (flags + top 5 bits), two 7-bit bytes, then each 14-bit field as two.
fn binary(flags: u8, value19: u32, fields14: &[u32]) -> Vec<u8> {
    let mut out = vec![
        0x80 | flags | (value19 >> 14) as u8,
        ((value19 >> 7) & 0x7f) as u8,
        (value19 & 0x7f) as u8,
    ];
    for &f in fields14 {
        out.push(((f >> 7) & 0x7f) as u8);
        out.push((f & 0x7f) as u8);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(bytes: &[u8]) -> Vec<Result<DeviceCommand, BadCommand>> {
        let mut r = CommandReader::new();
        let mut out = Vec::new();
        for &b in bytes {
            r.push(b, &mut out);
        }
        out
    }

    #[test]
    fn reads_the_commands() {
        use DeviceCommand::*;
        let ascii = |output| {
            Output(Mode {
                output,
                binary: false,
            })
        };
        assert_eq!(
            read(b"S200000\rF650\rA1A4V1234A2"),
            vec![
                Ok(SampleInterval(200_000)),
                Ok(MaxRange(Some(650))),
                Ok(ascii(self::Output::Inches)),
                Ok(ascii(self::Output::Millimetres)),
                Ok(Version),
                Ok(ascii(self::Output::Uncalibrated)),
            ]
        );
        // A letter ends a number too; `F` alone takes the present distance; binary modes.
        assert_eq!(
            read(b"S20F\nA\x01A\x04A3"),
            vec![
                Ok(SampleInterval(20)),
                Ok(MaxRange(None)),
                Ok(Output(Mode {
                    output: self::Output::Inches,
                    binary: true
                })),
                Ok(Output(Mode {
                    output: self::Output::Millimetres,
                    binary: true
                })),
                Ok(FlowControl),
            ]
        );
    }

    #[test]
    fn bad_commands_are_reported_and_reading_goes_on() {
        let out = read(b"S19\rS10000000\rS\rF123456\rA7A\xffxV12x3S100\r");
        let errors = out.iter().filter(|r| r.is_err()).count();
        // S19, S10000000, S, F123456, A7, A\xff, x, V12x (then x, 3 unknown)
        assert_eq!(errors, 10, "{out:?}");
        assert_eq!(out.last(), Some(&Ok(DeviceCommand::SampleInterval(100))));
        use BadCommand::*;
        let errors: Vec<BadCommand> = out.into_iter().filter_map(Result::err).collect();
        assert_eq!(
            errors,
            [
                OutOfRange {
                    letter: b'S',
                    value: 19
                },
                OutOfRange {
                    letter: b'S',
                    value: 10_000_000
                },
                NoInterval,
                OutOfRange {
                    letter: b'F',
                    value: 123_456
                },
                UnknownMode(7),
                ModeByte(0xff),
                UnknownByte(b'x'),
                Version,
                UnknownByte(b'x'),
                UnknownByte(b'3'),
            ]
        );
        assert_eq!(errors[0].to_string(), "S19: out of range");
        assert_eq!(errors[5].to_string(), "A: mode byte 0xff is no mode");
    }

    #[test]
    fn encodes_each_format() {
        let s = SampleValue {
            distance: Some(2.4003),
            amplitude: 700,
            ambient: 37,
            temperature: 300,
        };
        let ascii = |output| Mode {
            output,
            binary: false,
        };
        // 2.4003 m = 94.500 in.
        assert_eq!(encode(&s, Mode::DEFAULT, 650), b"94.50\r\n");
        assert_eq!(encode(&s, ascii(Output::Millimetres), 650), b"2400.3\r\n");
        // 2.4003 / 16.51 × 524287 = 76223.3
        assert_eq!(
            encode(&s, ascii(Output::Uncalibrated), 650),
            b"76223 700 37 300\r\n"
        );
        let none = SampleValue {
            distance: None,
            ..s
        };
        assert_eq!(encode(&none, Mode::DEFAULT, 650), b"0.00\r\n");
        assert_eq!(
            encode(&none, ascii(Output::Uncalibrated), 650),
            b"0 0 37 300\r\n"
        );
        let bin = encode(
            &s,
            Mode {
                output: Output::Inches,
                binary: true,
            },
            650,
        );
        assert_eq!(bin, [0x80, (9450 >> 7) as u8, (9450 & 0x7f) as u8]);
        let bin = encode(
            &s,
            Mode {
                output: Output::Uncalibrated,
                binary: true,
            },
            650,
        );
        assert_eq!(bin.len(), 9);
        assert_eq!(bin[0], 0xc0 | (76223 >> 14) as u8);
        assert!(bin[1..].iter().all(|b| b & 0x80 == 0));
    }
}
