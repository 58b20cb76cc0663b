//! The one public entry point: [`Renderer::render`].

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Weak};
use std::time::Instant;

use crate::camera::Camera;
use crate::classify::ClassificationTable;
use crate::engine;
use crate::engine::bins::SlabBoxes;
use crate::frame::Frame;
use crate::kernel::blocks::BLOCK_SIZE;
use crate::kernel::{BlockMask, KernelContext, KernelTables, VolumeLayout};
use crate::octree::{MinMaxOctree, Occupancy, RangeTest};
use crate::options::{Emptiness, EngineKind, RenderOptions};
use crate::scene::{Mode, Scene};
use crate::stats::Stats;
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use crate::VolcastError;

/// Callback after each finished unit of work: (done, total).
pub type ProgressFn = Arc<dyn Fn(u64, u64) + Send + Sync>;

/// The octree of one volume at one leaf size. Holding a `Weak` keeps the allocation's
/// address from being reused, so pointer equality identifies the volume.
struct TreeCache {
    volume: Weak<Volume>,
    tree: Arc<MinMaxOctree>,
}

/// What a classification depends on.
#[derive(PartialEq)]
struct ClassKey {
    tf: TransferFunction,
    range: (f64, f64),
    step_voxels: f64,
    mode: Mode,
    emptiness: Emptiness,
}

impl ClassKey {
    fn of(scene: &Scene, options: &RenderOptions) -> ClassKey {
        ClassKey {
            tf: scene.tf.clone(),
            range: scene.volume.value_range(),
            step_voxels: scene.step_voxels,
            mode: scene.mode,
            emptiness: options.emptiness,
        }
    }
}

struct OccCache {
    tree: Weak<MinMaxOctree>,
    key: ClassKey,
    occ: Arc<Occupancy>,
}

/// The bins' boxes of one occupancy and block mask (whose leaf boxes narrow them).
struct BoxCache {
    occ: Weak<Occupancy>,
    blocks: Option<Weak<BlockMask>>,
    boxes: Arc<SlabBoxes>,
}

impl BoxCache {
    fn is_for(&self, occ: &Arc<Occupancy>, blocks: Option<&Arc<BlockMask>>) -> bool {
        Weak::ptr_eq(&self.occ, &Arc::downgrade(occ))
            && match (&self.blocks, blocks) {
                (None, None) => true,
                (Some(w), Some(m)) => Weak::ptr_eq(w, &Arc::downgrade(m)),
                _ => false,
            }
    }
}

/// Renders scenes; keeps thread pools and acceleration structures (octree, its
/// classification, the kernel's volume layout) between calls, so a new view of the same
/// volume costs only the frame and a new transfer function only a re-classification.
#[derive(Default)]
pub struct Renderer {
    pool: Option<(usize, rayon::ThreadPool)>,
    progress: Option<ProgressFn>,
    trees: Vec<(usize, TreeCache)>,
    occ: Option<OccCache>,
    blocks: Option<(Weak<MinMaxOctree>, ClassKey, bool, Arc<BlockMask>)>,
    layout: Option<(bool, usize, Arc<VolumeLayout>)>,
    /// The streaming engine's bins' boxes, of this occupancy and block mask.
    boxes: Option<BoxCache>,
    /// The kernel's classification and lighting tables of the last frame.
    tables: Option<KernelTables>,
    cancel: Option<Arc<AtomicBool>>,
}

/// Whether a render asked to stop (checked between tiles).
pub(crate) fn stopped(stop: Option<&AtomicBool>) -> bool {
    stop.is_some_and(|s| s.load(Ordering::Relaxed))
}

/// Counts a frame's finished tiles and reports each one: `(tiles done, tiles in the
/// frame)`. Workers finish tiles concurrently, so two reports can arrive out of order;
/// the largest `done` seen is the progress.
pub(crate) struct TileReport<'a> {
    progress: Option<engine::reference::Progress<'a>>,
    done: AtomicU64,
    total: u64,
}

impl<'a> TileReport<'a> {
    pub fn new(progress: Option<engine::reference::Progress<'a>>, total: u64) -> TileReport<'a> {
        TileReport {
            progress,
            done: AtomicU64::new(0),
            total,
        }
    }

    /// One more tile is in the frame.
    pub fn tile_done(&self) {
        if let Some(p) = self.progress {
            let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
            p(n, self.total);
        }
    }
}

impl Renderer {
    pub fn new() -> Renderer {
        Renderer::default()
    }

    /// Bytes of the streaming engine's kept bin boxes (0 before a frame needed them).
    pub fn bin_box_bytes(&self) -> usize {
        self.boxes.as_ref().map_or(0, |c| c.boxes.bytes())
    }

    /// Reports progress of the following renders: `(tiles done, tiles in the frame)`
    /// after each finished tile, from the worker that finished it (every engine), so
    /// the callback must be cheap and may see counts out of order.
    pub fn set_progress(&mut self, progress: Option<ProgressFn>) {
        self.progress = progress;
    }

    /// A flag that stops the following renders: once another thread sets it, a render in
    /// progress finishes the tiles it has started and returns
    /// [`VolcastError::Cancelled`] (so does every render while it stays set). An
    /// interactive viewer sets it when a newer view arrives during a slow frame.
    pub fn set_cancel(&mut self, flag: Option<Arc<AtomicBool>>) {
        self.cancel = flag;
    }

    fn pool(&mut self, threads: Option<usize>) -> Result<&rayon::ThreadPool, VolcastError> {
        let n = threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        if self.pool.as_ref().map(|(k, _)| *k) != Some(n) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| {
                    VolcastError::InvalidOption(format!("cannot start {n} threads: {e}"))
                })?;
            self.pool = Some((n, pool));
        }
        Ok(&self.pool.as_ref().expect("just set").1)
    }

    /// The min–max octree of the scene's volume at `leaf_size` (built on first use).
    pub fn octree(
        &mut self,
        volume: &Arc<Volume>,
        leaf_size: usize,
    ) -> Result<Arc<MinMaxOctree>, VolcastError> {
        self.trees.retain(|(_, c)| c.volume.strong_count() > 0);
        let w = Arc::downgrade(volume);
        if let Some((_, c)) = self
            .trees
            .iter()
            .find(|(l, c)| *l == leaf_size && Weak::ptr_eq(&c.volume, &w))
        {
            return Ok(c.tree.clone());
        }
        let tree = Arc::new(MinMaxOctree::build(volume, leaf_size)?);
        // Keep a few: switching leaf sizes in a benchmark should not rebuild each time.
        if self.trees.len() >= 4 {
            self.trees.remove(0);
        }
        self.trees.push((
            leaf_size,
            TreeCache {
                volume: w,
                tree: tree.clone(),
            },
        ));
        Ok(tree)
    }

    /// The octree classified for this scene (re-classified only when the transfer
    /// function, step, mode or emptiness rule changes).
    pub fn occupancy(
        &mut self,
        scene: &Scene,
        options: &RenderOptions,
    ) -> Result<Arc<Occupancy>, VolcastError> {
        let tree = self.octree(&scene.volume, options.leaf_size)?;
        let key = ClassKey::of(scene, options);
        let wt = Arc::downgrade(&tree);
        if let Some(c) = &self.occ {
            if Weak::ptr_eq(&c.tree, &wt) && c.key == key {
                return Ok(c.occ.clone());
            }
        }
        let table = ClassificationTable::new(&scene.tf, key.range, scene.step_voxels);
        let occ = Arc::new(Occupancy::classify(
            &tree,
            &table,
            scene.mode,
            options.emptiness,
        ));
        self.occ = Some(OccCache {
            tree: wt,
            key,
            occ: occ.clone(),
        });
        Ok(occ)
    }

    /// The block mask for this scene (its 4³ min–max built once per volume, the bits
    /// re-classified only when the classification changes).
    fn block_mask(
        &mut self,
        scene: &Scene,
        options: &RenderOptions,
    ) -> Result<Arc<BlockMask>, VolcastError> {
        let tree = self.octree(&scene.volume, BLOCK_SIZE)?;
        let key = ClassKey::of(scene, options);
        let wt = Arc::downgrade(&tree);
        let sub = options.sub_blocks;
        if let Some((t, k, s, m)) = &self.blocks {
            if Weak::ptr_eq(t, &wt) && *k == key && *s == sub {
                return Ok(m.clone());
            }
        }
        let table = ClassificationTable::new(&scene.tf, key.range, scene.step_voxels);
        let occ = Occupancy::classify(&tree, &table, scene.mode, options.emptiness);
        let mut mask = BlockMask::from_occupancy(&occ);
        if sub {
            let test = RangeTest::new(&table, scene.mode, options.emptiness);
            self.pool(options.threads)?
                .install(|| mask.refine(&scene.volume, &test));
        }
        let mask = Arc::new(mask);
        self.blocks = Some((wt, key, sub, mask.clone()));
        Ok(mask)
    }

    fn layout(
        &mut self,
        volume: &Arc<Volume>,
        options: &RenderOptions,
    ) -> Result<Arc<VolumeLayout>, VolcastError> {
        if let Some((b, s, l)) = &self.layout {
            if *b == options.bricked
                && (!b || *s == options.brick_size)
                && l.huge_pages() == options.huge_pages
                && l.is_for(volume)
            {
                return Ok(l.clone());
            }
        }
        let l = Arc::new(VolumeLayout::from_options(volume, options)?);
        self.layout = Some((options.bricked, options.brick_size, l.clone()));
        Ok(l)
    }

    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        options: &RenderOptions,
    ) -> Result<(Frame, Stats), VolcastError> {
        scene.validate()?;
        options.validate()?;
        let cancel = self.cancel.clone();
        let stop = cancel.as_deref();
        if stopped(stop) {
            return Err(VolcastError::Cancelled);
        }
        let callback = self.progress.clone();
        let progress: Option<engine::reference::Progress> = callback.as_deref().map(|p| p as _);
        if options.engine == EngineKind::Reference {
            let pool = self.pool(options.threads)?;
            return pool
                .install(|| engine::reference::render_or_stop(scene, camera, progress, stop));
        }
        let setup = Instant::now();
        let occ = self.occupancy(scene, options)?;
        let layout = self.layout(&scene.volume, options)?;
        let kernel = KernelContext::with_tables(scene, options, &layout, self.tables.take());
        self.tables = Some(kernel.tables());
        // The mask serves DVR and MIP (the other modes take their own path).
        let wants_blocks = options.block_mask && matches!(scene.mode, Mode::Dvr | Mode::Mip);
        let blocks = if wants_blocks {
            Some(self.block_mask(scene, options)?)
        } else {
            None
        };
        let mut boxes = self
            .boxes
            .as_ref()
            .filter(|c| c.is_for(&occ, blocks.as_ref()))
            .map(|c| c.boxes.clone());
        let key = (Arc::downgrade(&occ), blocks.as_ref().map(Arc::downgrade));
        let kernel = kernel.with_blocks(blocks);
        let setup_ms = setup.elapsed().as_secs_f64() * 1e3;
        let (frame, mut stats) = match options.engine {
            EngineKind::Conventional => {
                let pool = self.pool(options.threads)?;
                pool.install(|| {
                    engine::conventional::render(
                        scene, camera, options, &occ, &kernel, stop, progress,
                    )
                })?
            }
            _ => {
                let pool = self.pool(options.threads)?;
                let out = engine::streaming::render(
                    scene, camera, options, &occ, &kernel, stop, progress, &mut boxes, pool,
                )?;
                if let Some(boxes) = boxes {
                    let (occ, blocks) = key;
                    self.boxes = Some(BoxCache { occ, blocks, boxes });
                }
                out
            }
        };
        stats.setup_ms = setup_ms;
        Ok((frame, stats))
    }
}
