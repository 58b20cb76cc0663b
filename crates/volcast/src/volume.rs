//! A regular grid of scalar samples, kept in the voxel type it was loaded with.
//!
//! Index space: voxel `(i, j, k)` sits at the continuous index point `(i, j, k)`; the
//! volume's box spans `[-0.5, n - 0.5]` on each axis (cell convention), so a volume one
//! voxel thick still renders as a slab one spacing thick. Model space is index space
//! scaled by the spacing; world space adds the direction matrix and the origin.

use std::borrow::Cow;

use crate::bricks::BrickGrid;
use crate::math::{Mat3, Vec3};
use crate::samples::Samples;
use crate::VolcastError;

/// The voxel types the engines read directly. Other input types are converted to one of
/// these by the readers (see `volcast-io`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VoxelType {
    U8,
    U16,
    I16,
    F32,
}

impl VoxelType {
    pub fn size_bytes(self) -> usize {
        match self {
            VoxelType::U8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::F32 => 4,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "uint8",
            VoxelType::U16 => "uint16",
            VoxelType::I16 => "int16",
            VoxelType::F32 => "float32",
        }
    }

    /// Parses the names used in Open SciVis file names and on the command line.
    pub fn parse(s: &str) -> Option<VoxelType> {
        match s.to_ascii_lowercase().as_str() {
            "uint8" | "u8" | "uchar" | "unsigned char" => Some(VoxelType::U8),
            "uint16" | "u16" | "ushort" | "unsigned short" => Some(VoxelType::U16),
            "int16" | "i16" | "short" => Some(VoxelType::I16),
            "float32" | "f32" | "float" => Some(VoxelType::F32),
            _ => None,
        }
    }
}

/// Voxel values, x fastest, then y, then z.
///
/// Each variant holds [`Samples`], which dereference to a slice: owned (`Vec<T>`, build
/// one with `VoxelData::U8(vec.into())` or by collecting an iterator) or borrowed from
/// shared bytes such as a memory-mapped file ([`Samples::from_shared`]).
#[derive(Debug, Clone, PartialEq)]
pub enum VoxelData {
    U8(Samples<u8>),
    U16(Samples<u16>),
    I16(Samples<i16>),
    F32(Samples<f32>),
}

impl VoxelData {
    /// Whether the voxels are borrowed from shared bytes (e.g. a memory-mapped file).
    pub fn is_shared(&self) -> bool {
        self.shared_by().is_some()
    }

    /// What holds shared voxels (e.g. "memory-mapped file"); `None` when they are owned.
    pub fn shared_by(&self) -> Option<&str> {
        match self {
            VoxelData::U8(v) => v.shared_by(),
            VoxelData::U16(v) => v.shared_by(),
            VoxelData::I16(v) => v.shared_by(),
            VoxelData::F32(v) => v.shared_by(),
        }
    }

    pub fn len(&self) -> usize {
        match self {
            VoxelData::U8(v) => v.len(),
            VoxelData::U16(v) => v.len(),
            VoxelData::I16(v) => v.len(),
            VoxelData::F32(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn voxel_type(&self) -> VoxelType {
        match self {
            VoxelData::U8(_) => VoxelType::U8,
            VoxelData::U16(_) => VoxelType::U16,
            VoxelData::I16(_) => VoxelType::I16,
            VoxelData::F32(_) => VoxelType::F32,
        }
    }

    /// The value at a linear index, as f64.
    #[inline]
    pub fn get(&self, index: usize) -> f64 {
        match self {
            VoxelData::U8(v) => v[index] as f64,
            VoxelData::U16(v) => v[index] as f64,
            VoxelData::I16(v) => v[index] as f64,
            VoxelData::F32(v) => v[index] as f64,
        }
    }

    /// The value at a linear index, as f32 (exact for every integer type).
    #[inline]
    pub fn get_f32(&self, index: usize) -> f32 {
        match self {
            VoxelData::U8(v) => v[index] as f32,
            VoxelData::U16(v) => v[index] as f32,
            VoxelData::I16(v) => v[index] as f32,
            VoxelData::F32(v) => v[index],
        }
    }

    /// Minimum and maximum over all finite values; `None` when there is none.
    fn finite_range(&self) -> Option<(f64, f64)> {
        fn fold<T: Copy + Into<f64>>(v: &[T]) -> Option<(f64, f64)> {
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for &x in v {
                let x: f64 = x.into();
                if x.is_finite() {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            (lo <= hi).then_some((lo, hi))
        }
        match self {
            VoxelData::U8(v) => fold(v),
            VoxelData::U16(v) => fold(v),
            VoxelData::I16(v) => fold(v),
            VoxelData::F32(v) => fold(v),
        }
    }
}

/// Where each voxel is stored: voxel `(i, j, k)` at `x[i] + y[j] + z[k]` of the data
/// (row order: `i + nx·j + nx·ny·k`; brick order: [`crate::bricks`]). One addition per
/// axis serves both orders, so every reader of voxels is order-blind.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelAddress {
    dims: [usize; 3],
    offsets: [Vec<usize>; 3],
}

impl VoxelAddress {
    /// Row order, x fastest.
    pub fn row_order(dims: [usize; 3]) -> VoxelAddress {
        let step = [1, dims[0], dims[0] * dims[1]];
        VoxelAddress {
            dims,
            offsets: [0, 1, 2].map(|a| (0..dims[a]).map(|i| i * step[a]).collect()),
        }
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Index into the data of voxel `(i, j, k)`.
    #[inline(always)]
    pub fn at(&self, i: usize, j: usize, k: usize) -> usize {
        self.offsets[0][i] + self.offsets[1][j] + self.offsets[2][k]
    }

    /// The offsets along axis `a`, one per voxel.
    pub fn axis(&self, a: usize) -> &[usize] {
        &self.offsets[a]
    }

    /// Every voxel of `data` once, x fastest, then y, then z, whatever the order they
    /// are stored in (a bricked array's aprons are skipped).
    pub fn voxels<'a, T: Copy>(&'a self, data: &'a [T]) -> impl Iterator<Item = T> + 'a {
        let [_, ny, nz] = self.dims;
        (0..nz).flat_map(move |k| {
            (0..ny).flat_map(move |j| {
                let row = self.offsets[1][j] + self.offsets[2][k];
                self.offsets[0].iter().map(move |&o| data[row + o])
            })
        })
    }
}

/// A scalar volume with its geometry.
#[derive(Debug, Clone)]
pub struct Volume {
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    /// Columns are the world directions of the index axes i, j, k (unit vectors).
    direction: Mat3,
    data: VoxelData,
    range: (f64, f64),
    /// Where each voxel lies in `data`.
    address: VoxelAddress,
    /// The bricks when `data` is stored brick by brick; `None` in row order.
    bricks: Option<BrickGrid>,
}

impl Volume {
    /// Builds a volume with unit spacing, zero origin and identity orientation.
    pub fn new(dims: [usize; 3], data: VoxelData) -> Result<Volume, VolcastError> {
        if dims.contains(&0) {
            return Err(VolcastError::InvalidVolume(format!(
                "dimensions {}x{}x{} contain a zero",
                dims[0], dims[1], dims[2]
            )));
        }
        let count = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| VolcastError::InvalidVolume("dimensions overflow".into()))?;
        if count != data.len() {
            return Err(VolcastError::InvalidVolume(format!(
                "dimensions {}x{}x{} need {} voxels but {} were given",
                dims[0],
                dims[1],
                dims[2],
                count,
                data.len()
            )));
        }
        if count > (1usize << 36) {
            return Err(VolcastError::InvalidVolume(format!(
                "{count} voxels exceed the supported 2^36"
            )));
        }
        let range = data.finite_range().unwrap_or((0.0, 0.0));
        Ok(Volume {
            dims,
            spacing: [1.0; 3],
            origin: [0.0; 3],
            direction: Mat3::identity(),
            data,
            range,
            address: VoxelAddress::row_order(dims),
            bricks: None,
        })
    }

    /// The same volume stored in bricks of `size` cells a side (4 to 256; see
    /// [`crate::bricks`], [`crate::bricks::DEFAULT_BRICK`]), its row-order array
    /// released: the aprons add `((size + 1) / size)³ − 1` of memory (4.7 % for 64)
    /// instead of a second copy. The array asks for huge pages. Values, geometry and
    /// every engine's images are unchanged.
    pub fn into_bricked(self, size: usize) -> Result<Volume, VolcastError> {
        if self.bricks.map(|b| b.size) == Some(size) {
            return Ok(self);
        }
        let v = match self.bricks {
            Some(_) => self.to_linear().into_owned(),
            None => self,
        };
        let dims = v.dims;
        let grid = BrickGrid::new(dims, size).ok_or_else(|| {
            VolcastError::InvalidOption(format!(
                "bricks of {size} cells: the side must be between 4 and 256 (and the bricked \
                 array at most 2^37 voxels)"
            ))
        })?;
        let data = match &v.data {
            VoxelData::U8(d) => VoxelData::U8(grid.copy(d, dims, true).into()),
            VoxelData::U16(d) => VoxelData::U16(grid.copy(d, dims, true).into()),
            VoxelData::I16(d) => VoxelData::I16(grid.copy(d, dims, true).into()),
            VoxelData::F32(d) => VoxelData::F32(grid.copy(d, dims, true).into()),
        };
        Ok(Volume {
            data,
            address: VoxelAddress {
                dims,
                offsets: grid.voxel_tables(dims),
            },
            bricks: Some(grid),
            ..v
        })
    }

    /// This volume in row order: itself when it is, else a row-order copy.
    pub fn to_linear(&self) -> Cow<'_, Volume> {
        fn gather<T: Copy>(d: &[T], a: &VoxelAddress) -> Vec<T> {
            let mut out = Vec::with_capacity(a.dims.iter().product());
            out.extend(a.voxels(d));
            out
        }
        if self.bricks.is_none() {
            return Cow::Borrowed(self);
        }
        let a = &self.address;
        let data = match &self.data {
            VoxelData::U8(d) => VoxelData::U8(gather(d, a).into()),
            VoxelData::U16(d) => VoxelData::U16(gather(d, a).into()),
            VoxelData::I16(d) => VoxelData::I16(gather(d, a).into()),
            VoxelData::F32(d) => VoxelData::F32(gather(d, a).into()),
        };
        Cow::Owned(Volume {
            dims: self.dims,
            spacing: self.spacing,
            origin: self.origin,
            direction: self.direction,
            data,
            range: self.range,
            address: VoxelAddress::row_order(self.dims),
            bricks: None,
        })
    }

    /// The bricks, when the voxels are stored brick by brick ([`Volume::into_bricked`]).
    pub fn bricks(&self) -> Option<BrickGrid> {
        self.bricks
    }

    /// Where each voxel lies in [`Volume::data`].
    pub fn address(&self) -> &VoxelAddress {
        &self.address
    }

    /// Sets the spacing between voxel centres (world units, usually mm).
    pub fn with_spacing(mut self, spacing: [f64; 3]) -> Result<Volume, VolcastError> {
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(VolcastError::InvalidVolume(format!(
                "spacing {:?} must be finite and positive",
                spacing
            )));
        }
        self.spacing = spacing;
        Ok(self)
    }

    /// Sets the world position of voxel (0, 0, 0).
    pub fn with_origin(mut self, origin: [f64; 3]) -> Result<Volume, VolcastError> {
        if origin.iter().any(|s| !s.is_finite()) {
            return Err(VolcastError::InvalidVolume(format!(
                "origin {:?} must be finite",
                origin
            )));
        }
        self.origin = origin;
        Ok(self)
    }

    /// Sets the orientation: column `c` is the world direction of index axis `c`.
    /// The columns are normalised; a singular matrix is refused.
    pub fn with_direction(mut self, columns: [[f64; 3]; 3]) -> Result<Volume, VolcastError> {
        let mut cols = [Vec3::ZERO; 3];
        for (c, col) in columns.iter().enumerate() {
            let v = Vec3::new(col[0], col[1], col[2]);
            let len = v.length();
            if !len.is_finite() || len < 1e-12 {
                return Err(VolcastError::InvalidVolume(format!(
                    "direction column {c} {:?} is degenerate",
                    col
                )));
            }
            cols[c] = v / len;
        }
        let m = Mat3::from_columns(cols[0], cols[1], cols[2]);
        if m.determinant().abs() < 1e-6 {
            return Err(VolcastError::InvalidVolume(
                "direction matrix is singular".into(),
            ));
        }
        self.direction = m;
        Ok(self)
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }
    pub fn direction(&self) -> Mat3 {
        self.direction
    }
    /// The stored voxels: x fastest, then y, then z, unless the volume is bricked
    /// ([`Volume::bricks`]); [`Volume::address`] finds voxel `(i, j, k)` in either.
    pub fn data(&self) -> &VoxelData {
        &self.data
    }
    pub fn voxel_type(&self) -> VoxelType {
        self.data.voxel_type()
    }
    /// Minimum and maximum of the finite voxel values.
    pub fn value_range(&self) -> (f64, f64) {
        self.range
    }
    pub fn voxel_count(&self) -> usize {
        self.dims.iter().product()
    }
    /// Bytes of the voxels themselves (the raw volume), whatever the order.
    pub fn size_bytes(&self) -> usize {
        self.voxel_count() * self.voxel_type().size_bytes()
    }
    /// Bytes of the stored array: [`Volume::size_bytes`], plus aprons and padding when
    /// bricked.
    pub fn stored_bytes(&self) -> usize {
        self.data.len() * self.voxel_type().size_bytes()
    }

    /// Index into [`Volume::data`] of voxel (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        self.address.at(i, j, k)
    }

    /// The value of voxel (i, j, k).
    #[inline]
    pub fn value(&self, i: usize, j: usize, k: usize) -> f64 {
        self.data.get(self.index(i, j, k))
    }

    /// The smallest spacing: the length of one "voxel" step along a ray.
    pub fn unit_step(&self) -> f64 {
        self.spacing[0].min(self.spacing[1]).min(self.spacing[2])
    }

    /// Lower and upper corners of the volume's box in model space (cell convention).
    pub fn model_bounds(&self) -> (Vec3, Vec3) {
        let s = Vec3::from(self.spacing);
        let hi = Vec3::new(
            self.dims[0] as f64 - 0.5,
            self.dims[1] as f64 - 0.5,
            self.dims[2] as f64 - 0.5,
        );
        (Vec3::splat(-0.5).mul(s), hi.mul(s))
    }

    /// Model space (index × spacing) to world space.
    pub fn model_to_world(&self, p: Vec3) -> Vec3 {
        self.direction * p + Vec3::from(self.origin)
    }

    /// World space to model space.
    pub fn world_to_model(&self, p: Vec3) -> Vec3 {
        self.direction.inverse() * (p - Vec3::from(self.origin))
    }

    /// World direction to model direction.
    pub fn world_dir_to_model(&self, d: Vec3) -> Vec3 {
        self.direction.inverse() * d
    }

    /// The centre of the volume's box in world space.
    pub fn world_center(&self) -> Vec3 {
        let (lo, hi) = self.model_bounds();
        self.model_to_world((lo + hi) * 0.5)
    }

    /// Radius of the sphere around the box (world units).
    pub fn bounding_radius(&self) -> f64 {
        let (lo, hi) = self.model_bounds();
        (hi - lo).length() * 0.5
    }
}

/// Test volumes shared by the geometry tests.
#[cfg(test)]
pub(crate) mod test_volumes {
    use super::Volume;

    /// `v` with anisotropic spacing, an offset origin and an oblique direction matrix:
    /// every step from pixel to model space does something.
    pub fn turned(v: Volume) -> Volume {
        v.with_spacing([0.7, 1.1, 1.3])
            .unwrap()
            .with_origin([3.0, -2.0, 1.0])
            .unwrap()
            .with_direction([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.2], [0.0, 0.1, 1.0]])
            .unwrap()
    }
}
