//! The block mask: one bit per 4³ block of cells, set where a sample may be visible
//! under the current classification.
//!
//! Why: the producer streams whole octree leaves (8³), which is coarse for thin
//! structures — in the aneurism only about 5 % of the samples inside occupied leaves have
//! non-zero opacity. Every code path tests a batch's cells against this mask before it
//! fetches any voxel and drops the lanes in empty blocks. Exact for the octree's reason:
//! a block's min–max includes its one-voxel apron, so a sample in an empty block
//! classifies to zero opacity (or cannot change a MIP/MinIP).

use crate::octree::Occupancy;

/// Blocks are `1 << BLOCK_SHIFT` cells on a side.
pub const BLOCK_SHIFT: u32 = 2;
/// Side of a block in cells.
pub const BLOCK_SIZE: usize = 1 << BLOCK_SHIFT;

/// One bit per block, x fastest (block `(bx, by, bz)` is bit `bx + nx·(by + ny·bz)`).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockMask {
    /// Blocks per axis: `max(1, ceil((n − 1) / BLOCK_SIZE))`, as the octree's leaves.
    pub blocks: [usize; 3],
    /// The bits, 32 to a word (bit `i % 32` of word `i / 32`).
    pub words: Vec<u32>,
    /// Blocks with the bit set.
    pub occupied: usize,
}

impl BlockMask {
    /// From the leaves of an occupancy classified at leaf size [`BLOCK_SIZE`].
    pub fn from_occupancy(occ: &Occupancy) -> BlockMask {
        assert_eq!(occ.leaf_size, BLOCK_SIZE, "block mask needs 4³ leaves");
        let mut words = vec![0u32; occ.leaf.len().div_ceil(32)];
        for (i, _) in occ.leaf.iter().enumerate().filter(|(_, &b)| b) {
            words[i / 32] |= 1 << (i % 32);
        }
        BlockMask {
            blocks: occ.leaves,
            words,
            occupied: occ.occupied_leaves,
        }
    }

    /// Whether the block of the cell with lower corner `c` may hold a visible sample.
    #[inline]
    pub fn keeps(&self, c: [usize; 3]) -> bool {
        let b = c.map(|x| x >> BLOCK_SHIFT);
        let i = b[0] + self.blocks[0] * (b[1] + self.blocks[1] * b[2]);
        self.words[i / 32] >> (i % 32) & 1 != 0
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.words.len() * 4
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classify::ClassificationTable;
    use crate::interp::trilinear;
    use crate::math::Vec3;
    use crate::octree::MinMaxOctree;
    use crate::options::Emptiness;
    use crate::scene::Mode;
    use crate::transfer::{Domain, TransferFunction};
    use crate::volume::{Volume, VoxelData};

    /// A volume of blobs on a zero background, so most blocks are empty.
    fn blobs(dims: [usize; 3]) -> Volume {
        let mut d = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let r = |c: [f64; 3]| {
                        ((i as f64 - c[0]).powi(2)
                            + (j as f64 - c[1]).powi(2)
                            + (k as f64 - c[2]).powi(2))
                        .sqrt()
                    };
                    let v = (200.0 - 60.0 * r([5.0, 6.0, 4.0])).max(0.0)
                        + (180.0 - 40.0 * r([17.5, 12.0, 13.0])).max(0.0);
                    d.push(v.min(255.0) as u8);
                }
            }
        }
        Volume::new(dims, VoxelData::U8(d.into())).unwrap()
    }

    #[test]
    fn samples_in_cleared_blocks_are_transparent_and_bits_match_leaves() {
        let dims = [23, 19, 17];
        let v = blobs(dims);
        let VoxelData::U8(data) = v.data() else {
            unreachable!()
        };
        let tf = TransferFunction::new(
            "t",
            Domain::Absolute,
            vec![
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [90.0, 1.0, 1.0, 1.0, 0.0],
                [255.0, 1.0, 1.0, 1.0, 1.0],
            ],
        )
        .unwrap();
        let table = ClassificationTable::new(&tf, v.value_range(), 1.0);
        let tree = MinMaxOctree::build(&v, BLOCK_SIZE).unwrap();
        let occ = Occupancy::classify(&tree, &table, Mode::Dvr, Emptiness::Opacity);
        let mask = BlockMask::from_occupancy(&occ);
        assert_eq!(mask.blocks, [6, 5, 4]);
        assert!(mask.occupied > 0 && mask.occupied < occ.leaf.len());
        let mut seen = [0usize; 2];
        // Every cell (by its lower corner, as the kernel clamps) at a few sub-positions.
        for k in 0..dims[2] - 1 {
            for j in 0..dims[1] - 1 {
                for i in 0..dims[0] - 1 {
                    let keep = mask.keeps([i, j, k]);
                    let b = [i / 4, j / 4, k / 4];
                    assert_eq!(keep, occ.leaf[b[0] + 6 * (b[1] + 5 * b[2])]);
                    seen[keep as usize] += 1;
                    if keep {
                        continue;
                    }
                    for f in [0.0, 0.25, 0.5, 0.99] {
                        let p = Vec3::new(i as f64 + f, j as f64 + 1.0 - f, k as f64 + f * f);
                        let a = table.classify(trilinear(data, dims, p))[3];
                        assert_eq!(a, 0.0, "cell {i},{j},{k} at {f}: α {a}");
                    }
                }
            }
        }
        assert!(seen[0] > 0 && seen[1] > 0, "{seen:?}");
    }
}
