//! Brick order: voxels stored brick by brick instead of row by row.
//!
//! A brick has side `B` cells and stores `B + 1` voxels per axis: the extra layer is a
//! one-voxel apron on the upper faces, a copy of the neighbouring brick's first layer.
//! A trilinear cell whose lower corner lies in a brick therefore reads only that brick,
//! and its eight corners sit at fixed offsets (`1`, `B + 1`, `(B + 1)²`) from the lower
//! corner, as in row order (`1`, `nx`, `nx·ny`).
//!
//! Why: a tile's rays touch a compact region of the volume, and in row order a region
//! narrower than a cache line along x wastes most of each line it reads; in a brick,
//! neighbouring rows and slices are close in memory. Frames from volumes stored in 64³
//! bricks measured 1.10–1.18× faster on foot and engine (Zen 3, session 17).
//!
//! The same arrangement serves two owners: a volume stored bricked
//! ([`crate::Volume::into_bricked`], no second copy) and the bricked copy a
//! [`crate::kernel::layout::VolumeLayout`] makes of a row-order volume.

use crate::kernel::huge_pages;

/// Extra voxels after the data of a bricked buffer, so a SIMD read of a voxel pair (4
/// bytes from a `u8` offset) never leaves the allocation.
pub const PAD: usize = 8;

/// The brick side volumes are stored with by default ([`crate::Volume::into_bricked`]):
/// 64 cells, 65³ voxels a brick, 4.7 % of aprons on a 256³ volume. Against row order,
/// in-process on Zen 3 (foot / aneurism / engine / fuel, median of three runs): bricks
/// of 32 1.140 / 1.057 / 1.103 / 1.035, of 64 1.184 / 1.065 / 1.098 / 1.047, of 128
/// 1.070 / 1.029 / 1.033 / 1.022, of 256 (one brick: row order with other strides)
/// 1.001 / 1.007 / 1.003 / 1.011.
pub const DEFAULT_BRICK: usize = 64;

/// Bricks of `size` cells a side over a volume of `dims` voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BrickGrid {
    /// Cells per brick side (voxels per side: `size + 1`).
    pub size: usize,
    /// Bricks per axis.
    pub count: [usize; 3],
}

impl BrickGrid {
    /// The bricks covering every cell of `dims`; `None` when `size` is outside 4–256 or
    /// the bricked array would need more than 2^37 voxels.
    pub fn new(dims: [usize; 3], size: usize) -> Option<BrickGrid> {
        if !(4..=256).contains(&size) {
            return None;
        }
        let g = BrickGrid {
            size,
            count: dims.map(|n| bricks_along(n, size)),
        };
        let total = g
            .count
            .iter()
            .try_fold(g.brick_voxels(), |acc, &n| acc.checked_mul(n))?;
        (total <= 1 << 37).then_some(g)
    }

    /// Voxels per brick side.
    pub fn side(&self) -> usize {
        self.size + 1
    }

    pub fn brick_voxels(&self) -> usize {
        self.side().pow(3)
    }

    /// Voxels of all bricks (without [`PAD`]).
    pub fn total(&self) -> usize {
        self.brick_voxels() * self.count[0] * self.count[1] * self.count[2]
    }

    /// Offset between neighbouring bricks along each axis.
    pub fn brick_stride(&self) -> [usize; 3] {
        let b = self.brick_voxels();
        [b, self.count[0] * b, self.count[0] * self.count[1] * b]
    }

    /// Offset between neighbouring voxels of one brick along each axis.
    pub fn row(&self) -> [usize; 3] {
        let s = self.side();
        [1, s, s * s]
    }

    /// Per axis, the offset of the lower corner of cell `i` (`0 ..= n − 2`; one cell on
    /// an axis one voxel thick): the brick the cell lies in, never an apron.
    pub fn cell_tables(&self, dims: [usize; 3]) -> [Vec<u32>; 3] {
        let (stride, row) = (self.brick_stride(), self.row());
        [0, 1, 2].map(|a| {
            let cells = dims[a].saturating_sub(1).max(1);
            (0..cells)
                .map(|i| ((i / self.size) * stride[a] + (i % self.size) * row[a]) as u32)
                .collect()
        })
    }

    /// Per axis, where voxel `i` (`0 ..= n − 1`) is stored: in the brick `i / B`, or for
    /// a last voxel on a brick boundary, in the last brick's apron.
    pub fn voxel_tables(&self, dims: [usize; 3]) -> [Vec<usize>; 3] {
        let (stride, row) = (self.brick_stride(), self.row());
        [0, 1, 2].map(|a| {
            (0..dims[a])
                .map(|i| {
                    let q = (i / self.size).min(self.count[a] - 1);
                    q * stride[a] + (i - q * self.size) * row[a]
                })
                .collect()
        })
    }

    /// A bricked copy of the row-order array `src` (then [`PAD`] default voxels), on
    /// huge pages where `huge` and the system grants them.
    pub fn copy<T: Copy + Default>(&self, src: &[T], dims: [usize; 3], huge: bool) -> Vec<T> {
        let (b, side) = (self.size, self.side());
        let total = self.total();
        let mut out: Vec<T> = Vec::with_capacity(total + PAD);
        if huge {
            let bytes = out.capacity() * std::mem::size_of::<T>();
            huge_pages::advise_before_fill(out.as_ptr() as *const u8, bytes);
        }
        let (nx, nxy) = (dims[0], dims[0] * dims[1]);
        let nb = self.count;
        for bz in 0..nb[2] {
            for by in 0..nb[1] {
                for bx in 0..nb[0] {
                    for lz in 0..side {
                        let z = (bz * b + lz).min(dims[2] - 1);
                        for ly in 0..side {
                            let y = (by * b + ly).min(dims[1] - 1);
                            let row = y * nx + z * nxy;
                            let x0 = bx * b;
                            let xe = (x0 + side).min(dims[0]);
                            if x0 < dims[0] {
                                out.extend_from_slice(&src[row + x0..row + xe]);
                            }
                            // Beyond the volume: replicate the last voxel (never weighted).
                            let last = src[row + dims[0] - 1];
                            for _ in (xe.max(x0))..x0 + side {
                                out.push(last);
                            }
                        }
                    }
                }
            }
        }
        debug_assert_eq!(out.len(), total);
        out.resize(total + PAD, T::default());
        out
    }
}

/// Why storing a volume of `dims` voxels of `voxel_bytes` bytes in bricks of `size` would
/// make it worse, or `None` when it would not: more voxels than a brick grid can hold, or
/// a bricked array beyond the 2^31 voxels the SIMD paths address while row order is
/// within them, or (with `available` bytes of memory known) a copy over half of it.
pub fn refused(
    dims: [usize; 3],
    voxel_bytes: usize,
    size: usize,
    available: Option<u64>,
) -> Option<String> {
    let Some(grid) = BrickGrid::new(dims, size) else {
        return Some(format!("bricks of {size} would need more than 2^37 voxels"));
    };
    let simd = crate::kernel::layout::SIMD_MAX_VOXELS;
    let voxels = dims.iter().product::<usize>();
    let stored = grid.total() + PAD;
    if stored > simd && voxels <= simd {
        return Some(format!(
            "bricks of {size} would hold {stored} voxels, beyond the {simd} the SIMD paths address"
        ));
    }
    let bytes = (stored * voxel_bytes) as u64;
    match available {
        Some(a) if bytes > a / 2 => Some(format!(
            "bricks of {size} would need {:.1} GiB, and {:.1} GiB of memory is available",
            bytes as f64 / (1u64 << 30) as f64,
            a as f64 / (1u64 << 30) as f64
        )),
        _ => None,
    }
}

/// Bricks along an axis of `n` voxels: every cell `0 ..= n − 2` (one when `n == 1`).
fn bricks_along(n: usize, brick: usize) -> usize {
    n.saturating_sub(1).max(1).div_ceil(brick)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_voxel_is_found_where_the_copy_put_it() {
        for dims in [[9, 7, 5], [1, 6, 4], [17, 1, 3], [4, 4, 1], [13, 9, 2]] {
            let n = dims[0] * dims[1] * dims[2];
            let src: Vec<u32> = (0..n as u32).collect();
            for b in [4, 5, 8] {
                let g = BrickGrid::new(dims, b).unwrap();
                let copy = g.copy(&src, dims, false);
                assert_eq!(copy.len(), g.total() + PAD);
                let t = g.voxel_tables(dims);
                for k in 0..dims[2] {
                    for j in 0..dims[1] {
                        for i in 0..dims[0] {
                            let want = (i + dims[0] * (j + dims[1] * k)) as u32;
                            assert_eq!(copy[t[0][i] + t[1][j] + t[2][k]], want, "{dims:?} {b}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_cell_and_its_corners_lie_in_one_brick() {
        let dims = [18, 9, 10];
        let n = dims[0] * dims[1] * dims[2];
        let src: Vec<u32> = (0..n as u32).collect();
        let g = BrickGrid::new(dims, 4).unwrap();
        let copy = g.copy(&src, dims, false);
        let (cells, row) = (g.cell_tables(dims), g.row());
        for k in 0..dims[2] - 1 {
            for j in 0..dims[1] - 1 {
                for i in 0..dims[0] - 1 {
                    let o = (cells[0][i] + cells[1][j] + cells[2][k]) as usize;
                    for c in 0..8 {
                        let (dx, dy, dz) = (c & 1, c >> 1 & 1, c >> 2);
                        let at = o + dx * row[0] + dy * row[1] + dz * row[2];
                        let want = (i + dx) + dims[0] * ((j + dy) + dims[1] * (k + dz));
                        assert_eq!(copy[at] as usize, want);
                        assert_eq!(at / g.brick_voxels(), o / g.brick_voxels());
                    }
                }
            }
        }
    }

    #[test]
    fn bricking_is_refused_where_it_would_cost_the_simd_paths_or_the_memory() {
        // 1024³ bytes: 1.05 GiB of bricks, within the SIMD paths' 2^31 voxels.
        assert_eq!(refused([1024; 3], 1, 64, None), None);
        assert_eq!(refused([1024; 3], 1, 64, Some(8 << 30)), None);
        let low = refused([1024; 3], 1, 64, Some(1 << 30)).unwrap();
        assert!(low.contains("available"), "{low}");
        // 2^31 − 2^24 voxels fit row order's 32-bit offsets; with aprons they would not.
        let near = [2048, 1024, 1016];
        assert!(refused(near, 1, 64, None).unwrap().contains("SIMD"));
        // Beyond the SIMD paths in row order already: bricks lose nothing there.
        assert_eq!(refused([2048, 1024, 1100], 1, 64, None), None);
        assert!(refused([1 << 20, 1 << 17, 2], 1, 4, None)
            .unwrap()
            .contains("2^37"));
    }

    #[test]
    fn refuses_sizes_outside_4_to_256() {
        assert!(BrickGrid::new([8, 8, 8], 3).is_none());
        assert!(BrickGrid::new([8, 8, 8], 257).is_none());
        assert_eq!(BrickGrid::new([257, 2, 1], 64).unwrap().count, [4, 1, 1]);
        assert_eq!(BrickGrid::new([258, 2, 1], 64).unwrap().count, [5, 1, 1]);
    }
}
