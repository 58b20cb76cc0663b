//! The producer: finds the non-empty parts of rays by traversing the octree, and turns
//! them into per-ray sample-index ranges ([`crate::segments`]) for the consumer kernel.
//!
//! Three ways to find them:
//! - **per ray** (exact, `k = 1`): a front-to-back parametric octree traversal of each
//!   pixel's ray (Revelles et al. 2000, with mirroring for negative directions) emitting
//!   the occupied leaves it crosses;
//! - **frustum** (approximation, conservative, the default): per `k × k` subtile, every
//!   occupied leaf whose box meets the frustum of the subtile's pixel rays (found by
//!   their image footprints, [`crate::engine::bins`]); each leaf
//!   becomes the depth interval no ray of the subtile can leave while inside it;
//! - **corners** (approximation, the paper's literal scheme): the leaves crossed by the
//!   subtile's 4 corner rays, each projected onto its corner ray's direction, united.

// Per-axis loops over [f64; 3] read as the maths does.
#![allow(clippy::needless_range_loop)]

use crate::camera::{Camera, Projection, Ray};
use crate::kernel::blocks::LeafBox;
use crate::math::Vec3;
use crate::octree::Occupancy;
use crate::ray::sample_span;
use crate::refine::{BitTable, LeafHash};
use crate::volume::Volume;

/// Model-space pixel rays with the camera's and volume's constants hoisted out of the
/// loop (the tangent and the inverse direction matrix); the operations are those of
/// [`Camera::ray_at`] then [`crate::ray::model_ray`], in the same order, so the rays are bit-identical.
#[derive(Debug, Clone, Copy)]
pub struct RayGen {
    pub(crate) w: f64,
    pub(crate) h: f64,
    pub(crate) aspect: f64,
    pub(crate) eye: Vec3,
    pub(crate) forward: Vec3,
    pub(crate) right: Vec3,
    pub(crate) up: Vec3,
    /// Perspective: tan(fov/2); orthographic: half the view height.
    pub(crate) t: f64,
    pub(crate) ortho: bool,
    pub(crate) inv: crate::math::Mat3,
    pub(crate) vol_origin: Vec3,
}

/// The view's half extent at unit depth (perspective: tan(fov/2)) or in world units
/// (orthographic: half the view height), and whether it is orthographic.
pub fn half_extent(p: Projection) -> (f64, bool) {
    match p {
        Projection::Perspective { fov_y_deg } => ((fov_y_deg * 0.5).to_radians().tan(), false),
        Projection::Orthographic { view_height } => (view_height * 0.5, true),
    }
}

impl RayGen {
    pub fn new(volume: &Volume, camera: &Camera) -> RayGen {
        let (w, h) = (camera.width() as f64, camera.height() as f64);
        let (t, ortho) = half_extent(camera.projection());
        RayGen {
            w,
            h,
            aspect: w / h,
            eye: camera.eye(),
            forward: camera.forward(),
            right: camera.right(),
            up: camera.up(),
            t,
            ortho,
            inv: volume.direction().inverse(),
            vol_origin: Vec3::from(volume.origin()),
        }
    }

    /// The model-space ray through continuous image coordinates.
    #[inline]
    pub fn ray_at(&self, x: f64, y: f64) -> Ray {
        let sx = 2.0 * x / self.w - 1.0;
        let sy = 1.0 - 2.0 * y / self.h;
        let (origin, dir) = if self.ortho {
            let half = self.t;
            (
                self.eye + self.right * (sx * half * self.aspect) + self.up * (sy * half),
                self.forward,
            )
        } else {
            let t = self.t;
            let d = self.forward + self.right * (sx * t * self.aspect) + self.up * (sy * t);
            (self.eye, d.normalized())
        };
        Ray {
            origin: self.inv * (origin - self.vol_origin),
            dir: (self.inv * dir).normalized(),
        }
    }
}

/// Per-frame geometry shared by all producers.
pub struct Geometry<'a> {
    pub volume: &'a Volume,
    pub occ: &'a Occupancy,
    pub camera: &'a Camera,
    pub dt: f64,
    pub spacing: Vec3,
    pub inv_spacing: Vec3,
    /// Index-space box of the volume.
    pub box_lo: Vec3,
    pub box_hi: Vec3,
    pub orthographic: bool,
    pub rays: RayGen,
    /// With 8³ leaves and the block mask: per leaf, the box of its kept 2³ sub-blocks.
    /// The frustum tests then see that box instead of the whole leaf (exact: samples
    /// outside it are dropped by the mask anyway).
    pub tight: Option<&'a [LeafBox]>,
    /// The frustum scheme's bins project each 4³ or 2³ group of occupied, whole leaves
    /// away from the faces as one box ([`Geometry::index_boxes_of_slab`]).
    pub merge: bool,
    /// The bins' occupied boxes, kept between frames ([`crate::engine::bins::SlabBoxes`]):
    /// without them the bins walk the leaves each frame.
    pub boxes: Option<&'a crate::engine::bins::SlabBoxes>,
}

impl<'a> Geometry<'a> {
    pub fn new(
        volume: &'a Volume,
        occ: &'a Occupancy,
        camera: &'a Camera,
        dt: f64,
    ) -> Geometry<'a> {
        let s = volume.spacing();
        let d = volume.dims();
        Geometry {
            volume,
            occ,
            camera,
            dt,
            spacing: Vec3::from(s),
            inv_spacing: Vec3::new(1.0 / s[0], 1.0 / s[1], 1.0 / s[2]),
            box_lo: Vec3::splat(-0.5),
            box_hi: Vec3::new(d[0] as f64 - 0.5, d[1] as f64 - 0.5, d[2] as f64 - 0.5),
            orthographic: matches!(camera.projection(), Projection::Orthographic { .. }),
            rays: RayGen::new(volume, camera),
            tight: None,
            merge: false,
            boxes: None,
        }
    }

    /// Model-space ray through continuous image coordinates.
    #[inline]
    pub fn ray_at(&self, x: f64, y: f64) -> Ray {
        self.rays.ray_at(x, y)
    }

    /// Index-space box of traversal-grid cell `g`, clipped to the volume; `None` if
    /// the clip is empty.
    #[inline]
    pub fn cell_box(&self, level: u32, g: [u32; 3]) -> Option<(Vec3, Vec3)> {
        let side = (self.occ.leaf_size << level) as f64;
        let s = self.occ.leaf_size as f64;
        let lo = Vec3::new(
            g[0] as f64 * side - s,
            g[1] as f64 * side - s,
            g[2] as f64 * side - s,
        );
        let lo = Vec3::new(
            lo.x.max(self.box_lo.x),
            lo.y.max(self.box_lo.y),
            lo.z.max(self.box_lo.z),
        );
        let hi = Vec3::new(
            (g[0] as f64 * side - s + side).min(self.box_hi.x),
            (g[1] as f64 * side - s + side).min(self.box_hi.y),
            (g[2] as f64 * side - s + side).min(self.box_hi.z),
        );
        (lo.x < hi.x && lo.y < hi.y && lo.z < hi.z).then_some((lo, hi))
    }

    /// Front-to-back traversal of a model-space ray between `t_lo` and `t_hi`: calls
    /// `emit(cell, t_in, t_out)` for every occupied grid cell (level 0) it crosses.
    pub fn traverse(
        &self,
        ray: &Ray,
        t_lo: f64,
        t_hi: f64,
        emit: &mut impl FnMut([u32; 3], f64, f64),
    ) {
        let occ = self.occ;
        let s = occ.leaf_size as f64;
        let size = occ.grid as f64 * s;
        let root_lo = -s;
        let o = ray.origin.mul(self.inv_spacing).to_array();
        let d = ray.dir.mul(self.inv_spacing).to_array();
        let mut st = Trav {
            occ,
            o2: [0.0; 3],
            d2: [0.0; 3],
            mask: 0,
            root_lo,
            s,
            t_lo,
            t_hi,
        };
        let mut t0 = [0.0; 3];
        let mut t1 = [0.0; 3];
        for a in 0..3 {
            let (mut oa, mut da) = (o[a], d[a]);
            if da < 0.0 {
                oa = 2.0 * root_lo + size - oa;
                da = -da;
                st.mask |= 1 << a;
            }
            st.o2[a] = oa;
            st.d2[a] = da;
            if da > 0.0 {
                let inv = 1.0 / da;
                t0[a] = (root_lo - oa) * inv;
                t1[a] = (root_lo + size - oa) * inv;
            } else {
                if oa < root_lo || oa >= root_lo + size {
                    return;
                }
                t0[a] = f64::NEG_INFINITY;
                t1[a] = f64::INFINITY;
            }
        }
        st.node(occ.depth, [0, 0, 0], t0, t1, emit);
    }
}

struct Trav<'o> {
    occ: &'o Occupancy,
    o2: [f64; 3],
    d2: [f64; 3],
    mask: u32,
    root_lo: f64,
    s: f64,
    t_lo: f64,
    t_hi: f64,
}

impl Trav<'_> {
    fn node(
        &self,
        level: u32,
        c: [u32; 3],
        t0: [f64; 3],
        t1: [f64; 3],
        emit: &mut impl FnMut([u32; 3], f64, f64),
    ) {
        let tmin = t0[0].max(t0[1]).max(t0[2]);
        let tmax = t1[0].min(t1[1]).min(t1[2]);
        if tmax < tmin || tmax < self.t_lo || tmin > self.t_hi {
            return;
        }
        if !self.occ.node(level, c) {
            return;
        }
        if level == 0 {
            emit(c, tmin.max(self.t_lo), tmax.min(self.t_hi));
            return;
        }
        let mut tm = [0.0; 3];
        let half = self.s * (1u64 << (level - 1)) as f64;
        for a in 0..3 {
            if self.d2[a] > 0.0 {
                tm[a] = 0.5 * (t0[a] + t1[a]);
            } else {
                // Mirroring never applies to a zero direction: the node's own coordinate.
                let mid = self.root_lo + (2 * c[a] as u64 + 1) as f64 * half;
                tm[a] = if self.o2[a] < mid {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                };
            }
        }
        let mut ch = 0u32;
        for a in 0..3 {
            if tm[a] < tmin {
                ch |= 1 << a;
            }
        }
        loop {
            let mut ct0 = [0.0; 3];
            let mut ct1 = [0.0; 3];
            let mut rc = [0u32; 3];
            for a in 0..3 {
                if ch & (1 << a) != 0 {
                    ct0[a] = tm[a];
                    ct1[a] = t1[a];
                } else {
                    ct0[a] = t0[a];
                    ct1[a] = tm[a];
                }
                rc[a] = 2 * c[a] + (((ch ^ self.mask) >> a) & 1);
            }
            self.node(level - 1, rc, ct0, ct1, emit);
            let exit = ct1[0].min(ct1[1]).min(ct1[2]);
            if exit > self.t_hi {
                return;
            }
            let mut next = ch;
            for a in 0..3 {
                if ct1[a] == exit {
                    if ch & (1 << a) != 0 {
                        return;
                    }
                    next |= 1 << a;
                }
            }
            if next == ch {
                return;
            }
            ch = next;
        }
    }
}

/// A convex region of rays: the half-spaces `n·x ≥ n·p` (model space).
pub struct Frustum {
    planes: [(Vec3, f64); 4],
    /// Perspective: the common origin of the rays (depth = distance from it).
    /// Orthographic: `None`, depth = `x · dir`.
    apex: Option<Vec3>,
    dir: Vec3,
}

impl Frustum {
    /// The frustum of the model-space corner rays `c` (in order around the region).
    pub fn new(c: [Ray; 4], orthographic: bool) -> Frustum {
        let centre_o = (c[0].origin + c[1].origin + c[2].origin + c[3].origin) * 0.25;
        let centre_d = (c[0].dir + c[1].dir + c[2].dir + c[3].dir).normalized();
        let inside = centre_o + centre_d * 1.0;
        let mut planes = [(Vec3::ZERO, 0.0); 4];
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            let n = if orthographic {
                (b.origin - a.origin).cross(a.dir)
            } else {
                a.dir.cross(b.dir)
            };
            let mut n = n;
            let mut off = n.dot(a.origin);
            if n.dot(inside) < off {
                n = n * -1.0;
                off = -off;
            }
            planes[i] = (n, off);
        }
        Frustum {
            planes,
            apex: (!orthographic).then_some(c[0].origin),
            dir: centre_d,
        }
    }

    /// Whether the model-space box may meet the frustum (conservative).
    #[inline]
    pub fn meets(&self, lo: Vec3, hi: Vec3) -> bool {
        for (n, off) in &self.planes {
            let p = Vec3::new(
                if n.x > 0.0 { hi.x } else { lo.x },
                if n.y > 0.0 { hi.y } else { lo.y },
                if n.z > 0.0 { hi.z } else { lo.z },
            );
            let scale = n.x.abs() * (hi.x - lo.x).max(1.0)
                + n.y.abs() * (hi.y - lo.y).max(1.0)
                + n.z.abs() * (hi.z - lo.z).max(1.0)
                + off.abs();
            if n.dot(p) - off < -1e-9 * scale {
                return false;
            }
        }
        true
    }

    /// Depth interval of a model-space box: perspective, the distances from the apex
    /// (any ray from the apex is inside the box only at such `t`); orthographic, the
    /// box projected on the common direction.
    #[inline]
    pub fn depth(&self, lo: Vec3, hi: Vec3) -> (f64, f64) {
        match self.apex {
            Some(e) => apex_depth(e, lo, hi),
            None => project(lo, hi, Vec3::ZERO, self.dir),
        }
    }

    /// The offset to subtract from a depth to get `t` along `ray`.
    #[inline]
    pub fn offset(&self, ray: &Ray) -> f64 {
        match self.apex {
            Some(_) => 0.0,
            None => ray.origin.dot(self.dir),
        }
    }
}

/// The distances from `e` to the nearest and farthest points of a box: any ray from `e`
/// is inside the box only at such `t`.
#[inline]
pub fn apex_depth(e: Vec3, lo: Vec3, hi: Vec3) -> (f64, f64) {
    let near = Vec3::new(
        e.x.clamp(lo.x, hi.x),
        e.y.clamp(lo.y, hi.y),
        e.z.clamp(lo.z, hi.z),
    );
    let far_of = |e: f64, lo: f64, hi: f64| {
        if (e - lo).abs() > (hi - e).abs() {
            lo
        } else {
            hi
        }
    };
    let far = Vec3::new(
        far_of(e.x, lo.x, hi.x),
        far_of(e.y, lo.y, hi.y),
        far_of(e.z, lo.z, hi.z),
    );
    ((near - e).length(), (far - e).length())
}

/// `[min, max]` of `(x − o)·d` over the box.
#[inline]
pub fn project(lo: Vec3, hi: Vec3, o: Vec3, d: Vec3) -> (f64, f64) {
    let mut a = 0.0;
    let mut b = 0.0;
    for axis in 0..3 {
        let (l, h, oo, dd) = (lo.get(axis), hi.get(axis), o.get(axis), d.get(axis));
        let (x, y) = ((l - oo) * dd, (h - oo) * dd);
        a += x.min(y);
        b += x.max(y);
    }
    (a, b)
}

/// Levels of leaf groups the frustum scheme may merge: groups up to `2^MERGE_LEVELS`
/// leaves a side (4³ groups, else 2³: 1.004–1.028 faster frames than 2³ alone, the same
/// samples, session 15).
pub const MERGE_LEVELS: u8 = 2;
/// Leaves a side of the largest group, and of a slab of them.
pub const MERGE_SIDE: usize = 1 << MERGE_LEVELS;

/// The offsets of a cube of `side` cells a side from its first cell, x fastest.
pub fn cube_offsets(side: u32) -> impl Iterator<Item = [u32; 3]> {
    (0..side * side * side).map(move |k| [k % side, (k / side) % side, k / (side * side)])
}

impl Geometry<'_> {
    /// Every occupied grid cell of the real leaves in slab `z` (and of the ghost cells
    /// beside them at the volume's faces) with a non-empty (clipped, narrowed) box: calls
    /// `emit(cell, lo, hi)` with the model-space box.
    pub fn occupied_cells_of_leaf_slab(
        &self,
        z: usize,
        emit: &mut impl FnMut([u32; 3], Vec3, Vec3),
    ) {
        let s = self.spacing;
        self.index_cells_of_leaf_slab(z, &mut |c, lo, hi| emit(c, lo.mul(s), hi.mul(s)));
    }

    /// [`Geometry::occupied_cells_of_leaf_slab`] with index-space boxes.
    fn index_cells_of_leaf_slab(&self, z: usize, emit: &mut impl FnMut([u32; 3], Vec3, Vec3)) {
        let n = self.occ.leaves;
        for y in 0..n[1] {
            for x in 0..n[0] {
                self.occupied_cells_of_leaf(x, y, z, emit);
            }
        }
    }

    /// The occupied boxes of slab `z` of the bins (leaf groups when `merge`, else leaves)
    /// with index-space boxes: `emit(cell, level, lo, hi)`.
    pub fn index_boxes_of_slab(&self, z: usize, emit: &mut impl FnMut([u32; 3], u8, Vec3, Vec3)) {
        if self.merge {
            self.index_boxes_of_group_slab(z, emit);
        } else {
            self.index_cells_of_leaf_slab(z, &mut |c, lo, hi| emit(c, 0, lo, hi));
        }
    }

    /// As [`Geometry::occupied_cells_of_leaf_slab`] for the leaf slabs
    /// `z·G .. (z + 1)·G` with `G` = [`MERGE_SIDE`] leaves, except that a cubic group of
    /// `2^l` leaves a side (l ≥ 1, the largest first) away from the volume's faces whose
    /// leaves are all occupied and whole (no leaf box narrows them) comes as one box:
    /// `emit(cell, l, lo, hi)` with `cell` its first leaf's grid cell (l = 0: one grid
    /// cell). Its box is the union of its leaves', so every ray that meets one of them
    /// meets it, and dense regions cost a fraction of the footprints. Index-space boxes.
    fn index_boxes_of_group_slab(&self, z: usize, emit: &mut impl FnMut([u32; 3], u8, Vec3, Vec3)) {
        let n = self.occ.leaves;
        for y in 0..n[1].div_ceil(MERGE_SIDE) {
            for x in 0..n[0].div_ceil(MERGE_SIDE) {
                self.group(MERGE_LEVELS, [x, y, z].map(|c| c * MERGE_SIDE), emit);
            }
        }
    }

    /// The group of `2^level` leaves a side from leaf `first`, index-space boxes (see
    /// [`Geometry::index_boxes_of_group_slab`]).
    fn group(&self, level: u8, first: [usize; 3], emit: &mut impl FnMut([u32; 3], u8, Vec3, Vec3)) {
        let n = self.occ.leaves;
        let side = 1usize << level;
        if first.iter().zip(n).any(|(&f, n)| f >= n) {
            return;
        }
        if level == 0 {
            let [x, y, z] = first;
            self.occupied_cells_of_leaf(x, y, z, &mut |c, lo, hi| emit(c, 0, lo, hi));
            return;
        }
        // Inside the faces: every leaf of the group in 1 ..= n − 2 on each axis.
        let inner = (0..3).all(|a| first[a] >= 1 && first[a] + side < n[a]);
        let whole = |l: [usize; 3]| {
            let i = l[0] + n[0] * (l[1] + n[1] * l[2]);
            self.occ.leaf[i]
                && self.tight.is_none_or(|t| {
                    let b = t[i];
                    let top = (self.occ.leaf_size / 2 - 1) as u8;
                    b.lo == [0; 3] && b.hi == [top; 3]
                })
        };
        if inner
            && cube_offsets(side as u32).all(|o| whole([0, 1, 2].map(|a| first[a] + o[a] as usize)))
        {
            let c = first.map(|f| f as u32 + 1);
            let last = c.map(|f| f + side as u32 - 1);
            let (lo, _) = self.cell_box(0, c).expect("an inner leaf");
            let (_, hi) = self.cell_box(0, last).expect("an inner leaf");
            emit(c, level, lo, hi);
            return;
        }
        let h = side / 2;
        for k in 0..8 {
            let sub = [
                first[0] + (k & 1) * h,
                first[1] + ((k >> 1) & 1) * h,
                first[2] + (k >> 2) * h,
            ];
            self.group(level - 1, sub, emit);
        }
    }

    /// The grid cells of real leaf `(x, y, z)` (itself and the ghost cells beside it at the
    /// volume's faces: a real leaf's grid cell is one more, and the ghost cells 0 and
    /// n + 1 share the occupancy of the first and last real leaves) with a non-empty
    /// (clipped, narrowed) index-space box, if it is occupied.
    fn occupied_cells_of_leaf(
        &self,
        x: usize,
        y: usize,
        z: usize,
        emit: &mut impl FnMut([u32; 3], Vec3, Vec3),
    ) {
        let n = self.occ.leaves;
        if !self.occ.leaf[x + n[0] * (y + n[1] * z)] {
            return;
        }
        let beside = |l: usize, n: usize| -> ([u32; 3], usize) {
            let g = l as u32 + 1;
            match (l == 0, l + 1 == n) {
                (true, true) => ([g, 0, n as u32 + 1], 3),
                (true, false) => ([g, 0, 0], 2),
                (false, true) => ([g, n as u32 + 1, 0], 2),
                (false, false) => ([g, 0, 0], 1),
            }
        };
        let (gx, nx) = beside(x, n[0]);
        let (gy, ny) = beside(y, n[1]);
        let (gz, nz) = beside(z, n[2]);
        for &cz in &gz[..nz] {
            for &cy in &gy[..ny] {
                for &cx in &gx[..nx] {
                    if let Some((lo, hi)) = self.leaf_cell_box([cx, cy, cz]) {
                        emit([cx, cy, cz], lo, hi);
                    }
                }
            }
        }
    }

    /// The index-space box of level-0 cell `c` (of an occupied leaf), narrowed to its
    /// kept sub-blocks when the producer has leaf boxes; `None` when empty.
    #[inline]
    fn leaf_cell_box(&self, c: [u32; 3]) -> Option<(Vec3, Vec3)> {
        let (lo, hi) = self.cell_box(0, c)?;
        match self.tight {
            Some(t) => self.tighten(t, c, lo, hi),
            None => Some((lo, hi)),
        }
    }

    /// The index-space box of level-0 grid cell `g` (clipped box `lo`–`hi`) narrowed to
    /// its leaf's kept sub-blocks; `None` when it keeps none. Ghost cells (outside the
    /// real leaves) stay whole. A side stays where the kept sub-blocks reach the leaf's
    /// face or the volume's last cell (whose samples clamp into it).
    fn tighten(&self, t: &[LeafBox], g: [u32; 3], lo: Vec3, hi: Vec3) -> Option<(Vec3, Vec3)> {
        let n = self.occ.leaves;
        if (0..3).any(|a| g[a] == 0 || g[a] as usize > n[a]) {
            return Some((lo, hi));
        }
        let l = [0, 1, 2].map(|a| g[a] as usize - 1);
        let b = t[l[0] + n[0] * (l[1] + n[1] * l[2])];
        if b.is_empty() {
            return None;
        }
        let dims = self.volume.dims();
        let (mut lo, mut hi) = (lo.to_array(), hi.to_array());
        // Leaves are two blocks a side (`KernelContext::leaf_boxes_for` checks it);
        // a box unit is a sub-block of `SUB` cells.
        const SUB: usize = crate::kernel::blocks::BLOCK_SIZE / 2;
        for a in 0..3 {
            let origin = self.occ.leaf_size * l[a];
            if b.lo[a] > 0 {
                lo[a] = (origin + SUB * b.lo[a] as usize) as f64;
            }
            let top_cell = origin + SUB * b.hi[a] as usize + SUB - 1;
            if (b.hi[a] as usize) < self.occ.leaf_size / SUB - 1
                && top_cell < dims[a].saturating_sub(2)
            {
                hi[a] = (top_cell + 1) as f64;
            }
        }
        Some((Vec3::from(lo), Vec3::from(hi)))
    }

    /// Sets the refining bit of the real leaf of grid cell `g`.
    #[inline]
    pub fn mark(&self, hash: &LeafHash, table: &mut BitTable, g: [u32; 3]) {
        table.set(hash.slot(self.occ.real_leaf(g)));
    }

    /// The paper's corner ray: occupied leaves it crosses, each as the leaf's box
    /// projected onto the ray (`t` interval along the ray), and their refining bits.
    pub fn corner_ray(
        &self,
        ray: &Ray,
        hash: Option<&LeafHash>,
        intervals: &mut Vec<(f64, f64)>,
        table: Option<&mut BitTable>,
    ) -> bool {
        let Some(span) = sample_span(self.volume, ray, self.dt) else {
            return false;
        };
        let mut table = table;
        self.traverse(ray, span.t_entry, span.t_exit, &mut |g, _, _| {
            if let Some((lo, hi)) = self.cell_box(0, g) {
                intervals.push(project(
                    lo.mul(self.spacing),
                    hi.mul(self.spacing),
                    ray.origin,
                    ray.dir,
                ));
            }
            if let (Some(h), Some(t)) = (hash, table.as_deref_mut()) {
                self.mark(h, t, g);
            }
        });
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Orbit;
    use crate::octree::{MinMaxOctree, Occupancy};
    use crate::volume::VoxelData;

    #[test]
    fn ray_generator_matches_the_camera_bit_for_bit() {
        let v = crate::volume::test_volumes::turned(
            Volume::new([5, 6, 7], VoxelData::U8(vec![0; 210].into())).unwrap(),
        );
        for ortho in [false, true] {
            let o = Orbit {
                azimuth_deg: 33.0,
                elevation_deg: 12.0,
                orthographic: ortho,
                ..Orbit::default()
            };
            let cam = Camera::orbit(&v, &o, 17, 9).unwrap();
            let g = RayGen::new(&v, &cam);
            for (x, y) in [(0.5, 0.5), (16.5, 8.5), (3.25, 7.0)] {
                assert_eq!(g.ray_at(x, y), crate::ray::model_ray(&v, &cam.ray_at(x, y)));
            }
        }
    }

    /// Brute force: the occupied leaves the samples of a ray fall in.
    #[test]
    fn traversal_finds_every_occupied_leaf_a_ray_samples() {
        let n = 37;
        let mut d = vec![0u8; n * n * n];
        // Scattered non-zero voxels.
        for i in 0..d.len() {
            if (i * 7919) % 97 == 0 {
                d[i] = 200;
            }
        }
        let v = Volume::new([n, n, n], VoxelData::U8(d.into())).unwrap();
        let tree = MinMaxOctree::build(&v, 4).unwrap();
        let leaf: Vec<bool> = tree.minmax.iter().map(|(_, hi)| hi > 0.0).collect();
        let occ = Occupancy::from_leaves(&tree, leaf);
        for (az, el, ortho) in [
            (10.0, 20.0, false),
            (90.0, 0.0, true),
            (0.0, 0.0, true),
            (200.0, -35.0, false),
        ] {
            let cam = Camera::orbit(
                &v,
                &Orbit {
                    azimuth_deg: az,
                    elevation_deg: el,
                    orthographic: ortho,
                    zoom: 1.3,
                    ..Orbit::default()
                },
                24,
                24,
            )
            .unwrap();
            let g = Geometry::new(&v, &occ, &cam, 0.5);
            for py in 0..24 {
                for px in 0..24 {
                    let ray = crate::ray::pixel_model_ray(&v, &cam, px, py);
                    let Some(span) = sample_span(&v, &ray, 0.5) else {
                        continue;
                    };
                    let mut got = Vec::new();
                    g.traverse(&ray, span.t_entry, span.t_exit, &mut |c, a, b| {
                        got.push((occ.real_leaf(c), a, b))
                    });
                    // Front to back.
                    assert!(got.windows(2).all(|w| w[0].1 <= w[1].1 + 1e-9));
                    for i in 0..span.count {
                        let t = span.t(i, 0.5);
                        let p = crate::ray::index_point(&ray, t, g.inv_spacing);
                        let l = crate::refine::leaf_of(p, v.dims(), 4);
                        if occ.leaf_occupied(l) {
                            assert!(
                                got.iter()
                                    .any(|&(gl, a, b)| gl == l && t >= a - 1e-6 && t <= b + 1e-6),
                                "az {az} ortho {ortho} px {px},{py} sample {i} leaf {l:?}"
                            );
                        }
                    }
                }
            }
        }
    }
}
