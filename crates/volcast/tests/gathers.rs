//! The AVX2 path's two ways of fetching voxels and table entries (`RenderOptions::gathers`):
//! gather instructions and scalar loads must give the same pixels, bit for bit, and hand
//! the same samples to the kernel, for every voxel type, mode, layout and filter.

mod kernel_support;

use std::sync::Arc;

use kernel_support::*;
use volcast::camera::Camera;
use volcast::kernel::{available_levels, KernelContext, SimdLevel};
use volcast::options::{Gathers, RenderOptions, SimdChoice};
use volcast::presets::preset;
use volcast::{phantom, Frame, Mode, Renderer, Scene, Volume};

fn avx2() -> bool {
    available_levels().contains(&SimdLevel::Avx2)
}

fn same_frames(a: &Frame, b: &Frame, what: &str) {
    for (i, (p, q)) in a.pixels().iter().zip(b.pixels()).enumerate() {
        assert_eq!(
            p.map(f32::to_bits),
            q.map(f32::to_bits),
            "{what}: pixel {i}"
        );
    }
}

fn modes() -> Vec<(Mode, bool)> {
    vec![
        (Mode::Dvr, false),
        (Mode::Dvr, true),
        (Mode::Mip, false),
        (Mode::MinIp, false),
        (Mode::Average, false),
        (Mode::Isosurface { value: 0.0 }, false),
    ]
}

/// An isosurface at the middle of the volume's range; other modes as they are.
fn with_value(mode: Mode, v: &Volume) -> Mode {
    match mode {
        Mode::Isosurface { .. } => {
            let (lo, hi) = v.value_range();
            Mode::Isosurface {
                value: 0.5 * (lo + hi),
            }
        }
        m => m,
    }
}

#[test]
fn loads_and_gather_instructions_give_the_same_kernel_frames() {
    if !avx2() {
        eprintln!("skipped: no AVX2");
        return;
    }
    // A cube, and an odd shape whose last rows make the kernel's tail check fire.
    let shapes = [phantom::shepp_logan(20), {
        let v = phantom::shepp_logan(17);
        let d = v.data();
        let dims = [17, 11, 6];
        let n = dims[0] * dims[1] * dims[2];
        let data: Vec<u8> = (0..n)
            .map(|i| (d.get(i * 3 % v.voxel_count()) * 255.0).clamp(0.0, 255.0) as u8)
            .collect();
        Volume::new(dims, volcast::VoxelData::U8(data.into())).unwrap()
    }];
    let mut checked = 0;
    for base in &shapes {
        for ty in VOXEL_TYPES {
            let volume = convert(base, ty);
            for (mode, shaded) in modes() {
                let s = scene(volume.clone(), with_value(mode, &volume), shaded);
                for layout in layouts(&s.volume) {
                    for (az, el, ortho) in [(30.0, 20.0, false), (-115.0, -40.0, true)] {
                        let cam = Camera::orbit(&s.volume, &orbit(az, el, ortho), 24, 20).unwrap();
                        let run = |gathers: Gathers| {
                            let opts = RenderOptions {
                                gathers,
                                ..options(SimdLevel::Avx2, Some(0.99))
                            };
                            let ctx = KernelContext::with_layout(&s, &opts, &layout);
                            assert_eq!(ctx.simd_level(), SimdLevel::Avx2);
                            kernel_frame(&ctx, &s, &cam)
                        };
                        let (fa, ra) = run(Gathers::Instructions);
                        let (fb, rb) = run(Gathers::Loads);
                        let what = format!(
                            "{ty:?} {dims:?} {mode:?} shaded {shaded} {} view {az}",
                            layout.name(),
                            dims = s.volume.dims()
                        );
                        same_frames(&fa, &fb, &what);
                        for (x, y) in ra.iter().zip(&rb) {
                            assert_eq!(x.samples_evaluated, y.samples_evaluated, "{what}");
                        }
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 0);
}

#[test]
fn loads_and_gather_instructions_give_the_same_engine_frames() {
    if !avx2() {
        eprintln!("skipped: no AVX2");
        return;
    }
    let volume = Arc::new(phantom::shepp_logan(48));
    for (mode, shaded) in [(Mode::Dvr, false), (Mode::Dvr, true), (Mode::Mip, false)] {
        let mut s = Scene::new(volume.clone(), preset("shepp-logan").unwrap());
        s.mode = mode;
        s.lighting = shaded.then(volcast::Lighting::default);
        for refine in [false, true] {
            let cam = Camera::orbit(&volume, &orbit(40.0, 25.0, false), 48, 40).unwrap();
            let opts = |gathers: Gathers| RenderOptions {
                simd: SimdChoice::Avx2,
                threads: Some(2),
                refine,
                gathers,
                ..RenderOptions::default()
            };
            let (a, sa) = Renderer::new()
                .render(&s, &cam, &opts(Gathers::Instructions))
                .unwrap();
            let (b, sb) = Renderer::new()
                .render(&s, &cam, &opts(Gathers::Loads))
                .unwrap();
            let what = format!("{mode:?} shaded {shaded} refine {refine}");
            same_frames(&a, &b, &what);
            assert_eq!(sa.samples_evaluated, sb.samples_evaluated, "{what}");
            assert_eq!(
                sa.samples_skipped_by_hash, sb.samples_skipped_by_hash,
                "{what}"
            );
            if refine {
                assert!(
                    sa.samples_skipped_by_hash > 0,
                    "{what}: the filter skipped nothing"
                );
            }
        }
    }
}

#[test]
fn gathers_default_to_loads() {
    assert_eq!(RenderOptions::default().gathers, Gathers::Auto);
    assert!(Gathers::Auto.loads());
    assert!(Gathers::Loads.loads());
    assert!(!Gathers::Instructions.loads());
    assert_eq!(Gathers::parse("instructions"), Some(Gathers::Instructions));
    assert_eq!(Gathers::parse("gpu"), None);
}
