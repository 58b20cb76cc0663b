//! `volcast orbit`: a turntable — N views around the volume as a PNG sequence and an
//! animated PNG.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use volcast::{Camera, Renderer};

use crate::animation::write_apng;
use crate::cmd_render::{prepare, SceneArgs};

#[derive(Args, Debug)]
pub struct OrbitArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Number of views over one full turn.
    #[arg(long, default_value_t = 36)]
    pub frames: u32,
    /// Folder for the PNG sequence (frame_0000.png, …); created if missing.
    #[arg(long, default_value = "orbit")]
    pub out_dir: PathBuf,
    /// The animated PNG (APNG), written inside --out-dir unless a path is given.
    #[arg(short, long, default_value = "turntable.png")]
    pub output: PathBuf,
    /// Frames per second of the animation.
    #[arg(long, default_value_t = 12)]
    pub fps: u16,
}

/// Most frames one turntable may have.
const MAX_FRAMES: u32 = 3600;

pub fn run(a: OrbitArgs) -> Result<i32> {
    if a.frames == 0 || a.frames > MAX_FRAMES {
        bail!("--frames {} must be between 1 and {MAX_FRAMES}", a.frames);
    }
    if a.fps == 0 {
        bail!("--fps must be at least 1");
    }
    let job = prepare(&a.scene)?;
    std::fs::create_dir_all(&a.out_dir)
        .with_context(|| format!("{}: cannot create the folder", a.out_dir.display()))?;
    let bar = ProgressBar::with_draw_target(Some(a.frames as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("orbit {bar:40} {pos}/{len} frames  {eta} left")
            .expect("valid template"),
    );
    let mut renderer = Renderer::new();
    let mut frames = Vec::with_capacity(a.frames as usize);
    let (w, h) = (job.camera.width(), job.camera.height());
    for i in 0..a.frames {
        let mut orbit = job.orbit;
        orbit.azimuth_deg += 360.0 * i as f64 / a.frames as f64;
        let camera = Camera::orbit(&job.scene.volume, &orbit, w, h)?;
        let (frame, _) = renderer.render(&job.scene, &camera, &job.options)?;
        let path = a.out_dir.join(format!("frame_{i:04}.png"));
        volcast_io::write_png(&path, &frame, job.background)?;
        frames.push(frame.to_rgba8(job.background));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let anim =
        if a.output.is_absolute() || a.output.parent().is_some_and(|p| !p.as_os_str().is_empty()) {
            a.output.clone()
        } else {
            a.out_dir.join(&a.output)
        };
    write_apng(&anim, w, h, &frames, a.fps)?;
    println!(
        "wrote {} frames to {} and the animation {}",
        a.frames,
        a.out_dir.display(),
        anim.display()
    );
    Ok(0)
}
