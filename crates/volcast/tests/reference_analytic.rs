//! The reference engine against closed-form images: homogeneous spheres and boxes under a
//! constant transfer function have pixel opacity `1 − exp(−σ·chord)` (continuous) and
//! `1 − (1 − α)^(N·Δt)` for N samples of step Δt (discrete). Chords are computed here by
//! plain geometry, independently of the engine's ray setup.

use std::sync::Arc;

use volcast::camera::{Camera, Orbit};
use volcast::math::Vec3;
use volcast::transfer::Domain;
use volcast::{EngineKind, RenderOptions, Renderer, Scene, TransferFunction, Volume, VoxelData};

fn reference() -> RenderOptions {
    RenderOptions {
        engine: EngineKind::Reference,
        early_termination: None,
        ..RenderOptions::default()
    }
}

/// White with opacity `alpha` per unit step wherever the value exceeds `threshold`.
fn step_tf(threshold: f64, alpha: f64, hi: f64) -> TransferFunction {
    TransferFunction::new(
        "step",
        Domain::Absolute,
        vec![
            [threshold, 0.0, 0.0, 0.0, 0.0],
            [threshold + 1e-9 * hi.max(1.0), 1.0, 1.0, 1.0, alpha],
            [hi, 1.0, 1.0, 1.0, alpha],
        ],
    )
    .unwrap()
}

/// A ball of world radius `r` centred in an `n³` grid with `spacing`, stored as the
/// signed distance `r − |x − c|` (world units), whose trilinear reconstruction has its
/// zero level set within a tiny fraction of a voxel of the true sphere.
fn ball(n: usize, spacing: [f64; 3], r: f64) -> (Volume, Vec3) {
    let c = Vec3::new(
        (n - 1) as f64 * 0.5 * spacing[0],
        (n - 1) as f64 * 0.5 * spacing[1],
        (n - 1) as f64 * 0.5 * spacing[2],
    );
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = Vec3::new(
                    i as f64 * spacing[0],
                    j as f64 * spacing[1],
                    k as f64 * spacing[2],
                );
                data.push((r - (p - c).length()) as f32);
            }
        }
    }
    let v = Volume::new([n, n, n], VoxelData::F32(data.into()))
        .unwrap()
        .with_spacing(spacing)
        .unwrap();
    (v, c)
}

/// Chord length of a ray through a sphere (0 when it misses).
fn sphere_chord(origin: Vec3, dir: Vec3, center: Vec3, r: f64) -> f64 {
    let oc = center - origin;
    let along = oc.dot(dir);
    let d2 = oc.dot(oc) - along * along;
    if d2 >= r * r {
        0.0
    } else {
        2.0 * (r * r - d2).sqrt()
    }
}

#[test]
fn homogeneous_sphere_matches_beer_lambert_across_views() {
    let alpha = 0.03; // per unit step
    let step: f64 = 0.1; // voxels: fine enough for the continuous limit within tolerance
    for (spacing, views) in [
        (
            [1.0f64, 1.0, 1.0],
            [(0.0, 0.0, false), (37.0, 21.0, true), (200.0, -60.0, false)],
        ),
        (
            [0.8, 1.2, 1.5],
            [
                (15.0, 10.0, true),
                (110.0, 45.0, false),
                (300.0, -20.0, true),
            ],
        ),
    ] {
        let n = 40;
        let r = 14.0 * spacing[0].min(spacing[1]).min(spacing[2]) * 1.2;
        let (volume, center_model) = ball(n, spacing, r);
        let volume = Arc::new(volume);
        let mut scene = Scene::new(volume.clone(), step_tf(0.0, alpha, 100.0));
        scene.step_voxels = step;
        let unit = volume.unit_step();
        let sigma = -(1.0f64 - alpha).ln() / unit;
        let mut renderer = Renderer::new();
        for (az, el, ortho) in views {
            let orbit = Orbit {
                azimuth_deg: az,
                elevation_deg: el,
                orthographic: ortho,
                zoom: 1.6,
                ..Orbit::default()
            };
            let cam = Camera::orbit(&volume, &orbit, 48, 40).unwrap();
            let (frame, _) = renderer.render(&scene, &cam, &reference()).unwrap();
            let center = volume.model_to_world(center_model);
            let mut checked = 0;
            for py in 0..cam.height() {
                for px in 0..cam.width() {
                    let ray = cam.pixel_ray(px, py);
                    let chord = sphere_chord(ray.origin, ray.dir, center, r);
                    // Stay clear of the silhouette, where the chord changes fastest.
                    let off = {
                        let oc = center - ray.origin;
                        (oc - ray.dir * oc.dot(ray.dir)).length()
                    };
                    let got = frame.get(px, py)[3] as f64;
                    if off < 0.85 * r {
                        let want = 1.0 - (-sigma * chord).exp();
                        assert!(
                            (got - want).abs() < 6e-3,
                            "spacing {spacing:?} view ({az},{el},{ortho}) pixel ({px},{py}): {got} vs {want}"
                        );
                        checked += 1;
                    } else if off > 1.05 * r {
                        assert!(
                            got < 1e-6,
                            "pixel ({px},{py}) outside the ball has opacity {got}"
                        );
                    }
                }
            }
            assert!(checked > 100, "too few pixels inside the ball: {checked}");
        }
    }
}

#[test]
fn constant_box_gives_the_discrete_product_exactly() {
    // A constant volume: every sample inside the box has the same opacity, so a ray with
    // N samples has opacity 1 − (1 − α')^N, α' = 1 − (1 − α)^Δt. Looking straight down an
    // axis orthographically, the chord is the box's extent n·s and N = ⌈n·s / Δt⌉.
    let (nx, ny, nz) = (10, 12, 7);
    let spacing = [1.0, 1.0, 2.0];
    let volume = Arc::new(
        Volume::new([nx, ny, nz], VoxelData::U8(vec![200; nx * ny * nz].into()))
            .unwrap()
            .with_spacing(spacing)
            .unwrap(),
    );
    let alpha = 0.05;
    for step in [1.0, 0.5, 0.3] {
        let mut scene = Scene::new(volume.clone(), step_tf(100.0, alpha, 255.0));
        scene.step_voxels = step;
        // Azimuth 0 looks along +y: chord ny·sy. Elevation 90 looks down −z: chord nz·sz.
        for (el, extent) in [
            (0.0, ny as f64 * spacing[1]),
            (90.0, nz as f64 * spacing[2]),
        ] {
            let orbit = Orbit {
                elevation_deg: el,
                orthographic: true,
                zoom: 2.5,
                ..Orbit::default()
            };
            let cam = Camera::orbit(&volume, &orbit, 9, 9).unwrap();
            let (frame, _) = Renderer::new().render(&scene, &cam, &reference()).unwrap();
            let n_samples = (extent / step).ceil();
            let a1 = 1.0 - (1.0f64 - alpha).powf(step);
            let want = 1.0 - (1.0 - a1).powf(n_samples);
            let got = frame.get(4, 4)[3] as f64;
            assert!(
                (got - want).abs() < 1e-5,
                "step {step} el {el}: {got} vs {want}"
            );
            // And in the limit of small steps, Beer–Lambert over the same chord.
            let continuous = 1.0 - (1.0 - alpha).powf(extent);
            assert!((got - continuous).abs() < 0.02 * step + 1e-5);
        }
    }
}

#[test]
fn mip_finds_the_maximum_along_the_ray() {
    // One bright voxel in a dark volume: the ray through it (orthographic, along y) sees
    // exactly its value; a ray far away sees the background.
    let n = 9;
    let mut data = vec![10u8; n * n * n];
    data[4 + n * (4 + n * 4)] = 250;
    let volume = Arc::new(Volume::new([n, n, n], VoxelData::U8(data.into())).unwrap());
    let tf = TransferFunction::new(
        "ramp",
        Domain::Absolute,
        vec![[0.0, 0.0, 0.0, 0.0, 0.0], [255.0, 1.0, 1.0, 1.0, 1.0]],
    )
    .unwrap();
    let mut scene = Scene::new(volume.clone(), tf);
    scene.mode = volcast::Mode::Mip;
    scene.step_voxels = 0.25;
    let orbit = Orbit {
        orthographic: true,
        ..Orbit::default()
    };
    // The view height is the bounding sphere's diameter; choose the size so that pixel
    // (c, c) looks straight through the bright voxel's centre.
    let cam = Camera::orbit(&volume, &orbit, 15, 15).unwrap();
    let (frame, _) = Renderer::new().render(&scene, &cam, &reference()).unwrap();
    let centre = frame.get(7, 7)[3] as f64;
    assert!((centre - 250.0 / 255.0).abs() < 2e-3, "{centre}");
    let corner = frame.get(3, 3)[3] as f64;
    assert!((corner - 10.0 / 255.0).abs() < 2e-3, "{corner}");
}
