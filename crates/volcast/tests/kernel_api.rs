//! The kernel's API contract: level choice and names, layout reuse and memory.

mod kernel_support;

use std::sync::Arc;

use kernel_support::*;
use volcast::kernel::{
    available_levels, detect_best, resolve, KernelContext, SimdLevel, VolumeLayout,
};
use volcast::options::{RenderOptions, SimdChoice};
use volcast::{phantom, Scene, Volume, VoxelData};

#[test]
fn levels_resolve_and_name_themselves() {
    let levels = available_levels();
    assert_eq!(levels[0], SimdLevel::Scalar);
    assert_eq!(resolve(SimdChoice::Auto).unwrap(), detect_best());
    assert_eq!(resolve(SimdChoice::Scalar).unwrap(), SimdLevel::Scalar);
    for (choice, level) in [
        (SimdChoice::Avx2, SimdLevel::Avx2),
        (SimdChoice::Avx512, SimdLevel::Avx512),
    ] {
        match resolve(choice) {
            Ok(l) => assert_eq!(l, level),
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.contains("--simd") && msg.contains(level.name()),
                    "{msg}"
                );
                assert!(!levels.contains(&level));
            }
        }
    }
    let scene = Scene::new(Arc::new(phantom::shepp_logan(8)), relative_tf());
    for choice in [
        SimdChoice::Auto,
        SimdChoice::Scalar,
        SimdChoice::Avx2,
        SimdChoice::Avx512,
    ] {
        let opts = RenderOptions {
            simd: choice,
            ..RenderOptions::default()
        };
        let ctx = KernelContext::new(&scene, &opts);
        let name = ctx.simd_name();
        assert!(name.starts_with(ctx.simd_level().name()), "{name}");
        assert!(levels.contains(&ctx.simd_level()));
        if resolve(choice).is_err() {
            assert!(name.contains("unavailable"), "{name}");
        }
    }
}

#[test]
fn layouts_are_shareable_and_checked_against_their_volume() {
    fn shareable<T: Send + Sync>() {}
    shareable::<VolumeLayout>();
    let a = Arc::new(phantom::shepp_logan(12));
    let b = Arc::new(phantom::shepp_logan(12));
    let layout = VolumeLayout::bricked(a.clone(), 8).unwrap();
    assert!(layout.is_for(&a) && !layout.is_for(&b));
    let scene_a = Scene::new(a, relative_tf());
    let scene_b = Scene::new(b, relative_tf());
    let opts = RenderOptions::default();
    assert_eq!(
        KernelContext::with_layout(&scene_a, &opts, &layout).layout_name(),
        "bricked-8"
    );
    // A layout of another volume is not read: the context uses the linear array.
    assert_eq!(
        KernelContext::with_layout(&scene_b, &opts, &layout).layout_name(),
        "linear"
    );
    let from = VolumeLayout::from_options(
        &scene_a.volume,
        &RenderOptions {
            bricked: false,
            ..opts
        },
    )
    .unwrap();
    assert!(!from.is_bricked() && from.extra_bytes() == 0);
}

#[test]
fn brick_memory_follows_the_apron_arithmetic() {
    let n = 64;
    let v = Arc::new(Volume::new([n, n, n], VoxelData::U8(vec![0; n * n * n].into())).unwrap());
    let raw = v.size_bytes() as f64;
    for (b, side) in [(16usize, 17usize), (32, 33)] {
        let l = VolumeLayout::bricked(v.clone(), b).unwrap();
        // 63 cells per axis → ceil(63 / b) bricks of (b + 1)³ voxels, plus tables and pad.
        let bricks = 63usize.div_ceil(b).pow(3) * side.pow(3);
        let extra = l.extra_bytes();
        assert!(
            extra >= bricks && extra < bricks + 4096,
            "{b}: {extra} vs {bricks}"
        );
        assert!((extra as f64 / raw) < 1.25);
    }
}

/// A run of rays through `render_rays` gives exactly each ray's `render_ray` result (the
/// shared set-up of the constants changes nothing), and pixels without work come back
/// transparent, in order: DVR unshaded and shaded, and MIP, every voxel type and level,
/// rays with several ranges.
#[test]
fn a_run_of_rays_matches_ray_by_ray() {
    use volcast::camera::{Camera, Ray};
    use volcast::kernel::RayResult;
    use volcast::ray::{pixel_model_ray, sample_span, RaySpan};
    use volcast::Mode;
    let base = phantom::shepp_logan(20);
    for ty in VOXEL_TYPES {
        for (mode, shaded) in [(Mode::Dvr, false), (Mode::Dvr, true), (Mode::Mip, false)] {
            let scene = scene(convert(&base, ty), mode, shaded);
            let cam = Camera::orbit(&scene.volume, &orbit(30.0, 20.0, false), 24, 24).unwrap();
            // Every third pixel without work; the others' samples in three ranges.
            type Job = (Ray, RaySpan, Vec<std::ops::Range<u32>>);
            let jobs: Vec<Option<Job>> = (0..24 * 24)
                .map(|i| {
                    let ray = pixel_model_ray(&scene.volume, &cam, i % 24, i / 24);
                    let span = sample_span(&scene.volume, &ray, scene.step())?;
                    let n = span.count as u32;
                    let ranges = vec![0..n / 3, n / 3 + 2..n / 2, n / 2 + 1..n];
                    (i % 3 != 0).then_some((ray, span, ranges))
                })
                .collect();
            for level in available_levels() {
                let opts = options(level, Some(0.99));
                let ctx = KernelContext::new(&scene, &opts);
                let mut got = Vec::new();
                let run = jobs
                    .iter()
                    .map(|j| j.as_ref().map(|(r, s, g)| (r, s, g.as_slice())));
                ctx.render_rays(run, |res| got.push(res));
                let want: Vec<RayResult> = jobs
                    .iter()
                    .map(|j| match j {
                        Some((r, s, g)) => ctx.render_ray(r, s, g, None),
                        None => RayResult::default(),
                    })
                    .collect();
                assert_eq!(
                    got,
                    want,
                    "{ty:?} {mode:?} shaded {shaded} {}",
                    level.name()
                );
                assert!(want.iter().any(|r| r.samples_evaluated > 0));
            }
        }
    }
}
