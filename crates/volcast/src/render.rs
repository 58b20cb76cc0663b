//! The one public entry point: [`Renderer::render`].

use std::sync::Arc;

use crate::camera::Camera;
use crate::engine;
use crate::frame::Frame;
use crate::options::{EngineKind, RenderOptions};
use crate::scene::Scene;
use crate::stats::Stats;
use crate::VolcastError;

/// Callback after each finished unit of work: (done, total).
pub type ProgressFn = Arc<dyn Fn(u64, u64) + Send + Sync>;

/// Renders scenes; keeps thread pools (and, for the fast engines, acceleration
/// structures) between calls so a new view of the same volume costs only the frame.
#[derive(Default)]
pub struct Renderer {
    pool: Option<(usize, rayon::ThreadPool)>,
    progress: Option<ProgressFn>,
}

impl Renderer {
    pub fn new() -> Renderer {
        Renderer::default()
    }

    /// Reports progress of the following renders.
    pub fn set_progress(&mut self, progress: Option<ProgressFn>) {
        self.progress = progress;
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
                .map_err(|e| VolcastError::InvalidOption(format!("cannot start {n} threads: {e}")))?;
            self.pool = Some((n, pool));
        }
        Ok(&self.pool.as_ref().expect("just set").1)
    }

    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        options: &RenderOptions,
    ) -> Result<(Frame, Stats), VolcastError> {
        scene.validate()?;
        options.validate()?;
        let progress = self.progress.clone();
        let pool = self.pool(options.threads)?;
        match options.engine {
            EngineKind::Reference => Ok(pool.install(|| {
                engine::reference::render(scene, camera, progress.as_deref().map(|p| p as _))
            })),
            other => Err(VolcastError::InvalidOption(format!(
                "engine '{}' is not built yet; use --engine reference",
                other.name()
            ))),
        }
    }
}
