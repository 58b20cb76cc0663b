//! The block mask: for every 4³ block of cells, one bit per 2³ sub-block, set where a
//! sample may be visible under the current classification.
//!
//! Why: the producer streams whole octree leaves (8³), which is coarse for thin
//! structures — in the aneurism only about 5 % of the samples inside occupied leaves have
//! non-zero opacity. Every code path tests a batch's cells against this mask before it
//! fetches any voxel and drops the lanes in empty sub-blocks (in DVR on the SIMD paths,
//! a batch right after one the mask kept whole skips the test: [`TRUSTED_AFTER_FULL`]). Exact for the octree's
//! reason: a region's min–max includes its one-voxel apron, so a sample in an empty one
//! classifies to zero opacity (or cannot change a MIP/MinIP).
//!
//! The 4³ blocks come from a 4³-leaf octree (their ranges are kept with the volume); the
//! 2³ sub-blocks of the kept blocks are then tested on the voxels themselves, once per
//! classification ([`BlockMask::refine`]), so no per-voxel ranges are stored.

use crate::octree::{Occupancy, RangeTest};
use crate::volume::{Volume, VoxelAddress, VoxelData};

/// Blocks are `1 << BLOCK_SHIFT` cells on a side.
pub const BLOCK_SHIFT: u32 = 2;
/// Side of a block in cells.
pub const BLOCK_SIZE: usize = 1 << BLOCK_SHIFT;
/// DVR batches that follow one the block mask kept whole skip the mask's test (its
/// gather and a dozen vector operations), so dense regions pay for it on every other
/// batch only (the AVX-512 and AVX2 paths; `RenderOptions::block_trust`). Exact either way: a sample the mask would drop classifies to zero
/// opacity. Measured (session 12, AVX-512, 8 views, old ÷ new): unshaded 1.030–1.044 /
/// 1.007–1.020 / 1.020–1.028 / 1.014–1.062 on foot / aneurism / engine / fuel, shaded
/// 1.030 / 1.005 / 1.040 / 1.024, AVX2 unshaded 1.031 / 1.005 / 1.010 / 1.005, with 1–5 %
/// more samples evaluated. Two batches: 1.067 / 0.990 / 1.007 / 1.061, so one it is.
pub const TRUSTED_AFTER_FULL: u32 = 1;

/// Most kept 4³ blocks whose sub-blocks [`BlockMask::refine`] tests (≈ 0.35 s of work on
/// this 2-core machine; a 256³ paper set keeps at most 130 k).
pub const REFINE_MAX_BLOCKS: usize = 1 << 21;

/// Blocks per side of a mask tile (`1 << TILE_SHIFT`): a tile's 4³ blocks, 16³ cells,
/// are one 64-byte line of bits.
pub const TILE_SHIFT: u32 = 2;
/// Cells per side of a mask tile, as a shift.
pub const TILE_CELL_SHIFT: u32 = BLOCK_SHIFT + TILE_SHIFT;
/// 32-bit words per tile.
const TILE_WORDS: usize = 16;

/// One tile of the mask: the 512 sub-blocks of 4³ blocks, aligned to a cache line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(C, align(64))]
struct MaskTile([u32; TILE_WORDS]);

/// One bit per 2³ sub-block, stored by tiles of 4³ blocks (16³ cells, 64 bytes): tile
/// `(tx, ty, tz)` is line `tx + tiles_x·(ty + tiles_y·tz)`, and within it the
/// sub-block `(sx, sy, sz)` of its 8³ (each 0–7) is bit `sx + 8sy + 64sz`.
///
/// Why tiles: a ray crosses a new line of the mask every 16 cells along any axis. With
/// blocks in row order (x fastest, a line 256 cells along x but 4 along y and z), a ray
/// moving in y or z met a new line every 4 cells, and the mask's loads were the
/// kernel's second-hottest spot (about 7 % of its samples in perf, session 18).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockMask {
    /// Blocks per axis: `max(1, ceil((n − 1) / BLOCK_SIZE))`, as the octree's leaves.
    pub blocks: [usize; 3],
    /// Tiles per axis: `ceil(blocks / 4)`.
    pub tiles: [usize; 3],
    lines: Vec<MaskTile>,
    /// Blocks with any bit set.
    pub occupied: usize,
    /// Per leaf of an 8³ octree (two blocks a side, x fastest): the box of the
    /// sub-blocks it keeps ([`LeafBox`]), so the producer can test a smaller box.
    pub leaf_boxes: Vec<LeafBox>,
}

/// The kept sub-blocks of an 8³ leaf as a box in sub-block units (0–3 per axis, 2 cells
/// each): `lo` and `hi` inclusive, or empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeafBox {
    pub lo: [u8; 3],
    pub hi: [u8; 3],
}

impl LeafBox {
    pub const EMPTY: LeafBox = LeafBox {
        lo: [4; 3],
        hi: [0; 3],
    };

    pub fn is_empty(&self) -> bool {
        self.lo[0] > self.hi[0]
    }
}

/// Bit of the sub-block holding the cell with lower corner `c`, within its block's byte.
#[inline]
pub fn sub_block(c: [usize; 3]) -> usize {
    (c[0] >> 1 & 1) | (c[1] >> 1 & 1) << 1 | (c[2] >> 1 & 1) << 2
}

/// The kept sub-blocks (a byte, bit `sx + 2sy + 4sz`) of the block whose first cell is
/// `base`: each sub-block's 3³ voxels (2³ cells and their upper apron, clamped into the
/// volume) against `test`. The min–max is taken separably, axis by axis, over the
/// block's 5³ voxels.
fn sub_blocks_kept<T: Copy + Into<f32>>(
    data: &[T],
    address: &VoxelAddress,
    base: [usize; 3],
    test: &RangeTest,
) -> u32 {
    let dims = address.dims();
    let (ax, ay, az) = (address.axis(0), address.axis(1), address.axis(2));
    type Range = (f32, f32);
    let join = |a: Range, b: Range| (a.0.min(b.0), a.1.max(b.1));
    let span = |r: &[Range]| join(join(r[0], r[1]), r[2]);
    let at = |a: usize, o: usize| (base[a] + o).min(dims[a] - 1);
    // Along x: windows [0, 2] and [2, 4] of each of the 5 × 5 rows.
    let mut x = [[(0f32, 0f32); 2]; 25];
    for k in 0..5 {
        for j in 0..5 {
            let row = ay[at(1, j)] + az[at(2, k)];
            let v: [Range; 5] = std::array::from_fn(|q| {
                let v: f32 = data[row + ax[at(0, q)]].into();
                if v.is_finite() {
                    (v, v)
                } else {
                    (f32::NEG_INFINITY, f32::INFINITY)
                }
            });
            x[j + 5 * k] = [span(&v[0..3]), span(&v[2..5])];
        }
    }
    let mut y = [[[(0f32, 0f32); 2]; 2]; 5];
    for k in 0..5 {
        for sx in 0..2 {
            let col: [Range; 5] = std::array::from_fn(|j| x[j + 5 * k][sx]);
            y[k][sx] = [span(&col[0..3]), span(&col[2..5])];
        }
    }
    // Highest lower corner of a cell per axis (0 on an axis one voxel thick).
    let cmax = dims.map(|n| n.saturating_sub(2));
    let mut byte = 0;
    for s in 0..8usize {
        let (sx, sy, sz) = (s & 1, s >> 1 & 1, s >> 2);
        if base[0] + 2 * sx > cmax[0] || base[1] + 2 * sy > cmax[1] || base[2] + 2 * sz > cmax[2] {
            continue; // no cell of the volume lies in this sub-block
        }
        let col: [Range; 3] = std::array::from_fn(|d| y[2 * sz + d][sx][sy]);
        let (lo, hi) = span(&col);
        if test.keeps(lo as f64, hi as f64) {
            byte |= 1 << s;
        }
    }
    byte
}

impl BlockMask {
    /// From the leaves of an occupancy classified at leaf size [`BLOCK_SIZE`]: every
    /// sub-block of a kept block is kept.
    pub fn from_occupancy(occ: &Occupancy) -> BlockMask {
        assert_eq!(occ.leaf_size, BLOCK_SIZE, "block mask needs 4³ leaves");
        let blocks = occ.leaves;
        let tiles = blocks.map(|b| b.div_ceil(1 << TILE_SHIFT));
        let mut mask = BlockMask {
            blocks,
            tiles,
            lines: vec![MaskTile([0; TILE_WORDS]); tiles[0] * tiles[1] * tiles[2]],
            occupied: occ.occupied_leaves,
            leaf_boxes: Vec::new(),
        };
        for (i, _) in occ.leaf.iter().enumerate().filter(|(_, &b)| b) {
            let b = [
                i % blocks[0],
                i / blocks[0] % blocks[1],
                i / (blocks[0] * blocks[1]),
            ];
            mask.set_byte(b, 0xFF);
        }
        mask.leaf_boxes = mask.boxes_of_leaves();
        mask
    }

    /// Leaves of an 8³ octree on the same volume, per axis.
    pub fn leaves8(&self) -> [usize; 3] {
        self.blocks.map(|b| b.div_ceil(2))
    }

    /// The bits as 32-bit words: bit `i` of the mask is bit `i % 32` of word `i / 32`,
    /// and [`BlockMask::bit`] gives a cell's.
    pub fn words(&self) -> &[u32] {
        // SAFETY: `MaskTile` is `repr(C)` around `[u32; 16]`, 64 bytes with no padding
        // (align 64 = size 64), so n tiles are 16·n initialised u32 in a row.
        unsafe {
            std::slice::from_raw_parts(
                self.lines.as_ptr() as *const u32,
                self.lines.len() * TILE_WORDS,
            )
        }
    }

    fn boxes_of_leaves(&self) -> Vec<LeafBox> {
        let nl = self.leaves8();
        let nb = self.blocks;
        let mut out = Vec::with_capacity(nl[0] * nl[1] * nl[2]);
        for lz in 0..nl[2] {
            for ly in 0..nl[1] {
                for lx in 0..nl[0] {
                    let mut bx = LeafBox::EMPTY;
                    for k in 0..2 {
                        for j in 0..2 {
                            for i in 0..2 {
                                let b = [2 * lx + i, 2 * ly + j, 2 * lz + k];
                                if (0..3).any(|a| b[a] >= nb[a]) {
                                    continue;
                                }
                                let byte = self.byte(b);
                                for s in (0..8).filter(|s| byte >> s & 1 != 0) {
                                    let q =
                                        [2 * i + (s & 1), 2 * j + (s >> 1 & 1), 2 * k + (s >> 2)];
                                    for (a, &qa) in q.iter().enumerate() {
                                        bx.lo[a] = bx.lo[a].min(qa as u8);
                                        bx.hi[a] = bx.hi[a].max(qa as u8);
                                    }
                                }
                            }
                        }
                    }
                    out.push(bx);
                }
            }
        }
        out
    }

    /// Clears the sub-blocks of kept blocks whose voxels (cells and upper apron) `test`
    /// finds empty. `volume` must be the one the occupancy was built on. Skipped (the
    /// mask stays at 4³) when more than [`REFINE_MAX_BLOCKS`] blocks are kept: it reads
    /// 125 voxels per kept block, ≈ 170 ns each here, once per transfer function, which
    /// would make editing one on a large dense volume sluggish. Returns whether it ran.
    pub fn refine(&mut self, volume: &Volume, test: &RangeTest) -> bool {
        self.refine_within(volume, test, REFINE_MAX_BLOCKS)
    }

    /// [`BlockMask::refine`] with another limit on the kept blocks.
    pub fn refine_within(&mut self, volume: &Volume, test: &RangeTest, max_blocks: usize) -> bool {
        if self.occupied > max_blocks {
            return false;
        }
        match volume.data() {
            VoxelData::U8(d) => self.refine_with(d, volume.address(), test),
            VoxelData::U16(d) => self.refine_with(d, volume.address(), test),
            VoxelData::I16(d) => self.refine_with(d, volume.address(), test),
            VoxelData::F32(d) => self.refine_with(d, volume.address(), test),
        }
        let nb = self.blocks;
        self.occupied = (0..nb[2])
            .flat_map(|z| (0..nb[1]).flat_map(move |y| (0..nb[0]).map(move |x| [x, y, z])))
            .filter(|&b| self.byte(b) != 0)
            .count();
        self.leaf_boxes = self.boxes_of_leaves();
        true
    }

    fn refine_with<T: Copy + Into<f32> + Sync>(
        &mut self,
        data: &[T],
        address: &VoxelAddress,
        test: &RangeTest,
    ) {
        use rayon::prelude::*;
        let (nb, nt) = (self.blocks, self.tiles);
        let side = 1usize << TILE_SHIFT;
        // Each tile (one line of bits) is refined on its own, in parallel.
        self.lines.par_iter_mut().enumerate().for_each(|(t, line)| {
            let tile = [t % nt[0], t / nt[0] % nt[1], t / (nt[0] * nt[1])];
            for i in 0..side * side * side {
                let l = [i % side, i / side % side, i / (side * side)];
                let b: [usize; 3] = std::array::from_fn(|a| tile[a] * side + l[a]);
                if (0..3).any(|a| b[a] >= nb[a]) || line_byte(&line.0, l) == 0 {
                    continue;
                }
                let byte = sub_blocks_kept(data, address, b.map(|x| x * BLOCK_SIZE), test);
                put_byte(&mut line.0, l, byte);
            }
        });
    }

    /// The line of block `b`.
    #[inline]
    fn tile_of(&self, b: [usize; 3]) -> usize {
        let t = b.map(|x| x >> TILE_SHIFT);
        t[0] + self.tiles[0] * (t[1] + self.tiles[1] * t[2])
    }

    /// The kept sub-blocks of block `b` as a byte, bit [`sub_block`] order.
    fn byte(&self, b: [usize; 3]) -> u32 {
        line_byte(&self.lines[self.tile_of(b)].0, local(b))
    }

    /// Sets block `b`'s sub-block bits to `byte` (bit [`sub_block`] order).
    fn set_byte(&mut self, b: [usize; 3], byte: u32) {
        let t = self.tile_of(b);
        put_byte(&mut self.lines[t].0, local(b), byte);
    }

    /// The bit of the sub-block holding the cell with lower corner `c` (what the SIMD
    /// paths compute).
    #[inline]
    pub fn bit(&self, c: [usize; 3]) -> usize {
        let tile = self.tile_of(c.map(|x| x >> BLOCK_SHIFT));
        tile << 9 | (c[0] >> 1 & 7) | (c[1] >> 1 & 7) << 3 | (c[2] >> 1 & 7) << 6
    }

    /// Whether the sub-block of the cell with lower corner `c` may hold a visible sample.
    #[inline]
    pub fn keeps(&self, c: [usize; 3]) -> bool {
        let bit = self.bit(c);
        self.words()[bit / 32] >> (bit % 32) & 1 != 0
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.lines.len() * std::mem::size_of::<MaskTile>()
            + self.leaf_boxes.len() * std::mem::size_of::<LeafBox>()
    }
}

/// Block `b`'s place in its tile (each 0–3).
fn local(b: [usize; 3]) -> [usize; 3] {
    b.map(|x| x & ((1 << TILE_SHIFT) - 1))
}

/// Bit of sub-block `s` (bit `sx + 2sy + 4sz` of a block's byte) of the block at `l`
/// in its tile.
fn tile_bit(l: [usize; 3], s: usize) -> usize {
    let q = [
        2 * l[0] + (s & 1),
        2 * l[1] + (s >> 1 & 1),
        2 * l[2] + (s >> 2),
    ];
    q[0] + 8 * q[1] + 64 * q[2]
}

fn line_byte(line: &[u32; TILE_WORDS], l: [usize; 3]) -> u32 {
    (0..8).fold(0, |acc, s| {
        let bit = tile_bit(l, s);
        acc | (line[bit / 32] >> (bit % 32) & 1) << s
    })
}

fn put_byte(line: &mut [u32; TILE_WORDS], l: [usize; 3], byte: u32) {
    for s in 0..8 {
        let bit = tile_bit(l, s);
        let w = &mut line[bit / 32];
        *w = (*w & !(1 << (bit % 32))) | (byte >> s & 1) << (bit % 32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classify::ClassificationTable;
    use crate::interp::trilinear;
    use crate::math::Vec3;
    use crate::octree::{MinMaxOctree, RangeTest};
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

    /// The table, the 4³ occupancy and the (unrefined) mask of `v` under a ramp from
    /// transparent at `from` to opaque at 255.
    fn classified(v: &Volume, from: f64) -> (ClassificationTable, Occupancy, BlockMask) {
        let tf = TransferFunction::new(
            "t",
            Domain::Absolute,
            vec![
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [from, 1.0, 1.0, 1.0, 0.0],
                [255.0, 1.0, 1.0, 1.0, 1.0],
            ],
        )
        .unwrap();
        let table = ClassificationTable::new(&tf, v.value_range(), 1.0);
        let tree = MinMaxOctree::build(v, BLOCK_SIZE).unwrap();
        let occ = Occupancy::classify(&tree, &table, Mode::Dvr, Emptiness::Opacity);
        let mask = BlockMask::from_occupancy(&occ);
        (table, occ, mask)
    }

    #[test]
    fn each_tile_is_one_line_and_every_sub_block_has_its_own_bit() {
        // 37 × 21 × 50 cells: tiles cut at every face, 10 × 6 × 13 blocks.
        let v = blobs([38, 22, 51]);
        let (_, occ, mut mask) = classified(&v, 1.0);
        assert_eq!(mask.blocks, [10, 6, 13]);
        assert_eq!(mask.tiles, [3, 2, 4]);
        assert_eq!(
            mask.words().as_ptr() as usize % 64,
            0,
            "tiles start on a line"
        );
        assert_eq!(mask.words().len(), 3 * 2 * 4 * 16);
        // Write a pattern through the bytes of the blocks, read it back through cells.
        let nb = mask.blocks;
        let pattern = |b: [usize; 3]| ((b[0] * 7 + b[1] * 13 + b[2] * 29) % 256) as u32;
        for z in 0..nb[2] {
            for y in 0..nb[1] {
                for x in 0..nb[0] {
                    mask.set_byte([x, y, z], pattern([x, y, z]));
                }
            }
        }
        let mut seen = std::collections::HashSet::new();
        for k in 0..50 {
            for j in 0..21 {
                for i in 0..37 {
                    let c = [i, j, k];
                    let b = c.map(|x| x >> BLOCK_SHIFT);
                    let bit = mask.bit(c);
                    assert!(bit < mask.words().len() * 32);
                    // One line per 16³ cells.
                    let t = c.map(|x| x >> TILE_CELL_SHIFT);
                    assert_eq!(bit / 512, t[0] + 3 * (t[1] + 2 * t[2]), "{c:?}");
                    let want = pattern(b) >> sub_block(c) & 1 != 0;
                    assert_eq!(mask.keeps(c), want, "{c:?}");
                    // Cells of one sub-block share its bit; no two sub-blocks do.
                    let sub = c.map(|x| x >> 1);
                    seen.insert((sub, bit));
                }
            }
        }
        let subs: std::collections::HashSet<_> = seen.iter().map(|(s, _)| *s).collect();
        let bits: std::collections::HashSet<_> = seen.iter().map(|(_, b)| *b).collect();
        assert_eq!(seen.len(), subs.len());
        assert_eq!(bits.len(), subs.len());
        assert!(occ.occupied_leaves > 0);
    }

    #[test]
    fn samples_in_cleared_blocks_are_transparent_and_bits_match_leaves() {
        let dims = [23, 19, 17];
        let v = blobs(dims);
        let VoxelData::U8(data) = v.data() else {
            unreachable!()
        };
        let (table, occ, mask) = classified(&v, 90.0);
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

    #[test]
    fn samples_in_cleared_sub_blocks_are_transparent() {
        for dims in [[23, 19, 17], [9, 1, 6], [2, 5, 3]] {
            let v = blobs(dims);
            let VoxelData::U8(data) = v.data() else {
                unreachable!()
            };
            let (table, _, coarse) = classified(&v, 120.0);
            let test = RangeTest::new(&table, Mode::Dvr, Emptiness::Opacity);
            let mut capped = coarse.clone();
            let ran = capped.refine_within(&v, &test, coarse.occupied.saturating_sub(1));
            assert_eq!(ran, coarse.occupied == 0);
            if !ran {
                assert_eq!(capped, coarse, "over the limit the mask stays at 4³");
            }
            let mut mask = coarse.clone();
            assert!(mask.refine(&v, &test));
            let mut cleared = 0;
            let cells = dims.map(|n| n.saturating_sub(1).max(1));
            for k in 0..cells[2] {
                for j in 0..cells[1] {
                    for i in 0..cells[0] {
                        let c = [i, j, k];
                        // The refined mask keeps a subset of the blocks' cells.
                        assert!(!mask.keeps(c) || coarse.keeps(c), "{dims:?} {c:?}");
                        if mask.keeps(c) {
                            continue;
                        }
                        cleared += coarse.keeps(c) as usize;
                        for f in [0.0, 0.25, 0.5, 0.99] {
                            let p = Vec3::new(i as f64 + f, j as f64 + 1.0 - f, k as f64 + f * f);
                            let a = table.classify(trilinear(data, dims, p))[3];
                            assert_eq!(a, 0.0, "{dims:?} cell {c:?} at {f}: α {a}");
                        }
                    }
                }
            }
            if dims == [23, 19, 17] {
                assert!(cleared > 0, "no sub-block of a kept block was cleared");
                assert!(mask.occupied > 0 && mask.occupied <= coarse.occupied);
            }
        }
    }
}
