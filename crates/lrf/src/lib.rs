//! Acuity AccuRange 4000 laser range finder (seed §4.1.3: 0.1 in accuracy, 0.02 in short-term
//! repeatability, 0–50 ft, RS-232): protocol and driver.
//!
//! * [`protocol`] — command bytes and the sample-record parser (ASCII and binary), no I/O.
//! * [`driver`] — [`Lrf`]: the protocol over a serial device, in SI units, every wait bounded,
//!   reconnecting after the device is lost.

pub mod driver;
pub mod protocol;

pub use driver::{Error, Lrf, Reading, Settings, Stats};
pub use protocol::{
    Command, CommandError, Format, Output, OutputMode, Parser, ParserStats, Range, Raw, Record,
    Sample, DEFAULT_BAUD, INCH, UNCALIBRATED_FULL_SCALE,
};
