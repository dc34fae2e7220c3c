//! Commands of the `--control` unix datagram socket of `hmctr-sim lrf`.
//!
//! One command per datagram, ASCII, surrounding whitespace ignored:
//!
//! | command                 | effect                                                       |
//! |-------------------------|--------------------------------------------------------------|
//! | `garbage N`             | send N random bytes to the host just before the next sample  |
//! | `stall MS`              | neither read nor send for MS ms (samples due are lost)        |
//! | `aim X Y Z DX DY DZ`    | beam origin (mm) and direction (any length), world frame      |
//! | `status`                | reply with the counters, settings, beam and true distance     |
//!
//! The sim answers `ok` (or `ok <key=value …>` for `status`) or `error: …`.

use nalgebra::{Point3, Unit, Vector3};

pub use crate::control_socket::CommandError;

/// Upper bound of `garbage N`, so a typo cannot make the sim write megabytes.
pub const MAX_GARBAGE: usize = 65_536;
/// Upper bound of `stall MS`.
pub const MAX_STALL_MS: u64 = 60_000;

/// A parsed control command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    Garbage(usize),
    Stall(u64),
    /// Origin (m) and direction.
    Aim(Point3<f64>, Unit<Vector3<f64>>),
    Status,
}

/// Parse one datagram. The error text is sent back after `error: `.
pub fn parse(text: &str) -> Result<Command, CommandError> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let (&verb, args) = words.split_first().ok_or(CommandError::Empty)?;
    let count = |n: usize| {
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
    let number = |max: u64| {
        count(1)?;
        CommandError::whole_number(verb, args[0], max)
    };
    match verb {
        "garbage" => Ok(Command::Garbage(number(MAX_GARBAGE as u64)? as usize)),
        "stall" => Ok(Command::Stall(number(MAX_STALL_MS)?)),
        "status" => count(0).map(|()| Command::Status),
        "aim" => {
            count(6)?;
            let mut v = [0.0; 6];
            for (i, a) in args.iter().enumerate() {
                v[i] = a
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| CommandError::NotANumber {
                        verb: verb.into(),
                        what: format!("argument {}", i + 1),
                        arg: (*a).into(),
                    })?;
            }
            let origin = Point3::new(v[0], v[1], v[2]) * 1e-3;
            let dir = Unit::try_new(Vector3::new(v[3], v[4], v[5]), 1e-12)
                .ok_or(CommandError::ZeroDirection)?;
            Ok(Command::Aim(origin, dir))
        }
        other => Err(CommandError::Unknown(other.into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_commands() {
        assert_eq!(parse(" garbage 100\n"), Ok(Command::Garbage(100)));
        assert_eq!(parse("stall 250"), Ok(Command::Stall(250)));
        assert_eq!(parse("status"), Ok(Command::Status));
        let Ok(Command::Aim(o, d)) = parse("aim 100 -200 1300 0 0 -2") else {
            panic!()
        };
        assert_eq!(o, Point3::new(0.1, -0.2, 1.3));
        assert_eq!(d.into_inner(), -Vector3::z());
    }

    #[test]
    fn rejects_bad_commands() {
        assert!(parse("").is_err());
        assert!(parse("explode")
            .unwrap_err()
            .to_string()
            .contains("explode"));
        assert!(parse("garbage").is_err());
        assert!(parse("garbage -1").is_err());
        assert!(parse("garbage 1000000").is_err());
        assert!(parse("status now").is_err());
        assert!(parse("aim 1 2 3 4 5")
            .unwrap_err()
            .to_string()
            .contains("6"));
        assert!(parse("aim 1 2 3 x 5 6")
            .unwrap_err()
            .to_string()
            .contains("argument 4"));
        assert_eq!(parse("aim 1 2 3 0 0 0"), Err(CommandError::ZeroDirection));
        assert!(parse("aim 1 2 3 nan 0 1").is_err());
    }
}
