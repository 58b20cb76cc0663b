//! The refining filter: the kernel skips exactly the samples whose leaf's slot bit is 0
//! (by `refine::leaf_of` on the shared f64 sample positions), in every level and layout.

mod kernel_support;

use std::ops::Range;
use std::sync::Arc;

use kernel_support::*;
use volcast::camera::Camera;
use volcast::kernel::{available_levels, KernelContext, LeafFilter, VolumeLayout};
use volcast::math::Vec3;
use volcast::ray::{index_point, pixel_model_ray, sample_span};
use volcast::refine::{leaf_of, BitTable, LeafHash};
use volcast::{phantom, Scene};

/// Keep / skip / too close to a cell boundary to call (f32 positions may fall either side).
#[derive(Clone, Copy, PartialEq, Debug)]
enum Call {
    Keep,
    Skip,
    Either,
}

fn call(p: Vec3, dims: [usize; 3], leaf: usize, hash: &LeafHash, bits: &BitTable) -> Call {
    let e = 1e-3;
    let mut seen = [false; 2];
    for c in 0..8 {
        let q = Vec3::new(
            p.x + if c & 1 != 0 { e } else { -e },
            p.y + if c & 2 != 0 { e } else { -e },
            p.z + if c & 4 != 0 { e } else { -e },
        );
        seen[bits.get(hash.slot(leaf_of(q, dims, leaf))) as usize] = true;
    }
    let centre = bits.get(hash.slot(leaf_of(p, dims, leaf)));
    match seen {
        [true, true] => Call::Either,
        _ if centre => Call::Keep,
        _ => Call::Skip,
    }
}

/// Ranges that leave gaps, so batches span several ranges.
fn ranges_for(count: u32, salt: u32) -> Vec<Range<u32>> {
    let mut v = Vec::new();
    let mut s = salt % 3;
    while s < count {
        let len = 1 + (s * 7 + salt) % 23;
        v.push(s..(s + len).min(count));
        s += len + (s + salt) % 5;
    }
    v
}

#[test]
fn filter_skips_exactly_the_samples_whose_bit_is_clear() {
    let volume = Arc::new(phantom::shepp_logan(24));
    let scene = Scene::new(volume.clone(), relative_tf());
    let cam = Camera::orbit(&volume, &orbit(25.0, 30.0, false), 24, 24).unwrap();
    let dims = volume.dims();
    let dt = scene.step();
    let sp = volume.spacing();
    let inv = Vec3::new(1.0 / sp[0], 1.0 / sp[1], 1.0 / sp[2]);
    for leaf in [4usize, 8] {
        let hash = LeafHash::new(7 + leaf as u64, 6);
        let mut bits = BitTable::new(6);
        for s in 0..64u32 {
            if s.wrapping_mul(2654435761u32) >> 29 & 1 == 1 || s % 5 == 0 {
                bits.set(s);
            }
        }
        let filter = LeafFilter {
            hash: &hash,
            bits: &bits,
            leaf_size: leaf,
        };
        for level in available_levels() {
            for layout in [
                VolumeLayout::linear(volume.clone()),
                VolumeLayout::bricked(volume.clone(), 8).unwrap(),
            ] {
                let opts = options(level, None);
                let ctx = KernelContext::with_layout(&scene, &opts, &layout);
                let mut total_skipped = 0;
                for y in 0..cam.height() {
                    for x in 0..cam.width() {
                        let ray = pixel_model_ray(&volume, &cam, x, y);
                        let Some(span) = sample_span(&volume, &ray, dt) else {
                            continue;
                        };
                        let ranges = ranges_for(span.count as u32, x * 31 + y);
                        let got = ctx.render_ray(&ray, &span, &ranges, Some(&filter));
                        let (mut keep, mut skip, mut either) = (0u32, 0u32, 0u32);
                        let mut kept = Vec::new();
                        for r in &ranges {
                            for i in r.clone() {
                                let p = index_point(&ray, span.t(i as usize, dt), inv);
                                match call(p, dims, leaf, &hash, &bits) {
                                    Call::Keep => {
                                        keep += 1;
                                        kept.push(i..i + 1);
                                    }
                                    Call::Skip => skip += 1,
                                    Call::Either => either += 1,
                                }
                            }
                        }
                        let what = format!(
                            "{} {} leaf {leaf} pixel {x},{y}",
                            level.name(),
                            layout.name()
                        );
                        assert_eq!(
                            got.samples_evaluated + got.samples_skipped,
                            keep + skip + either,
                            "{what}"
                        );
                        assert!(
                            got.samples_skipped >= skip && got.samples_skipped <= skip + either,
                            "{what}: skipped {} but {skip} (+{either} borderline) bits are clear",
                            got.samples_skipped
                        );
                        total_skipped += got.samples_skipped;
                        if either == 0 {
                            // Same picture as evaluating just the kept samples, unfiltered.
                            let want = ctx.render_ray(&ray, &span, &kept, None);
                            assert_eq!(want.samples_evaluated, got.samples_evaluated, "{what}");
                            for c in 0..4 {
                                assert!(
                                    (want.rgba[c] - got.rgba[c]).abs() < 1e-4,
                                    "{what}: {want:?} vs {got:?}"
                                );
                            }
                        }
                    }
                }
                assert!(total_skipped > 100, "the table must skip something");
            }
        }
    }
}

#[test]
fn full_and_empty_tables() {
    let volume = Arc::new(phantom::shepp_logan(16));
    let scene = Scene::new(volume.clone(), relative_tf());
    let cam = Camera::orbit(&volume, &orbit(0.0, 0.0, true), 12, 12).unwrap();
    let hash = LeafHash::new(3, 4);
    let mut full = BitTable::new(4);
    (0..16).for_each(|s| full.set(s));
    let empty = BitTable::new(4);
    for level in available_levels() {
        let opts = options(level, None);
        let ctx = KernelContext::new(&scene, &opts);
        let all = LeafFilter {
            hash: &hash,
            bits: &full,
            leaf_size: 4,
        };
        let none = LeafFilter {
            hash: &hash,
            bits: &empty,
            leaf_size: 4,
        };
        let (plain, _) = kernel_frame(&ctx, &scene, &cam);
        let (with_all, r_all) =
            kernel_frame_with(&ctx, &scene, &cam, |_, _| Some(LeafFilter { ..all }));
        assert_eq!(plain, with_all);
        assert!(r_all.iter().all(|r| r.samples_skipped == 0));
        let (with_none, r_none) =
            kernel_frame_with(&ctx, &scene, &cam, |_, _| Some(LeafFilter { ..none }));
        assert!(with_none.pixels().iter().all(|p| *p == [0.0; 4]));
        assert!(r_none.iter().all(|r| r.samples_evaluated == 0));
        assert!(r_none.iter().any(|r| r.samples_skipped > 0));
    }
}
