//! A volume stored in bricks (`Volume::into_bricked`) holds the same voxels as its
//! row-order twin, builds the same structures, and renders the same image in every
//! engine, mode and voxel type.

mod kernel_support;

use std::sync::Arc;

use kernel_support::{convert, relative_tf, VOXEL_TYPES};
use volcast::camera::{Camera, Orbit};
use volcast::classify::ClassificationTable;
use volcast::kernel::blocks::{BlockMask, BLOCK_SIZE};
use volcast::octree::{MinMaxOctree, Occupancy, RangeTest};
use volcast::options::{Emptiness, Gathers, SimdChoice};
use volcast::{EngineKind, Lighting, Mode, RenderOptions, Renderer, Scene, Volume};

/// A volume whose dimensions are not multiples of any brick tested, in `t`.
fn volume(t: volcast::VoxelType) -> Volume {
    let v = volcast::phantom::shepp_logan(23);
    let v = convert(&v, t);
    // Anisotropic dims: crop to 23 × 19 × 14 by resampling the row-order data.
    let dims = [23, 19, 14];
    let l = v.to_linear();
    let data = match l.data() {
        volcast::VoxelData::U8(d) => volcast::VoxelData::U8(crop(d, v.dims(), dims).into()),
        volcast::VoxelData::U16(d) => volcast::VoxelData::U16(crop(d, v.dims(), dims).into()),
        volcast::VoxelData::I16(d) => volcast::VoxelData::I16(crop(d, v.dims(), dims).into()),
        volcast::VoxelData::F32(d) => volcast::VoxelData::F32(crop(d, v.dims(), dims).into()),
    };
    Volume::new(dims, data)
        .unwrap()
        .with_spacing([1.0, 1.2, 0.9])
        .unwrap()
}

fn crop<T: Copy>(d: &[T], from: [usize; 3], to: [usize; 3]) -> Vec<T> {
    let mut out = Vec::new();
    for k in 0..to[2] {
        for j in 0..to[1] {
            for i in 0..to[0] {
                out.push(d[i + from[0] * (j + from[1] * (k + 4))]);
            }
        }
    }
    out
}

#[test]
fn bricked_volumes_hold_the_same_voxels() {
    for t in VOXEL_TYPES {
        let v = volume(t);
        for b in [4, 5, 8, 64] {
            let br = v.clone().into_bricked(b).unwrap();
            assert_eq!(br.bricks().unwrap().size, b);
            assert_eq!(br.voxel_count(), v.voxel_count());
            assert_eq!(br.size_bytes(), v.size_bytes());
            assert!(br.stored_bytes() > v.stored_bytes());
            assert_eq!(br.value_range(), v.value_range());
            let [nx, ny, nz] = v.dims();
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        assert_eq!(br.value(i, j, k).to_bits(), v.value(i, j, k).to_bits());
                    }
                }
            }
            assert_eq!(br.to_linear().data(), v.data(), "{t:?} bricks of {b}");
            // Re-bricking goes through row order; the same size is kept as it is.
            let again = br.clone().into_bricked(8).unwrap();
            assert_eq!(again.to_linear().data(), v.data());
            assert_eq!(br.clone().into_bricked(b).unwrap().data(), br.data());
        }
    }
    assert!(volume(volcast::VoxelType::U8).into_bricked(3).is_err());
}

#[test]
fn the_structures_are_the_same_in_both_orders() {
    let v = volume(volcast::VoxelType::U16);
    let br = v.clone().into_bricked(4).unwrap();
    let table = ClassificationTable::new(&relative_tf(), v.value_range(), 1.0);
    for leaf in [4, 8] {
        let (a, b) = (
            MinMaxOctree::build(&v, leaf).unwrap(),
            MinMaxOctree::build(&br, leaf).unwrap(),
        );
        assert_eq!(a.minmax, b.minmax, "leaf {leaf}");
    }
    let tree = MinMaxOctree::build(&v, BLOCK_SIZE).unwrap();
    let occ = Occupancy::classify(&tree, &table, Mode::Dvr, Emptiness::Opacity);
    let test = RangeTest::new(&table, Mode::Dvr, Emptiness::Opacity);
    let (mut a, mut b) = (
        BlockMask::from_occupancy(&occ),
        BlockMask::from_occupancy(&occ),
    );
    assert!(a.refine(&v, &test) && b.refine(&br, &test));
    assert_eq!(a, b);
    assert!(a.occupied > 0);
}

fn option_sets() -> Vec<RenderOptions> {
    let base = RenderOptions {
        early_termination: Some(0.99),
        ..RenderOptions::default()
    };
    let mut sets = vec![
        RenderOptions {
            engine: EngineKind::Reference,
            ..base.clone()
        },
        RenderOptions {
            engine: EngineKind::Conventional,
            ..base.clone()
        },
    ];
    for simd in [SimdChoice::Scalar, SimdChoice::Avx2, SimdChoice::Avx512] {
        sets.push(RenderOptions {
            engine: EngineKind::Streaming,
            simd,
            ..base.clone()
        });
    }
    // The AVX2 path's two ways of fetching voxels (a CPU without AVX2 runs the scalar
    // path for both).
    for gathers in [Gathers::Instructions, Gathers::Loads] {
        sets.push(RenderOptions {
            engine: EngineKind::Streaming,
            simd: SimdChoice::Avx2,
            gathers,
            ..base.clone()
        });
    }
    sets
}

#[test]
fn every_engine_renders_a_bricked_volume_as_its_row_order_twin() {
    let mut renderer = Renderer::new();
    let mut shown = 0;
    for t in VOXEL_TYPES {
        let v = volume(t);
        let (lo, hi) = v.value_range();
        let modes = [
            (Mode::Dvr, false),
            (Mode::Dvr, true),
            (Mode::Mip, false),
            (Mode::MinIp, false),
            (Mode::Average, false),
            (
                Mode::Isosurface {
                    value: lo + 0.3 * (hi - lo),
                },
                false,
            ),
        ];
        let row = Arc::new(v.clone());
        let bricked = [5, 8, 16].map(|b| Arc::new(v.clone().into_bricked(b).unwrap()));
        for (mode, shaded) in modes {
            let scene = |vol: &Arc<Volume>| {
                let mut s = Scene::new(vol.clone(), relative_tf());
                s.mode = mode;
                s.lighting = shaded.then(Lighting::default);
                s.step_voxels = 0.7;
                s
            };
            let want_scene = scene(&row);
            for (az, el) in [(30.0, 20.0), (200.0, -65.0)] {
                let orbit = Orbit {
                    azimuth_deg: az,
                    elevation_deg: el,
                    zoom: 1.2,
                    ..Orbit::default()
                };
                let cam = Camera::orbit(&row, &orbit, 28, 24).unwrap();
                for (o, options) in option_sets().iter().enumerate() {
                    let (want, _) = renderer.render(&want_scene, &cam, options).unwrap();
                    shown += want.pixels().iter().filter(|p| p[3] > 0.02).count();
                    for b in &bricked {
                        let (got, _) = renderer.render(&scene(b), &cam, options).unwrap();
                        for (p, (g, w)) in got.pixels().iter().zip(want.pixels()).enumerate() {
                            for c in 0..4 {
                                assert!(
                                    (g[c] - w[c]).abs() <= 1e-6,
                                    "{t:?} {mode:?} shaded {shaded} options {o} bricks {:?} \
                                     pixel {p}: {g:?} against {w:?}",
                                    b.bricks()
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(shown > 10_000, "the images show little: {shown}");
}
