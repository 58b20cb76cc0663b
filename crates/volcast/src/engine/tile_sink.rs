//! The frame, filled tile by tile from several workers at once without a lock.
//!
//! A lock around the frame cost 1–2 % of a frame: releasing it is a locked instruction,
//! which waits until the tile's freshly copied pixels (4 KB of stores, often missing the
//! cache) have drained. Here a tile claims its cell of the tile grid once (one atomic
//! swap, before the copy) and writes only inside that cell, so the workers' copies never
//! overlap; the threads' join publishes the frame.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::frame::Frame;
use crate::tiles::Tile;

pub struct TileSink<'a> {
    pixels: *mut [f32; 4],
    width: u32,
    height: u32,
    /// The tile grid's cell side.
    side: u32,
    columns: u32,
    /// Per grid cell: whether a tile has been put there.
    claimed: Vec<AtomicBool>,
    _frame: PhantomData<&'a mut Frame>,
}

// SAFETY: the only writes through `pixels` are `put`'s, each inside one cell of the tile
// grid that exactly one call may claim; the cells do not overlap.
unsafe impl Sync for TileSink<'_> {}

impl<'a> TileSink<'a> {
    /// A sink for tiles of side `side` (at most; cut at the image's edges) on a grid
    /// from the image's corner.
    pub fn new(frame: &'a mut Frame, side: u32) -> TileSink<'a> {
        assert!(side > 0);
        let (width, height) = (frame.width(), frame.height());
        let columns = width.div_ceil(side);
        let cells = columns as usize * height.div_ceil(side) as usize;
        TileSink {
            pixels: frame.pixels_mut().as_mut_ptr(),
            width,
            height,
            side,
            columns,
            claimed: (0..cells).map(|_| AtomicBool::new(false)).collect(),
            _frame: PhantomData,
        }
    }

    /// Copies tile `t`'s pixels (row-major, `t.w × t.h`) into the frame.
    ///
    /// # Panics
    /// When `t` is not one cell of the grid (or part of one at the image's edge), when
    /// its cell was already put, or when `px` has the wrong length.
    pub fn put(&self, t: Tile, px: &[[f32; 4]]) {
        let s = self.side;
        assert!(
            t.x0.is_multiple_of(s)
                && t.y0.is_multiple_of(s)
                && t.w <= s
                && t.h <= s
                && t.x0 + t.w <= self.width
                && t.y0 + t.h <= self.height,
            "tile {t:?} is not a cell of the {s}-pixel grid"
        );
        assert_eq!(px.len(), (t.w * t.h) as usize, "pixels of tile {t:?}");
        let cell = (t.y0 / s * self.columns + t.x0 / s) as usize;
        let again = self.claimed[cell].swap(true, Ordering::Relaxed);
        assert!(!again, "tile {t:?} put twice");
        if t.w == 0 {
            return;
        }
        for (row, src) in px.chunks_exact(t.w as usize).enumerate() {
            let start = (t.y0 as usize + row) * self.width as usize + t.x0 as usize;
            // SAFETY: the row lies inside the frame and inside this tile's grid cell
            // (checked above), which no other call writes: the cell was claimed once.
            unsafe {
                std::ptr::copy_nonoverlapping(src.as_ptr(), self.pixels.add(start), src.len())
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tiles::tiles_in_z_order;

    /// Tiles put from several threads land where they belong; every pixel is written
    /// once.
    #[test]
    fn tiles_from_several_threads_fill_the_frame() {
        let (w, h, side) = (37, 21, 8);
        let tiles = tiles_in_z_order(w, h, side).unwrap();
        let mut frame = Frame::new(w, h);
        {
            let sink = TileSink::new(&mut frame, side);
            std::thread::scope(|s| {
                for part in 0..3 {
                    let (sink, tiles) = (&sink, &tiles);
                    s.spawn(move || {
                        for t in tiles.iter().skip(part).step_by(3) {
                            let px: Vec<[f32; 4]> = (0..t.h)
                                .flat_map(|y| {
                                    (0..t.w).map(move |x| {
                                        [(t.x0 + x) as f32, (t.y0 + y) as f32, 1.0, 1.0]
                                    })
                                })
                                .collect();
                            sink.put(*t, &px);
                        }
                    });
                }
            });
        }
        for y in 0..h {
            for x in 0..w {
                assert_eq!(
                    frame.get(x, y),
                    [x as f32, y as f32, 1.0, 1.0],
                    "({x}, {y})"
                );
            }
        }
    }

    #[test]
    #[should_panic(expected = "put twice")]
    fn a_tile_put_twice_is_refused() {
        let mut frame = Frame::new(16, 16);
        let sink = TileSink::new(&mut frame, 8);
        let t = Tile {
            x0: 8,
            y0: 0,
            w: 8,
            h: 8,
        };
        sink.put(t, &[[0.0; 4]; 64]);
        sink.put(t, &[[0.0; 4]; 64]);
    }

    #[test]
    #[should_panic(expected = "not a cell")]
    fn a_tile_off_the_grid_is_refused() {
        let mut frame = Frame::new(16, 16);
        let sink = TileSink::new(&mut frame, 8);
        let t = Tile {
            x0: 4,
            y0: 0,
            w: 8,
            h: 8,
        };
        sink.put(t, &[[0.0; 4]; 64]);
    }
}
