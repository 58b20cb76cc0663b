//! The min–max octree over the volume's leaves, and its classification under a
//! transfer function.
//!
//! A *leaf* is a cube of `leaf_size` trilinear cells. A sample belongs to the leaf holding
//! the lower corner of its cell ([`crate::refine::leaf_of`]), so the voxels a sample of
//! leaf `L` reads are `[L·s, (L+1)·s]` per axis (its cells plus a one-voxel apron on the
//! upper side), clamped to the volume. The leaf's min–max covers exactly those voxels, so
//! "the transfer function's opacity is zero over the leaf's value range" implies "every
//! sample of the leaf is transparent". The min–max is built once per volume and leaf
//! size; a new transfer function only re-classifies ([`Occupancy::classify`]): an O(1)
//! prefix-sum test per leaf, then an OR pyramid for the inner nodes (an inner node is
//! occupied iff one of its eight children is, which is exact and never looser than testing
//! the inner node's own value range).
//!
//! Geometry: the traversal grid has one *ghost* layer of cells on each side of the real
//! leaves. Grid cell `g` along an axis covers index coordinates `[(g−1)·s, g·s)` and stands
//! for real leaf `clamp(g−1, 0, m−1)`: samples in `[−0.5, 0)` clamp to cell 0 and samples
//! at or beyond the last cell clamp to cell `n−2`, exactly as [`crate::refine::cell_of`]
//! clamps. The grid is padded to a power of two so every inner node has eight children.

use crate::classify::ClassificationTable;
use crate::options::Emptiness;
use crate::scene::Mode;
use crate::volume::{Volume, VoxelAddress, VoxelData};
use crate::VolcastError;

/// Min–max of every leaf (with its apron): built once per volume and leaf size.
#[derive(Debug, Clone)]
pub struct MinMaxOctree {
    pub leaf_size: usize,
    pub dims: [usize; 3],
    /// Real leaves per axis: `max(1, ceil((n − 1) / s))`.
    pub leaves: [usize; 3],
    /// Side of the padded traversal grid (a power of two, at least `leaves + 2`).
    pub grid: usize,
    /// Levels above the leaves: the root is level `depth`, with one node.
    pub depth: u32,
    /// Per real leaf, x fastest: (min, max) of the voxels its samples read. A leaf with a
    /// non-finite voxel gets (−∞, +∞), so it is never skipped.
    pub minmax: LeafRanges,
}

/// The leaves' min–max in the fewest bits that hold them exactly: 8 for 8-bit volumes,
/// 16 for 16-bit ones, f32 otherwise (the 4³ block mask's ranges are 3.1 % of an 8-bit
/// volume instead of 12.5 %, which keeps the structures and the bricks' aprons together
/// within 15 % of the volume).
#[derive(Debug, Clone, PartialEq)]
pub enum LeafRanges {
    /// 8-bit volumes: the values themselves.
    Byte(Vec<[u8; 2]>),
    /// `value = key − offset` (offset 32768 for int16, 0 for unsigned types).
    Narrow {
        offset: f32,
        keys: Vec<[u16; 2]>,
    },
    Wide(Vec<(f32, f32)>),
}

impl LeafRanges {
    pub fn len(&self) -> usize {
        match self {
            LeafRanges::Byte(v) => v.len(),
            LeafRanges::Narrow { keys, .. } => keys.len(),
            LeafRanges::Wide(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// (min, max) of leaf `i`.
    #[inline]
    pub fn get(&self, i: usize) -> (f32, f32) {
        match self {
            LeafRanges::Byte(v) => {
                let [a, b] = v[i];
                (a as f32, b as f32)
            }
            LeafRanges::Narrow { offset, keys } => {
                let [a, b] = keys[i];
                (a as f32 - offset, b as f32 - offset)
            }
            LeafRanges::Wide(v) => v[i],
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = (f32, f32)> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        match self {
            LeafRanges::Byte(v) => v.len() * 2,
            LeafRanges::Narrow { keys, .. } => keys.len() * 4,
            LeafRanges::Wide(v) => v.len() * 8,
        }
    }
}

impl MinMaxOctree {
    /// Builds the min–max of every leaf. `leaf_size` must be a power of two ≥ 2.
    pub fn build(volume: &Volume, leaf_size: usize) -> Result<MinMaxOctree, VolcastError> {
        if !(2..=256).contains(&leaf_size) || !leaf_size.is_power_of_two() {
            return Err(VolcastError::InvalidOption(format!(
                "--leaf-size {leaf_size} must be a power of two from 2 to 256"
            )));
        }
        let dims = volume.dims();
        let s = leaf_size;
        let leaves = dims.map(|n| if n <= 1 { 1 } else { (n - 1).div_ceil(s) });
        let need = leaves.iter().max().copied().unwrap_or(1) + 2;
        let grid = need.next_power_of_two();
        let depth = grid.trailing_zeros();
        let count = leaves[0] * leaves[1] * leaves[2];
        let mut wide = vec![(f32::INFINITY, f32::NEG_INFINITY); count];
        let narrow = |wide: Vec<(f32, f32)>, offset: f32| LeafRanges::Narrow {
            offset,
            // Every real leaf holds at least one voxel, and 8/16-bit values are finite.
            keys: wide
                .iter()
                .map(|(lo, hi)| [(lo + offset) as u16, (hi + offset) as u16])
                .collect(),
        };
        let minmax = match volume.data() {
            VoxelData::U8(d) => {
                fill(d, volume.address(), s, leaves, &mut wide);
                // Every real leaf holds at least one voxel: its range is within 0–255.
                LeafRanges::Byte(wide.iter().map(|&(lo, hi)| [lo as u8, hi as u8]).collect())
            }
            VoxelData::U16(d) => {
                fill(d, volume.address(), s, leaves, &mut wide);
                narrow(wide, 0.0)
            }
            VoxelData::I16(d) => {
                fill(d, volume.address(), s, leaves, &mut wide);
                narrow(wide, 32768.0)
            }
            VoxelData::F32(d) => {
                fill(d, volume.address(), s, leaves, &mut wide);
                LeafRanges::Wide(wide)
            }
        };
        Ok(MinMaxOctree {
            leaf_size,
            dims,
            leaves,
            grid,
            depth,
            minmax,
        })
    }

    #[inline]
    pub fn leaf_index(&self, leaf: [u32; 3]) -> usize {
        leaf[0] as usize + self.leaves[0] * (leaf[1] as usize + self.leaves[1] * leaf[2] as usize)
    }

    /// The real leaf a traversal-grid cell stands for (ghost cells clamp inwards).
    #[inline]
    pub fn real_leaf(&self, g: [u32; 3]) -> [u32; 3] {
        let c = |g: u32, m: usize| (g.max(1) - 1).min(m as u32 - 1);
        [
            c(g[0], self.leaves[0]),
            c(g[1], self.leaves[1]),
            c(g[2], self.leaves[2]),
        ]
    }

    /// Whether traversal-grid cell `g` lies on the grid of real or ghost cells.
    #[inline]
    pub fn in_grid(&self, g: [u32; 3]) -> bool {
        (0..3).all(|a| (g[a] as usize) < self.leaves[a] + 2)
    }
}

trait MinMaxValue: Copy {
    fn f32(self) -> f32;
}
impl MinMaxValue for u8 {
    fn f32(self) -> f32 {
        self as f32
    }
}
impl MinMaxValue for u16 {
    fn f32(self) -> f32 {
        self as f32
    }
}
impl MinMaxValue for i16 {
    fn f32(self) -> f32 {
        self as f32
    }
}
impl MinMaxValue for f32 {
    fn f32(self) -> f32 {
        self
    }
}

fn fill<T: MinMaxValue>(
    data: &[T],
    address: &VoxelAddress,
    s: usize,
    leaves: [usize; 3],
    out: &mut [(f32, f32)],
) {
    let dims = address.dims();
    let (ax, ay, az) = (address.axis(0), address.axis(1), address.axis(2));
    // Voxels leaf L reads along an axis: [L·s, min((L+1)·s, n−1)].
    let span = |l: usize, n: usize| (l * s, ((l + 1) * s).min(n - 1));
    // First pass: min–max of each (leaf x, row y, slice z) run along x, then fold.
    for lz in 0..leaves[2] {
        let (z0, z1) = span(lz, dims[2]);
        for ly in 0..leaves[1] {
            let (y0, y1) = span(ly, dims[1]);
            for lx in 0..leaves[0] {
                let (x0, x1) = span(lx, dims[0]);
                let mut lo = f32::INFINITY;
                let mut hi = f32::NEG_INFINITY;
                let mut bad = false;
                for &oz in &az[z0..=z1] {
                    for &oy in &ay[y0..=y1] {
                        let row = oy + oz;
                        for &o in &ax[x0..=x1] {
                            let v = data[row + o].f32();
                            if v.is_finite() {
                                lo = lo.min(v);
                                hi = hi.max(v);
                            } else {
                                bad = true;
                            }
                        }
                    }
                }
                if bad {
                    (lo, hi) = (f32::NEG_INFINITY, f32::INFINITY);
                }
                out[lx + leaves[0] * (ly + leaves[1] * lz)] = (lo, hi);
            }
        }
    }
}

/// Whether a region whose voxels span `[lo, hi]` may hold a sample that matters, under
/// one classification and mode: the test behind every occupancy (octree leaves, blocks).
pub struct RangeTest {
    kind: RangeKind,
}

enum RangeKind {
    RawBelow(f64),
    /// DVR: non-zero (step-corrected) opacity somewhere in the range.
    Opaque(OpacityPrefix),
    /// MIP: a value with non-zero opacity at or below the maximum.
    Mip(OpacityPrefix),
    /// MinIP mirrors MIP: one at or above the minimum.
    MinIp(OpacityPrefix),
    /// Every sample enters the mean: nothing is empty.
    Everything,
    /// The first sample at or above the value lies in a region whose maximum reaches it
    /// (a trilinear value never exceeds its cell's corners).
    Reaches(f64),
}

impl RangeTest {
    pub fn new(table: &ClassificationTable, mode: Mode, emptiness: Emptiness) -> RangeTest {
        let base = || {
            let b = &table.base;
            OpacityPrefix::new(b.entries.iter().map(|e| e[3]), b.lo, b.hi)
        };
        let kind = match (emptiness, mode) {
            (Emptiness::RawBelow(t), _) => RangeKind::RawBelow(t as f64),
            (Emptiness::Opacity, Mode::Dvr) => RangeKind::Opaque(OpacityPrefix::new(
                table.entries.iter().map(|e| e[3]),
                table.lo,
                table.hi,
            )),
            (Emptiness::Opacity, Mode::Mip) => RangeKind::Mip(base()),
            (Emptiness::Opacity, Mode::MinIp) => RangeKind::MinIp(base()),
            (Emptiness::Opacity, Mode::Average) => RangeKind::Everything,
            (Emptiness::Opacity, Mode::Isosurface { value }) => RangeKind::Reaches(value),
        };
        RangeTest { kind }
    }

    #[inline]
    pub fn keeps(&self, lo: f64, hi: f64) -> bool {
        match &self.kind {
            RangeKind::RawBelow(t) => hi >= *t,
            RangeKind::Opaque(p) => p.any_opaque(lo, hi),
            RangeKind::Mip(p) => lo <= hi && p.any_opaque(f64::NEG_INFINITY, hi),
            RangeKind::MinIp(p) => lo <= hi && p.any_opaque(lo, f64::INFINITY),
            RangeKind::Everything => true,
            RangeKind::Reaches(v) => lo <= hi && hi >= *v,
        }
    }
}

/// Prefix counts of non-zero opacity entries of a table: the O(1) range test.
#[derive(Debug, Clone)]
pub struct OpacityPrefix {
    lo: f64,
    scale: f64,
    last: usize,
    /// `count[i]` = entries with non-zero opacity among `0..i`.
    count: Vec<u32>,
}

impl OpacityPrefix {
    /// Over the opacities `alpha` of a table spanning values `[lo, hi]`.
    pub fn new(alpha: impl Iterator<Item = f64>, lo: f64, hi: f64) -> OpacityPrefix {
        let mut count = vec![0u32];
        for a in alpha {
            let c = *count.last().expect("non-empty");
            count.push(c + u32::from(a > 0.0 || a.is_nan()));
        }
        let last = count.len() - 2;
        OpacityPrefix {
            lo,
            scale: last as f64 / (hi - lo),
            last,
            count,
        }
    }

    #[inline]
    fn position(&self, v: f64) -> f64 {
        ((v - self.lo) * self.scale).clamp(0.0, self.last as f64)
    }

    /// Whether some value in `[vmin, vmax]` can classify to a non-zero opacity: table
    /// lookups interpolate between the floor and ceiling entries of the value's position.
    #[inline]
    pub fn any_opaque(&self, vmin: f64, vmax: f64) -> bool {
        if vmin > vmax {
            return false; // no voxel
        }
        let a = self.position(vmin).floor() as usize;
        let b = (self.position(vmax).ceil() as usize).min(self.last);
        self.count[b + 1] > self.count[a]
    }

    /// Whether any entry at all has non-zero opacity.
    pub fn any(&self) -> bool {
        self.count[self.last + 1] > 0
    }
}

/// Which leaves (and inner nodes) are occupied under one classification.
#[derive(Debug, Clone)]
pub struct Occupancy {
    pub leaf_size: usize,
    pub leaves: [usize; 3],
    pub grid: usize,
    pub depth: u32,
    /// Per real leaf: may hold a sample with non-zero opacity (or that changes the MIP).
    pub leaf: Vec<bool>,
    /// `levels[l]` for l in 1..=depth: padded grid of side `grid >> l`, x fastest.
    /// Level 0 is read through [`Occupancy::cell`] (ghost cells clamp to real leaves).
    levels: Vec<Vec<bool>>,
    /// Occupied real leaves.
    pub occupied_leaves: usize,
}

impl Occupancy {
    /// Classifies the octree's leaves under `table` (DVR: zero step-corrected opacity over
    /// the leaf's range; MIP: the leaf's max is below the smallest value with non-zero
    /// opacity, so it cannot change the classified maximum) or a raw threshold.
    pub fn classify(
        tree: &MinMaxOctree,
        table: &ClassificationTable,
        mode: Mode,
        emptiness: Emptiness,
    ) -> Occupancy {
        let test = RangeTest::new(table, mode, emptiness);
        let leaf = tree
            .minmax
            .iter()
            .map(|(lo, hi)| test.keeps(lo as f64, hi as f64))
            .collect();
        Occupancy::from_leaves(tree, leaf)
    }

    /// Builds the OR pyramid over given per-leaf occupancy.
    pub fn from_leaves(tree: &MinMaxOctree, leaf: Vec<bool>) -> Occupancy {
        let occupied_leaves = leaf.iter().filter(|&&b| b).count();
        let mut occ = Occupancy {
            leaf_size: tree.leaf_size,
            leaves: tree.leaves,
            grid: tree.grid,
            depth: tree.depth,
            leaf,
            levels: vec![Vec::new()],
            occupied_leaves,
        };
        for l in 1..=tree.depth {
            let side = tree.grid >> l;
            let mut v = vec![false; side * side * side];
            for z in 0..side {
                for y in 0..side {
                    for x in 0..side {
                        let mut any = false;
                        for c in 0..8u32 {
                            let child = [
                                (2 * x) as u32 + (c & 1),
                                (2 * y) as u32 + ((c >> 1) & 1),
                                (2 * z) as u32 + ((c >> 2) & 1),
                            ];
                            if occ.node(l - 1, child) {
                                any = true;
                                break;
                            }
                        }
                        v[x + side * (y + side * z)] = any;
                    }
                }
            }
            occ.levels.push(v);
        }
        occ
    }

    /// Occupancy of traversal-grid cell `g` at level 0.
    #[inline]
    pub fn cell(&self, g: [u32; 3]) -> bool {
        let m = self.leaves;
        if (0..3).any(|a| g[a] as usize >= m[a] + 2) {
            return false;
        }
        let r = |g: u32, m: usize| (g.max(1) - 1).min(m as u32 - 1) as usize;
        self.leaf[r(g[0], m[0]) + m[0] * (r(g[1], m[1]) + m[1] * r(g[2], m[2]))]
    }

    /// Occupancy of node `c` at `level` (0 = the grid cells).
    #[inline]
    pub fn node(&self, level: u32, c: [u32; 3]) -> bool {
        if level == 0 {
            return self.cell(c);
        }
        let side = self.grid >> level;
        self.levels[level as usize][c[0] as usize + side * (c[1] as usize + side * c[2] as usize)]
    }

    /// Occupancy of real leaf `leaf`.
    #[inline]
    pub fn leaf_occupied(&self, leaf: [u32; 3]) -> bool {
        self.leaf[leaf[0] as usize
            + self.leaves[0] * (leaf[1] as usize + self.leaves[1] * leaf[2] as usize)]
    }

    /// Real leaf of traversal-grid cell `g`.
    #[inline]
    pub fn real_leaf(&self, g: [u32; 3]) -> [u32; 3] {
        let c = |g: u32, m: usize| (g.max(1) - 1).min(m as u32 - 1);
        [
            c(g[0], self.leaves[0]),
            c(g[1], self.leaves[1]),
            c(g[2], self.leaves[2]),
        ]
    }

    /// Whether nothing at all is occupied.
    pub fn is_empty(&self) -> bool {
        self.occupied_leaves == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::{Domain, TransferFunction};

    #[test]
    fn narrow_ranges_are_exact_at_the_type_limits() {
        // 8- and 16-bit extremes survive their keys; float volumes keep f32 pairs.
        let dims = [5, 1, 1];
        let cases = [
            (
                VoxelData::I16(vec![-32768, -5, 0, 7, 32767].into()),
                (-32768.0, 0.0),
                (0.0, 32767.0),
                4,
            ),
            (
                VoxelData::U16(vec![0, 9, 65535, 3, 1].into()),
                (0.0, 65535.0),
                (1.0, 65535.0),
                4,
            ),
            (
                VoxelData::U8(vec![0, 9, 255, 3, 1].into()),
                (0.0, 255.0),
                (1.0, 255.0),
                2,
            ),
            (
                VoxelData::F32(vec![-0.25, 1e30, 2.0, 3.0, 4.5].into()),
                (-0.25, 2.0),
                (2.0, 4.5),
                8,
            ),
        ];
        for (data, first, second, per_leaf) in cases {
            let byte = matches!(data, VoxelData::U8(_));
            let v = Volume::new(dims, data).unwrap();
            let t = MinMaxOctree::build(&v, 2).unwrap();
            assert_eq!(t.minmax.len(), 2);
            assert_eq!(matches!(t.minmax, LeafRanges::Byte(_)), byte);
            assert_eq!(t.minmax.get(0).0, first.0);
            assert_eq!(t.minmax.get(1), second);
            assert_eq!(t.minmax.bytes(), 2 * per_leaf);
        }
    }

    fn ramp_volume() -> Volume {
        // 17 voxels along x: value = x; 2 along y and z.
        let dims = [17, 2, 2];
        let mut d = Vec::new();
        for _ in 0..4 {
            for x in 0..17u8 {
                d.push(x * 10);
            }
        }
        Volume::new(dims, VoxelData::U8(d.into())).unwrap()
    }

    #[test]
    fn leaves_cover_their_apron() {
        let v = ramp_volume();
        let t = MinMaxOctree::build(&v, 8).unwrap();
        assert_eq!(t.leaves, [2, 1, 1]);
        // Leaf 0 reads voxels 0..=8, leaf 1 reads 8..=16.
        assert_eq!(t.minmax.get(0), (0.0, 80.0));
        assert_eq!(t.minmax.get(1), (80.0, 160.0));
        assert!(t.grid >= 4 && t.grid.is_power_of_two());
    }

    #[test]
    fn prefix_test_matches_a_scan() {
        let tf = TransferFunction::new(
            "t",
            Domain::Absolute,
            vec![
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [100.0, 0.0, 0.0, 0.0, 0.0],
                [110.0, 1.0, 1.0, 1.0, 0.5],
                [120.0, 0.0, 0.0, 0.0, 0.0],
            ],
        )
        .unwrap();
        let table = ClassificationTable::new(&tf, (0.0, 255.0), 1.0);
        let p = OpacityPrefix::new(table.entries.iter().map(|e| e[3]), table.lo, table.hi);
        assert!(!p.any_opaque(0.0, 99.9));
        assert!(p.any_opaque(0.0, 100.1));
        assert!(p.any_opaque(105.0, 106.0));
        assert!(!p.any_opaque(120.1, 255.0));
        // Against a brute-force scan of classify over fine steps.
        for (a, b) in [(0.0, 100.0), (99.0, 101.0), (119.0, 121.0), (121.0, 200.0)] {
            let mut any = false;
            let mut v = a;
            while v <= b {
                any |= table.classify(v)[3] > 0.0;
                v += 0.01;
            }
            assert!(!any || p.any_opaque(a, b), "{a}..{b}");
        }
    }

    #[test]
    fn reclassifies_without_rebuilding() {
        let v = ramp_volume();
        let t = MinMaxOctree::build(&v, 8).unwrap();
        let tf_low = TransferFunction::new(
            "low",
            Domain::Absolute,
            vec![[0.0, 1.0, 1.0, 1.0, 1.0], [50.0, 1.0, 1.0, 1.0, 0.0]],
        )
        .unwrap();
        let table = ClassificationTable::new(&tf_low, v.value_range(), 1.0);
        let o = Occupancy::classify(&t, &table, Mode::Dvr, Emptiness::Opacity);
        assert_eq!(o.leaf, vec![true, false]);
        let o = Occupancy::classify(&t, &table, Mode::Dvr, Emptiness::RawBelow(100));
        assert_eq!(o.leaf, vec![false, true]);
        // Ghost cells stand for the clamped real leaf; the root is occupied.
        assert!(o.cell([3, 1, 1]) && !o.cell([1, 1, 1]) && o.cell([2, 0, 2]));
        assert!(o.node(o.depth, [0, 0, 0]));
    }
}
