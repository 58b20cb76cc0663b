//! `volcast bench peers`: volcast against VTK's ray casters on the same volumes, views,
//! transfer functions, image sizes and sample distances.
//!
//! VTK runs in a child process (bench/peers/vtk_peer.py, `serve` mode) that this module
//! drives line by line, so volcast and VTK frames alternate in one run, frame by frame.
//! Each image is compared with volcast's reference image of the same view (PSNR over
//! black).

use std::fmt::Write as _;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use serde_json::{json, Value};
use volcast::frame::Frame;
use volcast::options::{EngineKind, RenderOptions};
use volcast::transfer::Domain;
use volcast::{Scene, VoxelData};

use crate::charts::{self, Series};
use crate::datasets::{self, DatasetSpec};
use crate::measure::{psnr_db, Slot, Variant};
use crate::paper::{fmt_db, fmt_ms, scene_for, write_json};
use crate::summary::{median, median_ratio, min};
use crate::system::MachineInfo;
use crate::views::{export_camera, random_views};

/// One comparison setting.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeerSetting {
    pub name: String,
    pub size: u32,
    pub step_voxels: f64,
    pub shading: bool,
}

/// The two settings of the issue: (a) 256², step 1, unshaded; (b) 512², step 0.5, shaded.
pub fn default_settings() -> Vec<PeerSetting> {
    vec![
        PeerSetting {
            name: "a".into(),
            size: 256,
            step_voxels: 1.0,
            shading: false,
        },
        PeerSetting {
            name: "b".into(),
            size: 512,
            step_voxels: 0.5,
            shading: true,
        },
    ]
}

#[derive(Debug, Clone)]
pub struct PeersConfig {
    pub data_dir: Option<PathBuf>,
    pub views: usize,
    pub seed: u64,
    /// Timed frames per view and renderer (after one warm frame).
    pub repeats: usize,
    pub settings: Vec<PeerSetting>,
    pub python: String,
    /// The peer script; `None` looks for bench/peers/vtk_peer.py.
    pub script: Option<PathBuf>,
    /// VTK mappers: "fixed", "gpu".
    pub mappers: Vec<String>,
    pub threads: Option<usize>,
    /// How volcast's engines see the voxels.
    pub layout: Layout,
    pub only: Vec<String>,
    pub out_dir: PathBuf,
    pub charts: bool,
    pub command: String,
}

impl PeersConfig {
    pub fn full(out_dir: PathBuf) -> PeersConfig {
        PeersConfig {
            data_dir: None,
            views: 6,
            seed: 2008,
            repeats: 3,
            settings: default_settings(),
            python: "python3".into(),
            script: None,
            mappers: vec!["fixed".into(), "gpu".into()],
            threads: Some(2),
            layout: Layout::Bricks,
            only: vec![],
            out_dir,
            charts: true,
            command: "volcast bench peers".into(),
        }
    }
}

/// How volcast's engines see a dataset's voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// The volume stored in bricks of [`volcast::bricks::DEFAULT_BRICK`] cells
    /// ([`volcast::Volume::into_bricked`]): no second copy. The default.
    Bricks,
    /// Row order, as loaded.
    Linear,
    /// Row order plus a bricked copy of `RenderOptions::brick_size` (two copies).
    BrickedCopy,
}

impl Layout {
    /// "bricks", "linear" or "bricked" (the command-line names).
    pub fn parse(s: &str) -> Option<Layout> {
        match s {
            "bricks" => Some(Layout::Bricks),
            "linear" => Some(Layout::Linear),
            "bricked" => Some(Layout::BrickedCopy),
            _ => None,
        }
    }

    /// How the report names it.
    pub fn describe(self) -> String {
        match self {
            Layout::Bricks => format!("bricks-{} (stored)", volcast::bricks::DEFAULT_BRICK),
            Layout::Linear => "linear".into(),
            Layout::BrickedCopy => {
                format!("bricked-{} (copy)", RenderOptions::default().brick_size)
            }
        }
    }
}

/// Finds bench/peers/vtk_peer.py from the working directory or this crate's folder.
pub fn find_script(explicit: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = explicit {
        if !p.is_file() {
            bail!("--script {}: no such file", p.display());
        }
        return Ok(p.to_path_buf());
    }
    let mut c = vec![];
    if let Ok(cwd) = std::env::current_dir() {
        for up in cwd.ancestors().take(4) {
            c.push(up.join("bench/peers/vtk_peer.py"));
        }
    }
    c.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/peers/vtk_peer.py"));
    c.into_iter().find(|p| p.is_file()).ok_or_else(|| {
        anyhow!("cannot find bench/peers/vtk_peer.py; run from the repository or pass --script")
    })
}

/// The VTK child process.
pub struct Peer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    pub fn start(python: &str, script: &Path) -> Result<Peer> {
        let mut child = Command::new(python)
            .arg(script)
            .arg("serve")
            // numpy's OpenBLAS pool would otherwise keep threads spinning beside VTK's
            // and volcast's (seen in perf): VTK's own threads are set by the script.
            .env("OPENBLAS_NUM_THREADS", "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("cannot start {python} {}", script.display()))?;
        let stdin = child.stdin.take().expect("piped");
        let stdout = BufReader::new(child.stdout.take().expect("piped"));
        Ok(Peer {
            child,
            stdin,
            stdout,
        })
    }

    /// Sends one command and reads its JSON answer (lines that are not JSON are skipped).
    pub fn call(&mut self, cmd: &Value) -> Result<Value> {
        writeln!(self.stdin, "{cmd}").context("the VTK peer stopped reading")?;
        self.stdin.flush()?;
        loop {
            let mut line = String::new();
            if self.stdout.read_line(&mut line)? == 0 {
                bail!("the VTK peer exited (is vtk installed? pip install vtk; apt-get install libosmesa6)");
            }
            let t = line.trim();
            if t.starts_with('{') {
                let v: Value = serde_json::from_str(t)
                    .with_context(|| format!("VTK peer answered nonsense: {t}"))?;
                if v.get("ok") == Some(&Value::Bool(true)) {
                    return Ok(v);
                }
                bail!(
                    "VTK peer: {}",
                    v.get("error").and_then(|e| e.as_str()).unwrap_or(t)
                );
            }
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{}", json!({"cmd": "quit"}));
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}

/// Transfer-function points in data values, as VTK takes them.
pub fn absolute_tf_points(scene: &Scene) -> Vec<[f64; 5]> {
    let (lo, hi) = scene.volume.value_range();
    match scene.tf.domain {
        Domain::Absolute => scene.tf.points.clone(),
        Domain::Relative => scene
            .tf
            .points
            .iter()
            .map(|p| [lo + p[0] * (hi - lo), p[1], p[2], p[3], p[4]])
            .collect(),
    }
}

/// The `load` command for a scene whose voxels are in `raw`.
pub fn load_command(
    scene: &Scene,
    raw: &Path,
    size: u32,
    threads: usize,
    mappers: &[String],
) -> Value {
    let v = &scene.volume;
    json!({
        "cmd": "load",
        "raw": raw,
        "dims": v.dims(),
        "dtype": v.voxel_type().name(),
        "spacing": v.spacing(),
        "origin": v.origin(),
        "tf": absolute_tf_points(scene),
        "unit_distance": v.unit_step(),
        "sample_distance": scene.step(),
        "shading": scene.lighting.map(|l| json!({
            "ambient": l.ambient, "diffuse": l.diffuse,
            "specular": l.specular, "shininess": l.shininess,
        })),
        "width": size,
        "height": size,
        "threads": threads,
        "mappers": mappers,
    })
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeerRow {
    pub renderer: String,
    pub available: bool,
    pub error: Option<String>,
    pub median_ms: Option<f64>,
    /// Process CPU time per frame, all threads (ms, median over views).
    pub median_cpu_ms: Option<f64>,
    /// Median over views of (this renderer's CPU ms / VTK fixed-point's CPU ms).
    pub cpu_ratio_to_vtk_fixed: Option<f64>,
    pub per_view_ms: Vec<f64>,
    /// Median over views of (this renderer's ms / VTK fixed-point's ms).
    pub ratio_to_vtk_fixed: Option<f64>,
    pub psnr_min_db: Option<f64>,
    pub psnr_median_db: Option<f64>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeerDataset {
    pub name: String,
    pub dims: [usize; 3],
    pub upsampled_from: Option<[usize; 3]>,
    pub rows: Vec<PeerRow>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeerSettingReport {
    pub setting: PeerSetting,
    pub datasets: Vec<PeerDataset>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeersReport {
    pub protocol: &'static str,
    pub command: String,
    pub machine: MachineInfo,
    pub views: usize,
    pub seed: u64,
    pub repeats: usize,
    pub threads: Option<usize>,
    /// volcast's volume layout: "bricks-64 (stored)", "linear" or "bricked-32 (copy)".
    pub layout: String,
    pub vtk: Option<Value>,
    pub settings: Vec<PeerSettingReport>,
    pub charts: Vec<String>,
    pub notes: Vec<String>,
}

fn rgba_over_black(frame: &Frame) -> Vec<u8> {
    frame.to_rgba8(Some([0.0; 3]))
}

/// Writes RGBA8 pixels (top row first) as a PNG.
pub fn save_rgba_png(path: &Path, rgba: &[u8], w: u32, h: u32) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()
        .and_then(|mut wr| wr.write_image_data(rgba))
        .with_context(|| format!("cannot write {}", path.display()))
}

fn image_name(setting: &str, dataset: &str, renderer: &str) -> String {
    let r: String = renderer
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    format!(
        "{setting}_{dataset}_{}.png",
        r.split('-')
            .filter(|p| !p.is_empty())
            .take(2)
            .collect::<Vec<_>>()
            .join("-")
    )
}

fn psnr_rgba(a: &[u8], b: &[u8], w: u32, h: u32) -> f64 {
    volcast::metrics::compare_rgba8(a, b, w, h).psnr_db
}

struct RowAcc {
    name: String,
    ms: Vec<Option<f64>>,
    cpu: Vec<Option<f64>>,
    psnr: Vec<f64>,
    error: Option<String>,
}

impl RowAcc {
    fn new(name: &str) -> RowAcc {
        RowAcc {
            name: name.into(),
            ms: vec![],
            cpu: vec![],
            psnr: vec![],
            error: None,
        }
    }
}

/// Runs every setting on every dataset; writes peers.md, peers.json and charts.
pub fn run(config: &PeersConfig, progress: &mut dyn FnMut(&str)) -> Result<PeersReport> {
    let dir = datasets::find_data_dir(config.data_dir.as_deref())?;
    std::fs::create_dir_all(&config.out_dir)
        .with_context(|| format!("cannot create --out {}", config.out_dir.display()))?;
    let script = find_script(config.script.as_deref())?;
    let mut notes = vec![];
    let mut peer = match Peer::start(&config.python, &script) {
        Ok(p) => Some(p),
        Err(e) => {
            notes.push(format!("VTK not measured: {e}"));
            None
        }
    };
    let threads = config.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let specs: Vec<DatasetSpec> = datasets::paper_datasets(false)
        .into_iter()
        .filter(|s| config.only.is_empty() || config.only.contains(&s.name))
        .collect();
    let views = random_views(config.seed, config.views);
    let mut vtk_info = None;
    let mut settings = vec![];
    for setting in &config.settings {
        let mut ds_reports = vec![];
        for spec in &specs {
            let loaded = datasets::load(&dir, spec)?;
            let (raw, temp) = if loaded.upsampled_from.is_some() {
                let p = config.out_dir.join(format!("{}.upsampled.raw", spec.name));
                let VoxelData::U8(bytes) = loaded.volume.data() else {
                    bail!("upsampled volumes are uint8");
                };
                std::fs::write(&p, bytes)
                    .with_context(|| format!("cannot write {}", p.display()))?;
                (p, true)
            } else {
                (loaded.file.clone(), false)
            };
            let dims = loaded.volume.dims();
            let volume = match config.layout {
                Layout::Bricks => loaded.volume.into_bricked(volcast::bricks::DEFAULT_BRICK)?,
                _ => loaded.volume,
            };
            let scene = scene_for(volume, &spec.preset, setting.step_voxels, setting.shading)?;
            let mut rows = vec![
                RowAcc::new("volcast streaming"),
                RowAcc::new("volcast conventional"),
                RowAcc::new("volcast reference"),
            ];
            for m in &config.mappers {
                rows.push(RowAcc::new(match m.as_str() {
                    "fixed" => "VTK fixed-point (CPU)",
                    "gpu" => "VTK GPU (Mesa software GL)",
                    other => other,
                }));
            }
            let mut vtk_ok = false;
            if let Some(p) = peer.as_mut() {
                match p.call(&load_command(
                    &scene,
                    &raw,
                    setting.size,
                    threads,
                    &config.mappers,
                )) {
                    Ok(info) => {
                        vtk_ok = true;
                        vtk_info.get_or_insert(info);
                    }
                    Err(e) => {
                        for r in rows.iter_mut().skip(3) {
                            r.error = Some(e.to_string());
                        }
                    }
                }
            }
            let opts = |e: EngineKind| RenderOptions {
                engine: e,
                threads: Some(threads),
                bricked: config.layout == Layout::BrickedCopy,
                ..RenderOptions::default()
            };
            let mut slots = [
                Slot::new(Variant::new("streaming", "", opts(EngineKind::Streaming))),
                Slot::new(Variant::new(
                    "conventional",
                    "",
                    opts(EngineKind::Conventional),
                )),
                Slot::new(Variant::new("reference", "", opts(EngineKind::Reference))),
            ];
            for (vi, view) in views.iter().enumerate() {
                let cam = view.camera(&scene.volume, setting.size, setting.size)?;
                let reference = slots[2].render(&scene, &cam);
                let ref_rgba = reference.as_ref().map(|(f, _)| rgba_over_black(f));
                if let (0, Some(r)) = (vi, &ref_rgba) {
                    let p = config.out_dir.join(image_name(
                        &setting.name,
                        &spec.name,
                        "volcast reference",
                    ));
                    save_rgba_png(&p, r, setting.size, setting.size)?;
                }
                if let Some((_, s)) = &reference {
                    rows[2].ms.push(Some(s.wall_ms));
                    rows[2].cpu.push(s.cpu_ms);
                    rows[2].psnr.push(f64::INFINITY);
                } else {
                    rows[2].ms.push(None);
                    rows[2].cpu.push(None);
                }
                // Frame by frame in turn: streaming, conventional, then each VTK mapper,
                // `repeats` times, so the host's drift hits all of them alike.
                let n_vtk = config.mappers.len();
                let mut t = vec![vec![]; 2 + n_vtk];
                let mut c = vec![vec![]; 2 + n_vtk];
                let mut last = [None, None];
                let cam_json = export_camera(&scene.volume, view, setting.size, setting.size)?;
                for rep in 0..config.repeats.max(1) {
                    for (si, slot) in slots.iter_mut().enumerate().take(2) {
                        // Each timed frame follows a warm one of the same renderer, as
                        // the VTK script does: the others' frames in between evict caches.
                        let _ = slot.render(&scene, &cam);
                        if let Some((f, st)) = slot.render(&scene, &cam) {
                            t[si].push(st.wall_ms);
                            c[si].extend(st.cpu_ms);
                            last[si] = Some(f);
                        }
                    }
                    let Some(p) = peer.as_mut().filter(|_| vtk_ok) else {
                        continue;
                    };
                    for (mi, m) in config.mappers.iter().enumerate() {
                        if rows[3 + mi].error.is_some() {
                            continue;
                        }
                        // The last repeat keeps its image for the PSNR.
                        let img = config.out_dir.join(format!("vtk-{m}.rgba"));
                        let keep = rep + 1 == config.repeats.max(1);
                        let cmd = json!({
                            "cmd": "render", "mapper": m, "camera": cam_json,
                            "frames": 1, "image": if keep { Some(&img) } else { None },
                        });
                        match p.call(&cmd) {
                            Ok(v) => {
                                let num = |k: &str| -> Vec<f64> {
                                    v[k].as_array()
                                        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
                                        .unwrap_or_default()
                                };
                                t[2 + mi].extend(num("ms"));
                                c[2 + mi].extend(num("cpu_ms"));
                            }
                            Err(e) => rows[3 + mi].error = Some(e.to_string()),
                        }
                    }
                }
                for si in 0..2 {
                    rows[si].ms.push(median(&t[si]));
                    rows[si].cpu.push(median(&c[si]));
                    if let (Some(f), Some(r)) = (&last[si], &reference) {
                        rows[si].psnr.push(psnr_db(f, &r.0));
                    }
                    if let (0, Some(f)) = (vi, &last[si]) {
                        let p = config.out_dir.join(image_name(
                            &setting.name,
                            &spec.name,
                            &rows[si].name,
                        ));
                        save_rgba_png(&p, &rgba_over_black(f), setting.size, setting.size)?;
                    }
                    if let Some(e) = &slots[si].error {
                        rows[si].error = Some(e.clone());
                    }
                }
                if vtk_ok && peer.is_some() {
                    for (mi, m) in config.mappers.iter().enumerate() {
                        let row = &mut rows[3 + mi];
                        if row.error.is_some() {
                            row.ms.push(None);
                            row.cpu.push(None);
                            continue;
                        }
                        row.ms.push(median(&t[2 + mi]));
                        row.cpu.push(median(&c[2 + mi]));
                        let img = config.out_dir.join(format!("vtk-{m}.rgba"));
                        if let (Ok(bytes), Some(r)) = (std::fs::read(&img), &ref_rgba) {
                            if vi == 0 && bytes.len() == r.len() {
                                let p = config.out_dir.join(image_name(
                                    &setting.name,
                                    &spec.name,
                                    &row.name,
                                ));
                                save_rgba_png(&p, &bytes, setting.size, setting.size)?;
                            }
                            if bytes.len() == r.len() {
                                row.psnr
                                    .push(psnr_rgba(&bytes, r, setting.size, setting.size));
                            }
                        }
                        let _ = std::fs::remove_file(&img);
                    }
                }
                let line = rows
                    .iter()
                    .filter_map(|r| {
                        Some(format!("{} {:.1}", r.name, r.ms.last().copied().flatten()?))
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                progress(&format!(
                    "peers ({}) {} view {}/{}: {line} ms",
                    setting.name,
                    spec.name,
                    vi + 1,
                    views.len()
                ));
            }
            if temp {
                let _ = std::fs::remove_file(&raw);
            }
            let fixed_idx = config
                .mappers
                .iter()
                .position(|m| m == "fixed")
                .map(|i| i + 3);
            let fixed_cpu: Option<Vec<f64>> =
                fixed_idx.map(|i| rows[i].cpu.iter().map(|m| m.unwrap_or(f64::NAN)).collect());
            let fixed_ms: Option<Vec<f64>> =
                fixed_idx.map(|i| rows[i].ms.iter().map(|m| m.unwrap_or(f64::NAN)).collect());
            let out_rows = rows
                .iter()
                .map(|r| {
                    let per_view: Vec<f64> = r.ms.iter().map(|m| m.unwrap_or(f64::NAN)).collect();
                    let ratio = fixed_ms.as_ref().and_then(|f| {
                        let (a, b): (Vec<f64>, Vec<f64>) = per_view
                            .iter()
                            .zip(f)
                            .filter(|(a, b)| a.is_finite() && b.is_finite())
                            .map(|(a, b)| (*a, *b))
                            .unzip();
                        median_ratio(&a, &b)
                    });
                    let cpu: Vec<f64> = r.cpu.iter().map(|m| m.unwrap_or(f64::NAN)).collect();
                    let cpu_ratio = fixed_cpu.as_ref().and_then(|f| {
                        let (a, b): (Vec<f64>, Vec<f64>) = cpu
                            .iter()
                            .zip(f)
                            .filter(|(a, b)| a.is_finite() && b.is_finite())
                            .map(|(a, b)| (*a, *b))
                            .unzip();
                        median_ratio(&a, &b)
                    });
                    let finite: Vec<f64> =
                        per_view.iter().copied().filter(|x| x.is_finite()).collect();
                    PeerRow {
                        renderer: r.name.clone(),
                        available: !finite.is_empty(),
                        error: r.error.clone(),
                        median_ms: median(&finite),
                        median_cpu_ms: median(&cpu),
                        cpu_ratio_to_vtk_fixed: cpu_ratio,
                        per_view_ms: finite,
                        ratio_to_vtk_fixed: ratio,
                        psnr_min_db: if r.psnr.is_empty() {
                            None
                        } else {
                            min(&r.psnr)
                        },
                        psnr_median_db: if !r.psnr.is_empty()
                            && r.psnr.iter().all(|p| p.is_infinite())
                        {
                            Some(f64::INFINITY)
                        } else {
                            median(&r.psnr)
                        },
                    }
                })
                .collect();
            ds_reports.push(PeerDataset {
                name: spec.name.clone(),
                dims,
                upsampled_from: loaded.upsampled_from,
                rows: out_rows,
            });
        }
        settings.push(PeerSettingReport {
            setting: setting.clone(),
            datasets: ds_reports,
        });
    }
    drop(peer);
    let mut report = PeersReport {
        protocol: "peers",
        command: config.command.clone(),
        machine: MachineInfo::detect(),
        views: config.views,
        seed: config.seed,
        repeats: config.repeats,
        threads: Some(threads),
        layout: config.layout.describe(),
        vtk: vtk_info,
        settings,
        charts: vec![],
        notes,
    };
    if config.charts {
        match write_charts(&report, &config.out_dir) {
            Ok(f) => report.charts = f,
            Err(e) => report.notes.push(format!("charts not written: {e}")),
        }
    }
    write_json(&config.out_dir.join("peers.json"), &report)?;
    std::fs::write(config.out_dir.join("peers.md"), markdown(&report))
        .with_context(|| format!("cannot write {}", config.out_dir.join("peers.md").display()))?;
    Ok(report)
}

pub fn markdown(r: &PeersReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# volcast vs VTK\n");
    let _ =
        writeln!(
        s,
        "`{}` — {} — CPU: {} ({} logical CPUs), {} threads for every renderer, volcast's volume \
         layout {}. {} seeded views \
         (seed {}), {} timed frames per view and renderer, each after a warm frame of the same \
         renderer (VTK timings include a pixel read-back); renderers alternate frame by frame. PSNR of each image \
         against volcast's reference image of the same view, over black.\n",
        r.command,
        r.machine.date_utc,
        r.machine.cpu_model,
        r.machine.logical_cpus,
        r.threads.map(|t| t.to_string()).unwrap_or_else(|| "all".into()),
        r.layout,
        r.views,
        r.seed,
        r.repeats
    );
    if let Some(v) = &r.vtk {
        let _ = writeln!(
            s,
            "VTK {} ({}; OpenGL: {}).\n",
            v.get("vtk_version").and_then(|x| x.as_str()).unwrap_or("?"),
            v.get("window_class")
                .and_then(|x| x.as_str())
                .unwrap_or("?"),
            v.get("gl_renderer").and_then(|x| x.as_str()).unwrap_or("?")
        );
    }
    for n in &r.notes {
        let _ = writeln!(s, "- {n}");
    }
    for st in &r.settings {
        let g = &st.setting;
        let _ = writeln!(
            s,
            "\n## Setting ({}): {}², step {} voxel, {}\n",
            g.name,
            g.size,
            g.step_voxels,
            if g.shading { "shaded" } else { "unshaded" }
        );
        let _ = writeln!(
            s,
            "| dataset | renderer | median ms | ÷ VTK fixed-point | CPU ms | CPU ÷ VTK fixed-point | PSNR min / median (dB) |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for d in &st.datasets {
            for row in &d.rows {
                let ms = if row.available {
                    fmt_ms(row.median_ms)
                } else {
                    format!("n/a ({})", row.error.as_deref().unwrap_or("not run"))
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} / {} |",
                    d.name,
                    row.renderer,
                    ms,
                    row.ratio_to_vtk_fixed
                        .map(|x| format!("{x:.3}"))
                        .unwrap_or_else(|| "n/a".into()),
                    fmt_ms(row.median_cpu_ms),
                    row.cpu_ratio_to_vtk_fixed
                        .map(|x| format!("{x:.3}"))
                        .unwrap_or_else(|| "n/a".into()),
                    fmt_db(row.psnr_min_db),
                    fmt_db(row.psnr_median_db)
                );
            }
        }
    }
    let _ = writeln!(s, "\n## Targets\n");
    let _ = writeln!(s, "| setting | dataset | streaming ÷ VTK fixed-point, wall (target ≤ 0.333) | same in CPU time | streaming PSNR min (target ≥ 45 dB) |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for st in &r.settings {
        for d in &st.datasets {
            let Some(row) = d.rows.iter().find(|r| r.renderer == "volcast streaming") else {
                continue;
            };
            let verdict = |ok: Option<bool>| match ok {
                Some(true) => " (met)",
                Some(false) => " (missed)",
                None => "",
            };
            let _ = writeln!(
                s,
                "| {} | {} | {}{} | {}{} | {}{} |",
                st.setting.name,
                d.name,
                row.ratio_to_vtk_fixed
                    .map(|x| format!("{x:.3}"))
                    .unwrap_or_else(|| "n/a".into()),
                verdict(row.ratio_to_vtk_fixed.map(|x| x <= 1.0 / 3.0)),
                row.cpu_ratio_to_vtk_fixed
                    .map(|x| format!("{x:.3}"))
                    .unwrap_or_else(|| "n/a".into()),
                verdict(row.cpu_ratio_to_vtk_fixed.map(|x| x <= 1.0 / 3.0)),
                fmt_db(row.psnr_min_db),
                verdict(row.psnr_min_db.map(|x| x >= 45.0)),
            );
        }
    }
    if !r.charts.is_empty() {
        let _ = writeln!(s, "\nCharts: {}", r.charts.join(", "));
    }
    s
}

fn write_charts(r: &PeersReport, dir: &Path) -> Result<Vec<String>> {
    let mut files = vec![];
    for st in &r.settings {
        let groups: Vec<String> = st.datasets.iter().map(|d| d.name.clone()).collect();
        let names: Vec<String> = st
            .datasets
            .first()
            .map(|d| d.rows.iter().map(|r| r.renderer.clone()).collect())
            .unwrap_or_default();
        let series: Vec<Series> = names
            .iter()
            .map(|n| Series {
                name: n.clone(),
                values: st
                    .datasets
                    .iter()
                    .map(|d| {
                        d.rows
                            .iter()
                            .find(|r| &r.renderer == n)
                            .and_then(|r| r.median_ms)
                    })
                    .collect(),
            })
            .collect();
        let g = &st.setting;
        let file = format!("peers_{}.png", g.name);
        charts::grouped_bars(
            &dir.join(&file),
            &format!(
                "({}) {}², step {}, {}: median ms/frame (log scale)",
                g.name,
                g.size,
                g.step_voxels,
                if g.shading { "shaded" } else { "unshaded" }
            ),
            "ms per frame",
            &groups,
            &series,
            true,
        )?;
        files.push(file);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use volcast::transfer::TransferFunction;
    use volcast::{Lighting, Volume};

    #[test]
    fn load_command_carries_what_vtk_needs() {
        let v = Volume::new(
            [4, 3, 2],
            VoxelData::U8((0..24).map(|i| i as u8 * 10).collect()),
        )
        .unwrap()
        .with_spacing([0.5, 1.0, 2.0])
        .unwrap();
        let tf = TransferFunction::new(
            "r",
            Domain::Relative,
            vec![[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 1.0, 0.5, 0.0, 0.25]],
        )
        .unwrap();
        let mut scene = Scene::new(Arc::new(v), tf);
        scene.step_voxels = 0.5;
        scene.lighting = Some(Lighting::default());
        let cmd = load_command(&scene, Path::new("/x.raw"), 64, 2, &["fixed".into()]);
        assert_eq!(cmd["dims"], json!([4, 3, 2]));
        assert_eq!(cmd["dtype"], "uint8");
        // Relative points become data values over the range 0..230.
        assert_eq!(cmd["tf"][1][0], 115.0);
        // Opacity is per smallest spacing; samples are half of it apart.
        assert_eq!(cmd["unit_distance"], 0.5);
        assert_eq!(cmd["sample_distance"], 0.25);
        assert_eq!(cmd["shading"]["shininess"], 24.0);
        assert_eq!(cmd["width"], 64);
        scene.lighting = None;
        let cmd = load_command(&scene, Path::new("/x.raw"), 64, 2, &[]);
        assert!(cmd["shading"].is_null());
    }

    #[test]
    fn image_names_are_plain() {
        assert_eq!(
            image_name("a", "foot", "VTK fixed-point (CPU)"),
            "a_foot_vtk-fixed.png"
        );
        assert_eq!(
            image_name("b", "fuel-256", "volcast streaming"),
            "b_fuel-256_volcast-streaming.png"
        );
    }

    #[test]
    fn the_two_settings_of_the_comparison() {
        let s = default_settings();
        assert_eq!(
            (s[0].size, s[0].step_voxels, s[0].shading),
            (256, 1.0, false)
        );
        assert_eq!(
            (s[1].size, s[1].step_voxels, s[1].shading),
            (512, 0.5, true)
        );
    }
}
