//! The streaming engine (the paper's model): producers traverse the octree and emit each
//! tile's sample ranges; consumers render them with the kernel.
//!
//! - [`Pipeline::Split`]: `producers` producer threads feed `threads` consumer threads
//!   through bounded queues of depth [`QUEUE_DEPTH`] (the paper's 4-entry mailbox), one
//!   queue per consumer with static assignment, one shared queue with dynamic.
//! - [`Pipeline::Fused`]: each of `threads` workers produces and renders its own tiles.
//!
//! Either way tiles go in Z order, statically (tile `i` to worker `i mod n`) or
//! dynamically (each worker its own contiguous run, then taking from the others'; see
//! [`TileQueue`]).

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::bins::SlabBoxes;
use super::tile_sink::TileSink;
use crate::camera::Camera;
use crate::engine::plan::{consume, Counters, FramePlan, Scratch};
use crate::engine::reference::Progress;
use crate::frame::Frame;
use crate::kernel::KernelContext;
use crate::octree::Occupancy;
use crate::options::{Assignment, Pipeline, RenderOptions};
use crate::render::{stopped, TileReport};
use crate::scene::Scene;
use crate::segments::TileWork;
use crate::stats::{stddev_percent, Stats};
use crate::tiles::TileQueue;
use crate::VolcastError;

/// Entries of each consumer's queue: the Cell's SPE mailbox holds 4.
pub const QUEUE_DEPTH: usize = 4;

/// What a worker hands back: its accounting (its tiles went straight into the frame).
#[derive(Default)]
struct WorkerOut {
    produce: Duration,
    consume: Duration,
    wait: Duration,
    counters: Counters,
    rays_traversed: u64,
    frusta: u64,
    segments: u64,
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Renders one frame with the streaming engine. `boxes`: the bins' occupied boxes of
/// `occ` and the kernel's block mask from an earlier frame, if any (replaced when they do
/// not fit this frame's grouping). `pool`: the renderer's threads; the calling thread is
/// worker 0 and `threads − 1` pool threads are the others (the fused pipeline).
#[allow(clippy::too_many_arguments)] // the conventional engine's seven, the boxes, the pool
pub fn render(
    scene: &Scene,
    camera: &Camera,
    options: &RenderOptions,
    occ: &Occupancy,
    kernel: &KernelContext,
    stop: Option<&AtomicBool>,
    progress: Option<Progress>,
    boxes: &mut Option<Arc<SlabBoxes>>,
    pool: &rayon::ThreadPool,
) -> Result<(Frame, Stats), VolcastError> {
    let start = Instant::now();
    let mut plan = FramePlan::new(scene, camera, options, occ, true)?;
    if options.leaf_boxes {
        plan.geo.tight = kernel.leaf_boxes_for(occ);
    }
    plan.geo.merge = options.merged_leaves;
    // The bins' boxes of the last frame, if they are this frame's; else walked once here
    // and handed back for the next frame (only when this frame projects boxes).
    let walked = plan
        .uses_bins()
        .then(|| match boxes.as_ref().filter(|b| b.fits(&plan.geo)) {
            Some(b) => b.clone(),
            None => {
                let b = Arc::new(SlabBoxes::build(&plan.geo));
                *boxes = Some(b.clone());
                b
            }
        });
    plan.geo.boxes = walked.as_deref();
    let workers = options.threads.unwrap_or_else(default_threads);
    // Workers copy each finished tile straight into the frame: no tile keeps a buffer
    // of its own until the frame is done.
    let mut frame = Frame::new(camera.width(), camera.height());
    let sink = TileSink::new(&mut frame, plan.tile_side());
    let report = TileReport::new(progress, plan.tiles.len() as u64);
    let done = Done {
        sink: &sink,
        report: &report,
    };
    let (outs, producer_busy) = match options.pipeline {
        Pipeline::Fused => (
            fused(
                &plan,
                kernel,
                options.assignment,
                workers,
                &done,
                stop,
                pool,
            ),
            Vec::new(),
        ),
        Pipeline::Split => split(
            &plan,
            kernel,
            options.assignment,
            options.producers,
            workers,
            &done,
            stop,
        ),
    };
    if stopped(stop) {
        return Err(VolcastError::Cancelled);
    }
    drop(sink);
    let mut stats = Stats {
        engine: "streaming".into(),
        simd: kernel.simd_name().into(),
        threads: workers,
        width: camera.width(),
        height: camera.height(),
        k_used: plan.k.k,
        proposition1_fallbacks: plan.k.fallback as u64,
        proposition1_holds: plan.k.holds,
        footprints: plan.footprints(),
        ..Stats::default()
    };
    for o in &outs {
        stats.consumer_busy_ms.push(ms(o.consume));
        stats.consumer_wait_ms.push(ms(o.wait));
        stats.rays_traversed += o.rays_traversed;
        stats.frusta_traversed += o.frusta;
        stats.segments += o.segments;
        stats.samples_evaluated += o.counters.samples_evaluated;
        stats.samples_skipped_by_hash += o.counters.samples_skipped;
        stats.samples_skipped_by_blocks += o.counters.samples_skipped_by_blocks;
        stats.rays_terminated_early += o.counters.rays_terminated_early;
    }
    stats.producer_busy_ms = match options.pipeline {
        Pipeline::Fused => outs.iter().map(|o| ms(o.produce)).collect(),
        Pipeline::Split => producer_busy.into_iter().map(ms).collect(),
    };
    stats.load_balance_stddev_pct = match options.pipeline {
        Pipeline::Fused => stddev_percent(
            &outs
                .iter()
                .map(|o| ms(o.produce + o.consume))
                .collect::<Vec<_>>(),
        ),
        Pipeline::Split => stddev_percent(&stats.consumer_busy_ms),
    };
    fill_plan_stats(&mut stats, &plan, options);
    stats.frame_ms = ms(start.elapsed());
    Ok((frame, stats))
}

/// The plan's settings in the stats.
pub(crate) fn fill_plan_stats(stats: &mut Stats, plan: &FramePlan, options: &RenderOptions) {
    stats.approximation = if plan.k.k > 1 {
        plan.scheme.name().into()
    } else {
        "per-ray".into()
    };
    stats.pipeline = match options.pipeline {
        Pipeline::Fused => "fused".into(),
        Pipeline::Split => format!("split ({} producer(s))", options.producers),
    };
    stats.leaf_size = plan.leaf_size;
    stats.occupied_leaves = plan.geo.occ.occupied_leaves as u64;
    stats.leaves = plan.geo.occ.leaf.len() as u64;
    stats.leaf_pixels = plan.k.leaf_pixels;
}

pub(crate) fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Where a finished tile goes: into the frame, then into the progress report.
struct Done<'a> {
    sink: &'a TileSink<'a>,
    report: &'a TileReport<'a>,
}

impl Done<'_> {
    fn tile(&self, plan: &FramePlan, idx: usize, px: &[[f32; 4]]) {
        self.sink.put(plan.tiles[idx], px);
        self.report.tile_done();
    }
}

fn fused(
    plan: &FramePlan,
    kernel: &KernelContext,
    assignment: Assignment,
    workers: usize,
    done: &Done,
    stop: Option<&AtomicBool>,
    pool: &rayon::ThreadPool,
) -> Vec<WorkerOut> {
    let queue = TileQueue::new(assignment, plan.tiles.len(), workers);
    let run = |w: usize| {
        let mut out = WorkerOut::default();
        let mut work = TileWork::default();
        let mut scratch = Scratch::default();
        let mut px = Vec::new();
        let mut tiles = queue.for_worker(w).take_while(|_| !stopped(stop));
        let mut next = tiles.next();
        // Two clock reads per tile: one tile's end is the next one's start (the clock
        // read took 0.5 % of a frame in perf, about 70 ns a read in this guest).
        let mut t0 = Instant::now();
        while let Some(idx) = next {
            plan.produce(idx, &mut work, &mut scratch);
            let t1 = Instant::now();
            consume(plan, kernel, &work, &mut px, &mut out.counters);
            // The next tile is taken before this one is copied out: taking it is a
            // locked instruction, which would wait for the copy's stores to drain.
            next = tiles.next();
            done.tile(plan, idx, &px);
            let t2 = Instant::now();
            out.consume += t2 - t1;
            out.produce += t1 - t0;
            t0 = t2;
            out.rays_traversed += work.rays_traversed;
            out.frusta += work.frusta;
            out.segments += work.segments;
        }
        out
    };
    // The calling thread is worker 0: it starts at once. The others are the renderer's
    // pool threads, woken rather than spawned: a new thread took about 0.1 ms to start
    // here, and pooled workers made frames 1.01–1.02 faster on foot and engine, 1.04–1.05
    // on aneurism and fuel (session 18, `engine_bench`, flushes between frames).
    let slots: Vec<Mutex<Option<WorkerOut>>> = (1..workers).map(|_| Mutex::new(None)).collect();
    let mut first = None;
    pool.in_place_scope(|s| {
        let run = &run;
        for (i, slot) in slots.iter().enumerate() {
            s.spawn(move |_| *slot.lock().expect("worker slot") = Some(run(i + 1)));
        }
        first = Some(run(0));
    });
    let mut outs = vec![first.expect("worker 0 ran")];
    outs.extend(slots.into_iter().map(|m| {
        m.into_inner()
            .expect("worker slot")
            .expect("every worker ran")
    }));
    outs
}

fn split(
    plan: &FramePlan,
    kernel: &KernelContext,
    assignment: Assignment,
    producers: usize,
    consumers: usize,
    done: &Done,
    stop: Option<&AtomicBool>,
) -> (Vec<WorkerOut>, Vec<Duration>) {
    let n_tiles = plan.tiles.len();
    // Static: producer p makes tiles p, p + P, ...; tile i goes to consumer i mod C.
    // Dynamic: producers walk their runs of the Z order (`TileQueue`) into one shared queue.
    let queue = TileQueue::new(assignment, n_tiles, producers);
    let (senders, receivers): (Vec<SyncSender<TileWork>>, Vec<Receiver<TileWork>>) =
        match assignment {
            Assignment::StaticZOrder => (0..consumers).map(|_| sync_channel(QUEUE_DEPTH)).unzip(),
            Assignment::Dynamic => {
                let (s, r) = sync_channel(QUEUE_DEPTH * consumers);
                (vec![s], vec![r])
            }
        };
    let shared: Vec<Mutex<Receiver<TileWork>>> = receivers.into_iter().map(Mutex::new).collect();
    std::thread::scope(|s| {
        let prod: Vec<_> = (0..producers)
            .map(|p| {
                let senders = senders.clone();
                let queue = &queue;
                s.spawn(move || {
                    let mut busy = Duration::ZERO;
                    let mut scratch = Scratch::default();
                    for idx in queue.for_worker(p).take_while(|_| !stopped(stop)) {
                        let t0 = Instant::now();
                        let mut work = TileWork::default();
                        plan.produce(idx, &mut work, &mut scratch);
                        busy += t0.elapsed();
                        let to = if senders.len() == 1 {
                            0
                        } else {
                            idx % senders.len()
                        };
                        if senders[to].send(work).is_err() {
                            break;
                        }
                    }
                    busy
                })
            })
            .collect();
        drop(senders);
        let cons: Vec<_> = (0..consumers)
            .map(|c| {
                let rx = &shared[if shared.len() == 1 { 0 } else { c }];
                s.spawn(move || {
                    let mut out = WorkerOut::default();
                    let mut px = Vec::new();
                    loop {
                        let t0 = Instant::now();
                        let got = rx.lock().expect("queue lock").recv();
                        out.wait += t0.elapsed();
                        let Ok(work) = got else { break };
                        let t1 = Instant::now();
                        consume(plan, kernel, &work, &mut px, &mut out.counters);
                        done.tile(plan, work.index, &px);
                        out.consume += t1.elapsed();
                        out.rays_traversed += work.rays_traversed;
                        out.frusta += work.frusta;
                        out.segments += work.segments;
                    }
                    out
                })
            })
            .collect();
        let busy = prod
            .into_iter()
            .map(|h| h.join().expect("producer panicked"))
            .collect();
        let outs = cons
            .into_iter()
            .map(|h| h.join().expect("consumer panicked"))
            .collect();
        (outs, busy)
    })
}
