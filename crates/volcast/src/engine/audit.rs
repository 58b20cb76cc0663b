//! The instrumented check: runs the streaming engine's producer for a frame and walks
//! every sample of every pixel ray in double precision, counting samples the fast path
//! would wrongly drop. It verifies, on real views, that
//! - the octree never calls a leaf empty that holds a sample with non-zero opacity,
//! - the producer's ranges never miss a sample of an occupied leaf (approximation),
//! - refining never skips a sample with non-zero opacity (hash table).
//!
//! It also measures the hash's false positives: samples in empty leaves the table keeps.

use std::ops::Range;

use rayon::prelude::*;

use crate::camera::Camera;
use crate::classify::ClassificationTable;
use crate::engine::plan::{FramePlan, Scratch};
use crate::interp::{trilinear, Voxel};
use crate::octree::Occupancy;
use crate::options::RenderOptions;
use crate::ray::{index_point, sample_span};
use crate::refine::leaf_of;
use crate::scene::{Mode, Scene};
use crate::segments::TileWork;
use crate::volume::VoxelData;
use crate::VolcastError;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Audit {
    pub k_used: u32,
    pub rays: u64,
    pub samples: u64,
    /// Samples with non-zero opacity (DVR) or that could change the MIP.
    pub opaque_samples: u64,
    /// Opaque samples in a leaf the octree calls empty (must be 0).
    pub opaque_in_empty_leaf: u64,
    /// Samples of occupied leaves outside the ray's ranges (0 for an exact producer).
    pub occupied_missed: u64,
    /// Opaque samples the fast path would not evaluate: outside the ranges or skipped
    /// by the refining table (must be 0).
    pub opaque_missed: u64,
    /// Opaque samples skipped by the refining table alone (must be 0).
    pub opaque_skipped_by_hash: u64,
    /// Rays with at least one missed opaque sample.
    pub rays_with_misses: u64,
    /// Samples inside the ranges that lie in empty leaves.
    pub samples_in_empty_leaves: u64,
    /// ...of which the refining table keeps (its false positives).
    pub hash_false_positives: u64,
}

/// Audits one frame of the streaming producer with `options`.
pub fn audit(
    scene: &Scene,
    camera: &Camera,
    options: &RenderOptions,
    occ: &Occupancy,
) -> Result<Audit, VolcastError> {
    let plan = FramePlan::new(scene, camera, options, occ, true)?;
    let table = ClassificationTable::new(&scene.tf, scene.volume.value_range(), scene.step_voxels);
    let mut a = Audit {
        k_used: plan.k.k,
        ..Audit::default()
    };
    let parts: Vec<Audit> = (0..plan.tiles.len())
        .into_par_iter()
        .map(|idx| {
            let mut a = Audit::default();
            let mut work = TileWork::default();
            let mut scratch = Scratch::default();
            plan.produce(idx, &mut work, &mut scratch);
            match scene.volume.data() {
                VoxelData::U8(d) => check(d, scene, &table, &plan, &work, &mut a),
                VoxelData::U16(d) => check(d, scene, &table, &plan, &work, &mut a),
                VoxelData::I16(d) => check(d, scene, &table, &plan, &work, &mut a),
                VoxelData::F32(d) => check(d, scene, &table, &plan, &work, &mut a),
            }
            a
        })
        .collect();
    for p in parts {
        a.add(&p);
    }
    Ok(a)
}

impl Audit {
    /// Adds another audit's counts (k_used is kept).
    pub fn add(&mut self, o: &Audit) {
        self.rays += o.rays;
        self.samples += o.samples;
        self.opaque_samples += o.opaque_samples;
        self.opaque_in_empty_leaf += o.opaque_in_empty_leaf;
        self.occupied_missed += o.occupied_missed;
        self.opaque_missed += o.opaque_missed;
        self.opaque_skipped_by_hash += o.opaque_skipped_by_hash;
        self.rays_with_misses += o.rays_with_misses;
        self.samples_in_empty_leaves += o.samples_in_empty_leaves;
        self.hash_false_positives += o.hash_false_positives;
    }
}

fn inside(ranges: &[Range<u32>], i: u32) -> bool {
    ranges.iter().any(|r| r.contains(&i))
}

fn check<T: Voxel>(
    data: &[T],
    scene: &Scene,
    table: &ClassificationTable,
    plan: &FramePlan,
    work: &TileWork,
    a: &mut Audit,
) {
    let v = &*scene.volume;
    let dims = v.dims();
    let inv = plan.geo.inv_spacing;
    let dt = scene.step();
    let occ = plan.geo.occ;
    let tile = work.tile.expect("a produced tile");
    for (n, r) in work.rays.iter().enumerate() {
        // The audit's own ray and span: the producer leaves the rays of empty subtiles
        // unset, and those must be empty too.
        let (px, py) = (tile.x0 + n as u32 % tile.w, tile.y0 + n as u32 / tile.w);
        let ray = plan.geo.ray_at(px as f64 + 0.5, py as f64 + 0.5);
        let Some(span) = sample_span(v, &ray, dt) else {
            continue;
        };
        a.rays += 1;
        let ranges = if r.span.is_some() {
            work.ranges_of(r)
        } else {
            &[]
        };
        let filter = plan.filter(work, r);
        let mut missed = false;
        for i in 0..span.count {
            a.samples += 1;
            let p = index_point(&ray, span.t(i, dt), inv);
            let value = trilinear(data, v.address(), p);
            let opaque = match scene.mode {
                Mode::Dvr => table.classify(value)[3] > 0.0,
                Mode::Mip | Mode::MinIp => table.base.lookup(value)[3] > 0.0,
                // Every sample counts towards the mean.
                Mode::Average => true,
                Mode::Isosurface { value: iso } => value >= iso,
            };
            let leaf = leaf_of(p, dims, occ.leaf_size);
            let occupied = occ.leaf_occupied(leaf);
            let in_range = inside(ranges, i as u32);
            let kept = filter
                .as_ref()
                .map(|f| f.bits.get(f.hash.slot(leaf)))
                .unwrap_or(true);
            if opaque {
                a.opaque_samples += 1;
                if !occupied {
                    a.opaque_in_empty_leaf += 1;
                }
                if !(in_range && kept) {
                    a.opaque_missed += 1;
                    missed = true;
                }
                if in_range && !kept {
                    a.opaque_skipped_by_hash += 1;
                }
            }
            if occupied && !in_range {
                a.occupied_missed += 1;
            }
            if in_range && !occupied {
                a.samples_in_empty_leaves += 1;
                if filter.is_some() && kept {
                    a.hash_false_positives += 1;
                }
            }
        }
        a.rays_with_misses += missed as u64;
    }
}
