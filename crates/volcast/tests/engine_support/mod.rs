//! Shared helpers of the engine tests: datasets, seeded views, option combinations.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;

use volcast::camera::Orbit;
use volcast::options::{Approximation, Assignment, Emptiness, Pipeline, Prop1Policy, SimdChoice};
use volcast::phantom::{marschner_lobb, shepp_logan};
use volcast::presets::preset;
use volcast::transfer::{Domain, TransferFunction};
use volcast::{Camera, EngineKind, Frame, Lighting, Mode, RenderOptions, Scene, Volume, VoxelData};

/// splitmix64: a seeded, dependency-free generator for views.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub struct Dataset {
    pub name: String,
    pub volume: Arc<Volume>,
    pub tf: TransferFunction,
}

pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/paper")
}

/// The four paper datasets (those present) and the built-in phantoms.
pub fn datasets(paper: bool) -> Vec<Dataset> {
    let mut out = vec![
        Dataset {
            name: "shepp-logan-40".into(),
            volume: Arc::new(shepp_logan(40)),
            tf: preset("shepp-logan").unwrap(),
        },
        Dataset {
            name: "marschner-lobb-33".into(),
            volume: Arc::new(marschner_lobb(33)),
            tf: TransferFunction::new(
                "band",
                Domain::Relative,
                vec![
                    [0.0, 0.0, 0.0, 0.0, 0.0],
                    [0.45, 0.0, 0.0, 0.0, 0.0],
                    [0.5, 0.9, 0.6, 0.2, 0.6],
                    [0.55, 0.0, 0.0, 0.0, 0.0],
                    [1.0, 0.0, 0.0, 0.0, 0.0],
                ],
            )
            .unwrap(),
        },
    ];
    if !paper {
        return out;
    }
    let dir = data_dir();
    if !dir.is_dir() {
        eprintln!("SKIP paper datasets: {} is absent", dir.display());
        return out;
    }
    for (file, dims, tf) in [
        ("engine_256x256x128_uint8.raw", [256, 256, 128], "engine"),
        (
            "aneurism_256x256x256_uint8.raw",
            [256, 256, 256],
            "aneurism",
        ),
        ("foot-lossy_256x256x256_uint8.raw", [256, 256, 256], "foot"),
        ("fuel_64x64x64_uint8.raw", [64, 64, 64], "fuel"),
    ] {
        let path = dir.join(file);
        let Ok(bytes) = std::fs::read(&path) else {
            eprintln!("SKIP {}: cannot read it", path.display());
            continue;
        };
        let v = Volume::new(dims, VoxelData::U8(bytes.into())).expect("paper dataset size");
        out.push(Dataset {
            name: tf.into(),
            volume: Arc::new(v),
            tf: preset(tf).unwrap(),
        });
    }
    out
}

/// A seeded view: mostly ordinary orbits, one in five a close-up that breaks Prop. 1.
pub fn view(rng: &mut Rng, i: usize) -> Orbit {
    let close = i % 5 == 4;
    Orbit {
        azimuth_deg: rng.uniform(0.0, 360.0),
        elevation_deg: rng.uniform(-80.0, 80.0),
        zoom: if close {
            rng.uniform(4.0, 12.0)
        } else {
            rng.uniform(0.5, 2.5)
        },
        orthographic: i % 2 == 1,
        fov_y_deg: 30.0,
        pan: if close {
            [rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)]
        } else {
            [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)]
        },
    }
}

/// Option combinations covering every knob; test sweeps cycle through them.
pub fn combos() -> Vec<RenderOptions> {
    let base = RenderOptions {
        engine: EngineKind::Streaming,
        early_termination: None,
        threads: Some(2),
        ..RenderOptions::default()
    };
    let mut v = vec![
        base.clone(),
        RenderOptions {
            engine: EngineKind::Conventional,
            ..base.clone()
        },
        RenderOptions {
            pipeline: Pipeline::Split,
            ..base.clone()
        },
        RenderOptions {
            pipeline: Pipeline::Split,
            assignment: Assignment::Dynamic,
            producers: 2,
            threads: Some(3),
            ..base.clone()
        },
        RenderOptions {
            assignment: Assignment::Dynamic,
            k: 4,
            leaf_size: 4,
            tile_size: 8,
            ..base.clone()
        },
        RenderOptions {
            k: 8,
            prop1: Prop1Policy::Never,
            ..base.clone()
        },
        RenderOptions {
            k: 16,
            prop1: Prop1Policy::Never,
            refine: false,
            leaf_size: 16,
            tile_size: 32,
            threads: Some(1),
            ..base.clone()
        },
        RenderOptions {
            k: 1,
            bricked: false,
            simd: SimdChoice::Scalar,
            ..base.clone()
        },
        RenderOptions {
            k: 3,
            prop1: Prop1Policy::Never,
            hash_bits: 4,
            hash_seed: 7,
            tile_size: 13,
            pipeline: Pipeline::Split,
            ..base.clone()
        },
        RenderOptions {
            k: 8,
            prop1: Prop1Policy::Never,
            leaf_size: 2,
            hash_bits: 16,
            ..base.clone()
        },
        RenderOptions {
            k: 5,
            prop1: Prop1Policy::Never,
            leaf_size: 32,
            tile_size: 20,
            ..base.clone()
        },
    ];
    // The raw-value emptiness rule is exact when its threshold is at or below the
    // smallest value with non-zero opacity; combos() users set the threshold per TF.
    v.push(RenderOptions {
        emptiness: Emptiness::RawBelow(0),
        ..base.clone()
    });
    v.push(RenderOptions {
        approximation: Approximation::Frustum,
        k: 2,
        ..base.clone()
    });
    // The paper's rule applied to the frustum scheme: falls back on most 64² views.
    v.push(RenderOptions {
        prop1: Prop1Policy::Always,
        ..base
    });
    v
}

/// The smallest integer value with non-zero opacity under `tf` (a safe RawBelow threshold).
pub fn raw_threshold(tf: &TransferFunction, volume: &Volume) -> i64 {
    let lut = tf.bake(volume.value_range());
    let i = lut
        .entries
        .iter()
        .position(|e| e[3] > 0.0)
        .unwrap_or(lut.entries.len() - 1);
    // The entry before the first non-zero one still interpolates towards it.
    let pos = i.saturating_sub(1) as f64;
    let v = lut.lo + (lut.hi - lut.lo) * pos / (lut.entries.len() - 1) as f64;
    v.floor() as i64
}

/// Scenes for a dataset: unshaded DVR, shaded DVR, MIP (cycled by view).
pub fn scene(d: &Dataset, i: usize) -> Scene {
    let mut s = Scene::new(d.volume.clone(), d.tf.clone());
    match i % 4 {
        1 => s.lighting = Some(Lighting::default()),
        2 => s.mode = Mode::Mip,
        3 => s.step_voxels = 0.7,
        _ => {}
    }
    s
}

pub fn camera(d: &Dataset, o: &Orbit, w: u32, h: u32) -> Camera {
    Camera::orbit(&d.volume, o, w, h).unwrap()
}

/// Max 8-bit channel difference over black and white backgrounds.
pub fn diff(a: &Frame, b: &Frame) -> u8 {
    a.max_channel_difference_8bit(b, [0.0; 3])
        .max(a.max_channel_difference_8bit(b, [1.0; 3]))
}
