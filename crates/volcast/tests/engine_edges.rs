//! Edge cases of the fast engines: bad options, degenerate volumes, tiny and huge
//! projections, early termination's bound, transfer-function changes.

mod engine_support;

use std::sync::Arc;

use engine_support::*;
use volcast::camera::Orbit;
use volcast::options::{Approximation, Pipeline, Prop1Policy};
use volcast::phantom::shepp_logan;
use volcast::presets::preset;
use volcast::transfer::{Domain, TransferFunction};
use volcast::{Camera, EngineKind, Mode, RenderOptions, Renderer, Scene, Volume, VoxelData};

fn opts(engine: EngineKind) -> RenderOptions {
    RenderOptions {
        engine,
        early_termination: None,
        threads: Some(2),
        ..RenderOptions::default()
    }
}

fn fast_engines() -> Vec<RenderOptions> {
    vec![
        opts(EngineKind::Conventional),
        opts(EngineKind::Streaming),
        RenderOptions {
            pipeline: Pipeline::Split,
            k: 4,
            prop1: Prop1Policy::Never,
            ..opts(EngineKind::Streaming)
        },
        RenderOptions {
            k: 1,
            ..opts(EngineKind::Streaming)
        },
    ]
}

/// Renders with the reference and every fast engine; asserts ≤ 1/255.
fn check_all(scene: &Scene, cam: &Camera, what: &str) {
    let mut r = Renderer::new();
    let (want, _) = r.render(scene, cam, &opts(EngineKind::Reference)).unwrap();
    for o in fast_engines() {
        let (got, stats) = r.render(scene, cam, &o).unwrap();
        let d = diff(&got, &want);
        assert!(d <= 1, "{what}: {o:?} differs by {d}\n{stats:?}");
    }
}

fn ramp_tf() -> TransferFunction {
    TransferFunction::new(
        "ramp",
        Domain::Relative,
        vec![[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.8, 0.6, 0.5]],
    )
    .unwrap()
}

#[test]
fn bad_options_give_clear_errors() {
    let v = Arc::new(shepp_logan(16));
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    let cam = Camera::orbit(&v, &Orbit::default(), 32, 32).unwrap();
    let mut r = Renderer::new();
    let base = opts(EngineKind::Streaming);
    let cases: Vec<(RenderOptions, &str)> = vec![
        (
            RenderOptions {
                k: 0,
                ..base.clone()
            },
            "--k 0",
        ),
        (
            RenderOptions {
                tile_size: 0,
                ..base.clone()
            },
            "--tile-size 0",
        ),
        (
            RenderOptions {
                tile_size: 33,
                ..base.clone()
            },
            "--tile-size 33",
        ),
        (
            RenderOptions {
                hash_bits: 0,
                ..base.clone()
            },
            "--hash-bits 0",
        ),
        (
            RenderOptions {
                threads: Some(0),
                ..base.clone()
            },
            "--threads",
        ),
        (
            RenderOptions {
                producers: 0,
                ..base.clone()
            },
            "--producers",
        ),
        (
            RenderOptions {
                leaf_size: 3,
                ..base.clone()
            },
            "--leaf-size 3",
        ),
    ];
    // Refining tables that would be huge per tile.
    let huge = RenderOptions {
        refine: true,
        hash_bits: 24,
        k: 2,
        prop1: Prop1Policy::Never,
        ..base.clone()
    };
    let e = r.render(&scene, &cam, &huge).unwrap_err().to_string();
    assert!(e.contains("--hash-bits 24"), "{e}");
    for (o, needle) in cases {
        for engine in [EngineKind::Streaming, EngineKind::Conventional] {
            let o = RenderOptions {
                engine,
                ..o.clone()
            };
            let e = r.render(&scene, &cam, &o).unwrap_err().to_string();
            assert!(e.contains(needle), "{needle}: got '{e}'");
        }
    }
}

#[test]
fn one_voxel_thick_volumes_render_correctly() {
    for dims in [[1, 20, 17], [20, 1, 17], [19, 18, 1], [1, 1, 9], [1, 1, 1]] {
        let n = dims[0] * dims[1] * dims[2];
        let data: Vec<u8> = (0..n).map(|i| ((i * 37) % 251) as u8).collect();
        let v = Arc::new(Volume::new(dims, VoxelData::U8(data.into())).unwrap());
        let scene = Scene::new(v.clone(), ramp_tf());
        for (az, el, ortho) in [
            (0.0, 0.0, false),
            (90.0, 10.0, true),
            (33.0, 60.0, false),
            (0.0, 89.0, true),
        ] {
            let o = Orbit {
                azimuth_deg: az,
                elevation_deg: el,
                orthographic: ortho,
                ..Orbit::default()
            };
            let cam = Camera::orbit(&v, &o, 32, 24).unwrap();
            check_all(&scene, &cam, &format!("{dims:?} at {az},{el}"));
        }
    }
}

#[test]
fn empty_and_opaque_volumes() {
    let dims = [24, 20, 16];
    let n = 24 * 20 * 16;
    // All zeros: fully transparent under a TF that is zero at 0 — nothing to traverse.
    let empty = Arc::new(Volume::new(dims, VoxelData::U8(vec![0; n].into())).unwrap());
    let tf = TransferFunction::new(
        "t",
        Domain::Absolute,
        vec![[0.0, 0.0, 0.0, 0.0, 0.0], [10.0, 1.0, 1.0, 1.0, 0.8]],
    )
    .unwrap();
    let scene = Scene::new(empty.clone(), tf.clone());
    let cam = Camera::orbit(&empty, &Orbit::default(), 32, 32).unwrap();
    check_all(&scene, &cam, "empty");
    let mut r = Renderer::new();
    let (f, s) = r
        .render(&scene, &cam, &opts(EngineKind::Streaming))
        .unwrap();
    assert!(f.pixels().iter().all(|p| *p == [0.0; 4]));
    assert_eq!(s.samples_evaluated, 0);
    assert_eq!(s.occupied_leaves, 0);
    // Fully opaque: every voxel 255, opacity 1 — every leaf occupied.
    let full = Arc::new(Volume::new(dims, VoxelData::U8(vec![255; n].into())).unwrap());
    let opaque =
        TransferFunction::new("o", Domain::Absolute, vec![[0.0, 0.2, 0.5, 0.9, 1.0]]).unwrap();
    for mode in [Mode::Dvr, Mode::Mip] {
        let mut scene = Scene::new(full.clone(), opaque.clone());
        scene.mode = mode;
        for ortho in [false, true] {
            let o = Orbit {
                azimuth_deg: 20.0,
                elevation_deg: 30.0,
                orthographic: ortho,
                ..Orbit::default()
            };
            let cam = Camera::orbit(&full, &o, 32, 32).unwrap();
            check_all(&scene, &cam, &format!("opaque {mode:?}"));
        }
    }
}

#[test]
fn image_larger_than_the_projection_and_tiny_images() {
    let v = Arc::new(shepp_logan(24));
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    // Zoomed out: the volume covers a few pixels of a 96² image.
    for (zoom, ortho) in [(0.1, false), (0.15, true), (0.4, false)] {
        let o = Orbit {
            azimuth_deg: 40.0,
            elevation_deg: 20.0,
            zoom,
            orthographic: ortho,
            ..Orbit::default()
        };
        let cam = Camera::orbit(&v, &o, 96, 80).unwrap();
        check_all(&scene, &cam, &format!("zoom {zoom}"));
    }
    // A 5×3 image with 4-pixel tiles (partial tiles everywhere) and k = 2.
    let cam = Camera::orbit(&v, &Orbit::default(), 5, 3).unwrap();
    let mut r = Renderer::new();
    let (want, _) = r
        .render(&scene, &cam, &opts(EngineKind::Reference))
        .unwrap();
    for scheme in [Approximation::Frustum, Approximation::Corners] {
        let o = RenderOptions {
            tile_size: 4,
            k: 2,
            prop1: Prop1Policy::Never,
            approximation: scheme,
            ..opts(EngineKind::Streaming)
        };
        let (got, _) = r.render(&scene, &cam, &o).unwrap();
        if scheme == Approximation::Frustum {
            assert!(diff(&got, &want) <= 1);
        }
    }
}

#[test]
fn early_termination_stays_within_its_bound() {
    let v = Arc::new(shepp_logan(40));
    let tf = TransferFunction::new(
        "dense",
        Domain::Absolute,
        vec![
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [40.0, 0.9, 0.7, 0.5, 0.4],
            [255.0, 1.0, 1.0, 1.0, 0.9],
        ],
    )
    .unwrap();
    let scene = Scene::new(v.clone(), tf);
    let mut r = Renderer::new();
    let mut rng = Rng(99);
    for i in 0..8 {
        let cam = Camera::orbit(&v, &view(&mut rng, i), 48, 48).unwrap();
        let (want, _) = r
            .render(&scene, &cam, &opts(EngineKind::Reference))
            .unwrap();
        for th in [0.9, 0.95, 0.99] {
            // What stops contributes at most the remaining transmittance 1 − th to each
            // channel; one more level for rounding.
            let bound = ((1.0 - th) * 255.0f64).ceil() as u8 + 1;
            for mut o in fast_engines() {
                o.early_termination = Some(th);
                let (got, stats) = r.render(&scene, &cam, &o).unwrap();
                let d = diff(&got, &want);
                assert!(d <= bound, "threshold {th}: {d} > {bound} ({o:?})");
                if th == 0.9 {
                    assert!(stats.rays_terminated_early > 0);
                }
            }
        }
    }
}

#[test]
fn a_new_transfer_function_reclassifies_without_rebuilding() {
    let v = Arc::new(shepp_logan(32));
    let cam = Camera::orbit(
        &v,
        &Orbit {
            azimuth_deg: 30.0,
            elevation_deg: 15.0,
            ..Orbit::default()
        },
        48,
        48,
    )
    .unwrap();
    let mut r = Renderer::new();
    let tfs = [
        preset("shepp-logan").unwrap(),
        TransferFunction::new(
            "skull",
            Domain::Absolute,
            vec![
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [200.0, 0.0, 0.0, 0.0, 0.0],
                [255.0, 1.0, 1.0, 1.0, 0.3],
            ],
        )
        .unwrap(),
        ramp_tf(),
    ];
    let tree = r.octree(&v, 8).unwrap();
    let mut occupied = Vec::new();
    for tf in tfs {
        let scene = Scene::new(v.clone(), tf);
        let (want, _) = r
            .render(&scene, &cam, &opts(EngineKind::Reference))
            .unwrap();
        let (got, stats) = r
            .render(&scene, &cam, &opts(EngineKind::Streaming))
            .unwrap();
        assert!(diff(&got, &want) <= 1);
        occupied.push(stats.occupied_leaves);
        // The same tree object is reused.
        assert!(Arc::ptr_eq(&tree, &r.octree(&v, 8).unwrap()));
    }
    // The skull-only function occupies fewer leaves than the ramp over everything.
    assert!(occupied[1] < occupied[2], "{occupied:?}");
}

#[test]
fn kept_kernel_tables_follow_lighting_and_step_changes() {
    let v = Arc::new(shepp_logan(32));
    let cam = Camera::orbit(&v, &Orbit::default(), 40, 40).unwrap();
    let mut kept = Renderer::new();
    let variants = [
        (false, 1.0),
        (true, 1.0),
        (true, 0.5),
        (false, 0.5),
        (false, 1.0),
    ];
    for (shaded, step) in variants {
        let mut scene = Scene::new(v.clone(), ramp_tf());
        scene.lighting = shaded.then(volcast::Lighting::default);
        scene.step_voxels = step;
        let o = opts(EngineKind::Streaming);
        let (got, _) = kept.render(&scene, &cam, &o).unwrap();
        let (fresh, _) = Renderer::new().render(&scene, &cam, &o).unwrap();
        assert_eq!(
            got, fresh,
            "shaded {shaded}, step {step}: kept tables differ"
        );
        let (want, _) = kept
            .render(&scene, &cam, &opts(EngineKind::Reference))
            .unwrap();
        assert!(diff(&got, &want) <= 1, "shaded {shaded}, step {step}");
    }
}

#[test]
fn stats_describe_the_frame() {
    let v = Arc::new(shepp_logan(32));
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    let cam = Camera::orbit(
        &v,
        &Orbit {
            zoom: 2.0,
            orthographic: true,
            ..Orbit::default()
        },
        64,
        64,
    )
    .unwrap();
    let mut r = Renderer::new();
    for p in [Pipeline::Fused, Pipeline::Split] {
        let o = RenderOptions {
            pipeline: p,
            refine: true,
            k: 8,
            prop1: Prop1Policy::Never,
            ..opts(EngineKind::Streaming)
        };
        let (_, s) = r.render(&scene, &cam, &o).unwrap();
        assert_eq!(s.engine, "streaming");
        assert_eq!(s.k_used, 8);
        assert_eq!(s.consumer_busy_ms.len(), 2);
        assert!(!s.producer_busy_ms.is_empty());
        assert_eq!(s.frusta_traversed, 64); // (64 / 8)² subtiles
        assert!(s.samples_evaluated > 0 && s.segments > 0);
        assert!(s.samples_skipped_by_hash > 0, "{s:?}");
        assert!(!s.simd.is_empty());
    }
    // Conventional: per-ray traversal.
    let (_, s) = r
        .render(&scene, &cam, &opts(EngineKind::Conventional))
        .unwrap();
    assert!(s.rays_traversed > 0 && s.k_used == 1);
    // Prop. 1 enforced at a close-up: falls back and says so.
    let close = Camera::orbit(
        &v,
        &Orbit {
            zoom: 10.0,
            ..Orbit::default()
        },
        64,
        64,
    )
    .unwrap();
    let (_, s) = r
        .render(
            &scene,
            &close,
            &RenderOptions {
                prop1: Prop1Policy::Always,
                ..opts(EngineKind::Streaming)
            },
        )
        .unwrap();
    assert_eq!(s.proposition1_fallbacks, 1);
    assert!(!s.proposition1_holds);
    assert_eq!(s.k_used, 1);
    // The default (frustum scheme) keeps k: it is exact for any camera; the literal
    // scheme falls back.
    let (_, s) = r
        .render(&scene, &close, &opts(EngineKind::Streaming))
        .unwrap();
    assert!(s.k_used > 1 && s.proposition1_fallbacks == 0 && !s.proposition1_holds);
    let literal = RenderOptions {
        approximation: Approximation::Corners,
        ..opts(EngineKind::Streaming)
    };
    let (_, s) = r.render(&scene, &close, &literal).unwrap();
    assert!(s.k_used == 1 && s.proposition1_fallbacks == 1);
}

#[test]
fn anisotropic_spacing_and_oblique_orientation() {
    let base = shepp_logan(28);
    let VoxelData::U8(d) = base.data().clone() else {
        unreachable!()
    };
    let v = Arc::new(
        Volume::new([28, 28, 28], VoxelData::U8(d))
            .unwrap()
            .with_spacing([0.6, 1.3, 2.1])
            .unwrap()
            .with_origin([10.0, -4.0, 3.0])
            .unwrap()
            .with_direction([[0.8, 0.6, 0.0], [-0.6, 0.8, 0.1], [0.0, 0.0, 1.0]])
            .unwrap(),
    );
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    let mut rng = Rng(4242);
    for i in 0..10 {
        let cam = Camera::orbit(&v, &view(&mut rng, i), 40, 36).unwrap();
        check_all(&scene, &cam, &format!("anisotropic view {i}"));
        let mut r = Renderer::new();
        let o = RenderOptions {
            k: 4,
            prop1: Prop1Policy::Never,
            ..opts(EngineKind::Streaming)
        };
        let occ = r.occupancy(&scene, &o).unwrap();
        let a = volcast::engine::audit::audit(&scene, &cam, &o, &occ).unwrap();
        assert_eq!(
            (a.opaque_missed, a.occupied_missed),
            (0, 0),
            "view {i}: {a:?}"
        );
    }
}

#[test]
fn a_set_cancel_flag_stops_every_engine_and_clearing_it_renders_again() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let v = Arc::new(shepp_logan(32));
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    let cam = Camera::orbit(&v, &Orbit::default(), 48, 40).unwrap();
    let flag = Arc::new(AtomicBool::new(true));
    let mut r = Renderer::new();
    r.set_cancel(Some(flag.clone()));
    let mut all = fast_engines();
    all.push(opts(EngineKind::Reference));
    for o in &all {
        match r.render(&scene, &cam, o) {
            Err(volcast::VolcastError::Cancelled) => {}
            other => panic!("{o:?}: expected a cancelled render, got {other:?}"),
        }
    }
    // Cleared, the same renderer gives what a fresh one gives.
    flag.store(false, Ordering::Relaxed);
    for o in &all {
        let (got, _) = r.render(&scene, &cam, o).unwrap();
        let (want, _) = Renderer::new().render(&scene, &cam, o).unwrap();
        assert_eq!(diff(&got, &want), 0, "{o:?}");
    }
}

#[test]
fn a_cancel_during_a_render_stops_it_before_the_remaining_tiles() {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let v = Arc::new(shepp_logan(32));
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    // 16 × 16 reference tiles: 64 of them at 128².
    let cam = Camera::orbit(&v, &Orbit::default(), 128, 128).unwrap();
    let flag = Arc::new(AtomicBool::new(false));
    let calls = Arc::new(AtomicU64::new(0));
    let mut r = Renderer::new();
    r.set_cancel(Some(flag.clone()));
    let (f, c) = (flag.clone(), calls.clone());
    // The first finished tile asks to stop (as a viewer does when a newer view arrives).
    r.set_progress(Some(Arc::new(move |_, _| {
        c.fetch_add(1, Ordering::Relaxed);
        f.store(true, Ordering::Relaxed);
    })));
    let o = RenderOptions {
        threads: Some(1),
        ..opts(EngineKind::Reference)
    };
    assert!(matches!(
        r.render(&scene, &cam, &o),
        Err(volcast::VolcastError::Cancelled)
    ));
    // One thread: only the first of the 64 tiles was rendered (each reports when done);
    // the others were skipped.
    assert_eq!(calls.load(Ordering::Relaxed), 1);
}

#[test]
fn every_engine_reports_each_finished_tile_once() {
    use std::sync::Mutex;
    let v = Arc::new(shepp_logan(32));
    let scene = Scene::new(v.clone(), preset("shepp-logan").unwrap());
    // 16 × 16 tiles: 8 × 5 of them at 128 × 72 (the last row cut to 8 pixels).
    let cam = Camera::orbit(&v, &Orbit::default(), 128, 72).unwrap();
    let cases = [
        ("reference", opts(EngineKind::Reference)),
        ("conventional", opts(EngineKind::Conventional)),
        ("streaming fused", opts(EngineKind::Streaming)),
        (
            "streaming split",
            RenderOptions {
                pipeline: Pipeline::Split,
                ..opts(EngineKind::Streaming)
            },
        ),
    ];
    for (name, o) in cases {
        for threads in [1, 2] {
            let seen = Arc::new(Mutex::new(Vec::new()));
            let s = seen.clone();
            let mut r = Renderer::new();
            r.set_progress(Some(Arc::new(move |done, total| {
                s.lock().unwrap().push((done, total));
            })));
            let o = RenderOptions {
                threads: Some(threads),
                tile_size: 16,
                ..o.clone()
            };
            let (frame, _) = r.render(&scene, &cam, &o).unwrap();
            let mut got = seen.lock().unwrap().clone();
            assert!(
                got.iter().all(|&(_, t)| t == 40),
                "{name}, {threads} threads: totals {got:?}"
            );
            got.sort_unstable();
            let dones: Vec<u64> = got.iter().map(|&(d, _)| d).collect();
            assert_eq!(
                dones,
                (1..=40).collect::<Vec<_>>(),
                "{name}, {threads} threads"
            );
            // Reporting changes nothing in the picture.
            let (plain, _) = Renderer::new().render(&scene, &cam, &o).unwrap();
            assert_eq!(frame.pixels(), plain.pixels(), "{name}, {threads} threads");
        }
    }
}

/// The bins' boxes a renderer keeps between frames follow what they depend on: every
/// frame of one renderer — new cameras, merging and leaf boxes switched, the block mask
/// off and on, a new transfer function — is bit for bit the frame of a fresh renderer.
#[test]
fn kept_bin_boxes_follow_the_options_and_the_classification() {
    let v = Arc::new(shepp_logan(48));
    let mut kept = Renderer::new();
    let base = opts(EngineKind::Streaming);
    let steps = [
        (30.0, base.clone(), "shepp-logan"),
        (75.0, base.clone(), "shepp-logan"),
        (
            75.0,
            RenderOptions {
                merged_leaves: false,
                ..base.clone()
            },
            "shepp-logan",
        ),
        (
            140.0,
            RenderOptions {
                leaf_boxes: false,
                ..base.clone()
            },
            "shepp-logan",
        ),
        (
            140.0,
            RenderOptions {
                block_mask: false,
                ..base.clone()
            },
            "shepp-logan",
        ),
        (200.0, base.clone(), "shepp-logan"),
        (200.0, base.clone(), "ramp"),
        (
            260.0,
            RenderOptions {
                sub_blocks: false,
                ..base.clone()
            },
            "ramp",
        ),
    ];
    let mut boxes_kept = 0;
    for (az, o, tf) in steps {
        let tf = match tf {
            "ramp" => ramp_tf(),
            name => preset(name).unwrap(),
        };
        let scene = Scene::new(v.clone(), tf);
        let orbit = Orbit {
            azimuth_deg: az,
            elevation_deg: 20.0,
            ..Orbit::default()
        };
        let cam = Camera::orbit(&v, &orbit, 64, 48).unwrap();
        let (got, _) = kept.render(&scene, &cam, &o).unwrap();
        let (want, _) = Renderer::new().render(&scene, &cam, &o).unwrap();
        assert_eq!(got.pixels(), want.pixels(), "azimuth {az}, {o:?}");
        boxes_kept += (kept.bin_box_bytes() > 0) as usize;
    }
    assert_eq!(boxes_kept, 8, "every frame projected kept boxes");
}
