//! `volcast render`: one image of one volume.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use volcast::scene::{Clip, ClipPlane};
use volcast::{Camera, Lighting, Mode, Renderer, Scene};

use crate::args::{default_tf_for, parse_color, CameraArgs, EngineArgs, VolumeArgs, DEFAULT_INPUT};

/// What to render and how: shared by `render` and `orbit`.
#[derive(Args, Debug)]
pub struct SceneArgs {
    /// A volume file, or builtin:shepp-logan[:N] / builtin:marschner-lobb[:N].
    /// Default: the built-in Shepp–Logan phantom.
    pub input: Option<String>,
    #[command(flatten)]
    pub volume: VolumeArgs,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Transfer function: a preset name (`volcast tf list`) or a JSON file.
    /// Default: the preset named after the file (foot, engine, …), else grayscale.
    #[arg(long, conflicts_with = "window")]
    pub tf: Option<String>,
    /// Grayscale window CENTER,WIDTH in data units (e.g. 40,400 for CT soft tissue),
    /// for quick looks; replaces --tf.
    #[arg(long, value_name = "C,W", allow_hyphen_values = true)]
    pub window: Option<String>,
    /// Distance between samples, in voxels (of the smallest spacing).
    #[arg(long, default_value_t = 1.0)]
    pub step: f64,
    /// Gradient (Blinn–Phong) shading with a head light.
    #[arg(long)]
    pub shading: bool,
    /// dvr (compositing), mip / minip (maximum / minimum intensity projection),
    /// average (mean along the ray), or iso:VALUE (the surface where the data reaches VALUE).
    #[arg(long, default_value = "dvr", allow_hyphen_values = true)]
    pub mode: String,
    /// Crop box in voxel indices, X0:X1,Y0:Y1,Z0:Z1 (inclusive).
    #[arg(long, value_name = "X0:X1,Y0:Y1,Z0:Z1")]
    pub crop: Option<String>,
    /// Clipping plane NX,NY,NZ[,S]: cuts away the side the normal (world axes) points to,
    /// through the volume's centre moved S bounding radii along the normal (S in -1..1).
    #[arg(long, value_name = "NX,NY,NZ[,S]", allow_hyphen_values = true)]
    pub clip: Option<String>,
    /// Background: black, white, gray, #rrggbb, r,g,b or transparent.
    #[arg(long, default_value = "black")]
    pub background: String,
    #[command(flatten)]
    pub engine: EngineArgs,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output PNG.
    #[arg(short, long, default_value = "volcast.png")]
    pub output: PathBuf,
    /// Print the frame's statistics.
    #[arg(long)]
    pub stats: bool,
    /// Write the frame's statistics as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Everything `render` needs, checked before any work starts.
pub struct Job {
    pub scene: Scene,
    pub camera: Camera,
    /// The view the camera was made from (`orbit` turns it).
    pub orbit: volcast::camera::Orbit,
    pub options: volcast::RenderOptions,
    pub background: Option<[f32; 3]>,
}

/// Validates the flags and loads the volume: every bad input fails here, before any
/// rendering and before any file is written.
pub fn prepare(a: &SceneArgs) -> Result<Job> {
    let input = a.input.clone().unwrap_or_else(|| DEFAULT_INPUT.to_string());
    let (w, h) = a.camera.size()?;
    let orbit = a.camera.orbit()?;
    let mode = Mode::parse(&a.mode).with_context(|| {
        format!(
            "--mode '{}' is unknown; use dvr, mip, minip, average or iso:VALUE",
            a.mode
        )
    })?;
    if !(a.step.is_finite() && a.step >= volcast::scene::MIN_STEP_VOXELS && a.step <= 100.0) {
        bail!(
            "--step {} must be a number of voxels between 0.001 and 100",
            a.step
        );
    }
    let background = parse_color(&a.background)?;
    let options = a.engine.options()?;
    let tf = match &a.window {
        Some(w) => parse_window(w)?,
        None => {
            let spec =
                a.tf.clone()
                    .unwrap_or_else(|| default_tf_for(&input).to_string());
            volcast_io::load_transfer_function(&spec)?
        }
    };
    let loaded = a.volume.load(&input)?;
    let volume = Arc::new(a.engine.store(loaded.volume, &input)?);
    let camera = Camera::orbit(&volume, &orbit, w, h)?;
    let mut scene = Scene::new(volume, tf);
    scene.mode = mode;
    scene.step_voxels = a.step;
    scene.lighting = a.shading.then(Lighting::default);
    scene.clip = Clip {
        crop: a.crop.as_deref().map(parse_crop).transpose()?,
        plane: a
            .clip
            .as_deref()
            .map(|c| parse_clip(c, &scene.volume))
            .transpose()?,
    };
    Ok(Job {
        scene,
        camera,
        orbit,
        options,
        background,
    })
}

fn parse_crop(s: &str) -> Result<[[f64; 2]; 3]> {
    let bad = || anyhow::anyhow!("--crop '{s}' must look like 0:127,20:200,0:99");
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut out = [[0.0; 2]; 3];
    for (axis, p) in parts.iter().enumerate() {
        let (a, b) = p.split_once(':').ok_or_else(bad)?;
        let (a, b) = (
            a.trim().parse::<f64>().map_err(|_| bad())?,
            b.trim().parse::<f64>().map_err(|_| bad())?,
        );
        if !(a.is_finite() && b.is_finite() && a <= b) {
            bail!("--crop '{s}': each range needs finite numbers with lo <= hi");
        }
        out[axis] = [a, b];
    }
    Ok(out)
}

fn parse_clip(s: &str, volume: &volcast::Volume) -> Result<ClipPlane> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--clip '{s}' must be NX,NY,NZ or NX,NY,NZ,S"))?;
    if !(v.len() == 3 || v.len() == 4) || v.iter().any(|x| !x.is_finite()) {
        bail!("--clip '{s}' must be three or four finite numbers NX,NY,NZ[,S]");
    }
    let n = volcast::math::Vec3::new(v[0], v[1], v[2]);
    if n.length() < 1e-12 {
        bail!("--clip '{s}': the normal must not be zero");
    }
    let shift = v.get(3).copied().unwrap_or(0.0) * volume.bounding_radius();
    let point = volume.world_center() + n.normalized() * shift;
    Ok(ClipPlane {
        point: point.to_array(),
        normal: n.to_array(),
    })
}

fn parse_window(s: &str) -> Result<volcast::TransferFunction> {
    let parsed = s
        .split_once(',')
        .and_then(|(c, w)| Some((c.trim().parse::<f64>().ok()?, w.trim().parse::<f64>().ok()?)));
    let Some((c, w)) = parsed else {
        bail!("--window '{s}' must be CENTER,WIDTH, e.g. 40,400");
    };
    volcast::presets::window(c, w).with_context(|| format!("--window '{s}'"))
}

/// A progress bar that appears only on a terminal and only once a render takes longer
/// than a moment.
pub fn lazy_progress_bar() -> (volcast::render::ProgressFn, Arc<Mutex<Option<ProgressBar>>>) {
    let start = Instant::now();
    let slot: Arc<Mutex<Option<ProgressBar>>> = Arc::new(Mutex::new(None));
    let bar_slot = slot.clone();
    let f = move |done: u64, total: u64| {
        if start.elapsed() < Duration::from_millis(400) || done >= total {
            if done >= total {
                if let Some(b) = bar_slot.lock().expect("bar lock").as_ref() {
                    b.set_position(done.max(b.position()));
                }
            }
            return;
        }
        let mut guard = bar_slot.lock().expect("bar lock");
        let bar = guard.get_or_insert_with(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template("rendering {bar:40} {pos}/{len} tiles  {eta} left")
                    .expect("valid template"),
            );
            b
        });
        // Workers report concurrently, so a count can arrive after a larger one.
        bar.set_position(done.max(bar.position()));
    };
    (Arc::new(f), slot)
}

pub fn run(a: RenderArgs) -> Result<i32> {
    let job = prepare(&a.scene)?;
    let mut renderer = Renderer::new();
    let (progress, bar) = lazy_progress_bar();
    renderer.set_progress(Some(progress));
    let (frame, stats) = renderer.render(&job.scene, &job.camera, &job.options)?;
    if let Some(b) = bar.lock().expect("bar lock").take() {
        b.finish_and_clear();
    }
    volcast_io::write_png(&a.output, &frame, job.background)?;
    if a.stats {
        print_stats(&stats);
    }
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&stats)?;
        write_atomic(path, text.as_bytes())?;
    }
    println!(
        "wrote {} ({}x{}, {} engine, {:.1} ms)",
        a.output.display(),
        frame.width(),
        frame.height(),
        stats.engine,
        stats.frame_ms
    );
    Ok(0)
}

/// Writes a small file through a temporary in the same folder, then renames it.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let tmp = dir.join(format!(
        ".{}.tmp",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("out")
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}

fn print_stats(s: &volcast::Stats) {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "engine            {} ({} threads, simd {})",
        s.engine, s.threads, s.simd
    );
    println!("image             {}x{}", s.width, s.height);
    println!("frame             {:.2} ms", s.frame_ms);
    println!("producer busy ms  {}", list(&s.producer_busy_ms));
    println!("consumer busy ms  {}", list(&s.consumer_busy_ms));
    println!("consumer wait ms  {}", list(&s.consumer_wait_ms));
    println!("rays traversed    {}", s.rays_traversed);
    println!("footprints        {}", s.footprints);
    println!("segments          {}", s.segments);
    println!("samples evaluated {}", s.samples_evaluated);
    println!("skipped by hash   {}", s.samples_skipped_by_hash);
    println!("skipped by blocks {}", s.samples_skipped_by_blocks);
    println!("ended early       {}", s.rays_terminated_early);
    println!(
        "load balance      {:.1} % stddev",
        s.load_balance_stddev_pct
    );
    println!(
        "k used            {} (Proposition 1 fallbacks: {})",
        s.k_used, s.proposition1_fallbacks
    );
}
