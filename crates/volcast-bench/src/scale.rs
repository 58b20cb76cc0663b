//! `volcast bench scale`: frame time and memory as the image grows (256² … 1024²) and as
//! the volume grows (256³, 512³, 1024³ — real data upsampled trilinearly, and said so).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::Serialize;
use volcast::kernel::VolumeLayout;
use volcast::options::{EngineKind, RenderOptions};

use crate::charts::{self, Line};
use crate::datasets::{self, DatasetSpec};
use crate::measure::{describe, Slot, Variant};
use crate::paper::{fmt_ms, scene_for, write_json};
use crate::summary::median;
use crate::system::{self, MachineInfo};
use crate::views::random_views;

#[derive(Debug, Clone)]
pub struct ScaleConfig {
    pub data_dir: Option<PathBuf>,
    /// Dataset file prefix and preset (foot, aneurism, engine, fuel).
    pub dataset: String,
    /// Image sides for the image sweep (at the dataset's own size).
    pub images: Vec<u32>,
    /// Cube sides for the volume sweep.
    pub volumes: Vec<usize>,
    /// Image side for the volume sweep.
    pub volume_image: u32,
    pub views: usize,
    pub seed: u64,
    pub repeats: usize,
    pub engines: Vec<EngineKind>,
    pub threads: Option<usize>,
    pub shading: bool,
    pub out_dir: PathBuf,
    pub charts: bool,
    pub command: String,
}

impl ScaleConfig {
    pub fn full(out_dir: PathBuf) -> ScaleConfig {
        ScaleConfig {
            data_dir: None,
            dataset: "aneurism".into(),
            images: vec![256, 384, 512, 768, 1024],
            volumes: vec![256, 512, 1024],
            volume_image: 512,
            views: 4,
            seed: 2008,
            repeats: 3,
            engines: vec![EngineKind::Streaming, EngineKind::Conventional],
            threads: None,
            shading: true,
            out_dir,
            charts: true,
            command: "volcast bench scale".into(),
        }
    }

    pub fn quick(out_dir: PathBuf) -> ScaleConfig {
        ScaleConfig {
            images: vec![32, 64],
            volumes: vec![64, 96],
            volume_image: 32,
            views: 1,
            repeats: 1,
            command: "volcast bench scale --quick".into(),
            ..ScaleConfig::full(out_dir)
        }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ImagePoint {
    pub engine: String,
    pub side: u32,
    pub pixels: u64,
    pub median_ms: Option<f64>,
    /// (ms / pixels) relative to the smallest image's: 1 = exactly linear in pixels.
    pub per_pixel_vs_smallest: Option<f64>,
    pub samples_evaluated: Option<f64>,
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct VolumePoint {
    pub engine: String,
    pub side: usize,
    pub voxels: u64,
    pub upsampled_from: Option<[usize; 3]>,
    pub image_side: u32,
    pub median_ms: Option<f64>,
    pub volume_bytes: u64,
    /// RSS with the volume loaded, before any renderer exists.
    pub rss_before_bytes: Option<u64>,
    /// Peak RSS while building the structures and rendering (VmHWM after a reset).
    pub peak_rss_bytes: Option<u64>,
    /// Peak minus before: what rendering added (structures, frame, threads).
    pub render_overhead_bytes: Option<u64>,
    /// Min–max octree: leaf (min, max) pairs.
    pub octree_bytes: u64,
    /// The stored bricks beyond the voxels (aprons, padding, the kernel's cell tables;
    /// a bricked copy when one is made).
    pub layout_extra_bytes: u64,
    /// octree / volume, in percent (the structures the skipping needs).
    pub octree_pct_of_volume: f64,
    /// (octree + layout extra) / volume, in percent.
    pub structures_pct_of_volume: f64,
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ScaleReport {
    pub protocol: &'static str,
    pub command: String,
    pub machine: MachineInfo,
    pub dataset: String,
    pub file: String,
    pub options: Vec<String>,
    pub views: usize,
    pub repeats: usize,
    pub peak_reset_works: bool,
    pub image_sweep: Vec<ImagePoint>,
    pub volume_sweep: Vec<VolumePoint>,
    pub charts: Vec<String>,
    pub notes: Vec<String>,
}

/// A least-squares line `y = a + b·x` and the largest relative distance of a point from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffineFit {
    pub a: f64,
    pub b: f64,
    pub max_rel_dev: f64,
}

/// Fits `y = a + b·x` to two or more points with distinct `x`.
pub fn affine_fit(points: &[(f64, f64)]) -> Option<AffineFit> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    let max_rel_dev = points
        .iter()
        .map(|&(x, y)| ((y - (a + b * x)) / (a + b * x)).abs())
        .fold(0.0, f64::max);
    Some(AffineFit { a, b, max_rel_dev })
}

fn variants(engines: &[EngineKind], threads: Option<usize>) -> Vec<Variant> {
    engines
        .iter()
        .map(|&e| {
            Variant::new(
                e.name(),
                e.name(),
                RenderOptions {
                    engine: e,
                    threads,
                    ..RenderOptions::default()
                },
            )
        })
        .collect()
}

pub fn run(config: &ScaleConfig, progress: &mut dyn FnMut(&str)) -> Result<ScaleReport> {
    let dir = datasets::find_data_dir(config.data_dir.as_deref())?;
    std::fs::create_dir_all(&config.out_dir)
        .with_context(|| format!("cannot create --out {}", config.out_dir.display()))?;
    let spec = DatasetSpec {
        name: config.dataset.clone(),
        preset: config.dataset.clone(),
        file_prefix: config.dataset.clone(),
        upsample_to: None,
    };
    let loaded = datasets::load(&dir, &spec)?;
    let file = loaded.file.display().to_string();
    let base = loaded.volume;
    let views = random_views(config.seed, config.views.max(1));
    let mut notes = vec![];

    // Image sweep: every size and engine interleaved per view and repeat.
    // Every engine renders the volume as the CLI and the peer comparison store it: in
    // 64³ bricks, the row-order array released.
    let bricks = volcast::bricks::DEFAULT_BRICK;
    notes.push(format!(
        "every volume stored in {bricks}³ bricks, its row-order array released (as the CLI \
         stores it)"
    ));
    let scene = scene_for(
        base.clone().into_bricked(bricks)?,
        &config.dataset,
        1.0,
        config.shading,
    )?;
    let mut slots: Vec<Slot> = variants(&config.engines, config.threads)
        .into_iter()
        .map(Slot::new)
        .collect();
    let sizes = &config.images;
    let mut ms: Vec<Vec<Vec<f64>>> = vec![vec![vec![]; sizes.len()]; slots.len()];
    let mut samples: Vec<Vec<Option<f64>>> = vec![vec![None; sizes.len()]; slots.len()];
    for slot in slots.iter_mut() {
        let cam = views[0].camera(&scene.volume, sizes[0], sizes[0])?;
        let _ = slot.render(&scene, &cam);
    }
    for (vi, view) in views.iter().enumerate() {
        for _ in 0..config.repeats.max(1) {
            for (zi, &side) in sizes.iter().enumerate() {
                let cam = view.camera(&scene.volume, side, side)?;
                for (si, slot) in slots.iter_mut().enumerate() {
                    if let Some((_, s)) = slot.render(&scene, &cam) {
                        ms[si][zi].push(s.wall_ms);
                        samples[si][zi] = Some(s.stats.samples_evaluated as f64);
                    }
                }
            }
        }
        progress(&format!(
            "scale: image sweep view {}/{}",
            vi + 1,
            views.len()
        ));
    }
    let mut image_sweep = vec![];
    for (si, slot) in slots.iter().enumerate() {
        let first = median(&ms[si][0]).map(|m| m / (sizes[0] as f64).powi(2));
        for (zi, &side) in sizes.iter().enumerate() {
            let m = median(&ms[si][zi]);
            let px = side as u64 * side as u64;
            image_sweep.push(ImagePoint {
                engine: slot.variant.key.clone(),
                side,
                pixels: px,
                median_ms: m,
                per_pixel_vs_smallest: m.zip(first).map(|(m, f)| (m / px as f64) / f),
                samples_evaluated: samples[si][zi],
                error: slot.error.clone(),
            });
        }
    }
    let options: Vec<String> = slots.iter().map(|s| describe(&s.variant.options)).collect();
    drop(slots);
    drop(scene);

    // Volume sweep: one size at a time, so the peak RSS belongs to that size.
    let peak_reset_works = system::reset_peak_rss();
    if !peak_reset_works {
        notes.push(
            "peak RSS could not be reset (/proc/self/clear_refs): peaks are cumulative".into(),
        );
    }
    let mut volume_sweep = vec![];
    for &n in &config.volumes {
        let dims = base.dims();
        let (volume, from) = if dims == [n, n, n] {
            (base.clone(), None)
        } else {
            let up =
                datasets::upsample_trilinear(&base, [n, n, n])?.with_spacing(base.spacing())?;
            (up, Some(dims))
        };
        if let Some(f) = from {
            notes.push(format!(
                "{n}³: {} {}x{}x{} upsampled trilinearly (real data, enlarged)",
                config.dataset, f[0], f[1], f[2]
            ));
        }
        let volume = volume.into_bricked(bricks)?;
        let volume_bytes = volume.size_bytes() as u64;
        // The bricks' aprons and padding: what storing the volume bricked adds.
        let apron_bytes = (volume.stored_bytes() - volume.size_bytes()) as u64;
        let scene = scene_for(volume, &config.dataset, 1.0, config.shading)?;
        for variant in variants(&config.engines, config.threads) {
            let engine = variant.options.engine;
            system::reset_peak_rss();
            let rss_before = system::rss_bytes();
            let mut slot = Slot::new(variant);
            let mut times = vec![];
            for view in &views {
                let cam = view.camera(&scene.volume, config.volume_image, config.volume_image)?;
                let _ = slot.render(&scene, &cam); // warm (first: builds the structures)
                for _ in 0..config.repeats.max(1) {
                    if let Some((_, s)) = slot.render(&scene, &cam) {
                        times.push(s.wall_ms);
                    }
                }
            }
            let peak = system::peak_rss_bytes();
            let leaf = slot.variant.options.leaf_size;
            // The octree's leaf ranges, plus the block mask's 4³ ranges, its bits (a byte
            // per 4³ block: one bit per 2³ sub-block) and its 8³ leaf boxes when the
            // engine uses them, plus the bins' boxes the streaming engine keeps.
            let octree_bytes = slot.bin_box_bytes() + {
                let mut r = volcast::Renderer::new();
                let mut b = r
                    .octree(&scene.volume, leaf)
                    .map(|t| t.minmax.bytes() as u64)
                    .unwrap_or(0);
                if slot.variant.options.block_mask && engine != EngineKind::Reference {
                    let block = volcast::kernel::blocks::BLOCK_SIZE;
                    b += r
                        .octree(&scene.volume, block)
                        .map(|t| {
                            // A byte per block, and a box per 8³ leaf (two blocks a side).
                            let boxes: usize = t.leaves.iter().map(|n| n.div_ceil(2)).product();
                            (t.minmax.bytes()
                                + t.minmax.len().div_ceil(4) * 4
                                + boxes * std::mem::size_of::<volcast::kernel::blocks::LeafBox>())
                                as u64
                        })
                        .unwrap_or(0);
                }
                b
            };
            drop(slot);
            let layout_extra_bytes = apron_bytes
                + VolumeLayout::from_options(&scene.volume, &RenderOptions::default())
                    .map(|l| l.extra_bytes() as u64)
                    .unwrap_or(0);
            let pct = |b: u64| 100.0 * b as f64 / volume_bytes.max(1) as f64;
            volume_sweep.push(VolumePoint {
                engine: engine.name().into(),
                side: n,
                voxels: (n * n * n) as u64,
                upsampled_from: from,
                image_side: config.volume_image,
                median_ms: median(&times),
                volume_bytes,
                rss_before_bytes: rss_before,
                peak_rss_bytes: peak,
                render_overhead_bytes: peak.zip(rss_before).map(|(p, b)| p.saturating_sub(b)),
                octree_bytes,
                layout_extra_bytes,
                octree_pct_of_volume: pct(octree_bytes),
                structures_pct_of_volume: pct(octree_bytes + layout_extra_bytes),
                error: if times.is_empty() {
                    Some("no frame rendered".into())
                } else {
                    None
                },
            });
            progress(&format!(
                "scale: volume {n}³ {}: {} ms",
                engine.name(),
                fmt_ms(median(&times))
            ));
        }
    }
    let mut report = ScaleReport {
        protocol: "scale",
        command: config.command.clone(),
        machine: MachineInfo::detect(),
        dataset: config.dataset.clone(),
        file,
        options,
        views: views.len(),
        repeats: config.repeats,
        peak_reset_works,
        image_sweep,
        volume_sweep,
        charts: vec![],
        notes,
    };
    if config.charts {
        match write_charts(&report, &config.out_dir) {
            Ok(f) => report.charts = f,
            Err(e) => report.notes.push(format!("charts not written: {e}")),
        }
    }
    write_json(&config.out_dir.join("scale.json"), &report)?;
    std::fs::write(config.out_dir.join("scale.md"), markdown(&report))
        .with_context(|| format!("cannot write {}", config.out_dir.join("scale.md").display()))?;
    Ok(report)
}

fn mib(b: Option<u64>) -> String {
    b.map(|b| format!("{:.1}", b as f64 / (1024.0 * 1024.0)))
        .unwrap_or_else(|| "n/a".into())
}

pub fn markdown(r: &ScaleReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# volcast — scaling with image and volume size\n");
    let _ = writeln!(
        s,
        "`{}` — {} — CPU: {} ({} logical CPUs). Dataset {} ({}), {} views × {} repeats, \
         interleaved per view in the image sweep.\n",
        r.command,
        r.machine.date_utc,
        r.machine.cpu_model,
        r.machine.logical_cpus,
        r.dataset,
        r.file,
        r.views,
        r.repeats
    );
    for o in &r.options {
        let _ = writeln!(s, "- options: `{o}`");
    }
    for n in &r.notes {
        let _ = writeln!(s, "- {n}");
    }
    let _ = writeln!(s, "\n## Image size\n");
    let _ = writeln!(s, "| engine | image | median ms | ms per Mpixel | per-pixel cost vs smallest | samples/frame |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for p in &r.image_sweep {
        let _ = writeln!(
            s,
            "| {} | {}² | {} | {} | {} | {} |",
            p.engine,
            p.side,
            p.median_ms
                .map(|m| fmt_ms(Some(m)))
                .unwrap_or_else(|| format!("n/a ({})", p.error.as_deref().unwrap_or(""))),
            fmt_ms(p.median_ms.map(|m| m / (p.pixels as f64 / 1e6))),
            p.per_pixel_vs_smallest
                .map(|x| format!("{x:.2}"))
                .unwrap_or_else(|| "n/a".into()),
            p.samples_evaluated
                .map(|x| format!("{:.1} M", x / 1e6))
                .unwrap_or_else(|| "n/a".into())
        );
    }
    let worst = r
        .image_sweep
        .iter()
        .filter(|p| p.engine == "streaming")
        .filter_map(|p| p.per_pixel_vs_smallest)
        .map(|x| (x - 1.0).abs())
        .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
    let _ = writeln!(
        s,
        "\nTarget: frame time within ±25 % of linear in pixel count (per-pixel cost 0.75–1.25 of \
         the smallest image's). Streaming's largest deviation: {}.\n",
        worst
            .map(|w| format!(
                "{:.0} %{}",
                100.0 * w,
                if w <= 0.25 { " (met)" } else { " (missed)" }
            ))
            .unwrap_or_else(|| "n/a".into())
    );
    let points: Vec<(f64, f64)> = r
        .image_sweep
        .iter()
        .filter(|p| p.engine == "streaming")
        .filter_map(|p| Some((p.pixels as f64, p.median_ms?)))
        .collect();
    if let Some(fit) = affine_fit(&points) {
        let _ = writeln!(
            s,
            "Streaming's frame time against the least-squares line ms = a + b·pixels \
             (a = {:.2} ms per frame, b = {:.1} ms per Mpixel): every image within {:.0} % \
             of it. The per-pixel cost falls with size: a per-frame part is spread over more \
             pixels, and denser rays share more cache lines.\n",
            fit.a,
            fit.b * 1e6,
            100.0 * fit.max_rel_dev
        );
    }
    let _ = writeln!(s, "## Volume size\n");
    let _ = writeln!(s, "| engine | volume | source | median ms | volume MiB | RSS before MiB | peak RSS MiB | peak − before MiB | octree MiB (% of volume) | bricks beyond the voxels MiB | structures % of volume |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for p in &r.volume_sweep {
        let _ = writeln!(
            s,
            "| {} | {}³ | {} | {} | {} | {} | {} | {} | {} ({:.1} %) | {} | {:.1} % |",
            p.engine,
            p.side,
            p.upsampled_from
                .map(|f| format!("upsampled from {}x{}x{}", f[0], f[1], f[2]))
                .unwrap_or_else(|| "file".into()),
            fmt_ms(p.median_ms),
            mib(Some(p.volume_bytes)),
            mib(p.rss_before_bytes),
            mib(p.peak_rss_bytes),
            mib(p.render_overhead_bytes),
            mib(Some(p.octree_bytes)),
            p.octree_pct_of_volume,
            mib(Some(p.layout_extra_bytes)),
            p.structures_pct_of_volume
        );
    }
    let _ = writeln!(
        s,
        "\nTarget: acceleration memory ≤ 15 % over the raw volume. The volume is stored in \
         {bricks}³ bricks (its row-order array released); their aprons and the kernel's cell \
         tables are the \"bricks beyond the voxels\" column. \"structures\" adds them to the \
         octree column (octree ranges, block mask, leaf boxes, bin boxes).",
        bricks = volcast::bricks::DEFAULT_BRICK
    );
    let _ = writeln!(s, "\nImage side {} in the volume sweep. \"peak − before\" is what rendering added to the process (structures, frame buffers, thread stacks, allocator slack).", r.volume_sweep.first().map(|p| p.image_side).unwrap_or(0));
    if !r.charts.is_empty() {
        let _ = writeln!(s, "\nCharts: {}", r.charts.join(", "));
    }
    s
}

fn write_charts(r: &ScaleReport, dir: &std::path::Path) -> Result<Vec<String>> {
    let mut engines: Vec<String> = r.image_sweep.iter().map(|p| p.engine.clone()).collect();
    engines.dedup();
    let mut lines: Vec<Line> = engines
        .iter()
        .map(|e| Line {
            name: e.clone(),
            points: r
                .image_sweep
                .iter()
                .filter(|p| &p.engine == e)
                .filter_map(|p| Some((p.pixels as f64, p.median_ms?)))
                .collect(),
        })
        .collect();
    if let Some(first) = lines.first().and_then(|l| l.points.first().copied()) {
        let ideal = r
            .image_sweep
            .iter()
            .filter(|p| p.engine == engines[0])
            .map(|p| (p.pixels as f64, first.1 * p.pixels as f64 / first.0))
            .collect();
        lines.push(Line {
            name: format!("linear in pixels (from {})", engines[0]),
            points: ideal,
        });
    }
    charts::lines(
        &dir.join("scale_image.png"),
        &format!("Frame time vs image size ({})", r.dataset),
        "pixels",
        "ms per frame",
        &lines,
        true,
        true,
    )?;
    let mut vlines: Vec<Line> = engines
        .iter()
        .map(|e| Line {
            name: format!("{e}: ms per frame"),
            points: r
                .volume_sweep
                .iter()
                .filter(|p| &p.engine == e)
                .filter_map(|p| Some((p.voxels as f64, p.median_ms?)))
                .collect(),
        })
        .collect();
    vlines.push(Line {
        name: "volume MiB".into(),
        points: r
            .volume_sweep
            .iter()
            .filter(|p| p.engine == engines[0])
            .map(|p| (p.voxels as f64, p.volume_bytes as f64 / 1048576.0))
            .collect(),
    });
    vlines.push(Line {
        name: "peak RSS MiB".into(),
        points: r
            .volume_sweep
            .iter()
            .filter(|p| p.engine == engines[0])
            .filter_map(|p| Some((p.voxels as f64, p.peak_rss_bytes? as f64 / 1048576.0)))
            .collect(),
    });
    charts::lines(
        &dir.join("scale_volume.png"),
        &format!(
            "Frame time and memory vs volume size ({}, upsampled)",
            r.dataset
        ),
        "voxels",
        "ms per frame / MiB",
        &vlines,
        true,
        true,
    )?;
    Ok(vec!["scale_image.png".into(), "scale_volume.png".into()])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_fit_of_hand_computed_points() {
        let f = affine_fit(&[(1.0, 3.0), (2.0, 5.0), (3.0, 7.0)]).unwrap();
        assert!((f.a - 1.0).abs() < 1e-12 && (f.b - 2.0).abs() < 1e-12);
        assert!(f.max_rel_dev < 1e-12);
        // Mean (2, 3), Sxx 8, Sxy 10: b = 1.25, a = 0.5; the line gives 0.5, 3, 5.5.
        let f = affine_fit(&[(0.0, 1.0), (2.0, 2.0), (4.0, 6.0)]).unwrap();
        assert!((f.b - 1.25).abs() < 1e-12 && (f.a - 0.5).abs() < 1e-12);
        assert!((f.max_rel_dev - 1.0).abs() < 1e-12);
        assert_eq!(affine_fit(&[(1.0, 2.0)]), None);
        assert_eq!(affine_fit(&[(1.0, 2.0), (1.0, 3.0)]), None);
    }
}
