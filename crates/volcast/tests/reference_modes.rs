//! The reference engine's other modes and its clipping, against hand-computed images:
//! MinIP, average and MIP on fields whose extremes and means are known, an isosurface of
//! a ball lit as its geometry says, and crop boxes and clipping planes that cut known
//! parts away.

use std::sync::Arc;

use volcast::camera::Camera;
use volcast::scene::{Clip, ClipPlane};
use volcast::transfer::Domain;
use volcast::{EngineKind, Lighting, Mode, RenderOptions, Renderer, Scene, TransferFunction};
use volcast::{Volume, VoxelData};

fn reference() -> RenderOptions {
    RenderOptions {
        engine: EngineKind::Reference,
        early_termination: None,
        ..RenderOptions::default()
    }
}

fn ramp() -> TransferFunction {
    TransferFunction::new(
        "ramp",
        Domain::Absolute,
        vec![[0.0, 0.0, 0.0, 0.0, 0.0], [255.0, 1.0, 1.0, 1.0, 1.0]],
    )
    .unwrap()
}

fn u8_volume(dims: [usize; 3], f: impl Fn(usize, usize, usize) -> u8) -> Arc<Volume> {
    let mut d = Vec::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                d.push(f(i, j, k));
            }
        }
    }
    Arc::new(Volume::new(dims, VoxelData::U8(d.into())).unwrap())
}

/// An orthographic camera along +y whose pixel (i, k) looks down voxel column (i, ·, k)
/// of an `n × n × n` volume: the view spans the box exactly.
fn column_camera(v: &Volume, n: u32) -> Camera {
    let c = v.world_center();
    Camera::look_at(
        c - volcast::math::Vec3::new(0.0, 3.0 * n as f64, 0.0),
        c,
        volcast::math::Vec3::new(0.0, 0.0, 1.0),
        volcast::Projection::Orthographic {
            view_height: n as f64,
        },
        n,
        n,
    )
    .unwrap()
}

fn render(scene: &Scene, cam: &Camera) -> volcast::Frame {
    Renderer::new().render(scene, cam, &reference()).unwrap().0
}

/// Opacity of pixel (i, k) of a column camera (row 0 is the top, i.e. the largest k).
fn alpha(f: &volcast::Frame, n: u32, i: u32, k: u32) -> f64 {
    f.get(i, n - 1 - k)[3] as f64
}

#[test]
fn minip_mip_and_average_of_known_columns() {
    let n = 8;
    // Column (i, ·, k): values 40 + 20 i everywhere, except one voxel of 250 and one of
    // 10 in column (2, ·, 3).
    let v = u8_volume([n, n, n], |i, j, k| {
        if (i, k) == (2, 3) && j == 5 {
            250
        } else if (i, k) == (2, 3) && j == 1 {
            10
        } else {
            (40 + 20 * i) as u8
        }
    });
    let cam = column_camera(&v, n as u32);
    let mut scene = Scene::new(v.clone(), ramp());
    scene.step_voxels = 0.25;
    for (mode, special) in [(Mode::Mip, 250.0), (Mode::MinIp, 10.0)] {
        scene.mode = mode;
        let f = render(&scene, &cam);
        for i in 0..n as u32 {
            let want = if i == 2 {
                None
            } else {
                Some((40 + 20 * i) as f64 / 255.0)
            };
            if let Some(w) = want {
                assert!(
                    (alpha(&f, n as u32, i, 5) - w).abs() < 2e-3,
                    "{mode:?} column {i}"
                );
            }
        }
        assert!(
            (alpha(&f, n as u32, 2, 3) - special / 255.0).abs() < 2e-3,
            "{mode:?}"
        );
    }
    // The average of a column with a constant value is that value; a column with one
    // bright voxel is brighter than its neighbours' value but far below the bright one.
    scene.mode = Mode::Average;
    let f = render(&scene, &cam);
    assert!((alpha(&f, n as u32, 5, 5) - 140.0 / 255.0).abs() < 2e-3);
    let special = alpha(&f, n as u32, 2, 3) * 255.0;
    assert!(
        special > 70.0 && special < 120.0,
        "average with one bright voxel: {special}"
    );
}

#[test]
fn average_of_two_halves_is_their_mean() {
    // Along y the column is 0 in the front half and 200 in the back half; the samples
    // are spread evenly, so the average is 100 up to the one interpolated sample pair
    // at the seam and the sample grid's offset.
    let n = 16;
    let v = u8_volume([n, n, n], |_, j, _| if j < n / 2 { 0 } else { 200 });
    let cam = column_camera(&v, n as u32);
    let mut scene = Scene::new(v, ramp());
    scene.mode = Mode::Average;
    scene.step_voxels = 0.1;
    let f = render(&scene, &cam);
    let got = alpha(&f, n as u32, 7, 7) * 255.0;
    assert!((got - 100.0).abs() < 2.0, "{got}");
}

#[test]
fn isosurface_of_a_ball_is_lit_as_its_normals_say() {
    // A signed-distance ball; its zero isosurface is a sphere of radius r. Looking along
    // +y orthographically, the pixel at offset d from the centre hits where the normal
    // makes cos θ = sqrt(r² − d²)/r with the view, so the head light gives
    // c·(ka + kd·cos θ) + ks·cos^s θ.
    let n = 40usize;
    let r = 14.0;
    let c = (n - 1) as f64 / 2.0;
    let mut d = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (x, y, z) = (i as f64 - c, j as f64 - c, k as f64 - c);
                d.push((r - (x * x + y * y + z * z).sqrt()) as f32);
            }
        }
    }
    let v = Arc::new(Volume::new([n, n, n], VoxelData::F32(d.into())).unwrap());
    let tf = TransferFunction::new(
        "orange",
        Domain::Absolute,
        vec![[-100.0, 1.0, 0.5, 0.25, 1.0], [100.0, 1.0, 0.5, 0.25, 1.0]],
    )
    .unwrap();
    let mut scene = Scene::new(v.clone(), tf);
    scene.mode = Mode::Isosurface { value: 0.0 };
    scene.step_voxels = 0.5;
    let cam = column_camera(&v, n as u32);
    let f = render(&scene, &cam);
    let l = Lighting::default();
    let mut checked = 0;
    for py in 0..n as u32 {
        for px in 0..n as u32 {
            // Pixel centres sit on voxel columns, i.e. at x = px − c, z = c − py.
            let (dx, dz) = (px as f64 - c, c - py as f64);
            let d2 = dx * dx + dz * dz;
            let p = f.get(px, py);
            if d2 < (0.9 * r) * (0.9 * r) {
                let cos = (r * r - d2).sqrt() / r;
                let k = l.ambient + l.diffuse * cos;
                let s = l.specular * cos.powf(l.shininess);
                let want = [1.0 * k + s, 0.5 * k + s, 0.25 * k + s];
                for ch in 0..3 {
                    assert!(
                        (p[ch] as f64 - want[ch]).abs() < 0.02,
                        "pixel ({px},{py}) channel {ch}: {} vs {}",
                        p[ch],
                        want[ch]
                    );
                }
                assert_eq!(p[3], 1.0);
                checked += 1;
            } else if d2 > (1.05 * r) * (1.05 * r) {
                assert_eq!(p[3], 0.0, "pixel ({px},{py}) misses the ball");
            }
        }
    }
    assert!(checked > 400);
}

#[test]
fn crop_box_and_clip_plane_cut_away_what_they_say() {
    let n = 12;
    // A bright voxel at (3, 8, 3); everything else dim.
    let v = u8_volume(
        [n, n, n],
        |i, j, k| if (i, j, k) == (3, 8, 3) { 250 } else { 20 },
    );
    let cam = column_camera(&v, n as u32);
    let mut scene = Scene::new(v.clone(), ramp());
    scene.mode = Mode::Mip;
    scene.step_voxels = 0.25;
    let seen = |scene: &Scene| alpha(&render(scene, &cam), n as u32, 3, 3) * 255.0;
    assert!((seen(&scene) - 250.0).abs() < 1.0);
    // Crop y to 0..=5: the bright voxel (y = 8) is cut away, apart from interpolation
    // reaching half a voxel beyond the crop.
    scene.clip = Clip {
        crop: Some([[0.0, 11.0], [0.0, 5.0], [0.0, 11.0]]),
        plane: None,
    };
    assert!((seen(&scene) - 20.0).abs() < 1.0, "{}", seen(&scene));
    // A plane through y = 6.5 whose normal points to +y cuts the back away too …
    let world = |p: [f64; 3]| v.model_to_world(volcast::math::Vec3::from(p)).to_array();
    scene.clip = Clip {
        crop: None,
        plane: Some(ClipPlane {
            point: world([0.0, 6.5, 0.0]),
            normal: [0.0, 1.0, 0.0],
        }),
    };
    assert!((seen(&scene) - 20.0).abs() < 1.0);
    // … and pointing to −y it keeps the back, with the bright voxel.
    scene.clip.plane.as_mut().unwrap().normal = [0.0, -1.0, 0.0];
    assert!((seen(&scene) - 250.0).abs() < 1.0);
    // Cropping everything away leaves an empty image.
    scene.clip = Clip {
        crop: Some([[20.0, 30.0], [0.0, 11.0], [0.0, 11.0]]),
        plane: None,
    };
    assert_eq!(render(&scene, &cam).get(3, 3)[3], 0.0);
}

#[test]
fn clip_plane_halves_a_constant_box() {
    // Beer–Lambert again: cutting a constant box in half along the view halves the
    // optical depth.
    let n = 16;
    let v = u8_volume([n, n, n], |_, _, _| 200);
    let cam = column_camera(&v, n as u32);
    let tf = TransferFunction::new(
        "c",
        Domain::Absolute,
        vec![[0.0, 1.0, 1.0, 1.0, 0.04], [255.0, 1.0, 1.0, 1.0, 0.04]],
    )
    .unwrap();
    let mut scene = Scene::new(v.clone(), tf);
    scene.step_voxels = 0.1;
    let full = alpha(&render(&scene, &cam), n as u32, 7, 7);
    let centre = v.world_center().to_array();
    scene.clip.plane = Some(ClipPlane {
        point: centre,
        normal: [0.0, -1.0, 0.0],
    });
    let half = alpha(&render(&scene, &cam), n as u32, 7, 7);
    let depth = |a: f64| -(1.0 - a).ln();
    assert!(
        (depth(half) - depth(full) / 2.0).abs() < 0.01 * depth(full),
        "{half} {full}"
    );
}

#[test]
fn nan_voxels_are_left_out_of_every_mode() {
    // f32 columns along y: column (1, ·, k) is 60 in front and 180 behind a NaN middle
    // third; column (3, ·, k) is all NaN. MIP, MinIP and average see only the values.
    let n = 6;
    let mut d = Vec::new();
    for _k in 0..n {
        for j in 0..n {
            for i in 0..n {
                d.push(match i {
                    1 if (2..4).contains(&j) => f32::NAN,
                    1 if j < 2 => 60.0,
                    1 => 180.0,
                    3 => f32::NAN,
                    _ => 100.0,
                });
            }
        }
    }
    let v = Arc::new(Volume::new([n, n, n], VoxelData::F32(d.into())).unwrap());
    let cam = column_camera(&v, n as u32);
    let mut scene = Scene::new(v.clone(), ramp());
    scene.step_voxels = 0.25;
    let at = |f: &volcast::Frame, i: u32| alpha(f, n as u32, i, 2) * 255.0;
    for (mode, want) in [(Mode::Mip, 180.0), (Mode::MinIp, 60.0)] {
        scene.mode = mode;
        let f = render(&scene, &cam);
        assert!((at(&f, 1) - want).abs() < 0.5, "{mode:?}: {}", at(&f, 1));
        assert_eq!(
            f.get(3, 2),
            [0.0; 4],
            "{mode:?}: an all-NaN column shows nothing"
        );
        assert!((at(&f, 5) - 100.0).abs() < 0.5, "{mode:?}");
    }
    // The mean of the values the samples reach. Interpolating next to a NaN voxel gives
    // NaN, so only samples in cells with two valid corners count: y ∈ [−0.5, 1) in front
    // (60; before the first voxel centre samples clamp onto it) and y ∈ [4, 5.5] behind
    // (180), the same length each, so the mean is 120. (With the NaN counted, it would be
    // NaN; over every sample with NaN taken as 0, 60.)
    scene.mode = Mode::Average;
    let f = render(&scene, &cam);
    let mean = at(&f, 1);
    assert!((mean - 120.0).abs() < 0.5, "average beside NaN: {mean}");
    assert_eq!(f.get(3, 2), [0.0; 4], "an all-NaN column shows nothing");
    // Compositing, with a transfer function under which even the lowest value is
    // visible: the all-NaN column stays empty, the others are finite and opaque.
    scene.mode = Mode::Dvr;
    scene.tf = TransferFunction::new(
        "floor",
        Domain::Absolute,
        vec![[0.0, 1.0, 1.0, 1.0, 0.5], [255.0, 1.0, 1.0, 1.0, 1.0]],
    )
    .unwrap();
    let f = render(&scene, &cam);
    assert_eq!(f.get(3, 2), [0.0; 4], "an all-NaN column shows nothing");
    for i in [1, 5] {
        let p = f.get(i, 2);
        assert!(
            p.iter().all(|c| c.is_finite()) && p[3] > 0.9,
            "column {i}: {p:?}"
        );
    }
}
