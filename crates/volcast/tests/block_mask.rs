//! The block mask (kernel/blocks.rs) only drops samples that cannot change a pixel:
//! frames with it on and off agree, and it does drop samples where it runs.

use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::kernel::{detect_best, SimdLevel};
use volcast::phantom::shepp_logan;
use volcast::presets::preset;
use volcast::{Camera, EngineKind, Mode, RenderOptions, Renderer, Scene};

#[test]
fn frames_with_and_without_the_block_mask_agree() {
    let volume = Arc::new(shepp_logan(64));
    let mut skipped = 0;
    for mode in [Mode::Dvr, Mode::Mip] {
        let mut scene = Scene::new(volume.clone(), preset("shepp-logan").unwrap());
        scene.mode = mode;
        for engine in [EngineKind::Streaming, EngineKind::Conventional] {
            for (i, az) in [0.0, 37.0, 115.0, 250.0].into_iter().enumerate() {
                let orbit = Orbit {
                    azimuth_deg: az,
                    elevation_deg: 25.0 - 20.0 * i as f64,
                    zoom: 1.0 + 0.5 * i as f64,
                    ..Orbit::default()
                };
                let cam = Camera::orbit(&volume, &orbit, 64, 48).unwrap();
                let on = RenderOptions {
                    engine,
                    threads: Some(2),
                    ..RenderOptions::default()
                };
                let off = RenderOptions {
                    block_mask: false,
                    ..on.clone()
                };
                let (a, sa) = Renderer::new().render(&scene, &cam, &on).unwrap();
                let (b, sb) = Renderer::new().render(&scene, &cam, &off).unwrap();
                assert_eq!(sb.samples_skipped_by_blocks, 0);
                // Same samples in all: those the mask drops plus those evaluated.
                assert_eq!(
                    sa.samples_evaluated + sa.samples_skipped_by_blocks,
                    sb.samples_evaluated,
                    "{mode:?} {engine:?} view {i}"
                );
                skipped += sa.samples_skipped_by_blocks;
                for (p, q) in a.pixels().iter().zip(b.pixels()) {
                    for c in 0..4 {
                        assert!(
                            (p[c] - q[c]).abs() <= 1e-6,
                            "{mode:?} {engine:?} view {i}: {p:?} vs {q:?}"
                        );
                    }
                }
            }
        }
    }
    if detect_best() == SimdLevel::Avx512 {
        assert!(skipped > 0, "the AVX-512 path dropped no sample");
    }
}
