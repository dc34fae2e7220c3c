//! Hash maps keyed by grid coordinates (voxel blocks, lattice edges, decimation cells).
//!
//! std's default SipHash resists hash flooding, which coordinates computed from our own range
//! data do not need, at several times the cost: fusion and marching cubes hash millions of
//! keys per view. This is the multiply-rotate hash of Firefox and rustc (FxHash), finished
//! with MurmurHash3's mixer: a multiply carries a word's bits only upwards, and the hash
//! table indexes by the low bits, so without it one coordinate barely reaches the index.

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct GridHasher(u64);

impl GridHasher {
    fn add(&mut self, word: u64) {
        self.0 = (self.0.rotate_left(5) ^ word).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

impl Hasher for GridHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.add(u64::from_le_bytes(word));
        }
    }

    fn write_u8(&mut self, i: u8) {
        self.add(i.into());
    }

    fn write_u32(&mut self, i: u32) {
        self.add(i.into());
    }

    fn write_u64(&mut self, i: u64) {
        self.add(i);
    }

    fn write_usize(&mut self, i: usize) {
        self.add(i as u64);
    }

    fn finish(&self) -> u64 {
        let mut h = self.0;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^ h >> 33
    }
}

pub(crate) type GridMap<K, V> = HashMap<K, V, BuildHasherDefault<GridHasher>>;
pub(crate) type GridSet<K> = HashSet<K, BuildHasherDefault<GridHasher>>;
