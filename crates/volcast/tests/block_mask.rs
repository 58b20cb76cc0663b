//! The block mask (kernel/blocks.rs) only drops samples that cannot change a pixel:
//! frames with it on and off agree on every code path, and it does drop samples. The
//! producer's narrowings around it (leaf boxes, merged leaves) hand the kernel other
//! ranges but never drop a sample it evaluates.

use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::kernel::{available_levels, SimdLevel};
use volcast::options::{SimdChoice, TableLookup};
use volcast::phantom::shepp_logan;
use volcast::presets::preset;
use volcast::{Camera, EngineKind, Mode, RenderOptions, Renderer, Scene, Stats, Volume};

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

/// Four 64 × 48 views of `volume`: turned, tilted, zoomed, one orthographic.
fn four_views(volume: &Volume) -> Vec<Camera> {
    [0.0, 37.0, 115.0, 250.0]
        .into_iter()
        .enumerate()
        .map(|(i, az)| {
            let orbit = Orbit {
                azimuth_deg: az,
                elevation_deg: 25.0 - 20.0 * i as f64,
                zoom: 1.0 + 0.5 * i as f64,
                orthographic: i == 2,
                ..Orbit::default()
            };
            Camera::orbit(volume, &orbit, 64, 48).unwrap()
        })
        .collect()
}

/// Renders four views of `volume` in DVR and MIP on every SIMD path with `base` options
/// and with `other` (the same options changed), asserts that both evaluate the same
/// samples and that their frames agree to rounding, and hands each pair's stats to
/// `seen` (level, base's, other's).
fn same_samples(
    volume: &Arc<Volume>,
    base: &RenderOptions,
    other: impl Fn(&RenderOptions) -> RenderOptions,
    mut seen: impl FnMut(SimdLevel, &Stats, &Stats),
) {
    for level in available_levels() {
        for mode in [Mode::Dvr, Mode::Mip] {
            let mut scene = Scene::new(volume.clone(), preset("shepp-logan").unwrap());
            scene.mode = mode;
            for (i, cam) in four_views(volume).iter().enumerate() {
                // Every batch tested: which batches skip the test depends on where
                // batches start, and so on the ranges these options change.
                let with = RenderOptions {
                    simd: choice(level),
                    threads: Some(2),
                    early_termination: None,
                    block_trust: false,
                    // Interpolated classification is continuous in the value: the
                    // positions' rounding moves a pixel by rounding, not by an entry.
                    table_lookup: TableLookup::Linear,
                    ..base.clone()
                };
                let without = other(&with);
                let what = format!("{level:?} {mode:?} view {i}");
                let (a, sa) = Renderer::new().render(&scene, cam, &with).unwrap();
                let (b, sb) = Renderer::new().render(&scene, cam, &without).unwrap();
                assert_eq!(sa.samples_evaluated, sb.samples_evaluated, "{what}");
                seen(level, &sa, &sb);
                // The same samples, but batches start at other samples, and a batch's
                // positions step in f32 from its first: they differ by rounding. The
                // AVX2 path rounds 8-bit voxels' x weights to 2⁻¹⁴, so a position's
                // rounding can move a value by a weight step (at most 255 · 2⁻¹⁴ of a
                // grey level): frames measured up to 2e-4 apart there, 1e-4 elsewhere.
                let tolerance = if level == SimdLevel::Avx2 { 5e-4 } else { 1e-4 };
                for (p, q) in a.pixels().iter().zip(b.pixels()) {
                    for c in 0..4 {
                        let d = (p[c] - q[c]).abs();
                        assert!(d <= tolerance, "{what}: {p:?} vs {q:?}");
                    }
                }
            }
        }
    }
}

/// The producer's leaf boxes (the kept sub-blocks' box per 8³ leaf) only cut samples the
/// mask drops anyway: the same samples are evaluated and the frames agree, in every mode
/// the mask serves, on every SIMD path, while fewer samples are handed to the kernel.
#[test]
fn leaf_boxes_keep_every_evaluated_sample() {
    let volume = Arc::new(shepp_logan(64));
    let mut handed = std::collections::BTreeMap::new();
    let no_boxes = |o: &RenderOptions| RenderOptions {
        leaf_boxes: false,
        ..o.clone()
    };
    same_samples(
        &volume,
        &RenderOptions::default(),
        no_boxes,
        |level, sa, sb| {
            let h: &mut [u64; 2] = handed.entry(format!("{level:?}")).or_default();
            h[0] += sb.samples_evaluated + sb.samples_skipped_by_blocks;
            h[1] += sa.samples_evaluated + sa.samples_skipped_by_blocks;
        },
    );
    assert_eq!(handed.len(), available_levels().len());
    for (level, h) in handed {
        assert!(
            h[1] < h[0],
            "{level}: boxes handed out as many samples: {h:?}"
        );
    }
}

/// Merged leaves (`RenderOptions::merged_leaves`): the frustum scheme projects a 4³ or 2³
/// group of occupied, whole leaves as one box, the union of its leaves, so every ray still gets
/// every sample of its occupied leaves: with and without merging (and with leaf boxes on
/// or off) the same samples are evaluated and the frames agree, on every SIMD path,
/// while fewer boxes are projected.
#[test]
fn merged_leaves_keep_every_evaluated_sample() {
    let volume = Arc::new(shepp_logan(96));
    let mut footprints = std::collections::BTreeMap::new();
    for leaf_boxes in [true, false] {
        let base = RenderOptions {
            leaf_boxes,
            ..RenderOptions::default()
        };
        let single = |o: &RenderOptions| RenderOptions {
            merged_leaves: false,
            ..o.clone()
        };
        same_samples(&volume, &base, single, |level, sa, sb| {
            assert!(sa.footprints <= sb.footprints, "{level:?}");
            let f: &mut [u64; 2] = footprints.entry(format!("{level:?}")).or_default();
            f[0] += sb.footprints;
            f[1] += sa.footprints;
        });
    }
    assert_eq!(footprints.len(), available_levels().len());
    for (level, f) in footprints {
        assert!(
            f[1] * 10 < f[0] * 9,
            "{level}: merging projected nearly as many boxes: {f:?}"
        );
    }
}

/// `RenderOptions::block_trust`: a DVR batch right after one the mask kept whole skips the
/// mask's test. It only evaluates samples the mask would have dropped (transparent), so
/// the frames agree to rounding, at least as many samples are evaluated, fewer are
/// dropped — and on the SIMD paths some batches do skip the test. MIP tests every batch.
#[test]
fn trusted_batches_change_no_pixel() {
    let volume = Arc::new(shepp_logan(96));
    for level in available_levels() {
        let mut extra = 0u64;
        for mode in [Mode::Dvr, Mode::Mip] {
            let mut scene = Scene::new(volume.clone(), preset("shepp-logan").unwrap());
            scene.mode = mode;
            for (i, cam) in four_views(&volume).iter().enumerate() {
                let opts = |trust: bool| RenderOptions {
                    simd: choice(level),
                    threads: Some(2),
                    early_termination: None,
                    block_trust: trust,
                    ..RenderOptions::default()
                };
                let what = format!("{level:?} {mode:?} view {i}");
                let (a, sa) = Renderer::new().render(&scene, cam, &opts(true)).unwrap();
                let (b, sb) = Renderer::new().render(&scene, cam, &opts(false)).unwrap();
                // Every sample is handed to the kernel either way.
                assert_eq!(
                    sa.samples_evaluated + sa.samples_skipped_by_blocks,
                    sb.samples_evaluated + sb.samples_skipped_by_blocks,
                    "{what}"
                );
                assert!(sa.samples_evaluated >= sb.samples_evaluated, "{what}");
                if mode == Mode::Mip {
                    assert_eq!(sa.samples_evaluated, sb.samples_evaluated, "{what}");
                }
                extra += sa.samples_evaluated - sb.samples_evaluated;
                for (p, q) in a.pixels().iter().zip(b.pixels()) {
                    for c in 0..4 {
                        assert!((p[c] - q[c]).abs() <= 1e-4, "{what}: {p:?} vs {q:?}");
                    }
                }
            }
        }
        match level {
            SimdLevel::Scalar => assert_eq!(extra, 0, "the scalar path tests every batch"),
            _ => assert!(extra > 0, "{level:?}: no batch skipped the mask's test"),
        }
    }
}
