//! The AVX-512 path: 16 samples at once.
//!
//! Voxels are fetched with 32-bit gathers in their native type; for 8- and 16-bit data
//! one gather returns both x-neighbours of a cell corner (they are adjacent in either
//! layout), so a trilinear sample costs four gathers. Compositing is a prefix product of
//! the transmittances over the 16 lanes (a scan, four shuffles), so the colour of a
//! batch is accumulated without leaving the vector registers.

use std::arch::x86_64::*;
use std::ops::Range;

use super::builds::{compositing, F32, FLAT, I16, MIP, SHADED, U16, U8};
use super::layout::{View, VoxelRef};
use super::scalar;
use super::{Filter, Indices, Raw, RaySetup, Shared};
use crate::refine::HASH_PRIME;
use crate::scene::Mode;
use crate::transfer::LUT_SIZE;

const W: usize = 16;
/// Samples ahead of the current batch whose voxels are prefetched.
const PREFETCH_AHEAD: u32 = 2 * W as u32;

/// Vector constants of one volume view.
struct Geo {
    top: [__m512; 3],
    cmax: [__m512i; 3],
    stride_y: __m512i,
    stride_z: __m512i,
    dx: __m512i,
    dy: __m512i,
    dz: __m512i,
    dyz: __m512i,
    tables: Option<[*const u32; 3]>,
    /// Power-of-two bricks: shift, side − 1, and per-axis brick stride and row length.
    shape: Option<(__m128i, __m512i, [__m512i; 3], [__m512i; 3])>,
    safe: __m512i,
    check: bool,
    ptr: *const u8,
    /// The block mask's words and its x and x·y tile strides.
    blocks: Option<(*const u32, __m512i, __m512i)>,
}

entry_points!("avx512f,avx2,fma,popcnt,bmi1");

/// The vector constants of a volume view, and its voxel type.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn geo(sh: &Shared, v: &View) -> (Geo, u8) {
    let (ptr, kind) = match v.data {
        VoxelRef::U8(d) => (d.as_ptr(), U8),
        VoxelRef::U16(d) => (d.as_ptr() as *const u8, U16),
        VoxelRef::I16(d) => (d.as_ptr() as *const u8, I16),
        VoxelRef::F32(d) => (d.as_ptr() as *const u8, F32),
    };
    let seti = |x: usize| _mm512_set1_epi32(x as i32);
    let geo = Geo {
        top: [0, 1, 2].map(|a| _mm512_set1_ps((v.dims[a] - 1) as f32)),
        cmax: [0, 1, 2].map(|a| seti(v.dims[a].saturating_sub(2))),
        stride_y: seti(v.dims[0]),
        stride_z: seti(v.dims[0] * v.dims[1]),
        dx: seti(v.delta[0]),
        dy: seti(v.delta[1]),
        dz: seti(v.delta[2]),
        dyz: seti(v.delta[1] + v.delta[2]),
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
        safe: seti(v.pair_safe_max.min(i32::MAX as usize)),
        check: v.pair_check,
        ptr,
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

/// MinIP and average intensity: the least value, or the sum, of every sample in the
/// ranges (no block mask, no early end), sixteen at a time; isosurfaces: the first
/// sample at or above `iso_floor`. Its own loop, so that the compositing loop of [`run`]
/// stays as it is.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn project<const K: u8>(
    sh: &Shared,
    v: &View,
    g: &Geo,
    ray: &RaySetup,
    ranges: &[Range<u32>],
) -> Raw {
    let mut out = Raw::default();
    let mut it = Indices::new(ranges, ray.span.count);
    let mut idx = [0u32; W];
    let d = ray.d.map(|x| _mm512_set1_ps(x));
    let iota = _mm512_setr_ps(
        0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0,
    );
    let minip = sh.mode == Mode::MinIp;
    let iso = matches!(sh.mode, Mode::Isosurface { .. });
    let floor = _mm512_set1_ps(sh.iso_floor);
    let mut least = _mm512_set1_ps(f32::INFINITY);
    // Sums in double precision, eight lanes each: a long ray adds thousands of values.
    let mut sum = [_mm512_setzero_pd(); 2];
    loop {
        let (n, base, rel, listed) = match it.run_of(W as u32) {
            Some(first) => (W, first, iota, false),
            None => {
                let n = it.fill(&mut idx);
                if n == 0 {
                    break;
                }
                let rel = _mm512_cvtepi32_ps(_mm512_sub_epi32(
                    _mm512_loadu_si512(idx.as_ptr() as *const _),
                    _mm512_set1_epi32(idx[0] as i32),
                ));
                (n, idx[0], rel, true)
            }
        };
        let m: __mmask16 = if n == W { 0xFFFF } else { (1u16 << n) - 1 };
        let b = ray.point(sh, base);
        let p = [0, 1, 2].map(|a| _mm512_fmadd_ps(rel, d[a], _mm512_set1_ps(b[a] as f32)));
        let (cx, fx) = cell(p[0], g.top[0], g.cmax[0]);
        let (cy, fy) = cell(p[1], g.top[1], g.cmax[1]);
        let (cz, fz) = cell(p[2], g.top[2], g.cmax[2]);
        let off = offset(g, m, [cx, cy, cz]);
        let value = trilinear::<K>(g, v, m, off, [fx, fy, fz]);
        out.evaluated += n as u32;
        if iso {
            // Ordered: a NaN sample (missing data) never reaches the surface.
            let reach = _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(m, value, floor);
            if reach != 0 {
                let at = |l: usize| if listed { idx[l] } else { base + l as u32 };
                out.first = Some(at(reach.trailing_zeros() as usize));
                out.batch_end = at(n - 1) + 1;
                break;
            }
        } else if minip {
            // min(value, least) keeps `least` where the value is NaN (missing data).
            least = _mm512_mask_min_ps(least, m, value, least);
        } else {
            let valid = _mm512_mask_cmp_ps_mask::<_CMP_ORD_Q>(m, value, value);
            out.counted += valid.count_ones();
            let kept = _mm512_maskz_mov_ps(valid, value);
            sum[0] = _mm512_add_pd(sum[0], _mm512_cvtps_pd(_mm512_castps512_ps256(kept)));
            let high = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(kept)));
            sum[1] = _mm512_add_pd(sum[1], _mm512_cvtps_pd(high));
        }
    }
    out.min = _mm512_reduce_min_ps(least);
    out.sum = _mm512_reduce_add_pd(_mm512_add_pd(sum[0], sum[1]));
    out
}

/// Lower cell corner and weight along one axis (clamped as `interp::trilinear`).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn cell(x: __m512, top: __m512, cmax: __m512i) -> (__m512i, __m512) {
    // max first: a NaN position becomes 0 (and stays inside the volume). The float clamp
    // keeps the index at 0 or above, so no integer clamp below (one operation fewer per
    // axis and batch: with the two below, 1.002–1.032 faster frames, session 12).
    let xc = _mm512_min_ps(_mm512_max_ps(x, _mm512_setzero_ps()), top);
    let i = _mm512_min_epi32(_mm512_cvttps_epi32(xc), cmax);
    (i, _mm512_sub_ps(xc, _mm512_cvtepi32_ps(i)))
}

/// The weight of [`cell`] for a known corner `i` (the same clamping, so the same value).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn weight(x: __m512, top: __m512, i: __m512i) -> __m512 {
    let xc = _mm512_min_ps(_mm512_max_ps(x, _mm512_setzero_ps()), top);
    _mm512_sub_ps(xc, _mm512_cvtepi32_ps(i))
}

#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn gather_u32(m: __mmask16, idx: __m512i, table: *const u32) -> __m512i {
    _mm512_mask_i32gather_epi32::<4>(_mm512_setzero_si512(), m, idx, table as *const _)
}

#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn gather_f32(m: __mmask16, idx: __m512i, table: *const f32) -> __m512 {
    _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), m, idx, table as *const _)
}

/// Offset of the lower corner of cells `(i, j, k)`.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn offset(g: &Geo, m: __mmask16, c: [__m512i; 3]) -> __m512i {
    if let Some((shift, low, stride, row)) = g.shape {
        let axis = |a: usize| {
            _mm512_add_epi32(
                _mm512_mullo_epi32(_mm512_srl_epi32(c[a], shift), stride[a]),
                _mm512_mullo_epi32(_mm512_and_si512(c[a], low), row[a]),
            )
        };
        return _mm512_add_epi32(axis(0), _mm512_add_epi32(axis(1), axis(2)));
    }
    match g.tables {
        Some(t) => _mm512_add_epi32(
            _mm512_add_epi32(gather_u32(m, c[0], t[0]), gather_u32(m, c[1], t[1])),
            gather_u32(m, c[2], t[2]),
        ),
        None => _mm512_add_epi32(
            c[0],
            _mm512_add_epi32(
                _mm512_mullo_epi32(c[1], g.stride_y),
                _mm512_mullo_epi32(c[2], g.stride_z),
            ),
        ),
    }
}

/// The two x-neighbours of a corner row starting at `off` (both layouts keep them adjacent).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn pair<const K: u8>(g: &Geo, m: __mmask16, off: __m512i) -> (__m512, __m512) {
    let z = _mm512_setzero_si512();
    match K {
        U8 => {
            let w = _mm512_mask_i32gather_epi32::<1>(z, m, off, g.ptr as *const _);
            let ff = _mm512_set1_epi32(0xFF);
            (
                _mm512_cvtepi32_ps(_mm512_and_si512(w, ff)),
                _mm512_cvtepi32_ps(_mm512_and_si512(_mm512_srli_epi32::<8>(w), ff)),
            )
        }
        U16 => {
            let w = _mm512_mask_i32gather_epi32::<2>(z, m, off, g.ptr as *const _);
            (
                _mm512_cvtepi32_ps(_mm512_and_si512(w, _mm512_set1_epi32(0xFFFF))),
                _mm512_cvtepi32_ps(_mm512_srli_epi32::<16>(w)),
            )
        }
        I16 => {
            let w = _mm512_mask_i32gather_epi32::<2>(z, m, off, g.ptr as *const _);
            (
                _mm512_cvtepi32_ps(_mm512_srai_epi32::<16>(_mm512_slli_epi32::<16>(w))),
                _mm512_cvtepi32_ps(_mm512_srai_epi32::<16>(w)),
            )
        }
        _ => {
            let p = g.ptr as *const f32;
            (
                gather_f32(m, off, p),
                gather_f32(m, _mm512_add_epi32(off, g.dx), p),
            )
        }
    }
}

#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn lerp(a: __m512, b: __m512, w: __m512) -> __m512 {
    _mm512_fmadd_ps(_mm512_sub_ps(b, a), w, a)
}

/// Trilinear interpolation of the cells at `off` with weights `f`.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn trilinear<const K: u8>(
    g: &Geo,
    v: &View,
    m: __mmask16,
    off: __m512i,
    f: [__m512; 3],
) -> __m512 {
    if K != F32 && g.check {
        let last = _mm512_add_epi32(off, g.dyz);
        if _mm512_mask_cmpgt_epi32_mask(m, last, g.safe) != 0 {
            return trilinear_cold(v, m, off, f);
        }
    }
    let (a0, a1) = pair::<K>(g, m, off);
    let (b0, b1) = pair::<K>(g, m, _mm512_add_epi32(off, g.dy));
    let (c0, c1) = pair::<K>(g, m, _mm512_add_epi32(off, g.dz));
    let (d0, d1) = pair::<K>(g, m, _mm512_add_epi32(off, g.dyz));
    let c00 = lerp(a0, a1, f[0]);
    let c10 = lerp(b0, b1, f[0]);
    let c01 = lerp(c0, c1, f[0]);
    let c11 = lerp(d0, d1, f[0]);
    lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
}

/// Lane by lane, for the few cells at the very end of a linear array where a 32-bit pair
/// read would pass the end.
#[cold]
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
unsafe fn trilinear_cold(v: &View, m: __mmask16, off: __m512i, f: [__m512; 3]) -> __m512 {
    let mut o = [0i32; W];
    let mut w = [[0f32; W]; 3];
    _mm512_storeu_si512(o.as_mut_ptr() as *mut _, off);
    for a in 0..3 {
        _mm512_storeu_ps(w[a].as_mut_ptr(), f[a]);
    }
    let mut out = [0f32; W];
    for l in 0..W {
        if m & (1 << l) != 0 {
            out[l] = scalar::corners_any(v, o[l] as usize, [w[0][l], w[1][l], w[2][l]]);
        }
    }
    _mm512_loadu_ps(out.as_ptr())
}

/// Table lookup with linear interpolation: `(i, w)` from a clamped position.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn table_pos(x: __m512, top: f32, imax: i32) -> (__m512i, __m512) {
    // As in `cell`: the float clamp (NaN to 0) keeps the index non-negative.
    let x = _mm512_min_ps(_mm512_max_ps(x, _mm512_setzero_ps()), _mm512_set1_ps(top));
    let i = _mm512_min_epi32(_mm512_cvttps_epi32(x), _mm512_set1_epi32(imax));
    (i, _mm512_sub_ps(x, _mm512_cvtepi32_ps(i)))
}

#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn lookup(m: __mmask16, i: __m512i, w: __m512, t: *const f32) -> __m512 {
    let a = gather_f32(m, i, t);
    let b = gather_f32(m, _mm512_add_epi32(i, _mm512_set1_epi32(1)), t);
    lerp(a, b, w)
}

/// Entries `i` and `i + 1` of a 32-bit table for 16 lanes with two 64-bit gathers
/// (half the element loads of two 32-bit gathers), split into (entry i, entry i + 1).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn gather_pairs(m: __mmask16, i: __m512i, t: *const u32) -> (__m512i, __m512i) {
    let z = _mm512_setzero_si512();
    let lo = _mm512_mask_i32gather_epi64::<4>(z, m as u8, _mm512_castsi512_si256(i), t as *const _);
    let hi = _mm512_mask_i32gather_epi64::<4>(
        z,
        (m >> 8) as u8,
        _mm512_extracti64x4_epi64::<1>(i),
        t as *const _,
    );
    let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    (
        _mm512_permutex2var_epi32(lo, even, hi),
        _mm512_permutex2var_epi32(lo, odd, hi),
    )
}

/// The packed colour of a batch's lanes, as its opacity lookup left it.
#[derive(Clone, Copy)]
enum Colour {
    /// One entry per lane (nearest lookup).
    Entry(__m512i),
    /// Not fetched yet: gathered at (`i`, weight) for the lanes that turn out to have
    /// opacity (interpolated lookup).
    Later(__m512i, __m512),
}

/// The table entry nearest each lane's position `x` (clamped like [`table_pos`]'s).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn nearest_entry(x: __m512) -> __m512i {
    // max first: NaN becomes 0. The conversion rounds to nearest, ties to even, as the
    // scalar path's (the AVX2 path's measurement).
    let x = _mm512_min_ps(
        _mm512_max_ps(x, _mm512_setzero_ps()),
        _mm512_set1_ps((LUT_SIZE - 1) as f32),
    );
    _mm512_cvtps_epi32(x)
}

/// Opacity and packed colour of entry `i` per lane of `m` (zero elsewhere): the
/// interleaved table read as 32-bit pairs by [`gather_pairs`], at index `2i`.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn nearest_alpha_rgb(m: __mmask16, i: __m512i, t: &[[u32; 2]]) -> (__m512, __m512i) {
    debug_assert_eq!(t.len(), LUT_SIZE + 1);
    let (a, c) = gather_pairs(m, _mm512_add_epi32(i, i), t.as_ptr() as *const u32);
    (_mm512_castsi512_ps(a), c)
}

/// Colour channels of packed entries, in units of 1/1023.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn rgb_channels(c: __m512i) -> [__m512; 3] {
    let q = _mm512_set1_epi32(1023);
    // Shifts by immediates: no shift-count vectors held in registers.
    let f = |x: __m512i| _mm512_cvtepi32_ps(_mm512_and_si512(x, q));
    [
        f(c),
        f(_mm512_srli_epi32::<10>(c)),
        f(_mm512_srli_epi32::<20>(c)),
    ]
}

/// Opacity at table position `(i, w)`.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn lookup_alpha(m: __mmask16, i: __m512i, w: __m512, t: *const f32) -> __m512 {
    let (a, b) = gather_pairs(m, i, t as *const u32);
    lerp(_mm512_castsi512_ps(a), _mm512_castsi512_ps(b), w)
}

/// Straight colour at table position `(i, w)` from the packed 10-10-10 table, in units
/// of 1/1023 (callers fold the scale into their weights: one multiply, not three).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn lookup_rgb(m: __mmask16, i: __m512i, w: __m512, t: *const u32) -> [__m512; 3] {
    let (a, b) = gather_pairs(m, i, t);
    let (a, b) = (rgb_channels(a), rgb_channels(b));
    [0, 1, 2].map(|k| lerp(a[k], b[k], w))
}

/// Slots of the refining hash for cells `c`; lanes whose bit is set.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn filter_keep(f: &Filter, m: __mmask16, c: [__m512i; 3]) -> __mmask16 {
    let t = &f.tables.h;
    let p = _mm512_set1_epi32(HASH_PRIME as i32);
    let reduce = |s: __m512i| {
        // s < 2P < 2^32: subtract P where s >= P (unsigned).
        let ge = _mm512_cmpge_epu32_mask(s, p);
        _mm512_mask_sub_epi32(s, ge, s, p)
    };
    let s = reduce(_mm512_add_epi32(
        gather_u32(m, c[0], t[0].as_ptr()),
        gather_u32(m, c[1], t[1].as_ptr()),
    ));
    let s = reduce(_mm512_add_epi32(s, gather_u32(m, c[2], t[2].as_ptr())));
    let slot = _mm512_and_si512(s, _mm512_set1_epi32(f.tables.mask as i32));
    let word = gather_u32(m, _mm512_srli_epi32::<5>(slot), f.words.as_ptr());
    let bit = _mm512_srlv_epi32(word, _mm512_and_si512(slot, _mm512_set1_epi32(31)));
    _mm512_mask_test_epi32_mask(m, bit, _mm512_set1_epi32(1))
}

/// The same as [`filter_keep`] for power-of-two leaves, looking the bit up once per run
/// of lanes in one leaf (along a ray a batch crosses only a few leaves); batches with
/// more than four runs use the gathers.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn filter_keep_runs(f: &Filter, m: __mmask16, c: [__m512i; 3], shift: u32) -> __mmask16 {
    let count = _mm_cvtsi32_si128(shift as i32);
    let mut starts: __mmask16 = 1;
    for cc in c {
        let l = _mm512_srl_epi32(cc, count);
        // Each lane against the lane before it (lane 0 always starts a run).
        let prev = _mm512_alignr_epi32::<15>(l, l);
        starts |= _mm512_cmpneq_epi32_mask(l, prev);
    }
    if starts.count_ones() > 4 {
        return filter_keep(f, m, c);
    }
    let mut cells = [[0u32; W]; 3];
    for a in 0..3 {
        _mm512_storeu_si512(cells[a].as_mut_ptr() as *mut _, c[a]);
    }
    let mut keep: u32 = 0;
    let mut s = starts as u32;
    while s != 0 {
        let l = s.trailing_zeros() as usize;
        s &= s - 1;
        let end = if s == 0 { W as u32 } else { s.trailing_zeros() };
        if f.keeps(
            cells[0][l] as usize,
            cells[1][l] as usize,
            cells[2][l] as usize,
        ) {
            keep |= ((1u32 << end) - 1) & !((1u32 << l) - 1);
        }
    }
    m & keep as __mmask16
}

/// Whether [`differences_u8_linear`] cannot serve these lanes (then `shade` takes the
/// general path: six clamped trilinear samples).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn grad_is_slow<const K: u8>(g: &Geo, m: __mmask16, c: [__m512i; 3]) -> bool {
    if K != U8 || (g.tables.is_some() && g.shape.is_none()) {
        return true;
    }
    let one = _mm512_set1_epi32(1);
    let face = (0..3).any(|a| {
        _mm512_mask_cmplt_epi32_mask(m, c[a], one) != 0
            || _mm512_mask_cmpgt_epi32_mask(m, c[a], _mm512_sub_epi32(g.cmax[a], one)) != 0
    });
    // In power-of-two bricks, local coordinates 1 ..= B − 2 keep x − 1 … x + 2 (and y,
    // z) inside the cell's brick.
    face || g.shape.is_some_and(|(_, side_less_one, _, _)| {
        let top = _mm512_sub_epi32(side_less_one, one);
        c.iter().any(|&ca| {
            let l = _mm512_and_si512(ca, side_less_one);
            _mm512_mask_cmplt_epi32_mask(m, l, one) != 0
                || _mm512_mask_cmpgt_epi32_mask(m, l, top) != 0
        })
    })
}

/// Central differences `T(p + e_a) − T(p − e_a)` of 8-bit data in the linear layout from
/// twelve row gathers instead of the general path's twenty-four: the four rows of the
/// sample's cell read one voxel early give both x-neighbours' cells (bytes x−1 … x+2),
/// and four more rows on each side give y and z. Valid when every lane's cell is at
/// least one voxel inside each face (no clamping; every read stays in the array);
/// `None` otherwise.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn differences_u8_linear<const K: u8>(
    g: &Geo,
    m: __mmask16,
    c: [__m512i; 3],
    f: [__m512; 3],
    given: Option<[__m512i; 4]>,
) -> Option<[__m512; 3]> {
    if given.is_none() && grad_is_slow::<K>(g, m, c) {
        return None;
    }
    let z = _mm512_setzero_si512();
    let ff = _mm512_set1_epi32(0xFF);
    let row = |o: __m512i| _mm512_mask_i32gather_epi32::<1>(z, m, o, g.ptr as *const _);
    let byte = |w: __m512i, k: u32| {
        _mm512_cvtepi32_ps(_mm512_and_si512(
            _mm512_srlv_epi32(w, _mm512_set1_epi32(8 * k as i32)),
            ff,
        ))
    };
    // Interpolated along x at weight fx from bytes (k, k + 1) of a row.
    let along_x = |w: __m512i, k: u32| lerp(byte(w, k), byte(w, k + 1), f[0]);
    let off = offset(g, m, c);
    let (sy, sz) = (g.dy, g.dz);
    let at = |dy: i32, dz: i32| {
        let o = _mm512_add_epi32(
            off,
            _mm512_add_epi32(
                _mm512_mullo_epi32(sy, _mm512_set1_epi32(dy)),
                _mm512_mullo_epi32(sz, _mm512_set1_epi32(dz)),
            ),
        );
        row(o)
    };
    // Rows (y + j, z + k) read from x − 1: bytes x−1, x, x+1, x+2.
    let early = |dy: i32, dz: i32| {
        let o = _mm512_add_epi32(
            _mm512_sub_epi32(off, g.dx),
            _mm512_add_epi32(
                _mm512_mullo_epi32(sy, _mm512_set1_epi32(dy)),
                _mm512_mullo_epi32(sz, _mm512_set1_epi32(dz)),
            ),
        );
        row(o)
    };
    let (r00, r10, r01, r11) = match given {
        Some(r) => (r[0], r[1], r[2], r[3]),
        None => (early(0, 0), early(1, 0), early(0, 1), early(1, 1)),
    };
    // The cell's four rows interpolated along x, from the early rows' bytes 1 and 2.
    let (x00, x10, x01, x11) = (
        along_x(r00, 1),
        along_x(r10, 1),
        along_x(r01, 1),
        along_x(r11, 1),
    );
    let bilerp = |a: __m512, b: __m512, c2: __m512, d: __m512| {
        lerp(lerp(a, b, f[1]), lerp(c2, d, f[1]), f[2])
    };
    let gx = _mm512_sub_ps(
        bilerp(
            along_x(r00, 2),
            along_x(r10, 2),
            along_x(r01, 2),
            along_x(r11, 2),
        ),
        bilerp(
            along_x(r00, 0),
            along_x(r10, 0),
            along_x(r01, 0),
            along_x(r11, 0),
        ),
    );
    let (ym0, ym1, yp0, yp1) = (at(-1, 0), at(-1, 1), at(2, 0), at(2, 1));
    let gy = _mm512_sub_ps(
        bilerp(x10, along_x(yp0, 0), x11, along_x(yp1, 0)),
        bilerp(along_x(ym0, 0), x00, along_x(ym1, 0), x01),
    );
    let (zm0, zm1, zp0, zp1) = (at(0, -1), at(1, -1), at(0, 2), at(1, 2));
    let gz = _mm512_sub_ps(
        bilerp(x01, x11, along_x(zp0, 0), along_x(zp1, 0)),
        bilerp(along_x(zm0, 0), along_x(zm1, 0), x00, x10),
    );
    Some([gx, gy, gz])
}

/// Lanes of `m` whose cells `c` lie in a sub-block the mask keeps.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn block_keep(
    m: __mmask16,
    c: [__m512i; 3],
    (words, tx, txy): (*const u32, __m512i, __m512i),
) -> __mmask16 {
    // `BlockMask::bit`: the cell's tile (16³ cells, one line) times 512, plus its
    // sub-block's place in the tile's 8³.
    const T: u32 = super::blocks::TILE_CELL_SHIFT;
    let tile = _mm512_add_epi32(
        _mm512_srli_epi32::<T>(c[0]),
        _mm512_add_epi32(
            _mm512_mullo_epi32(_mm512_srli_epi32::<T>(c[1]), tx),
            _mm512_mullo_epi32(_mm512_srli_epi32::<T>(c[2]), txy),
        ),
    );
    let within = _mm512_or_si512(
        _mm512_and_si512(_mm512_srli_epi32::<1>(c[0]), _mm512_set1_epi32(7)),
        _mm512_or_si512(
            _mm512_and_si512(_mm512_slli_epi32::<2>(c[1]), _mm512_set1_epi32(7 << 3)),
            _mm512_and_si512(_mm512_slli_epi32::<5>(c[2]), _mm512_set1_epi32(7 << 6)),
        ),
    );
    let t = _mm512_or_si512(_mm512_slli_epi32::<9>(tile), within);
    let word = gather_u32(m, _mm512_srli_epi32::<5>(t), words);
    let bit = _mm512_srlv_epi32(word, _mm512_and_si512(t, _mm512_set1_epi32(31)));
    _mm512_mask_test_epi32_mask(m, bit, _mm512_set1_epi32(1))
}

/// `Lighting::shade` on the lanes of `m`.
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn shade<const K: u8>(
    sh: &Shared,
    g: &Geo,
    v: &View,
    m: __mmask16,
    p: [__m512; 3],
    c: [__m512i; 3],
    f: [__m512; 3],
    to_eye: [__m512; 3],
    rgb: [__m512; 3],
    rows: Option<[__m512i; 4]>,
) -> [__m512; 3] {
    let light = sh.light.as_ref().expect("shade only with lighting");
    let one = _mm512_set1_ps(1.0);
    let mut grad = [_mm512_setzero_ps(); 3];
    let fast = differences_u8_linear::<K>(g, m, c, f, rows);
    if let Some(d) = fast {
        for a in 0..3 {
            grad[a] = _mm512_mul_ps(d[a], _mm512_set1_ps(sh.grad_scale[a]));
        }
    }
    for a in (0..3).filter(|_| fast.is_none()) {
        let mut val = [_mm512_setzero_ps(); 2];
        for (s, sign) in [1.0f32, -1.0].into_iter().enumerate() {
            let (ca, fa) = cell(
                _mm512_add_ps(p[a], _mm512_set1_ps(sign)),
                g.top[a],
                g.cmax[a],
            );
            let mut cc = c;
            let mut ff = f;
            cc[a] = ca;
            ff[a] = fa;
            val[s] = trilinear::<K>(g, v, m, offset(g, m, cc), ff);
        }
        grad[a] = _mm512_mul_ps(
            _mm512_sub_ps(val[0], val[1]),
            _mm512_set1_ps(sh.grad_scale[a]),
        );
    }
    let len2 = _mm512_fmadd_ps(
        grad[0],
        grad[0],
        _mm512_fmadd_ps(grad[1], grad[1], _mm512_mul_ps(grad[2], grad[2])),
    );
    let len = _mm512_sqrt_ps(len2);
    let dot = _mm512_fmadd_ps(
        grad[0],
        to_eye[0],
        _mm512_fmadd_ps(grad[1], to_eye[1], _mm512_mul_ps(grad[2], to_eye[2])),
    );
    let lit = _mm512_mask_cmp_ps_mask::<_CMP_GT_OQ>(m, len, _mm512_set1_ps(light.min_gradient));
    let cos = _mm512_abs_ps(_mm512_maskz_div_ps(lit, dot, len));
    let spec = match light.whole_shininess {
        Some(e) => {
            // c^e on c clamped to [0, 1] (the table's domain).
            let acc = super::pow_whole(_mm512_min_ps(cos, one), e, |a, b| _mm512_mul_ps(a, b));
            _mm512_maskz_mov_ps(lit, acc)
        }
        None => {
            let (pi, pw) = table_pos(
                _mm512_mul_ps(cos, _mm512_set1_ps(light.pow_scale)),
                light.pow_scale,
                (light.pow.len() - 3) as i32,
            );
            lookup(lit, pi, pw, light.pow.as_ptr())
        }
    };
    let diff = _mm512_mask_blend_ps(lit, one, cos);
    let k = _mm512_fmadd_ps(
        _mm512_set1_ps(light.diffuse),
        diff,
        _mm512_set1_ps(light.ambient),
    );
    let s = _mm512_mul_ps(_mm512_set1_ps(light.specular), spec);
    rgb.map(|c| _mm512_fmadd_ps(c, k, s))
}

#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
fn shift_up<const IMM: i32>(x: __m512, fill: __m512) -> __m512 {
    _mm512_castsi512_ps(_mm512_alignr_epi32::<IMM>(
        _mm512_castps_si512(x),
        _mm512_castps_si512(fill),
    ))
}

/// Prefetches the cache lines that lanes 0, 4, 8 and 12 will read `PREFETCH_AHEAD`
/// samples further along the ray (the four corner rows of each cell).
#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn prefetch(g: &Geo, p: [__m512; 3], d: [__m512; 3], size: usize) {
    let ahead = _mm512_set1_ps(PREFETCH_AHEAD as f32);
    let mut c = [_mm512_setzero_si512(); 3];
    for a in 0..3 {
        c[a] = cell(_mm512_fmadd_ps(d[a], ahead, p[a]), g.top[a], g.cmax[a]).0;
    }
    let off = offset(g, 0x1111, c);
    let mut o = [[0u32; W]; 4];
    for (r, delta) in [_mm512_setzero_si512(), g.dy, g.dz, g.dyz]
        .into_iter()
        .enumerate()
    {
        _mm512_storeu_si512(o[r].as_mut_ptr() as *mut _, _mm512_add_epi32(off, delta));
    }
    for row in &o {
        for l in [0, 4, 8, 12] {
            // Prefetch never faults; the address stays inside the allocation anyway.
            let q = g.ptr.wrapping_add(row[l] as usize * size);
            _mm_prefetch::<_MM_HINT_T0>(q as *const i8);
        }
    }
}

/// A batch whose voxels are fetched: lanes, positions, cells, weights, the early rows
/// (shaded 8-bit batches) and the interpolated values.
type Fetched = (
    __mmask16,
    [__m512; 3],
    [__m512i; 3],
    [__m512; 3],
    Option<[__m512i; 4]>,
    __m512,
);

/// Samples that passed the block mask and wait for a full batch: their positions.
struct Pending {
    p: [[f32; 2 * W]; 3],
    len: usize,
}

#[target_feature(enable = "avx512f,avx2,fma,popcnt,bmi1")]
#[inline]
unsafe fn run<const K: u8, const M: u8>(
    sh: &Shared,
    v: &View,
    g: &Geo,
    ray: &RaySetup,
    ranges: &[Range<u32>],
    filter: Option<&Filter>,
) -> Raw {
    let mut out = Raw::default();
    let mut it = Indices::new(ranges, ray.span.count);
    let zero = _mm512_setzero_ps();
    let one = _mm512_set1_ps(1.0);
    let d = ray.d.map(|x| _mm512_set1_ps(x));
    let to_eye = ray.to_eye.map(|x| _mm512_set1_ps(x));
    let mut trans = one;
    let mut acc = [zero; 3];
    let mut best = _mm512_set1_ps(f32::NEG_INFINITY);
    let chan = [sh.chan[3].as_ptr(); 4];
    let lo = _mm512_set1_ps(sh.lo);
    let scale = _mm512_set1_ps(sh.scale);
    let dvr = M != MIP;
    let shaded = M == SHADED;
    // Compositing reads a batch's voxels one turn after they were fetched: the next
    // batch's gathers then enter the reorder window ahead of this batch's classification
    // and compositing instead of behind them (1.01–1.06 faster; MIP's turn is one max).
    let pipelined = dvr;
    debug_assert_eq!(M, compositing(sh));
    let size = match K {
        U8 => 1,
        U16 | I16 => 2,
        _ => 4,
    };
    // MIP packs the batches the block mask thins out (and the short ends of ranges) into
    // full ones before any voxel is fetched: the positions of the surviving lanes wait in
    // `pending`. With the gathers a batch ahead (DVR) packing no longer pays — foot 1.04–1.08
    // and fuel 1.03–1.05 faster without it, the others and shaded frames 0.98–1.03 — so
    // DVR fetches partial batches as they come.
    let pack = M == MIP;
    let mut pending = Pending {
        p: [[0.0; 2 * W]; 3],
        len: 0,
    };
    let mut exhausted = false;
    let mut evaluated = 0u32;
    // Batches after one the block mask kept whole skip its test (`blocks::TRUSTED_AFTER_FULL`).
    let trust_after_full: u32 = if dvr { sh.trust_after_full } else { 0 };
    let mut trusted = 0u32;
    // A batch whose voxels are fetched, composited in the next turn.
    let mut held: Option<Fetched> = None;
    let nearest = sh.nearest;
    let iota = _mm512_setr_ps(
        0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0,
    );
    loop {
        // The next batch to evaluate: positions and lanes.
        let (m, p, cells) = loop {
            if pending.len >= W || (exhausted && pending.len > 0) {
                let take = pending.len.min(W);
                let m: __mmask16 = if take == W {
                    0xFFFF
                } else {
                    (1u16 << take) - 1
                };
                let p = [0, 1, 2].map(|a| _mm512_loadu_ps(pending.p[a].as_ptr()));
                let rest = pending.len - take;
                for a in 0..3 {
                    let tail = _mm512_loadu_ps(pending.p[a].as_ptr().add(W));
                    _mm512_storeu_ps(pending.p[a].as_mut_ptr(), tail);
                }
                pending.len = rest;
                break (m, Some(p), None);
            }
            if exhausted {
                break (0, None, None);
            }
            // Mostly the next sixteen samples are consecutive; otherwise the rest of the
            // range goes as a partial batch into the packing below, never an index list
            // across ranges (that scalar list cost 1–6 % of a frame).
            let (n, base) = match it.run_of(W as u32) {
                Some(first) => (W, first),
                None => match it.rest_of_range(W as u32) {
                    Some((first, n)) => (n as usize, first),
                    None => {
                        exhausted = true;
                        continue;
                    }
                },
            };
            let mut m: __mmask16 = if n == W { 0xFFFF } else { (1u16 << n) - 1 };
            let b = ray.point(sh, base);
            let pb = [b[0] as f32, b[1] as f32, b[2] as f32];
            let p = [0, 1, 2].map(|a| _mm512_fmadd_ps(iota, d[a], _mm512_set1_ps(pb[a])));
            if sh.prefetch {
                prefetch(g, p, d, size);
            }
            if filter.is_none() && g.blocks.is_none() && m == 0xFFFF {
                break (m, Some(p), None);
            }
            let c = [0, 1, 2].map(|a| cell(p[a], g.top[a], g.cmax[a]).0);
            if let Some(fl) = filter {
                let keep = match fl.tables.leaf_shift {
                    Some(shift) => filter_keep_runs(fl, m, c, shift),
                    None => filter_keep(fl, m, c),
                };
                out.skipped += m.count_ones() - keep.count_ones();
                m = keep;
            }
            if let Some(bm) = g.blocks {
                if trusted > 0 {
                    trusted -= 1;
                } else {
                    let keep = block_keep(m, c, bm);
                    out.block_skipped += m.count_ones() - keep.count_ones();
                    if keep == m && m == 0xFFFF {
                        trusted = trust_after_full;
                    }
                    m = keep;
                }
            }
            if m == 0 {
                continue;
            }
            if pending.len == 0 && (m == 0xFFFF || !pack) {
                break (m, Some(p), Some(c));
            }
            let at = pending.len;
            for (dst, pa) in pending.p.iter_mut().zip(p) {
                let packed = _mm512_maskz_compress_ps(m, pa);
                _mm512_storeu_ps(dst.as_mut_ptr().add(at), packed);
            }
            pending.len += m.count_ones() as usize;
        };
        let next = p.map(|p| {
            // A batch that passed the mask whole keeps the cells the mask test found.
            let (c, f) = match cells {
                Some(c) => (c, [0, 1, 2].map(|a| weight(p[a], g.top[a], c[a]))),
                None => {
                    let (cx, fx) = cell(p[0], g.top[0], g.cmax[0]);
                    let (cy, fy) = cell(p[1], g.top[1], g.cmax[1]);
                    let (cz, fz) = cell(p[2], g.top[2], g.cmax[2]);
                    ([cx, cy, cz], [fx, fy, fz])
                }
            };
            evaluated += m.count_ones();
            let off = offset(g, m, c);
            // Shaded 8-bit linear batches read the cells' rows one voxel early: the same four
            // gathers give the value (bytes 1, 2) and half the gradient (bytes 0…3).
            let rows = if K == U8 && dvr && shaded && !grad_is_slow::<K>(g, m, c) {
                let z = _mm512_setzero_si512();
                let base = _mm512_sub_epi32(off, g.dx);
                let ptr = g.ptr as *const _;
                Some([
                    _mm512_mask_i32gather_epi32::<1>(z, m, base, ptr),
                    _mm512_mask_i32gather_epi32::<1>(z, m, _mm512_add_epi32(base, g.dy), ptr),
                    _mm512_mask_i32gather_epi32::<1>(z, m, _mm512_add_epi32(base, g.dz), ptr),
                    _mm512_mask_i32gather_epi32::<1>(z, m, _mm512_add_epi32(base, g.dyz), ptr),
                ])
            } else {
                None
            };
            let value = match rows {
                Some(r) => {
                    let ff = _mm512_set1_epi32(0xFF);
                    let x = |w: __m512i| {
                        let b1 =
                            _mm512_cvtepi32_ps(_mm512_and_si512(_mm512_srli_epi32::<8>(w), ff));
                        let b2 =
                            _mm512_cvtepi32_ps(_mm512_and_si512(_mm512_srli_epi32::<16>(w), ff));
                        lerp(b1, b2, f[0])
                    };
                    let (x00, x10, x01, x11) = (x(r[0]), x(r[1]), x(r[2]), x(r[3]));
                    lerp(lerp(x00, x10, f[1]), lerp(x01, x11, f[1]), f[2])
                }
                None => trilinear::<K>(g, v, m, off, f),
            };
            (m, p, c, f, rows, value)
        });
        let (m, p, c, f, rows, value) = take_turn!(held, next, pipelined);
        if !dvr {
            best = _mm512_mask_max_ps(best, m, value, best);
            continue;
        }
        let x = _mm512_mul_ps(_mm512_sub_ps(value, lo), scale);
        let (alpha, colour) = if nearest {
            let (a, c) = nearest_alpha_rgb(m, nearest_entry(x), &sh.alpha_rgb10);
            (a, Colour::Entry(c))
        } else {
            let (ti, tw) = table_pos(x, (LUT_SIZE - 1) as f32, (LUT_SIZE - 2) as i32);
            (lookup_alpha(m, ti, tw, chan[3]), Colour::Later(ti, tw))
        };
        // Lanes with a value (NaN is missing data; integer voxels have none) and some
        // opacity.
        let live = match K {
            F32 => _mm512_mask_cmp_ps_mask::<_CMP_ORD_Q>(m, value, value),
            _ => m,
        };
        let am = _mm512_mask_cmp_ps_mask::<_CMP_GT_OQ>(live, alpha, zero);
        if am == 0 {
            continue;
        }
        let mut rgb = match colour {
            Colour::Entry(c) => rgb_channels(c),
            Colour::Later(ti, tw) => lookup_rgb(am, ti, tw, sh.rgb10.as_ptr()),
        };
        if shaded {
            // Shading adds a specular term: it needs the colour itself.
            let unit = _mm512_set1_ps(1.0 / 1023.0);
            rgb = rgb.map(|x| _mm512_mul_ps(x, unit));
            rgb = shade::<K>(sh, g, v, am, p, c, f, to_eye, rgb, rows);
        }
        let a = _mm512_maskz_mov_ps(am, alpha);
        // Transmittance in front of each lane: exclusive prefix product of (1 - a).
        let mut incl = _mm512_sub_ps(one, a);
        incl = _mm512_mul_ps(incl, shift_up::<15>(incl, one));
        incl = _mm512_mul_ps(incl, shift_up::<14>(incl, one));
        incl = _mm512_mul_ps(incl, shift_up::<12>(incl, one));
        incl = _mm512_mul_ps(incl, shift_up::<8>(incl, one));
        let excl = shift_up::<15>(incl, one);
        let wgt = _mm512_mul_ps(_mm512_mul_ps(excl, trans), a);
        for ch in 0..3 {
            acc[ch] = _mm512_mask3_fmadd_ps(wgt, rgb[ch], acc[ch], am);
        }
        trans = _mm512_mul_ps(trans, _mm512_permutexvar_ps(_mm512_set1_epi32(15), incl));
        if let Some(tm) = sh.t_min {
            if _mm512_cvtss_f32(trans) <= tm {
                out.terminated = true;
                break;
            }
        }
    }
    out.evaluated += evaluated;
    if pipelined && out.terminated {
        // Read but never composited.
        out.evaluated -= held.map_or(0, |h| h.0.count_ones());
    }
    // Unshaded colours were composited in units of 1/1023 (`lookup_rgb`).
    let unit = if shaded { 1.0 } else { 1.0 / 1023.0 };
    out.rgb = acc.map(|a| _mm512_reduce_add_ps(a) * unit);
    out.transmittance = _mm512_cvtss_f32(trans);
    if !dvr {
        out.max = _mm512_reduce_max_ps(best);
    }
    out
}
