//! Commands of the mini-master's `--control` unix datagram socket.
//!
//! One command per datagram, ASCII, surrounding whitespace ignored:
//!
//! | command                     | effect                                                        |
//! |-----------------------------|---------------------------------------------------------------|
//! | `garbage N`                 | send N random bytes to the host just before the next reply    |
//! | `truncate N`                | cut the next N replies short (only their first half is sent)  |
//! | `stall MS`                  | stop reading and replying for MS ms                           |
//! | `status`                    | reply with the counters and the master's state                |
//! | `screen`                    | reply with the 8 LCD lines, right-trimmed, joined by `\n`     |
//! | `key K [HOLD_S]`            | press function key K (0..11) for HOLD_S s (default 0.2)       |
//! | `joints J1 J2 J3 J4 J5 J6`  | put the handle at these joint angles, degrees (within range)  |
//! | `freeze on\|off`            | press / release the freeze button                             |
//! | `squeeze open\|close\|none` | gripper bands                                                 |
//!
//! The sim answers `ok` (`ok key=value …` for `status`, the LCD text for
//! `screen`) or `error: …` to the sender if the sender's socket is bound to
//! a path. A running script may override what a command set.

use hmctr_master_link::{FUNCTION_KEYS, JOINTS};

use super::model::{Squeeze, DEFAULT_KEY_HOLD_S, MAX_KEY_HOLD_S};
pub use crate::control_socket::CommandError;

/// Upper bound of `garbage N`.
pub const MAX_GARBAGE: usize = 65_536;
/// Upper bound of `stall MS`.
pub const MAX_STALL_MS: u64 = 60_000;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    Garbage(usize),
    Truncate(u32),
    Stall(u64),
    Status,
    Screen,
    Key { key: u8, hold_s: f64 },
    Joints([f64; JOINTS]),
    Freeze(bool),
    Squeeze(Squeeze),
}

/// Parse one datagram. The error text is sent back after `error: `.
pub fn parse(text: &str) -> Result<Command, CommandError> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let (&verb, args) = words.split_first().ok_or(CommandError::Empty)?;
    let number = |max: u64| {
        let [a] = args else {
            return Err(CommandError::NeedsOneNumber(verb.into()));
        };
        CommandError::whole_number(verb, a, max)
    };
    let no_args = |c: Command| {
        if args.is_empty() {
            Ok(c)
        } else {
            Err(CommandError::NoArgument(verb.into()))
        }
    };
    match verb {
        "garbage" => Ok(Command::Garbage(number(MAX_GARBAGE as u64)? as usize)),
        "truncate" => Ok(Command::Truncate(number(u64::from(u32::MAX))? as u32)),
        "stall" => Ok(Command::Stall(number(MAX_STALL_MS)?)),
        "status" => no_args(Command::Status),
        "screen" => no_args(Command::Screen),
        "key" => {
            let usage = "`key K [HOLD_S]` with K = 0..11";
            let (k, hold) = match args {
                [k] => (*k, None),
                [k, h] => (*k, Some(*h)),
                _ => return Err(CommandError::Usage { usage }),
            };
            let key = k
                .parse::<u8>()
                .ok()
                .filter(|&k| k < FUNCTION_KEYS)
                .ok_or_else(|| CommandError::Key {
                    usage,
                    key: k.into(),
                })?;
            let hold_s = match hold {
                None => DEFAULT_KEY_HOLD_S,
                Some(h) => h
                    .parse::<f64>()
                    .ok()
                    .filter(|v| *v > 0.0 && *v <= MAX_KEY_HOLD_S)
                    .ok_or_else(|| CommandError::KeyHold {
                        arg: h.into(),
                        max: MAX_KEY_HOLD_S,
                    })?,
            };
            Ok(Command::Key { key, hold_s })
        }
        "joints" => {
            if args.len() != JOINTS {
                return Err(CommandError::JointCount {
                    expected: JOINTS,
                    found: args.len(),
                });
            }
            let mut q = [0.0; JOINTS];
            for (i, a) in args.iter().enumerate() {
                q[i] = a
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| CommandError::NotANumber {
                        verb: verb.into(),
                        what: format!("J{}", i + 1),
                        arg: (*a).into(),
                    })?;
            }
            Ok(Command::Joints(q))
        }
        "freeze" => match args {
            ["on"] => Ok(Command::Freeze(true)),
            ["off"] => Ok(Command::Freeze(false)),
            _ => Err(CommandError::Usage {
                usage: "`freeze on|off`",
            }),
        },
        "squeeze" => {
            let usage = CommandError::Usage {
                usage: "`squeeze open|close|none`",
            };
            match args {
                [w] => Squeeze::parse(w).map(Command::Squeeze).ok_or(usage),
                _ => Err(usage),
            }
        }
        other => Err(CommandError::Unknown(other.into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_commands() {
        assert_eq!(parse("garbage 10"), Ok(Command::Garbage(10)));
        assert_eq!(parse("truncate 2\n"), Ok(Command::Truncate(2)));
        assert_eq!(parse("stall 100"), Ok(Command::Stall(100)));
        assert_eq!(parse("status"), Ok(Command::Status));
        assert_eq!(parse(" screen "), Ok(Command::Screen));
        assert_eq!(
            parse("key 3"),
            Ok(Command::Key {
                key: 3,
                hold_s: 0.2
            })
        );
        assert_eq!(
            parse("key 11 1.5"),
            Ok(Command::Key {
                key: 11,
                hold_s: 1.5
            })
        );
        assert_eq!(
            parse("joints 1 2 3 4 5 -6.5"),
            Ok(Command::Joints([1.0, 2.0, 3.0, 4.0, 5.0, -6.5]))
        );
        assert_eq!(parse("freeze on"), Ok(Command::Freeze(true)));
        assert_eq!(parse("squeeze open"), Ok(Command::Squeeze(Squeeze::Open)));
    }

    #[test]
    fn rejects_bad_commands() {
        for bad in [
            "",
            "explode",
            "garbage",
            "garbage -1",
            "garbage 1000000",
            "status now",
            "screen 1",
            "key 12",
            "key 1 0",
            "key 1 2 3",
            "joints 1 2 3",
            "joints 1 2 3 4 5 x",
            "freeze",
            "squeeze hard",
            "stall 100000",
        ] {
            assert!(parse(bad).is_err(), "{bad:?} accepted");
        }
    }
}
