//! Commands of the `--control` unix datagram socket of `hmctr-sim head`.
//!
//! One command per datagram, ASCII, surrounding whitespace ignored. DEVICE is `ptu` or `lrf`.
//!
//! | command                | effect                                                          |
//! |------------------------|-----------------------------------------------------------------|
//! | `status`               | true pan/tilt, the true spot (where the beam's axis meets the scene), what each device is doing |
//! | `garbage DEVICE N`     | send N random bytes on that device's line before its next output |
//! | `stall DEVICE MS`      | that device neither reads nor sends for MS ms (the head keeps moving) |
//! | `unplug DEVICE`        | pull its cable: close its pseudo-terminal and remove its link    |
//! | `plug DEVICE`          | plug it back: a new pseudo-terminal behind the same link        |
//!
//! The sim answers `ok` (or `ok <key=value …>` for `status`) or `error: …`.

pub use crate::control_socket::CommandError;

/// Upper bound of `garbage N`, so a typo cannot make the sim write megabytes.
pub const MAX_GARBAGE: usize = 65_536;
/// Upper bound of `stall MS`.
pub const MAX_STALL_MS: u64 = 60_000;

/// One of the head's two serial devices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    Ptu,
    Lrf,
}

impl Device {
    pub const BOTH: [Device; 2] = [Device::Ptu, Device::Lrf];

    pub fn name(self) -> &'static str {
        match self {
            Device::Ptu => "ptu",
            Device::Lrf => "lrf",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    Status,
    Garbage(Device, usize),
    Stall(Device, u64),
    Unplug(Device),
    Plug(Device),
}

/// Parse one datagram. The error text is sent back after `error: `.
pub fn parse(text: &str) -> Result<Command, CommandError> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let (&verb, args) = words.split_first().ok_or(CommandError::Empty)?;
    let want = |n: usize| {
        if args.len() == n {
            Ok(())
        } else {
            Err(CommandError::ArgumentCount {
                verb: verb.into(),
                expected: n,
                found: args.len(),
            })
        }
    };
    let device = || match args.first() {
        Some(&"ptu") => Ok(Device::Ptu),
        Some(&"lrf") => Ok(Device::Lrf),
        Some(other) => Err(CommandError::UnknownDevice {
            verb: verb.into(),
            device: (*other).into(),
        }),
        None => Err(CommandError::NeedsDevice(verb.into())),
    };
    let number = |max: u64| CommandError::whole_number(verb, args[1], max);
    match verb {
        "status" => want(0).map(|()| Command::Status),
        "garbage" => {
            want(2)?;
            Ok(Command::Garbage(
                device()?,
                number(MAX_GARBAGE as u64)? as usize,
            ))
        }
        "stall" => {
            want(2)?;
            Ok(Command::Stall(device()?, number(MAX_STALL_MS)?))
        }
        "unplug" => want(1).and_then(|()| Ok(Command::Unplug(device()?))),
        "plug" => want(1).and_then(|()| Ok(Command::Plug(device()?))),
        other => Err(CommandError::Unknown(other.into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_refuses() {
        assert_eq!(parse(" status\n"), Ok(Command::Status));
        assert_eq!(
            parse("garbage lrf 40"),
            Ok(Command::Garbage(Device::Lrf, 40))
        );
        assert_eq!(parse("stall ptu 250"), Ok(Command::Stall(Device::Ptu, 250)));
        assert_eq!(parse("unplug ptu"), Ok(Command::Unplug(Device::Ptu)));
        assert_eq!(parse("plug lrf"), Ok(Command::Plug(Device::Lrf)));
        assert!(parse("").is_err());
        assert!(parse("garbage 40")
            .unwrap_err()
            .to_string()
            .contains("2 argument"));
        assert!(parse("garbage cam 40")
            .unwrap_err()
            .to_string()
            .contains("cam"));
        assert!(parse("stall lrf -1").is_err());
        assert!(parse("stall lrf 99999999")
            .unwrap_err()
            .to_string()
            .contains("maximum"));
        assert!(parse("unplug")
            .unwrap_err()
            .to_string()
            .contains("1 argument"));
        assert!(parse("status now").is_err());
        assert!(parse("explode")
            .unwrap_err()
            .to_string()
            .contains("explode"));
    }
}
