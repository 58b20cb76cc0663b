//! The portable path: the kernel one sample at a time in single precision.

use super::layout::{View, VoxelRef};
use super::{Filter, Indices, Raw, RaySetup, Shared};
use crate::scene::Mode;
use crate::transfer::LUT_SIZE;

/// Voxel types read natively (converted per sample, never per volume).
pub(crate) trait Native: Copy {
    fn f(self) -> f32;
}
impl Native for u8 {
    #[inline(always)]
    fn f(self) -> f32 {
        self as f32
    }
}
impl Native for u16 {
    #[inline(always)]
    fn f(self) -> f32 {
        self as f32
    }
}
impl Native for i16 {
    #[inline(always)]
    fn f(self) -> f32 {
        self as f32
    }
}
impl Native for f32 {
    #[inline(always)]
    fn f(self) -> f32 {
        self
    }
}

/// Lower corner and weight of a cell along one axis, clamped as `interp::trilinear` does.
#[inline(always)]
pub(crate) fn axis(x: f32, n: usize) -> (usize, f32) {
    let top = (n - 1) as f32;
    let x = x.clamp(0.0, top);
    let i = (x as usize).min(n.saturating_sub(2));
    (i, x - i as f32)
}

/// Trilinear interpolation at index-space point `p`.
#[inline(always)]
pub(crate) fn trilinear<T: Native>(data: &[T], v: &View, p: [f32; 3]) -> f32 {
    let (i, fx) = axis(p[0], v.dims[0]);
    let (j, fy) = axis(p[1], v.dims[1]);
    let (k, fz) = axis(p[2], v.dims[2]);
    corners(data, v, v.cell_offset(i, j, k), [fx, fy, fz])
}

#[inline(always)]
fn corners<T: Native>(data: &[T], v: &View, o: usize, f: [f32; 3]) -> f32 {
    let [dx, dy, dz] = v.delta;
    let lerp = |a: f32, b: f32, w: f32| a + (b - a) * w;
    let at = |o: usize| data[o].f();
    let c00 = lerp(at(o), at(o + dx), f[0]);
    let c10 = lerp(at(o + dy), at(o + dy + dx), f[0]);
    let c01 = lerp(at(o + dz), at(o + dz + dx), f[0]);
    let c11 = lerp(at(o + dy + dz), at(o + dy + dz + dx), f[0]);
    lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
}

/// Classification: straight RGB and corrected opacity at value `v`.
#[inline(always)]
pub(crate) fn classify(sh: &Shared, v: f32) -> [f32; 4] {
    let x = ((v - sh.lo) * sh.scale).clamp(0.0, (LUT_SIZE - 1) as f32);
    if sh.nearest {
        // Ties to even, as the SIMD paths' conversions round.
        let i = x.round_ties_even() as usize;
        return [0, 1, 2, 3].map(|c| sh.chan[c][i]);
    }
    let i = (x as usize).min(LUT_SIZE - 2);
    let w = x - i as f32;
    let mut out = [0.0; 4];
    for (c, o) in out.iter_mut().enumerate() {
        let (a, b) = (sh.chan[c][i], sh.chan[c][i + 1]);
        *o = a + (b - a) * w;
    }
    out
}

/// `Lighting::shade` in single precision.
#[inline(always)]
pub(crate) fn shade<T: Native>(
    sh: &Shared,
    data: &[T],
    v: &View,
    p: [f32; 3],
    to_eye: [f32; 3],
    rgb: [f32; 3],
) -> [f32; 3] {
    let light = sh.light.as_ref().expect("shade only with lighting");
    let mut g = [0.0f32; 3];
    for (a, ga) in g.iter_mut().enumerate() {
        let (mut hi, mut lo) = (p, p);
        hi[a] += 1.0;
        lo[a] -= 1.0;
        *ga = (trilinear(data, v, hi) - trilinear(data, v, lo)) * sh.grad_scale[a];
    }
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let (diff, spec) = if len > light.min_gradient {
        let c = ((g[0] * to_eye[0] + g[1] * to_eye[1] + g[2] * to_eye[2]) / len).abs();
        (c, light.pow(c))
    } else {
        (1.0, 0.0)
    };
    let k = light.ambient + light.diffuse * diff;
    let s = light.specular * spec;
    [rgb[0] * k + s, rgb[1] * k + s, rgb[2] * k + s]
}

pub(crate) fn render(
    sh: &Shared,
    v: &View,
    ray: &RaySetup,
    ranges: &[std::ops::Range<u32>],
    filter: Option<&Filter>,
) -> Raw {
    match v.data {
        VoxelRef::U8(d) => run(sh, d, v, ray, ranges, filter),
        VoxelRef::U16(d) => run(sh, d, v, ray, ranges, filter),
        VoxelRef::I16(d) => run(sh, d, v, ray, ranges, filter),
        VoxelRef::F32(d) => run(sh, d, v, ray, ranges, filter),
    }
}

/// Samples per f64 position refresh.
const BATCH: usize = 16;

fn run<T: Native>(
    sh: &Shared,
    data: &[T],
    v: &View,
    ray: &RaySetup,
    ranges: &[std::ops::Range<u32>],
    filter: Option<&Filter>,
) -> Raw {
    let mut out = Raw::default();
    let mut idx = [0u32; BATCH];
    let mut it = Indices::new(ranges, ray.span.count);
    let mut t = 1.0f32;
    let mut rgb = [0.0f32; 3];
    let mut best = f32::NEG_INFINITY;
    let d = ray.d;
    'batches: loop {
        let n = it.fill(&mut idx);
        if n == 0 {
            break;
        }
        let base = idx[0];
        let b = ray.point(sh, base);
        let pb = [b[0] as f32, b[1] as f32, b[2] as f32];
        for &i in &idx[..n] {
            let r = (i - base) as f32;
            let p = [pb[0] + r * d[0], pb[1] + r * d[1], pb[2] + r * d[2]];
            let (ci, fx) = axis(p[0], v.dims[0]);
            let (cj, fy) = axis(p[1], v.dims[1]);
            let (ck, fz) = axis(p[2], v.dims[2]);
            if let Some(f) = filter {
                if !f.keeps(ci, cj, ck) {
                    out.skipped += 1;
                    continue;
                }
            }
            if let Some(bm) = &sh.blocks {
                if !bm.keeps([ci, cj, ck]) {
                    out.block_skipped += 1;
                    continue;
                }
            }
            out.evaluated += 1;
            let value = corners(data, v, v.cell_offset(ci, cj, ck), [fx, fy, fz]);
            match sh.mode {
                Mode::Mip | Mode::MinIp | Mode::Average | Mode::Isosurface { .. } => {
                    best = best.max(value)
                }
                Mode::Dvr => {
                    // NaN (missing data) adds nothing, as in the reference.
                    if value.is_nan() {
                        continue;
                    }
                    let c = classify(sh, value);
                    if c[3] <= 0.0 {
                        continue;
                    }
                    let mut col = [c[0], c[1], c[2]];
                    if sh.light.is_some() {
                        col = shade(sh, data, v, p, ray.to_eye, col);
                    }
                    let w = t * c[3];
                    rgb[0] += w * col[0];
                    rgb[1] += w * col[1];
                    rgb[2] += w * col[2];
                    t -= w;
                    if let Some(tm) = sh.t_min {
                        if t <= tm {
                            out.terminated = true;
                            break 'batches;
                        }
                    }
                }
            }
        }
    }
    out.rgb = rgb;
    out.transmittance = t;
    out.max = best;
    out
}

/// Trilinear corners at offset `o` for any voxel type (the SIMD paths' rare fallback).
pub(crate) fn corners_any(v: &View, o: usize, f: [f32; 3]) -> f32 {
    match v.data {
        VoxelRef::U8(d) => corners(d, v, o, f),
        VoxelRef::U16(d) => corners(d, v, o, f),
        VoxelRef::I16(d) => corners(d, v, o, f),
        VoxelRef::F32(d) => corners(d, v, o, f),
    }
}
