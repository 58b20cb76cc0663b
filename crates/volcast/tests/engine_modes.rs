//! MinIP, average, isosurface, crop boxes and clipping planes through the fast engines:
//! every engine and option set must give the reference image (≤ 1/255 per channel) with
//! early termination off, on the phantoms and, when present, two paper datasets.

use std::sync::Arc;

use volcast::camera::{Camera, Orbit};
use volcast::options::{Approximation, Pipeline, SimdChoice};
use volcast::scene::{Clip, ClipPlane};
use volcast::{EngineKind, Mode, RenderOptions, Renderer, Scene, Volume};

fn paper(name: &str) -> Option<Volume> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper");
    let path = dir.join(name);
    let bytes = std::fs::read(&path).ok()?;
    let dims: Vec<usize> = name
        .split('_')
        .nth(1)?
        .split('x')
        .map(|d| d.parse().unwrap())
        .collect();
    Some(
        Volume::new(
            [dims[0], dims[1], dims[2]],
            volcast::VoxelData::U8(bytes.into()),
        )
        .unwrap(),
    )
}

fn option_sets() -> Vec<RenderOptions> {
    let base = RenderOptions {
        early_termination: None,
        ..RenderOptions::default()
    };
    vec![
        RenderOptions {
            engine: EngineKind::Conventional,
            ..base.clone()
        },
        RenderOptions {
            engine: EngineKind::Streaming,
            ..base.clone()
        },
        RenderOptions {
            engine: EngineKind::Streaming,
            k: 1,
            refine: false,
            pipeline: Pipeline::Split,
            ..base.clone()
        },
        // Every code path of the kernel (a level the CPU lacks falls back to the best
        // it has, so these runs still pass there).
        RenderOptions {
            engine: EngineKind::Streaming,
            simd: SimdChoice::Avx2,
            ..base.clone()
        },
        RenderOptions {
            engine: EngineKind::Streaming,
            simd: SimdChoice::Scalar,
            ..base.clone()
        },
        RenderOptions {
            engine: EngineKind::Streaming,
            approximation: Approximation::Frustum,
            bricked: true,
            brick_size: 16,
            leaf_size: 4,
            ..base.clone()
        },
    ]
}

/// Renders `scene` from a few seeded views with every option set and checks each
/// against the reference.
/// As [`check`]; with `nontrivial`, the reference images must also show something (a
/// test of an empty picture would prove nothing).
fn check_with(name: &str, scene: &Scene, views: usize, nontrivial: bool) {
    let mut shown = 0usize;
    let reference = RenderOptions {
        engine: EngineKind::Reference,
        early_termination: None,
        ..RenderOptions::default()
    };
    let mut renderer = Renderer::new();
    let mut seed = 0x1234_5678_u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for v in 0..views {
        let orbit = Orbit {
            azimuth_deg: 360.0 * rnd(),
            elevation_deg: 160.0 * rnd() - 80.0,
            zoom: 0.8 + 1.6 * rnd(),
            orthographic: v % 2 == 1,
            ..Orbit::default()
        };
        let cam = Camera::orbit(&scene.volume, &orbit, 40, 36).unwrap();
        let (want, _) = renderer.render(scene, &cam, &reference).unwrap();
        shown += want.pixels().iter().filter(|p| p[3] > 0.02).count();
        for (o, options) in option_sets().iter().enumerate() {
            let (got, _) = renderer.render(scene, &cam, options).unwrap();
            for bg in [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]] {
                let d = got.max_channel_difference_8bit(&want, bg);
                assert!(
                    d <= 1,
                    "{name} {:?} view {v} options {o}: {d}/255",
                    scene.mode
                );
            }
        }
    }
    if nontrivial {
        let mode = scene.mode;
        assert!(
            shown > 40 * views,
            "{name} {mode:?}: the reference image is nearly empty"
        );
    }
}

/// The transfer function a user would pick for a mode: the data's own preset for
/// surfaces and compositing, a grey ramp for the projections.
fn tf_for(mode: Mode, preset: &str) -> volcast::TransferFunction {
    let name = match mode {
        Mode::Mip | Mode::MinIp | Mode::Average => "grayscale",
        _ => preset,
    };
    volcast::presets::preset(name).unwrap()
}

fn modes_for(iso: f64) -> [Mode; 4] {
    [
        Mode::MinIp,
        Mode::Average,
        Mode::Isosurface { value: iso },
        Mode::Mip,
    ]
}

#[test]
fn projection_modes_and_isosurfaces_match_the_reference() {
    let phantom = Arc::new(volcast::phantom::shepp_logan(32));
    let ml = Arc::new(volcast::phantom::marschner_lobb(24));
    for (name, volume, preset, iso) in [
        ("shepp-logan", phantom, "shepp-logan", 60.0),
        ("marschner-lobb", ml, "grayscale", 0.5),
    ] {
        for mode in modes_for(iso) {
            let mut scene = Scene::new(volume.clone(), tf_for(mode, preset));
            scene.mode = mode;
            scene.step_voxels = 0.7;
            // The phantom's minimum along any ray is the air around it: MinIP shows
            // nothing there, by definition.
            check_with(
                name,
                &scene,
                4,
                !(name == "shepp-logan" && mode == Mode::MinIp),
            );
        }
    }
    for (file, preset, iso) in [
        ("fuel_64x64x64_uint8.raw", "fuel", 40.0),
        ("engine_256x256x128_uint8.raw", "engine", 170.0),
    ] {
        let Some(v) = paper(file) else {
            eprintln!("skipping {file}: ../shared/data is absent");
            continue;
        };
        let v = Arc::new(v);
        for mode in modes_for(iso) {
            let mut scene = Scene::new(v.clone(), tf_for(mode, preset));
            scene.mode = mode;
            check_with(file, &scene, 2, mode != Mode::MinIp);
        }
    }
}

#[test]
fn crop_and_clip_match_the_reference_in_every_mode() {
    let v = Arc::new(volcast::phantom::shepp_logan(32));
    let centre = v.world_center().to_array();
    let clips = [
        Clip {
            crop: Some([[4.0, 27.0], [0.0, 15.5], [6.0, 31.0]]),
            plane: None,
        },
        Clip {
            crop: None,
            plane: Some(ClipPlane {
                point: centre,
                normal: [0.3, -1.0, 0.2],
            }),
        },
        Clip {
            crop: Some([[0.0, 20.0], [0.0, 31.0], [0.0, 31.0]]),
            plane: Some(ClipPlane {
                point: centre,
                normal: [0.0, 0.0, 1.0],
            }),
        },
    ];
    for clip in clips {
        for mode in [
            Mode::Dvr,
            Mode::Mip,
            Mode::MinIp,
            Mode::Isosurface { value: 60.0 },
        ] {
            let mut scene = Scene::new(v.clone(), tf_for(mode, "shepp-logan"));
            scene.mode = mode;
            scene.clip = clip;
            scene.lighting = (mode == Mode::Dvr).then(volcast::Lighting::default);
            check_with("shepp-logan clipped", &scene, 3, mode != Mode::MinIp);
        }
    }
}

#[test]
fn nan_voxels_are_missing_data_in_every_mode_as_in_the_reference() {
    // A smooth positive field with a slab of NaN voxels through it. The projections take
    // NaN as missing data (left out of the maximum, the minimum and the mean; a ray with
    // nothing else shows nothing), on every code path as in the reference.
    let n = 24;
    let mut values = Vec::with_capacity(n * n * n);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r = ((x as f32 - 11.5).powi(2) + (y as f32 - 11.5).powi(2)).sqrt();
                let v = 10.0 + r + 0.5 * z as f32;
                values.push(if (9..12).contains(&x) && y > 6 {
                    f32::NAN
                } else {
                    v
                });
            }
        }
    }
    let v = Arc::new(Volume::new([n, n, n], volcast::VoxelData::F32(values.into())).unwrap());
    for mode in [Mode::Mip, Mode::MinIp, Mode::Average] {
        let mut scene = Scene::new(v.clone(), tf_for(mode, "grayscale"));
        scene.mode = mode;
        check_with("nan slab", &scene, 3, true);
    }
    // Compositing leaves them out too, even where the lowest value is visible (a NaN
    // classified as the table's first entry would show), shaded or not.
    let tf = volcast::TransferFunction::new(
        "floor",
        volcast::transfer::Domain::Relative,
        vec![[0.0, 1.0, 0.2, 0.2, 0.3], [1.0, 0.2, 0.2, 1.0, 0.6]],
    )
    .unwrap();
    for shading in [false, true] {
        let mut scene = Scene::new(v.clone(), tf.clone());
        scene.lighting = shading.then(volcast::Lighting::default);
        check_with("nan slab dvr", &scene, 3, true);
    }
}

/// The SIMD paths find an isosurface's first crossing in single precision with a margin
/// and let the double-precision value of the proposed sample decide, so their frames are
/// the scalar (double-precision) path's to the bit — on every voxel type, smooth fields
/// (where many samples lie within the margin of the value) as well as sharp ones.
#[test]
fn isosurfaces_on_the_simd_paths_equal_the_double_precision_path_exactly() {
    use volcast::VoxelData;
    let ml = volcast::phantom::marschner_lobb(40);
    let sl = volcast::phantom::shepp_logan(40);
    let values =
        |v: &Volume| -> Vec<f64> { (0..v.voxel_count()).map(|i| v.data().get(i)).collect() };
    let (mlv, slv) = (values(&ml), values(&sl));
    let dims = ml.dims();
    let vol = |data: VoxelData| Arc::new(Volume::new(dims, data).unwrap());
    let cases: Vec<(&str, Arc<Volume>, f64)> = vec![
        ("marschner-lobb f32", Arc::new(ml.clone()), 0.5),
        (
            "marschner-lobb u16",
            vol(VoxelData::U16(
                mlv.iter().map(|&x| (x * 60000.0) as u16).collect(),
            )),
            30000.0,
        ),
        (
            "marschner-lobb i16",
            vol(VoxelData::I16(
                mlv.iter()
                    .map(|&x| (x * 60000.0 - 30000.0) as i16)
                    .collect(),
            )),
            -1000.0,
        ),
        ("shepp-logan u8", Arc::new(sl.clone()), 60.0),
        // A plateau just below the value, within the single-precision margin: its
        // samples are proposed and all turned down in double precision; the surface
        // is the step to 200 beyond it.
        (
            "plateau u8",
            vol(VoxelData::U8(
                (0..dims[0] * dims[1] * dims[2])
                    .map(|i| if i % dims[0] < 28 { 100 } else { 200 })
                    .collect(),
            )),
            100.005,
        ),
        (
            "shepp-logan f32",
            vol(VoxelData::F32(
                slv.iter().map(|&x| x as f32 * 0.01).collect(),
            )),
            0.6,
        ),
    ];
    let mut renderer = Renderer::new();
    for (name, volume, iso) in cases {
        let mut scene = Scene::new(
            volume.clone(),
            volcast::presets::preset("grayscale").unwrap(),
        );
        scene.mode = Mode::Isosurface { value: iso };
        scene.step_voxels = 0.37;
        let mut hits = 0;
        for (v, (az, el)) in [(20.0, 10.0), (135.0, -40.0), (250.0, 65.0)]
            .into_iter()
            .enumerate()
        {
            let orbit = Orbit {
                azimuth_deg: az,
                elevation_deg: el,
                orthographic: v == 1,
                ..Orbit::default()
            };
            let cam = Camera::orbit(&volume, &orbit, 48, 40).unwrap();
            let at = |simd| RenderOptions {
                engine: EngineKind::Streaming,
                simd,
                ..RenderOptions::default()
            };
            let (want, _) = renderer
                .render(&scene, &cam, &at(SimdChoice::Scalar))
                .unwrap();
            hits += want.pixels().iter().filter(|p| p[3] > 0.0).count();
            for simd in [SimdChoice::Avx512, SimdChoice::Avx2] {
                let (got, _) = renderer.render(&scene, &cam, &at(simd)).unwrap();
                assert!(
                    got.pixels() == want.pixels(),
                    "{name} view {v} {simd:?}: differs from the double-precision path"
                );
            }
        }
        assert!(hits > 500, "{name}: only {hits} pixels reach the surface");
    }
}
