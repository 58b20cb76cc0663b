//! How the kernel finds voxels: the volume's own linear array (borrowed, no copy) or a
//! bricked copy in the native voxel type.
//!
//! Bricks have side `B` cells and store `B + 1` voxels per axis: the extra layer is a
//! one-voxel apron on the upper faces, a copy of the neighbouring brick's first layer.
//! A trilinear cell whose lower corner lies in a brick therefore reads only that brick,
//! and its eight corners sit at fixed offsets (`1`, `B + 1`, `(B + 1)²`) from the lower
//! corner, as in the linear layout (`1`, `nx`, `nx·ny`).

use std::sync::Arc;

use super::huge_pages;
use crate::options::RenderOptions;
use crate::volume::{Volume, VoxelData};
use crate::VolcastError;

/// Extra voxels after the data of an owned (bricked) buffer, so a SIMD read of a voxel
/// pair (4 bytes from a `u8` offset) never leaves the allocation.
const PAD: usize = 8;

/// Largest buffer (in voxels) the 32-bit offsets of the SIMD paths can address; larger
/// volumes render on the scalar path.
pub(crate) const SIMD_MAX_VOXELS: usize = (i32::MAX as usize) - 64;

#[derive(Debug)]
enum Storage {
    /// The volume's own array.
    Linear,
    /// A bricked copy with its per-axis offset tables.
    Bricked {
        data: VoxelData,
        brick: usize,
        /// Bricks per axis.
        count: [usize; 3],
        /// Offset of the lower corner of cell `i` along x, y, z (summed per sample).
        tables: [Vec<u32>; 3],
    },
}

/// The voxel arrangement the kernel reads: built once per volume (and brick size) and
/// reused across frames. `Send + Sync`; share it through an `Arc`.
#[derive(Debug)]
pub struct VolumeLayout {
    volume: Arc<Volume>,
    storage: Storage,
    /// Whether the kernel's array was asked onto huge pages ([`huge_pages`]).
    huge: bool,
}

/// The native voxel array of a layout.
#[derive(Debug, Clone, Copy)]
pub(crate) enum VoxelRef<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
    I16(&'a [i16]),
    F32(&'a [f32]),
}

/// Everything the kernel needs to address voxels, borrowed from a layout.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View<'a> {
    pub data: VoxelRef<'a>,
    pub dims: [usize; 3],
    /// Offsets of the +x, +y, +z corner of a cell from its lower corner (0 on an axis
    /// one voxel thick, whose interpolation weight is always 0).
    pub delta: [usize; 3],
    /// Bricked: per-axis tables of cell offsets; linear: `None` (offset = i + nx·j + nx·ny·k).
    pub tables: Option<&'a [Vec<u32>; 3]>,
    /// Bricked with a power-of-two side: the offset arithmetic of [`BrickShape`] (the
    /// SIMD paths compute it instead of reading the tables).
    pub shape: Option<BrickShape>,
    /// Largest lower-corner-of-a-row offset from which reading two adjacent voxels as one
    /// 32-bit word stays inside the array.
    pub pair_safe_max: usize,
    /// Whether 32-bit offsets address the whole array (the SIMD paths need it).
    pub simd_ok: bool,
    /// Whether `pair_safe_max` is below some valid offset (then SIMD must check).
    pub pair_check: bool,
}

/// Cell offsets of a bricked layout whose side is `1 << shift`: along each axis,
/// `(i >> shift) · stride + (i & (side − 1)) · row`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BrickShape {
    pub shift: u32,
    pub stride: [usize; 3],
    pub row: [usize; 3],
}

impl<'a> View<'a> {
    /// Offset of the lower corner of cell `(i, j, k)`.
    #[inline(always)]
    pub fn cell_offset(&self, i: usize, j: usize, k: usize) -> usize {
        match self.tables {
            Some(t) => (t[0][i] + t[1][j] + t[2][k]) as usize,
            None => i + self.dims[0] * (j + self.dims[1] * k),
        }
    }
}

fn axis_table(n: usize, brick: usize, stride: usize, row: usize) -> Vec<u32> {
    // Cells have lower corners 0..=n-2 (0 when n == 1).
    let cells = n.saturating_sub(1).max(1);
    (0..cells)
        .map(|i| ((i / brick) * stride + (i % brick) * row) as u32)
        .collect()
}

/// The start and byte length of a voxel array.
fn voxel_bytes(data: &VoxelData) -> (*const u8, usize) {
    let size = data.voxel_type().size_bytes();
    let ptr = match data {
        VoxelData::U8(d) => d.as_ptr(),
        VoxelData::U16(d) => d.as_ptr() as *const u8,
        VoxelData::I16(d) => d.as_ptr() as *const u8,
        VoxelData::F32(d) => d.as_ptr() as *const u8,
    };
    (ptr, data.len() * size)
}

fn bricks_along(n: usize, brick: usize) -> usize {
    n.saturating_sub(1).max(1).div_ceil(brick)
}

fn brick_copy<T: Copy + Default>(src: &[T], dims: [usize; 3], b: usize, huge: bool) -> Vec<T> {
    let nb = [
        bricks_along(dims[0], b),
        bricks_along(dims[1], b),
        bricks_along(dims[2], b),
    ];
    let side = b + 1;
    let bvol = side * side * side;
    let total = nb[0] * nb[1] * nb[2] * bvol;
    let mut out: Vec<T> = Vec::with_capacity(total + PAD);
    if huge {
        let bytes = out.capacity() * std::mem::size_of::<T>();
        huge_pages::advise_before_fill(out.as_ptr() as *const u8, bytes);
    }
    let (nx, nxy) = (dims[0], dims[0] * dims[1]);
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

impl VolumeLayout {
    /// The volume's own array, x fastest: no copy (and its pages as they are: moving
    /// them onto huge pages in place measured 0.97–1.03, noise).
    pub fn linear(volume: Arc<Volume>) -> VolumeLayout {
        VolumeLayout {
            volume,
            storage: Storage::Linear,
            huge: false,
        }
    }

    /// A bricked copy with bricks of `brick_size` cells per side (4 to 256).
    pub fn bricked(volume: Arc<Volume>, brick_size: usize) -> Result<VolumeLayout, VolcastError> {
        VolumeLayout::bricked_with(volume, brick_size, false)
    }

    /// A bricked copy; with `huge`, allocated on huge pages (1.02–1.04 faster frames).
    fn bricked_with(
        volume: Arc<Volume>,
        brick_size: usize,
        huge: bool,
    ) -> Result<VolumeLayout, VolcastError> {
        if !(4..=256).contains(&brick_size) {
            return Err(VolcastError::InvalidOption(format!(
                "--brick-size {brick_size} must be between 4 and 256"
            )));
        }
        let dims = volume.dims();
        let b = brick_size;
        let nb = [
            bricks_along(dims[0], b),
            bricks_along(dims[1], b),
            bricks_along(dims[2], b),
        ];
        let side = b + 1;
        let bvol = side * side * side;
        let total = nb
            .iter()
            .try_fold(bvol, |acc, &n| acc.checked_mul(n))
            .ok_or_else(|| VolcastError::InvalidVolume("bricked size overflows".into()))?;
        if total > (1usize << 37) {
            return Err(VolcastError::InvalidVolume(format!(
                "bricks of {b} would need {total} voxels"
            )));
        }
        let data = match volume.data() {
            VoxelData::U8(d) => VoxelData::U8(brick_copy(d, dims, b, huge).into()),
            VoxelData::U16(d) => VoxelData::U16(brick_copy(d, dims, b, huge).into()),
            VoxelData::I16(d) => VoxelData::I16(brick_copy(d, dims, b, huge).into()),
            VoxelData::F32(d) => VoxelData::F32(brick_copy(d, dims, b, huge).into()),
        };
        let tables = [
            axis_table(dims[0], b, bvol, 1),
            axis_table(dims[1], b, nb[0] * bvol, side),
            axis_table(dims[2], b, nb[0] * nb[1] * bvol, side * side),
        ];
        // u32 tables must hold every offset.
        let tables = if total + PAD <= u32::MAX as usize {
            tables
        } else {
            return Err(VolcastError::InvalidVolume(format!(
                "a bricked copy of {total} voxels exceeds the 2^32 the kernel addresses; use the linear layout"
            )));
        };
        Ok(VolumeLayout {
            volume,
            storage: Storage::Bricked {
                data,
                brick: b,
                count: nb,
                tables,
            },
            huge,
        })
    }

    /// The layout the options ask for: bricked with `options.brick_size` (on huge pages
    /// when `options.huge_pages`) when `options.bricked`, linear otherwise.
    pub fn from_options(
        volume: &Arc<Volume>,
        options: &RenderOptions,
    ) -> Result<VolumeLayout, VolcastError> {
        if options.bricked {
            let huge = options.huge_pages;
            VolumeLayout::bricked_with(volume.clone(), options.brick_size, huge)
        } else {
            Ok(VolumeLayout::linear(volume.clone()))
        }
    }

    /// Whether this layout asked for huge pages behind the array the kernel reads
    /// (only a bricked copy does).
    pub fn huge_pages(&self) -> bool {
        self.huge
    }

    /// Bytes of the array the kernel reads that the system backs with huge pages
    /// (Linux, from `/proc/self/smaps`; `None` where that cannot be read).
    pub fn huge_page_bytes(&self) -> Option<usize> {
        let (ptr, bytes) = match &self.storage {
            Storage::Linear => voxel_bytes(self.volume.data()),
            Storage::Bricked { data, .. } => voxel_bytes(data),
        };
        huge_pages::huge_bytes(ptr, bytes)
    }

    pub fn volume(&self) -> &Arc<Volume> {
        &self.volume
    }

    /// Whether this layout was built from exactly this volume (same allocation).
    pub fn is_for(&self, volume: &Arc<Volume>) -> bool {
        Arc::ptr_eq(&self.volume, volume)
    }

    /// Brick side in cells, `None` for the linear layout.
    pub fn brick_size(&self) -> Option<usize> {
        match &self.storage {
            Storage::Linear => None,
            Storage::Bricked { brick, .. } => Some(*brick),
        }
    }

    pub fn is_bricked(&self) -> bool {
        self.brick_size().is_some()
    }

    /// "linear" or "bricked-B".
    pub fn name(&self) -> String {
        match self.brick_size() {
            None => "linear".into(),
            Some(b) => format!("bricked-{b}"),
        }
    }

    /// Bytes this layout holds beyond the volume itself (0 for linear).
    pub fn extra_bytes(&self) -> usize {
        match &self.storage {
            Storage::Linear => 0,
            Storage::Bricked { data, tables, .. } => {
                data.len() * data.voxel_type().size_bytes()
                    + tables.iter().map(|t| t.len() * 4).sum::<usize>()
            }
        }
    }

    pub(crate) fn view(&self) -> View<'_> {
        let dims = self.volume.dims();
        let mut shape = None;
        let (data, tables, delta, len, padded) = match &self.storage {
            Storage::Linear => {
                let delta = [
                    usize::from(dims[0] > 1),
                    if dims[1] > 1 { dims[0] } else { 0 },
                    if dims[2] > 1 { dims[0] * dims[1] } else { 0 },
                ];
                (
                    self.volume.data(),
                    None,
                    delta,
                    self.volume.voxel_count(),
                    false,
                )
            }
            Storage::Bricked {
                data,
                tables,
                brick,
                count,
            } => {
                let side = brick + 1;
                let bvol = side * side * side;
                if brick.is_power_of_two() {
                    shape = Some(BrickShape {
                        shift: brick.trailing_zeros(),
                        stride: [bvol, count[0] * bvol, count[0] * count[1] * bvol],
                        row: [1, side, side * side],
                    });
                }
                (data, Some(tables), [1, side, side * side], data.len(), true)
            }
        };
        let r = match data {
            VoxelData::U8(d) => VoxelRef::U8(d),
            VoxelData::U16(d) => VoxelRef::U16(d),
            VoxelData::I16(d) => VoxelRef::I16(d),
            VoxelData::F32(d) => VoxelRef::F32(d),
        };
        // A pair read takes 4 bytes: 4 voxels of u8, 2 of u16/i16 (f32 reads singly).
        let pair_len = match r {
            VoxelRef::U8(_) => 4,
            VoxelRef::U16(_) | VoxelRef::I16(_) => 2,
            VoxelRef::F32(_) => 1,
        };
        let pair_safe_max = len.saturating_sub(pair_len);
        View {
            data: r,
            dims,
            delta,
            tables,
            shape,
            pair_safe_max,
            simd_ok: len <= SIMD_MAX_VOXELS,
            pair_check: !padded,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn volume(dims: [usize; 3]) -> Arc<Volume> {
        let n = dims[0] * dims[1] * dims[2];
        let data = (0..n).map(|i| (i * 7 % 251) as u8).collect();
        Arc::new(Volume::new(dims, VoxelData::U8(data)).unwrap())
    }

    fn value(view: &View, off: usize) -> u8 {
        match view.data {
            VoxelRef::U8(d) => d[off],
            _ => unreachable!(),
        }
    }

    #[test]
    fn every_cell_reads_the_same_corners_in_both_layouts() {
        for dims in [[9, 7, 5], [1, 6, 4], [17, 1, 3], [4, 4, 1]] {
            let v = volume(dims);
            let lin = VolumeLayout::linear(v.clone());
            for b in [4, 5, 8] {
                let br = VolumeLayout::bricked(v.clone(), b).unwrap();
                let (l, r) = (lin.view(), br.view());
                let cells = |n: usize| n.saturating_sub(1).max(1);
                for k in 0..cells(dims[2]) {
                    for j in 0..cells(dims[1]) {
                        for i in 0..cells(dims[0]) {
                            let (ol, or) = (l.cell_offset(i, j, k), r.cell_offset(i, j, k));
                            for c in 0..8 {
                                let pick = |vw: &View, o: usize| {
                                    o + if c & 1 != 0 { vw.delta[0] } else { 0 }
                                        + if c & 2 != 0 { vw.delta[1] } else { 0 }
                                        + if c & 4 != 0 { vw.delta[2] } else { 0 }
                                };
                                let (a, bb) = (value(&l, pick(&l, ol)), value(&r, pick(&r, or)));
                                // Axes one voxel thick have weight 0 on the upper corner;
                                // both layouts then read a real voxel of the same cell.
                                if dims.iter().all(|&d| d > 1) {
                                    assert_eq!(
                                        a, bb,
                                        "dims {dims:?} b {b} cell {i},{j},{k} corner {c}"
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn brick_shape_arithmetic_equals_the_tables() {
        let v = volume([19, 9, 12]);
        for b in [4, 8, 16] {
            let l = VolumeLayout::bricked(v.clone(), b).unwrap();
            let view = l.view();
            let s = view.shape.expect("power of two");
            let t = view.tables.unwrap();
            for (a, table) in t.iter().enumerate() {
                for (i, &o) in table.iter().enumerate() {
                    let want = (i >> s.shift) * s.stride[a] + (i & (b - 1)) * s.row[a];
                    assert_eq!(o as usize, want);
                }
            }
        }
        assert!(VolumeLayout::bricked(v, 5).unwrap().view().shape.is_none());
    }

    #[test]
    fn rejects_bad_brick_sizes() {
        let v = volume([4, 4, 4]);
        assert!(VolumeLayout::bricked(v.clone(), 3).is_err());
        assert!(VolumeLayout::bricked(v, 300).is_err());
    }
}
