//! Ray segments: `t` intervals over non-empty leaves, turned into sample-index ranges on
//! the ray's fixed grid ([`crate::ray::sample_span`]), and the per-tile work the producer
//! hands to a consumer.

use std::ops::Range;

use crate::math::{ceil_fast, floor_fast};

use crate::camera::Ray;
use crate::ray::RaySpan;
use crate::refine::BitTable;
use crate::tiles::Tile;

/// Appends the samples of `span` with `t` in `[ta, tb]` to `out`, widened by one sample
/// on each side (so rounding in the traversal can never drop a sample; an extra sample
/// lies in a neighbouring leaf and costs only time), merged with the last range when
/// they touch (only ranges from index `first` on belong to this ray). Returns whether a
/// new range was started.
#[inline]
pub fn push_range(
    out: &mut Vec<Range<u32>>,
    first: usize,
    span: &RaySpan,
    dt: f64,
    ta: f64,
    tb: f64,
) -> bool {
    if tb < span.t_entry - dt || ta > span.t_exit + dt || ta > tb {
        return false;
    }
    let count = span.count as f64;
    // A multiply by the reciprocal, which callers' loops hoist (the two divisions held
    // about 7 % of the producer's own samples); the widening covers its last-bit
    // difference.
    let per_dt = 1.0 / dt;
    let a = (ceil_fast((ta - span.t_entry) * per_dt) - 1.0).clamp(0.0, count) as u32;
    let b = (floor_fast((tb - span.t_entry) * per_dt) + 2.0).clamp(0.0, count) as u32;
    if a >= b {
        return false;
    }
    if out.len() > first {
        let last = out.last_mut().expect("non-empty");
        if a <= last.end {
            last.end = last.end.max(b);
            return false;
        }
    }
    out.push(a..b);
    true
}

/// Sorts intervals by start and merges overlapping ones, in place.
pub fn merge_intervals(v: &mut Vec<(f64, f64)>) {
    if v.len() < 2 {
        return;
    }
    v.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut w = 0;
    for i in 1..v.len() {
        if v[i].0 <= v[w].1 {
            v[w].1 = v[w].1.max(v[i].1);
        } else {
            w += 1;
            v[w] = v[i];
        }
    }
    v.truncate(w + 1);
}

/// No refining table for this ray.
pub const NO_TABLE: u32 = u32::MAX;

/// One pixel's ray and where its ranges are.
#[derive(Debug, Clone, Copy)]
pub struct RayWork {
    pub ray: Ray,
    /// `None` when the ray misses the volume.
    pub span: Option<RaySpan>,
    pub first: u32,
    pub len: u32,
    /// Index into [`TileWork::tables`], or [`NO_TABLE`].
    pub table: u32,
}

/// What the producer sends to a consumer for one tile.
#[derive(Debug, Clone, Default)]
pub struct TileWork {
    /// Index of the tile in the frame's Morton order.
    pub index: usize,
    pub tile: Option<Tile>,
    /// Row-major over the tile's pixels.
    pub rays: Vec<RayWork>,
    pub ranges: Vec<Range<u32>>,
    /// Refining tables, one per subtile when refining is on.
    pub tables: Vec<BitTable>,
    pub rays_traversed: u64,
    pub frusta: u64,
    pub segments: u64,
}

impl TileWork {
    pub fn ranges_of(&self, r: &RayWork) -> &[Range<u32>] {
        &self.ranges[r.first as usize..(r.first + r.len) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_widened_and_merged() {
        let span = RaySpan {
            t_entry: 10.0,
            t_exit: 20.0,
            count: 10,
        };
        let mut out = Vec::new();
        // Samples at 10, 11, ..., 19. [12.5, 14.5] holds 13 and 14; widened: 12..16.
        assert!(push_range(&mut out, 0, &span, 1.0, 12.5, 14.5));
        assert_eq!(out, vec![12 - 10..16 - 10]);
        // Touching: merged.
        assert!(!push_range(&mut out, 0, &span, 1.0, 16.2, 17.0));
        assert_eq!(out, vec![2..9]);
        // Outside the span: nothing; clamped at the end.
        assert!(!push_range(&mut out, 0, &span, 1.0, 30.0, 40.0));
        assert!(!push_range(&mut out, 0, &span, 1.0, 18.5, 25.0));
        assert_eq!(out, vec![2..10]);
    }

    #[test]
    fn every_sample_inside_the_interval_is_in_its_range() {
        // Steps that binary floating point cannot hold, and intervals ending on samples:
        // the reciprocal's rounding must never drop a sample, and the widening adds one
        // sample on each side (two where the rounding falls on a sample).
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for dt in [0.1, 0.3, 0.5, 0.7, 1.0, 1.0 / 3.0, 0.123_456_7] {
            for _ in 0..2000 {
                let t_entry = next() * 50.0 - 10.0;
                let count = 1 + (next() * 300.0) as usize;
                let span = RaySpan {
                    t_entry,
                    t_exit: t_entry + count as f64 * dt,
                    count,
                };
                let i = (next() * count as f64) as usize;
                let j = (i + (next() * 20.0) as usize).min(count - 1);
                // Endpoints exactly on samples, or anywhere.
                let (ta, tb) = if next() < 0.5 {
                    (span.t(i, dt), span.t(j, dt))
                } else {
                    (span.t(i, dt) - next() * dt, span.t(j, dt) + next() * dt)
                };
                let mut out = Vec::new();
                push_range(&mut out, 0, &span, dt, ta, tb);
                let inside: Vec<u32> = (0..count as u32)
                    .filter(|&k| (ta..=tb).contains(&span.t(k as usize, dt)))
                    .collect();
                let (Some(&lo), Some(&hi)) = (inside.first(), inside.last()) else {
                    continue;
                };
                assert_eq!(out.len(), 1, "dt {dt}, [{ta}, {tb}]");
                let r = &out[0];
                assert!(r.start <= lo && hi < r.end, "{r:?} misses {lo}..={hi}");
                assert!(
                    lo - r.start <= 2 && r.end - 1 - hi <= 2,
                    "{r:?} for {lo}..={hi}"
                );
            }
        }
    }

    #[test]
    fn intervals_merge() {
        let mut v = vec![(5.0, 6.0), (1.0, 2.0), (1.5, 3.0), (6.0, 7.0), (9.0, 9.5)];
        merge_intervals(&mut v);
        assert_eq!(v, vec![(1.0, 3.0), (5.0, 7.0), (9.0, 9.5)]);
    }
}
