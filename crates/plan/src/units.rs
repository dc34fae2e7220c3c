//! File units ↔ SI, shared by the parser and the writer so that both convert the same
//! way (the writer's exact round trip depends on it).

/// How one kind of plan-file number is converted and printed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Unit {
    /// File value → SI.
    pub from_file: fn(f64) -> f64,
    /// SI → file value.
    pub to_file: fn(f64) -> f64,
    /// Fewest decimals the writer prints (the seed prints mm and degrees with one).
    pub min_decimals: usize,
}

/// Most decimals the writer prints; values that need more are rounded to this.
pub(crate) const MAX_DECIMALS: usize = 9;

/// Millimetres (positions, points), at least one decimal (`1420.8`, `-265.0`).
pub(crate) const MM: Unit = Unit {
    from_file: |v| v / 1000.0,
    to_file: |v| v * 1000.0,
    min_decimals: 1,
};

/// Millimetres printed without forced decimals (`safe 50`).
pub(crate) const MM_PLAIN: Unit = Unit {
    min_decimals: 0,
    ..MM
};

/// Degrees, at least one decimal (`9.0`, `-1.0`).
pub(crate) const DEG: Unit = Unit {
    from_file: f64::to_radians,
    to_file: f64::to_degrees,
    min_decimals: 1,
};

/// Percent → fraction (`Gripper 70`).
pub(crate) const PERCENT: Unit = Unit {
    from_file: |v| v / 100.0,
    to_file: |v| v * 100.0,
    min_decimals: 0,
};

/// Plain SI number: seconds, N, N·m, scale factors (`TimeDur 15`, `0.1`).
pub(crate) const PLAIN: Unit = Unit {
    from_file: |v| v,
    to_file: |v| v,
    min_decimals: 0,
};

impl Unit {
    /// The shortest text with at least `min_decimals` decimals that the parser turns
    /// back into exactly `si`; if no text with up to [`MAX_DECIMALS`] does, the value
    /// rounded to [`MAX_DECIMALS`] decimals.
    pub(crate) fn format(&self, si: f64) -> String {
        let v = (self.to_file)(si);
        for decimals in self.min_decimals..=MAX_DECIMALS {
            let text = format!("{v:.decimals$}");
            if text
                .parse::<f64>()
                .is_ok_and(|back| (self.from_file)(back) == si)
            {
                return text;
            }
        }
        format!("{v:.MAX_DECIMALS$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_numbers_print_as_in_the_seed() {
        for (unit, text) in [
            (MM, "1420.8"),
            (MM, "-265.0"),
            (MM, "960.0"),
            (DEG, "9.0"),
            (DEG, "-0.6"),
            (DEG, "179.7"),
            (DEG, "0.0"),
            (PERCENT, "70"),
            (PERCENT, "100"),
            (PLAIN, "60"),
            (PLAIN, "0.1"),
            (MM_PLAIN, "50"),
        ] {
            let si = (unit.from_file)(text.parse().unwrap());
            assert_eq!(unit.format(si), text);
        }
    }

    #[test]
    fn finer_values_get_more_decimals() {
        let si = (MM.from_file)(1420.8125);
        assert_eq!(MM.format(si), "1420.8125");
        assert_eq!(PLAIN.format(2.5), "2.5");
    }
}
