//! Command-line arguments of `volcast bench` (the CLI registers [`BenchArgs`] and calls
//! [`run`]; `cargo run --release -p volcast-bench --example bench -- …` runs the same).
//! See docs/performance.md.

use std::path::PathBuf;

use crate::{datasets, paper, peer_runs, peers, scale, views};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use volcast::options::{EngineKind, Pipeline};

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub command: BenchCommand,
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// The paper's protocol: Table 2 and Figures 9-11 on this machine.
    Paper(PaperArgs),
    /// Frame time and memory as the image and the volume grow.
    Scale(ScaleArgs),
    /// volcast against VTK's ray casters (needs python3 with vtk).
    Peers(PeersArgs),
    /// Print the benchmark's viewpoints as cameras (eye, target, up, fov).
    Views(ViewsArgs),
}

fn csv<T>(s: &str, flag: &str, parse: impl Fn(&str) -> Option<T>) -> Result<Vec<T>> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            parse(p.trim())
                .ok_or_else(|| anyhow::anyhow!("{flag}: cannot understand '{}'", p.trim()))
        })
        .collect()
}

#[derive(Args, Debug)]
pub struct PaperArgs {
    /// Folder with the paper's raw files (default: shared/data/paper, searched upwards).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Number of seeded random viewpoints.
    #[arg(long)]
    pub views: Option<usize>,
    #[arg(long, default_value_t = 2008)]
    pub seed: u64,
    /// Image side in pixels.
    #[arg(long)]
    pub size: Option<u32>,
    /// Timed frames per view and variant.
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Output folder for paper.md, paper.json and the charts.
    #[arg(long, default_value = "target/volcast-bench/paper")]
    pub out: PathBuf,
    /// A smoke test in seconds: 2 views, 64² image, 1 repeat.
    #[arg(long)]
    pub quick: bool,
    #[arg(long)]
    pub threads: Option<usize>,
    /// Render unshaded (the paper's images are shaded).
    #[arg(long)]
    pub no_shading: bool,
    /// Skip the (slow) reference engine: no Figure 11 reference bar, no PSNR.
    #[arg(long)]
    pub no_reference: bool,
    /// Streaming pipeline: split (the paper's producer/consumer) or fused.
    #[arg(long)]
    pub pipeline: Option<String>,
    /// Only these datasets, comma-separated (foot, aneurism, engine, fuel-256, fuel-64).
    #[arg(long)]
    pub datasets: Option<String>,
    /// Do not draw PNG charts.
    #[arg(long)]
    pub no_charts: bool,
}

fn progress(line: &str) {
    eprintln!("{line}");
}

fn run_paper(a: PaperArgs) -> Result<i32> {
    let mut c = if a.quick {
        paper::PaperConfig::quick(a.out.clone())
    } else {
        paper::PaperConfig::full(a.out.clone())
    };
    c.data_dir = a.data;
    c.seed = a.seed;
    if let Some(v) = a.views {
        if v == 0 || v > 10_000 {
            bail!("--views {v} must be between 1 and 10000");
        }
        c.views = v;
    }
    if let Some(s) = a.size {
        if s == 0 || s > 8192 {
            bail!("--size {s} must be between 1 and 8192");
        }
        c.size = s;
    }
    if let Some(r) = a.repeats {
        if r == 0 || r > 1000 {
            bail!("--repeats {r} must be between 1 and 1000");
        }
        c.repeats = r;
    }
    c.threads = a.threads;
    c.shading = !a.no_shading;
    c.reference = !a.no_reference;
    c.charts = !a.no_charts;
    if let Some(p) = a.pipeline {
        c.pipeline = Some(match p.as_str() {
            "split" => Pipeline::Split,
            "fused" => Pipeline::Fused,
            other => bail!("--pipeline '{other}': use split or fused"),
        });
    }
    if let Some(d) = a.datasets {
        c.only = csv(&d, "--datasets", |s| Some(s.to_string()))?;
    }
    c.command = std::env::args().collect::<Vec<_>>().join(" ");
    let r = paper::run(&c, &mut progress)?;
    println!("{}", paper::markdown(&r));
    eprintln!(
        "wrote {}/paper.md, paper.json and charts",
        c.out_dir.display()
    );
    Ok(0)
}

#[derive(Args, Debug)]
pub struct ScaleArgs {
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Dataset (foot, aneurism, engine, fuel).
    #[arg(long, default_value = "aneurism")]
    pub dataset: String,
    /// Image sides, comma-separated.
    #[arg(long)]
    pub images: Option<String>,
    /// Volume cube sides, comma-separated (upsampled from the dataset).
    #[arg(long)]
    pub volumes: Option<String>,
    /// Image side for the volume sweep.
    #[arg(long)]
    pub volume_image: Option<u32>,
    #[arg(long)]
    pub views: Option<usize>,
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Engines, comma-separated (streaming, conventional, reference).
    #[arg(long)]
    pub engines: Option<String>,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, default_value = "target/volcast-bench/scale")]
    pub out: PathBuf,
    /// A smoke test: tiny sizes.
    #[arg(long)]
    pub quick: bool,
    #[arg(long)]
    pub no_charts: bool,
}

fn run_scale(a: ScaleArgs) -> Result<i32> {
    let mut c = if a.quick {
        scale::ScaleConfig::quick(a.out.clone())
    } else {
        scale::ScaleConfig::full(a.out.clone())
    };
    c.data_dir = a.data;
    c.dataset = a.dataset;
    if let Some(s) = a.images {
        c.images = csv(&s, "--images", |x| {
            x.parse().ok().filter(|&v: &u32| (1..=8192).contains(&v))
        })?;
    }
    if let Some(s) = a.volumes {
        c.volumes = csv(&s, "--volumes", |x| {
            x.parse().ok().filter(|&v: &usize| (2..=1290).contains(&v))
        })?;
    }
    if c.images.is_empty() || c.volumes.is_empty() {
        bail!("--images and --volumes need at least one size");
    }
    if let Some(v) = a.volume_image {
        c.volume_image = v.clamp(1, 8192);
    }
    if let Some(v) = a.views {
        c.views = v.clamp(1, 1000);
    }
    if let Some(r) = a.repeats {
        c.repeats = r.clamp(1, 1000);
    }
    if let Some(e) = a.engines {
        c.engines = csv(&e, "--engines", EngineKind::parse)?;
    }
    c.threads = a.threads;
    c.charts = !a.no_charts;
    c.command = std::env::args().collect::<Vec<_>>().join(" ");
    let r = scale::run(&c, &mut progress)?;
    println!("{}", scale::markdown(&r));
    eprintln!(
        "wrote {}/scale.md, scale.json and charts",
        c.out_dir.display()
    );
    Ok(0)
}

#[derive(Args, Debug)]
pub struct PeersArgs {
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[arg(long)]
    pub views: Option<usize>,
    #[arg(long, default_value_t = 2008)]
    pub seed: u64,
    /// Timed frames per view and renderer.
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Whole comparisons in a row: each run's tables go to OUT/run-I/, and
    /// OUT/summary.md gives the median and range of the ratios over the runs.
    #[arg(long, default_value_t = 1)]
    pub runs: usize,
    /// Settings, comma-separated: a (256², step 1, unshaded), b (512², step 0.5, shaded).
    #[arg(long, default_value = "a,b")]
    pub settings: String,
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// The VTK peer script (default: bench/peers/vtk_peer.py).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// VTK mappers, comma-separated: fixed, gpu.
    #[arg(long, default_value = "fixed,gpu")]
    pub mappers: String,
    /// Threads for every renderer.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// volcast's volume layout: bricks (the default: the volume stored in 64³ bricks, no
    /// second copy), linear (row order, as loaded) or bricked (row order plus a copy in
    /// 32³ bricks on huge pages).
    #[arg(long, default_value = "bricks", value_name = "bricks|linear|bricked")]
    pub layout: String,
    #[arg(long)]
    pub datasets: Option<String>,
    #[arg(long, default_value = "target/volcast-bench/peers")]
    pub out: PathBuf,
    #[arg(long)]
    pub no_charts: bool,
}

fn run_peers(a: PeersArgs) -> Result<i32> {
    let mut c = peers::PeersConfig::full(a.out.clone());
    c.data_dir = a.data;
    c.seed = a.seed;
    if let Some(v) = a.views {
        c.views = v.clamp(1, 1000);
    }
    if let Some(r) = a.repeats {
        c.repeats = r.clamp(1, 1000);
    }
    let all = peers::default_settings();
    c.settings = csv(&a.settings, "--settings", |s| {
        all.iter().find(|x| x.name == s).cloned()
    })?;
    c.python = a.python;
    c.script = a.script;
    c.mappers = csv(&a.mappers, "--mappers", |s| {
        matches!(s, "fixed" | "gpu").then(|| s.to_string())
    })?;
    if a.threads == 0 || a.threads > 1024 {
        bail!("--threads {} must be between 1 and 1024", a.threads);
    }
    c.threads = Some(a.threads);
    c.layout = peers::Layout::parse(&a.layout)
        .with_context(|| format!("--layout '{}' must be bricks, linear or bricked", a.layout))?;
    if let Some(d) = a.datasets {
        c.only = csv(&d, "--datasets", |s| Some(s.to_string()))?;
    }
    c.charts = !a.no_charts;
    c.command = std::env::args().collect::<Vec<_>>().join(" ");
    if a.runs == 0 || a.runs > 100 {
        bail!("--runs {} must be between 1 and 100", a.runs);
    }
    if a.runs == 1 {
        let r = peers::run(&c, &mut progress)?;
        println!("{}", peers::markdown(&r));
        eprintln!(
            "wrote {}/peers.md, peers.json and charts",
            c.out_dir.display()
        );
        return Ok(0);
    }
    let mut reports = Vec::with_capacity(a.runs);
    for i in 1..=a.runs {
        let mut run = c.clone();
        run.out_dir = a.out.join(format!("run-{i}"));
        eprintln!("run {i} of {}", a.runs);
        reports.push(peers::run(&run, &mut progress)?);
    }
    let rows = peer_runs::summarise(&reports);
    let md = peer_runs::markdown(&c.command, &rows, a.runs);
    std::fs::write(a.out.join("summary.md"), &md)
        .with_context(|| format!("cannot write {}", a.out.join("summary.md").display()))?;
    paper::write_json(&a.out.join("summary.json"), &rows)?;
    println!("{md}");
    eprintln!(
        "wrote {}/summary.md, summary.json and run-1 … run-{}/",
        a.out.display(),
        a.runs
    );
    Ok(0)
}

#[derive(Args, Debug)]
pub struct ViewsArgs {
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Dataset whose volume places the cameras (foot, aneurism, engine, fuel-256, fuel-64).
    #[arg(long, default_value = "foot")]
    pub dataset: String,
    #[arg(long, default_value_t = 24)]
    pub views: usize,
    #[arg(long, default_value_t = 2008)]
    pub seed: u64,
    #[arg(long, default_value_t = 256)]
    pub size: u32,
    /// Print JSON (the default and only format).
    #[arg(long)]
    pub json: bool,
}

fn run_views(a: ViewsArgs) -> Result<i32> {
    let dir = datasets::find_data_dir(a.data.as_deref())?;
    let spec = datasets::paper_datasets(true)
        .into_iter()
        .find(|s| s.name == a.dataset)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--dataset '{}': use foot, aneurism, engine, fuel-256 or fuel-64",
                a.dataset
            )
        })?;
    let loaded = datasets::load(&dir, &spec)?;
    let cams = views::random_views(a.seed, a.views.clamp(1, 10_000))
        .iter()
        .map(|v| {
            Ok(serde_json::json!({
                "view": v,
                "camera": views::export_camera(&loaded.volume, v, a.size, a.size)?,
            }))
        })
        .collect::<Result<Vec<_>>>()?;
    let out = serde_json::json!({
        "dataset": spec.name, "dims": loaded.volume.dims(), "seed": a.seed, "views": cams,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(0)
}

pub fn run(a: BenchArgs) -> Result<i32> {
    match a.command {
        BenchCommand::Paper(p) => run_paper(p),
        BenchCommand::Scale(s) => run_scale(s),
        BenchCommand::Peers(p) => run_peers(p),
        BenchCommand::Views(v) => run_views(v),
    }
}
