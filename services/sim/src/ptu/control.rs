//! Fault-injection commands of the PTU simulator's `--control` unix datagram socket.
//!
//! One command per datagram, ASCII, surrounding whitespace ignored:
//!
//! | command      | effect                                                              |
//! |--------------|---------------------------------------------------------------------|
//! | `garbage N`  | send N random bytes to the host just before the next reply          |
//! | `stall MS`   | stop reading and replying for MS ms (the unit keeps moving)         |
//! | `status`     | reply with the counters, modes and the true pan/tilt in degrees     |
//!
//! The sim answers `ok` (or `ok <key=value …>` for `status`) or `error: …` to the sender if
//! the sender's socket is bound to a path; otherwise it just applies the command.

pub use crate::control_socket::CommandError;

/// Upper bound of `garbage N`, so a typo cannot make the sim write megabytes.
pub const MAX_GARBAGE: usize = 65_536;
/// Upper bound of `stall MS`.
pub const MAX_STALL_MS: u64 = 60_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    Garbage(usize),
    Stall(u64),
    Status,
}

/// Parse one datagram. The error text is sent back after `error: `.
pub fn parse(text: &str) -> Result<Command, CommandError> {
    let mut words = text.split_whitespace();
    let verb = words.next().ok_or(CommandError::Empty)?;
    let arg = words.next();
    if words.next().is_some() {
        return Err(CommandError::TooManyArguments(verb.into()));
    }
    let number = |max: u64| {
        let a = arg.ok_or_else(|| CommandError::NeedsNumber(verb.into()))?;
        CommandError::whole_number(verb, a, max)
    };
    Ok(match verb {
        "garbage" => Command::Garbage(number(MAX_GARBAGE as u64)? as usize),
        "stall" => Command::Stall(number(MAX_STALL_MS)?),
        "status" if arg.is_none() => Command::Status,
        "status" => return Err(CommandError::NoArgument(verb.into())),
        other => return Err(CommandError::Unknown(other.into())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_refuses() {
        assert_eq!(parse(" garbage 100\n"), Ok(Command::Garbage(100)));
        assert_eq!(parse("stall 250"), Ok(Command::Stall(250)));
        assert_eq!(parse("status"), Ok(Command::Status));
        assert!(parse("").is_err());
        assert_eq!(parse("drop 3"), Err(CommandError::Unknown("drop".into())));
        assert!(parse("garbage").is_err());
        assert!(parse("garbage -1").is_err());
        assert!(parse("garbage 1000000").is_err());
        assert!(parse("stall 1 2").is_err());
        assert!(parse("status now").is_err());
    }
}
