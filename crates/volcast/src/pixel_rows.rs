//! Eight neighbouring pixel rays of one image row and their sample spans at once.
//!
//! The producer sets up a ray and its span for every pixel that some candidate's
//! footprint holds: about ten double-precision divisions and square roots each, a few
//! percent of a frame. Here the operations of [`RayGen::ray_at`] and
//! [`crate::ray::sample_span`] run lane by lane in the same order (so the rays and spans
//! are bit-identical), as loops over lanes without branches that the compiler
//! vectorises; on a CPU with AVX-512 or AVX2 they are built for it.

use crate::camera::Ray;
use crate::math::{ceil_fast, Vec3};
use crate::producer::RayGen;
use crate::ray::RaySpan;

/// Pixels in a row.
pub const LANES: usize = 8;

/// The rays through the pixel centres `(x0 + l + 0.5, y + 0.5)`, `l < LANES`, and their
/// sample spans (`None` where a ray misses the volume).
#[derive(Debug, Clone, Copy)]
pub struct PixelRow {
    pub rays: [Ray; LANES],
    pub spans: [Option<RaySpan>; LANES],
}

impl PixelRow {
    /// The row starting at pixel `(x0, y)` for the model-space box `lo`–`hi` and step `dt`.
    pub fn new(g: &RayGen, x0: u32, y: u32, (lo, hi): (Vec3, Vec3), dt: f64) -> PixelRow {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU reported AVX-512F.
                return unsafe { row_avx512(g, x0, y, lo, hi, dt) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU reported AVX2.
                return unsafe { row_avx2(g, x0, y, lo, hi, dt) };
            }
        }
        row(g, x0, y, lo, hi, dt)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn row_avx512(g: &RayGen, x0: u32, y: u32, lo: Vec3, hi: Vec3, dt: f64) -> PixelRow {
    row(g, x0, y, lo, hi, dt)
}

/// Four lanes of f64 a vector instead of two (no FMA: the same roundings as `row`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn row_avx2(g: &RayGen, x0: u32, y: u32, lo: Vec3, hi: Vec3, dt: f64) -> PixelRow {
    row(g, x0, y, lo, hi, dt)
}

/// `v / |v|` per lane, as [`Vec3::normalized`] computes it.
#[inline(always)]
fn normalize(v: &mut [[f64; LANES]; 3]) {
    for l in 0..LANES {
        let len = (v[0][l] * v[0][l] + v[1][l] * v[1][l] + v[2][l] * v[2][l]).sqrt();
        let s = 1.0 / len;
        for c in v.iter_mut() {
            c[l] *= s;
        }
    }
}

/// `m · v` per lane, as `Mat3 * Vec3` computes it (column by column).
#[inline(always)]
fn transform(g: &RayGen, v: &[[f64; LANES]; 3]) -> [[f64; LANES]; 3] {
    let c = &g.inv.cols;
    let mut out = [[0.0; LANES]; 3];
    for (i, o) in out.iter_mut().enumerate() {
        for l in 0..LANES {
            o[l] = c[0].get(i) * v[0][l] + c[1].get(i) * v[1][l] + c[2].get(i) * v[2][l];
        }
    }
    out
}

#[inline(always)]
fn row(g: &RayGen, x0: u32, y: u32, lo: Vec3, hi: Vec3, dt: f64) -> PixelRow {
    let sy = 1.0 - 2.0 * (y as f64 + 0.5) / g.h;
    let mut sx = [0.0; LANES];
    for (l, s) in sx.iter_mut().enumerate() {
        *s = 2.0 * ((x0 + l as u32) as f64 + 0.5) / g.w - 1.0;
    }
    let axes = |v: Vec3| [v.x, v.y, v.z];
    let (right, up) = (axes(g.right), axes(g.up));
    // Both projections: a vector per lane `base + right·(sx·a·aspect) + up·(sy·a)`, the
    // origin (orthographic, base = eye) or the direction (perspective, base = forward).
    let (base, a) = if g.ortho {
        (axes(g.eye), g.t)
    } else {
        (axes(g.forward), g.t)
    };
    let mut v = [[0.0; LANES]; 3];
    for (i, vi) in v.iter_mut().enumerate() {
        for l in 0..LANES {
            vi[l] = base[i] + right[i] * (sx[l] * a * g.aspect) + up[i] * (sy * a);
        }
    }
    let (origin, dir) = if g.ortho {
        let vo = axes(g.vol_origin);
        for (i, vi) in v.iter_mut().enumerate() {
            for x in vi.iter_mut() {
                *x -= vo[i];
            }
        }
        let o = transform(g, &v);
        let d = (g.inv * g.forward).normalized();
        (o, [[d.x; LANES], [d.y; LANES], [d.z; LANES]])
    } else {
        normalize(&mut v);
        let mut d = transform(g, &v);
        normalize(&mut d);
        let o = g.inv * (g.eye - g.vol_origin);
        ([[o.x; LANES], [o.y; LANES], [o.z; LANES]], d)
    };
    // `intersect_box` without its early exits (t0 only grows and t1 only shrinks, so "t0
    // > t1 after some axis" is "t0 > t1 after the last") and without its case for a zero
    // component d: then 1/d is infinite and the quotients are ±∞ (never a bound when o
    // lies between the planes, an empty interval when outside) or NaN (o on a plane),
    // which the compares below ignore as `f64::max` and `f64::min` do. Built for
    // AVX-512, the `max`/`min` forms themselves gave wrong spans here (caught by the
    // test below).
    let (lo, hi) = (axes(lo), axes(hi));
    let mut t0 = [0.0f64; LANES];
    let mut t1 = [f64::INFINITY; LANES];
    for i in 0..3 {
        for l in 0..LANES {
            let (o, inv) = (origin[i][l], 1.0 / dir[i][l]);
            let (p, q) = ((lo[i] - o) * inv, (hi[i] - o) * inv);
            let (a, b) = if p > q { (q, p) } else { (p, q) };
            t0[l] = if a > t0[l] { a } else { t0[l] };
            t1[l] = if b < t1[l] { b } else { t1[l] };
        }
    }
    let mut steps = [0.0f64; LANES];
    for l in 0..LANES {
        steps[l] = (t1[l] - t0[l]) / dt;
    }
    let ray = |l: usize| Ray {
        origin: Vec3::new(origin[0][l], origin[1][l], origin[2][l]),
        dir: Vec3::new(dir[0][l], dir[1][l], dir[2][l]),
    };
    let span = |l: usize| {
        if t1[l] <= t0[l] {
            return None;
        }
        let count = ceil_fast(steps[l]) as usize;
        (count > 0).then_some(RaySpan {
            t_entry: t0[l],
            t_exit: t1[l],
            count,
        })
    };
    PixelRow {
        rays: std::array::from_fn(ray),
        spans: std::array::from_fn(span),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Orbit};
    use crate::ray::sample_span;
    use crate::volume::{Volume, VoxelData};

    /// Against the scalar ray generator and `sample_span`, bit for bit: perspective and
    /// orthographic, oblique and axis-aligned views (directions with zero components),
    /// rays that miss the volume, a rotated and offset volume.
    #[test]
    fn rows_match_the_scalar_rays_and_spans_bit_for_bit() {
        let plain = Volume::new([9, 7, 5], VoxelData::U8(vec![0; 315].into())).unwrap();
        let turned = crate::volume::test_volumes::turned(plain.clone());
        let mut checked = [0usize; 2];
        let mut axis_parallel = 0;
        for v in [&plain, &turned] {
            for (az, el, ortho, zoom) in [
                (33.0, 12.0, false, 1.0),
                (33.0, 12.0, true, 1.0),
                (0.0, 0.0, true, 0.7),
                (90.0, 0.0, false, 0.5),
                (200.0, -35.0, false, 3.0),
            ] {
                let o = Orbit {
                    azimuth_deg: az,
                    elevation_deg: el,
                    orthographic: ortho,
                    zoom,
                    ..Orbit::default()
                };
                let cam = Camera::orbit(v, &o, 21, 13).unwrap();
                let g = RayGen::new(v, &cam);
                for y in 0..13 {
                    for x0 in [0, 5, 13] {
                        let (lo, hi) = v.model_bounds();
                        // The dispatched build (AVX-512 or AVX2 when the CPU has it), the
                        // AVX2 one where the CPU has AVX2, and the portable one.
                        let mut builds = vec![
                            PixelRow::new(&g, x0, y, (lo, hi), 0.5),
                            row(&g, x0, y, lo, hi, 0.5),
                        ];
                        #[cfg(target_arch = "x86_64")]
                        if std::arch::is_x86_feature_detected!("avx2") {
                            // SAFETY: the CPU reported AVX2.
                            builds.push(unsafe { row_avx2(&g, x0, y, lo, hi, 0.5) });
                        }
                        for row in builds {
                            for l in 0..LANES {
                                let x = (x0 as usize + l) as f64 + 0.5;
                                let ray = g.ray_at(x, y as f64 + 0.5);
                                assert_eq!(row.rays[l], ray, "az {az} ortho {ortho} ({x}, {y})");
                                let span = sample_span(v, &ray, 0.5);
                                let same = match (row.spans[l], span) {
                                    (Some(a), Some(b)) => {
                                        a.t_entry.to_bits() == b.t_entry.to_bits()
                                            && a.t_exit.to_bits() == b.t_exit.to_bits()
                                            && a.count == b.count
                                    }
                                    (None, None) => true,
                                    _ => false,
                                };
                                assert!(
                                    same,
                                    "az {az} ortho {ortho} ({x}, {y}): {:?} vs {span:?}",
                                    row.spans[l]
                                );
                                checked[span.is_some() as usize] += 1;
                                axis_parallel +=
                                    [ray.dir.x, ray.dir.y, ray.dir.z].contains(&0.0) as usize;
                            }
                        }
                    }
                }
            }
        }
        // Both kinds of ray were compared.
        assert!(checked[0] > 100 && checked[1] > 100, "{checked:?}");
        assert!(axis_parallel > 0, "no direction with a zero component");
    }
}
