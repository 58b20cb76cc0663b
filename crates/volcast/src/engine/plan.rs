//! One frame of the fast engines: the tiles, the approximation interval that holds for
//! this camera, and the two halves of the work on a tile — producing its rays' sample
//! ranges ([`FramePlan::produce`]) and rendering them with the kernel ([`consume`]).

use crate::approx::{choose_k, KChoice};
use crate::camera::Camera;
use crate::kernel::{KernelContext, LeafFilter};
use crate::octree::Occupancy;
use crate::options::{Approximation, Prop1Policy, RenderOptions};
use crate::pixel_rows::{PixelRow, LANES};
use crate::producer::{Frustum, Geometry};
use crate::ray::{sample_span, RaySpan};
use crate::refine::{BitTable, LeafHash};
use crate::scene::Scene;
use crate::segments::{merge_intervals, push_range, RayWork, TileWork, NO_TABLE};
use crate::tiles::{effective_tile, tiles_in_z_order, Tile};
use crate::VolcastError;

use super::bins::{Bins, BinsBuilder, Footprint, MARGIN_PX};
use super::coverage::{self, Coverage};

/// Largest total size of the refining tables of one tile's work item.
const MAX_TABLE_BYTES_PER_TILE: u64 = 64 << 20;

pub struct FramePlan<'a> {
    pub geo: Geometry<'a>,
    pub tiles: Vec<Tile>,
    pub k: KChoice,
    pub scheme: Approximation,
    /// The refining hash, when refining applies (k > 1 and `options.refine`).
    pub hash: Option<LeafHash>,
    pub leaf_size: usize,
    /// The tiles' side (edge tiles are cut by the image).
    tile_side: u32,
    /// The frustum scheme's candidate leaves by tile, built by the producers that first
    /// need them (after the engine has set the leaf boxes).
    bins: BinsBuilder,
}

/// Reusable buffers of one producer.
#[derive(Default)]
pub struct Scratch {
    intervals: Vec<(f64, f64)>,
    corners: Vec<Vec<(f64, f64)>>,
    corner_tables: Vec<BitTable>,
    corner_hit: Vec<bool>,
    /// The frustum scheme's candidates of the current subtile, by depth.
    footprints: Vec<Footprint>,
    /// Which of them each pixel of the subtile sees, per 64 (when it is at most 8 × 8).
    coverage: Vec<Coverage>,
}

impl Scratch {
    /// Appends to `ranges` the samples of the pixel at `at` in the current subtile
    /// (`px` in the image) that lie in the candidates whose footprint holds it: their
    /// depth intervals, merged on the way (they are sorted by where they start), minus
    /// `off`. Which candidates hold it comes from the coverage masks, or, for subtiles
    /// larger than they cover, from compares without a branch per candidate (which ones
    /// hold a pixel is unpredictable).
    fn pixel_ranges(
        &self,
        at: [u32; 2],
        px: [u32; 2],
        span: &RaySpan,
        dt: f64,
        off: f64,
        ranges: &mut Vec<std::ops::Range<u32>>,
    ) {
        let first = ranges.len();
        let mut run: Option<(f64, f64)> = None;
        let flush = |ranges: &mut Vec<_>, (a, b): (f64, f64)| {
            push_range(ranges, first, span, dt, a - off, b - off);
        };
        for (ci, chunk) in self.footprints.chunks(64).enumerate() {
            let mut hits = match self.coverage.get(ci) {
                Some(c) => c.at(at[0], at[1]),
                None => chunk.iter().enumerate().fold(0u64, |h, (i, f)| {
                    let inside = (px[0] >= f.px[0])
                        & (px[0] <= f.px[1])
                        & (px[1] >= f.py[0])
                        & (px[1] <= f.py[1]);
                    h | (inside as u64) << i
                }),
            };
            while hits != 0 {
                let (a, b) = chunk[hits.trailing_zeros() as usize].depth;
                hits &= hits - 1;
                run = match run {
                    // A compare, not `f64::max` (depths are never NaN): its NaN handling
                    // lengthened this loop's chain through `rb`.
                    Some((ra, rb)) if a <= rb => Some((ra, if b > rb { b } else { rb })),
                    Some(done) => {
                        flush(ranges, done);
                        Some((a, b))
                    }
                    None => Some((a, b)),
                };
            }
        }
        if let Some(done) = run {
            flush(ranges, done);
        }
    }
}

impl<'a> FramePlan<'a> {
    /// Checks the options against the image and picks k for this camera.
    pub fn new(
        scene: &'a Scene,
        camera: &'a Camera,
        options: &RenderOptions,
        occ: &'a Occupancy,
        approximate: bool,
    ) -> Result<FramePlan<'a>, VolcastError> {
        options.validate()?;
        let tile = effective_tile(options.tile_size, camera.width(), camera.height());
        let tiles = tiles_in_z_order(camera.width(), camera.height(), tile)?;
        let volume = &*scene.volume;
        let requested = if approximate { options.k } else { 1 };
        let mut k = choose_k(volume, camera, occ.leaf_size, requested);
        let enforce = match options.prop1 {
            Prop1Policy::Always => true,
            Prop1Policy::Never => false,
            Prop1Policy::Auto => options.approximation == Approximation::Corners,
        };
        if !enforce {
            k.k = requested;
            k.fallback = false;
        }
        if k.k > 1 && k.k > tile {
            // A subtile never crosses a tile; a larger k is a tile-sized subtile.
            k.k = tile.max(1);
        }
        if k.k > 1 && options.refine {
            // Refining tables live per subtile (and per corner ray): refuse sizes that
            // would make each tile's work item huge.
            let per_axis = tile.div_ceil(k.k) as u64 + 1;
            let bytes = per_axis * per_axis * 2 * (1u64 << options.hash_bits) / 8;
            if bytes > MAX_TABLE_BYTES_PER_TILE {
                return Err(VolcastError::InvalidOption(format!(
                    "--hash-bits {} with --k {} and --tile-size {tile} needs {} MiB of refining \
                     tables per tile (limit {} MiB); lower --hash-bits or raise --k",
                    options.hash_bits,
                    k.k,
                    bytes >> 20,
                    MAX_TABLE_BYTES_PER_TILE >> 20
                )));
            }
        }
        let hash = (k.k > 1 && options.refine)
            .then(|| LeafHash::new(options.hash_seed, options.hash_bits));
        Ok(FramePlan {
            geo: Geometry::new(volume, occ, camera, scene.step()),
            tiles,
            k,
            scheme: options.approximation,
            hash,
            leaf_size: occ.leaf_size,
            tile_side: tile,
            bins: BinsBuilder::default(),
        })
    }

    /// Whether producing projects the occupied leaves into bins (the frustum scheme).
    pub fn uses_bins(&self) -> bool {
        self.k.k > 1 && !self.geo.occ.is_empty() && self.scheme == Approximation::Frustum
    }

    /// Produces the sample ranges of every pixel ray of tile `index` into `work`.
    pub fn produce(&self, index: usize, work: &mut TileWork, scratch: &mut Scratch) {
        let tile = self.tiles[index];
        work.index = index;
        work.tile = Some(tile);
        work.ranges.clear();
        work.rays_traversed = 0;
        work.frusta = 0;
        work.segments = 0;
        let g = &self.geo;
        let dt = g.dt;
        let k = self.k.k;
        // With the frustum scheme a ray is set up only when its subtile has work: the
        // pixels of empty subtiles (often most of a tile) stay transparent unvisited.
        let lazy = self.uses_bins();
        let pixels = (tile.w * tile.h) as usize;
        if lazy && work.rays.len() == pixels {
            // The records of the last tile, marked "no work": a ray is set up only where
            // its subtile needs it (rewriting whole records cost about 1 % of a frame).
            for rw in &mut work.rays {
                rw.span = None;
                rw.len = 0;
                rw.table = NO_TABLE;
            }
        } else {
            work.rays.clear();
            let unset = lazy.then(|| g.ray_at(0.5, 0.5));
            for py in tile.y0..tile.y0 + tile.h {
                for px in tile.x0..tile.x0 + tile.w {
                    let (ray, span) = if let Some(ray) = unset {
                        (ray, None)
                    } else {
                        let ray = g.ray_at(px as f64 + 0.5, py as f64 + 0.5);
                        (ray, sample_span(g.volume, &ray, dt))
                    };
                    work.rays.push(RayWork {
                        ray,
                        span,
                        first: 0,
                        len: 0,
                        table: NO_TABLE,
                    });
                }
            }
        }
        if k <= 1 || g.occ.is_empty() {
            self.per_ray(work);
            return;
        }
        let sx = tile.w.div_ceil(k);
        let sy = tile.h.div_ceil(k);
        let subtiles = (sx * sy) as usize;
        if let Some(h) = &self.hash {
            work.tables.truncate(subtiles);
            for t in work.tables.iter_mut() {
                t.clear();
            }
            while work.tables.len() < subtiles {
                work.tables.push(BitTable::new(h.bits));
            }
        }
        if self.scheme == Approximation::Corners {
            self.corner_rays(work, scratch, sx, sy);
        }
        for b in 0..sy {
            for a in 0..sx {
                let (x0, y0) = (tile.x0 + a * k, tile.y0 + b * k);
                let (x1, y1) = (
                    (x0 + k).min(tile.x0 + tile.w),
                    (y0 + k).min(tile.y0 + tile.h),
                );
                let sub = (a + b * sx) as usize;
                let binned = match self.scheme {
                    Approximation::Frustum => {
                        self.frustum(work, scratch, sub, [x0, y0, x1, y1]);
                        true
                    }
                    Approximation::Corners => {
                        scratch.intervals.clear();
                        scratch.footprints.clear();
                        let cw = (sx + 1) as usize;
                        let c = [a as usize, a as usize + 1];
                        let r = [b as usize, b as usize + 1];
                        for &cy in &r {
                            for &cx in &c {
                                let i = cx + cw * cy;
                                scratch.intervals.extend_from_slice(&scratch.corners[i]);
                                if let (Some(_), true) = (&self.hash, scratch.corner_hit[i]) {
                                    work.tables[sub].union_with(&scratch.corner_tables[i]);
                                }
                            }
                        }
                        merge_intervals(&mut scratch.intervals);
                        false
                    }
                };
                if lazy && scratch.intervals.is_empty() && scratch.footprints.is_empty() {
                    continue;
                }
                // Looked up once a subtile, not once a pixel.
                let bins = binned.then(|| self.bins());
                for py in y0..y1 {
                    // Rays are set up eight pixels of the row at a time (`PixelRow`), on
                    // the first pixel of each eight that needs one.
                    let mut row: Option<(u32, PixelRow)> = None;
                    for px in x0..x1 {
                        let ri = ((py - tile.y0) * tile.w + (px - tile.x0)) as usize;
                        let rw = &mut work.rays[ri];
                        // A pixel no candidate's footprint holds needs no ray.
                        if binned
                            && !scratch.coverage.is_empty()
                            && scratch.coverage.iter().all(|c| c.at(px - x0, py - y0) == 0)
                        {
                            continue;
                        }
                        if lazy {
                            let start = x0 + (px - x0) / LANES as u32 * LANES as u32;
                            if row.is_none_or(|(s, _)| s != start) {
                                let bounds = g.volume.model_bounds();
                                row = Some((start, PixelRow::new(&g.rays, start, py, bounds, dt)));
                            }
                            let r = &row.as_ref().expect("set above").1;
                            let l = (px - start) as usize;
                            rw.ray = r.rays[l];
                            rw.span = r.spans[l];
                        }
                        let Some(span) = rw.span else { continue };
                        let off = bins.map_or(0.0, |b| b.offset(rw.ray.origin));
                        let first = work.ranges.len();
                        if binned {
                            let at = [px - x0, py - y0];
                            scratch.pixel_ranges(at, [px, py], &span, dt, off, &mut work.ranges);
                        } else {
                            for &(a, b) in &scratch.intervals {
                                push_range(&mut work.ranges, first, &span, dt, a - off, b - off);
                            }
                        }
                        rw.first = first as u32;
                        rw.len = (work.ranges.len() - first) as u32;
                        work.segments += rw.len as u64;
                        if self.hash.is_some() && rw.len > 0 {
                            rw.table = sub as u32;
                        }
                    }
                }
            }
        }
    }

    /// Exact: each pixel ray traverses the octree.
    fn per_ray(&self, work: &mut TileWork) {
        let g = &self.geo;
        for rw in work.rays.iter_mut() {
            let Some(span) = rw.span else { continue };
            let first = work.ranges.len();
            work.rays_traversed += 1;
            let ranges = &mut work.ranges;
            g.traverse(&rw.ray, span.t_entry, span.t_exit, &mut |_, a, b| {
                push_range(ranges, first, &span, g.dt, a, b);
            });
            rw.first = first as u32;
            rw.len = (work.ranges.len() - first) as u32;
            work.segments += rw.len as u64;
        }
    }

    /// The frustum of the pixel rectangle `r` = [x0, y0, x1, y1): its corner rays lie
    /// [`MARGIN_PX`] outside the outermost pixel centres, so rounding cannot put a pixel
    /// ray outside it.
    fn rect_frustum(&self, r: [u32; 4]) -> Frustum {
        let g = &self.geo;
        let m = MARGIN_PX;
        let (xa, ya) = (r[0] as f64 + 0.5 - m, r[1] as f64 + 0.5 - m);
        let (xb, yb) = (r[2] as f64 - 0.5 + m, r[3] as f64 - 0.5 + m);
        Frustum::new(
            [
                g.ray_at(xa, ya),
                g.ray_at(xb, ya),
                g.ray_at(xb, yb),
                g.ray_at(xa, yb),
            ],
            g.orthographic,
        )
    }

    /// The tiles' side in pixels (tiles at the image's right and bottom edges are cut).
    pub fn tile_side(&self) -> u32 {
        self.tile_side
    }

    /// Boxes the frustum scheme projected this frame (0 before any producer needed them).
    pub fn footprints(&self) -> u64 {
        self.bins.built().map_or(0, |b| b.footprints as u64)
    }

    /// The frustum scheme's candidates (built on first use).
    fn bins(&self) -> &Bins {
        self.bins.get(&self.geo, &self.tiles, self.tile_side)
    }

    /// Conservative approximation: the occupied leaves that may meet the rays of the
    /// subtile `r` = [x0, y0, x1, y1) of tile `work` (see [`Bins`]), by depth, in
    /// `scratch.footprints`, and which of them each pixel sees in `scratch.coverage`;
    /// marks their refining bits.
    fn frustum(&self, work: &mut TileWork, scratch: &mut Scratch, sub: usize, r: [u32; 4]) {
        let g = &self.geo;
        let bins = self.bins();
        work.frusta += 1;
        scratch.intervals.clear();
        scratch.footprints.clear();
        let footprints = &mut scratch.footprints;
        let mut table = self.hash.as_ref().map(|_| &mut work.tables[sub]);
        let mut mark = |cell| {
            if let (Some(h), Some(t)) = (&self.hash, table.as_deref_mut()) {
                g.mark(h, t, cell);
            }
        };
        for f in bins.of_tile(work.index) {
            if f.overlaps(r) {
                footprints.push(*f);
                f.cells().for_each(&mut mark);
            }
        }
        if !bins.straddling.is_empty() {
            let frustum = self.rect_frustum(r);
            for (f, [lo, hi]) in &bins.straddling {
                if frustum.meets(*lo, *hi) {
                    footprints.push(*f);
                    f.cells().for_each(&mut mark);
                }
            }
        }
        if bins.straddling.is_empty() {
            // Filtered from the tile's list, which is by depth already.
            debug_assert!(footprints.is_sorted_by(|a, b| a.depth.0 <= b.depth.0));
        } else {
            footprints.sort_unstable_by(|a, b| a.depth.0.total_cmp(&b.depth.0));
        }
        scratch.coverage.clear();
        if r[2] - r[0] <= coverage::SIDE && r[3] - r[1] <= coverage::SIDE {
            let clip = |p: [u32; 2], lo: u32, hi: u32| [p[0].max(lo) - lo, p[1].min(hi - 1) - lo];
            for chunk in scratch.footprints.chunks(64) {
                scratch.coverage.push(Coverage::new(
                    chunk
                        .iter()
                        .map(|f| (clip(f.px, r[0], r[2]), clip(f.py, r[1], r[3]))),
                ));
            }
        }
    }

    /// The paper's corner rays of a tile: every k-th ray from the tile's corner.
    fn corner_rays(&self, work: &mut TileWork, scratch: &mut Scratch, sx: u32, sy: u32) {
        let tile = work.tile.expect("set");
        let g = &self.geo;
        let k = self.k.k;
        let n = ((sx + 1) * (sy + 1)) as usize;
        scratch.corners.resize_with(n, Vec::new);
        scratch.corner_hit.resize(n, false);
        if let Some(h) = &self.hash {
            scratch
                .corner_tables
                .resize_with(n, || BitTable::new(h.bits));
        }
        for cy in 0..=sy {
            for cx in 0..=sx {
                let i = (cx + (sx + 1) * cy) as usize;
                let x = (tile.x0 + cx * k) as f64 + 0.5;
                let y = (tile.y0 + cy * k) as f64 + 0.5;
                let ray = g.ray_at(x, y);
                scratch.corners[i].clear();
                let table = match &self.hash {
                    Some(_) => {
                        scratch.corner_tables[i].clear();
                        Some(&mut scratch.corner_tables[i])
                    }
                    None => None,
                };
                scratch.corner_hit[i] =
                    g.corner_ray(&ray, self.hash.as_ref(), &mut scratch.corners[i], table);
                work.rays_traversed += 1;
            }
        }
    }

    /// The refining filter of a ray, if any.
    #[inline]
    pub fn filter<'w>(&'w self, work: &'w TileWork, r: &RayWork) -> Option<LeafFilter<'w>> {
        match (&self.hash, r.table) {
            (Some(hash), t) if t != NO_TABLE => Some(LeafFilter {
                hash,
                bits: &work.tables[t as usize],
                leaf_size: self.leaf_size,
            }),
            _ => None,
        }
    }
}

/// Counters of one consumer.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counters {
    pub samples_evaluated: u64,
    pub samples_skipped: u64,
    pub samples_skipped_by_blocks: u64,
    pub rays_terminated_early: u64,
}

/// Renders a produced tile: premultiplied RGBA, row-major over the tile.
pub fn consume(
    plan: &FramePlan,
    kernel: &KernelContext,
    work: &TileWork,
    out: &mut Vec<[f32; 4]>,
    c: &mut Counters,
) {
    out.clear();
    // Without refining filters (and per-call timing) the rays go to the kernel as one run.
    if plan.hash.is_none() && !cfg!(feature = "ray-cycles") {
        let rays = work.rays.iter().map(|r| match (&r.span, r.len > 0) {
            (Some(span), true) => Some((&r.ray, span, work.ranges_of(r))),
            _ => None,
        });
        kernel.render_rays(rays, |res| {
            c.samples_evaluated += res.samples_evaluated as u64;
            c.samples_skipped += res.samples_skipped as u64;
            c.samples_skipped_by_blocks += res.samples_skipped_by_blocks as u64;
            c.rays_terminated_early += res.terminated_early as u64;
            out.push(res.rgba);
        });
        return;
    }
    for r in &work.rays {
        let (Some(span), true) = (r.span, r.len > 0) else {
            out.push([0.0; 4]);
            continue;
        };
        let filter = plan.filter(work, r);
        let t0 = super::ray_cycles::start();
        let res = kernel.render_ray(&r.ray, &span, work.ranges_of(r), filter.as_ref());
        super::ray_cycles::record(
            t0,
            res.samples_evaluated,
            res.samples_skipped_by_blocks,
            r.len,
        );
        c.samples_evaluated += res.samples_evaluated as u64;
        c.samples_skipped += res.samples_skipped as u64;
        c.samples_skipped_by_blocks += res.samples_skipped_by_blocks as u64;
        c.rays_terminated_early += res.terminated_early as u64;
        out.push(res.rgba);
    }
}
