//! The frustum approximation's candidate leaves, found once per frame.
//!
//! Every occupied leaf (narrowed to its kept sub-blocks when the producer has leaf boxes)
//! is projected onto the image, and its footprint — the pixel centres whose rays may meet
//! its box — is filed under each tile it overlaps. A subtile's candidates are then the
//! tile's leaves whose footprint overlaps the subtile's pixels. For a box in front of the
//! eye this is the same test as the subtile frustum's four side planes (the box meets
//! each plane's inner half-space exactly when its projection reaches past the plane's
//! image line, and the projection of a box spans the range of its corners'), so the
//! candidates are the same leaves — less those that fall between two pixel centres, which
//! no ray samples — found without an octree walk per tile and four plane tests per leaf
//! and subtile. Leaves that reach the eye's plane (a camera inside the
//! volume) have no bounded projection: every subtile tests them against its frustum.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

use crate::camera::Camera;
use crate::math::{ceil_fast, floor_fast, Vec3};
use crate::producer::{apex_depth, cube_offsets, half_extent, project, Geometry};
use crate::tiles::Tile;

/// Pixel centres within this distance of a footprint count as inside it (the frustum
/// scheme's margin: rounding cannot put a pixel ray outside its leaf's footprint).
pub const MARGIN_PX: f64 = 0.01;

/// One occupied leaf's place on the image and along the rays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Traversal-grid cell (for the refining hash); of a merged group, the first of the
    /// cells the box stands for.
    pub cell: [u32; 3],
    /// The box is a group of `2^merged` leaves a side
    /// ([`Geometry::index_boxes_of_slab`]); 0: one grid cell.
    pub merged: u8,
    /// Pixel columns and rows (inclusive) whose centre rays may meet the box.
    pub px: [u32; 2],
    pub py: [u32; 2],
    /// Depth interval of the box: distance from the eye (perspective) or position along
    /// the common direction (orthographic; subtract [`Bins::offset`] for `t`).
    pub depth: (f64, f64),
}

impl Footprint {
    /// The traversal-grid cells the box stands for.
    pub fn cells(&self) -> impl Iterator<Item = [u32; 3]> + '_ {
        let c = self.cell;
        cube_offsets(1 << self.merged).map(move |o| [c[0] + o[0], c[1] + o[1], c[2] + o[2]])
    }

    /// Whether the footprint overlaps the pixel rectangle `[x0, x1) × [y0, y1)`.
    #[inline]
    pub fn overlaps(&self, r: [u32; 4]) -> bool {
        self.px[0] < r[2] && self.px[1] >= r[0] && self.py[0] < r[3] && self.py[1] >= r[1]
    }
}

/// A leaf reaching the eye's plane and its model-space box.
pub type Straddler = (Footprint, [Vec3; 2]);

/// The frame's footprints filed by tile.
pub struct Bins {
    /// The tiles in chunks of this many (consecutive in the tile order), each filed on
    /// its own so that several producers can file a frame at once.
    chunk_tiles: usize,
    chunks: Vec<OnceLock<Chunk>>,
    /// Leaves reaching the eye's plane, with their model-space boxes: candidates of
    /// every tile, tested against each subtile's frustum.
    pub straddling: Vec<Straddler>,
    /// Orthographic: the rays' common direction (a depth minus `origin · dir` is `t`).
    pub ortho_dir: Option<Vec3>,
    /// Boxes projected (each filed under every tile it overlaps).
    pub footprints: usize,
}

/// The footprints of a run of tiles.
struct Chunk {
    /// The chunk's `j`-th tile's footprints are `items[start[j]..start[j + 1]]`: copies,
    /// so that a tile reads its own contiguously.
    start: Vec<u32>,
    items: Vec<Footprint>,
}

/// Tiles per chunk: small enough that producers share the filing evenly, large enough
/// that each chunk's pass over the frame's footprints stays a small part of its work.
const CHUNK_TILES: usize = 64;

/// One slab of leaves' footprints.
struct Slab {
    z: usize,
    seen: Vec<Footprint>,
    straddling: Vec<Straddler>,
}

/// Builds a frame's [`Bins`] with the help of every producer that asks for them before
/// they are ready: each projects slabs of leaves (taken from a shared counter) until none
/// are left, then files chunks of tiles (from a second counter) until none are left.
/// Splitting this way costs nothing when one thread asks (a thread pool, woken per frame,
/// measured no faster than one thread here).
#[derive(Default)]
pub struct BinsBuilder {
    next: AtomicUsize,
    done: AtomicUsize,
    slabs: Mutex<Vec<Slab>>,
    /// What filing needs, set by the first producer to see every slab projected.
    filing: OnceLock<Filing>,
    next_chunk: AtomicUsize,
    chunks_done: AtomicUsize,
    bins: OnceLock<Bins>,
}

/// The projected footprints in slab order and where each tile of the grid sits in the
/// tile order.
struct Filing {
    leaves: Vec<Footprint>,
    /// Tile (tx, ty) of the grid → its index in the tile order.
    index: Vec<u32>,
    nx: usize,
    /// Per chunk: the grid rectangle `[tx0, ty0, tx1, ty1]` (inclusive) of its tiles.
    rects: Vec<[u32; 4]>,
    side: u32,
    tiles: usize,
}

impl BinsBuilder {
    /// The bins, if a producer has built them this frame.
    pub fn built(&self) -> Option<&Bins> {
        self.bins.get()
    }

    /// The bins of `g` over `tiles` (square tiles of side `side`, edge tiles cut by the
    /// image), built on first use.
    pub fn get(&self, g: &Geometry, tiles: &[Tile], side: u32) -> &Bins {
        if let Some(b) = self.bins.get() {
            if self.chunks_done.load(Ordering::Acquire) == b.chunks.len() {
                return b;
            }
        }
        let n = view_slabs(g);
        let view = View::new(g);
        loop {
            let z = self.next.fetch_add(1, Ordering::Relaxed);
            if z >= n {
                break;
            }
            // Counted as done even if projecting panics, so that no producer waits for
            // it forever (the panic then ends the frame when the threads are joined).
            let _done = Done(&self.done);
            let slab = view.slab(g, z);
            self.slabs.lock().expect("no panic while held").push(slab);
        }
        // The slabs other producers took are being projected: wait for them.
        while self.done.load(Ordering::Acquire) < n {
            std::thread::yield_now();
        }
        let bins = self.bins.get_or_init(|| {
            let mut slabs = std::mem::take(&mut *self.slabs.lock().expect("no panic while held"));
            // The same bins whoever projected what.
            slabs.sort_unstable_by_key(|s| s.z);
            let chunks = tiles.len().div_ceil(CHUNK_TILES);
            let leaves = slabs.iter().flat_map(|s| s.seen.iter().copied()).collect();
            let straddling: Vec<Straddler> = slabs.into_iter().flat_map(|s| s.straddling).collect();
            let filing = Filing::new(leaves, &view, tiles, side);
            let footprints = filing.leaves.len() + straddling.len();
            // Set before the bins, so every producer that sees the bins sees it too.
            assert!(self.filing.set(filing).is_ok(), "set once");
            Bins {
                chunk_tiles: CHUNK_TILES,
                chunks: (0..chunks).map(|_| OnceLock::new()).collect(),
                straddling,
                ortho_dir: view.ortho_dir,
                footprints,
            }
        });
        let filing = self.filing.get().expect("set with the bins");
        loop {
            let c = self.next_chunk.fetch_add(1, Ordering::Relaxed);
            if c >= bins.chunks.len() {
                break;
            }
            let _done = Done(&self.chunks_done);
            let chunk = filing.chunk(c, bins.chunk_tiles);
            assert!(
                bins.chunks[c].set(chunk).is_ok(),
                "each chunk is taken once"
            );
        }
        // Chunks other producers took are being filed: wait for them.
        while self.chunks_done.load(Ordering::Acquire) < bins.chunks.len() {
            std::thread::yield_now();
        }
        bins
    }
}

impl Filing {
    fn new(leaves: Vec<Footprint>, view: &View, tiles: &[Tile], side: u32) -> Filing {
        let nx = view.w.div_ceil(side) as usize;
        let ny = view.h.div_ceil(side) as usize;
        let mut index = vec![u32::MAX; nx * ny];
        for (i, t) in tiles.iter().enumerate() {
            index[(t.x0 / side) as usize + nx * (t.y0 / side) as usize] = i as u32;
        }
        let rects = tiles
            .chunks(CHUNK_TILES)
            .map(|run| {
                run.iter().fold([u32::MAX, u32::MAX, 0, 0], |r, t| {
                    let (tx, ty) = (t.x0 / side, t.y0 / side);
                    [r[0].min(tx), r[1].min(ty), r[2].max(tx), r[3].max(ty)]
                })
            })
            .collect();
        Filing {
            leaves,
            index,
            nx,
            rects,
            side,
            tiles: tiles.len(),
        }
    }

    /// Files the footprints of chunk `c` (tiles `c·per..(c + 1)·per` of the order).
    fn chunk(&self, c: usize, per: usize) -> Chunk {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU reported AVX2.
            return unsafe { self.chunk_avx2(c, per) };
        }
        self.chunk_portable(c, per)
    }

    /// [`Filing::chunk`] built for AVX2 (the same operations: no FMA).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn chunk_avx2(&self, c: usize, per: usize) -> Chunk {
        self.chunk_portable(c, per)
    }

    #[inline(always)]
    fn chunk_portable(&self, c: usize, per: usize) -> Chunk {
        let first = c * per;
        let count = per.min(self.tiles - first);
        let r = self.rects[c];
        let side = self.side;
        // Tiles are mostly a power of two a side: a shift instead of a division per
        // footprint and chunk (divisions were a few percent of the producer).
        let shift = side.is_power_of_two().then(|| side.trailing_zeros());
        let tile_of = |p: u32| shift.map_or(p / side, |k| p >> k);
        // The chunk's tiles' pixels, to pass over the footprints outside them cheaply.
        let (x0, y0) = (r[0] * side, r[1] * side);
        let (x1, y1) = (r[2] * side + side - 1, r[3] * side + side - 1);
        // Calls `visit(j)` for each tile `first + j` of the chunk that `f` overlaps.
        let each = |f: &Footprint, visit: &mut dyn FnMut(usize)| {
            if f.px[0] > x1 || f.px[1] < x0 || f.py[0] > y1 || f.py[1] < y0 {
                return;
            }
            let tx = [tile_of(f.px[0]).max(r[0]), tile_of(f.px[1]).min(r[2])];
            let ty = [tile_of(f.py[0]).max(r[1]), tile_of(f.py[1]).min(r[3])];
            for y in ty[0]..=ty[1] {
                for x in tx[0]..=tx[1] {
                    let j = (self.index[x as usize + self.nx * y as usize] as usize)
                        .wrapping_sub(first);
                    if j < count {
                        visit(j);
                    }
                }
            }
        };
        let mut start = vec![0u32; count + 1];
        for f in &self.leaves {
            each(f, &mut |j| start[j + 1] += 1);
        }
        for j in 0..count {
            start[j + 1] += start[j];
        }
        let mut fill = start.clone();
        // Every slot is overwritten below.
        let mut items = vec![EMPTY; start[count] as usize];
        for f in &self.leaves {
            each(f, &mut |j| {
                items[fill[j] as usize] = *f;
                fill[j] += 1;
            });
        }
        // Each tile's list by depth, once: its subtiles' candidates are filtered from it in
        // order, so they need no sort of their own (four sorts of about half the list each
        // before).
        for j in 0..count {
            items[start[j] as usize..start[j + 1] as usize]
                .sort_unstable_by(|a, b| a.depth.0.total_cmp(&b.depth.0));
        }
        Chunk { start, items }
    }
}

/// Counts a slab as done when dropped.
struct Done<'a>(&'a AtomicUsize);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, Ordering::Release);
    }
}

/// What projecting needs of one frame.
struct View {
    proj: Projector,
    apex: Option<Vec3>,
    ortho_dir: Option<Vec3>,
    w: u32,
    h: u32,
}

impl View {
    fn new(g: &Geometry) -> View {
        View {
            proj: Projector::new(g, g.camera),
            apex: (!g.orthographic).then(|| g.ray_at(0.5, 0.5).origin),
            ortho_dir: g.orthographic.then(|| g.ray_at(0.5, 0.5).dir),
            w: g.camera.width(),
            h: g.camera.height(),
        }
    }

    /// The footprints of the occupied leaves in slab `z` (a slab of leaf groups when
    /// leaves are merged).
    fn slab(&self, g: &Geometry, z: usize) -> Slab {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU reported AVX2.
            return unsafe { self.slab_avx2(g, z) };
        }
        self.slab_portable(g, z)
    }

    /// [`View::slab`] built for AVX2 (the same operations, no FMA: the same footprints;
    /// 1.005–1.022 faster frames on Zen 3, session 15).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn slab_avx2(&self, g: &Geometry, z: usize) -> Slab {
        self.slab_portable(g, z)
    }

    #[inline(always)]
    fn slab_portable(&self, g: &Geometry, z: usize) -> Slab {
        let mut slab = Slab {
            z,
            seen: Vec::new(),
            straddling: Vec::new(),
        };
        let s = g.spacing;
        match g.boxes {
            Some(b) => {
                debug_assert!(b.fits(g), "boxes of another occupancy or merging");
                for x in &b.slabs[z] {
                    let [lo, hi] = [x.lo, x.hi].map(|c| Vec3::from(c.map(f64::from)).mul(s));
                    self.project_box(&mut slab, x.cell, x.merged, lo, hi);
                }
            }
            None => g.index_boxes_of_slab(z, &mut |c, l, lo, hi| {
                self.project_box(&mut slab, c, l, lo.mul(s), hi.mul(s))
            }),
        }
        slab
    }

    /// Adds the footprint of the model-space box `lo`–`hi` to `slab` (inlined into the
    /// AVX2 build of [`View::slab`], where a closure was not).
    #[inline(always)]
    fn project_box(&self, slab: &mut Slab, cell: [u32; 3], merged: u8, lo: Vec3, hi: Vec3) {
        let (w, h) = (self.w, self.h);
        let depth = match (self.apex, self.ortho_dir) {
            (Some(e), _) => apex_depth(e, lo, hi),
            (None, Some(d)) => project(lo, hi, Vec3::ZERO, d),
            (None, None) => unreachable!("a camera is perspective or orthographic"),
        };
        let f = Footprint {
            cell,
            merged,
            px: [0, w - 1],
            py: [0, h - 1],
            depth,
        };
        match self.proj.rect(lo, hi) {
            Seen::Behind => {}
            Seen::Straddles => slab.straddling.push((f, [lo, hi])),
            Seen::At(r) => {
                if let (Some(px), Some(py)) =
                    (pixel_range(r[0], r[2], w), pixel_range(r[1], r[3], h))
                {
                    slab.seen.push(Footprint { px, py, ..f });
                }
            }
        }
    }
}

/// The occupied boxes the bins project, slab by slab: the walk over the leaves (their
/// occupancy, leaf boxes and merged groups) is the same for every camera, so a
/// [`crate::Renderer`] keeps its result between frames (an extra walk measured 0.3–2.5 %
/// of a 256² frame, session 15).
pub struct SlabBoxes {
    slabs: Vec<Vec<SlabBox>>,
    merge: bool,
    tight: bool,
    leaves: [usize; 3],
}

/// One box: its grid cell (a merged group's first), its merge level and its index-space
/// corners, whole or half voxels (exact in f32 below 2^23 voxels a side).
struct SlabBox {
    cell: [u32; 3],
    merged: u8,
    lo: [f32; 3],
    hi: [f32; 3],
}

impl SlabBoxes {
    /// Walks the leaves of `g` (its occupancy, leaf boxes and merging; not its camera).
    pub fn build(g: &Geometry) -> SlabBoxes {
        let f = |v: Vec3| v.to_array().map(|c| c as f32);
        let slabs = (0..view_slabs(g))
            .map(|z| {
                let mut boxes = Vec::new();
                g.index_boxes_of_slab(z, &mut |cell, merged, lo, hi| {
                    boxes.push(SlabBox {
                        cell,
                        merged,
                        lo: f(lo),
                        hi: f(hi),
                    })
                });
                boxes.shrink_to_fit();
                boxes
            })
            .collect();
        SlabBoxes {
            slabs,
            merge: g.merge,
            tight: g.tight.is_some(),
            leaves: g.occ.leaves,
        }
    }

    /// Whether these are the boxes of `g`'s leaves as `g` groups them (the caller keys
    /// them by occupancy and leaf boxes).
    pub fn fits(&self, g: &Geometry) -> bool {
        self.merge == g.merge
            && self.tight == g.tight.is_some()
            && self.leaves == g.occ.leaves
            && self.slabs.len() == view_slabs(g)
    }

    /// Bytes held (for the memory accounting).
    pub fn bytes(&self) -> usize {
        self.slabs
            .iter()
            .map(|s| s.capacity() * std::mem::size_of::<SlabBox>())
            .sum::<usize>()
            + self.slabs.capacity() * std::mem::size_of::<Vec<SlabBox>>()
    }
}

/// How many slabs of footprints a frame has: leaf slabs, or slabs of leaf groups when
/// leaves are merged.
fn view_slabs(g: &Geometry) -> usize {
    let n = g.occ.leaves[2];
    if g.merge {
        n.div_ceil(crate::producer::MERGE_SIDE)
    } else {
        n
    }
}

impl Bins {
    /// Projects the occupied leaves of `g` and files them under `tiles` (one thread).
    pub fn build(g: &Geometry, tiles: &[Tile], side: u32) -> Bins {
        let b = BinsBuilder::default();
        b.get(g, tiles, side);
        b.bins.into_inner().expect("built")
    }

    /// The footprints filed under tile `i`.
    pub fn of_tile(&self, i: usize) -> &[Footprint] {
        let chunk = self.chunks[i / self.chunk_tiles].get().expect("filed");
        let j = i % self.chunk_tiles;
        &chunk.items[chunk.start[j] as usize..chunk.start[j + 1] as usize]
    }

    /// What to subtract from a footprint's depth to get `t` along `ray`'s direction.
    #[inline]
    pub fn offset(&self, origin: Vec3) -> f64 {
        self.ortho_dir.map_or(0.0, |d| origin.dot(d))
    }
}

const EMPTY: Footprint = Footprint {
    cell: [0; 3],
    merged: 0,
    px: [0; 2],
    py: [0; 2],
    depth: (0.0, 0.0),
};

/// The pixels (inclusive, clamped to `0..n`) whose centres `p + 0.5` lie within
/// [`MARGIN_PX`] of `[a, b]`; `None` when there are none.
#[inline]
fn pixel_range(a: f64, b: f64, n: u32) -> Option<[u32; 2]> {
    let lo = ceil_fast(a - MARGIN_PX - 0.5).max(0.0);
    let hi = floor_fast(b + MARGIN_PX - 0.5).min(n as f64 - 1.0);
    (lo <= hi).then_some([lo as u32, hi as u32])
}

/// Where a box lands on the image.
enum Seen {
    /// Wholly behind the eye's plane: no ray reaches it.
    Behind,
    /// Reaching the eye's plane: its projection is unbounded.
    Straddles,
    /// The bounding rectangle `[x0, y0, x1, y1]` of its projection, in continuous pixel
    /// coordinates (those of `RayGen::ray_at`).
    At([f64; 4]),
}

/// Model space to continuous pixel coordinates: the inverse of `RayGen::ray_at`.
struct Projector {
    /// The camera's right, up and forward axes as linear forms of a model-space point:
    /// `coef[i] · p + base[i]` is the point's coordinate along axis `i`, from the eye.
    coef: [Vec3; 3],
    base: [f64; 3],
    ortho: bool,
    /// Perspective: tan(fov/2); orthographic: half the view height.
    t: f64,
    aspect: f64,
    w: f64,
    h: f64,
}

impl Projector {
    fn new(g: &Geometry, cam: &Camera) -> Projector {
        // A model-space point p is the world point D·p + o.
        let dt = g.volume.direction().transpose();
        let rel = Vec3::from(g.volume.origin()) - cam.eye();
        let axes = [cam.right(), cam.up(), cam.forward()];
        let (t, ortho) = half_extent(cam.projection());
        let (w, h) = (cam.width() as f64, cam.height() as f64);
        Projector {
            coef: axes.map(|a| dt * a),
            base: axes.map(|a| rel.dot(a)),
            ortho,
            t,
            aspect: w / h,
            w,
            h,
        }
    }

    #[inline(always)]
    fn rect(&self, lo: Vec3, hi: Vec3) -> Seen {
        // The three forms at the eight corners (bit a of k: the high side on axis a).
        let mut v = [[0.0f64; 8]; 3];
        for (i, vi) in v.iter_mut().enumerate() {
            let c = self.coef[i];
            let at = self.base[i] + c.dot(lo);
            let d = [
                c.x * (hi.x - lo.x),
                c.y * (hi.y - lo.y),
                c.z * (hi.z - lo.z),
            ];
            for (k, x) in vi.iter_mut().enumerate() {
                *x = at
                    + if k & 1 != 0 { d[0] } else { 0.0 }
                    + if k & 2 != 0 { d[1] } else { 0.0 }
                    + if k & 4 != 0 { d[2] } else { 0.0 };
            }
        }
        if !self.ortho {
            // Depths below this are treated as on the eye's plane.
            let near = 1e-9 * (1.0 + self.base[2].abs() + (hi - lo).length());
            if v[2].iter().all(|&z| z <= 0.0) {
                return Seen::Behind;
            }
            if v[2].iter().any(|&z| z <= near) {
                return Seen::Straddles;
            }
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        // x = (sx + 1)·w/2 and y = (1 − sy)·h/2 of `RayGen::ray_at`, with sx and sy the
        // right and up coordinates over the view's half extent (times the depth).
        let (kx, ky) = (0.5 * self.w / (self.t * self.aspect), 0.5 * self.h / self.t);
        for ((&right, &up), &depth) in v[0].iter().zip(&v[1]).zip(&v[2]) {
            let s = if self.ortho { 1.0 } else { 1.0 / depth };
            let x = right * s * kx + 0.5 * self.w;
            let y = 0.5 * self.h - up * s * ky;
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        Seen::At([x0, y0, x1, y1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Orbit, Projection};
    use crate::octree::{MinMaxOctree, Occupancy};
    use crate::producer::Frustum;
    use crate::tiles::tiles_in_z_order;
    use crate::volume::{Volume, VoxelData};

    /// A volume with scattered occupied leaves, oblique and anisotropic.
    fn volume() -> (Volume, Occupancy) {
        volume_with_ball(0.0)
    }

    /// [`volume`] plus a solid ball of `radius` (a fraction of the side) off the centre:
    /// whole 2³ groups of occupied leaves inside it.
    fn volume_with_ball(radius: f64) -> (Volume, Occupancy) {
        let n = 40;
        let mut d = vec![0u8; n * n * n];
        let r = radius * n as f64;
        for (i, x) in d.iter_mut().enumerate() {
            let p = [i % n, (i / n) % n, i / (n * n)].map(|c| c as f64 - 0.45 * n as f64);
            if (i * 7919) % 211 == 0 || p.iter().map(|c| c * c).sum::<f64>() < r * r {
                *x = 200;
            }
        }
        let v = crate::volume::test_volumes::turned(
            Volume::new([n, n, n], VoxelData::U8(d.into())).unwrap(),
        );
        let tree = MinMaxOctree::build(&v, 4).unwrap();
        let leaf: Vec<bool> = tree.minmax.iter().map(|(_, hi)| hi > 0.0).collect();
        let occ = Occupancy::from_leaves(&tree, leaf);
        (v, occ)
    }

    fn cameras(v: &Volume) -> Vec<Camera> {
        let mut cams = Vec::new();
        for (az, el, zoom, ortho) in [
            (10.0, 20.0, 1.0, false),
            (90.0, 0.0, 1.3, true),
            (200.0, -35.0, 2.5, false),
            (300.0, 60.0, 0.7, true),
        ] {
            let o = Orbit {
                azimuth_deg: az,
                elevation_deg: el,
                zoom,
                orthographic: ortho,
                ..Orbit::default()
            };
            cams.push(Camera::orbit(v, &o, 37, 29).unwrap());
        }
        // The eye inside the volume, looking across it: leaves around the eye straddle its
        // plane.
        let c = v.world_center();
        cams.push(
            Camera::look_at(
                c,
                c + Vec3::new(1.0, 0.3, -0.2),
                Vec3::new(0.0, 0.0, 1.0),
                Projection::Perspective { fov_y_deg: 60.0 },
                37,
                29,
            )
            .unwrap(),
        );
        cams
    }

    /// Bins projected from kept boxes are the bins of a walk over the leaves: the same
    /// footprints per tile in the same order, and the same straddlers, merged or not.
    #[test]
    fn kept_boxes_give_the_walked_bins() {
        let (v, occ) = volume_with_ball(0.3);
        let mut compared = 0;
        for cam in cameras(&v) {
            for merge in [false, true] {
                let mut g = Geometry::new(&v, &occ, &cam, 1.0);
                g.merge = merge;
                let side = 16;
                let tiles = tiles_in_z_order(cam.width(), cam.height(), side).unwrap();
                let walked = Bins::build(&g, &tiles, side);
                let boxes = SlabBoxes::build(&g);
                assert!(boxes.fits(&g));
                g.merge = !merge;
                assert!(!boxes.fits(&g), "boxes of the other grouping");
                g.merge = merge;
                g.boxes = Some(&boxes);
                let kept = Bins::build(&g, &tiles, side);
                for i in 0..tiles.len() {
                    assert_eq!(
                        kept.of_tile(i),
                        walked.of_tile(i),
                        "tile {i}, merge {merge}"
                    );
                    compared += kept.of_tile(i).len();
                }
                let k: Vec<_> = kept.straddling.iter().map(|(f, b)| (*f, *b)).collect();
                let w: Vec<_> = walked.straddling.iter().map(|(f, b)| (*f, *b)).collect();
                assert_eq!(k, w);
            }
        }
        assert!(compared > 1000, "{compared} footprints compared");
    }

    /// The AVX2 build of projecting and filing gives the portable build's footprints, bit
    /// for bit.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_bins_are_the_portable_bins() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (v, occ) = volume_with_ball(0.6);
        let mut slabs = 0;
        for cam in cameras(&v) {
            for merge in [false, true] {
                let mut g = Geometry::new(&v, &occ, &cam, 1.0);
                g.merge = merge;
                let view = View::new(&g);
                let mut leaves = Vec::new();
                for z in 0..view_slabs(&g) {
                    let a = view.slab_portable(&g, z);
                    // SAFETY: the CPU reported AVX2.
                    let b = unsafe { view.slab_avx2(&g, z) };
                    assert_eq!(a.seen, b.seen, "slab {z}");
                    assert_eq!(a.straddling, b.straddling, "slab {z}");
                    leaves.extend(a.seen);
                    slabs += 1;
                }
                let tiles = tiles_in_z_order(cam.width(), cam.height(), 16).unwrap();
                let filing = Filing::new(leaves, &view, &tiles, 16);
                for c in 0..tiles.len().div_ceil(CHUNK_TILES) {
                    let a = filing.chunk_portable(c, CHUNK_TILES);
                    // SAFETY: as above.
                    let b = unsafe { filing.chunk_avx2(c, CHUNK_TILES) };
                    assert_eq!((a.start, a.items), (b.start, b.items), "chunk {c}");
                }
            }
        }
        assert!(slabs > 20);
    }

    /// A point on the ray through pixel position (x, y) projects back onto (x, y).
    #[test]
    fn projection_inverts_the_pixel_rays() {
        let (v, occ) = volume();
        for cam in cameras(&v) {
            let g = Geometry::new(&v, &occ, &cam, 1.0);
            let p = Projector::new(&g, &cam);
            for (x, y) in [(0.5, 0.5), (20.25, 3.75), (36.5, 28.5), (-3.0, 40.0)] {
                let ray = g.ray_at(x, y);
                for t in [1.0, 17.0, 60.0] {
                    let q = ray.origin + ray.dir * t;
                    let Seen::At(r) = p.rect(q, q) else {
                        panic!("a point in front of the eye has a place on the image")
                    };
                    assert!(
                        (r[0] - x).abs() < 1e-9 && (r[1] - y).abs() < 1e-9,
                        "{r:?} {x} {y}"
                    );
                    assert_eq!((r[0], r[1]), (r[2], r[3]));
                }
            }
        }
    }

    /// Filing in chunks, by several producers at once, gives every tile exactly the
    /// footprints that overlap it, in slab order, as one pass over all of them does.
    #[test]
    fn chunked_filing_matches_a_single_pass() {
        let (v, occ) = volume();
        let o = Orbit {
            azimuth_deg: 35.0,
            elevation_deg: 25.0,
            zoom: 1.4,
            ..Orbit::default()
        };
        let cam = Camera::orbit(&v, &o, 301, 203).unwrap();
        let g = Geometry::new(&v, &occ, &cam, 1.0);
        let side = 8;
        let tiles = tiles_in_z_order(cam.width(), cam.height(), side).unwrap();
        assert!(tiles.len() > 4 * CHUNK_TILES, "several chunks");
        let view = View::new(&g);
        let seen: Vec<Footprint> = (0..occ.leaves[2])
            .flat_map(|z| view.slab(&g, z).seen)
            .collect();
        let builder = BinsBuilder::default();
        std::thread::scope(|s| {
            for _ in 0..3 {
                s.spawn(|| builder.get(&g, &tiles, side));
            }
        });
        let bins = builder.get(&g, &tiles, side);
        let mut filed = 0;
        for (i, t) in tiles.iter().enumerate() {
            let mut want: Vec<_> = seen
                .iter()
                .filter(|f| f.overlaps([t.x0, t.y0, t.x0 + t.w, t.y0 + t.h]))
                .map(|f| (f.cell, f.px, f.py))
                .collect();
            let list = bins.of_tile(i);
            // By depth, so that subtiles filter their candidates in order.
            assert!(
                list.is_sorted_by(|a, b| a.depth.0 <= b.depth.0),
                "tile {i} by depth"
            );
            let mut got: Vec<_> = list.iter().map(|f| (f.cell, f.px, f.py)).collect();
            want.sort_unstable();
            got.sort_unstable();
            assert_eq!(got, want, "tile {i}");
            filed += got.len();
        }
        assert!(filed > seen.len(), "footprints span several tiles");
    }

    /// Whether the ray meets the box at some `t ≥ 0` (slab test, a hair conservative).
    fn hits(ray: &crate::camera::Ray, lo: Vec3, hi: Vec3) -> bool {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            let (o, d) = (ray.origin.get(a), ray.dir.get(a));
            let (l, h) = (lo.get(a) - 1e-9, hi.get(a) + 1e-9);
            if d.abs() < 1e-300 {
                if o < l || o > h {
                    return false;
                }
                continue;
            }
            let (a0, a1) = ((l - o) / d, (h - o) / d);
            t0 = t0.max(a0.min(a1));
            t1 = t1.min(a0.max(a1));
        }
        t0 <= t1
    }

    /// Every subtile's candidates include each occupied leaf one of its pixel rays passes
    /// through (brute force, ray against box), and are no more than the leaves its frustum
    /// meets (the plane test the footprints replace), give or take a leaf at an edge.
    #[test]
    fn candidates_hold_every_leaf_a_pixel_ray_meets() {
        let (v, occ) = volume();
        assert_eq!(check_candidates(&v, &occ, false), 0);
    }

    /// The same with 2³ groups of whole leaves merged into one box: a merged box stands
    /// for each of its leaves.
    #[test]
    fn merged_candidates_hold_every_leaf_a_pixel_ray_meets() {
        let (v, occ) = volume_with_ball(0.3);
        let merged = check_candidates(&v, &occ, true);
        assert!(merged > 0, "the ball holds whole groups of leaves");
    }

    /// The same with a ball large enough for whole 4³ groups of leaves.
    #[test]
    fn merged_groups_of_four_hold_every_leaf_a_pixel_ray_meets() {
        let (v, occ) = volume_with_ball(0.6);
        assert!(check_candidates(&v, &occ, true) > 0);
        let cam = &cameras(&v)[0];
        let mut g = Geometry::new(&v, &occ, cam, 1.0);
        g.merge = true;
        let tiles = tiles_in_z_order(cam.width(), cam.height(), 16).unwrap();
        let bins = Bins::build(&g, &tiles, 16);
        let fours = (0..tiles.len())
            .flat_map(|i| bins.of_tile(i).iter())
            .filter(|f| f.merged == 2)
            .count();
        assert!(fours > 0, "no 4³ group was merged");
    }

    /// Checks every camera's candidates; returns how many merged footprints it met.
    fn check_candidates(v: &Volume, occ: &Occupancy, merge: bool) -> usize {
        let mut straddled = false;
        let mut merged = 0;
        for (ci, cam) in cameras(v).into_iter().enumerate() {
            let mut g = Geometry::new(v, occ, &cam, 1.0);
            g.merge = merge;
            let side = 16;
            let tiles = tiles_in_z_order(cam.width(), cam.height(), side).unwrap();
            let bins = Bins::build(&g, &tiles, side);
            straddled |= !bins.straddling.is_empty();
            merged += (0..tiles.len())
                .map(|i| bins.of_tile(i).iter().filter(|f| f.merged > 0).count())
                .sum::<usize>();
            let mut boxes = Vec::new();
            for z in 0..occ.leaves[2] {
                g.occupied_cells_of_leaf_slab(z, &mut |c, lo, hi| boxes.push((c, lo, hi)));
            }
            let (mut beyond, mut hit_total) = (0, 0);
            for (i, t) in tiles.iter().enumerate() {
                for r in [
                    [t.x0, t.y0, t.x0 + t.w, t.y0 + t.h],
                    [t.x0 + 2, t.y0 + 1, t.x0 + 7, t.y0 + 4],
                ] {
                    let r = [r[0], r[1], r[2].min(t.x0 + t.w), r[3].min(t.y0 + t.h)];
                    if r[0] >= r[2] || r[1] >= r[3] {
                        continue;
                    }
                    let m = MARGIN_PX;
                    let (xa, ya) = (r[0] as f64 + 0.5 - m, r[1] as f64 + 0.5 - m);
                    let (xb, yb) = (r[2] as f64 - 0.5 + m, r[3] as f64 - 0.5 + m);
                    let f = Frustum::new(
                        [
                            g.ray_at(xa, ya),
                            g.ray_at(xb, ya),
                            g.ray_at(xb, yb),
                            g.ray_at(xa, yb),
                        ],
                        g.orthographic,
                    );
                    // Each candidate leaf, and whether it came in a merged box.
                    let mut got: Vec<([u32; 3], u8)> = bins
                        .of_tile(i)
                        .iter()
                        .filter(|b| b.overlaps(r))
                        .flat_map(|b| b.cells().map(|c| (c, b.merged)))
                        .collect();
                    got.extend(
                        bins.straddling
                            .iter()
                            .filter(|(_, [lo, hi])| f.meets(*lo, *hi))
                            .flat_map(|(b, _)| b.cells().map(|c| (c, b.merged))),
                    );
                    for &(c, lo, hi) in &boxes {
                        let hit = (r[1]..r[3]).any(|y| {
                            (r[0]..r[2])
                                .any(|x| hits(&g.ray_at(x as f64 + 0.5, y as f64 + 0.5), lo, hi))
                        });
                        if hit {
                            hit_total += 1;
                            assert!(
                                got.iter().any(|g| g.0 == c),
                                "camera {ci} tile {i} rect {r:?}: leaf {c:?} missed"
                            );
                        }
                        // A merged box's leaves are candidates when the box meets the
                        // frustum, not each of them: only single leaves count here.
                        if got.contains(&(c, 0)) && !f.meets(lo, hi) {
                            beyond += 1;
                        }
                    }
                }
            }
            assert!(hit_total > 0, "camera {ci} sees some leaves");
            assert!(
                beyond * 100 <= hit_total,
                "camera {ci}: {beyond} candidates beyond the frusta"
            );
        }
        assert!(
            straddled,
            "the camera inside the volume has leaves on its plane"
        );
        merged
    }
}
