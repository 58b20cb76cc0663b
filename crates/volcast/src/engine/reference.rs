//! The reference engine: a plain ray marcher in double precision that defines the
//! correct image. No empty-space skipping, no early termination; every sample on the
//! fixed grid of [`crate::ray`] is evaluated. Tiles are rendered in parallel.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use rayon::prelude::*;

use crate::camera::{Camera, Ray};
use crate::classify::ClassificationTable;
use crate::composite::Accumulator;
use crate::frame::Frame;
use crate::interp::{gradient, trilinear, Voxel};
use crate::math::Vec3;
use crate::ray::{clipped_samples, index_point, pixel_model_ray, sample_span, RaySpan};
use crate::render::{stopped, TileReport};
use crate::scene::{Mode, Scene};
use crate::stats::Stats;
use crate::volume::{Volume, VoxelData};
use crate::VolcastError;

/// Side of the square tiles the reference engine hands to its threads.
const TILE: u32 = 16;

/// Callback after each finished tile: (tiles done, tiles in all).
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);

/// Renders one pixel: the exact value of the sample sum the fast engines approximate.
pub fn render_pixel(
    scene: &Scene,
    table: &ClassificationTable,
    camera: &Camera,
    px: u32,
    py: u32,
) -> [f32; 4] {
    let v = &*scene.volume;
    match v.data() {
        VoxelData::U8(d) => pixel(d, v, scene, table, camera, px, py),
        VoxelData::U16(d) => pixel(d, v, scene, table, camera, px, py),
        VoxelData::I16(d) => pixel(d, v, scene, table, camera, px, py),
        VoxelData::F32(d) => pixel(d, v, scene, table, camera, px, py),
    }
}

fn pixel<T: Voxel>(
    data: &[T],
    volume: &Volume,
    scene: &Scene,
    table: &ClassificationTable,
    camera: &Camera,
    px: u32,
    py: u32,
) -> [f32; 4] {
    let ray = pixel_model_ray(volume, camera, px, py);
    let dt = scene.step();
    let Some(span) = sample_span(volume, &ray, dt) else {
        return [0.0; 4];
    };
    let dims = volume.address();
    let spacing = Vec3::from(volume.spacing());
    let inv = Vec3::new(1.0 / spacing.x, 1.0 / spacing.y, 1.0 / spacing.z);
    let samples = clipped_samples(volume, &scene.clip, &ray, &span, dt);
    let value_at = |i: usize| trilinear(data, dims, index_point(&ray, span.t(i, dt), inv));
    match scene.mode {
        Mode::Dvr => {
            let mut acc = Accumulator::default();
            let to_eye = -ray.dir;
            for i in samples {
                let p = index_point(&ray, span.t(i, dt), inv);
                let value = trilinear(data, dims, p);
                // A NaN voxel is missing data: samples it reaches add nothing.
                if value.is_nan() {
                    continue;
                }
                let c = table.classify(value);
                if c[3] <= 0.0 {
                    continue;
                }
                let mut rgb = [c[0], c[1], c[2]];
                if let Some(light) = &scene.lighting {
                    rgb = light.shade(rgb, gradient(data, dims, p, spacing), to_eye);
                }
                acc.add(rgb, c[3]);
            }
            acc.to_rgba()
        }
        // The projections too take NaN voxels as missing data: a sample they reach is
        // left out, and a ray with no other sample shows nothing.
        Mode::Mip => table.projected_pixel(valid(samples.map(value_at)).reduce(f64::max)),
        Mode::MinIp => table.projected_pixel(valid(samples.map(value_at)).reduce(f64::min)),
        Mode::Average => {
            let (sum, n) =
                valid(samples.map(value_at)).fold((0.0, 0u32), |(s, n), v| (s + v, n + 1));
            table.projected_pixel((n > 0).then(|| sum / n as f64))
        }
        Mode::Isosurface { value: iso } => {
            let first = samples.clone().find(|&i| value_at(i) >= iso);
            let Some(i) = first else { return [0.0; 4] };
            iso_pixel(scene, table, data, &ray, &span, i, i > samples.start)
        }
    }
}

/// The samples that hold a value (not NaN).
pub(crate) fn valid(values: impl Iterator<Item = f64>) -> impl Iterator<Item = f64> {
    values.filter(|v| !v.is_nan())
}

/// The pixel of an isosurface first reached at sample `hit`: the hit refined by bisection
/// towards the previous sample (when `refine`: a ray that starts inside the surface hits
/// where it starts), coloured by the table at the iso value and gradient-shaded. Shared
/// by the reference and the fast engines' modes path, so both give the same pixel.
pub(crate) fn iso_pixel<T: Voxel>(
    scene: &Scene,
    table: &ClassificationTable,
    data: &[T],
    ray: &Ray,
    span: &RaySpan,
    hit: usize,
    refine: bool,
) -> [f32; 4] {
    let Mode::Isosurface { value: iso } = scene.mode else {
        return [0.0; 4];
    };
    let volume = &*scene.volume;
    let dims = volume.address();
    let spacing = Vec3::from(volume.spacing());
    let inv = Vec3::new(1.0 / spacing.x, 1.0 / spacing.y, 1.0 / spacing.z);
    let dt = scene.step();
    let mut t_hi = span.t(hit, dt);
    if refine {
        let mut t_lo = span.t(hit - 1, dt);
        for _ in 0..ISO_BISECTIONS {
            let t = 0.5 * (t_lo + t_hi);
            if trilinear(data, dims, index_point(ray, t, inv)) >= iso {
                t_hi = t;
            } else {
                t_lo = t;
            }
        }
    }
    let p = index_point(ray, t_hi, inv);
    let c = table.base.lookup(iso);
    let light = scene.lighting.unwrap_or_default();
    let rgb = light.shade(
        [c[0], c[1], c[2]],
        gradient(data, dims, p, spacing),
        -ray.dir,
    );
    [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32, 1.0]
}

/// Bisection steps refining an isosurface hit: 2^-12 of a step is far below a pixel.
pub const ISO_BISECTIONS: usize = 12;

/// Renders the whole frame on the current rayon pool.
pub fn render(scene: &Scene, camera: &Camera, progress: Option<Progress>) -> (Frame, Stats) {
    render_or_stop(scene, camera, progress, None).expect("nothing stops it")
}

/// [`render`], giving up with [`VolcastError::Cancelled`] once `stop` is set (checked
/// before each tile).
pub fn render_or_stop(
    scene: &Scene,
    camera: &Camera,
    progress: Option<Progress>,
    stop: Option<&AtomicBool>,
) -> Result<(Frame, Stats), VolcastError> {
    let start = Instant::now();
    let volume = &*scene.volume;
    let table = ClassificationTable::new(&scene.tf, volume.value_range(), scene.step_voxels);
    let (w, h) = (camera.width(), camera.height());
    let tiles_x = w.div_ceil(TILE);
    let tiles_y = h.div_ceil(TILE);
    let total = (tiles_x * tiles_y) as u64;
    let report = TileReport::new(progress, total);
    let tiles: Vec<(u32, u32, Vec<[f32; 4]>)> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|t| {
            let (x0, y0) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
            let (x1, y1) = ((x0 + TILE).min(w), (y0 + TILE).min(h));
            let mut px = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
            if stopped(stop) {
                return (x0, y0, px);
            }
            for y in y0..y1 {
                for x in x0..x1 {
                    px.push(render_pixel(scene, &table, camera, x, y));
                }
            }
            report.tile_done();
            (x0, y0, px)
        })
        .collect();
    if stopped(stop) {
        return Err(VolcastError::Cancelled);
    }
    let mut frame = Frame::new(w, h);
    for (x0, y0, px) in tiles {
        let tw = (x0 + TILE).min(w) - x0;
        for (i, rgba) in px.into_iter().enumerate() {
            frame.set(x0 + i as u32 % tw, y0 + i as u32 / tw, rgba);
        }
    }
    let stats = Stats {
        engine: "reference".into(),
        simd: "scalar-f64".into(),
        threads: rayon::current_num_threads(),
        width: w,
        height: h,
        frame_ms: start.elapsed().as_secs_f64() * 1e3,
        k_used: 1,
        ..Stats::default()
    };
    Ok((frame, stats))
}
