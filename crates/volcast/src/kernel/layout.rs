//! How the kernel finds voxels: the volume's own array (borrowed, no copy: row order,
//! or bricks when the volume is stored bricked) or a bricked copy of a row-order volume
//! in the native voxel type. Bricks: [`crate::bricks`].

use std::sync::Arc;

use super::huge_pages;
use crate::bricks::BrickGrid;
use crate::options::RenderOptions;
use crate::volume::{Volume, VoxelData};
use crate::VolcastError;

/// Largest buffer (in voxels) the 32-bit offsets of the SIMD paths can address; larger
/// volumes render on the scalar path.
pub(crate) const SIMD_MAX_VOXELS: usize = (i32::MAX as usize) - 64;

#[derive(Debug)]
enum Storage {
    /// The volume's own array: row order (`None`), or the volume's bricks with their
    /// cell tables.
    Own(Option<(BrickGrid, [Vec<u32>; 3])>),
    /// A bricked copy with its per-axis offset tables.
    Bricked {
        data: VoxelData,
        grid: BrickGrid,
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

impl VolumeLayout {
    /// The volume's own array, no copy: row order, or its bricks when the volume is
    /// stored bricked (row-order pages as they are: moving them onto huge pages in place
    /// measured 0.97–1.03, noise).
    pub fn linear(volume: Arc<Volume>) -> VolumeLayout {
        let bricks = volume.bricks().map(|g| (g, g.cell_tables(volume.dims())));
        VolumeLayout {
            volume,
            storage: Storage::Own(bricks),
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
        let grid = BrickGrid::new(dims, brick_size).ok_or_else(|| {
            VolcastError::InvalidVolume(format!("bricks of {brick_size} would be too many voxels"))
        })?;
        let total = grid.total();
        // u32 tables must hold every offset.
        if total + crate::bricks::PAD > u32::MAX as usize {
            return Err(VolcastError::InvalidVolume(format!(
                "a bricked copy of {total} voxels exceeds the 2^32 the kernel addresses; use the linear layout"
            )));
        }
        let linear = volume.to_linear();
        let data = match linear.data() {
            VoxelData::U8(d) => VoxelData::U8(grid.copy(d, dims, huge).into()),
            VoxelData::U16(d) => VoxelData::U16(grid.copy(d, dims, huge).into()),
            VoxelData::I16(d) => VoxelData::I16(grid.copy(d, dims, huge).into()),
            VoxelData::F32(d) => VoxelData::F32(grid.copy(d, dims, huge).into()),
        };
        drop(linear);
        let tables = grid.cell_tables(dims);
        Ok(VolumeLayout {
            volume,
            storage: Storage::Bricked { data, grid, tables },
            huge,
        })
    }

    /// The layout the options ask for: a volume stored bricked renders from its own
    /// bricks; a row-order one from a bricked copy with `options.brick_size` (on huge
    /// pages when `options.huge_pages`) when `options.bricked`, from itself otherwise.
    pub fn from_options(
        volume: &Arc<Volume>,
        options: &RenderOptions,
    ) -> Result<VolumeLayout, VolcastError> {
        if options.bricked && volume.bricks().is_none() {
            let huge = options.huge_pages;
            VolumeLayout::bricked_with(volume.clone(), options.brick_size, huge)
        } else {
            Ok(VolumeLayout::linear(volume.clone()))
        }
    }

    /// Whether this layout asked for huge pages behind the array the kernel reads
    /// (only a bricked copy does).
    pub fn huge_pages(&self) -> bool {
        self.huge || self.volume.bricks().is_some()
    }

    /// Bytes of the array the kernel reads that the system backs with huge pages
    /// (Linux, from `/proc/self/smaps`; `None` where that cannot be read).
    pub fn huge_page_bytes(&self) -> Option<usize> {
        let (ptr, bytes) = match &self.storage {
            Storage::Own(_) => voxel_bytes(self.volume.data()),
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
            Storage::Own(b) => b.as_ref().map(|(g, _)| g.size),
            Storage::Bricked { grid, .. } => Some(grid.size),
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

    /// Bytes this layout holds beyond the volume's own array (a copy, or tables only).
    pub fn extra_bytes(&self) -> usize {
        let table_bytes = |t: &[Vec<u32>; 3]| t.iter().map(|t| t.len() * 4).sum::<usize>();
        match &self.storage {
            Storage::Own(b) => b.as_ref().map_or(0, |(_, t)| table_bytes(t)),
            Storage::Bricked { data, tables, .. } => {
                data.len() * data.voxel_type().size_bytes() + table_bytes(tables)
            }
        }
    }

    pub(crate) fn view<'a>(&'a self) -> View<'a> {
        let dims = self.volume.dims();
        let mut shape = None;
        let mut bricked = |data: &'a VoxelData, grid: &BrickGrid, tables: &'a [Vec<u32>; 3]| {
            if grid.size.is_power_of_two() {
                shape = Some(BrickShape {
                    shift: grid.size.trailing_zeros(),
                    stride: grid.brick_stride(),
                    row: grid.row(),
                });
            }
            (data, Some(tables), grid.row(), data.len(), true)
        };
        let (data, tables, delta, len, padded) = match &self.storage {
            Storage::Own(None) => {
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
            Storage::Own(Some((grid, tables))) => bricked(self.volume.data(), grid, tables),
            Storage::Bricked { data, grid, tables } => bricked(data, grid, tables),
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
