//! Helpers shared by the kernel tests: volumes in every voxel type, scenes, and a full
//! frame rendered through `KernelContext::render_ray` (one range per ray, every sample).
#![allow(dead_code)]

use std::sync::Arc;

use volcast::camera::{Camera, Orbit};
use volcast::kernel::{KernelContext, LeafFilter, RayResult, SimdLevel, VolumeLayout};
use volcast::options::{RenderOptions, SimdChoice};
use volcast::ray::{pixel_model_ray, sample_span};
use volcast::transfer::Domain;
use volcast::{Frame, Scene, TransferFunction, Volume, VoxelData, VoxelType};

pub const BG: [f32; 3] = [0.1, 0.2, 0.3];

/// Every voxel type the kernel reads natively.
pub const VOXEL_TYPES: [VoxelType; 4] = [
    VoxelType::U8,
    VoxelType::U16,
    VoxelType::I16,
    VoxelType::F32,
];

/// A semi-transparent transfer function over the volume's value range.
pub fn relative_tf() -> TransferFunction {
    TransferFunction::new(
        "test",
        Domain::Relative,
        vec![
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.12, 0.0, 0.0, 0.0, 0.0],
            [0.2, 0.3, 0.5, 0.9, 0.06],
            [0.3, 0.9, 0.6, 0.2, 0.35],
            [0.45, 1.0, 0.4, 0.2, 0.0],
            [0.8, 0.9, 0.9, 0.9, 0.08],
            [1.0, 1.0, 1.0, 1.0, 0.7],
        ],
    )
    .unwrap()
}

/// `v` converted to another voxel type by an affine map that keeps the shape of the data.
pub fn convert(v: &Volume, to: VoxelType) -> Volume {
    let n = v.voxel_count();
    let (lo, hi) = v.value_range();
    let unit = |i: usize| (v.data().get(i) - lo) / (hi - lo).max(1e-12);
    let data = match to {
        VoxelType::U8 => VoxelData::U8((0..n).map(|i| (unit(i) * 255.0).round() as u8).collect()),
        VoxelType::U16 => {
            VoxelData::U16((0..n).map(|i| (unit(i) * 60000.0).round() as u16).collect())
        }
        VoxelType::I16 => VoxelData::I16(
            (0..n)
                .map(|i| (unit(i) * 4000.0 - 1024.0).round() as i16)
                .collect(),
        ),
        VoxelType::F32 => VoxelData::F32((0..n).map(|i| (unit(i) * 2.0 - 0.5) as f32).collect()),
    };
    Volume::new(v.dims(), data)
        .unwrap()
        .with_spacing(v.spacing())
        .unwrap()
}

/// A scene of `volume` with [`relative_tf`] in `mode`, shaded or not.
pub fn scene(volume: Volume, mode: volcast::Mode, shaded: bool) -> Scene {
    let mut s = Scene::new(Arc::new(volume), relative_tf());
    s.mode = mode;
    s.lighting = shaded.then(volcast::Lighting::default);
    s
}

pub fn orbit(az: f64, el: f64, ortho: bool) -> Orbit {
    Orbit {
        azimuth_deg: az,
        elevation_deg: el,
        zoom: 1.1,
        orthographic: ortho,
        ..Orbit::default()
    }
}

pub fn options(level: SimdLevel, early: Option<f64>) -> RenderOptions {
    RenderOptions {
        simd: match level {
            SimdLevel::Scalar => SimdChoice::Scalar,
            SimdLevel::Avx2 => SimdChoice::Avx2,
            SimdLevel::Avx512 => SimdChoice::Avx512,
        },
        early_termination: early,
        ..RenderOptions::default()
    }
}

/// Renders every pixel through the kernel over all its samples.
pub fn kernel_frame(
    ctx: &KernelContext,
    scene: &Scene,
    camera: &Camera,
) -> (Frame, Vec<RayResult>) {
    kernel_frame_with(ctx, scene, camera, |_, _| None)
}

pub fn kernel_frame_with<'f>(
    ctx: &KernelContext,
    scene: &Scene,
    camera: &Camera,
    filter: impl Fn(u32, u32) -> Option<LeafFilter<'f>>,
) -> (Frame, Vec<RayResult>) {
    let mut frame = Frame::new(camera.width(), camera.height());
    let mut results = Vec::new();
    for y in 0..camera.height() {
        for x in 0..camera.width() {
            let ray = pixel_model_ray(&scene.volume, camera, x, y);
            let Some(span) = sample_span(&scene.volume, &ray, scene.step()) else {
                results.push(RayResult::default());
                continue;
            };
            let f = filter(x, y);
            let all = 0..span.count as u32;
            let r = ctx.render_ray(&ray, &span, std::slice::from_ref(&all), f.as_ref());
            frame.set(x, y, r.rgba);
            results.push(r);
        }
    }
    (frame, results)
}

/// The layouts the tests cover: linear and bricked at several sizes.
pub fn layouts(volume: &Arc<Volume>) -> Vec<VolumeLayout> {
    let mut v = vec![VolumeLayout::linear(volume.clone())];
    for b in [4, 7, 16] {
        v.push(VolumeLayout::bricked(volume.clone(), b).unwrap());
    }
    v
}
