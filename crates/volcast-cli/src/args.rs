//! Flags shared by the subcommands that load and render volumes.

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use volcast::camera::Orbit;
use volcast::options::{
    Approximation, Assignment, Emptiness, Gathers, Pipeline, Prop1Policy, SimdChoice, TableLookup,
};
use volcast::{EngineKind, RenderOptions, VoxelType};
use volcast_io::{LoadOptions, Loaded};

/// The built-in volume rendered when no input is given.
pub const DEFAULT_INPUT: &str = "builtin:shepp-logan";

#[derive(Args, Debug, Clone)]
pub struct VolumeArgs {
    /// Dimensions X,Y,Z of a headerless raw file (overrides the file name).
    #[arg(long, value_name = "X,Y,Z")]
    pub dims: Option<String>,
    /// Voxel type of a raw file: uint8, uint16, int16, float32.
    #[arg(long = "type", value_name = "TYPE")]
    pub voxel_type: Option<String>,
    /// Voxel spacing X,Y,Z (overrides the file's).
    #[arg(long, value_name = "X,Y,Z")]
    pub spacing: Option<String>,
    /// Which DICOM series to read from a folder holding several (number or UID).
    #[arg(long)]
    pub series: Option<String>,
    /// Read uncompressed raw, NRRD and MetaImage data into memory instead of memory-mapping
    /// the file (use when the file may change while volcast runs).
    #[arg(long)]
    pub no_mmap: bool,
}

fn parse_triple<T: std::str::FromStr>(flag: &str, s: &str) -> Result<[T; 3]> {
    let parts: Vec<&str> = s.split([',', 'x']).collect();
    if parts.len() != 3 {
        bail!("{flag} '{s}' needs three values like 256,256,128");
    }
    let mut out = Vec::with_capacity(3);
    for p in parts {
        out.push(
            p.trim()
                .parse::<T>()
                .map_err(|_| anyhow!("{flag} '{s}': '{p}' is not a number"))?,
        );
    }
    Ok([out.remove(0), out.remove(0), out.remove(0)])
}

impl VolumeArgs {
    #[allow(clippy::needless_update)] // LoadOptions grows with the readers
    pub fn load_options(&self) -> Result<LoadOptions> {
        let dims = self
            .dims
            .as_deref()
            .map(|s| parse_triple::<usize>("--dims", s))
            .transpose()?;
        let voxel_type = self
            .voxel_type
            .as_deref()
            .map(|s| {
                VoxelType::parse(s).ok_or_else(|| {
                    anyhow!("--type '{s}' is unknown; use uint8, uint16, int16 or float32")
                })
            })
            .transpose()?;
        let spacing = self
            .spacing
            .as_deref()
            .map(|s| parse_triple::<f64>("--spacing", s))
            .transpose()?;
        if let Some(s) = spacing {
            if s.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                bail!("--spacing {s:?} must be finite and positive");
            }
        }
        Ok(LoadOptions {
            dims,
            voxel_type,
            spacing,
            series: self.series.clone(),
            no_mmap: self.no_mmap,
            ..LoadOptions::default()
        })
    }

    pub fn load(&self, input: &str) -> Result<Loaded> {
        Ok(volcast_io::load(input, &self.load_options()?)?)
    }
}

#[derive(Args, Debug, Clone)]
pub struct CameraArgs {
    /// Image size WIDTHxHEIGHT in pixels.
    #[arg(long, default_value = "512x512", value_name = "WxH")]
    pub size: String,
    /// Turn the view about the volume's vertical (z) axis, in degrees.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub azimuth: f64,
    /// Raise the eye above the horizontal, in degrees.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub elevation: f64,
    /// Magnification; 1 fits the whole volume.
    #[arg(long, default_value_t = 1.0)]
    pub zoom: f64,
    /// Orthographic instead of perspective projection.
    #[arg(long)]
    pub ortho: bool,
    /// Vertical field of view of the perspective camera, in degrees.
    #[arg(long, default_value_t = 30.0)]
    pub fov: f64,
}

impl CameraArgs {
    pub fn size(&self) -> Result<(u32, u32)> {
        let (w, h) = self
            .size
            .split_once(['x', 'X'])
            .ok_or_else(|| anyhow!("--size '{}' must look like 512x512", self.size))?;
        let parse = |s: &str| -> Result<u32> {
            s.trim()
                .parse::<u32>()
                .map_err(|_| anyhow!("--size '{}' must look like 512x512", self.size))
        };
        let (w, h) = (parse(w)?, parse(h)?);
        let max = volcast::camera::MAX_IMAGE_SIDE;
        if w == 0 || h == 0 || w > max || h > max {
            bail!("--size {w}x{h}: each side must be between 1 and {max}");
        }
        Ok((w, h))
    }

    pub fn orbit(&self) -> Result<Orbit> {
        for (flag, v) in [
            ("--azimuth", self.azimuth),
            ("--elevation", self.elevation),
            ("--zoom", self.zoom),
            ("--fov", self.fov),
        ] {
            if !v.is_finite() {
                bail!("{flag} {v} is not a finite number");
            }
        }
        if self.zoom <= 0.0 {
            bail!("--zoom {} must be positive", self.zoom);
        }
        if !(self.fov > 0.0 && self.fov < 179.0) {
            bail!("--fov {} must be between 0 and 179 degrees", self.fov);
        }
        Ok(Orbit {
            azimuth_deg: self.azimuth,
            elevation_deg: self.elevation,
            zoom: self.zoom,
            orthographic: self.ortho,
            fov_y_deg: self.fov,
            pan: [0.0, 0.0],
        })
    }
}

/// The engines' knobs (paper defaults).
#[derive(Args, Debug, Clone)]
pub struct EngineArgs {
    /// reference (exact, slow), conventional, or streaming (the paper's engine).
    #[arg(long)]
    pub engine: Option<String>,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Early ray termination threshold in (0, 1], or "off".
    #[arg(long, value_name = "T|off")]
    pub early_termination: Option<String>,
    /// Tile side in pixels.
    #[arg(long)]
    pub tile_size: Option<u32>,
    /// Approximation interval: traverse every k-th ray (1 = every ray).
    #[arg(long)]
    pub k: Option<u32>,
    /// Refining by the leaf hash table: on or off.
    #[arg(long, value_name = "on|off")]
    pub refine: Option<String>,
    /// Block mask (skip empty 4³ blocks inside occupied leaves): on or off.
    #[arg(long, value_name = "on|off")]
    pub block_mask: Option<String>,
    /// Narrow the block mask to 2³ sub-blocks (tested on the voxels once per transfer
    /// function): on or off.
    #[arg(long, value_name = "on|off")]
    pub sub_blocks: Option<String>,
    /// The producer tests each 8³ leaf's box of kept sub-blocks instead of the whole
    /// leaf: on or off.
    #[arg(long, value_name = "on|off")]
    pub leaf_boxes: Option<String>,
    /// The producer projects each 4³ or 2³ group of occupied, whole leaves as one box:
    /// on or off.
    #[arg(long, value_name = "on|off")]
    pub merged_leaves: Option<String>,
    /// Size of the refining table as a power of two.
    #[arg(long)]
    pub hash_bits: Option<u32>,
    /// Seed of the refining hash.
    #[arg(long)]
    pub hash_seed: Option<u64>,
    /// Octree leaf side in voxels (power of two).
    #[arg(long)]
    pub leaf_size: Option<usize>,
    /// Volume layout: bricks (the default for render and orbit: the volume stored in
    /// bricks, its row-order array released; 4.7 % more memory for 64³ bricks), linear
    /// (row order, as loaded) or bricked (row order plus a bricked copy).
    #[arg(long, value_name = "bricks|linear|bricked")]
    pub layout: Option<String>,
    /// Brick side in cells (default 64 for --layout bricks, 32 for the bricked copy).
    #[arg(long)]
    pub brick_size: Option<usize>,
    /// DVR batches right after one the block mask kept whole skip its test: on or off.
    #[arg(long, value_name = "on|off")]
    pub block_trust: Option<String>,
    /// The bricked copy on transparent huge pages (Linux): on or off.
    #[arg(long, value_name = "on|off")]
    pub huge_pages: Option<String>,
    /// Software prefetch of upcoming bricks: on or off.
    #[arg(long, value_name = "on|off")]
    pub prefetch: Option<String>,
    /// Tile assignment: dynamic (each thread its own run of the Z order, taking from the others' when done; default) or static (Z order, the paper).
    #[arg(long, value_name = "static|dynamic")]
    pub assignment: Option<String>,
    /// Pipeline: split (producer and consumer threads) or fused.
    #[arg(long, value_name = "split|fused")]
    pub pipeline: Option<String>,
    /// Producer threads of the split pipeline.
    #[arg(long)]
    pub producers: Option<usize>,
    /// SIMD path: auto, scalar, avx2, avx512.
    #[arg(long)]
    pub simd: Option<String>,
    /// How the AVX2 path fetches voxels: auto (scalar loads), instructions (the gather
    /// instructions) or loads. The same pixels either way.
    #[arg(long, value_name = "auto|instructions|loads")]
    pub gathers: Option<String>,
    /// How the fast engines classify a sample: nearest (the table entry nearest its
    /// value, default) or linear (the two entries around it interpolated, as the
    /// reference renderer; about 5 % slower).
    #[arg(long, value_name = "nearest|linear")]
    pub table_lookup: Option<String>,
    /// How the approximation finds a subtile's leaves: frustum (exact, default) or
    /// corners (the paper's literal four corner rays; can miss leaves).
    #[arg(long, value_name = "frustum|corners")]
    pub approximation: Option<String>,
    /// When Proposition 1 fails: auto (fall back only for corners), always, never.
    #[arg(long, value_name = "auto|always|never")]
    pub prop1: Option<String>,
    /// Emptiness test: opacity (from the transfer function) or raw:N (max value below N).
    #[arg(long, value_name = "opacity|raw:N")]
    pub emptiness: Option<String>,
}

fn on_off(flag: &str, s: &str) -> Result<bool> {
    match s {
        "on" | "true" | "yes" | "1" => Ok(true),
        "off" | "false" | "no" | "0" => Ok(false),
        _ => bail!("{flag} '{s}' must be on or off"),
    }
}

impl EngineArgs {
    /// The brick side to store the volume with (`--layout bricks`, the default), or
    /// `None` to keep it in row order.
    pub fn stored_bricks(&self) -> Option<usize> {
        match self.layout.as_deref() {
            None | Some("bricks") => {
                Some(self.brick_size.unwrap_or(volcast::bricks::DEFAULT_BRICK))
            }
            _ => None,
        }
    }

    /// `volume` (loaded from `input`) as `--layout` stores it: in bricks by default (1.05–1.17×
    /// faster frames for 4.7 % more memory; the row-order array, or the file's mapping,
    /// is released), else as loaded.
    /// Where bricks would cost more than they give (beyond the SIMD paths' reach, or
    /// over half the available memory) the volume stays in row order, with a note.
    pub fn store(&self, volume: volcast::Volume, input: &str) -> Result<volcast::Volume> {
        let Some(b) = self.stored_bricks() else {
            return Ok(volume);
        };
        let bytes = volume.voxel_type().size_bytes();
        if let Some(why) = volcast::bricks::refused(volume.dims(), bytes, b, available_memory()) {
            eprintln!("volcast: {input}: kept in row order ({why})");
            return Ok(volume);
        }
        volume
            .into_bricked(b)
            .with_context(|| format!("{input}: cannot store the volume in bricks of {b}"))
    }

    pub fn options(&self) -> Result<RenderOptions> {
        let mut o = RenderOptions::default();
        if let Some(e) = &self.engine {
            o.engine = EngineKind::parse(e).ok_or_else(|| {
                anyhow!("--engine '{e}' is unknown; use reference, conventional or streaming")
            })?;
        }
        o.threads = self.threads.or(o.threads);
        if let Some(t) = &self.early_termination {
            o.early_termination = if t == "off" {
                None
            } else {
                Some(t.parse::<f64>().map_err(|_| {
                    anyhow!("--early-termination '{t}' must be a number in (0, 1] or off")
                })?)
            };
        }
        if let Some(v) = self.tile_size {
            o.tile_size = v;
        }
        if let Some(v) = self.k {
            o.k = v;
        }
        if let Some(v) = &self.refine {
            o.refine = on_off("--refine", v)?;
        }
        if let Some(v) = &self.block_mask {
            o.block_mask = on_off("--block-mask", v)?;
        }
        if let Some(v) = &self.sub_blocks {
            o.sub_blocks = on_off("--sub-blocks", v)?;
        }
        if let Some(v) = &self.leaf_boxes {
            o.leaf_boxes = on_off("--leaf-boxes", v)?;
        }
        if let Some(v) = &self.merged_leaves {
            o.merged_leaves = on_off("--merged-leaves", v)?;
        }
        if let Some(v) = self.hash_bits {
            o.hash_bits = v;
        }
        if let Some(v) = self.hash_seed {
            o.hash_seed = v;
        }
        if let Some(v) = self.leaf_size {
            o.leaf_size = v;
        }
        if let Some(v) = &self.layout {
            o.bricked = match v.as_str() {
                "bricked" => true,
                "linear" | "bricks" => false,
                _ => bail!("--layout '{v}' must be bricks, linear or bricked"),
            };
        }
        if let Some(v) = &self.block_trust {
            o.block_trust = on_off("--block-trust", v)?;
        }
        if let Some(v) = &self.huge_pages {
            o.huge_pages = on_off("--huge-pages", v)?;
        }
        if let Some(v) = self.brick_size {
            o.brick_size = v;
        }
        if let Some(v) = &self.prefetch {
            o.prefetch = on_off("--prefetch", v)?;
        }
        if let Some(v) = &self.assignment {
            o.assignment = match v.as_str() {
                "static" => Assignment::StaticZOrder,
                "dynamic" => Assignment::Dynamic,
                _ => bail!("--assignment '{v}' must be static or dynamic"),
            };
        }
        if let Some(v) = &self.pipeline {
            o.pipeline = match v.as_str() {
                "split" => Pipeline::Split,
                "fused" => Pipeline::Fused,
                _ => bail!("--pipeline '{v}' must be split or fused"),
            };
        }
        if let Some(v) = self.producers {
            o.producers = v;
        }
        if let Some(v) = &self.simd {
            o.simd = match v.as_str() {
                "auto" => SimdChoice::Auto,
                "scalar" => SimdChoice::Scalar,
                "avx2" => SimdChoice::Avx2,
                "avx512" => SimdChoice::Avx512,
                _ => bail!("--simd '{v}' must be auto, scalar, avx2 or avx512"),
            };
        }
        if let Some(v) = &self.gathers {
            o.gathers = Gathers::parse(v)
                .ok_or_else(|| anyhow!("--gathers '{v}' must be auto, instructions or loads"))?;
        }
        if let Some(v) = &self.table_lookup {
            o.table_lookup = TableLookup::parse(v)
                .ok_or_else(|| anyhow!("--table-lookup '{v}' must be nearest or linear"))?;
        }
        if let Some(v) = &self.approximation {
            o.approximation = Approximation::parse(v)
                .ok_or_else(|| anyhow!("--approximation '{v}' must be frustum or corners"))?;
        }
        if let Some(v) = &self.prop1 {
            o.prop1 = Prop1Policy::parse(v)
                .ok_or_else(|| anyhow!("--prop1 '{v}' must be auto, always or never"))?;
        }
        if let Some(v) = &self.emptiness {
            o.emptiness = if v == "opacity" {
                Emptiness::Opacity
            } else if let Some(n) = v.strip_prefix("raw:") {
                Emptiness::RawBelow(
                    n.parse()
                        .with_context(|| format!("--emptiness '{v}': '{n}' is not an integer"))?,
                )
            } else {
                bail!("--emptiness '{v}' must be opacity or raw:N");
            };
        }
        o.validate()?;
        Ok(o)
    }
}

/// Parses a colour: a name, `#rrggbb`, `r,g,b` in 0–1, or `transparent` (→ `None`).
pub fn parse_color(s: &str) -> Result<Option<[f32; 3]>> {
    if let Some(c) = volcast::frame::parse_color_name(s) {
        return Ok(c);
    }
    if let Ok(t) = parse_triple::<f32>("--background", s) {
        if t.iter().all(|v| (0.0..=1.0).contains(v)) {
            return Ok(Some(t));
        }
    }
    bail!("--background '{s}' must be black, white, gray, transparent, #rrggbb or r,g,b in 0..1")
}

/// The preset that suits a file, by its name (the paper datasets), else `grayscale`.
pub fn default_tf_for(input: &str) -> &'static str {
    if input.starts_with("builtin:shepp-logan") {
        return "shepp-logan";
    }
    let name = std::path::Path::new(input)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    for p in ["foot", "aneurism", "engine", "fuel"] {
        if name.starts_with(p) {
            return p;
        }
    }
    "grayscale"
}

/// Bytes of memory the system can still give (Linux `MemAvailable`); `None` elsewhere.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
