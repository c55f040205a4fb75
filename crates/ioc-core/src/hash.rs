//! A fast hasher for compact state keys.
//!
//! States are small integers or bit-packed words; `SipHash` (std's default) would dominate the cost
//! of an expansion. Engines key their state maps with [`FxBuild`].

use std::hash::{BuildHasher, Hasher};

/// Builds [`FxHasher`]s: the Fx hash (rustc's word-at-a-time multiply) with a mixing finaliser,
/// fast for the small integer keys states usually are.
#[derive(Debug, Clone, Copy, Default)]
pub struct FxBuild;

/// State of the Fx hash (not DoS-resistant: keys come from the program, not from users).
#[derive(Debug, Clone, Copy)]
pub struct FxHasher(u64);

impl BuildHasher for FxBuild {
    type Hasher = FxHasher;
    fn build_hasher(&self) -> FxHasher {
        FxHasher(0)
    }
}

impl FxHasher {
    const SEED: u64 = 0x51_7c_c1_b7_27_22_0a_95;
    #[inline]
    fn add(&mut self, word: u64) {
        self.0 = (self.0.rotate_left(5) ^ word).wrapping_mul(Self::SEED);
    }
}

impl Hasher for FxHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for chunk in &mut chunks {
            let mut word = [0u8; 8];
            word.copy_from_slice(chunk);
            self.add(u64::from_le_bytes(word));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut word = [0u8; 8];
            word[..rest.len()].copy_from_slice(rest);
            self.add(u64::from_le_bytes(word));
        }
    }
    #[inline]
    fn write_u8(&mut self, i: u8) {
        self.add(u64::from(i));
    }
    #[inline]
    fn write_u16(&mut self, i: u16) {
        self.add(u64::from(i));
    }
    #[inline]
    fn write_u32(&mut self, i: u32) {
        self.add(u64::from(i));
    }
    #[inline]
    fn write_u64(&mut self, i: u64) {
        self.add(i);
    }
    #[inline]
    fn write_usize(&mut self, i: usize) {
        self.add(i as u64);
    }
    /// The state through `MurmurHash3`'s 64-bit finaliser (xor-shift, multiply, twice), so
    /// that every bit of the state reaches the low bits: hash tables take their bucket index
    /// from the low bits, and the low bits of a plain product depend only on the low bits of
    /// the factors, so keys that differ only in their high bits (`action << 32 | state`)
    /// shared buckets (measured on the WAM feature memo: 83% of an inference in one probe
    /// chain). Measured with the test below: a final rotation (as rustc-hash 2) still put keys
    /// `i << 52` into one of 4,096 buckets, one folded 128-bit multiply put keys `i << 32`
    /// into 1,485; this finaliser into about 2,600 (random: 2,589).
    #[inline]
    fn finish(&self) -> u64 {
        let mut h = self.0;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        h ^ (h >> 33)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn hash_of(x: u64) -> u64 {
        FxBuild.hash_one(x)
    }

    /// Keys that differ only in their high bits still spread over a table's buckets (the low
    /// bits of the hash): without the finaliser the first two sets fall into one bucket. Small
    /// keys (the third set) spread either way; they check that mixing does not clump them.
    #[test]
    fn low_bits_depend_on_high_key_bits() {
        for keys in [
            (0..4096u64).map(|i| i << 32).collect::<Vec<_>>(),
            (0..4096u64).map(|i| i << 52).collect(),
            (0..4096u64).collect(),
        ] {
            let buckets: HashSet<u64> = keys.iter().map(|&k| hash_of(k) & 4095).collect();
            assert!(
                buckets.len() > 2400,
                "{} of 4096 buckets used",
                buckets.len()
            );
        }
    }
}
