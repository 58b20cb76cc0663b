//! The consumer's per-ray kernel: given a ray's fixed sample grid and the sample-index
//! ranges worth evaluating, interpolate, classify, shade and composite them.
//!
//! This first version is a plain scalar f64 loop (the reference's arithmetic restricted
//! to the ranges); the bricked, SIMD version replaces its insides behind the same API.

use std::ops::Range;

use crate::camera::Ray;
use crate::classify::ClassificationTable;
use crate::composite::Accumulator;
use crate::interp::{gradient, trilinear, Voxel};
use crate::math::Vec3;
use crate::options::RenderOptions;
use crate::ray::{index_point, RaySpan};
use crate::refine::{leaf_of, BitTable, LeafHash};
use crate::scene::{Mode, Scene};
use crate::volume::VoxelData;

/// Which refining table a ray consults: skip samples whose leaf's slot is unset.
pub struct LeafFilter<'a> {
    pub hash: &'a LeafHash,
    pub bits: &'a BitTable,
    pub leaf_size: usize,
}

/// What one ray produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RayResult {
    /// Premultiplied RGBA.
    pub rgba: [f32; 4],
    pub samples_evaluated: u32,
    pub samples_skipped: u32,
    pub terminated_early: bool,
}

/// Per-frame state of the kernel: the classification table and the scene's settings.
pub struct KernelContext<'a> {
    scene: &'a Scene,
    table: ClassificationTable,
    early_termination: Option<f64>,
}

impl<'a> KernelContext<'a> {
    pub fn new(scene: &'a Scene, options: &RenderOptions) -> KernelContext<'a> {
        let table = ClassificationTable::new(
            &scene.tf,
            scene.volume.value_range(),
            scene.step_voxels,
        );
        KernelContext {
            scene,
            table,
            early_termination: options.early_termination,
        }
    }

    pub fn table(&self) -> &ClassificationTable {
        &self.table
    }

    /// Name of the code path that runs (for the stats).
    pub fn simd_name(&self) -> &'static str {
        "scalar-f64"
    }

    /// Renders one model-space ray over `ranges` (sorted, disjoint sample-index ranges
    /// within `0..span.count`).
    pub fn render_ray(
        &self,
        ray: &Ray,
        span: &RaySpan,
        ranges: &[Range<u32>],
        filter: Option<&LeafFilter>,
    ) -> RayResult {
        match self.scene.volume.data() {
            VoxelData::U8(d) => self.run(d, ray, span, ranges, filter),
            VoxelData::U16(d) => self.run(d, ray, span, ranges, filter),
            VoxelData::I16(d) => self.run(d, ray, span, ranges, filter),
            VoxelData::F32(d) => self.run(d, ray, span, ranges, filter),
        }
    }

    fn run<T: Voxel>(
        &self,
        data: &[T],
        ray: &Ray,
        span: &RaySpan,
        ranges: &[Range<u32>],
        filter: Option<&LeafFilter>,
    ) -> RayResult {
        let volume = &*self.scene.volume;
        let dims = volume.dims();
        let spacing = Vec3::from(volume.spacing());
        let inv = Vec3::new(1.0 / spacing.x, 1.0 / spacing.y, 1.0 / spacing.z);
        let dt = self.scene.step();
        let mut out = RayResult::default();
        let mut acc = Accumulator::default();
        let mut best = f64::NEG_INFINITY;
        'ranges: for r in ranges {
            for i in r.start..r.end.min(span.count as u32) {
                let p = index_point(ray, span.t(i as usize, dt), inv);
                if let Some(f) = filter {
                    if !f.bits.get(f.hash.slot(leaf_of(p, dims, f.leaf_size))) {
                        out.samples_skipped += 1;
                        continue;
                    }
                }
                out.samples_evaluated += 1;
                let value = trilinear(data, dims, p);
                match self.scene.mode {
                    Mode::Mip => best = best.max(value),
                    Mode::Dvr => {
                        let c = self.table.classify(value);
                        if c[3] <= 0.0 {
                            continue;
                        }
                        let mut rgb = [c[0], c[1], c[2]];
                        if let Some(light) = &self.scene.lighting {
                            rgb = light.shade(rgb, gradient(data, dims, p, spacing), -ray.dir);
                        }
                        acc.add(rgb, c[3]);
                        if let Some(th) = self.early_termination {
                            if acc.alpha >= th {
                                out.terminated_early = true;
                                break 'ranges;
                            }
                        }
                    }
                }
            }
        }
        out.rgba = match self.scene.mode {
            Mode::Dvr => acc.to_rgba(),
            Mode::Mip => {
                if best == f64::NEG_INFINITY {
                    [0.0; 4]
                } else {
                    let c = self.table.base.lookup(best);
                    [
                        (c[0] * c[3]) as f32,
                        (c[1] * c[3]) as f32,
                        (c[2] * c[3]) as f32,
                        c[3] as f32,
                    ]
                }
            }
        };
        out
    }
}
