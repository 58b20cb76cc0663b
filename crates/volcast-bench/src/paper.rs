//! `volcast bench paper`: the paper's protocol (section 6) on this machine.
//!
//! Four datasets (fuel enlarged to 256³ by trilinear upsampling, as the paper did), 24
//! seeded random viewpoints, 256² image, tile 16×16, k = 8, the paper-dataset presets.
//! Produces the analogues of Table 2 (prefetch, layout, early termination), Figure 9
//! (producer and consumer time for none / approximation / approximation + refining),
//! Figure 10 (busy time per consumer thread) and Figure 11 (streaming vs conventional vs
//! reference), all variants measured interleaved in one run.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use serde::Serialize;
use volcast::options::{EngineKind, Pipeline, RenderOptions};
use volcast::{Lighting, Scene};

use crate::charts::{self, Series};
use crate::datasets::{self, DatasetSpec};
use crate::measure::{describe, engine_options, psnr_db, Slot, Variant};
use crate::summary::{mean, median, median_ratio, min, stddev_percent};
use crate::system::MachineInfo;
use crate::views::random_views;

/// What `bench paper` runs.
#[derive(Debug, Clone)]
pub struct PaperConfig {
    /// Folder with the paper's raw files; `None` searches for shared/data/paper.
    pub data_dir: Option<PathBuf>,
    pub views: usize,
    pub seed: u64,
    /// Image side in pixels.
    pub size: u32,
    /// Timed frames of every variant per view (the reference renders once per view).
    pub repeats: usize,
    pub out_dir: PathBuf,
    pub threads: Option<usize>,
    /// Gradient shading (the paper's renderings are shaded).
    pub shading: bool,
    /// Render the reference engine (slow) for Figure 11 and PSNR.
    pub reference: bool,
    /// Override the streaming engine's pipeline (the paper's is split).
    pub pipeline: Option<Pipeline>,
    /// Also run fuel at its original 64³.
    pub original_fuel: bool,
    /// Only these datasets (report names); empty = all.
    pub only: Vec<String>,
    /// Write the PNG charts.
    pub charts: bool,
    /// The command line, for the report.
    pub command: String,
}

impl PaperConfig {
    /// The full protocol.
    pub fn full(out_dir: PathBuf) -> PaperConfig {
        PaperConfig {
            data_dir: None,
            views: 24,
            seed: 2008,
            size: 256,
            repeats: 3,
            out_dir,
            threads: None,
            shading: true,
            reference: true,
            pipeline: None,
            original_fuel: true,
            only: vec![],
            charts: true,
            command: "volcast bench paper".into(),
        }
    }

    /// A smoke test that runs in seconds: 2 views, 64² image, one repeat.
    pub fn quick(out_dir: PathBuf) -> PaperConfig {
        PaperConfig {
            views: 2,
            size: 64,
            repeats: 1,
            original_fuel: false,
            command: "volcast bench paper --quick".into(),
            ..PaperConfig::full(out_dir)
        }
    }
}

/// The variants, by key, with what each stands for in the paper.
pub fn paper_variants(pipeline: Option<Pipeline>, threads: Option<usize>) -> Vec<Variant> {
    let base = RenderOptions {
        engine: EngineKind::Streaming,
        threads,
        tile_size: 16,
        k: 8,
        refine: true,
        prefetch: true,
        bricked: true,
        // The paper's techniques only; volcast's own block mask and dynamic tile queue
        // are the `default` variant.
        block_mask: false,
        assignment: volcast::options::Assignment::StaticZOrder,
        ..RenderOptions::default()
    };
    let base = match pipeline {
        Some(p) => RenderOptions {
            pipeline: p,
            ..base
        },
        None => base,
    };
    let with = |f: &dyn Fn(&mut RenderOptions)| {
        let mut o = base.clone();
        f(&mut o);
        o
    };
    let mut v = vec![
        Variant::new(
            "streaming",
            "streaming: prefetch, bricked, k=8 + refining, ET 0.99 (Table 2 'w/ prefetch', \
             Fig. 9 'approximation+refining')",
            base.clone(),
        ),
        Variant::new(
            "no-prefetch",
            "streaming without prefetch (Table 2 'w/o prefetch')",
            with(&|o| o.prefetch = false),
        ),
        Variant::new(
            "local",
            "streaming, linear volume layout, no early termination (Table 2 'local volume')",
            with(&|o| {
                o.bricked = false;
                o.prefetch = false;
                o.early_termination = None;
            }),
        ),
        Variant::new(
            "no-et",
            "streaming with prefetch, no early termination (Table 2 'w/ prefetch, w/o early \
             termination')",
            with(&|o| o.early_termination = None),
        ),
        Variant::new(
            "k1",
            "streaming, every ray traversed, no refining (Fig. 9 'none')",
            with(&|o| {
                o.k = 1;
                o.refine = false;
            }),
        ),
        Variant::new(
            "approx",
            "streaming, k=8 without refining (Fig. 9 'approximation')",
            with(&|o| o.refine = false),
        ),
        Variant::new(
            "default",
            "volcast's defaults: streaming, k=8, 4³ block mask, no refining, linear layout, no prefetch",
            RenderOptions {
                threads,
                ..engine_options(EngineKind::Streaming)
            },
        ),
        Variant::new(
            "conventional",
            "conventional: same kernels, inline traversal, no streaming (Fig. 11)",
            RenderOptions {
                threads,
                ..engine_options(EngineKind::Conventional)
            },
        ),
    ];
    let mut reference = Variant::new(
        "reference",
        "reference: scalar f64, no skipping, no early termination (Fig. 11, PSNR truth)",
        RenderOptions {
            threads,
            ..engine_options(EngineKind::Reference)
        },
    );
    reference.once_per_view = true;
    v.push(reference);
    v
}

/// Per-variant results on one dataset.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct VariantSummary {
    pub key: String,
    pub label: String,
    pub options: String,
    pub available: bool,
    pub error: Option<String>,
    pub frames: usize,
    /// Median over views of each view's median frame time (ms, wall clock).
    pub median_ms: Option<f64>,
    /// Mean over views of each view's median frame time (ms).
    pub mean_ms: Option<f64>,
    /// Median over views of each view's median process CPU time per frame (ms, all
    /// threads together): robust to other programs competing for the cores.
    pub median_cpu_ms: Option<f64>,
    /// Median over views of (this variant's ms / streaming's ms), paired per view.
    pub ratio_to_streaming: Option<f64>,
    /// Producer busy time per frame, summed over producer threads (ms, median over views).
    pub producer_ms: Option<f64>,
    /// Consumer busy time per frame, mean over consumer threads (ms, median over views).
    pub consumer_ms: Option<f64>,
    /// Consumer wait time per frame, mean over consumer threads (ms, median over views).
    pub consumer_wait_ms: Option<f64>,
    /// Busy time of each consumer thread (ms, median over views).
    pub consumer_busy_per_thread_ms: Vec<f64>,
    /// Mean over frames of the per-frame stddev of consumer busy time (% of its mean).
    pub load_balance_stddev_pct: Option<f64>,
    /// Samples evaluated per frame (median over views).
    pub samples_evaluated: Option<f64>,
    /// Samples evaluated per second per thread (median over views).
    pub samples_per_s_per_thread: Option<f64>,
    pub rays_terminated_early: Option<f64>,
    pub samples_skipped_by_hash: Option<f64>,
    pub proposition1_fallbacks: u64,
    /// PSNR against the reference image of the same view (dB): minimum and median over
    /// views; `None` when not measured, +inf (printed ∞, JSON 1e9) when identical.
    pub psnr_min_db: Option<f64>,
    pub psnr_median_db: Option<f64>,
    pub simd: Option<String>,
    pub threads: Option<usize>,
    /// Each view's median frame time (ms), in view order.
    pub per_view_ms: Vec<f64>,
}

/// One dataset's results.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DatasetReport {
    pub name: String,
    pub file: String,
    pub dims: [usize; 3],
    pub upsampled_from: Option<[usize; 3]>,
    pub preset: String,
    pub variants: Vec<VariantSummary>,
}

impl DatasetReport {
    pub fn variant(&self, key: &str) -> Option<&VariantSummary> {
        self.variants.iter().find(|v| v.key == key)
    }
}

/// The paper's own numbers (Table 2, ms per frame on one Cell B.E. 3.2 GHz, 256²).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PaperNumbers {
    pub source: &'static str,
    pub datasets: [&'static str; 4],
    pub without_prefetch_ms: [f64; 4],
    pub with_prefetch_ms: [f64; 4],
    pub local_volume_ms: [f64; 4],
    pub with_prefetch_without_et_ms: [f64; 4],
    pub load_balance_stddev_pct: f64,
    pub frames_per_s: &'static str,
    pub versus_xeon: &'static str,
}

pub const PAPER: PaperNumbers = PaperNumbers {
    source: "Kim & JaJa, EGPGV 2008, Table 2 and section 6 (Cell B.E. 3.2 GHz, 8 SPEs, 256² image)",
    datasets: ["foot", "aneurism", "engine", "fuel-256"],
    without_prefetch_ms: [224.0, 210.0, 133.0, 76.0],
    with_prefetch_ms: [113.0, 99.0, 72.0, 38.0],
    local_volume_ms: [161.0, 103.0, 85.0, 39.0],
    with_prefetch_without_et_ms: [179.0, 112.0, 88.0, 41.0],
    load_balance_stddev_pct: 1.7,
    frames_per_s: "9-26 frames/s for 256^3 onto 256^2",
    versus_xeon: "about an order of magnitude faster than a dual Xeon 3 GHz with SSE2 (Fig. 11)",
};

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ConfigReport {
    pub views: usize,
    pub seed: u64,
    pub size: u32,
    pub repeats: usize,
    pub threads: Option<usize>,
    pub shading: bool,
    pub step_voxels: f64,
    pub tile_size: u32,
    pub k: u32,
}

/// Everything `bench paper` measured; written as paper.json.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PaperReport {
    pub protocol: &'static str,
    pub command: String,
    pub machine: MachineInfo,
    pub config: ConfigReport,
    pub datasets: Vec<DatasetReport>,
    pub paper: PaperNumbers,
    pub charts: Vec<String>,
    pub notes: Vec<String>,
}

#[derive(Default)]
struct ViewAcc {
    ms: Vec<f64>,
    cpu: Vec<f64>,
    producer: Vec<f64>,
    consumer: Vec<f64>,
    wait: Vec<f64>,
    per_thread: Vec<Vec<f64>>,
    balance: Vec<f64>,
    samples: Option<f64>,
    sps: Option<f64>,
    early: Option<f64>,
    skipped: Option<f64>,
    psnr: Option<f64>,
}

#[derive(Default)]
struct VariantAcc {
    views: Vec<ViewAcc>,
    simd: Option<String>,
    threads: Option<usize>,
    fallbacks: u64,
    frames: usize,
}

fn summarise(slot: &Slot, acc: &VariantAcc, streaming_per_view: Option<&[f64]>) -> VariantSummary {
    let per_view_ms: Vec<f64> = acc.views.iter().filter_map(|v| median(&v.ms)).collect();
    let med_of = |f: &dyn Fn(&ViewAcc) -> Option<f64>| {
        median(&acc.views.iter().filter_map(f).collect::<Vec<_>>())
    };
    let nthreads = acc
        .views
        .iter()
        .map(|v| v.per_thread.len())
        .max()
        .unwrap_or(0);
    let consumer_busy_per_thread_ms = (0..nthreads)
        .filter_map(|t| {
            median(
                &acc.views
                    .iter()
                    .filter_map(|v| v.per_thread.get(t).and_then(|x| median(x)))
                    .collect::<Vec<_>>(),
            )
        })
        .collect();
    let balance: Vec<f64> = acc.views.iter().flat_map(|v| v.balance.clone()).collect();
    let psnrs: Vec<f64> = acc.views.iter().filter_map(|v| v.psnr).collect();
    let ratio = streaming_per_view
        .and_then(|s| (s.len() == per_view_ms.len()).then(|| median_ratio(&per_view_ms, s))?);
    VariantSummary {
        key: slot.variant.key.clone(),
        label: slot.variant.label.clone(),
        options: describe(&slot.variant.options),
        available: slot.available() && !per_view_ms.is_empty(),
        error: slot.error.clone(),
        frames: acc.frames,
        median_ms: median(&per_view_ms),
        mean_ms: mean(&per_view_ms),
        median_cpu_ms: med_of(&|v| median(&v.cpu)),
        ratio_to_streaming: ratio,
        producer_ms: med_of(&|v| median(&v.producer)),
        consumer_ms: med_of(&|v| median(&v.consumer)),
        consumer_wait_ms: med_of(&|v| median(&v.wait)),
        consumer_busy_per_thread_ms,
        load_balance_stddev_pct: mean(&balance),
        samples_evaluated: med_of(&|v| v.samples),
        samples_per_s_per_thread: med_of(&|v| v.sps),
        rays_terminated_early: med_of(&|v| v.early),
        samples_skipped_by_hash: med_of(&|v| v.skipped),
        proposition1_fallbacks: acc.fallbacks,
        psnr_min_db: if psnrs.is_empty() { None } else { min(&psnrs) },
        psnr_median_db: if psnrs.iter().all(|p| p.is_infinite()) && !psnrs.is_empty() {
            Some(f64::INFINITY)
        } else {
            median(&psnrs)
        },
        simd: acc.simd.clone(),
        threads: acc.threads,
        per_view_ms,
    }
}

fn record(view: &mut ViewAcc, acc: &mut VariantAcc, sample: &crate::measure::Sample) {
    let s = &sample.stats;
    view.ms.push(sample.wall_ms);
    if let Some(c) = sample.cpu_ms {
        view.cpu.push(c);
    }
    if !s.producer_busy_ms.is_empty() {
        view.producer.push(s.producer_busy_ms.iter().sum());
    }
    if let Some(m) = mean(&s.consumer_busy_ms) {
        view.consumer.push(m);
        view.balance.push(if s.load_balance_stddev_pct > 0.0 {
            s.load_balance_stddev_pct
        } else {
            stddev_percent(&s.consumer_busy_ms)
        });
    }
    if let Some(m) = mean(&s.consumer_wait_ms) {
        view.wait.push(m);
    }
    if view.per_thread.len() < s.consumer_busy_ms.len() {
        view.per_thread.resize(s.consumer_busy_ms.len(), vec![]);
    }
    for (t, b) in s.consumer_busy_ms.iter().enumerate() {
        view.per_thread[t].push(*b);
    }
    if s.samples_evaluated > 0 {
        view.samples = Some(s.samples_evaluated as f64);
        let threads = s.threads.max(1) as f64;
        view.sps = Some(s.samples_evaluated as f64 / (sample.wall_ms / 1e3) / threads);
    }
    view.early = Some(s.rays_terminated_early as f64);
    view.skipped = Some(s.samples_skipped_by_hash as f64);
    acc.simd = Some(s.simd.clone());
    acc.threads = Some(s.threads);
    acc.fallbacks += s.proposition1_fallbacks;
    acc.frames += 1;
}

/// Builds a scene for a dataset with its preset.
pub fn scene_for(
    volume: volcast::Volume,
    preset: &str,
    step_voxels: f64,
    shading: bool,
) -> Result<Scene> {
    let tf = volcast::presets::preset(preset)?;
    let mut scene = Scene::new(Arc::new(volume), tf);
    scene.step_voxels = step_voxels;
    scene.lighting = shading.then(Lighting::default);
    Ok(scene)
}

/// Runs the protocol on one loaded dataset. `progress` receives one line per view.
pub fn run_dataset(
    config: &PaperConfig,
    loaded: datasets::LoadedDataset,
    progress: &mut dyn FnMut(&str),
) -> Result<DatasetReport> {
    let name = loaded.spec.name.clone();
    let dims = loaded.volume.dims();
    let scene = scene_for(loaded.volume, &loaded.spec.preset, 1.0, config.shading)?;
    let views = random_views(config.seed, config.views);
    let cameras = views
        .iter()
        .map(|v| v.camera(&scene.volume, config.size, config.size))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let mut slots: Vec<Slot> = paper_variants(config.pipeline, config.threads)
        .into_iter()
        .filter(|v| config.reference || v.options.engine != EngineKind::Reference)
        .map(Slot::new)
        .collect();
    let mut accs: Vec<VariantAcc> = slots.iter().map(|_| VariantAcc::default()).collect();
    // Warm-up: builds each variant's structures and finds the ones that cannot run.
    if let Some(cam) = cameras.first() {
        for slot in slots.iter_mut().filter(|s| !s.variant.once_per_view) {
            let _ = slot.render(&scene, cam);
        }
    }
    for (vi, cam) in cameras.iter().enumerate() {
        for a in accs.iter_mut() {
            a.views.push(ViewAcc::default());
        }
        let mut reference = None;
        for (si, slot) in slots.iter_mut().enumerate() {
            if slot.variant.once_per_view {
                if let Some((frame, sample)) = slot.render(&scene, cam) {
                    let acc = &mut accs[si];
                    let mut view = std::mem::take(acc.views.last_mut().expect("pushed"));
                    record(&mut view, acc, &sample);
                    view.psnr = Some(f64::INFINITY);
                    *acc.views.last_mut().expect("pushed") = view;
                    reference = Some(frame);
                }
            }
        }
        for rep in 0..config.repeats {
            for (si, slot) in slots.iter_mut().enumerate() {
                if slot.variant.once_per_view {
                    continue;
                }
                if let Some((frame, sample)) = slot.render(&scene, cam) {
                    let acc = &mut accs[si];
                    let mut view = std::mem::take(acc.views.last_mut().expect("pushed"));
                    record(&mut view, acc, &sample);
                    if rep == 0 {
                        if let Some(r) = &reference {
                            view.psnr = Some(psnr_db(&frame, r));
                        }
                    }
                    *acc.views.last_mut().expect("pushed") = view;
                }
            }
        }
        let line = slots
            .iter()
            .zip(&accs)
            .filter_map(|(s, a)| {
                let ms = a.views.last().and_then(|v| median(&v.ms))?;
                Some(format!("{} {:.1}", s.variant.key, ms))
            })
            .collect::<Vec<_>>()
            .join(", ");
        progress(&format!(
            "{name} view {}/{}: {line} ms",
            vi + 1,
            cameras.len()
        ));
    }
    let streaming_idx = slots.iter().position(|s| s.variant.key == "streaming");
    let streaming_per_view: Option<Vec<f64>> =
        streaming_idx.map(|i| accs[i].views.iter().filter_map(|v| median(&v.ms)).collect());
    let variants = slots
        .iter()
        .zip(&accs)
        .map(|(s, a)| summarise(s, a, streaming_per_view.as_deref()))
        .collect();
    Ok(DatasetReport {
        name,
        file: loaded.file.display().to_string(),
        dims,
        upsampled_from: loaded.upsampled_from,
        preset: loaded.spec.preset.clone(),
        variants,
    })
}

/// Runs the whole protocol and writes paper.md, paper.json and the charts into
/// `config.out_dir`.
pub fn run(config: &PaperConfig, progress: &mut dyn FnMut(&str)) -> Result<PaperReport> {
    let dir = datasets::find_data_dir(config.data_dir.as_deref())?;
    std::fs::create_dir_all(&config.out_dir)
        .with_context(|| format!("cannot create --out {}", config.out_dir.display()))?;
    let specs: Vec<DatasetSpec> = datasets::paper_datasets(config.original_fuel)
        .into_iter()
        .filter(|s| config.only.is_empty() || config.only.contains(&s.name))
        .collect();
    if specs.is_empty() {
        anyhow::bail!(
            "no dataset left to run: choose from foot, aneurism, engine, fuel-256, fuel-64"
        );
    }
    let mut reports = vec![];
    let mut notes = vec![];
    for spec in &specs {
        let loaded = datasets::load(&dir, spec)?;
        if let Some(from) = loaded.upsampled_from {
            notes.push(format!(
                "{}: {}x{}x{} upsampled trilinearly to {}x{}x{} (as in the paper's Table 1)",
                spec.name,
                from[0],
                from[1],
                from[2],
                loaded.volume.dims()[0],
                loaded.volume.dims()[1],
                loaded.volume.dims()[2]
            ));
        }
        if loaded.file.to_string_lossy().contains("lossy") {
            notes.push(format!(
                "{}: the file is a lossy (ZFP) decode of the original, same object and size",
                spec.name
            ));
        }
        reports.push(run_dataset(config, loaded, progress)?);
    }
    let mut report = PaperReport {
        protocol: "paper",
        command: config.command.clone(),
        machine: MachineInfo::detect(),
        config: ConfigReport {
            views: config.views,
            seed: config.seed,
            size: config.size,
            repeats: config.repeats,
            threads: config.threads,
            shading: config.shading,
            step_voxels: 1.0,
            tile_size: 16,
            k: 8,
        },
        datasets: reports,
        paper: PAPER,
        charts: vec![],
        notes,
    };
    if config.charts {
        match write_charts(&report, &config.out_dir) {
            Ok(files) => report.charts = files,
            Err(e) => report.notes.push(format!("charts not written: {e}")),
        }
    }
    write_json(&config.out_dir.join("paper.json"), &report)?;
    let md = markdown(&report);
    std::fs::write(config.out_dir.join("paper.md"), md)
        .with_context(|| format!("cannot write {}", config.out_dir.join("paper.md").display()))?;
    Ok(report)
}

/// Writes a report as pretty JSON; infinite values (identical images) become 1e9.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let v = serde_json::to_value(value)?;
    let text = serde_json::to_string_pretty(&v)?;
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

pub(crate) fn fmt_ms(v: Option<f64>) -> String {
    match v {
        Some(x) if x >= 100.0 => format!("{x:.0}"),
        Some(x) if x >= 10.0 => format!("{x:.1}"),
        Some(x) => format!("{x:.2}"),
        None => "n/a".into(),
    }
}

pub(crate) fn fmt_db(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_infinite() => "∞".into(),
        Some(x) => format!("{x:.1}"),
        None => "n/a".into(),
    }
}

fn fmt_count(v: Option<f64>) -> String {
    match v {
        Some(x) if x >= 1e9 => format!("{:.2} G", x / 1e9),
        Some(x) if x >= 1e6 => format!("{:.1} M", x / 1e6),
        Some(x) if x >= 1e3 => format!("{:.1} k", x / 1e3),
        Some(x) => format!("{x:.0}"),
        None => "n/a".into(),
    }
}

/// paper.md: the tables, in the paper's order, with the paper's numbers beside them.
pub fn markdown(r: &PaperReport) -> String {
    let mut s = String::new();
    let m = &r.machine;
    let _ = writeln!(s, "# volcast — the paper's protocol on this machine\n");
    let _ = writeln!(
        s,
        "`{}` — {} — CPU: {} ({} logical CPUs; SIMD {}), {}.\n",
        r.command,
        m.date_utc,
        m.cpu_model,
        m.logical_cpus,
        if m.cpu_simd.is_empty() {
            "none detected".into()
        } else {
            m.cpu_simd.join(", ")
        },
        m.os
    );
    let c = &r.config;
    let _ = writeln!(
        s,
        "Protocol: {} seeded random views (seed {}), {}² image, tile {}×{}, k = {}, step {} voxel, \
         {}, {} timed repeats per view and variant, all variants interleaved per view; \
         wall-clock ms per frame, median (mean) over views of each view's median.\n",
        c.views,
        c.seed,
        c.size,
        c.tile_size,
        c.tile_size,
        c.k,
        c.step_voxels,
        if c.shading { "shaded" } else { "unshaded" },
        c.repeats
    );
    for n in &r.notes {
        let _ = writeln!(s, "- {n}");
    }
    if !r.notes.is_empty() {
        s.push('\n');
    }
    let names: Vec<&str> = r.datasets.iter().map(|d| d.name.as_str()).collect();
    let header = |s: &mut String, first: &str| {
        let _ = writeln!(s, "| {first} | {} |", names.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(names.len()));
    };
    let cell = |d: &DatasetReport, key: &str| -> String {
        match d.variant(key) {
            Some(v) if v.available => format!("{} ({})", fmt_ms(v.median_ms), fmt_ms(v.mean_ms)),
            Some(v) => match &v.error {
                Some(e) => format!("n/a ({})", e.split(';').next().unwrap_or(e)),
                None => "n/a".into(),
            },
            None => "—".into(),
        }
    };
    let _ = writeln!(
        s,
        "## Table 2 analogue: prefetching, layout, early termination (ms/frame)\n"
    );
    header(&mut s, "variant");
    for (key, label) in [
        ("no-prefetch", "w/o prefetch"),
        ("streaming", "w/ prefetch"),
        ("local", "local volume (linear layout, no ET)"),
        ("no-et", "w/ prefetch, w/o early termination"),
    ] {
        let cells: Vec<String> = r.datasets.iter().map(|d| cell(d, key)).collect();
        let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nThe same in process CPU time per frame (ms, all threads together; insensitive to \
         other programs sharing the cores):\n"
    );
    header(&mut s, "variant");
    for (key, label) in [
        ("no-prefetch", "w/o prefetch"),
        ("streaming", "w/ prefetch"),
        ("local", "local volume (linear layout, no ET)"),
        ("no-et", "w/ prefetch, w/o early termination"),
    ] {
        let cells: Vec<String> = r
            .datasets
            .iter()
            .map(|d| {
                d.variant(key)
                    .filter(|v| v.available)
                    .map(|v| fmt_ms(v.median_cpu_ms))
                    .unwrap_or_else(|| "n/a".into())
            })
            .collect();
        let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nThe paper's Table 2 (Cell B.E. 3.2 GHz, ms): w/o prefetch 224 / 210 / 133 / 76; \
         w/ prefetch 113 / 99 / 72 / 38; local volume 161 / 103 / 85 / 39; w/ prefetch w/o ET \
         179 / 112 / 88 / 41 (foot / aneurism / engine / fuel).\n"
    );
    let _ = writeln!(s, "Ratios to 'w/ prefetch' (median of per-view ratios):\n");
    header(&mut s, "variant");
    for key in ["no-prefetch", "local", "no-et"] {
        let cells: Vec<String> = r
            .datasets
            .iter()
            .map(|d| {
                d.variant(key)
                    .and_then(|v| v.ratio_to_streaming)
                    .map(|x| format!("{x:.2}"))
                    .unwrap_or_else(|| "n/a".into())
            })
            .collect();
        let _ = writeln!(s, "| {key} | {} |", cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\n(paper: w/o prefetch ≈ 1.98 / 2.12 / 1.85 / 2.00; local ÷ w/ prefetch w/o ET ≈ \
         0.90 / 0.92 / 0.97 / 0.95)\n"
    );

    let _ = writeln!(
        s,
        "## Figure 9 analogue: producer and consumer time (ms/frame)\n"
    );
    let _ = writeln!(
        s,
        "Producer = busy time of the traversal (octree → segments), summed over producer \
         threads; consumer = busy time of rendering, mean per consumer thread; frame = wall clock.\n"
    );
    let _ = writeln!(
        s,
        "| dataset | none: producer | none: consumer | none: frame | approx: producer | approx: consumer | approx: frame | approx+refine: producer | approx+refine: consumer | approx+refine: frame |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for d in &r.datasets {
        let mut row = vec![d.name.clone()];
        for key in ["k1", "approx", "streaming"] {
            match d.variant(key) {
                Some(v) if v.available => {
                    row.push(fmt_ms(v.producer_ms));
                    row.push(fmt_ms(v.consumer_ms));
                    row.push(fmt_ms(v.median_ms));
                }
                _ => row.extend(["n/a".to_string(), "n/a".into(), "n/a".into()]),
            }
        }
        let _ = writeln!(s, "| {} |", row.join(" | "));
    }
    let _ = writeln!(s, "\n(the paper gives Figure 9 as a chart only: without approximation the SPEs starve on the PPE; approximation alone cuts PPE time but raises SPE time; approximation + refining is best)\n");

    let _ = writeln!(
        s,
        "## Figure 10 analogue: load balance of the consumer threads\n"
    );
    let _ = writeln!(
        s,
        "| dataset | busy ms per consumer thread | stddev (% of mean) |"
    );
    let _ = writeln!(s, "|---|---|---|");
    for d in &r.datasets {
        if let Some(v) = d.variant("streaming").filter(|v| v.available) {
            let busy: Vec<String> = v
                .consumer_busy_per_thread_ms
                .iter()
                .map(|b| fmt_ms(Some(*b)))
                .collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                d.name,
                if busy.is_empty() {
                    "n/a".into()
                } else {
                    busy.join(", ")
                },
                v.load_balance_stddev_pct
                    .map(|x| format!("{x:.1}"))
                    .unwrap_or_else(|| "n/a".into())
            );
        } else {
            let _ = writeln!(s, "| {} | n/a | n/a |", d.name);
        }
    }
    let _ = writeln!(s, "\n(paper: 1.7 % average stddev among its 8 SPEs)\n");

    let _ = writeln!(
        s,
        "## Figure 11 analogue: streaming vs conventional vs reference (ms/frame)\n"
    );
    let _ = writeln!(s, "| dataset | streaming | volcast default | conventional | reference | default ÷ streaming | conventional ÷ streaming | reference ÷ streaming | CPU ms: streaming / conventional / reference |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for d in &r.datasets {
        let get = |k: &str| d.variant(k).filter(|v| v.available);
        let ratio = |k: &str| {
            get(k)
                .and_then(|v| v.ratio_to_streaming)
                .map(|x| format!("{x:.1}×"))
                .unwrap_or_else(|| "n/a".into())
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} / {} / {} |",
            d.name,
            cell(d, "streaming"),
            cell(d, "default"),
            cell(d, "conventional"),
            cell(d, "reference"),
            get("default")
                .and_then(|v| v.ratio_to_streaming)
                .map(|x| format!("{x:.2}×"))
                .unwrap_or_else(|| "n/a".into()),
            ratio("conventional"),
            ratio("reference"),
            fmt_ms(get("streaming").and_then(|v| v.median_cpu_ms)),
            fmt_ms(get("conventional").and_then(|v| v.median_cpu_ms)),
            fmt_ms(get("reference").and_then(|v| v.median_cpu_ms)),
        );
    }
    let _ = writeln!(
        s,
        "\n(paper: Cell B.E. about 10× faster than the same algorithm on a dual Xeon 3 GHz)\n"
    );

    let _ = writeln!(s, "## Work and quality per variant\n");
    let _ = writeln!(s, "| dataset | variant | median ms | CPU ms | samples/frame | samples/s per thread | rays ended early | skipped by hash | PSNR vs reference min / median (dB) | SIMD | threads |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for d in &r.datasets {
        for v in &d.variants {
            if !v.available {
                let _ = writeln!(
                    s,
                    "| {} | {} | not available: {} | | | | | | | | |",
                    d.name,
                    v.key,
                    v.error.as_deref().unwrap_or("no frames")
                );
                continue;
            }
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {} | {} |",
                d.name,
                v.key,
                fmt_ms(v.median_ms),
                fmt_ms(v.median_cpu_ms),
                fmt_count(v.samples_evaluated),
                fmt_count(v.samples_per_s_per_thread),
                fmt_count(v.rays_terminated_early),
                fmt_count(v.samples_skipped_by_hash),
                fmt_db(v.psnr_min_db),
                fmt_db(v.psnr_median_db),
                v.simd.as_deref().unwrap_or("?"),
                v.threads.map(|t| t.to_string()).unwrap_or_default()
            );
        }
    }
    let _ = writeln!(
        s,
        "\nTarget: PSNR of the default (`streaming`, early termination 0.99) against the reference \
         ≥ 45 dB on every view:\n"
    );
    for d in &r.datasets {
        if let Some(v) = d.variant("streaming").filter(|v| v.available) {
            let _ = writeln!(
                s,
                "- {}: minimum {} dB over {} views{}",
                d.name,
                fmt_db(v.psnr_min_db),
                v.per_view_ms.len(),
                match v.psnr_min_db {
                    Some(x) if x >= 45.0 => " (met)",
                    Some(_) => " (missed)",
                    None => "",
                }
            );
        }
    }
    let _ = writeln!(s, "\nVariants:\n");
    if let Some(d) = r.datasets.first() {
        for v in &d.variants {
            let _ = writeln!(s, "- `{}`: {} — `{}`", v.key, v.label, v.options);
        }
    }
    if !r.charts.is_empty() {
        let _ = writeln!(s, "\nCharts: {}", r.charts.join(", "));
    }
    s
}

/// Writes table2.png, fig9.png, fig10.png and fig11.png; returns their file names.
pub fn write_charts(r: &PaperReport, dir: &Path) -> Result<Vec<String>> {
    let groups: Vec<String> = r.datasets.iter().map(|d| d.name.clone()).collect();
    let series = |key: &str, name: &str, f: &dyn Fn(&VariantSummary) -> Option<f64>| Series {
        name: name.into(),
        values: r
            .datasets
            .iter()
            .map(|d| d.variant(key).filter(|v| v.available).and_then(f))
            .collect(),
    };
    let med = |v: &VariantSummary| v.median_ms;
    let mut files = vec![];
    let t2: Vec<Series> = [
        ("no-prefetch", "w/o prefetch"),
        ("streaming", "w/ prefetch"),
        ("local", "local volume (no ET)"),
        ("no-et", "w/ prefetch, w/o ET"),
    ]
    .iter()
    .map(|(k, n)| series(k, n, &med))
    .collect();
    charts::grouped_bars(
        &dir.join("table2.png"),
        &format!(
            "Table 2 analogue: median ms/frame, {}² ({})",
            r.config.size, r.machine.cpu_model
        ),
        "ms per frame",
        &groups,
        &t2,
        false,
    )?;
    files.push("table2.png".to_string());
    let mut f9 = vec![];
    for (k, n) in [
        ("k1", "none"),
        ("approx", "approx"),
        ("streaming", "approx+refine"),
    ] {
        f9.push(series(k, &format!("{n}: producer"), &|v| v.producer_ms));
        f9.push(series(k, &format!("{n}: consumer"), &|v| v.consumer_ms));
    }
    charts::grouped_bars(
        &dir.join("fig9.png"),
        "Figure 9 analogue: producer and consumer busy ms per frame",
        "ms per frame",
        &groups,
        &f9,
        false,
    )?;
    files.push("fig9.png".to_string());
    let nthreads = r
        .datasets
        .iter()
        .filter_map(|d| d.variant("streaming"))
        .map(|v| v.consumer_busy_per_thread_ms.len())
        .max()
        .unwrap_or(0);
    let f10: Vec<Series> = (0..nthreads)
        .map(|t| {
            series("streaming", &format!("thread {t}"), &|v| {
                v.consumer_busy_per_thread_ms.get(t).copied()
            })
        })
        .collect();
    charts::grouped_bars(
        &dir.join("fig10.png"),
        "Figure 10 analogue: busy ms per consumer thread (streaming)",
        "busy ms per frame",
        &groups,
        &f10,
        false,
    )?;
    files.push("fig10.png".to_string());
    let f11: Vec<Series> = [
        ("streaming", "streaming"),
        ("default", "volcast default"),
        ("conventional", "conventional"),
        ("reference", "reference"),
    ]
    .iter()
    .map(|(k, n)| series(k, n, &med))
    .collect();
    charts::grouped_bars(
        &dir.join("fig11.png"),
        "Figure 11 analogue: median ms/frame (log scale)",
        "ms per frame",
        &groups,
        &f11,
        true,
    )?;
    files.push("fig11.png".to_string());
    Ok(files)
}
