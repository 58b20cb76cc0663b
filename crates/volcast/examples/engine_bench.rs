//! Side-by-side frame times of the engines on the paper's datasets (the paper's
//! protocol: 256² image, seeded random views, step 1 voxel, unshaded, semi-transparent
//! presets; fuel enlarged to 256³ by trilinear upsampling).
//!
//! `cargo run --release -p volcast --example engine_bench -- [views] [threads] [configs]`
//! where configs is a comma list of names from `configs()` (default: all). `SETTING=b`
//! renders the peers' setting (b) instead: 512², step 0.5, shaded. `SHRINK=f` keeps every
//! f-th voxel (a volume that fits the caches); `RAY_CYCLES=FILE`, in a build with
//! `--features volcast/ray-cycles`, writes every kernel call's cycles for
//! bench/ray-cycles.py.

#[path = "common/seeded_view.rs"]
mod seeded_view;

use std::sync::Arc;
use std::time::Instant;

use volcast::camera::Orbit;
use volcast::interp::trilinear;
use volcast::math::Vec3;
use volcast::options::{Approximation, Assignment, Pipeline, Prop1Policy};
use volcast::presets::preset;
use volcast::{Camera, EngineKind, RenderOptions, Renderer, Scene, Volume, VoxelData};

fn load(name: &str, dims: [usize; 3]) -> Option<Volume> {
    let dir =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper");
    let bytes = std::fs::read(dir.join(name)).ok()?;
    Volume::new(dims, VoxelData::U8(bytes.into())).ok()
}

/// Every `f`-th voxel of a u8 volume along each axis: the same classes of material in a
/// volume that fits the caches (`SHRINK=f`), to see what the kernel costs when memory
/// is not what limits it.
fn shrink(v: &Volume, f: usize) -> Volume {
    let VoxelData::U8(d) = v.data() else {
        panic!("u8")
    };
    let dims = v.dims();
    let n = dims.map(|x| (x / f).max(2));
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let at = |x: usize, a: usize| (x * f).min(dims[a] - 1);
                out.push(d[at(i, 0) + dims[0] * (at(j, 1) + dims[1] * at(k, 2))]);
            }
        }
    }
    Volume::new(n, VoxelData::U8(out.into())).unwrap()
}

/// The same voxels in a new allocation (on 4 KB pages until a layout moves them).
fn fresh_copy(v: &Volume) -> Volume {
    Volume::new(v.dims(), v.data().clone()).unwrap()
}

/// Trilinear upsampling of a u8 volume to `n³` (the paper enlarges fuel to 256³).
fn enlarge(v: &Volume, n: usize) -> Volume {
    let VoxelData::U8(d) = v.data() else {
        panic!("u8")
    };
    let dims = v.dims();
    let mut out = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let f = |x: usize, m: usize| x as f64 * (m - 1) as f64 / (n - 1) as f64;
                let p = Vec3::new(f(i, dims[0]), f(j, dims[1]), f(k, dims[2]));
                out.push(trilinear(d, dims, p).round() as u8);
            }
        }
    }
    Volume::new([n, n, n], VoxelData::U8(out.into())).unwrap()
}

fn configs(threads: usize) -> Vec<(&'static str, RenderOptions)> {
    let base = RenderOptions {
        threads: Some(threads),
        ..RenderOptions::default()
    };
    let s = |o: RenderOptions| RenderOptions {
        engine: EngineKind::Streaming,
        ..o
    };
    vec![
        (
            "reference",
            RenderOptions {
                engine: EngineKind::Reference,
                ..base.clone()
            },
        ),
        (
            "conventional",
            RenderOptions {
                engine: EngineKind::Conventional,
                ..base.clone()
            },
        ),
        ("streaming", s(base.clone())),
        (
            "stream-k1",
            s(RenderOptions {
                k: 1,
                ..base.clone()
            }),
        ),
        (
            "stream-k8-noprop1",
            s(RenderOptions {
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-k4-noprop1",
            s(RenderOptions {
                k: 4,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine",
            s(RenderOptions {
                refine: false,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-corners",
            s(RenderOptions {
                approximation: Approximation::Corners,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-split",
            s(RenderOptions {
                pipeline: Pipeline::Split,
                ..base.clone()
            }),
        ),
        (
            "stream-split-noprop1",
            s(RenderOptions {
                pipeline: Pipeline::Split,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-fused-noprop1",
            s(RenderOptions {
                pipeline: Pipeline::Fused,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-dynamic",
            s(RenderOptions {
                assignment: Assignment::Dynamic,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-static",
            s(RenderOptions {
                assignment: Assignment::StaticZOrder,
                ..base.clone()
            }),
        ),
        (
            "stream-leaf4",
            s(RenderOptions {
                leaf_size: 4,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-leaf8",
            s(RenderOptions {
                leaf_size: 8,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-leaf16",
            s(RenderOptions {
                leaf_size: 16,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-leaf32",
            s(RenderOptions {
                leaf_size: 32,
                prop1: Prop1Policy::Never,
                ..base.clone()
            }),
        ),
        (
            "stream-leaf16-prop1",
            s(RenderOptions {
                leaf_size: 16,
                ..base.clone()
            }),
        ),
        (
            "stream-leaf32-prop1",
            s(RenderOptions {
                leaf_size: 32,
                ..base.clone()
            }),
        ),
        (
            "stream-noblocks",
            s(RenderOptions {
                block_mask: false,
                ..base.clone()
            }),
        ),
        (
            "stream-pf",
            s(RenderOptions {
                prefetch: true,
                ..base.clone()
            }),
        ),
        (
            "stream-nopf",
            s(RenderOptions {
                prefetch: false,
                ..base.clone()
            }),
        ),
        (
            // The AVX2 path's gather instructions instead of scalar loads.
            "stream-gathers",
            s(RenderOptions {
                gathers: volcast::options::Gathers::Instructions,
                ..base.clone()
            }),
        ),
        (
            "stream-linear",
            s(RenderOptions {
                table_lookup: volcast::options::TableLookup::Linear,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine-nopf",
            s(RenderOptions {
                refine: false,
                prefetch: false,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine-leaf16",
            s(RenderOptions {
                refine: false,
                leaf_size: 16,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine-leaf32",
            s(RenderOptions {
                refine: false,
                leaf_size: 32,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine-k4",
            s(RenderOptions {
                refine: false,
                k: 4,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine-k16",
            s(RenderOptions {
                refine: false,
                k: 16,
                ..base.clone()
            }),
        ),
        (
            "stream-norefine-bricked",
            s(RenderOptions {
                refine: false,
                bricked: true,
                ..base.clone()
            }),
        ),
        (
            "stream-brick4",
            s(RenderOptions {
                bricked: true,
                brick_size: 4,
                ..base.clone()
            }),
        ),
        (
            "stream-brick8",
            s(RenderOptions {
                bricked: true,
                brick_size: 8,
                ..base.clone()
            }),
        ),
        (
            "stream-brick16",
            s(RenderOptions {
                bricked: true,
                brick_size: 16,
                ..base.clone()
            }),
        ),
        (
            "stream-brick128",
            s(RenderOptions {
                bricked: true,
                brick_size: 128,
                ..base.clone()
            }),
        ),
        (
            "stream-brick256",
            s(RenderOptions {
                bricked: true,
                brick_size: 256,
                ..base.clone()
            }),
        ),
        (
            "stream-brick64",
            s(RenderOptions {
                bricked: true,
                brick_size: 64,
                ..base.clone()
            }),
        ),
        (
            "stream-brick16-pf",
            s(RenderOptions {
                bricked: true,
                brick_size: 16,
                prefetch: true,
                ..base.clone()
            }),
        ),
        (
            "stream-nosub",
            s(RenderOptions {
                sub_blocks: false,
                ..base.clone()
            }),
        ),
        (
            "stream-nomerge",
            s(RenderOptions {
                merged_leaves: false,
                ..base.clone()
            }),
        ),
        (
            "stream-nohuge",
            s(RenderOptions {
                huge_pages: false,
                ..base.clone()
            }),
        ),
        (
            "stream-bricked",
            s(RenderOptions {
                bricked: true,
                ..base.clone()
            }),
        ),
        (
            "stream-bricked-nohuge",
            s(RenderOptions {
                bricked: true,
                huge_pages: false,
                ..base.clone()
            }),
        ),
        (
            "stream-noboxes",
            s(RenderOptions {
                leaf_boxes: false,
                ..base.clone()
            }),
        ),
        (
            "stream-avx2",
            s(RenderOptions {
                simd: volcast::options::SimdChoice::Avx2,
                ..base.clone()
            }),
        ),
        (
            "stream-scalar",
            s(RenderOptions {
                simd: volcast::options::SimdChoice::Scalar,
                ..base.clone()
            }),
        ),
        (
            "stream-tile8",
            s(RenderOptions {
                tile_size: 8,
                ..base.clone()
            }),
        ),
        (
            "stream-tile8-k4",
            s(RenderOptions {
                tile_size: 8,
                k: 4,
                ..base.clone()
            }),
        ),
        (
            "stream-tile32",
            s(RenderOptions {
                tile_size: 32,
                ..base.clone()
            }),
        ),
        (
            "stream-noet",
            s(RenderOptions {
                early_termination: None,
                ..base.clone()
            }),
        ),
    ]
}

/// The next seeded random view at the bench's image side.
fn next_view(seed: &mut u64, v: &Volume) -> Camera {
    seeded_view::next_view(seed, v, side())
}

/// `SETTING=b` in the environment: the peers' setting (b), 512², step 0.5, shaded;
/// otherwise the paper's protocol (256², step 1, unshaded).
fn setting_b() -> bool {
    std::env::var("SETTING").is_ok_and(|s| s == "b")
}

fn side() -> u32 {
    if let Some(n) = std::env::var("SIDE").ok().and_then(|s| s.parse().ok()) {
        return n;
    }
    if setting_b() {
        512
    } else {
        256
    }
}

fn scene_for(v: &Arc<Volume>, tf: &str) -> Scene {
    let mut scene = Scene::new(v.clone(), preset(tf).unwrap());
    if setting_b() {
        scene.step_voxels = 0.5;
        scene.lighting = Some(volcast::Lighting::default());
    }
    scene
}

/// CPU time of the whole process (all threads, dead ones included), in ms.
fn cpu_ms() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let t = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields 14 and 15 (utime, stime) are at 11 and 12 after the ')'; ticks of 10 ms.
    (t(11) + t(12)) * 10.0
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let views: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(24);
    let threads: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    let verbose = std::env::var_os("VERBOSE").is_some();
    let wanted: Option<Vec<String>> = args
        .get(3)
        .map(|s| s.split(',').map(String::from).collect());
    let mut sets = Vec::new();
    for (file, dims, tf) in [
        ("foot-lossy_256x256x256_uint8.raw", [256, 256, 256], "foot"),
        (
            "aneurism_256x256x256_uint8.raw",
            [256, 256, 256],
            "aneurism",
        ),
        ("engine_256x256x128_uint8.raw", [256, 256, 128], "engine"),
        ("fuel_64x64x64_uint8.raw", [64, 64, 64], "fuel"),
    ] {
        if let Ok(only) = std::env::var("DATASETS") {
            if !only.split(',').any(|x| x == tf) {
                continue;
            }
        }
        let Some(mut v) = load(file, dims) else {
            eprintln!("skip {file}: absent");
            continue;
        };
        if tf == "fuel" {
            v = enlarge(&v, 256);
        }
        if let Some(f) = std::env::var("SHRINK").ok().and_then(|f| f.parse().ok()) {
            v = shrink(&v, f);
        }
        sets.push((tf, Arc::new(v)));
    }
    if let Ok(pair) = std::env::var("AB") {
        let all = configs(threads);
        let pick = |n: &str| {
            all.iter()
                .find(|(m, _)| *m == n)
                .unwrap_or_else(|| panic!("no config {n}"))
                .1
                .clone()
        };
        let names: Vec<&str> = pair.split(',').collect();
        assert_eq!(names.len(), 2, "AB=configA,configB");
        ab(
            &sets,
            views,
            [names[0], names[1]],
            [pick(names[0]), pick(names[1])],
        );
        return;
    }
    let cfgs: Vec<_> = configs(threads)
        .into_iter()
        .filter(|(n, _)| wanted.as_ref().is_none_or(|w| w.iter().any(|x| x == n)))
        .collect();
    let mut renderer = Renderer::new();
    println!(
        "# {views} views, 256x256, {threads} threads; median wall ms / mean CPU ms per frame (median k, simd)"
    );
    print!("{:<22}", "config");
    for (n, _) in &sets {
        print!("{n:>26}");
    }
    println!("{:>12}", "mean");
    let mut rows = Vec::new();
    for (name, o) in &cfgs {
        print!("{name:<22}");
        let mut meds = Vec::new();
        for (tf, v) in &sets {
            let scene = scene_for(v, tf);
            let mut seed = 0x5eedu64;
            let mut times = Vec::new();
            let mut ks = Vec::new();
            let mut simd = String::new();
            let mut cpu = 0.0;
            // Reference: a few views only (it is slow); others: all. Warm the caches first.
            let n = if o.engine == EngineKind::Reference {
                views.min(3)
            } else {
                views
            };
            let warm = Camera::orbit(v, &Orbit::default(), side(), side()).unwrap();
            renderer.render(&scene, &warm, o).unwrap();
            for _ in 0..n {
                let cam = next_view(&mut seed, v);
                let t = Instant::now();
                let c0 = cpu_ms();
                let (_, s) = renderer.render(&scene, &cam, o).unwrap();
                cpu += cpu_ms() - c0;
                times.push(t.elapsed().as_secs_f64() * 1e3);
                if verbose {
                    eprintln!(
                        "{name} {tf}: {:.1} ms setup {:.3} prod {:?} cons {:?} wait {:?} rays {} frusta {} footprints {} segs {} samples {} skipped {} blockskip {} early {} occ {}/{}",
                        s.frame_ms, s.setup_ms, s.producer_busy_ms, s.consumer_busy_ms, s.consumer_wait_ms,
                        s.rays_traversed, s.frusta_traversed, s.footprints, s.segments, s.samples_evaluated,
                        s.samples_skipped_by_hash, s.samples_skipped_by_blocks, s.rays_terminated_early, s.occupied_leaves, s.leaves
                    );
                }
                ks.push(s.k_used);
                simd = s.simd.clone();
            }
            let m = median(&mut times);
            ks.sort_unstable();
            print!(
                "{:>26}",
                format!(
                    "{m:.1}/{:.1}cpu (k{} {})",
                    cpu / n as f64,
                    ks[ks.len() / 2],
                    simd
                )
            );
            meds.push(m);
        }
        let mean = meds.iter().sum::<f64>() / meds.len().max(1) as f64;
        println!("{mean:>12.1}");
        rows.push((name, mean));
    }
    // With `--features volcast/ray-cycles`: every kernel call of the run, for
    // bench/ray-cycles.py.
    if let Ok(path) = std::env::var("RAY_CYCLES") {
        let rows: String = volcast::engine::ray_cycles::take()
            .iter()
            .map(|r| format!("{} {} {} {}\n", r[0], r[1], r[2], r[3]))
            .collect();
        std::fs::write(&path, rows).unwrap();
    }
}

/// Largest difference of any channel of any pixel between two frames of one size.
fn largest_difference(a: &volcast::Frame, b: &volcast::Frame) -> f32 {
    a.pixels()
        .iter()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0, f32::max)
}

/// Two configurations side by side: every view rendered with A then B, three repeats,
/// each configuration with its own `Renderer`; medians and the median per-view ratio.
fn ab(sets: &[(&str, Arc<Volume>)], views: usize, names: [&str; 2], opts: [RenderOptions; 2]) {
    println!(
        "# {} vs {}: {views} views x 3 repeats, 256x256, interleaved; median ms and median per-view ratio A/B",
        names[0], names[1]
    );
    for (tf, v) in sets {
        // `AB_COPY=1`: arm B renders its own copy of the volume, so what one arm does to
        // the volume's pages (huge pages move them in place) cannot reach the other.
        let copy = std::env::var_os("AB_COPY").map(|_| Arc::new(fresh_copy(v)));
        // `AB_BRICKS=B`: arm B renders the volume stored in bricks of B cells.
        let copy = match std::env::var("AB_BRICKS") {
            Ok(b) => Some(Arc::new(
                fresh_copy(v)
                    .into_bricked(b.parse().expect("AB_BRICKS: a brick side"))
                    .unwrap(),
            )),
            Err(_) => copy,
        };
        // `AB_BOTH=1` (with `AB_BRICKS`): arm A renders the stored bricks too.
        let a_volume = match (&copy, std::env::var_os("AB_BOTH")) {
            (Some(c), Some(_)) => c,
            _ => v,
        };
        let scenes = [
            scene_for(a_volume, tf),
            scene_for(copy.as_ref().unwrap_or(v), tf),
        ];
        let mut renderers = [Renderer::new(), Renderer::new()];
        let warm = Camera::orbit(v, &Orbit::default(), side(), side()).unwrap();
        for i in 0..2 {
            renderers[i].render(&scenes[i], &warm, &opts[i]).unwrap();
        }
        let mut times = [Vec::new(), Vec::new()];
        let mut ratios = Vec::new();
        let mut evaluated = [0u64; 2];
        // `AB_FLUSH=MB`: before every timed frame, write MB megabytes elsewhere, so each
        // frame starts with the caches as a peer's frame leaves them (`bench peers`
        // alternates volcast and VTK frame by frame).
        let mut flush = vec![
            0u8;
            std::env::var("AB_FLUSH")
                .ok()
                .and_then(|m| m.parse::<usize>().ok())
                .unwrap_or(0)
                << 20
        ];
        let mut evict = move || {
            for i in (0..flush.len()).step_by(64) {
                flush[i] = flush[i].wrapping_add(1);
            }
            std::hint::black_box(&flush);
        };
        // `AB_DIFF=1`: also the largest difference of any pixel channel between the arms'
        // frames of a view (0 when a variant must render the same image).
        let check_images = std::env::var_os("AB_DIFF").is_some();
        let mut arm_a_frame = None;
        let mut image_diff = 0f32;
        let mut seed = 0x5eedu64;
        for _ in 0..views {
            let cam = next_view(&mut seed, v);
            let mut per = [Vec::new(), Vec::new()];
            for _ in 0..3 {
                for i in 0..2 {
                    evict();
                    let t = Instant::now();
                    let (frame, st) = renderers[i].render(&scenes[i], &cam, &opts[i]).unwrap();
                    per[i].push(t.elapsed().as_secs_f64() * 1e3);
                    if check_images {
                        match (i, &arm_a_frame) {
                            (0, _) => arm_a_frame = Some(frame),
                            (_, Some(a)) => {
                                image_diff = image_diff.max(largest_difference(a, &frame))
                            }
                            _ => {}
                        }
                    }
                    evaluated[i] += st.samples_evaluated;
                }
            }
            let m = per.map(|mut p| median(&mut p));
            ratios.push(m[0] / m[1]);
            times[0].push(m[0]);
            times[1].push(m[1]);
        }
        if check_images {
            println!("{tf:<10} largest pixel difference between the arms: {image_diff:e}");
        }
        let [mut a, mut b] = times;
        let per_frame = |e: u64| e as f64 / (3 * views) as f64 / 1e6;
        println!(
            "{tf:<10} A {:6.2} ms ({:.2} M samples)   B {:6.2} ms ({:.2} M samples)   A/B {:.3}",
            median(&mut a),
            per_frame(evaluated[0]),
            median(&mut b),
            per_frame(evaluated[1]),
            median(&mut ratios)
        );
    }
}
