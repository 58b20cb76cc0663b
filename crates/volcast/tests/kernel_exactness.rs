//! The kernel against the reference engine: with early termination off every pixel must
//! agree to one 8-bit level, for every voxel type, layout, SIMD level and camera.

mod kernel_support;

use std::path::PathBuf;
use std::sync::Arc;

use kernel_support::*;
use volcast::camera::Camera;
use volcast::engine::reference;
use volcast::kernel::{available_levels, KernelContext, VolumeLayout};
use volcast::options::TableLookup;
use volcast::{
    phantom, presets, Lighting, Mode, RenderOptions, Scene, Volume, VoxelData, VoxelType,
};

/// Renders the scene with the reference and with the kernel in every available level,
/// the given layouts and both table lookups; asserts at most one 8-bit level of
/// difference.
fn check(scene: &Scene, camera: &Camera, layouts: &[VolumeLayout], what: &str) {
    let (want, _) = reference::render(scene, camera, None);
    for level in available_levels() {
        for layout in layouts {
            for lookup in [TableLookup::Nearest, TableLookup::Linear] {
                let opts = RenderOptions {
                    table_lookup: lookup,
                    ..options(level, None)
                };
                let ctx = KernelContext::with_layout(scene, &opts, layout);
                assert_eq!(ctx.simd_level(), level);
                let (got, _) = kernel_frame(&ctx, scene, camera);
                let diff = want.max_channel_difference_8bit(&got, BG);
                assert!(
                    diff <= 1,
                    "{what}: {} {} {lookup:?} differs by {diff}/255",
                    level.name(),
                    layout.name()
                );
            }
        }
    }
}

#[test]
fn every_voxel_type_layout_and_level_matches_the_reference() {
    let base = phantom::shepp_logan(20);
    for ty in VOXEL_TYPES {
        let s = scene(convert(&base, ty), Mode::Dvr, false);
        let cam = Camera::orbit(&s.volume, &orbit(30.0, 20.0, false), 28, 28).unwrap();
        check(
            &s,
            &cam,
            &layouts(&s.volume),
            &format!("shepp-logan {ty:?}"),
        );
    }
}

#[test]
fn shading_mip_and_projections_match_the_reference() {
    let vols = [
        ("shepp-logan", phantom::shepp_logan(18)),
        ("marschner-lobb", phantom::marschner_lobb(17)),
    ];
    for (name, v) in vols {
        for (mode, shaded) in [(Mode::Dvr, true), (Mode::Dvr, false), (Mode::Mip, false)] {
            for ortho in [false, true] {
                let s = scene(v.clone(), mode, shaded);
                let cam = Camera::orbit(&s.volume, &orbit(-50.0, 35.0, ortho), 26, 24).unwrap();
                let lay = [
                    VolumeLayout::linear(s.volume.clone()),
                    VolumeLayout::bricked(s.volume.clone(), 8).unwrap(),
                ];
                check(
                    &s,
                    &cam,
                    &lay,
                    &format!("{name} {mode:?} shaded={shaded} ortho={ortho}"),
                );
            }
        }
    }
}

#[test]
fn anisotropic_spacing_and_fine_steps_match_the_reference() {
    let v = phantom::shepp_logan(16)
        .with_spacing([0.8, 1.0, 2.1])
        .unwrap();
    for ty in [VoxelType::U8, VoxelType::I16] {
        for shaded in [false, true] {
            let mut s = scene(convert(&v, ty), Mode::Dvr, shaded);
            s.step_voxels = 0.6;
            let cam = Camera::orbit(&s.volume, &orbit(110.0, -25.0, false), 24, 24).unwrap();
            check(
                &s,
                &cam,
                &layouts(&s.volume),
                &format!("anisotropic {ty:?} shaded={shaded}"),
            );
        }
    }
}

#[test]
fn thin_and_odd_volumes_match_the_reference() {
    // Axes one voxel thick, two voxels thick, and sizes that leave partial bricks.
    for dims in [[1, 9, 7], [9, 1, 7], [6, 5, 1], [2, 2, 2], [13, 3, 11]] {
        let n = dims[0] * dims[1] * dims[2];
        let data = (0..n).map(|i| ((i * 37 + 11) % 256) as u8).collect();
        let v = Volume::new(dims, VoxelData::U8(data)).unwrap();
        for ty in [VoxelType::U8, VoxelType::U16, VoxelType::F32] {
            for shaded in [false, true] {
                let s = scene(convert(&v, ty), Mode::Dvr, shaded);
                let cam = Camera::orbit(&s.volume, &orbit(20.0, 60.0, true), 12, 12).unwrap();
                check(
                    &s,
                    &cam,
                    &layouts(&s.volume),
                    &format!("{dims:?} {ty:?} shaded={shaded}"),
                );
            }
        }
    }
}

#[test]
fn early_termination_error_is_bounded_by_the_remaining_transmittance() {
    let mut s = scene(phantom::shepp_logan(24), Mode::Dvr, true);
    // Opaque enough that many rays terminate.
    s.tf = volcast::TransferFunction::new(
        "opaque",
        volcast::transfer::Domain::Relative,
        vec![
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.15, 0.0, 0.0, 0.0, 0.0],
            [0.2, 0.5, 0.6, 0.9, 0.3],
            [1.0, 1.0, 1.0, 1.0, 0.9],
        ],
    )
    .unwrap();
    let cam = Camera::orbit(&s.volume, &orbit(10.0, 10.0, false), 32, 32).unwrap();
    let (want, _) = reference::render(&s, &cam, None);
    for th in [0.9, 0.99] {
        for level in available_levels() {
            for layout in [
                VolumeLayout::linear(s.volume.clone()),
                VolumeLayout::bricked(s.volume.clone(), 8).unwrap(),
            ] {
                let ctx = KernelContext::with_layout(&s, &options(level, Some(th)), &layout);
                let (got, results) = kernel_frame(&ctx, &s, &cam);
                let ended = results.iter().filter(|r| r.terminated_early).count();
                assert!(ended > 0, "the test must exercise termination");
                // What the reference adds behind a terminated ray is at most the remaining
                // transmittance times the brightest shaded colour (ambient+diffuse+specular).
                let bound = (1.0 - th) as f32;
                let max_rgb = 1.3;
                for (p, (a, b)) in want.pixels().iter().zip(got.pixels()).enumerate() {
                    for c in 0..4 {
                        let lim = if c == 3 { bound } else { bound * max_rgb } + 2e-3;
                        let d = a[c] - b[c];
                        assert!(
                            (-2e-3..=lim).contains(&d),
                            "{} {} th {th} pixel {p} channel {c}: {} vs {}",
                            level.name(),
                            layout.name(),
                            a[c],
                            b[c]
                        );
                    }
                }
                for r in &results {
                    if r.terminated_early {
                        assert!(r.rgba[3] >= th as f32 - 1e-5);
                    }
                }
            }
        }
    }
}

fn data_dir() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper");
    p.is_dir().then_some(p)
}

#[test]
fn paper_datasets_match_the_reference_at_64() {
    let Some(dir) = data_dir() else {
        eprintln!("skipping: ../../../shared/data/paper is absent");
        return;
    };
    let sets = [
        ("engine_256x256x128_uint8.raw", [256, 256, 128], "engine"),
        (
            "aneurism_256x256x256_uint8.raw",
            [256, 256, 256],
            "aneurism",
        ),
        ("foot-lossy_256x256x256_uint8.raw", [256, 256, 256], "foot"),
        ("fuel_64x64x64_uint8.raw", [64, 64, 64], "fuel"),
    ];
    for (i, (file, dims, tf)) in sets.into_iter().enumerate() {
        let path = dir.join(file);
        let Ok(bytes) = std::fs::read(&path) else {
            eprintln!("skipping {}: unreadable", path.display());
            continue;
        };
        let v = Volume::new(dims, VoxelData::U8(bytes.into())).unwrap();
        let mut s = Scene::new(Arc::new(v), presets::preset(tf).unwrap());
        s.lighting = (i % 2 == 1).then(Lighting::default);
        let cam = Camera::orbit(
            &s.volume,
            &orbit(35.0 + 40.0 * i as f64, 15.0, false),
            64,
            64,
        )
        .unwrap();
        let lay = [
            VolumeLayout::linear(s.volume.clone()),
            VolumeLayout::bricked(s.volume.clone(), 32).unwrap(),
        ];
        check(&s, &cam, &lay, file);
    }
}
