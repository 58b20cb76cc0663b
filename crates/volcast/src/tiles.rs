//! The image cut into square tiles, visited in Z (Morton) order, and how tiles go to
//! workers: statically (tile `i` of the Morton order to worker `i mod n`, the paper's
//! scheme) or dynamically (each worker walks its own contiguous run of the Morton order
//! and then takes tiles from the far end of the others' runs).

use std::sync::atomic::{AtomicU64, Ordering};

use crate::options::Assignment;
use crate::VolcastError;

/// One tile: pixels `[x0, x0 + w) × [y0, y0 + h)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tile {
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
}

/// The default tile side (the paper's 16 × 16).
pub const DEFAULT_TILE: u32 = 16;

/// The tile side a frame uses: `requested`, except that the default on an image smaller
/// than one default tile shrinks to the image (a tiny preview is not a user error; an
/// explicit tile larger than the image is, and [`tiles_in_z_order`] refuses it).
pub fn effective_tile(requested: u32, width: u32, height: u32) -> u32 {
    if requested == DEFAULT_TILE {
        requested.min(width.max(height))
    } else {
        requested
    }
}

/// Interleaves the bits of `x` and `y` (x in the even bits).
pub fn morton(x: u32, y: u32) -> u64 {
    fn spread(v: u32) -> u64 {
        let mut v = v as u64;
        v = (v | (v << 16)) & 0x0000_FFFF_0000_FFFF;
        v = (v | (v << 8)) & 0x00FF_00FF_00FF_00FF;
        v = (v | (v << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        v = (v | (v << 1)) & 0x5555_5555_5555_5555;
        v
    }
    spread(x) | (spread(y) << 1)
}

/// The tiles of a `width × height` image in Morton order of their tile coordinates.
pub fn tiles_in_z_order(width: u32, height: u32, tile: u32) -> Result<Vec<Tile>, VolcastError> {
    if tile == 0 {
        return Err(VolcastError::InvalidOption(
            "--tile-size 0: tiles must be at least 1 pixel".into(),
        ));
    }
    if tile > width.max(height) {
        return Err(VolcastError::InvalidOption(format!(
            "--tile-size {tile} is larger than the {width}x{height} image"
        )));
    }
    let (tx, ty) = (width.div_ceil(tile), height.div_ceil(tile));
    let mut order: Vec<(u64, u32, u32)> = (0..ty)
        .flat_map(|y| (0..tx).map(move |x| (morton(x, y), x, y)))
        .collect();
    order.sort_unstable_by_key(|e| e.0);
    Ok(order
        .into_iter()
        .map(|(_, x, y)| {
            let (x0, y0) = (x * tile, y * tile);
            Tile {
                x0,
                y0,
                w: tile.min(width - x0),
                h: tile.min(height - y0),
            }
        })
        .collect())
}

/// Hands out tile indices (into the Morton order) to `workers` workers.
///
/// Dynamic assignment gives each worker its own contiguous run of the Morton order
/// (worker `w` starts at tile `w·count/workers`) and lets a worker whose run is done take
/// tiles from the far end of the run with the most left. Why not one shared counter: with
/// a counter the workers interleave, so each core's next tile is rarely a neighbour of
/// its last, and neighbouring tiles read many of the same cache lines (a line holds 64
/// voxels along x; a tile's rays cover about 24). Measured against the shared counter
/// (session 16, Zen 3, `engine_bench` in-process A/B, median of 5 runs): frames 0.996 / 1.031
/// / 1.010 / 1.012 as fast on foot / aneurism / engine / fuel.
pub struct TileQueue {
    assignment: Assignment,
    count: usize,
    workers: usize,
    /// Per worker, its run's next and end tile packed as `next << 32 | end`.
    runs: Vec<AtomicU64>,
}

impl TileQueue {
    pub fn new(assignment: Assignment, count: usize, workers: usize) -> TileQueue {
        let workers = workers.max(1);
        // Runs pack two tile indices into a word: at most 16384² one-pixel tiles
        // (`camera::MAX_IMAGE_SIDE`), far below 2³².
        assert!(
            count <= u32::MAX as usize,
            "{count} tiles do not fit a run's index"
        );
        let bound = |w: usize| (w * count / workers) as u64;
        TileQueue {
            assignment,
            count,
            workers,
            runs: (0..workers)
                .map(|w| AtomicU64::new(bound(w) << 32 | bound(w + 1)))
                .collect(),
        }
    }

    /// An iterator over the tiles worker `w` renders.
    pub fn for_worker(&self, w: usize) -> impl Iterator<Item = usize> + '_ {
        let mut i = w;
        std::iter::from_fn(move || match self.assignment {
            Assignment::StaticZOrder => {
                let r = (i < self.count).then_some(i);
                i += self.workers;
                r
            }
            Assignment::Dynamic => self.take_front(w).or_else(|| self.steal()),
        })
    }

    /// The next tile of worker `w`'s own run.
    fn take_front(&self, w: usize) -> Option<usize> {
        let run = self.runs.get(w)?;
        let mut cur = run.load(Ordering::Relaxed);
        loop {
            let (next, end) = (cur >> 32, cur & 0xFFFF_FFFF);
            if next >= end {
                return None;
            }
            match run.compare_exchange_weak(
                cur,
                cur + (1 << 32),
                Ordering::Relaxed,
                Ordering::Relaxed,
            ) {
                Ok(_) => return Some(next as usize),
                Err(seen) => cur = seen,
            }
        }
    }

    /// The last tile of the run with the most left, `None` when every run is done.
    fn steal(&self) -> Option<usize> {
        loop {
            let (run, cur) = self
                .runs
                .iter()
                .map(|r| (r, r.load(Ordering::Relaxed)))
                .max_by_key(|&(_, c)| (c & 0xFFFF_FFFF).saturating_sub(c >> 32))?;
            let (next, end) = (cur >> 32, cur & 0xFFFF_FFFF);
            if next >= end {
                return None;
            }
            if run
                .compare_exchange_weak(cur, cur - 1, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
            {
                return Some(end as usize - 1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_order_of_a_4x4_grid() {
        let t = tiles_in_z_order(64, 64, 16).unwrap();
        let coords: Vec<(u32, u32)> = t.iter().map(|t| (t.x0 / 16, t.y0 / 16)).collect();
        assert_eq!(
            &coords[..8],
            &[
                (0, 0),
                (1, 0),
                (0, 1),
                (1, 1),
                (2, 0),
                (3, 0),
                (2, 1),
                (3, 1)
            ]
        );
        assert_eq!(coords.len(), 16);
    }

    #[test]
    fn partial_tiles_and_bad_sizes() {
        let t = tiles_in_z_order(20, 10, 16).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.iter().map(|t| t.w * t.h).sum::<u32>(), 200);
        assert!(tiles_in_z_order(20, 10, 0).is_err());
        assert!(tiles_in_z_order(20, 10, 21).is_err());
        assert_eq!(effective_tile(16, 5, 3), 5);
        assert_eq!(effective_tile(16, 50, 3), 16);
        assert_eq!(effective_tile(21, 20, 10), 21);
    }

    #[test]
    fn static_and_dynamic_cover_every_tile_once() {
        for a in [Assignment::StaticZOrder, Assignment::Dynamic] {
            let q = TileQueue::new(a, 10, 3);
            let mut all: Vec<usize> = (0..3)
                .flat_map(|w| q.for_worker(w).collect::<Vec<_>>())
                .collect();
            all.sort_unstable();
            assert_eq!(all, (0..10).collect::<Vec<_>>());
        }
        let q = TileQueue::new(Assignment::StaticZOrder, 10, 3);
        assert_eq!(q.for_worker(1).collect::<Vec<_>>(), vec![1, 4, 7]);
    }

    #[test]
    fn dynamic_workers_walk_their_own_runs_then_steal_from_the_far_end() {
        let q = TileQueue::new(Assignment::Dynamic, 10, 3);
        // Runs [0, 3), [3, 6), [6, 10).
        let mut w1 = q.for_worker(1);
        assert_eq!(w1.next(), Some(3));
        assert_eq!(w1.next(), Some(4));
        // Worker 0 finishes its run, then takes from the end of the longest one (worker
        // 2's, four left), while worker 1 still has tile 5.
        let w0: Vec<usize> = q.for_worker(0).take(5).collect();
        assert_eq!(w0, vec![0, 1, 2, 9, 8]);
        assert_eq!(w1.next(), Some(5));
        let mut rest: Vec<usize> = q.for_worker(2).collect();
        rest.extend(w1);
        rest.sort_unstable();
        assert_eq!(rest, vec![6, 7]);
        // Fewer tiles than workers: some runs are empty from the start.
        let q = TileQueue::new(Assignment::Dynamic, 2, 4);
        let mut all: Vec<usize> = (0..4)
            .flat_map(|w| q.for_worker(w).collect::<Vec<_>>())
            .collect();
        all.sort_unstable();
        assert_eq!(all, vec![0, 1]);
    }

    #[test]
    fn racing_dynamic_workers_get_every_tile_exactly_once() {
        for workers in [2, 3, 8] {
            let q = TileQueue::new(Assignment::Dynamic, 5000, workers);
            let mut got: Vec<usize> = std::thread::scope(|s| {
                let handles: Vec<_> = (0..workers)
                    .map(|w| {
                        let q = &q;
                        s.spawn(move || q.for_worker(w).collect::<Vec<_>>())
                    })
                    .collect();
                handles
                    .into_iter()
                    .flat_map(|h| h.join().unwrap())
                    .collect()
            });
            got.sort_unstable();
            assert_eq!(got, (0..5000).collect::<Vec<_>>(), "{workers} workers");
        }
    }
}
