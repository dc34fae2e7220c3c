//! xorshift64* — good enough for garbage bytes and encoder noise, no
//! dependency.

pub struct Rng(u64);

impl Rng {
    /// Seeded from the clock and the pid: every run differs.
    pub fn seeded() -> Self {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Self((t ^ (u64::from(std::process::id()) << 32)) | 1)
    }

    /// The same sequence for the same seed: a run that can be replayed.
    pub fn from_seed(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    pub fn next_u8(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }

    /// Uniform integer in `-n ..= n`.
    pub fn plus_minus(&mut self, n: u32) -> i32 {
        if n == 0 {
            return 0;
        }
        let span = 2 * u64::from(n) + 1;
        ((self.next_u64() >> 11) % span) as i32 - n as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plus_minus_stays_in_range_and_covers_it() {
        let mut rng = Rng::seeded();
        let mut seen = [false; 7];
        for _ in 0..2000 {
            let v = rng.plus_minus(3);
            assert!((-3..=3).contains(&v));
            seen[(v + 3) as usize] = true;
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(rng.plus_minus(0), 0);
    }
}
