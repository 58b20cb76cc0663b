//! Interleaved measurement of render variants: each variant keeps its own [`Renderer`]
//! (so alternating options never rebuilds another variant's structures), variants that
//! fail (an engine not built, say) become "not available" rows instead of errors.

use std::time::Instant;

use serde::Serialize;
use volcast::frame::Frame;
use volcast::options::{EngineKind, RenderOptions};
use volcast::{Camera, Renderer, Scene, Stats};

/// One configuration being measured.
#[derive(Debug, Clone)]
pub struct Variant {
    /// Short machine name ("streaming", "no-prefetch", …).
    pub key: String,
    /// Human description for the reports.
    pub label: String,
    pub options: RenderOptions,
    /// Render once per view instead of once per repeat (the slow reference).
    pub once_per_view: bool,
}

impl Variant {
    pub fn new(key: &str, label: &str, options: RenderOptions) -> Variant {
        Variant {
            key: key.into(),
            label: label.into(),
            options,
            once_per_view: false,
        }
    }
}

/// One timed frame.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Wall-clock time around `Renderer::render`, in ms.
    pub wall_ms: f64,
    pub stats: Stats,
}

/// A variant with its renderer and whether it works.
pub struct Slot {
    pub variant: Variant,
    renderer: Renderer,
    /// Why the variant cannot run (the first error it gave), if it cannot.
    pub error: Option<String>,
}

impl Slot {
    pub fn new(variant: Variant) -> Slot {
        Slot {
            variant,
            renderer: Renderer::new(),
            error: None,
        }
    }

    pub fn available(&self) -> bool {
        self.error.is_none()
    }

    /// Renders once and times it; on error marks the slot unavailable.
    pub fn render(&mut self, scene: &Scene, camera: &Camera) -> Option<(Frame, Sample)> {
        if self.error.is_some() {
            return None;
        }
        let t0 = Instant::now();
        match self.renderer.render(scene, camera, &self.variant.options) {
            Ok((frame, stats)) => {
                let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
                Some((frame, Sample { wall_ms, stats }))
            }
            Err(e) => {
                self.error = Some(e.to_string());
                None
            }
        }
    }
}

/// Options for an engine with everything else at the defaults.
pub fn engine_options(engine: EngineKind) -> RenderOptions {
    RenderOptions {
        engine,
        ..RenderOptions::default()
    }
}

/// The compact description of options the reports print.
pub fn describe(o: &RenderOptions) -> String {
    let et = match o.early_termination {
        Some(t) => format!("ET {t}"),
        None => "ET off".into(),
    };
    format!(
        "{} k={} refine={} {} prefetch={} {} tile={} {:?}",
        o.engine.name(),
        o.k,
        o.refine,
        if o.bricked {
            format!("bricked({})", o.brick_size)
        } else {
            "linear".into()
        },
        o.prefetch,
        et,
        o.tile_size,
        o.pipeline,
    )
}

/// Image quality of a frame against the reference, over a black background.
pub fn psnr_db(frame: &Frame, reference: &Frame) -> f64 {
    let a = frame.to_rgba8(Some([0.0; 3]));
    let b = reference.to_rgba8(Some([0.0; 3]));
    volcast::metrics::compare_rgba8(&a, &b, frame.width(), frame.height()).psnr_db
}

/// PSNR for the JSON reports: `None` stands for "identical" (infinite).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Psnr(pub Option<f64>);

impl Psnr {
    pub fn from_db(db: f64) -> Psnr {
        Psnr(db.is_finite().then_some(db))
    }
}
