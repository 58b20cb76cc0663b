//! Per-frame counters and timings (DESIGN.md §4): what makes the paper's figures
//! reproducible.

use serde::Serialize;

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Stats {
    pub engine: String,
    pub simd: String,
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    /// Wall-clock time of the whole frame.
    pub frame_ms: f64,
    /// Busy time of each producer thread (streaming engine).
    pub producer_busy_ms: Vec<f64>,
    /// Busy time of each consumer / render thread.
    pub consumer_busy_ms: Vec<f64>,
    /// Time consumers spent waiting on their queues.
    pub consumer_wait_ms: Vec<f64>,
    pub rays_traversed: u64,
    pub segments: u64,
    pub samples_evaluated: u64,
    pub samples_skipped_by_hash: u64,
    /// Samples dropped by the block mask (empty 4³ blocks inside occupied leaves).
    pub samples_skipped_by_blocks: u64,
    pub rays_terminated_early: u64,
    /// Standard deviation of per-consumer busy time, in percent of its mean.
    pub load_balance_stddev_pct: f64,
    /// Frames (0 or 1 here) in which Proposition 1 failed and k was reduced.
    pub proposition1_fallbacks: u64,
    /// Whether Proposition 1 held for the requested k this frame.
    pub proposition1_holds: bool,
    /// The approximation interval actually used.
    pub k_used: u32,
    /// Subtile frusta traversed (the conservative approximation).
    pub frusta_traversed: u64,
    /// Boxes the frustum scheme projected this frame: occupied leaves, or 4³ and 2³
    /// groups of them with merged leaves.
    pub footprints: u64,
    /// "per-ray", "frustum" or "corners".
    pub approximation: String,
    /// "fused", "split (P producer(s))" or "inline".
    pub pipeline: String,
    pub leaf_size: usize,
    /// Leaves that may hold a visible sample under this frame's classification.
    pub occupied_leaves: u64,
    pub leaves: u64,
    /// A leaf's projected side in pixels on the image plane (Proposition 1's input).
    pub leaf_pixels: f64,
    /// Time spent (re)building the octree or re-classifying it this frame.
    pub setup_ms: f64,
}

/// Standard deviation of `values` as a percentage of their mean (0 when empty).
pub fn stddev_percent(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if mean <= 0.0 {
        return 0.0;
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    100.0 * var.sqrt() / mean
}

#[cfg(test)]
mod tests {
    #[test]
    fn stddev_of_known_values() {
        // Mean 2, population stddev 1 → 50 %.
        assert!((super::stddev_percent(&[1.0, 3.0]) - 50.0).abs() < 1e-12);
        assert_eq!(super::stddev_percent(&[]), 0.0);
    }
}
