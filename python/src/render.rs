//! `volcast.render` and `volcast.Renderer`: the core `Renderer` behind the GIL-free call.
//!
//! Defaults mirror `volcast render` exactly (512×512, the orbit defaults, the preset the
//! CLI picks, step 1 voxel, no shading, DVR, black background, the core's default
//! `RenderOptions`), so the same view gives the same pixels from Python and the CLI.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use volcast::options::{Assignment, Emptiness, Gathers, Pipeline, SimdChoice, TableLookup};
use volcast::{EngineKind, Lighting, Mode, RenderOptions, Renderer, Scene, Volume, VoxelData};

use crate::camera::PyCamera;
use crate::errors;
use crate::image::{Background, PyImage};
use crate::transfer;
use crate::volume::PyVolume;

/// The engine used when none is named: the streaming engine when this build of the core
/// renders with it, else the core's default (`RenderOptions::default()`, which the CLI
/// uses). Decided once, by rendering a 4³ volume at 16×16.
pub fn default_engine() -> EngineKind {
    static ENGINE: OnceLock<EngineKind> = OnceLock::new();
    *ENGINE.get_or_init(|| {
        let probe = || -> Result<(), volcast::VolcastError> {
            let v = Arc::new(Volume::new([4, 4, 4], VoxelData::U8((0..64).collect()))?);
            let cam = volcast::Camera::orbit(&v, &Default::default(), 16, 16)?;
            let scene = Scene::new(v, volcast::presets::preset("grayscale")?);
            let options = RenderOptions {
                engine: EngineKind::Streaming,
                threads: Some(1),
                ..RenderOptions::default()
            };
            Renderer::new().render(&scene, &cam, &options).map(|_| ())
        };
        match probe() {
            Ok(()) => EngineKind::Streaming,
            Err(_) => RenderOptions::default().engine,
        }
    })
}

/// `RenderOptions::default()` with the default engine.
pub fn default_options() -> RenderOptions {
    RenderOptions {
        engine: default_engine(),
        ..RenderOptions::default()
    }
}

/// Engine keyword arguments and the `RenderOptions` field each sets.
pub const OPTION_NAMES: &[&str] = &[
    "early_termination",
    "tile_size",
    "k",
    "refine",
    "block_mask",
    "sub_blocks",
    "leaf_boxes",
    "merged_leaves",
    "huge_pages",
    "block_trust",
    "hash_bits",
    "hash_seed",
    "leaf_size",
    "layout",
    "bricked",
    "brick_size",
    "prefetch",
    "assignment",
    "pipeline",
    "producers",
    "simd",
    "gathers",
    "table_lookup",
    "emptiness",
];

fn get<'py, T: FromPyObjectOwned<'py>>(
    key: &str,
    v: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<T> {
    v.extract::<T>()
        .map_err(|_| PyTypeError::new_err(format!("{key} must be {what}; got {}", type_name(v))))
}

fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

fn get_str(key: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    get::<String>(key, v, "a string")
}

/// Applies one engine keyword argument to `o`.
fn set_option(o: &mut RenderOptions, key: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    // A bool is an int in Python: refuse it where a count is expected.
    let uint = |what: &str| -> PyResult<u64> {
        if v.is_instance_of::<pyo3::types::PyBool>() {
            return Err(PyTypeError::new_err(format!(
                "{key} must be {what}; got bool"
            )));
        }
        let i: i64 = get(key, v, what)?;
        u64::try_from(i).map_err(|_| errors::value(format!("{key} {i} must not be negative")))
    };
    let to_u32 = |n: u64| -> PyResult<u32> {
        u32::try_from(n).map_err(|_| errors::value(format!("{key} {n} is too large")))
    };
    match key {
        "early_termination" => {
            o.early_termination = if v.is_none() {
                None
            } else if v.is_instance_of::<pyo3::types::PyBool>() {
                // False switches it off; True keeps the default threshold.
                if v.extract::<bool>()? {
                    RenderOptions::default().early_termination
                } else {
                    None
                }
            } else if let Ok(s) = v.extract::<String>() {
                if s == "off" {
                    None
                } else {
                    return Err(errors::value(format!(
                        "early_termination '{s}' must be a number in (0, 1], None or \"off\""
                    )));
                }
            } else {
                Some(get::<f64>(key, v, "a number in (0, 1] or None")?)
            }
        }
        "tile_size" => o.tile_size = to_u32(uint("an integer")?)?,
        "k" => o.k = to_u32(uint("an integer")?)?,
        "refine" => o.refine = get(key, v, "True or False")?,
        "block_mask" => o.block_mask = get(key, v, "True or False")?,
        "sub_blocks" => o.sub_blocks = get(key, v, "True or False")?,
        "leaf_boxes" => o.leaf_boxes = get(key, v, "True or False")?,
        "merged_leaves" => o.merged_leaves = get(key, v, "True or False")?,
        "huge_pages" => o.huge_pages = get(key, v, "True or False")?,
        "block_trust" => o.block_trust = get(key, v, "True or False")?,
        "hash_bits" => o.hash_bits = to_u32(uint("an integer")?)?,
        "hash_seed" => o.hash_seed = uint("an integer")?,
        "leaf_size" => o.leaf_size = uint("an integer")? as usize,
        "layout" => {
            o.bricked = match get_str(key, v)?.as_str() {
                "bricked" => true,
                "linear" => false,
                s => {
                    return Err(errors::value(format!(
                        "layout '{s}' must be \"bricked\" or \"linear\""
                    )))
                }
            }
        }
        "bricked" => o.bricked = get(key, v, "True or False")?,
        "brick_size" => o.brick_size = uint("an integer")? as usize,
        "prefetch" => o.prefetch = get(key, v, "True or False")?,
        "assignment" => {
            o.assignment = match get_str(key, v)?.as_str() {
                "static" => Assignment::StaticZOrder,
                "dynamic" => Assignment::Dynamic,
                s => {
                    return Err(errors::value(format!(
                        "assignment '{s}' must be \"static\" or \"dynamic\""
                    )))
                }
            }
        }
        "pipeline" => {
            o.pipeline = match get_str(key, v)?.as_str() {
                "split" => Pipeline::Split,
                "fused" => Pipeline::Fused,
                s => {
                    return Err(errors::value(format!(
                        "pipeline '{s}' must be \"split\" or \"fused\""
                    )))
                }
            }
        }
        "producers" => o.producers = uint("an integer")? as usize,
        "gathers" => {
            let s = get_str(key, v)?;
            o.gathers = Gathers::parse(&s).ok_or_else(|| {
                errors::value(format!(
                    "gathers '{s}' must be \"auto\", \"instructions\" or \"loads\""
                ))
            })?
        }
        "table_lookup" => {
            let s = get_str(key, v)?;
            o.table_lookup = TableLookup::parse(&s).ok_or_else(|| {
                errors::value(format!(
                    "table_lookup '{s}' must be \"nearest\" or \"linear\""
                ))
            })?
        }
        "simd" => {
            o.simd = match get_str(key, v)?.as_str() {
                "auto" => SimdChoice::Auto,
                "scalar" => SimdChoice::Scalar,
                "avx2" => SimdChoice::Avx2,
                "avx512" => SimdChoice::Avx512,
                s => {
                    return Err(errors::value(format!(
                        "simd '{s}' must be \"auto\", \"scalar\", \"avx2\" or \"avx512\""
                    )))
                }
            }
        }
        "emptiness" => {
            o.emptiness = if let Ok(n) = v.extract::<i64>() {
                Emptiness::RawBelow(n)
            } else {
                let s = get_str(key, v)?;
                if s == "opacity" {
                    Emptiness::Opacity
                } else if let Some(n) = s.strip_prefix("raw:").and_then(|n| n.parse().ok()) {
                    Emptiness::RawBelow(n)
                } else {
                    return Err(errors::value(format!(
                        "emptiness '{s}' must be \"opacity\", \"raw:N\" or an integer N"
                    )));
                }
            }
        }
        _ => {
            return Err(PyTypeError::new_err(format!(
                "unexpected keyword argument '{key}'; engine options are: {}",
                OPTION_NAMES.join(", ")
            )))
        }
    }
    Ok(())
}

/// `RenderOptions` from `base` with `engine`, `threads` and the keyword arguments applied.
fn options_from(
    base: &RenderOptions,
    engine: Option<&str>,
    threads: Option<usize>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<RenderOptions> {
    let mut o = base.clone();
    if let Some(e) = engine {
        o.engine = EngineKind::parse(e).ok_or_else(|| {
            errors::value(format!(
                "engine '{e}' is unknown; use \"reference\", \"conventional\" or \"streaming\""
            ))
        })?;
    }
    if threads.is_some() {
        o.threads = threads;
    }
    if let Some(kw) = kwargs {
        for (k, v) in kw.iter() {
            let k: String = k.extract()?;
            set_option(&mut o, &k, &v)?;
        }
    }
    o.validate().map_err(errors::core)?;
    Ok(o)
}

/// A `shading=` argument: False / None (off), True (the CLI's `--shading`), or a dict of
/// `Lighting` fields.
#[derive(Clone, Copy)]
pub struct Shading(pub Option<Lighting>);

impl<'a, 'py> FromPyObject<'a, 'py> for Shading {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        Ok(Shading(lighting_from(&obj.to_owned())?))
    }
}

fn lighting_from(shading: &Bound<'_, PyAny>) -> PyResult<Option<Lighting>> {
    if shading.is_none() {
        return Ok(None);
    }
    if let Ok(b) = shading.extract::<bool>() {
        return Ok(b.then(Lighting::default));
    }
    let Ok(d) = shading.cast::<PyDict>() else {
        return Err(PyTypeError::new_err(
            "shading must be True, False or a dict with ambient, diffuse, specular, shininess",
        ));
    };
    let mut l = Lighting::default();
    for (k, v) in d.iter() {
        let k: String = k.extract()?;
        let x: f64 = get(&k, &v, "a number")?;
        if !x.is_finite() || x < 0.0 {
            return Err(errors::value(format!(
                "shading {k} {x} must be finite and not negative"
            )));
        }
        match k.as_str() {
            "ambient" => l.ambient = x,
            "diffuse" => l.diffuse = x,
            "specular" => l.specular = x,
            "shininess" => l.shininess = x,
            _ => {
                return Err(PyTypeError::new_err(format!(
                    "shading has no parameter '{k}'; use ambient, diffuse, specular, shininess"
                )))
            }
        }
    }
    Ok(Some(l))
}

/// Everything one render call asks for, checked before the GIL is released.
#[allow(clippy::too_many_arguments)]
fn prepare(
    volume: &PyVolume,
    camera: Option<&PyCamera>,
    tf: Option<&Bound<'_, PyAny>>,
    size: (u32, u32),
    mode: &str,
    step: f64,
    shading: Shading,
) -> PyResult<(Scene, volcast::Camera)> {
    let (w, h) = size;
    let max = volcast::camera::MAX_IMAGE_SIDE;
    if w == 0 || h == 0 || w > max || h > max {
        return Err(errors::value(format!(
            "size ({w}, {h}): each side must be between 1 and {max}"
        )));
    }
    let mode = Mode::parse(mode).ok_or_else(|| {
        errors::value(format!("mode '{mode}' is unknown; use \"dvr\" or \"mip\""))
    })?;
    if !(step.is_finite() && (volcast::scene::MIN_STEP_VOXELS..=100.0).contains(&step)) {
        return Err(errors::value(format!(
            "step {step} must be a number of voxels between 0.001 and 100"
        )));
    }
    let tf = transfer::resolve(tf, &volume.default_tf)?;
    let cam = match camera {
        Some(c) => c.resolve(&volume.inner, w, h)?,
        None => PyCamera::default_orbit().resolve(&volume.inner, w, h)?,
    };
    let mut scene = Scene::new(volume.inner.clone(), tf);
    scene.mode = mode;
    scene.step_voxels = step;
    scene.lighting = shading.0;
    Ok((scene, cam))
}

/// Renders many views, keeping thread pools and the engines' acceleration structures
/// between calls: a second view of the same volume costs only the frame.
#[pyclass(name = "Renderer", module = "volcast", frozen)]
pub struct PyRenderer {
    inner: Mutex<Renderer>,
    base: RenderOptions,
}

impl PyRenderer {
    #[allow(clippy::too_many_arguments)]
    fn render_impl(
        &self,
        py: Python<'_>,
        volume: &PyVolume,
        camera: Option<&PyCamera>,
        tf: Option<&Bound<'_, PyAny>>,
        size: (u32, u32),
        mode: &str,
        step: f64,
        shading: Shading,
        engine: Option<&str>,
        threads: Option<usize>,
        background: Background,
        progress: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyImage> {
        let options = options_from(&self.base, engine, threads, kwargs)?;
        let background = background.0;
        if let Some(p) = progress {
            if !p.is_callable() {
                return Err(PyTypeError::new_err(format!(
                    "progress must be a callable taking (done, total), not {}",
                    p.get_type().name()?
                )));
            }
        }
        let (scene, cam) = prepare(volume, camera, tf, size, mode, step, shading)?;
        let result = self.render_interruptibly(py, &scene, &cam, &options, progress)?;
        let (frame, stats) = result.map_err(|m| {
            if m.contains("panicked") {
                PyRuntimeError::new_err(m)
            } else {
                errors::value(m)
            }
        })?;
        Ok(PyImage {
            frame,
            stats,
            background,
        })
    }
}

impl PyRenderer {
    /// Renders on a thread of its own while this one, between short waits without the
    /// GIL, lets Python handle its signals: Ctrl-C (or a notebook's interrupt) cancels
    /// the render at its next tile and raises `KeyboardInterrupt` here, instead of
    /// waiting for a frame nobody wants. The same waits pass the tiles finished so far
    /// to `progress`, on this (the caller's) thread; an exception from it also cancels.
    fn render_interruptibly(
        &self,
        py: Python<'_>,
        scene: &Scene,
        cam: &volcast::Camera,
        options: &RenderOptions,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Result<(volcast::Frame, volcast::Stats), String>> {
        let cancel = Arc::new(AtomicBool::new(false));
        let tiles = Arc::new(Tiles::default());
        let caller = std::thread::current();
        let report = progress.is_some();
        std::thread::scope(|s| {
            let worker = s.spawn(|| {
                let out = match self.inner.lock() {
                    Err(_) => Err("a previous render panicked".to_string()),
                    Ok(mut r) => {
                        r.set_cancel(Some(cancel.clone()));
                        if report {
                            let t = tiles.clone();
                            r.set_progress(Some(Arc::new(move |done, total| {
                                t.record(done, total)
                            })));
                        }
                        let out = r.render(scene, cam, options).map_err(|e| e.to_string());
                        r.set_cancel(None);
                        r.set_progress(None);
                        out
                    }
                };
                caller.unpark();
                out
            });
            let mut reported = 0;
            let failed = loop {
                py.detach(|| {
                    if !worker.is_finished() {
                        std::thread::park_timeout(SIGNAL_POLL);
                    }
                });
                let finished = worker.is_finished();
                if let Some(p) = progress {
                    let (done, total) = tiles.get();
                    if done > reported {
                        reported = done;
                        if let Err(e) = p.call1((done, total)) {
                            break e;
                        }
                    }
                }
                if finished {
                    return Ok(worker
                        .join()
                        .unwrap_or_else(|_| Err("the render panicked".to_string())));
                }
                if let Err(e) = py.check_signals() {
                    break e;
                }
            };
            cancel.store(true, Ordering::Relaxed);
            let _ = py.detach(|| worker.join());
            Err(failed)
        })
    }
}

/// The latest progress a render reported: the most tiles done (reports from several
/// workers can arrive out of order) and the frame's tile count.
#[derive(Default)]
struct Tiles {
    done: AtomicU64,
    total: AtomicU64,
}

impl Tiles {
    fn record(&self, done: u64, total: u64) {
        self.total.store(total, Ordering::Relaxed);
        self.done.fetch_max(done, Ordering::Release);
    }

    fn get(&self) -> (u64, u64) {
        let done = self.done.load(Ordering::Acquire);
        (done, self.total.load(Ordering::Relaxed))
    }
}

/// How often a render lets Python look at its signals (and passes on its progress).
const SIGNAL_POLL: std::time::Duration = std::time::Duration::from_millis(50);

#[pymethods]
impl PyRenderer {
    /// A renderer whose engine options default to the given ones.
    #[new]
    #[pyo3(signature = (engine = None, threads = None, **options))]
    fn new(
        engine: Option<&str>,
        threads: Option<usize>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyRenderer> {
        Ok(PyRenderer {
            inner: Mutex::new(Renderer::new()),
            base: options_from(&default_options(), engine, threads, options)?,
        })
    }

    /// Renders `volume`; see `volcast.render` for the arguments.
    #[pyo3(signature = (volume, camera = None, tf = None, size = (512, 512), mode = "dvr", step = 1.0, shading = Shading(None), engine = None, threads = None, background = Background::BLACK, progress = None, **options))]
    #[allow(clippy::too_many_arguments)]
    fn render(
        &self,
        py: Python<'_>,
        volume: &Bound<'_, PyVolume>,
        camera: Option<PyRef<'_, PyCamera>>,
        tf: Option<&Bound<'_, PyAny>>,
        size: (u32, u32),
        mode: &str,
        step: f64,
        shading: Shading,
        engine: Option<&str>,
        threads: Option<usize>,
        background: Background,
        progress: Option<&Bound<'_, PyAny>>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyImage> {
        self.render_impl(
            py,
            volume.get(),
            camera.as_deref(),
            tf,
            size,
            mode,
            step,
            shading,
            engine,
            threads,
            background,
            progress,
            options,
        )
    }

    /// The engine this renderer uses unless a call names another.
    #[getter]
    fn engine(&self) -> &'static str {
        self.base.engine.name()
    }

    fn __repr__(&self) -> String {
        format!("Renderer(engine={:?})", self.base.engine.name())
    }
}

/// Renders one image with a fresh `Renderer`.
#[pyfunction]
#[pyo3(signature = (volume, camera = None, tf = None, size = (512, 512), mode = "dvr", step = 1.0, shading = Shading(None), engine = None, threads = None, background = Background::BLACK, progress = None, **options))]
#[allow(clippy::too_many_arguments)]
pub fn render(
    py: Python<'_>,
    volume: &Bound<'_, PyVolume>,
    camera: Option<PyRef<'_, PyCamera>>,
    tf: Option<&Bound<'_, PyAny>>,
    size: (u32, u32),
    mode: &str,
    step: f64,
    shading: Shading,
    engine: Option<&str>,
    threads: Option<usize>,
    background: Background,
    progress: Option<&Bound<'_, PyAny>>,
    options: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyImage> {
    let r = PyRenderer::new(None, None, None)?;
    r.render(
        py, volume, camera, tf, size, mode, step, shading, engine, threads, background, progress,
        options,
    )
}
