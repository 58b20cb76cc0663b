//! Ray setup shared by every engine: rays in model space, the box they cross, and the
//! fixed sample grid `t_i = t_entry + i·Δt` (DESIGN.md §2). Computed in double precision
//! once per ray, so all engines evaluate the very same samples.

use crate::camera::{Camera, Ray};
use crate::math::Vec3;
use crate::volume::Volume;

/// The samples a ray takes through the volume's box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RaySpan {
    /// Where the ray enters the box (or its origin, when that lies inside).
    pub t_entry: f64,
    /// Where it leaves the box.
    pub t_exit: f64,
    /// Number of samples: those with `t_entry + i·dt < t_exit`.
    pub count: usize,
}

impl RaySpan {
    #[inline]
    pub fn t(&self, i: usize, dt: f64) -> f64 {
        self.t_entry + i as f64 * dt
    }
}

/// A camera ray expressed in the volume's model space (index × spacing).
pub fn model_ray(volume: &Volume, camera_ray: &Ray) -> Ray {
    let origin = volume.world_to_model(camera_ray.origin);
    let dir = volume.world_dir_to_model(camera_ray.dir).normalized();
    Ray { origin, dir }
}

/// The ray through the centre of pixel (px, py), in model space.
pub fn pixel_model_ray(volume: &Volume, camera: &Camera, px: u32, py: u32) -> Ray {
    model_ray(volume, &camera.pixel_ray(px, py))
}

/// Parametric interval `[t_near, t_far]` where the ray is inside the box `[lo, hi]`
/// (clipped to `t >= 0`); `None` when it misses.
pub fn intersect_box(ray: &Ray, lo: Vec3, hi: Vec3) -> Option<(f64, f64)> {
    let mut t0 = 0.0f64;
    let mut t1 = f64::INFINITY;
    for axis in 0..3 {
        let o = ray.origin.get(axis);
        let d = ray.dir.get(axis);
        let (l, h) = (lo.get(axis), hi.get(axis));
        if d == 0.0 {
            if o < l || o > h {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d;
        let (mut a, mut b) = ((l - o) * inv, (h - o) * inv);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        t0 = t0.max(a);
        t1 = t1.min(b);
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

/// The sample span of a model-space ray through the volume's box with step `dt`.
pub fn sample_span(volume: &Volume, ray: &Ray, dt: f64) -> Option<RaySpan> {
    let (lo, hi) = volume.model_bounds();
    let (t_entry, t_exit) = intersect_box(ray, lo, hi)?;
    if t_exit <= t_entry {
        return None;
    }
    let count = crate::math::ceil_fast((t_exit - t_entry) / dt) as usize;
    (count > 0).then_some(RaySpan {
        t_entry,
        t_exit,
        count,
    })
}

/// The samples of `span` that lie inside the scene's crop box and clipping plane, as an
/// index range; all of `0..span.count` when nothing is clipped. Both regions are convex,
/// so what is kept of a ray is one interval.
pub fn clipped_samples(
    volume: &Volume,
    clip: &crate::scene::Clip,
    ray: &Ray,
    span: &RaySpan,
    dt: f64,
) -> std::ops::Range<usize> {
    if clip.is_none() {
        return 0..span.count;
    }
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    if let Some(c) = &clip.crop {
        let s = volume.spacing();
        let lo = Vec3::new(
            (c[0][0] - 0.5) * s[0],
            (c[1][0] - 0.5) * s[1],
            (c[2][0] - 0.5) * s[2],
        );
        let hi = Vec3::new(
            (c[0][1] + 0.5) * s[0],
            (c[1][1] + 0.5) * s[1],
            (c[2][1] + 0.5) * s[2],
        );
        // Box test without the t >= 0 clamp of `intersect_box`: only the interval matters.
        for axis in 0..3 {
            let (o, d) = (ray.origin.get(axis), ray.dir.get(axis));
            let (l, h) = (lo.get(axis), hi.get(axis));
            if d == 0.0 {
                if o < l || o > h {
                    return 0..0;
                }
                continue;
            }
            let (mut a, mut b) = ((l - o) / d, (h - o) / d);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
        }
    }
    if let Some(p) = &clip.plane {
        // The plane in model space: n·(x − q) ≤ 0 with n, q mapped from world.
        let q = volume.world_to_model(Vec3::from(p.point));
        let n_world = Vec3::from(p.normal);
        // Normals map with the inverse transpose; model → world is the direction matrix D,
        // so n_model = Dᵀ n_world.
        let n = volume.direction().transpose() * n_world;
        let denom = n.dot(ray.dir);
        let at_origin = n.dot(ray.origin - q);
        if denom.abs() < 1e-300 {
            if at_origin > 0.0 {
                return 0..0;
            }
        } else {
            let t = -at_origin / denom;
            if denom > 0.0 {
                t1 = t1.min(t);
            } else {
                t0 = t0.max(t);
            }
        }
    }
    if t0 >= t1 {
        return 0..0;
    }
    let first = |t: f64| -> usize {
        if t <= span.t_entry {
            0
        } else {
            (((t - span.t_entry) / dt).ceil() as usize).min(span.count)
        }
    };
    let (a, b) = (first(t0), first(t1));
    a..b.max(a)
}

/// Index-space position of the point at `t` along a model-space ray.
#[inline]
pub fn index_point(ray: &Ray, t: f64, inv_spacing: Vec3) -> Vec3 {
    (ray.origin + ray.dir * t).mul(inv_spacing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_intersection_of_axis_rays() {
        let r = Ray {
            origin: Vec3::new(-5.0, 0.5, 0.5),
            dir: Vec3::new(1.0, 0.0, 0.0),
        };
        let (a, b) = intersect_box(&r, Vec3::ZERO, Vec3::splat(1.0)).unwrap();
        assert!((a - 5.0).abs() < 1e-12 && (b - 6.0).abs() < 1e-12);
        let miss = Ray {
            origin: Vec3::new(-5.0, 2.0, 0.5),
            dir: Vec3::new(1.0, 0.0, 0.0),
        };
        assert!(intersect_box(&miss, Vec3::ZERO, Vec3::splat(1.0)).is_none());
        let inside = Ray {
            origin: Vec3::new(0.25, 0.5, 0.5),
            dir: Vec3::new(1.0, 0.0, 0.0),
        };
        let (a, b) = intersect_box(&inside, Vec3::ZERO, Vec3::splat(1.0)).unwrap();
        assert!(a == 0.0 && (b - 0.75).abs() < 1e-12);
    }
}
