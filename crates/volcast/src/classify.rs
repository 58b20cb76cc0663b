//! Classification: a data value to colour and step-corrected opacity.
//!
//! The table is the baked transfer function with each entry's opacity corrected for the
//! engine's step, `α' = 1 − (1 − α)^(Δt/Δt₀)`, then interpolated linearly. Every engine
//! uses this same table, so they agree on what a sample is worth.

use crate::transfer::{lerp_entries, BakedLut, TransferFunction, LUT_SIZE};

#[derive(Debug, Clone)]
pub struct ClassificationTable {
    pub lo: f64,
    pub hi: f64,
    /// Straight RGB and step-corrected opacity, per table entry.
    pub entries: Vec<[f64; 4]>,
    /// The same entries in single precision, for the fast engines.
    pub entries_f32: Vec<[f32; 4]>,
    /// The uncorrected table (MIP and friends classify one value, not a step).
    pub base: BakedLut,
}

/// `α' = 1 − (1 − α)^ratio`, the opacity of a step `ratio` times the reference step.
pub fn correct_opacity(alpha: f64, ratio: f64) -> f64 {
    if alpha >= 1.0 {
        1.0
    } else {
        1.0 - (1.0 - alpha.max(0.0)).powf(ratio)
    }
}

impl ClassificationTable {
    /// `step_ratio` is the engine's step over the reference step (one unit voxel).
    pub fn new(tf: &TransferFunction, range: (f64, f64), step_ratio: f64) -> ClassificationTable {
        let base = tf.bake(range);
        let entries: Vec<[f64; 4]> = base
            .entries
            .iter()
            .map(|e| [e[0], e[1], e[2], correct_opacity(e[3], step_ratio)])
            .collect();
        let entries_f32 = entries
            .iter()
            .map(|e| [e[0] as f32, e[1] as f32, e[2] as f32, e[3] as f32])
            .collect();
        debug_assert_eq!(entries.len(), LUT_SIZE);
        ClassificationTable {
            lo: base.lo,
            hi: base.hi,
            entries,
            entries_f32,
            base,
        }
    }

    /// Table position of a value (clamped).
    #[inline]
    pub fn position(&self, value: f64) -> f64 {
        self.base.position(value)
    }

    /// Straight RGB and corrected opacity at a value.
    #[inline]
    pub fn classify(&self, value: f64) -> [f64; 4] {
        lerp_entries(&self.entries, self.position(value))
    }

    /// The premultiplied pixel of a single classified value, as the projection modes
    /// (MIP, MinIP, average) show it: the uncorrected table, no step. `None` — a ray with
    /// no samples — is transparent.
    pub fn projected_pixel(&self, value: Option<f64>) -> [f32; 4] {
        let Some(v) = value else { return [0.0; 4] };
        let c = self.base.lookup(v);
        [
            (c[0] * c[3]) as f32,
            (c[1] * c[3]) as f32,
            (c[2] * c[3]) as f32,
            c[3] as f32,
        ]
    }

    /// Scale that maps a value to a table position: `(value - lo) * scale`.
    pub fn scale(&self) -> f64 {
        (LUT_SIZE - 1) as f64 / (self.hi - self.lo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_half_steps_compose_to_one_full_step() {
        for alpha in [0.0, 0.1, 0.5, 0.9, 0.999] {
            let half = correct_opacity(alpha, 0.5);
            let two_halves = 1.0 - (1.0 - half) * (1.0 - half);
            assert!((two_halves - alpha).abs() < 1e-12, "{alpha}");
            let quarter = correct_opacity(alpha, 0.25);
            assert!((1.0 - (1.0 - quarter).powi(4) - alpha).abs() < 1e-12);
        }
        assert_eq!(correct_opacity(1.0, 0.3), 1.0);
        assert_eq!(correct_opacity(0.4, 1.0), 0.4);
    }
}
