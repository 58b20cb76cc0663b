//! The kernel's double-precision path for the modes beyond DVR and MIP, sample for sample
//! the reference's arithmetic over the ranges the producer keeps: MinIP, average and
//! isosurfaces on the scalar level (the AVX-512 and AVX2 paths run MinIP and average
//! themselves, and find an isosurface's first crossing, which this module then checks
//! and bisects in double precision).

use std::ops::Range;

use crate::camera::Ray;
use crate::classify::ClassificationTable;
use crate::engine::reference::iso_pixel;
use crate::interp::{trilinear, Voxel};
use crate::math::Vec3;
use crate::ray::{index_point, RaySpan};
use crate::scene::{Mode, Scene};
use crate::volume::VoxelData;

use super::RayResult;

/// Renders one ray in MinIP, average or isosurface mode over `ranges`.
pub(crate) fn render(
    scene: &Scene,
    table: &ClassificationTable,
    ray: &Ray,
    span: &RaySpan,
    ranges: &[Range<u32>],
    first_sample: u32,
) -> RayResult {
    match scene.volume.data() {
        VoxelData::U8(d) => run(d, scene, table, ray, span, ranges, first_sample),
        VoxelData::U16(d) => run(d, scene, table, ray, span, ranges, first_sample),
        VoxelData::I16(d) => run(d, scene, table, ray, span, ranges, first_sample),
        VoxelData::F32(d) => run(d, scene, table, ray, span, ranges, first_sample),
    }
}

fn run<T: Voxel>(
    data: &[T],
    scene: &Scene,
    table: &ClassificationTable,
    ray: &Ray,
    span: &RaySpan,
    ranges: &[Range<u32>],
    first_sample: u32,
) -> RayResult {
    let volume = &*scene.volume;
    let dims = volume.address();
    let spacing = Vec3::from(volume.spacing());
    let inv = Vec3::new(1.0 / spacing.x, 1.0 / spacing.y, 1.0 / spacing.z);
    let dt = scene.step();
    let at = |t: f64| trilinear(data, dims, index_point(ray, t, inv));
    let mut out = RayResult::default();
    let samples = ranges
        .iter()
        .flat_map(|r| r.start..r.end.min(span.count as u32));
    out.rgba = match scene.mode {
        // NaN samples are missing data (as in the reference).
        Mode::MinIp => {
            let mut best: Option<f64> = None;
            for i in samples {
                out.samples_evaluated += 1;
                let v = at(span.t(i as usize, dt));
                if !v.is_nan() {
                    best = Some(best.map_or(v, |b| b.min(v)));
                }
            }
            table.projected_pixel(best)
        }
        Mode::Average => {
            let (mut sum, mut n) = (0.0, 0u32);
            for i in samples {
                out.samples_evaluated += 1;
                let v = at(span.t(i as usize, dt));
                if !v.is_nan() {
                    sum += v;
                    n += 1;
                }
            }
            table.projected_pixel((n > 0).then(|| sum / n as f64))
        }
        Mode::Isosurface { value: iso } => {
            let mut hit = None;
            for i in samples {
                out.samples_evaluated += 1;
                if at(span.t(i as usize, dt)) >= iso {
                    hit = Some(i);
                    break;
                }
            }
            iso_pixel_of(data, scene, table, ray, span, hit, first_sample)
        }
        Mode::Dvr | Mode::Mip => unreachable_mode(),
    };
    out
}

/// The pixel of an isosurface first reached at sample `hit` (`None`: never reached).
fn iso_pixel_of<T: Voxel>(
    data: &[T],
    scene: &Scene,
    table: &ClassificationTable,
    ray: &Ray,
    span: &RaySpan,
    hit: Option<u32>,
    first_sample: u32,
) -> [f32; 4] {
    match hit {
        None => [0.0; 4],
        // The sample before the hit may have been skipped (its leaf lies below the
        // value); the bisection evaluates it from its position.
        Some(i) => iso_pixel(scene, table, data, ray, span, i as usize, i > first_sample),
    }
}

/// [`iso_pixel_of`] for the SIMD paths, which find the hit themselves.
pub(crate) fn iso_result(
    scene: &Scene,
    table: &ClassificationTable,
    ray: &Ray,
    span: &RaySpan,
    hit: Option<u32>,
    first_sample: u32,
) -> [f32; 4] {
    match scene.volume.data() {
        VoxelData::U8(d) => iso_pixel_of(d, scene, table, ray, span, hit, first_sample),
        VoxelData::U16(d) => iso_pixel_of(d, scene, table, ray, span, hit, first_sample),
        VoxelData::I16(d) => iso_pixel_of(d, scene, table, ray, span, hit, first_sample),
        VoxelData::F32(d) => iso_pixel_of(d, scene, table, ray, span, hit, first_sample),
    }
}

/// Whether sample `i` reaches `iso` in double precision, as this path's loop decides.
pub(crate) fn reaches(scene: &Scene, ray: &Ray, span: &RaySpan, i: u32, iso: f64) -> bool {
    fn value<T: Voxel>(data: &[T], scene: &Scene, ray: &Ray, span: &RaySpan, i: u32) -> f64 {
        let volume = &*scene.volume;
        let spacing = Vec3::from(volume.spacing());
        let inv = Vec3::new(1.0 / spacing.x, 1.0 / spacing.y, 1.0 / spacing.z);
        let t = span.t(i as usize, scene.step());
        trilinear(data, volume.address(), index_point(ray, t, inv))
    }
    let v = match scene.volume.data() {
        VoxelData::U8(d) => value(d, scene, ray, span, i),
        VoxelData::U16(d) => value(d, scene, ray, span, i),
        VoxelData::I16(d) => value(d, scene, ray, span, i),
        VoxelData::F32(d) => value(d, scene, ray, span, i),
    };
    v >= iso
}

/// DVR and MIP take the SIMD paths; reaching here with them is a dispatch bug, answered
/// with a transparent pixel rather than a panic in a render thread.
fn unreachable_mode() -> [f32; 4] {
    debug_assert!(false, "DVR and MIP are rendered by the SIMD paths");
    [0.0; 4]
}
