//! Fault-injection commands of the `--control` unix datagram socket.
//!
//! One command per datagram, ASCII, surrounding whitespace ignored:
//!
//! | command      | effect                                                          |
//! |--------------|-----------------------------------------------------------------|
//! | `drop N`     | ignore the next N valid setpoints (not applied, no reply)        |
//! | `garbage N`  | send N random bytes to the host just before the next reply      |
//! | `stall MS`   | stop reading and replying for MS ms (the model keeps running)   |
//! | `corrupt N`  | flip a payload bit in the next N replies so their CRC fails     |
//! | `truncate N` | cut the next N replies short (only their first half is sent)    |
//! | `grip-stop P`| something in the jaws: the gripper closes no further than P % (0 frees it) |
//! | `status`     | reply with the counters and the current q in degrees            |
//! | `brake-edge` | reply `ok <rise_ns> <fall_ns> <brake>`: when the sim read the    |
//! |              | last setpoint frame raising BRAKE (after frames without it) and  |
//! |              | the last one dropping it off the pty, CLOCK_MONOTONIC ns (the    |
//! |              | clock of the samples' `stamp_ns`; 0: none yet), and whether the  |
//! |              | last frame read carried BRAKE (1) or not (0). The e-stop latency |
//! |              | at the wire (issue #13) is a request's `stamp_ns` to `rise_ns`   |
//!
//! The sim answers `ok` (or the reply above for `status` and `brake-edge`) or
//! `error: …` to the sender if the sender's socket is bound to a path;
//! otherwise it just applies the command.

pub use crate::control_socket::CommandError;

/// Upper bound of `garbage N`, so a typo cannot make the sim write megabytes.
pub const MAX_GARBAGE: usize = 65_536;
/// Upper bound of `stall MS`.
pub const MAX_STALL_MS: u64 = 60_000;

/// A parsed control command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    Drop(u32),
    Garbage(usize),
    Stall(u64),
    Corrupt(u32),
    Truncate(u32),
    /// The gripper closes no further than this opening, percent.
    GripStop(u8),
    Status,
    BrakeEdge,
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
    let bare = |cmd| match arg {
        Some(_) => Err(CommandError::NoArgument(verb.into())),
        None => Ok(cmd),
    };
    let cmd = match verb {
        "drop" => Command::Drop(number(u64::from(u32::MAX))? as u32),
        "garbage" => Command::Garbage(number(MAX_GARBAGE as u64)? as usize),
        "stall" => Command::Stall(number(MAX_STALL_MS)?),
        "corrupt" => Command::Corrupt(number(u64::from(u32::MAX))? as u32),
        "truncate" => Command::Truncate(number(u64::from(u32::MAX))? as u32),
        "grip-stop" => Command::GripStop(number(100)? as u8),
        "status" => bare(Command::Status)?,
        "brake-edge" => bare(Command::BrakeEdge)?,
        other => return Err(CommandError::Unknown(other.into())),
    };
    Ok(cmd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_commands() {
        assert_eq!(parse("drop 3"), Ok(Command::Drop(3)));
        assert_eq!(parse("truncate 2\n"), Ok(Command::Truncate(2)));
        assert_eq!(parse(" garbage 100\n"), Ok(Command::Garbage(100)));
        assert_eq!(parse("stall 250"), Ok(Command::Stall(250)));
        assert_eq!(parse("corrupt 1"), Ok(Command::Corrupt(1)));
        assert_eq!(parse("status"), Ok(Command::Status));
        assert_eq!(parse("brake-edge\n"), Ok(Command::BrakeEdge));
    }

    #[test]
    fn rejects_bad_commands() {
        assert!(parse("").is_err());
        assert_eq!(
            parse("explode").unwrap_err().to_string(),
            "unknown command `explode`"
        );
        assert!(parse("drop").is_err());
        assert!(parse("drop -1").is_err());
        assert!(parse("drop 1 2").is_err());
        assert!(parse("garbage 1000000").is_err());
        assert!(parse("status now").is_err());
        assert!(parse("brake-edge 1").is_err());
        assert!(parse("brake_edge").is_err());
    }
}
