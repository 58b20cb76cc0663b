//! Progressive refinement: how large a preview may be to fit the frame-time budget.
//!
//! The cost model is the simplest that follows the work: render time proportional to
//! pixels × samples per ray, i.e. to `pixels / step`. The constant is learned from every
//! frame rendered (an exponential moving average), so it follows the engine, the view and
//! the transfer function as they change.

/// Smallest preview scale (of each side).
pub const MIN_SCALE: f64 = 0.125;
/// Largest factor a preview may enlarge the step by, when the smallest scale is not enough.
pub const MAX_STEP_FACTOR: f64 = 4.0;
/// Weight of the newest frame in the moving average.
const EMA_WEIGHT: f64 = 0.3;

/// What to render before (or instead of) the full-quality frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preview {
    pub width: u32,
    pub height: u32,
    pub step: f64,
}

#[derive(Debug, Clone, Default)]
pub struct Planner {
    /// Milliseconds per (pixel / step-in-voxels).
    cost: Option<f64>,
}

impl Planner {
    pub fn new() -> Planner {
        Planner::default()
    }

    /// The learned cost, if any frame was measured.
    pub fn cost(&self) -> Option<f64> {
        self.cost
    }

    /// Learns from a rendered frame.
    pub fn observe(&mut self, width: u32, height: u32, step: f64, render_ms: f64) {
        let px = width as f64 * height as f64;
        if !(render_ms.is_finite() && render_ms >= 0.0 && px > 0.0 && step > 0.0) {
            return;
        }
        let c = render_ms * step / px;
        self.cost = Some(match self.cost {
            None => c,
            Some(old) => old + EMA_WEIGHT * (c - old),
        });
    }

    /// Predicted render time of `width × height` at `step`.
    pub fn predict_ms(&self, width: u32, height: u32, step: f64) -> Option<f64> {
        self.cost.map(|c| c * width as f64 * height as f64 / step)
    }

    /// The preview to render first, or `None` when the full frame fits the budget.
    /// Without any measurement yet, a quarter-size preview is rendered (it also measures).
    pub fn preview(
        &self,
        width: u32,
        height: u32,
        step: f64,
        max_step: f64,
        budget_ms: f64,
    ) -> Option<Preview> {
        let scaled = |s: f64, step: f64| Preview {
            width: ((width as f64 * s).round() as u32).max(1),
            height: ((height as f64 * s).round() as u32).max(1),
            step,
        };
        let Some(full) = self.predict_ms(width, height, step) else {
            return Some(scaled(0.25, step));
        };
        if full <= budget_ms {
            return None;
        }
        let s = (budget_ms / full).sqrt();
        if s >= MIN_SCALE {
            return Some(scaled(s, step));
        }
        // Even the smallest preview is over budget: enlarge the step as well.
        let at_min = full * MIN_SCALE * MIN_SCALE;
        let factor = (at_min / budget_ms).clamp(1.0, MAX_STEP_FACTOR);
        Some(scaled(MIN_SCALE, (step * factor).min(max_step.max(step))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_preview_is_a_quarter_and_learning_fits_the_budget() {
        let mut p = Planner::new();
        assert_eq!(
            p.preview(256, 128, 1.0, 16.0, 50.0),
            Some(Preview {
                width: 64,
                height: 32,
                step: 1.0
            })
        );
        // 64×32 at step 1 took 20 ms: 256×256 would take 640 ms, so the preview is
        // scaled by sqrt(50/640) per side.
        p.observe(64, 32, 1.0, 20.0);
        assert!((p.predict_ms(256, 256, 1.0).unwrap() - 640.0).abs() < 1e-9);
        let pv = p.preview(256, 256, 1.0, 16.0, 50.0).unwrap();
        let s = (50.0f64 / 640.0).sqrt();
        assert_eq!(pv.width, (256.0 * s).round() as u32);
        assert_eq!(pv.step, 1.0);
        assert!(p.predict_ms(pv.width, pv.height, pv.step).unwrap() <= 51.0);
        // A frame within budget needs no preview.
        assert_eq!(p.preview(32, 32, 1.0, 16.0, 50.0), None);
    }

    #[test]
    fn very_slow_frames_also_enlarge_the_step() {
        let mut p = Planner::new();
        p.observe(100, 100, 1.0, 10_000.0); // 1 ms per pixel
        let pv = p.preview(512, 512, 1.0, 16.0, 50.0).unwrap();
        assert_eq!((pv.width, pv.height), (64, 64));
        assert_eq!(pv.step, MAX_STEP_FACTOR);
        // The step never passes the limit.
        assert!(p.preview(512, 512, 8.0, 10.0, 50.0).unwrap().step <= 10.0);
    }

    #[test]
    fn nonsense_measurements_are_ignored() {
        let mut p = Planner::new();
        p.observe(0, 10, 1.0, 5.0);
        p.observe(10, 10, 1.0, f64::NAN);
        assert_eq!(p.cost(), None);
    }
}
