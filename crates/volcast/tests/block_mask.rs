//! The block mask (kernel/blocks.rs) only drops samples that cannot change a pixel:
//! frames with it on and off agree on every code path, and it does drop samples.

use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::kernel::{available_levels, SimdLevel};
use volcast::options::SimdChoice;
use volcast::phantom::shepp_logan;
use volcast::presets::preset;
use volcast::{Camera, EngineKind, Mode, RenderOptions, Renderer, Scene};

/// The option that selects `level`.
fn choice(level: SimdLevel) -> SimdChoice {
    match level {
        SimdLevel::Scalar => SimdChoice::Scalar,
        SimdLevel::Avx2 => SimdChoice::Avx2,
        SimdLevel::Avx512 => SimdChoice::Avx512,
    }
}

#[test]
fn frames_with_and_without_the_block_mask_agree() {
    let volume = Arc::new(shepp_logan(64));
    for level in available_levels() {
        let simd = choice(level);
        let mut skipped = 0;
        // Samples dropped without early termination: 4³ blocks only, then 2³ sub-blocks.
        let mut dropped = [0u64; 2];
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
                    for (et, sub_blocks) in [
                        (RenderOptions::default().early_termination, true),
                        (RenderOptions::default().early_termination, false),
                        (None, true),
                        (None, false),
                    ] {
                        let on = RenderOptions {
                            engine,
                            simd,
                            threads: Some(2),
                            early_termination: et,
                            sub_blocks,
                            // The producer's leaf boxes would cut samples before the
                            // kernel: tested on their own below.
                            leaf_boxes: false,
                            ..RenderOptions::default()
                        };
                        let off = RenderOptions {
                            block_mask: false,
                            ..on.clone()
                        };
                        let what = format!(
                            "{level:?} {mode:?} {engine:?} view {i} et {et:?} sub-blocks {sub_blocks}"
                        );
                        let (a, sa) = Renderer::new().render(&scene, &cam, &on).unwrap();
                        let (b, sb) = Renderer::new().render(&scene, &cam, &off).unwrap();
                        assert_eq!(sb.samples_skipped_by_blocks, 0, "{what}");
                        if et.is_none() {
                            // The same samples in all: those the mask drops plus those
                            // evaluated. (With early termination the packed batches can
                            // end a ray a few samples apart.)
                            assert_eq!(
                                sa.samples_evaluated + sa.samples_skipped_by_blocks,
                                sb.samples_evaluated,
                                "{what}"
                            );
                        }
                        skipped += sa.samples_skipped_by_blocks;
                        if et.is_none() {
                            dropped[sub_blocks as usize] += sa.samples_skipped_by_blocks;
                        }
                        // Early termination stops at the end of a batch, and packed
                        // batches end elsewhere: the pixels then differ by at most what
                        // the termination threshold leaves out.
                        let tol = et.map_or(1e-6, |t| (1.0 - t) as f32);
                        for (p, q) in a.pixels().iter().zip(b.pixels()) {
                            for c in 0..4 {
                                assert!((p[c] - q[c]).abs() <= tol, "{what}: {p:?} vs {q:?}");
                            }
                        }
                    }
                }
            }
        }
        assert!(skipped > 0, "the {level:?} path dropped no sample");
        assert!(
            dropped[1] > dropped[0],
            "{level:?}: sub-blocks dropped no more than blocks: {dropped:?}"
        );
    }
}

/// The producer's leaf boxes (the kept sub-blocks' box per 8³ leaf) only cut samples the
/// mask drops anyway: the same samples are evaluated and the frames agree, in every mode
/// the mask serves, on every SIMD path, while fewer samples are handed to the kernel.
#[test]
fn leaf_boxes_keep_every_evaluated_sample() {
    let volume = Arc::new(shepp_logan(64));
    for level in available_levels() {
        let simd = choice(level);
        let mut handed = [0u64; 2];
        for mode in [Mode::Dvr, Mode::Mip] {
            let mut scene = Scene::new(volume.clone(), preset("shepp-logan").unwrap());
            scene.mode = mode;
            for (i, az) in [0.0, 37.0, 115.0, 250.0].into_iter().enumerate() {
                let orbit = Orbit {
                    azimuth_deg: az,
                    elevation_deg: 25.0 - 20.0 * i as f64,
                    zoom: 1.0 + 0.5 * i as f64,
                    orthographic: i == 2,
                    ..Orbit::default()
                };
                let cam = Camera::orbit(&volume, &orbit, 64, 48).unwrap();
                let with = RenderOptions {
                    simd,
                    threads: Some(2),
                    early_termination: None,
                    ..RenderOptions::default()
                };
                let without = RenderOptions {
                    leaf_boxes: false,
                    ..with.clone()
                };
                let what = format!("{level:?} {mode:?} view {i}");
                let (a, sa) = Renderer::new().render(&scene, &cam, &with).unwrap();
                let (b, sb) = Renderer::new().render(&scene, &cam, &without).unwrap();
                assert_eq!(sa.samples_evaluated, sb.samples_evaluated, "{what}");
                handed[0] += sb.samples_evaluated + sb.samples_skipped_by_blocks;
                handed[1] += sa.samples_evaluated + sa.samples_skipped_by_blocks;
                // The same samples, but batches start at other samples, and a batch's
                // positions step in f32 from its first: they differ by rounding.
                for (p, q) in a.pixels().iter().zip(b.pixels()) {
                    for c in 0..4 {
                        assert!((p[c] - q[c]).abs() <= 1e-4, "{what}: {p:?} vs {q:?}");
                    }
                }
            }
        }
        assert!(
            handed[1] < handed[0],
            "{level:?}: boxes handed out as many samples: {handed:?}"
        );
    }
}
