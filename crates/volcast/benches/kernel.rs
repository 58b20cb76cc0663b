//! Consumer-kernel throughput (samples per second, one thread) per SIMD level, layout
//! and prefetch setting.
//!
//! Rays come from a 128² view of a paper dataset (`../../../shared/data/paper`, else the
//! built-in Shepp–Logan phantom at 128³) and sample only the non-empty 8³ leaves, as the
//! streaming engine's segment lists do (no approximation): the kernel sees the work it
//! gets in a real frame. Step 1, no shading, early termination off unless named.
//!
//! `cargo bench -p volcast --bench kernel` (add `-- --quick` for a fast pass).

use std::hint::black_box;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use volcast::camera::{Orbit, Ray};
use volcast::classify::ClassificationTable;
use volcast::kernel::{available_levels, KernelContext, LeafFilter, SimdLevel, VolumeLayout};
use volcast::options::{RenderOptions, SimdChoice};
use volcast::ray::{index_point, pixel_model_ray, sample_span, RaySpan};
use volcast::refine::cell_of;
use volcast::refine::{BitTable, LeafHash};
use volcast::transfer::LUT_SIZE;
use volcast::{phantom, presets, Camera, Lighting, Scene, Volume, VoxelData};

const LEAF: usize = 8;
const SIDE: u32 = 128;

struct Work {
    rays: Vec<(Ray, RaySpan, Vec<Range<u32>>)>,
}

fn datasets() -> Vec<(String, Scene)> {
    if let Some(n) = std::env::var("VOLCAST_KERNEL_PHANTOM")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        let v = phantom::shepp_logan(n);
        let tf = presets::preset("shepp-logan").unwrap();
        return vec![(format!("shepp-logan-{n}"), Scene::new(Arc::new(v), tf))];
    }
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper");
    let mut out = Vec::new();
    for (file, dims, tf) in [
        ("engine_256x256x128_uint8.raw", [256, 256, 128], "engine"),
        (
            "aneurism_256x256x256_uint8.raw",
            [256, 256, 256],
            "aneurism",
        ),
        ("foot-lossy_256x256x256_uint8.raw", [256, 256, 256], "foot"),
    ] {
        if let Ok(bytes) = std::fs::read(dir.join(file)) {
            let v = Volume::new(dims, VoxelData::U8(bytes.into())).expect("dims match the file");
            out.push((
                tf.to_string(),
                Scene::new(Arc::new(v), presets::preset(tf).unwrap()),
            ));
        }
    }
    if out.is_empty() {
        eprintln!("shared/data/paper absent: benchmarking the built-in phantom");
        let v = phantom::shepp_logan(128);
        let tf = presets::preset("shepp-logan").unwrap();
        out.push(("shepp-logan-128".into(), Scene::new(Arc::new(v), tf)));
    }
    out
}

/// Non-empty leaves (with their one-voxel apron) under the scene's transfer function.
fn occupied_leaves(scene: &Scene) -> (Vec<bool>, [usize; 3]) {
    let v = &*scene.volume;
    let table = ClassificationTable::new(&scene.tf, v.value_range(), scene.step_voxels);
    let mut prefix = vec![0u32; LUT_SIZE + 1];
    for (i, e) in table.entries.iter().enumerate() {
        prefix[i + 1] = prefix[i] + u32::from(e[3] > 0.0);
    }
    let d = v.dims();
    let nl = [0, 1, 2].map(|a| d[a].div_ceil(LEAF));
    let mut occ = vec![false; nl[0] * nl[1] * nl[2]];
    for lz in 0..nl[2] {
        for ly in 0..nl[1] {
            for lx in 0..nl[0] {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for z in lz * LEAF..((lz + 1) * LEAF + 1).min(d[2]) {
                    for y in ly * LEAF..((ly + 1) * LEAF + 1).min(d[1]) {
                        for x in lx * LEAF..((lx + 1) * LEAF + 1).min(d[0]) {
                            let val = v.value(x, y, z);
                            lo = lo.min(val);
                            hi = hi.max(val);
                        }
                    }
                }
                let (a, b) = (
                    table.position(lo).floor() as usize,
                    table.position(hi).ceil() as usize,
                );
                occ[lx + nl[0] * (ly + nl[1] * lz)] = prefix[(b + 1).min(LUT_SIZE)] > prefix[a];
            }
        }
    }
    (occ, nl)
}

fn work(scene: &Scene) -> Work {
    let v = &*scene.volume;
    let (occ, nl) = occupied_leaves(scene);
    let orbit = Orbit {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        ..Orbit::default()
    };
    let cam = Camera::orbit(v, &orbit, SIDE, SIDE).unwrap();
    let dt = scene.step();
    let s = v.spacing();
    let inv = volcast::math::Vec3::new(1.0 / s[0], 1.0 / s[1], 1.0 / s[2]);
    let mut rays = Vec::new();
    // 16×16 tiles, as the engines hand them to the kernel.
    let pixels = (0..SIDE * SIDE).map(|i| {
        let (tile, p) = (i / 256, i % 256);
        let tiles_x = SIDE / 16;
        (
            (tile % tiles_x) * 16 + p % 16,
            (tile / tiles_x) * 16 + p / 16,
        )
    });
    for (x, y) in pixels {
        {
            let ray = pixel_model_ray(v, &cam, x, y);
            let Some(span) = sample_span(v, &ray, dt) else {
                continue;
            };
            let mut ranges: Vec<Range<u32>> = Vec::new();
            for i in 0..span.count as u32 {
                let c = cell_of(index_point(&ray, span.t(i as usize, dt), inv), v.dims());
                let l = [0, 1, 2].map(|a| c[a] as usize / LEAF);
                if occ[l[0] + nl[0] * (l[1] + nl[1] * l[2])] {
                    match ranges.last_mut() {
                        Some(r) if r.end == i => r.end = i + 1,
                        _ => ranges.push(i..i + 1),
                    }
                }
            }
            if !ranges.is_empty() {
                rays.push((ray, span, ranges));
            }
        }
    }
    Work { rays }
}

fn run(ctx: &KernelContext, w: &Work) -> u64 {
    run_with(ctx, w, None)
}

fn run_with(ctx: &KernelContext, w: &Work, filter: Option<&LeafFilter>) -> u64 {
    let mut n = 0u64;
    for (ray, span, ranges) in &w.rays {
        let r = ctx.render_ray(ray, span, ranges, filter);
        n += r.samples_evaluated as u64;
        black_box(r.rgba);
    }
    n
}

fn choice(l: SimdLevel) -> SimdChoice {
    match l {
        SimdLevel::Scalar => SimdChoice::Scalar,
        SimdLevel::Avx2 => SimdChoice::Avx2,
        SimdLevel::Avx512 => SimdChoice::Avx512,
    }
}

fn bench(c: &mut Criterion) {
    for (name, scene) in datasets() {
        let w = work(&scene);
        let layouts = [
            VolumeLayout::linear(scene.volume.clone()),
            VolumeLayout::bricked(scene.volume.clone(), 16).unwrap(),
            VolumeLayout::bricked(scene.volume.clone(), 32).unwrap(),
        ];
        let mut g = c.benchmark_group(format!("kernel/{name}"));
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2));
        let base = RenderOptions {
            early_termination: None,
            ..RenderOptions::default()
        };
        let count = run(&KernelContext::new(&scene, &base), &w);
        g.throughput(Throughput::Elements(count));
        for level in available_levels() {
            for layout in &layouts {
                for prefetch in [false, true] {
                    let opts = RenderOptions {
                        simd: choice(level),
                        prefetch,
                        ..base.clone()
                    };
                    let ctx = KernelContext::with_layout(&scene, &opts, layout);
                    let id = format!(
                        "{}/{}/prefetch-{}",
                        level.name(),
                        layout.name(),
                        if prefetch { "on" } else { "off" }
                    );
                    g.bench_function(BenchmarkId::from_parameter(id), |b| {
                        b.iter(|| run(&ctx, &w))
                    });
                }
            }
        }
        // Shading and early termination on the widest level, linear layout.
        let best = *available_levels().last().unwrap();
        let mut shaded = scene.clone();
        shaded.lighting = Some(Lighting::default());
        let opts = RenderOptions {
            simd: choice(best),
            prefetch: false,
            ..base.clone()
        };
        let ctx = KernelContext::new(&shaded, &opts);
        g.bench_function(
            BenchmarkId::from_parameter(format!("{}/linear/shaded", best.name())),
            |b| b.iter(|| run(&ctx, &w)),
        );
        g.finish();
        // Early termination evaluates fewer samples: its own throughput figure.
        let et = RenderOptions {
            early_termination: Some(0.99),
            ..opts
        };
        let ctx = KernelContext::new(&scene, &et);
        let mut g = c.benchmark_group(format!("kernel-et/{name}"));
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2));
        g.throughput(Throughput::Elements(run(&ctx, &w)));
        g.bench_function(
            BenchmarkId::from_parameter(format!("{}/linear/et-0.99", best.name())),
            |b| b.iter(|| run(&ctx, &w)),
        );
        g.finish();
    }
}

/// CPU time of this thread in ns (Linux `schedstat`), immune to other processes sharing
/// the cores; `None` elsewhere.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// `VOLCAST_KERNEL_QUICK=1 cargo bench -p volcast --bench kernel`: a plain table of
/// samples/s per configuration from thread CPU time (best of 5 runs), no criterion.
fn quick() {
    // VOLCAST_KERNEL_MIN_SECS=0 runs each configuration once (for callgrind).
    let min_secs: f64 = std::env::var("VOLCAST_KERNEL_MIN_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.4);
    for (name, scene) in datasets() {
        let w = work(&scene);
        let base = RenderOptions {
            early_termination: None,
            ..RenderOptions::default()
        };
        let layouts = [
            VolumeLayout::linear(scene.volume.clone()),
            VolumeLayout::bricked(scene.volume.clone(), 16).unwrap(),
            VolumeLayout::bricked(scene.volume.clone(), 32).unwrap(),
        ];
        let mut shaded = scene.clone();
        shaded.lighting = Some(Lighting::default());
        // A refining table with every slot set: the filter's cost, nothing skipped.
        let hash = LeafHash::new(0x5eed, 10);
        let mut bits = BitTable::new(10);
        (0..1024).for_each(|s| bits.set(s));
        let filter = LeafFilter {
            hash: &hash,
            bits: &bits,
            leaf_size: LEAF,
        };
        println!("{name}: {} rays", w.rays.len());
        for level in available_levels() {
            for layout in &layouts {
                for (prefetch, light, et, filt) in [
                    (false, false, None, false),
                    (true, false, None, false),
                    (false, true, None, false),
                    (false, false, Some(0.99), false),
                    (false, false, None, true),
                ] {
                    if (light || et.is_some() || filt) && layout.is_bricked() {
                        continue;
                    }
                    let opts = RenderOptions {
                        simd: choice(level),
                        prefetch,
                        early_termination: et,
                        ..base.clone()
                    };
                    let label = format!(
                        "{}/{}/prefetch={prefetch}/shaded={light}/et={}/filter={filt}",
                        level.name(),
                        layout.name(),
                        et.is_some()
                    );
                    if let Ok(only) = std::env::var("VOLCAST_KERNEL_ONLY") {
                        if !label.contains(&only) {
                            continue;
                        }
                    }
                    let sc = if light { &shaded } else { &scene };
                    let ctx = KernelContext::with_layout(sc, &opts, layout);
                    // Thread CPU time ticks coarsely: repeat to at least 0.4 s.
                    let mut best = f64::INFINITY;
                    let mut n = 0;
                    for _ in 0..if min_secs > 0.0 { 3 } else { 1 } {
                        let (c0, t0) = (thread_cpu_ns(), std::time::Instant::now());
                        let mut reps = 0u32;
                        let secs = loop {
                            n = run_with(&ctx, &w, filt.then_some(&filter));
                            reps += 1;
                            let secs = match (c0, thread_cpu_ns()) {
                                (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
                                _ => t0.elapsed().as_secs_f64(),
                            };
                            if secs >= min_secs {
                                break secs;
                            }
                        };
                        best = best.min(secs / reps as f64);
                    }
                    println!(
                        "  {:<7} {:<11} prefetch={:<5} shaded={:<5} et={:<5} filter={:<5} {:>8.1} M samples/s ({} samples, {:.1} ms)",
                        level.name(),
                        layout.name(),
                        prefetch,
                        light,
                        et.map(|t| t.to_string()).unwrap_or("off".into()),
                        filt,
                        n as f64 / best * 1e-6,
                        n,
                        best * 1e3
                    );
                }
            }
        }
    }
}

criterion_group!(benches, bench);

fn main() {
    if std::env::var_os("VOLCAST_KERNEL_QUICK").is_some() {
        quick();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
