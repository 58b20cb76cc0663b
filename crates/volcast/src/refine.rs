//! The paper's "refining": a bit table of non-empty leaves keyed by a universal hash,
//! `key = (a·x + b·y + c·z) mod P`, folded into `2^bits` entries. The producer sets the
//! bits of the leaves a ray crosses; the consumer skips samples whose leaf's bit is 0.
//!
//! A sample belongs to the leaf holding the lower corner of its trilinear cell; with the
//! one-voxel apron in the leaf's min–max, that leaf's range covers every voxel the sample
//! reads, so "leaf empty ⇒ sample transparent" holds exactly.

use crate::math::Vec3;

/// A prime above any leaf coordinate combination we form (leaf counts < 2^16 per axis).
pub const HASH_PRIME: u64 = 2_147_483_647; // 2^31 − 1

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeafHash {
    pub a: u64,
    pub b: u64,
    pub c: u64,
    pub bits: u32,
}

impl LeafHash {
    /// Draws the multipliers from `seed` (a fixed seed gives the same table every run).
    pub fn new(seed: u64, bits: u32) -> LeafHash {
        let mut s = seed ^ 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            // splitmix64
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            1 + (z ^ (z >> 31)) % (HASH_PRIME - 1)
        };
        LeafHash {
            a: next(),
            b: next(),
            c: next(),
            bits,
        }
    }

    /// Table slot of the leaf with integer coordinates `leaf`.
    #[inline]
    pub fn slot(&self, leaf: [u32; 3]) -> u32 {
        let k = (self.a * leaf[0] as u64 + self.b * leaf[1] as u64 + self.c * leaf[2] as u64)
            % HASH_PRIME;
        (k & ((1u64 << self.bits) - 1)) as u32
    }
}

/// A set of table slots, one bit each.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BitTable {
    words: Vec<u64>,
}

impl BitTable {
    pub fn new(bits: u32) -> BitTable {
        BitTable {
            words: vec![0; (1usize << bits).div_ceil(64)],
        }
    }
    #[inline]
    pub fn set(&mut self, slot: u32) {
        self.words[(slot / 64) as usize] |= 1 << (slot % 64);
    }
    #[inline]
    pub fn get(&self, slot: u32) -> bool {
        self.words[(slot / 64) as usize] & (1 << (slot % 64)) != 0
    }
    pub fn union_with(&mut self, other: &BitTable) {
        for (a, b) in self.words.iter_mut().zip(&other.words) {
            *a |= b;
        }
    }
    pub fn clear(&mut self) {
        self.words.iter_mut().for_each(|w| *w = 0);
    }
    /// The raw bit words, slot `s` at bit `s % 64` of word `s / 64` (for SIMD lookups).
    pub fn words(&self) -> &[u64] {
        &self.words
    }
    pub fn count_ones(&self) -> u32 {
        self.words.iter().map(|w| w.count_ones()).sum()
    }
}

/// Lower corner of the trilinear cell of index-space point `p`, per axis, clamped as
/// [`crate::interp::trilinear`] clamps.
#[inline]
pub fn cell_of(p: Vec3, dims: [usize; 3]) -> [u32; 3] {
    let axis = |x: f64, n: usize| -> u32 {
        if n == 1 {
            return 0;
        }
        // Clamped to [0, n − 1]: truncation is the floor.
        (x.clamp(0.0, (n - 1) as f64) as usize).min(n - 2) as u32
    };
    [axis(p.x, dims[0]), axis(p.y, dims[1]), axis(p.z, dims[2])]
}

/// The leaf (of side `leaf_size` voxels) that owns the sample at index-space point `p`.
#[inline]
pub fn leaf_of(p: Vec3, dims: [usize; 3], leaf_size: usize) -> [u32; 3] {
    let c = cell_of(p, dims);
    let l = leaf_size as u32;
    [c[0] / l, c[1] / l, c[2] / l]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_sets_and_unions() {
        let mut a = BitTable::new(10);
        let mut b = BitTable::new(10);
        a.set(3);
        b.set(1000);
        a.union_with(&b);
        assert!(a.get(3) && a.get(1000) && !a.get(4));
        assert_eq!(a.count_ones(), 2);
        let h = LeafHash::new(1, 10);
        assert!(h.slot([5, 6, 7]) < 1024);
        assert_eq!(h, LeafHash::new(1, 10));
    }

    #[test]
    fn leaf_of_clamps_like_interpolation() {
        let dims = [16, 16, 1];
        assert_eq!(leaf_of(Vec3::new(15.4, -0.3, 0.0), dims, 8), [1, 0, 0]);
        assert_eq!(leaf_of(Vec3::new(7.99, 8.0, 0.0), dims, 8), [0, 1, 0]);
    }
}
