//! The AVX2 path: 8 samples at once, the same algorithm as the AVX-512 path with
//! vector masks instead of mask registers.

use std::arch::x86_64::*;
use std::ops::Range;

use super::builds::{compositing, F32, FLAT, I16, MIP, SHADED, U16, U8};
use super::layout::{View, VoxelRef};
use super::scalar;
use super::{Filter, Indices, Raw, RaySetup, Shared};
use crate::refine::HASH_PRIME;
use crate::scene::Mode;
use crate::transfer::LUT_SIZE;

const W: usize = 8;
/// Samples ahead of the current batch whose voxels are prefetched.
const PREFETCH_AHEAD: u32 = 4 * W as u32;

/// A batch whose voxels are fetched: lanes, positions, cells, weights, offsets, the early
/// rows (shaded 8-bit batches) and the interpolated values.
type Fetched = (
    __m256i,
    [__m256; 3],
    [__m256i; 3],
    [__m256; 3],
    __m256i,
    Option<[__m256i; 4]>,
    __m256,
);

/// Lane masks are vectors: all ones where active.
type Mask = __m256i;

struct Geo {
    top: [__m256; 3],
    cmax: [__m256i; 3],
    stride_y: __m256i,
    stride_z: __m256i,
    dx: __m256i,
    dy: __m256i,
    dz: __m256i,
    dyz: __m256i,
    /// The same neighbour offsets in voxels, for scalar loads: x, y, z, y + z.
    step: [isize; 4],
    /// Fetch voxels and table entries by scalar loads instead of gather instructions
    /// (cores whose gathers are microcoded: `RenderOptions::gathers`).
    loads: bool,
    tables: Option<[*const u32; 3]>,
    /// Power-of-two bricks: shift, side − 1, and per-axis brick stride and row length.
    shape: Option<(__m128i, __m256i, [__m256i; 3], [__m256i; 3])>,
    /// Power-of-two bricks, per axis: how much further than one row the next brick's
    /// first row after the apron lies (brick stride − side · row; zero in row order).
    jump: [__m256i; 3],
    safe: __m256i,
    check: bool,
    /// Largest offset whose four pair reads stay in the array (`safe` less a row and a
    /// slice): [`voxel_lanes`] clamps every lane to it when `check`.
    loads_max: __m256i,
    /// The offsets from which [`row_lanes`]' reads stay in the array (8-bit data).
    rows: (__m256i, __m256i),
    ptr: *const u8,
    /// The array's length in bytes (for debug checks of the scalar loads).
    bytes: usize,
    /// The block mask's words and its x and x·y tile strides.
    blocks: Option<(*const u32, __m256i, __m256i)>,
}

entry_points!("avx2,fma,popcnt,bmi1");

/// The vector constants of a volume view, and its voxel type.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn geo(sh: &Shared, v: &View) -> (Geo, u8) {
    let (ptr, kind, len) = match v.data {
        VoxelRef::U8(d) => (d.as_ptr(), U8, d.len()),
        VoxelRef::U16(d) => (d.as_ptr() as *const u8, U16, d.len()),
        VoxelRef::I16(d) => (d.as_ptr() as *const u8, I16, d.len()),
        VoxelRef::F32(d) => (d.as_ptr() as *const u8, F32, d.len()),
    };
    let seti = |x: usize| _mm256_set1_epi32(x.min(i32::MAX as usize) as i32);
    let [dx, dy, dz] = v.delta;
    // Rows y − 1 … y + 2 and slices z − 1 … z + 2 of 4-byte reads from one voxel early.
    let rows_lo = dx.max(dy).max(dz);
    let rows_hi = len.saturating_sub(4 + (dy + 2 * dz).max(2 * dy + dz));
    let geo = Geo {
        top: [0, 1, 2].map(|a| _mm256_set1_ps((v.dims[a] - 1) as f32)),
        cmax: [0, 1, 2].map(|a| seti(v.dims[a].saturating_sub(2))),
        stride_y: seti(v.dims[0]),
        stride_z: seti(v.dims[0] * v.dims[1]),
        dx: seti(v.delta[0]),
        dy: seti(v.delta[1]),
        dz: seti(v.delta[2]),
        dyz: seti(v.delta[1] + v.delta[2]),
        step: [
            v.delta[0] as isize,
            v.delta[1] as isize,
            v.delta[2] as isize,
            (v.delta[1] + v.delta[2]) as isize,
        ],
        loads: sh.loads,
        tables: v
            .tables
            .map(|t| [t[0].as_ptr(), t[1].as_ptr(), t[2].as_ptr()]),
        shape: v.shape.map(|b| {
            (
                _mm_cvtsi32_si128(b.shift as i32),
                seti((1usize << b.shift) - 1),
                b.stride.map(seti),
                b.row.map(seti),
            )
        }),
        jump: [0, 1, 2].map(|a| match v.shape {
            Some(b) => _mm256_set1_epi32((b.stride[a] - (b.row[a] << b.shift)) as i32),
            None => _mm256_setzero_si256(),
        }),
        safe: seti(v.pair_safe_max),
        check: v.pair_check,
        loads_max: seti(v.pair_safe_max.saturating_sub(dy + dz)),
        rows: (seti(rows_lo), seti(rows_hi.max(rows_lo))),
        ptr,
        bytes: len * [1, 2, 2, 4][kind as usize],
        blocks: sh.blocks.as_ref().map(|b| {
            (
                b.words().as_ptr(),
                seti(b.tiles[0]),
                seti(b.tiles[0] * b.tiles[1]),
            )
        }),
    };
    (geo, kind)
}

/// MinIP and average intensity over every sample of the ranges, eight at a time;
/// isosurfaces: the first sample at or above `iso_floor` (as the AVX-512 path's
/// `project`).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn project<const K: u8>(
    sh: &Shared,
    v: &View,
    g: &Geo,
    ray: &RaySetup,
    ranges: &[Range<u32>],
) -> Raw {
    if g.loads {
        project_with::<K, true>(sh, v, g, ray, ranges)
    } else {
        project_with::<K, false>(sh, v, g, ray, ranges)
    }
}

/// [`project`] with voxels fetched by scalar loads (`G`) or by gathers.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn project_with<const K: u8, const G: bool>(
    sh: &Shared,
    v: &View,
    g: &Geo,
    ray: &RaySetup,
    ranges: &[Range<u32>],
) -> Raw {
    let mut out = Raw::default();
    let mut it = Indices::new(ranges, ray.span.count);
    let mut idx = [0u32; W];
    let d = ray.d.map(|x| _mm256_set1_ps(x));
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let lanes = _mm256_cvtepi32_ps(iota);
    let minip = sh.mode == Mode::MinIp;
    let iso = matches!(sh.mode, Mode::Isosurface { .. });
    let floor = _mm256_set1_ps(sh.iso_floor);
    let mut least = _mm256_set1_ps(f32::INFINITY);
    // Sums in double precision, four lanes each: a long ray adds thousands of values.
    let mut sum = [_mm256_setzero_pd(); 2];
    loop {
        let (n, base, rel, listed) = match it.run_of(W as u32) {
            Some(first) => (W, first, lanes, false),
            None => {
                let n = it.fill(&mut idx);
                if n == 0 {
                    break;
                }
                let rel = _mm256_cvtepi32_ps(_mm256_sub_epi32(
                    _mm256_loadu_si256(idx.as_ptr() as *const _),
                    _mm256_set1_epi32(idx[0] as i32),
                ));
                (n, idx[0], rel, true)
            }
        };
        let m = _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), iota);
        let b = ray.point(sh, base);
        let p = [0, 1, 2].map(|a| _mm256_fmadd_ps(rel, d[a], _mm256_set1_ps(b[a] as f32)));
        let (cx, fx) = cell(p[0], g.top[0], g.cmax[0]);
        let (cy, fy) = cell(p[1], g.top[1], g.cmax[1]);
        let (cz, fz) = cell(p[2], g.top[2], g.cmax[2]);
        let off = offset::<G>(g, m, [cx, cy, cz]);
        let value = trilinear::<K, G>(g, v, m, off, [fx, fy, fz]);
        out.evaluated += n as u32;
        let on = _mm256_castsi256_ps(m);
        if iso {
            // Ordered: a NaN sample (missing data) never reaches the surface.
            let reach = _mm256_and_ps(on, _mm256_cmp_ps::<_CMP_GE_OQ>(value, floor));
            let reach = _mm256_movemask_ps(reach) as u32;
            if reach != 0 {
                let at = |l: usize| if listed { idx[l] } else { base + l as u32 };
                out.first = Some(at(reach.trailing_zeros() as usize));
                out.batch_end = at(n - 1) + 1;
                break;
            }
        } else if minip {
            // min(value, least) keeps `least` where the value is NaN, as f64::min does.
            least = _mm256_blendv_ps(least, _mm256_min_ps(value, least), on);
        } else {
            // NaN samples are missing data: left out of the sum and the count.
            let valid = _mm256_and_ps(on, _mm256_cmp_ps::<_CMP_ORD_Q>(value, value));
            out.counted += (_mm256_movemask_ps(valid) as u32).count_ones();
            let kept = _mm256_and_ps(value, valid);
            sum[0] = _mm256_add_pd(sum[0], _mm256_cvtps_pd(_mm256_castps256_ps128(kept)));
            sum[1] = _mm256_add_pd(sum[1], _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(kept)));
        }
    }
    out.min = -hmax(_mm256_sub_ps(_mm256_setzero_ps(), least));
    let s = _mm256_add_pd(sum[0], sum[1]);
    let s = _mm_add_pd(_mm256_castpd256_pd128(s), _mm256_extractf128_pd::<1>(s));
    out.sum = _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
    out
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn bits(m: Mask) -> u32 {
    _mm256_movemask_ps(_mm256_castsi256_ps(m)) as u32
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn cell(x: __m256, top: __m256, cmax: __m256i) -> (__m256i, __m256) {
    // max first: a NaN position becomes 0 (and stays inside the volume).
    let xc = _mm256_min_ps(_mm256_max_ps(x, _mm256_setzero_ps()), top);
    // xc ≥ 0, so its truncation is too: no clamp at 0.
    let i = _mm256_min_epi32(_mm256_cvttps_epi32(xc), cmax);
    (i, _mm256_sub_ps(xc, _mm256_cvtepi32_ps(i)))
}

/// The lanes of an index vector, for scalar loads.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn lanes(x: __m256i) -> [u32; W] {
    let mut a = [0u32; W];
    // SAFETY: `a` holds eight i32.
    unsafe { _mm256_storeu_si256(a.as_mut_ptr() as *mut _, x) };
    a
}

/// Eight unaligned 32-bit words at `base + S·ix[l]`, by eight scalar loads.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn load8<const S: usize>(base: *const u8, ix: &[u32; W]) -> __m256i {
    let ld = |l: usize| (base.wrapping_add(ix[l] as usize * S) as *const i32).read_unaligned();
    _mm256_setr_epi32(ld(0), ld(1), ld(2), ld(3), ld(4), ld(5), ld(6), ld(7))
}

/// [`load8`] from four bases at once, lane by lane, so one index at a time is held in
/// a register.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn load8x4<const S: usize>(base: [*const u8; 4], ix: [&[u32; W]; 4]) -> [__m256i; 4] {
    let ld = |k: usize, l: usize| {
        (base[k].wrapping_add(ix[k][l] as usize * S) as *const i32).read_unaligned()
    };
    let mut lo = [0, 1, 2, 3].map(|k| _mm_cvtsi32_si128(ld(k, 0)));
    let mut hi = [0, 1, 2, 3].map(|k| _mm_cvtsi32_si128(ld(k, 4)));
    macro_rules! lane {
        ($l:literal) => {
            for k in 0..4 {
                lo[k] = _mm_insert_epi32::<$l>(lo[k], ld(k, $l));
                hi[k] = _mm_insert_epi32::<$l>(hi[k], ld(k, 4 + $l));
            }
        };
    }
    lane!(1);
    lane!(2);
    lane!(3);
    [0, 1, 2, 3].map(|k| _mm256_set_m128i(hi[k], lo[k]))
}

/// Rows `e` voxels (of `S` bytes) from each lane's offset `ix`: [`load8x4`] from four
/// bases, every read checked to lie in the array in debug builds.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn load_rows<const S: usize>(g: &Geo, e: [isize; 4], ix: &[u32; W]) -> [__m256i; 4] {
    load_rows_from::<S>(g, e, [ix; 4])
}

/// [`load_rows`] with each row's own lane offsets.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn load_rows_from<const S: usize>(
    g: &Geo,
    e: [isize; 4],
    ix: [&[u32; W]; 4],
) -> [__m256i; 4] {
    if cfg!(debug_assertions) {
        for (k, &e) in e.iter().enumerate() {
            for &l in ix[k] {
                let at = (l as isize + e) * S as isize;
                assert!(
                    at >= 0 && at as usize + 4 <= g.bytes,
                    "read at {at} of {}",
                    g.bytes
                );
            }
        }
    }
    load8x4::<S>(bases(g.ptr, e, S as isize), ix)
}

/// Four bases `e` voxels (of `size` bytes) from `p`.
#[inline]
fn bases(p: *const u8, e: [isize; 4], size: isize) -> [*const u8; 4] {
    e.map(|e| p.wrapping_offset(e * size))
}

/// Entries `idx` of a 32-bit table for the lanes of `m` (zero elsewhere), or with
/// `loads` for every lane: callers clamp every lane's index into the table.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn gather_u32(loads: bool, m: Mask, idx: __m256i, table: *const u32) -> __m256i {
    if loads {
        return load8::<4>(table as *const u8, &lanes(idx));
    }
    _mm256_mask_i32gather_epi32::<4>(_mm256_setzero_si256(), table as *const _, idx, m)
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn gather_f32(loads: bool, m: Mask, idx: __m256i, table: *const f32) -> __m256 {
    if loads {
        return _mm256_castsi256_ps(load8::<4>(table as *const u8, &lanes(idx)));
    }
    _mm256_mask_i32gather_ps::<4>(
        _mm256_setzero_ps(),
        table as *const _,
        idx,
        _mm256_castsi256_ps(m),
    )
}

/// Voxel offsets for scalar loads, every lane's own. A lane outside the batch's mask
/// still holds a cell inside the volume (`cell` clamps), so its loads are in bounds —
/// once clamped to `safe` where the last pair could overrun — and their values are
/// never used. Not waiting for the mask takes the block test off the loads' dependency
/// chain: 1.04–1.08 faster on Zen 3 (session 14) than taking the first active lane's
/// offset.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn voxel_lanes(g: &Geo, off: __m256i) -> [u32; W] {
    lanes(if g.check {
        _mm256_min_epi32(off, g.loads_max)
    } else {
        off
    })
}

/// Offsets for [`early_rows`] and the rows of [`differences_u8_linear`], which read one
/// voxel and one row and slice beyond the cell: every lane clamped into `rows` (where
/// all those reads stay in the array). Lanes in the batch already are (those paths serve
/// only cells at least one voxel from every face); the others' values are never used.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn row_lanes(g: &Geo, off: __m256i) -> [u32; W] {
    let (lo, hi) = g.rows;
    lanes(_mm256_min_epi32(_mm256_max_epi32(off, lo), hi))
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn offset<const G: bool>(g: &Geo, m: Mask, c: [__m256i; 3]) -> __m256i {
    if let Some((shift, low, stride, row)) = g.shape {
        let axis = |a: usize| {
            _mm256_add_epi32(
                _mm256_mullo_epi32(_mm256_srl_epi32(c[a], shift), stride[a]),
                _mm256_mullo_epi32(_mm256_and_si256(c[a], low), row[a]),
            )
        };
        return _mm256_add_epi32(axis(0), _mm256_add_epi32(axis(1), axis(2)));
    }
    match g.tables {
        Some(t) => _mm256_add_epi32(
            _mm256_add_epi32(gather_u32(G, m, c[0], t[0]), gather_u32(G, m, c[1], t[1])),
            gather_u32(G, m, c[2], t[2]),
        ),
        None => _mm256_add_epi32(
            c[0],
            _mm256_add_epi32(
                _mm256_mullo_epi32(c[1], g.stride_y),
                _mm256_mullo_epi32(c[2], g.stride_z),
            ),
        ),
    }
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn pair<const K: u8>(g: &Geo, m: Mask, off: __m256i) -> (__m256, __m256) {
    let z = _mm256_setzero_si256();
    match K {
        U8 => unpack::<K>(_mm256_mask_i32gather_epi32::<1>(
            z,
            g.ptr as *const _,
            off,
            m,
        )),
        U16 | I16 => unpack::<K>(_mm256_mask_i32gather_epi32::<2>(
            z,
            g.ptr as *const _,
            off,
            m,
        )),
        _ => {
            let p = g.ptr as *const f32;
            (
                gather_f32(false, m, off, p),
                gather_f32(false, m, _mm256_add_epi32(off, g.dx), p),
            )
        }
    }
}

/// The four [`pair`]s of a cell's corners (rows y, y + 1 at z and z + 1) by scalar
/// loads at the lanes' offsets `ix` (from [`voxel_lanes`]).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn pairs_loads<const K: u8>(g: &Geo, ix: &[u32; W]) -> [(__m256, __m256); 4] {
    let [dx, dy, dz, dyz] = g.step;
    let rows = [0, dy, dz, dyz];
    match K {
        U8 => load_rows::<1>(g, rows, ix).map(|w| unpack::<K>(w)),
        U16 | I16 => load_rows::<2>(g, rows, ix).map(|w| unpack::<K>(w)),
        _ => {
            let a = load_rows::<4>(g, rows, ix);
            let b = load_rows::<4>(g, rows.map(|e| e + dx), ix);
            [0, 1, 2, 3].map(|k| (_mm256_castsi256_ps(a[k]), _mm256_castsi256_ps(b[k])))
        }
    }
}

/// Voxels x and x + 1 from the 32 bits at x (integer types).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn unpack<const K: u8>(w: __m256i) -> (__m256, __m256) {
    match K {
        U8 => {
            let ff = _mm256_set1_epi32(0xFF);
            (
                _mm256_cvtepi32_ps(_mm256_and_si256(w, ff)),
                _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32::<8>(w), ff)),
            )
        }
        U16 => (
            _mm256_cvtepi32_ps(_mm256_and_si256(w, _mm256_set1_epi32(0xFFFF))),
            _mm256_cvtepi32_ps(_mm256_srli_epi32::<16>(w)),
        ),
        _ => (
            _mm256_cvtepi32_ps(_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(w))),
            _mm256_cvtepi32_ps(_mm256_srai_epi32::<16>(w)),
        ),
    }
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn lerp(a: __m256, b: __m256, w: __m256) -> __m256 {
    _mm256_fmadd_ps(_mm256_sub_ps(b, a), w, a)
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn trilinear<const K: u8, const G: bool>(
    g: &Geo,
    v: &View,
    m: Mask,
    off: __m256i,
    f: [__m256; 3],
) -> __m256 {
    trilinear_with::<K, G, true>(g, v, m, off, f)
}

/// [`trilinear`], with 8-bit voxels interpolated along x in fixed point (`FX`, as the
/// values are) or in f32 (as the gradients' samples are: [`differences_u8_linear`]
/// computes them so, and both of `shade`'s paths must agree).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn trilinear_with<const K: u8, const G: bool, const FX: bool>(
    g: &Geo,
    v: &View,
    m: Mask,
    off: __m256i,
    f: [__m256; 3],
) -> __m256 {
    if K != F32 && g.check {
        let last = _mm256_add_epi32(off, g.dyz);
        if bits(_mm256_and_si256(m, _mm256_cmpgt_epi32(last, g.safe))) != 0 {
            return trilinear_cold(v, m, off, f);
        }
    }
    if K == U8 && FX {
        let [_, dy, dz, dyz] = g.step;
        let words = if G {
            load_rows::<1>(g, [0, dy, dz, dyz], &voxel_lanes(g, off))
        } else {
            let at = |e: __m256i| _mm256_add_epi32(off, e);
            [off, at(g.dy), at(g.dz), at(g.dyz)].map(|o| {
                _mm256_mask_i32gather_epi32::<1>(_mm256_setzero_si256(), g.ptr as *const _, o, m)
            })
        };
        return trilinear_u8_words::<0>(words, f);
    }
    let ((a0, a1), (b0, b1), (c0, c1), (d0, d1)) = if G {
        let [a, b, c, d] = pairs_loads::<K>(g, &voxel_lanes(g, off));
        (a, b, c, d)
    } else {
        (
            pair::<K>(g, m, off),
            pair::<K>(g, m, _mm256_add_epi32(off, g.dy)),
            pair::<K>(g, m, _mm256_add_epi32(off, g.dz)),
            pair::<K>(g, m, _mm256_add_epi32(off, g.dyz)),
        )
    };
    let c00 = lerp(a0, a1, f[0]);
    let c10 = lerp(b0, b1, f[0]);
    let c01 = lerp(c0, c1, f[0]);
    let c11 = lerp(d0, d1, f[0]);
    lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
}

/// Weight 1 of the 8-bit path's x step, in fixed point: 14 bits, so that a weight pair
/// fits two signed 16-bit lanes and a voxel times a weight (at most 255 · 2¹⁴) an i32.
const ONE_FX: f32 = 16384.0;

/// Trilinear interpolation of 8-bit voxels from the 32-bit words of a cell's four rows
/// (rows y, y + 1 at z and z + 1; voxel x in byte `X` of each word, x + 1 in the next):
/// along x in fixed point, one `vpmaddwd` per row after a byte shuffle widens voxels x
/// and x + 1 to 16 bits in place, then along y and z in f32. Two fewer instructions per
/// row than widening each voxel to f32 and interpolating: frames about 1.02 / 1.01 /
/// 1.01 / 1.01 faster unshaded, 1.006 / 1.003 / 1.004 / 1.012 shaded (session 20). The x weight is rounded to 2⁻¹⁴, so values move
/// by at most 255 · 2⁻¹⁵ of a grey level (the AVX-512 and scalar paths interpolate in
/// f32 throughout).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn trilinear_u8_words<const X: i8>(w: [__m256i; 4], f: [__m256; 3]) -> __m256 {
    let (a, b, c, d) = (X, X + 1, X + 4, X + 5);
    let (e, g, h, i) = (X + 8, X + 9, X + 12, X + 13);
    #[rustfmt::skip]
    let widen = _mm256_setr_epi8(
        a, -1, b, -1, c, -1, d, -1, e, -1, g, -1, h, -1, i, -1,
        a, -1, b, -1, c, -1, d, -1, e, -1, g, -1, h, -1, i, -1,
    );
    let fx = _mm256_cvtps_epi32(_mm256_mul_ps(f[0], _mm256_set1_ps(ONE_FX)));
    let wx = _mm256_or_si256(
        _mm256_sub_epi32(_mm256_set1_epi32(ONE_FX as i32), fx),
        _mm256_slli_epi32::<16>(fx),
    );
    let r = w.map(|w| _mm256_cvtepi32_ps(_mm256_madd_epi16(_mm256_shuffle_epi8(w, widen), wx)));
    let v = lerp(lerp(r[0], r[1], f[1]), lerp(r[2], r[3], f[1]), f[2]);
    _mm256_mul_ps(v, _mm256_set1_ps(1.0 / ONE_FX))
}

#[cold]
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
unsafe fn trilinear_cold(v: &View, m: Mask, off: __m256i, f: [__m256; 3]) -> __m256 {
    let mut o = [0i32; W];
    let mut w = [[0f32; W]; 3];
    _mm256_storeu_si256(o.as_mut_ptr() as *mut _, off);
    for a in 0..3 {
        _mm256_storeu_ps(w[a].as_mut_ptr(), f[a]);
    }
    let active = bits(m);
    let mut out = [0f32; W];
    for l in 0..W {
        if active & (1 << l) != 0 {
            out[l] = scalar::corners_any(v, o[l] as usize, [w[0][l], w[1][l], w[2][l]]);
        }
    }
    _mm256_loadu_ps(out.as_ptr())
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn table_pos(x: __m256, top: f32, imax: i32) -> (__m256i, __m256) {
    // max first: NaN becomes 0. Then x ≥ 0, and so is its truncation.
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_setzero_ps()), _mm256_set1_ps(top));
    let i = _mm256_min_epi32(_mm256_cvttps_epi32(x), _mm256_set1_epi32(imax));
    (i, _mm256_sub_ps(x, _mm256_cvtepi32_ps(i)))
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn lookup(loads: bool, m: Mask, i: __m256i, w: __m256, t: *const f32) -> __m256 {
    let a = gather_f32(loads, m, i, t);
    let b = gather_f32(loads, m, _mm256_add_epi32(i, _mm256_set1_epi32(1)), t);
    lerp(a, b, w)
}

/// Entries `i` and `i + 1` of a 32-bit table with two 64-bit gathers (half the element
/// loads of two 32-bit gathers), split into (entry i, entry i + 1).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn gather_pairs(m: Mask, i: __m256i, t: *const u32) -> (__m256, __m256) {
    let z = _mm256_setzero_si256();
    let fix = |x: __m256| _mm256_castpd_ps(_mm256_permute4x64_pd::<0xD8>(_mm256_castps_pd(x)));
    let mlo = _mm256_cvtepi32_epi64(_mm256_castsi256_si128(m));
    let mhi = _mm256_cvtepi32_epi64(_mm256_extracti128_si256::<1>(m));
    let lo = _mm256_mask_i32gather_epi64::<4>(z, t as *const _, _mm256_castsi256_si128(i), mlo);
    let hi =
        _mm256_mask_i32gather_epi64::<4>(z, t as *const _, _mm256_extracti128_si256::<1>(i), mhi);
    let (lo, hi) = (_mm256_castsi256_ps(lo), _mm256_castsi256_ps(hi));
    (
        fix(_mm256_shuffle_ps::<0b10_00_10_00>(lo, hi)),
        fix(_mm256_shuffle_ps::<0b11_01_11_01>(lo, hi)),
    )
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn lookup_alpha(m: Mask, i: __m256i, w: __m256, t: *const f32) -> __m256 {
    let (a, b) = gather_pairs(m, i, t as *const u32);
    lerp(a, b, w)
}

/// Entries `i` and `i + 1` of the opacity and packed-colour table by one 16-byte load
/// per lane: (alpha `i`, rgb `i`, alpha `i + 1`, rgb `i + 1`). Every lane's index must
/// be in the table.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn load_alpha_rgb(i: __m256i, t: *const [u32; 2]) -> [__m256i; 4] {
    let ix = lanes(i);
    let ld = |l: usize| _mm_loadu_si128(t.add(ix[l] as usize) as *const _);
    let r0 = _mm256_set_m128i(ld(4), ld(0));
    let r1 = _mm256_set_m128i(ld(5), ld(1));
    let r2 = _mm256_set_m128i(ld(6), ld(2));
    let r3 = _mm256_set_m128i(ld(7), ld(3));
    // A 4×4 transpose in each half: lanes 0–3 low, 4–7 high.
    let t0 = _mm256_unpacklo_epi32(r0, r1);
    let t1 = _mm256_unpackhi_epi32(r0, r1);
    let t2 = _mm256_unpacklo_epi32(r2, r3);
    let t3 = _mm256_unpackhi_epi32(r2, r3);
    [
        _mm256_unpacklo_epi64(t0, t2),
        _mm256_unpackhi_epi64(t0, t2),
        _mm256_unpacklo_epi64(t1, t3),
        _mm256_unpackhi_epi64(t1, t3),
    ]
}

/// The packed colour of a batch's lanes, as its opacity lookup left it.
#[derive(Clone, Copy)]
enum Colour {
    /// One entry per lane (nearest lookup).
    Entry(__m256i),
    /// Entries `i` and `i + 1`, to interpolate at the weight held beside them.
    Pair(__m256i, __m256i, __m256),
    /// Not fetched yet: gathered at (`i`, weight) for the lanes that turn out to have
    /// opacity.
    Later(__m256i, __m256),
}

/// The table entry nearest each lane's position `x` (clamped like [`table_pos`]'s).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn nearest_entry(x: __m256) -> __m256i {
    // max first: NaN becomes 0. The conversion rounds to nearest, ties to even (the
    // rounding mode Rust leaves set), as the scalar path's. Adding ½ and truncating
    // instead, two instructions on the position's dependency chain, made frames 1.02×
    // slower on foot and engine (session 20).
    let x = _mm256_min_ps(
        _mm256_max_ps(x, _mm256_setzero_ps()),
        _mm256_set1_ps((LUT_SIZE - 1) as f32),
    );
    _mm256_cvtps_epi32(x)
}

/// Opacity and packed colour of entry `i` per lane: by one 8-byte load per lane
/// (`loads`) or by two 64-bit gathers of the interleaved table. Every lane's index must
/// be in the table.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn nearest_alpha_rgb(loads: bool, m: Mask, i: __m256i, t: &[[u32; 2]]) -> (__m256, __m256i) {
    debug_assert_eq!(t.len(), LUT_SIZE + 1);
    let t = t.as_ptr();
    let (y0, y1) = if loads {
        let ix = lanes(i);
        let two = |a: usize, b: usize| {
            let lo = _mm_loadl_epi64(t.add(ix[a] as usize) as *const _);
            _mm_castpd_si128(_mm_loadh_pd(
                _mm_castsi128_pd(lo),
                t.add(ix[b] as usize) as *const f64,
            ))
        };
        // Lanes 0, 1, 4, 5 and 2, 3, 6, 7: the shuffles below keep each half's order.
        (
            _mm256_set_m128i(two(4, 5), two(0, 1)),
            _mm256_set_m128i(two(6, 7), two(2, 3)),
        )
    } else {
        let z = _mm256_setzero_si256();
        let mlo = _mm256_cvtepi32_epi64(_mm256_castsi256_si128(m));
        let mhi = _mm256_cvtepi32_epi64(_mm256_extracti128_si256::<1>(m));
        let g = |i: __m128i, m: __m256i| _mm256_mask_i32gather_epi64::<8>(z, t as *const _, i, m);
        // Lanes 0–3 and 4–7; permuted so that the shuffles give lanes in order.
        let lo = g(_mm256_castsi256_si128(i), mlo);
        let hi = g(_mm256_extracti128_si256::<1>(i), mhi);
        (
            _mm256_permute2x128_si256::<0x20>(lo, hi),
            _mm256_permute2x128_si256::<0x31>(lo, hi),
        )
    };
    let (y0, y1) = (_mm256_castsi256_ps(y0), _mm256_castsi256_ps(y1));
    (
        _mm256_shuffle_ps::<0b10_00_10_00>(y0, y1),
        _mm256_castps_si256(_mm256_shuffle_ps::<0b11_01_11_01>(y0, y1)),
    )
}

/// Colour channels of packed entries, in units of 1/1023.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn rgb_channels(c: __m256i) -> [__m256; 3] {
    let q = _mm256_set1_epi32(1023);
    let ch = |s: i32| {
        _mm256_cvtepi32_ps(_mm256_and_si256(
            _mm256_srlv_epi32(c, _mm256_set1_epi32(s)),
            q,
        ))
    };
    [ch(0), ch(10), ch(20)]
}

/// Colour channels from packed entries `a` and `b`, interpolated at `w`.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn unpack_rgb(a: __m256i, b: __m256i, w: __m256) -> [__m256; 3] {
    let (a, b) = (rgb_channels(a), rgb_channels(b));
    [0, 1, 2].map(|k| lerp(a[k], b[k], w))
}

/// Straight colour from the packed 10-10-10 table, in units of 1/1023 (callers fold the
/// scale into their weights: one multiply, not three).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn lookup_rgb(m: Mask, i: __m256i, w: __m256, t: *const u32) -> [__m256; 3] {
    let (a, b) = gather_pairs(m, i, t);
    unpack_rgb(_mm256_castps_si256(a), _mm256_castps_si256(b), w)
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn filter_keep(loads: bool, f: &Filter, m: Mask, c: [__m256i; 3]) -> Mask {
    let t = &f.tables.h;
    let p = _mm256_set1_epi32(HASH_PRIME as i32);
    let reduce = |s: __m256i| {
        // s < 2P < 2^32: subtract P where s >= P (unsigned).
        let ge = _mm256_cmpeq_epi32(_mm256_min_epu32(s, p), p);
        _mm256_sub_epi32(s, _mm256_and_si256(ge, p))
    };
    let s = reduce(_mm256_add_epi32(
        gather_u32(loads, m, c[0], t[0].as_ptr()),
        gather_u32(loads, m, c[1], t[1].as_ptr()),
    ));
    let s = reduce(_mm256_add_epi32(
        s,
        gather_u32(loads, m, c[2], t[2].as_ptr()),
    ));
    let slot = _mm256_and_si256(s, _mm256_set1_epi32(f.tables.mask as i32));
    let word = gather_u32(loads, m, _mm256_srli_epi32::<5>(slot), f.words.as_ptr());
    let bit = _mm256_srlv_epi32(word, _mm256_and_si256(slot, _mm256_set1_epi32(31)));
    let one = _mm256_set1_epi32(1);
    _mm256_and_si256(m, _mm256_cmpeq_epi32(_mm256_and_si256(bit, one), one))
}

/// Lanes of `m` whose cells `c` lie in a block the mask keeps.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn block_keep(
    loads: bool,
    m: Mask,
    c: [__m256i; 3],
    (words, tx, txy): (*const u32, __m256i, __m256i),
) -> Mask {
    // `BlockMask::bit`: the cell's tile (16³ cells, one line) times 512, plus its
    // sub-block's place in the tile's 8³.
    const T: i32 = super::blocks::TILE_CELL_SHIFT as i32;
    let tile = _mm256_add_epi32(
        _mm256_srli_epi32::<T>(c[0]),
        _mm256_add_epi32(
            _mm256_mullo_epi32(_mm256_srli_epi32::<T>(c[1]), tx),
            _mm256_mullo_epi32(_mm256_srli_epi32::<T>(c[2]), txy),
        ),
    );
    let within = _mm256_or_si256(
        _mm256_and_si256(_mm256_srli_epi32::<1>(c[0]), _mm256_set1_epi32(7)),
        _mm256_or_si256(
            _mm256_and_si256(_mm256_slli_epi32::<2>(c[1]), _mm256_set1_epi32(7 << 3)),
            _mm256_and_si256(_mm256_slli_epi32::<5>(c[2]), _mm256_set1_epi32(7 << 6)),
        ),
    );
    let t = _mm256_or_si256(_mm256_slli_epi32::<9>(tile), within);
    let word = gather_u32(loads, m, _mm256_srli_epi32::<5>(t), words);
    let bit = _mm256_srlv_epi32(word, _mm256_and_si256(t, _mm256_set1_epi32(31)));
    let one = _mm256_set1_epi32(1);
    _mm256_and_si256(m, _mm256_cmpeq_epi32(_mm256_and_si256(bit, one), one))
}

/// Whether [`early_rows`] cannot serve these lanes: not 8-bit data in rows or
/// power-of-two bricks, or a cell within one voxel of a face of the volume — or, in
/// bricks, on the first or last cell along x of its brick, where the row's bytes x − 1
/// … x + 2 are not contiguous (then `shade` takes the general path).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn grad_is_slow<const K: u8>(g: &Geo, m: Mask, c: [__m256i; 3]) -> bool {
    if K != U8 || (g.tables.is_some() && g.shape.is_none()) {
        return true;
    }
    let one = _mm256_set1_epi32(1);
    let mut edge = _mm256_setzero_si256();
    for (ca, cmax) in c.iter().zip(g.cmax) {
        let low = _mm256_cmpgt_epi32(one, *ca);
        let high = _mm256_cmpgt_epi32(*ca, _mm256_sub_epi32(cmax, one));
        edge = _mm256_or_si256(edge, _mm256_or_si256(low, high));
    }
    if let Some((_, side_less_one, _, _)) = g.shape {
        // Local x in 1 ..= B − 2 keeps bytes x − 1 … x + 2 of a row in the brick (rows
        // beyond a y or z face are found by `brick_rows`).
        let top = _mm256_sub_epi32(side_less_one, one);
        let l = _mm256_and_si256(c[0], side_less_one);
        let out = _mm256_or_si256(_mm256_cmpgt_epi32(one, l), _mm256_cmpgt_epi32(l, top));
        edge = _mm256_or_si256(edge, out);
    }
    bits(_mm256_and_si256(m, edge)) != 0
}

/// One 32-bit word per lane at byte offset `o` (8-bit data).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn row(g: &Geo, m: Mask, o: __m256i) -> __m256i {
    _mm256_mask_i32gather_epi32::<1>(_mm256_setzero_si256(), g.ptr as *const _, o, m)
}

/// The four rows of the cells at `off` read one voxel early (bytes x−1 … x+2 of rows
/// (y, z), (y+1, z), (y, z+1), (y+1, z+1)): they give the value and, with eight more
/// rows, the central differences, as in the AVX-512 path.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn early_rows<const G: bool>(g: &Geo, m: Mask, off: __m256i) -> [__m256i; 4] {
    if G {
        let [dx, dy, dz, dyz] = g.step;
        let rows = [-dx, dy - dx, dz - dx, dyz - dx];
        return load_rows::<1>(g, rows, &row_lanes(g, off));
    }
    let base = _mm256_sub_epi32(off, g.dx);
    [
        row(g, m, base),
        row(g, m, _mm256_add_epi32(base, g.dy)),
        row(g, m, _mm256_add_epi32(base, g.dz)),
        row(g, m, _mm256_add_epi32(base, g.dyz)),
    ]
}

/// Per lane, what to add to `off − row` and `off + 2·row` (along y, then z) to reach
/// rows y − 1, y + 2, z − 1, z + 2 when they lie in the neighbouring brick: on a
/// brick's first cell the row before is the previous brick's last (less `jump`); on its
/// last, the row two on is the next brick's second (plus `jump`; the one between is the
/// apron). Zero in row order, and inside a brick.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn brick_rows(g: &Geo, c: [__m256i; 3]) -> [__m256i; 4] {
    let z = _mm256_setzero_si256();
    let Some((_, side_less_one, _, _)) = g.shape else {
        return [z; 4];
    };
    let jumps = |a: usize| {
        let l = _mm256_and_si256(c[a], side_less_one);
        let first = _mm256_cmpeq_epi32(l, z);
        let last = _mm256_cmpeq_epi32(l, side_less_one);
        (
            _mm256_and_si256(first, _mm256_sub_epi32(z, g.jump[a])),
            _mm256_and_si256(last, g.jump[a]),
        )
    };
    let ((ym, yp), (zm, zp)) = (jumps(1), jumps(2));
    [ym, yp, zm, zp]
}

/// Byte `k` of each lane, as f32.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn byte_f32(w: __m256i, k: i32) -> __m256 {
    _mm256_cvtepi32_ps(_mm256_and_si256(
        _mm256_srlv_epi32(w, _mm256_set1_epi32(8 * k)),
        _mm256_set1_epi32(0xFF),
    ))
}

/// A row interpolated along x at weight `fx` from its bytes `k` and `k + 1`.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn along_x(w: __m256i, k: i32, fx: __m256) -> __m256 {
    lerp(byte_f32(w, k), byte_f32(w, k + 1), fx)
}

/// Bilinear in (y, z) of four values at weights `f[1]`, `f[2]`.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn bilerp(a: __m256, b: __m256, c: __m256, d: __m256, f: [__m256; 3]) -> __m256 {
    lerp(lerp(a, b, f[1]), lerp(c, d, f[1]), f[2])
}

/// The trilinear value from [`early_rows`] (the same arithmetic as [`trilinear`]: voxel
/// x is each row's byte 1).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn value_from_rows(r: [__m256i; 4], f: [__m256; 3]) -> __m256 {
    trilinear_u8_words::<1>(r, f)
}

/// Central differences `T(p + e_a) − T(p − e_a)` from the cells' [`early_rows`] and
/// eight more rows (y − 1, y + 2 and z − 1, z + 2).
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn differences_u8_linear<const G: bool>(
    g: &Geo,
    m: Mask,
    c: [__m256i; 3],
    off: __m256i,
    r: [__m256i; 4],
    f: [__m256; 3],
) -> [__m256; 3] {
    // Where the rows y − 1, y + 2, z − 1, z + 2 start: `off` moved to them by whole
    // rows, plus a jump into the neighbouring brick where they leave the cell's.
    let [ym, yp, zm, zp] = brick_rows(g, c).map(|j| _mm256_add_epi32(off, j));
    let at = |dy: i32, dz: i32| {
        let from = match (dy, dz) {
            (-1, _) => ym,
            (2, _) => yp,
            (_, -1) => zm,
            _ => zp,
        };
        let o = _mm256_add_epi32(
            from,
            _mm256_add_epi32(
                _mm256_mullo_epi32(g.dy, _mm256_set1_epi32(dy)),
                _mm256_mullo_epi32(g.dz, _mm256_set1_epi32(dz)),
            ),
        );
        row(g, m, o)
    };
    let fx = f[0];
    let x = [0, 1, 2, 3].map(|i| along_x(r[i], 1, fx));
    let gx = _mm256_sub_ps(
        bilerp(
            along_x(r[0], 2, fx),
            along_x(r[1], 2, fx),
            along_x(r[2], 2, fx),
            along_x(r[3], 2, fx),
            f,
        ),
        bilerp(
            along_x(r[0], 0, fx),
            along_x(r[1], 0, fx),
            along_x(r[2], 0, fx),
            along_x(r[3], 0, fx),
            f,
        ),
    );
    // Rows y − 1 and y + 2 (at z, z + 1), then z − 1 and z + 2 (at y, y + 1).
    let ys = [(-1, 0), (-1, 1), (2, 0), (2, 1)];
    let zs = [(0, -1), (1, -1), (0, 2), (1, 2)];
    let ([ym0, ym1, yp0, yp1], [zm0, zm1, zp0, zp1]) = if G {
        let e = |(dy, dz): (isize, isize)| dy * g.step[1] + dz * g.step[2];
        let ix = [ym, yp, zm, zp].map(|o| row_lanes(g, o));
        (
            load_rows_from::<1>(g, ys.map(e), [&ix[0], &ix[0], &ix[1], &ix[1]]),
            load_rows_from::<1>(g, zs.map(e), [&ix[2], &ix[2], &ix[3], &ix[3]]),
        )
    } else {
        (
            ys.map(|(y, z)| at(y as i32, z as i32)),
            zs.map(|(y, z)| at(y as i32, z as i32)),
        )
    };
    let gy = _mm256_sub_ps(
        bilerp(x[1], along_x(yp0, 0, fx), x[3], along_x(yp1, 0, fx), f),
        bilerp(along_x(ym0, 0, fx), x[0], along_x(ym1, 0, fx), x[2], f),
    );
    let gz = _mm256_sub_ps(
        bilerp(x[2], x[3], along_x(zp0, 0, fx), along_x(zp1, 0, fx), f),
        bilerp(along_x(zm0, 0, fx), along_x(zm1, 0, fx), x[0], x[1], f),
    );
    [gx, gy, gz]
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn shade<const K: u8, const G: bool>(
    sh: &Shared,
    g: &Geo,
    v: &View,
    m: Mask,
    p: [__m256; 3],
    c: [__m256i; 3],
    f: [__m256; 3],
    to_eye: [__m256; 3],
    rgb: [__m256; 3],
    rows: Option<(__m256i, [__m256i; 4])>,
) -> [__m256; 3] {
    let light = sh.light.as_ref().expect("shade only with lighting");
    let one = _mm256_set1_ps(1.0);
    let mut grad = [_mm256_setzero_ps(); 3];
    if let Some((off, r)) = rows {
        let d = differences_u8_linear::<G>(g, m, c, off, r, f);
        for a in 0..3 {
            grad[a] = _mm256_mul_ps(d[a], _mm256_set1_ps(sh.grad_scale[a]));
        }
    }
    for a in (0..3).filter(|_| rows.is_none()) {
        let mut val = [_mm256_setzero_ps(); 2];
        for (s, sign) in [1.0f32, -1.0].into_iter().enumerate() {
            let (ca, fa) = cell(
                _mm256_add_ps(p[a], _mm256_set1_ps(sign)),
                g.top[a],
                g.cmax[a],
            );
            let mut cc = c;
            let mut ff = f;
            cc[a] = ca;
            ff[a] = fa;
            val[s] = trilinear_with::<K, G, false>(g, v, m, offset::<G>(g, m, cc), ff);
        }
        grad[a] = _mm256_mul_ps(
            _mm256_sub_ps(val[0], val[1]),
            _mm256_set1_ps(sh.grad_scale[a]),
        );
    }
    let len2 = _mm256_fmadd_ps(
        grad[0],
        grad[0],
        _mm256_fmadd_ps(grad[1], grad[1], _mm256_mul_ps(grad[2], grad[2])),
    );
    let len = _mm256_sqrt_ps(len2);
    let dot = _mm256_fmadd_ps(
        grad[0],
        to_eye[0],
        _mm256_fmadd_ps(grad[1], to_eye[1], _mm256_mul_ps(grad[2], to_eye[2])),
    );
    let lit = _mm256_and_si256(
        m,
        _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(
            len,
            _mm256_set1_ps(light.min_gradient),
        )),
    );
    let litf = _mm256_castsi256_ps(lit);
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7FFF_FFFF));
    let cos = _mm256_and_ps(_mm256_and_ps(_mm256_div_ps(dot, len), abs), litf);
    let spec = match light.whole_shininess {
        Some(e) => {
            // c^e on c clamped to [0, 1] (the table's domain).
            let acc = super::pow_whole(_mm256_min_ps(cos, one), e, |a, b| _mm256_mul_ps(a, b));
            _mm256_and_ps(acc, litf)
        }
        None => {
            let (pi, pw) = table_pos(
                _mm256_mul_ps(cos, _mm256_set1_ps(light.pow_scale)),
                light.pow_scale,
                (light.pow.len() - 3) as i32,
            );
            lookup(G, lit, pi, pw, light.pow.as_ptr())
        }
    };
    let diff = _mm256_blendv_ps(one, cos, litf);
    let k = _mm256_fmadd_ps(
        _mm256_set1_ps(light.diffuse),
        diff,
        _mm256_set1_ps(light.ambient),
    );
    let s = _mm256_mul_ps(_mm256_set1_ps(light.specular), spec);
    rgb.map(|c| _mm256_fmadd_ps(c, k, s))
}

/// Lanes moved up by `k` (index vector `idx`), the lowest `k` filled with ones.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn shift_up<const BLEND: i32>(x: __m256, idx: __m256i, one: __m256) -> __m256 {
    _mm256_blend_ps::<BLEND>(_mm256_permutevar8x32_ps(x, idx), one)
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn prefetch(g: &Geo, v: &View, ray: &RaySetup, pb: [f32; 3], base: u32, j: u32) {
    let r = j.wrapping_sub(base) as f32;
    let d = ray.d;
    let (i, _) = scalar::axis(pb[0] + r * d[0], v.dims[0]);
    let (jj, _) = scalar::axis(pb[1] + r * d[1], v.dims[1]);
    let (k, _) = scalar::axis(pb[2] + r * d[2], v.dims[2]);
    let size = match v.data {
        VoxelRef::U8(_) => 1,
        VoxelRef::U16(_) | VoxelRef::I16(_) => 2,
        VoxelRef::F32(_) => 4,
    };
    let o = v.cell_offset(i, jj, k);
    for extra in [0, v.delta[1], v.delta[2], v.delta[1] + v.delta[2]] {
        let p = g.ptr.wrapping_add((o + extra) * size);
        _mm_prefetch::<_MM_HINT_T0>(p as *const i8);
    }
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn hsum(x: __m256) -> f32 {
    let s = _mm_add_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
    let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    let s = _mm_add_ss(s, _mm_shuffle_ps::<1>(s, s));
    _mm_cvtss_f32(s)
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
fn hmax(x: __m256) -> f32 {
    let s = _mm_max_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
    let s = _mm_max_ps(s, _mm_movehl_ps(s, s));
    let s = _mm_max_ss(s, _mm_shuffle_ps::<1>(s, s));
    _mm_cvtss_f32(s)
}

#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn run<const K: u8, const M: u8>(
    sh: &Shared,
    v: &View,
    g: &Geo,
    ray: &RaySetup,
    ranges: &[Range<u32>],
    filter: Option<&Filter>,
) -> Raw {
    if g.loads {
        run_with::<K, M, true>(sh, v, g, ray, ranges, filter)
    } else {
        run_with::<K, M, false>(sh, v, g, ray, ranges, filter)
    }
}

/// [`run`] with voxels and table entries fetched by scalar loads (`G`) or by gathers.
#[target_feature(enable = "avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn run_with<const K: u8, const M: u8, const G: bool>(
    sh: &Shared,
    v: &View,
    g: &Geo,
    ray: &RaySetup,
    ranges: &[Range<u32>],
    filter: Option<&Filter>,
) -> Raw {
    let mut out = Raw::default();
    let mut idx = [0u32; W];
    let mut it = Indices::new(ranges, ray.span.count);
    let zero = _mm256_setzero_ps();
    let one = _mm256_set1_ps(1.0);
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let up1 = _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6);
    let up2 = _mm256_setr_epi32(0, 0, 0, 1, 2, 3, 4, 5);
    let up4 = _mm256_setr_epi32(0, 0, 0, 0, 0, 1, 2, 3);
    let d = ray.d.map(|x| _mm256_set1_ps(x));
    let to_eye = ray.to_eye.map(|x| _mm256_set1_ps(x));
    let mut trans = one;
    let mut acc = [zero; 3];
    let mut best = _mm256_set1_ps(f32::NEG_INFINITY);
    let chan = [sh.chan[3].as_ptr(); 4];
    let lo = _mm256_set1_ps(sh.lo);
    let scale = _mm256_set1_ps(sh.scale);
    let dvr = M != MIP;
    let shaded = M == SHADED;
    debug_assert_eq!(M, compositing(sh));
    // As on AVX-512, a batch is composited one turn after its voxels are fetched, so the
    // next batch's gathers enter the reorder window ahead of this batch's table lookups
    // and compositing (here 1.04–1.13 faster unshaded, 1.04–1.20 shaded).
    let pipelined = dvr;
    let lanes = _mm256_cvtepi32_ps(iota);
    let mut evaluated = 0u32;
    // Batches after one the block mask kept whole skip its test (`blocks::TRUSTED_AFTER_FULL`).
    let trust_after_full: u32 = if dvr { sh.trust_after_full } else { 0 };
    let mut trusted = 0u32;
    // A batch whose voxels are fetched, composited in the next turn.
    let mut held: Option<Fetched> = None;
    let nearest = sh.nearest;

    loop {
        // The next batch with lanes left, its voxels fetched; `None` at the ray's end.
        let next = loop {
            // Mostly the next eight samples are consecutive: no index list needed.
            let (n, base, rel) = match it.run_of(W as u32) {
                Some(first) => (W, first, lanes),
                None => {
                    let n = it.fill(&mut idx);
                    if n == 0 {
                        break None;
                    }
                    let rel = _mm256_cvtepi32_ps(_mm256_sub_epi32(
                        _mm256_loadu_si256(idx.as_ptr() as *const _),
                        _mm256_set1_epi32(idx[0] as i32),
                    ));
                    (n, idx[0], rel)
                }
            };
            let mut m = _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), iota);
            let b = ray.point(sh, base);
            let pb = [b[0] as f32, b[1] as f32, b[2] as f32];
            if sh.prefetch {
                if let Some(j) = it.peek(PREFETCH_AHEAD) {
                    prefetch(g, v, ray, pb, base, j);
                }
            }
            let p = [0, 1, 2].map(|a| _mm256_fmadd_ps(rel, d[a], _mm256_set1_ps(pb[a])));
            let (cx, fx) = cell(p[0], g.top[0], g.cmax[0]);
            let (cy, fy) = cell(p[1], g.top[1], g.cmax[1]);
            let (cz, fz) = cell(p[2], g.top[2], g.cmax[2]);
            let c = [cx, cy, cz];
            let f = [fx, fy, fz];
            if let Some(fl) = filter {
                let keep = filter_keep(G, fl, m, c);
                let kept = bits(keep).count_ones();
                out.skipped += n as u32 - kept;
                m = keep;
                if kept == 0 {
                    continue;
                }
            }
            if let Some(bm) = g.blocks {
                if trusted > 0 {
                    trusted -= 1;
                } else {
                    let keep = block_keep(G, m, c, bm);
                    let kept = bits(keep).count_ones();
                    out.block_skipped += bits(m).count_ones() - kept;
                    if kept == W as u32 {
                        trusted = trust_after_full;
                    }
                    m = keep;
                    if kept == 0 {
                        continue;
                    }
                }
            }
            evaluated += bits(m).count_ones();
            let off = offset::<G>(g, m, c);
            // Shaded 8-bit linear batches read the cells' rows one voxel early: the same four
            // gathers give the value (bytes 1, 2) and half the gradient (bytes 0…3).
            let rows = (K == U8 && dvr && shaded && !grad_is_slow::<K>(g, m, c))
                .then(|| early_rows::<G>(g, m, off));
            let value = match rows {
                Some(r) => value_from_rows(r, f),
                None => trilinear::<K, G>(g, v, m, off, f),
            };
            break Some((m, p, c, f, off, rows, value));
        };
        let (m, p, c, f, off, rows, value) = take_turn!(held, next, pipelined);
        if !dvr {
            best = _mm256_blendv_ps(best, _mm256_max_ps(value, best), _mm256_castsi256_ps(m));
            continue;
        }
        let x = _mm256_mul_ps(_mm256_sub_ps(value, lo), scale);
        let pos = || table_pos(x, (LUT_SIZE - 1) as f32, (LUT_SIZE - 2) as i32);
        let (alpha, colour) = match (nearest, G) {
            (true, _) => {
                let (a, c) = nearest_alpha_rgb(G, m, nearest_entry(x), &sh.alpha_rgb10);
                (a, Colour::Entry(c))
            }
            (false, true) => {
                let (ti, tw) = pos();
                let [a0, c0, a1, c1] = load_alpha_rgb(ti, sh.alpha_rgb10.as_ptr());
                let alpha = lerp(_mm256_castsi256_ps(a0), _mm256_castsi256_ps(a1), tw);
                (alpha, Colour::Pair(c0, c1, tw))
            }
            (false, false) => {
                let (ti, tw) = pos();
                (lookup_alpha(m, ti, tw, chan[3]), Colour::Later(ti, tw))
            }
        };
        // Lanes with a value (NaN is missing data, only in float volumes) and some
        // opacity.
        let opaque = _mm256_cmp_ps::<_CMP_GT_OQ>(alpha, zero);
        let live = if K == F32 {
            _mm256_and_ps(opaque, _mm256_cmp_ps::<_CMP_ORD_Q>(value, value))
        } else {
            opaque
        };
        let am = _mm256_and_si256(m, _mm256_castps_si256(live));
        if bits(am) == 0 {
            continue;
        }
        let mut rgb = match colour {
            Colour::Entry(c) => rgb_channels(c),
            Colour::Pair(c0, c1, tw) => unpack_rgb(c0, c1, tw),
            Colour::Later(ti, tw) => lookup_rgb(am, ti, tw, sh.rgb10.as_ptr()),
        };
        if shaded {
            // Shading adds a specular term: it needs the colour itself.
            let unit = _mm256_set1_ps(1.0 / 1023.0);
            rgb = rgb.map(|x| _mm256_mul_ps(x, unit));
            rgb = shade::<K, G>(sh, g, v, am, p, c, f, to_eye, rgb, rows.map(|r| (off, r)));
        }
        let amf = _mm256_castsi256_ps(am);
        let a = _mm256_and_ps(alpha, amf);
        let mut incl = _mm256_sub_ps(one, a);
        incl = _mm256_mul_ps(incl, shift_up::<0b0000_0001>(incl, up1, one));
        incl = _mm256_mul_ps(incl, shift_up::<0b0000_0011>(incl, up2, one));
        incl = _mm256_mul_ps(incl, shift_up::<0b0000_1111>(incl, up4, one));
        let excl = shift_up::<0b0000_0001>(incl, up1, one);
        let wgt = _mm256_mul_ps(_mm256_mul_ps(excl, trans), a);
        for ch in 0..3 {
            acc[ch] = _mm256_fmadd_ps(wgt, _mm256_and_ps(rgb[ch], amf), acc[ch]);
        }
        trans = _mm256_mul_ps(trans, _mm256_permutevar8x32_ps(incl, _mm256_set1_epi32(7)));
        if let Some(tm) = sh.t_min {
            if _mm256_cvtss_f32(trans) <= tm {
                out.terminated = true;
                break;
            }
        }
    }
    out.evaluated += evaluated;
    if pipelined && out.terminated {
        // Fetched but never composited.
        out.evaluated -= held.map_or(0, |h| bits(h.0).count_ones());
    }
    // Unshaded colours were composited in units of 1/1023 (`lookup_rgb`).
    let unit = if shaded { 1.0 } else { 1.0 / 1023.0 };
    out.rgb = acc.map(|a| hsum(a) * unit);
    out.transmittance = _mm256_cvtss_f32(trans);
    if !dvr {
        out.max = hmax(best);
    }
    out
}
