//! Interleaved measurement of render variants: each variant keeps its own [`Renderer`]
//! (so alternating options never rebuilds another variant's structures), variants that
//! fail (an engine not built, say) become "not available" rows instead of errors.

use std::time::Instant;

use volcast::frame::Frame;
use volcast::options::{EngineKind, RenderOptions, TableLookup};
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
    /// CPU time the process spent during the frame, all threads together, in ms. Unlike
    /// the wall clock it hardly grows when other programs compete for the cores.
    pub cpu_ms: Option<f64>,
    pub stats: Stats,
}

/// CPU time consumed by this process so far (all threads), in ms; `None` where the
/// clock is unavailable.
pub fn process_cpu_ms() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec through a valid pointer.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
        (rc == 0).then_some(ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6)
    }
    #[cfg(not(unix))]
    {
        None
    }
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

    /// Bytes of the bins' boxes the renderer keeps between frames (streaming engine).
    pub fn bin_box_bytes(&self) -> u64 {
        self.renderer.bin_box_bytes() as u64
    }

    /// Renders once and times it; on error marks the slot unavailable.
    pub fn render(&mut self, scene: &Scene, camera: &Camera) -> Option<(Frame, Sample)> {
        if self.error.is_some() {
            return None;
        }
        let c0 = process_cpu_ms();
        let t0 = Instant::now();
        match self.renderer.render(scene, camera, &self.variant.options) {
            Ok((frame, stats)) => {
                let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
                let cpu_ms = process_cpu_ms().zip(c0).map(|(a, b)| a - b);
                Some((
                    frame,
                    Sample {
                        wall_ms,
                        cpu_ms,
                        stats,
                    },
                ))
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
    if o.engine == EngineKind::Reference {
        return "reference: f64, every sample, no skipping, no early termination".into();
    }
    let et = match o.early_termination {
        Some(t) => format!("ET {t}"),
        None => "ET off".into(),
    };
    let pipeline = match o.engine {
        EngineKind::Streaming => format!(" {:?} pipeline", o.pipeline).to_lowercase(),
        _ => String::new(),
    };
    format!(
        "{} k={} refine={} blocks={}{} {} prefetch={} {} tile={} leaf={} lookup={}{}",
        o.engine.name(),
        o.k,
        o.refine,
        o.block_mask,
        if o.block_mask && o.sub_blocks {
            "(2³)"
        } else {
            ""
        },
        // The kernel reads the volume as stored (rows, or bricks when stored bricked)
        // unless a bricked copy is asked for.
        if o.bricked {
            format!("bricked-copy({})", o.brick_size)
        } else {
            "as-stored".into()
        },
        o.prefetch,
        et,
        o.tile_size,
        o.leaf_size,
        match o.table_lookup {
            TableLookup::Nearest => "nearest",
            TableLookup::Linear => "linear",
        },
        pipeline,
    )
}

/// Image quality of a frame against the reference, over a black background.
pub fn psnr_db(frame: &Frame, reference: &Frame) -> f64 {
    let a = frame.to_rgba8(Some([0.0; 3]));
    let b = reference.to_rgba8(Some([0.0; 3]));
    volcast::metrics::compare_rgba8(&a, &b, frame.width(), frame.height()).psnr_db
}

#[cfg(test)]
mod tests {
    #[test]
    fn process_cpu_time_advances_with_work() {
        let Some(a) = super::process_cpu_ms() else {
            return;
        };
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(x);
        let b = super::process_cpu_ms().unwrap();
        assert!(b > a, "{a} -> {b}");
    }
}
