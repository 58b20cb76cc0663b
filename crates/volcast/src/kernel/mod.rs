//! The consumer's per-ray kernel: given a ray's fixed sample grid and the sample-index
//! ranges worth evaluating, interpolate, classify, shade and composite them.
//!
//! One f32 kernel in three code paths chosen once per frame ([`SimdLevel`]): AVX-512
//! (16 samples at once), AVX2 (8) and a portable scalar loop. Each path reads the voxels
//! in their native type through a [`VolumeLayout`] (linear or bricked), classifies with
//! [`ClassificationTable::entries_f32`], shades like [`crate::shading::Lighting::shade`]
//! and composites front to back; with early termination off it matches
//! [`crate::engine::reference`] to well within one 8-bit level.
//!
//! Samples are taken W at a time from the ranges (a batch may span several ranges; the
//! order along the ray is kept). A batch's first position is computed in f64 from the
//! shared ray setup, the others step from it in f32. On AVX-512 a batch starts within
//! one range, and the lanes that pass the block mask (and the short ends of ranges) are
//! packed into full batches before any voxel is fetched.

use std::ops::Range;
use std::sync::{Arc, OnceLock};

use crate::camera::Ray;
use crate::classify::ClassificationTable;
use crate::options::{RenderOptions, TableLookup};
use crate::ray::{clipped_samples, index_point, RaySpan};
use crate::refine::{BitTable, LeafHash, HASH_PRIME};
use crate::scene::{Mode, Scene};
use crate::shading::MIN_GRADIENT;
use crate::transfer::LUT_SIZE;

#[cfg(target_arch = "x86_64")]
#[macro_use]
mod builds;
#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
pub mod blocks;
pub mod huge_pages;
pub mod layout;
mod modes;
mod scalar;
mod simd;

pub use blocks::BlockMask;
pub use layout::VolumeLayout;
pub use simd::{available_levels, detect_best, resolve, SimdLevel};

/// Which refining table a ray consults: skip samples whose leaf's slot is unset.
pub struct LeafFilter<'a> {
    pub hash: &'a LeafHash,
    pub bits: &'a BitTable,
    pub leaf_size: usize,
}

/// What one ray produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RayResult {
    /// Premultiplied RGBA.
    pub rgba: [f32; 4],
    pub samples_evaluated: u32,
    pub samples_skipped: u32,
    /// Samples dropped by the block mask (empty 4³ blocks inside occupied leaves).
    pub samples_skipped_by_blocks: u32,
    pub terminated_early: bool,
}

/// Gradient shading in single precision: the constants of `Lighting` and a table of
/// `c^shininess` over `c ∈ [0, 1]` (linearly interpolated; error below 1e-5).
#[derive(Debug, Clone)]
pub(crate) struct LightF32 {
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub pow: Vec<f32>,
    /// `c · pow_scale` is the table position of `c`.
    pub pow_scale: f32,
    pub min_gradient: f32,
    /// The shininess when it is a whole number from 1 to 1024: then the SIMD path
    /// raises to it by repeated squaring (a few multiplies, no table gathers).
    pub whole_shininess: Option<u32>,
}

impl LightF32 {
    fn new(l: &crate::shading::Lighting) -> LightF32 {
        // Interpolation error ≈ s²h²/8 with h the table step: keep it below 1e-5.
        let s = l.shininess.abs().max(1.0);
        let n = ((s / 0.009).ceil() as usize)
            .next_power_of_two()
            .clamp(1024, 1 << 16);
        let pow: Vec<f32> = (0..=n)
            .map(|i| (i as f64 / n as f64).powf(l.shininess) as f32)
            .chain(std::iter::once(1.0))
            .collect();
        LightF32 {
            ambient: l.ambient as f32,
            diffuse: l.diffuse as f32,
            specular: l.specular as f32,
            pow,
            pow_scale: n as f32,
            min_gradient: MIN_GRADIENT as f32,
            whole_shininess: (l.shininess.fract() == 0.0 && (1.0..=1024.0).contains(&l.shininess))
                .then_some(l.shininess as u32),
        }
    }

    /// `c^shininess` from the table (c in [0, 1]).
    #[inline(always)]
    pub fn pow(&self, c: f32) -> f32 {
        let x = (c * self.pow_scale).clamp(0.0, self.pow_scale);
        let i = (x as usize).min(self.pow.len() - 3);
        let w = x - i as f32;
        let (a, b) = (self.pow[i], self.pow[i + 1]);
        a + (b - a) * w
    }
}

/// `c^e` for a whole `e ≥ 1`, `mul` being a SIMD path's product. The usual exponents
/// get straight-line products (the compiler unrolls a constant exponent); others take
/// the loop. A loop on the exponent cost 5–9 % of a shaded frame on foot: its
/// branches and its serial products sit in every batch.
#[inline(always)]
pub(crate) fn pow_whole<V: Copy>(c: V, e: u32, mul: impl Fn(V, V) -> V) -> V {
    macro_rules! fixed {
        ($($n:literal)*) => {
            match e {
                $($n => square_and_multiply(c, $n, &mul),)*
                _ => square_and_multiply(c, e, &mul),
            }
        };
    }
    fixed!(1 2 3 4 5 6 8 10 12 16 20 24 25 30 32 40 48 50 60 64 80 96 100 128)
}

/// `c^e` (`e ≥ 1`) by repeated squaring.
#[inline(always)]
fn square_and_multiply<V: Copy>(c: V, e: u32, mul: &impl Fn(V, V) -> V) -> V {
    let mut base = c;
    let mut e = e;
    while e & 1 == 0 {
        base = mul(base, base);
        e >>= 1;
    }
    let mut acc = base;
    e >>= 1;
    while e > 0 {
        base = mul(base, base);
        if e & 1 == 1 {
            acc = mul(acc, base);
        }
        e >>= 1;
    }
    acc
}

/// The per-frame constants every code path reads.
pub(crate) struct Shared {
    pub mode: Mode,
    /// Table position of a value: `(v - lo) * scale`, clamped to `[0, LUT_SIZE - 1]`.
    pub lo: f32,
    pub scale: f32,
    /// Red, green, blue and step-corrected opacity, one array each (`LUT_SIZE` + 1).
    pub chan: Arc<[Vec<f32>; 4]>,
    /// The colour channels packed 10-10-10 bits (`r | g << 10 | b << 20`, units of
    /// 1/1023) for the SIMD paths: one 64-bit gather fetches entries `i` and `i + 1`.
    /// The quantisation moves a composited channel by at most 0.5/1023.
    pub rgb10: Arc<Vec<u32>>,
    /// Opacity (f32 bits) and `rgb10` side by side per entry: one 16-byte load reads
    /// entries `i` and `i + 1` of both, where gathers are emulated by loads, and one
    /// 8-byte load (or 64-bit gather) entry `i` for the nearest lookup.
    pub alpha_rgb10: Arc<Vec<[u32; 2]>>,
    /// Classify by the entry nearest a value's table position instead of interpolating
    /// (`RenderOptions::table_lookup`).
    pub nearest: bool,
    pub light: Option<Arc<LightF32>>,
    /// Stop once the transmittance falls to this (`1 − threshold`).
    pub t_min: Option<f32>,
    pub prefetch: bool,
    /// The AVX2 path fetches by scalar loads, not gather instructions
    /// (`RenderOptions::gathers`).
    pub loads: bool,
    /// DVR batches after one the block mask kept whole that skip its test
    /// ([`blocks::TRUSTED_AFTER_FULL`], or 0 with `RenderOptions::block_trust` off).
    pub trust_after_full: u32,
    /// `1 / (2 · spacing)` per axis: central differences to model units.
    pub grad_scale: [f32; 3],
    pub inv_spacing: crate::math::Vec3,
    pub dt: f64,
    /// Empty 4³ blocks to drop before fetching voxels (DVR and MIP).
    pub blocks: Option<std::sync::Arc<BlockMask>>,
    /// Isosurfaces: the SIMD paths hand back the first sample whose single-precision
    /// value reaches this, a bound below the iso value by more than single precision
    /// can err ([`iso_floor`]); the double-precision value then decides.
    pub iso_floor: f32,
}

/// A value below `iso` by more than the single-precision paths can misjudge a sample:
/// positions err by a few units in the last place of the largest coordinate (a value
/// changes by at most the volume's range per voxel along each axis), the arithmetic by
/// a few units in the last place of the values.
fn iso_floor(volume: &crate::volume::Volume, iso: f64) -> f32 {
    let (lo, hi) = volume.value_range();
    let largest = volume.dims().into_iter().max().unwrap_or(1) as f64;
    let position_err = (largest + 16.0) * 2f64.powi(-21) + 1e-5;
    let value_err = (lo.abs() + hi.abs() + iso.abs()) * 2f64.powi(-20);
    (iso - 3.0 * (hi - lo) * position_err - value_err) as f32
}

/// Per-axis hash tables of a [`LeafFilter`]: the slot of the sample with cell
/// `(i, j, k)` is `((hx[i] + hy[j] + hz[k]) mod P) & mask`.
pub(crate) struct FilterTables {
    key: (LeafHash, usize),
    pub h: [Vec<u32>; 3],
    pub mask: u32,
    /// `log2(leaf_size)` when the leaf size is a power of two.
    pub leaf_shift: Option<u32>,
}

impl FilterTables {
    fn new(hash: &LeafHash, leaf_size: usize, dims: [usize; 3]) -> FilterTables {
        let axis = |n: usize, m: u64| -> Vec<u32> {
            let cells = n.saturating_sub(1).max(1);
            (0..cells)
                .map(|c| ((m * (c / leaf_size) as u64) % HASH_PRIME) as u32)
                .collect()
        };
        FilterTables {
            key: (*hash, leaf_size),
            h: [
                axis(dims[0], hash.a),
                axis(dims[1], hash.b),
                axis(dims[2], hash.c),
            ],
            mask: ((1u64 << hash.bits) - 1) as u32,
            leaf_shift: leaf_size
                .is_power_of_two()
                .then(|| leaf_size.trailing_zeros()),
        }
    }

    /// Slot of the cell with lower corner `(i, j, k)`; equals `hash.slot(leaf_of(..))`.
    #[inline(always)]
    pub fn slot(&self, i: usize, j: usize, k: usize) -> u32 {
        let p = HASH_PRIME as u32;
        let mut s = self.h[0][i] + self.h[1][j];
        if s >= p {
            s -= p;
        }
        s += self.h[2][k];
        if s >= p {
            s -= p;
        }
        s & self.mask
    }
}

/// A filter ready for the code paths: its tables and the bit words.
pub(crate) struct Filter<'f> {
    pub tables: &'f FilterTables,
    /// The bit table as 32-bit words (slot `s` at bit `s % 32` of word `s / 32`).
    pub words: &'f [u32],
}

impl Filter<'_> {
    #[inline(always)]
    pub fn keeps(&self, i: usize, j: usize, k: usize) -> bool {
        let s = self.tables.slot(i, j, k) as usize;
        self.words[s >> 5] >> (s & 31) & 1 != 0
    }
}

fn words32(bits: &BitTable) -> &[u32] {
    let w = bits.words();
    // SAFETY: u64 words reinterpreted as twice as many u32 (alignment 8 ≥ 4). On a
    // little-endian target slot s lands at bit s % 32 of u32 word s / 32.
    let w32 = unsafe { std::slice::from_raw_parts(w.as_ptr() as *const u32, w.len() * 2) };
    if cfg!(target_endian = "little") {
        w32
    } else {
        // Big-endian targets are unsupported for the u32 view; `render_ray` uses the
        // scalar path with `BitTable::get` there (see `Filter` construction).
        &[]
    }
}

/// The samples of a ray, in order: the sample indices of its ranges clipped to the span.
pub(crate) struct Indices<'r> {
    ranges: &'r [Range<u32>],
    next: usize,
    cur: u32,
    end: u32,
    limit: u32,
}

impl<'r> Indices<'r> {
    pub fn new(ranges: &'r [Range<u32>], count: usize) -> Indices<'r> {
        Indices {
            ranges,
            next: 0,
            cur: 0,
            end: 0,
            limit: count.min(u32::MAX as usize) as u32,
        }
    }

    fn next_range(&mut self) -> bool {
        while self.next < self.ranges.len() {
            let r = &self.ranges[self.next];
            self.next += 1;
            // Ranges are sorted and disjoint; clipping to the cursor keeps any other
            // input in order without repeating a sample.
            let (s, e) = (r.start.max(self.cur), r.end.min(self.limit));
            if s < e {
                self.cur = s;
                self.end = e;
                return true;
            }
        }
        false
    }

    /// Writes the next up to `buf.len()` sample indices; returns how many.
    #[inline(always)]
    pub fn fill(&mut self, buf: &mut [u32]) -> usize {
        let w = buf.len();
        let mut n = 0;
        while n < w {
            if self.cur >= self.end && !self.next_range() {
                break;
            }
            let take = ((self.end - self.cur) as usize).min(w - n);
            for (k, slot) in buf[n..n + take].iter_mut().enumerate() {
                *slot = self.cur + k as u32;
            }
            n += take;
            self.cur += take as u32;
        }
        n
    }

    /// The first of the next `w` samples when they are consecutive (one range holds
    /// them all), handing them out; `None` leaves the cursor for [`Indices::fill`].
    #[inline(always)]
    pub fn run_of(&mut self, w: u32) -> Option<u32> {
        if self.cur >= self.end && !self.next_range() {
            return None;
        }
        (self.end - self.cur >= w).then(|| {
            let first = self.cur;
            self.cur += w;
            first
        })
    }

    /// What is left of the current range (fewer than [`Indices::run_of`] asked for), or
    /// the next range's first samples: `(first, count)`, handing them out; `None` at the end.
    #[inline(always)]
    pub fn rest_of_range(&mut self, w: u32) -> Option<(u32, u32)> {
        if self.cur >= self.end && !self.next_range() {
            return None;
        }
        let first = self.cur;
        let n = (self.end - first).min(w);
        self.cur += n;
        Some((first, n))
    }

    /// The sample index `ahead` samples after the last one handed out (for prefetch).
    #[inline]
    pub fn peek(&self, ahead: u32) -> Option<u32> {
        let left = self.end.saturating_sub(self.cur);
        if ahead < left {
            return Some(self.cur + ahead);
        }
        let mut ahead = ahead - left;
        for r in &self.ranges[self.next..] {
            let (s, e) = (r.start, r.end.min(self.limit));
            if s >= e {
                continue;
            }
            if ahead < e - s {
                return Some(s + ahead);
            }
            ahead -= e - s;
        }
        None
    }
}

/// Per-ray constants.
pub(crate) struct RaySetup<'r> {
    pub ray: &'r Ray,
    pub span: &'r RaySpan,
    /// Index-space step between samples.
    pub d: [f32; 3],
    /// Towards the eye (model space, unit).
    pub to_eye: [f32; 3],
}

impl RaySetup<'_> {
    /// Index-space position of sample `i`, in double precision as every engine has it.
    #[inline(always)]
    pub fn point(&self, sh: &Shared, i: u32) -> [f64; 3] {
        let p = index_point(self.ray, self.span.t(i as usize, sh.dt), sh.inv_spacing);
        [p.x, p.y, p.z]
    }
}

enum LayoutHold<'a> {
    Owned(VolumeLayout),
    Borrowed(&'a VolumeLayout),
}

/// The kernel's tables for one classification (transfer function, value range, step)
/// and lighting. Building them takes a few hundred microseconds (thousands of `powf`), a
/// noticeable part of a small frame, so a [`crate::Renderer`] keeps them between frames
/// that share a classification: [`KernelContext::tables`] hands them out and
/// [`KernelContext::with_tables`] takes them back.
#[derive(Clone)]
pub struct KernelTables {
    /// What they were built from: transfer function, value range, step, lighting.
    tf: crate::transfer::TransferFunction,
    range: (f64, f64),
    step_voxels: f64,
    lighting: Option<crate::Lighting>,
    table: Arc<ClassificationTable>,
    chan: Arc<[Vec<f32>; 4]>,
    rgb10: Arc<Vec<u32>>,
    alpha_rgb10: Arc<Vec<[u32; 2]>>,
    light: Option<Arc<LightF32>>,
}

impl KernelTables {
    fn build(scene: &Scene) -> KernelTables {
        let table =
            ClassificationTable::new(&scene.tf, scene.volume.value_range(), scene.step_voxels);
        let mut chan: [Vec<f32>; 4] = Default::default();
        for (c, ch) in chan.iter_mut().enumerate() {
            ch.extend(table.entries_f32.iter().map(|e| e[c]));
            ch.push(*ch.last().unwrap_or(&0.0));
        }
        let rgb10: Vec<u32> = (0..=LUT_SIZE)
            .map(|i| {
                let q = |c: usize| (chan[c][i].clamp(0.0, 1.0) * 1023.0).round() as u32;
                q(0) | q(1) << 10 | q(2) << 20
            })
            .collect();
        let alpha_rgb10 = (0..=LUT_SIZE)
            .map(|i| [chan[3][i].to_bits(), rgb10[i]])
            .collect();
        KernelTables {
            tf: scene.tf.clone(),
            range: scene.volume.value_range(),
            step_voxels: scene.step_voxels,
            lighting: scene.lighting,
            table: Arc::new(table),
            chan: Arc::new(chan),
            rgb10: Arc::new(rgb10),
            alpha_rgb10: Arc::new(alpha_rgb10),
            light: scene.lighting.as_ref().map(|l| Arc::new(LightF32::new(l))),
        }
    }

    /// Whether these tables are the ones `scene` needs.
    pub fn fits(&self, scene: &Scene) -> bool {
        // Compared in place: no copy of the transfer function per frame.
        self.tf == scene.tf
            && self.range == scene.volume.value_range()
            && self.step_voxels == scene.step_voxels
            && self.lighting == scene.lighting
    }
}

/// Per-frame state of the kernel: the classification table, the layout, the code path.
pub struct KernelContext<'a> {
    scene: &'a Scene,
    tables: KernelTables,
    shared: Shared,
    layout: LayoutHold<'a>,
    level: SimdLevel,
    simd_name: &'static str,
    filter_cache: OnceLock<FilterTables>,
}

impl<'a> KernelContext<'a> {
    /// A context on the volume's own (linear) array: cheap, no copy. For bricks build a
    /// [`VolumeLayout`] once and use [`KernelContext::with_layout`].
    pub fn new(scene: &'a Scene, options: &RenderOptions) -> KernelContext<'a> {
        let layout = VolumeLayout::linear(scene.volume.clone());
        KernelContext::build(scene, options, LayoutHold::Owned(layout), None)
    }

    /// A context reading `layout` (built once per volume and reused across frames). A
    /// layout of another volume is not used: the context falls back to the linear one.
    pub fn with_layout(
        scene: &'a Scene,
        options: &RenderOptions,
        layout: &'a VolumeLayout,
    ) -> KernelContext<'a> {
        KernelContext::with_tables(scene, options, layout, None)
    }

    /// [`KernelContext::with_layout`] reusing `tables` from an earlier context when they
    /// fit this scene (else they are rebuilt).
    pub fn with_tables(
        scene: &'a Scene,
        options: &RenderOptions,
        layout: &'a VolumeLayout,
        tables: Option<KernelTables>,
    ) -> KernelContext<'a> {
        let hold = if layout.is_for(&scene.volume) {
            LayoutHold::Borrowed(layout)
        } else {
            LayoutHold::Owned(VolumeLayout::linear(scene.volume.clone()))
        };
        KernelContext::build(scene, options, hold, tables)
    }

    /// The tables of this context, for [`KernelContext::with_tables`].
    pub fn tables(&self) -> KernelTables {
        self.tables.clone()
    }

    fn build(
        scene: &'a Scene,
        options: &RenderOptions,
        layout: LayoutHold<'a>,
        tables: Option<KernelTables>,
    ) -> KernelContext<'a> {
        let volume = &*scene.volume;
        let tables = tables
            .filter(|t| t.fits(scene))
            .unwrap_or_else(|| KernelTables::build(scene));
        let table = &tables.table;
        let spacing = volume.spacing();
        let inv = crate::math::Vec3::new(1.0 / spacing[0], 1.0 / spacing[1], 1.0 / spacing[2]);
        let shared = Shared {
            mode: scene.mode,
            lo: table.lo as f32,
            scale: table.scale() as f32,
            rgb10: tables.rgb10.clone(),
            alpha_rgb10: tables.alpha_rgb10.clone(),
            nearest: options.table_lookup == TableLookup::Nearest,
            chan: tables.chan.clone(),
            light: tables.light.clone(),
            t_min: options.early_termination.map(|t| (1.0 - t) as f32),
            prefetch: options.prefetch,
            loads: options.gathers.loads(),
            trust_after_full: if options.block_trust {
                blocks::TRUSTED_AFTER_FULL
            } else {
                0
            },
            grad_scale: [
                (0.5 / spacing[0]) as f32,
                (0.5 / spacing[1]) as f32,
                (0.5 / spacing[2]) as f32,
            ],
            inv_spacing: inv,
            dt: scene.step(),
            blocks: None,
            iso_floor: match scene.mode {
                Mode::Isosurface { value } => iso_floor(volume, value),
                _ => f32::NEG_INFINITY,
            },
        };
        let (mut level, mut simd_name) = simd::choose(options.simd);
        let view_ok = match &layout {
            LayoutHold::Owned(l) => l.view().simd_ok,
            LayoutHold::Borrowed(l) => l.view().simd_ok,
        };
        if level != SimdLevel::Scalar && (!view_ok || cfg!(target_endian = "big")) {
            level = SimdLevel::Scalar;
            simd_name = "scalar (volume too large for 32-bit SIMD offsets)";
        }
        KernelContext {
            scene,
            tables,
            shared,
            layout,
            level,
            simd_name,
            filter_cache: OnceLock::new(),
        }
    }

    /// Uses `mask` (classified for this scene, on this volume's grid) to drop samples
    /// in empty blocks. The caller guarantees both; a mask of another grid is ignored.
    pub fn with_blocks(mut self, mask: Option<std::sync::Arc<BlockMask>>) -> Self {
        let want = self.scene.volume.dims().map(|n| {
            if n <= 1 {
                1
            } else {
                (n - 1).div_ceil(blocks::BLOCK_SIZE)
            }
        });
        self.shared.blocks = mask.filter(|m| m.blocks == want);
        self
    }

    /// The block mask's boxes of kept sub-blocks per leaf, when `occ` has the 8³ leaves
    /// they describe (see [`crate::producer::Geometry::tight`]).
    pub fn leaf_boxes_for(&self, occ: &crate::octree::Occupancy) -> Option<&[blocks::LeafBox]> {
        let m = self.shared.blocks.as_ref()?;
        (occ.leaf_size == 2 * blocks::BLOCK_SIZE && m.leaves8() == occ.leaves)
            .then_some(m.leaf_boxes.as_slice())
    }

    pub fn table(&self) -> &ClassificationTable {
        &self.tables.table
    }

    /// Name of the code path that runs (for the stats): "avx512", "avx2" or "scalar",
    /// with a note when the requested level was not available.
    pub fn simd_name(&self) -> &'static str {
        self.simd_name
    }

    /// The code path that runs.
    pub fn simd_level(&self) -> SimdLevel {
        self.level
    }

    /// "linear" or "bricked-B".
    pub fn layout_name(&self) -> String {
        self.layout().name()
    }

    fn layout(&self) -> &VolumeLayout {
        match &self.layout {
            LayoutHold::Owned(l) => l,
            LayoutHold::Borrowed(l) => l,
        }
    }

    /// Renders one model-space ray over `ranges` (sorted, disjoint sample-index ranges
    /// within `0..span.count`).
    pub fn render_ray(
        &self,
        ray: &Ray,
        span: &RaySpan,
        ranges: &[Range<u32>],
        filter: Option<&LeafFilter>,
    ) -> RayResult {
        // Crop box and clipping plane keep one interval of the ray's samples.
        let clipped: Vec<Range<u32>>;
        let mut first_sample = 0u32;
        let ranges = if self.scene.clip.is_none() {
            ranges
        } else {
            let keep = clipped_samples(
                &self.scene.volume,
                &self.scene.clip,
                ray,
                span,
                self.shared.dt,
            );
            let (a, b) = (keep.start as u32, keep.end as u32);
            first_sample = a;
            clipped = ranges
                .iter()
                .map(|r| r.start.max(a)..r.end.min(b))
                .filter(|r| r.start < r.end)
                .collect();
            &clipped
        };
        // MinIP and average read every sample of the ranges, isosurfaces up to the first
        // crossing: the SIMD paths run them (without the block mask or early
        // termination); on the scalar level they take the double-precision path.
        let simd_projection = matches!(
            self.scene.mode,
            Mode::MinIp | Mode::Average | Mode::Isosurface { .. }
        ) && self.level != SimdLevel::Scalar;
        if !matches!(self.scene.mode, Mode::Dvr | Mode::Mip) && !simd_projection {
            return modes::render(
                self.scene,
                &self.tables.table,
                ray,
                span,
                ranges,
                first_sample,
            );
        }
        let view = self.layout().view();
        let local;
        let filter = match filter {
            None => None,
            Some(f) => {
                let key = (*f.hash, f.leaf_size);
                let dims = view.dims;
                let cached = self
                    .filter_cache
                    .get_or_init(|| FilterTables::new(f.hash, f.leaf_size, dims));
                let tables = if cached.key == key {
                    cached
                } else {
                    local = FilterTables::new(f.hash, f.leaf_size, dims);
                    &local
                };
                Some(Filter {
                    tables,
                    words: words32(f.bits),
                })
            }
        };
        let setup = self.setup(ray, span);
        let path = |ranges: &[Range<u32>]| match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level was chosen only after the CPU reported these features.
            SimdLevel::Avx512 => unsafe {
                avx512::render(&self.shared, &view, &setup, ranges, filter.as_ref())
            },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            SimdLevel::Avx2 => unsafe {
                avx2::render(&self.shared, &view, &setup, ranges, filter.as_ref())
            },
            _ => scalar::render(&self.shared, &view, &setup, ranges, filter.as_ref()),
        };
        if let Mode::Isosurface { value } = self.scene.mode {
            return self.isosurface(ray, span, ranges, first_sample, value, path);
        }
        self.finish(path(ranges))
    }

    /// An isosurface on a SIMD path: it proposes the first sample of a batch that may
    /// reach the value (single precision, with a margin); from there to the batch's end
    /// the double-precision values decide, in order, and without a hit the search goes
    /// on after the batch. So the hit, and the pixel, are the double-precision path's
    /// own, and samples lingering within the margin cost at most one double-precision
    /// value each.
    fn isosurface(
        &self,
        ray: &Ray,
        span: &RaySpan,
        ranges: &[Range<u32>],
        first_sample: u32,
        iso: f64,
        path: impl Fn(&[Range<u32>]) -> Raw,
    ) -> RayResult {
        let mut evaluated = 0;
        let mut after: Option<Vec<Range<u32>>> = None;
        let hit = loop {
            let current = after.as_deref().unwrap_or(ranges);
            let raw = path(current);
            evaluated += raw.evaluated;
            let Some(i) = raw.first else { break None };
            let end = raw.batch_end;
            let confirmed = current
                .iter()
                .flat_map(|r| r.start.max(i)..r.end.min(end))
                .find(|&s| modes::reaches(self.scene, ray, span, s, iso));
            if confirmed.is_some() {
                break confirmed;
            }
            let rest = current
                .iter()
                .filter_map(|r| {
                    let s = r.start.max(end);
                    (s < r.end).then_some(s..r.end)
                })
                .collect();
            after = Some(rest);
        };
        RayResult {
            rgba: modes::iso_result(self.scene, &self.tables.table, ray, span, hit, first_sample),
            samples_evaluated: evaluated,
            ..RayResult::default()
        }
    }

    /// [`KernelContext::render_ray`] for a run of rays (`None`: a pixel without work,
    /// whose result is transparent), without refining filters, handing the results to
    /// `out` in order. Without clipping, in DVR and MIP on AVX-512 and AVX2, the rays
    /// share one set-up of the code path's constants and views: an empty call per ray
    /// had cost 7–12 % of a frame (AVX-512).
    pub fn render_rays<'r>(
        &self,
        rays: impl Iterator<Item = Option<(&'r Ray, &'r RaySpan, &'r [Range<u32>])>>,
        mut out: impl FnMut(RayResult),
    ) {
        #[cfg(target_arch = "x86_64")]
        if matches!(self.level, SimdLevel::Avx512 | SimdLevel::Avx2)
            && self.scene.clip.is_none()
            && matches!(self.scene.mode, Mode::Dvr | Mode::Mip)
        {
            let view = self.layout().view();
            let jobs = rays.map(|r| r.map(|(ray, span, ranges)| (self.setup(ray, span), ranges)));
            let done =
                |raw: Option<Raw>| out(raw.map_or_else(RayResult::default, |r| self.finish(r)));
            // SAFETY: the level was chosen only after the CPU reported these features.
            unsafe {
                match self.level {
                    SimdLevel::Avx512 => avx512::render_rays(&self.shared, &view, jobs, done),
                    _ => avx2::render_rays(&self.shared, &view, jobs, done),
                }
            };
            return;
        }
        for r in rays {
            out(match r {
                Some((ray, span, ranges)) => self.render_ray(ray, span, ranges, None),
                None => RayResult::default(),
            });
        }
    }

    /// The per-ray constants of the code paths.
    fn setup<'r>(&self, ray: &'r Ray, span: &'r RaySpan) -> RaySetup<'r> {
        let dir = ray.dir;
        let inv = self.shared.inv_spacing;
        let dt = self.shared.dt;
        RaySetup {
            ray,
            span,
            d: [
                (dir.x * dt * inv.x) as f32,
                (dir.y * dt * inv.y) as f32,
                (dir.z * dt * inv.z) as f32,
            ],
            to_eye: [-dir.x as f32, -dir.y as f32, -dir.z as f32],
        }
    }

    fn finish(&self, raw: Raw) -> RayResult {
        let rgba = match self.scene.mode {
            Mode::Dvr => [raw.rgb[0], raw.rgb[1], raw.rgb[2], 1.0 - raw.transmittance],
            Mode::Mip | Mode::Isosurface { .. } => {
                let max = (raw.max != f32::NEG_INFINITY).then_some(raw.max as f64);
                self.tables.table.projected_pixel(max)
            }
            Mode::MinIp => {
                let min = (raw.min != f32::INFINITY).then_some(raw.min as f64);
                self.tables.table.projected_pixel(min)
            }
            Mode::Average => {
                let mean = (raw.counted > 0).then(|| raw.sum / raw.counted as f64);
                self.tables.table.projected_pixel(mean)
            }
        };
        RayResult {
            rgba,
            samples_evaluated: raw.evaluated,
            samples_skipped: raw.skipped,
            samples_skipped_by_blocks: raw.block_skipped,
            terminated_early: raw.terminated,
        }
    }
}

/// What a code path hands back for one ray.
pub(crate) struct Raw {
    pub rgb: [f32; 3],
    pub transmittance: f32,
    pub max: f32,
    /// MinIP: the least value; average: the sum of the `counted` values (the samples
    /// that are not NaN, which the projections take as missing data).
    pub min: f32,
    pub sum: f64,
    pub counted: u32,
    /// Isosurfaces: the first sample at or above `Shared::iso_floor`, and the sample
    /// after the last one of its batch.
    pub first: Option<u32>,
    pub batch_end: u32,
    pub evaluated: u32,
    pub skipped: u32,
    pub block_skipped: u32,
    pub terminated: bool,
}

impl Default for Raw {
    fn default() -> Raw {
        Raw {
            rgb: [0.0; 3],
            transmittance: 1.0,
            max: f32::NEG_INFINITY,
            min: f32::INFINITY,
            sum: 0.0,
            counted: 0,
            first: None,
            batch_end: 0,
            evaluated: 0,
            skipped: 0,
            block_skipped: 0,
            terminated: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every whole shininess the SIMD paths accept, the fixed exponents and the loop
    /// alike, against `powi` in double precision.
    #[test]
    fn whole_powers_match_powi() {
        for e in 1..=1024u32 {
            for c in [0.0f32, 0.3, 0.9, 0.999, 1.0] {
                let got = pow_whole(c, e, |a, b| a * b) as f64;
                let want = (c as f64).powi(e as i32);
                assert!(
                    (got - want).abs() <= 1e-6 + 1e-4 * want,
                    "{c}^{e}: {got} against {want}"
                );
            }
        }
    }

    /// The AVX-512 walk: whole runs of 16 where a range holds them, else what is left of
    /// the range. Every sample once, in order, each handout inside one range.
    #[test]
    fn runs_and_range_ends_hand_out_every_sample_once_in_order() {
        let ranges = [0..3, 5..5, 7..40, 41..42, 50..90];
        let mut it = Indices::new(&ranges, 80);
        let mut all = Vec::new();
        loop {
            let (first, n) = match it.run_of(16) {
                Some(f) => (f, 16),
                None => match it.rest_of_range(16) {
                    Some(x) => x,
                    None => break,
                },
            };
            assert!((1..=16).contains(&n));
            assert!(
                ranges
                    .iter()
                    .any(|r| r.start <= first && first + n <= r.end),
                "{first}+{n} leaves its range"
            );
            all.extend(first..first + n);
        }
        let want: Vec<u32> = ranges
            .iter()
            .flat_map(|r| r.clone())
            .filter(|&i| i < 80)
            .collect();
        assert_eq!(all, want);
    }

    #[test]
    fn indices_walk_ranges_in_order_and_clip_to_the_span() {
        let ranges = [0..3, 5..5, 7..12, 20..40];
        let mut it = Indices::new(&ranges, 25);
        let mut buf = [0u32; 4];
        let mut all = Vec::new();
        loop {
            let n = it.fill(&mut buf);
            if n == 0 {
                break;
            }
            all.extend_from_slice(&buf[..n]);
        }
        let want: Vec<u32> = (0..3).chain(7..12).chain(20..25).collect();
        assert_eq!(all, want);
        let mut it = Indices::new(&ranges, 25);
        assert_eq!(it.peek(0), Some(0));
        assert_eq!(it.peek(4), Some(8));
        let n = it.fill(&mut buf);
        assert_eq!(n, 4);
        assert_eq!(it.peek(0), Some(8));
        assert_eq!(it.peek(4), Some(20));
        assert_eq!(it.peek(100), None);
    }

    #[test]
    fn filter_tables_match_the_shared_hash() {
        use crate::math::Vec3;
        use crate::refine::leaf_of;
        let dims = [37, 20, 9];
        for leaf in [2usize, 4, 8] {
            for seed in [1u64, 99] {
                let hash = LeafHash::new(seed, 12);
                let t = FilterTables::new(&hash, leaf, dims);
                for k in 0..8 {
                    for j in 0..19 {
                        for i in 0..36 {
                            let p = Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5);
                            assert_eq!(t.slot(i, j, k), hash.slot(leaf_of(p, dims, leaf)));
                        }
                    }
                }
            }
        }
    }
}
