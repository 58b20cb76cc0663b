//! Merged leaves (producer.rs, `RenderOptions::merged_leaves`): the frustum scheme
//! projects a 2³ group of occupied, whole leaves as one box. That box is the union of
//! the eight, so every ray still gets every sample of its occupied leaves: frames with
//! and without merging evaluate the same samples and agree, on every SIMD path, while
//! fewer boxes are projected.

use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::kernel::{available_levels, SimdLevel};
use volcast::options::SimdChoice;
use volcast::phantom::shepp_logan;
use volcast::presets::preset;
use volcast::{Camera, Mode, RenderOptions, Renderer, Scene};

fn choice(level: SimdLevel) -> SimdChoice {
    match level {
        SimdLevel::Scalar => SimdChoice::Scalar,
        SimdLevel::Avx2 => SimdChoice::Avx2,
        SimdLevel::Avx512 => SimdChoice::Avx512,
    }
}

#[test]
fn merged_leaves_keep_every_evaluated_sample() {
    let volume = Arc::new(shepp_logan(96));
    for level in available_levels() {
        let simd = choice(level);
        let mut footprints = [0u64; 2];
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
                for leaf_boxes in [true, false] {
                    let merged = RenderOptions {
                        simd,
                        threads: Some(2),
                        early_termination: None,
                        leaf_boxes,
                        ..RenderOptions::default()
                    };
                    let single = RenderOptions {
                        merged_leaves: false,
                        ..merged.clone()
                    };
                    let what = format!("{level:?} {mode:?} view {i} leaf boxes {leaf_boxes}");
                    let (a, sa) = Renderer::new().render(&scene, &cam, &merged).unwrap();
                    let (b, sb) = Renderer::new().render(&scene, &cam, &single).unwrap();
                    assert_eq!(sa.samples_evaluated, sb.samples_evaluated, "{what}");
                    assert!(sa.footprints <= sb.footprints, "{what}");
                    footprints[0] += sb.footprints;
                    footprints[1] += sa.footprints;
                    // The same samples, but ranges may start at other samples, and a
                    // batch's positions step in f32 from its first: rounding differs.
                    for (p, q) in a.pixels().iter().zip(b.pixels()) {
                        for c in 0..4 {
                            assert!((p[c] - q[c]).abs() <= 1e-4, "{what}: {p:?} vs {q:?}");
                        }
                    }
                }
            }
        }
        assert!(
            footprints[1] * 10 < footprints[0] * 9,
            "{level:?}: merging projected nearly as many boxes: {footprints:?}"
        );
    }
}
