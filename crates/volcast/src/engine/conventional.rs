//! The conventional engine (the paper's Xeon baseline): the same kernel, but every pixel's
//! ray traverses the octree inline just before it is rendered — no producer/consumer
//! split, no queues, no approximation. Tiles go to the thread pool dynamically.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use crate::camera::Camera;
use crate::engine::reference::Progress;
use crate::frame::Frame;
use crate::kernel::KernelContext;
use crate::octree::Occupancy;
use crate::options::RenderOptions;
use crate::producer::Geometry;
use crate::ray::sample_span;
use crate::render::{stopped, TileReport};
use crate::scene::Scene;
use crate::segments::push_range;
use crate::stats::Stats;
use crate::tiles::{effective_tile, tiles_in_z_order};
use crate::VolcastError;

/// Renders one frame on the current rayon pool.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    options: &RenderOptions,
    occ: &Occupancy,
    kernel: &KernelContext,
    stop: Option<&AtomicBool>,
    progress: Option<Progress>,
) -> Result<(Frame, Stats), VolcastError> {
    let start = Instant::now();
    options.validate()?;
    let tiles = tiles_in_z_order(
        camera.width(),
        camera.height(),
        effective_tile(options.tile_size, camera.width(), camera.height()),
    )?;
    let geo = Geometry::new(&scene.volume, occ, camera, scene.step());
    let counters = [(); 6].map(|_| AtomicU64::new(0));
    let report = TileReport::new(progress, tiles.len() as u64);
    let rendered: Vec<Vec<[f32; 4]>> = tiles
        .par_iter()
        .map(|t| {
            let mut ranges = Vec::new();
            let mut px = Vec::with_capacity((t.w * t.h) as usize);
            let mut c = [0u64; 6];
            if stopped(stop) {
                return px;
            }
            for y in t.y0..t.y0 + t.h {
                for x in t.x0..t.x0 + t.w {
                    let ray = geo.ray_at(x as f64 + 0.5, y as f64 + 0.5);
                    let Some(span) = sample_span(geo.volume, &ray, geo.dt) else {
                        px.push([0.0; 4]);
                        continue;
                    };
                    ranges.clear();
                    c[0] += 1;
                    geo.traverse(&ray, span.t_entry, span.t_exit, &mut |_, a, b| {
                        push_range(&mut ranges, 0, &span, geo.dt, a, b);
                    });
                    c[1] += ranges.len() as u64;
                    if ranges.is_empty() {
                        px.push([0.0; 4]);
                        continue;
                    }
                    let r = kernel.render_ray(&ray, &span, &ranges, None);
                    c[2] += r.samples_evaluated as u64;
                    c[3] += r.samples_skipped as u64;
                    c[4] += r.terminated_early as u64;
                    c[5] += r.samples_skipped_by_blocks as u64;
                    px.push(r.rgba);
                }
            }
            for (a, v) in counters.iter().zip(c) {
                a.fetch_add(v, Ordering::Relaxed);
            }
            report.tile_done();
            px
        })
        .collect();
    if stopped(stop) {
        return Err(VolcastError::Cancelled);
    }
    let mut frame = Frame::new(camera.width(), camera.height());
    for (t, px) in tiles.iter().zip(&rendered) {
        for (i, rgba) in px.iter().enumerate() {
            let i = i as u32;
            frame.set(t.x0 + i % t.w, t.y0 + i / t.w, *rgba);
        }
    }
    let get = |i: usize| counters[i].load(Ordering::Relaxed);
    let stats = Stats {
        engine: "conventional".into(),
        simd: kernel.simd_name().into(),
        threads: rayon::current_num_threads(),
        width: camera.width(),
        height: camera.height(),
        rays_traversed: get(0),
        segments: get(1),
        samples_evaluated: get(2),
        samples_skipped_by_hash: get(3),
        samples_skipped_by_blocks: get(5),
        rays_terminated_early: get(4),
        k_used: 1,
        proposition1_holds: true,
        approximation: "per-ray".into(),
        pipeline: "inline".into(),
        leaf_size: occ.leaf_size,
        occupied_leaves: occ.occupied_leaves as u64,
        leaves: occ.leaf.len() as u64,
        frame_ms: start.elapsed().as_secs_f64() * 1e3,
        ..Stats::default()
    };
    Ok((frame, stats))
}
