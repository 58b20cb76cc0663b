//! The engines' knobs, named as in the paper (DESIGN.md §3).

use crate::VolcastError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineKind {
    /// Plain double-precision ray marcher: defines the correct image.
    Reference,
    /// The fast kernels with inline per-ray octree traversal, no streaming.
    Conventional,
    /// The paper's producer/consumer ray caster.
    Streaming,
}

impl EngineKind {
    pub fn parse(s: &str) -> Option<EngineKind> {
        match s.to_ascii_lowercase().as_str() {
            "reference" => Some(EngineKind::Reference),
            "conventional" => Some(EngineKind::Conventional),
            "streaming" => Some(EngineKind::Streaming),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Reference => "reference",
            EngineKind::Conventional => "conventional",
            EngineKind::Streaming => "streaming",
        }
    }
}

/// How tiles go to render workers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Assignment {
    /// Round-robin in Z (Morton) order, fixed before the frame (the paper).
    StaticZOrder,
    /// Each worker walks its own contiguous run of the Z order, then takes tiles from the
    /// far end of the others' (`tiles::TileQueue`).
    Dynamic,
}

/// How the streaming engine's stages map onto threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pipeline {
    /// Producer thread(s) feed consumer threads through bounded queues (the paper).
    Split,
    /// Each worker produces and renders its own tiles.
    Fused,
}

/// How the approximation (k > 1) finds a subtile's non-empty leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Approximation {
    /// Every occupied leaf meeting the frustum of the subtile's pixel rays: never misses
    /// a leaf, whatever the camera (the default).
    Frustum,
    /// The paper's literal scheme: leaves crossed by the 4 corner rays, each projected
    /// onto its ray, united. Can miss leaves (see docs/engine.md); kept for benchmarks.
    Corners,
}

impl Approximation {
    pub fn parse(s: &str) -> Option<Approximation> {
        match s.to_ascii_lowercase().as_str() {
            "frustum" | "conservative" => Some(Approximation::Frustum),
            "corners" | "literal" | "paper" => Some(Approximation::Corners),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Approximation::Frustum => "frustum",
            Approximation::Corners => "corners",
        }
    }
}

/// What a frame does when the camera breaks Proposition 1 for the requested k.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prop1Policy {
    /// Fall back (smaller k, or per-ray traversal) only for the literal corner scheme,
    /// whose correctness rests on the proposition; the frustum scheme is exact for any
    /// camera and keeps k. The check is recorded in the stats either way.
    Auto,
    /// Always fall back when the condition fails (the paper's rule).
    Always,
    /// Never fall back (for measuring what the literal scheme misses).
    Never,
}

impl Prop1Policy {
    pub fn parse(s: &str) -> Option<Prop1Policy> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Some(Prop1Policy::Auto),
            "always" | "on" | "enforce" => Some(Prop1Policy::Always),
            "never" | "off" => Some(Prop1Policy::Never),
            _ => None,
        }
    }
}

/// Which SIMD code path the fast engines use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdChoice {
    Auto,
    Scalar,
    Avx2,
    Avx512,
}

/// How the AVX2 path fetches voxels and table entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gathers {
    /// Scalar loads: on the AVX2 path's CPUs measured so far, gather instructions are
    /// microcoded and slower (Zen 1: 8 ns per `vpgatherdd ymm` against 2.4 ns for eight
    /// loads sharing their indices; frames 1.10–1.19× faster, session 13).
    Auto,
    /// The gather instructions (`vpgatherdd`, `vpgatherdq`).
    Instructions,
    /// Scalar loads, one per lane.
    Loads,
}

impl Gathers {
    pub fn parse(s: &str) -> Option<Gathers> {
        match s {
            "auto" => Some(Gathers::Auto),
            "instructions" => Some(Gathers::Instructions),
            "loads" => Some(Gathers::Loads),
            _ => None,
        }
    }

    /// Whether the AVX2 path uses scalar loads.
    pub fn loads(self) -> bool {
        self != Gathers::Instructions
    }
}

/// How the fast kernels read the classification table at a sample's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableLookup {
    /// The entry nearest the value's table position: at most half an entry from it (a
    /// 32nd of a grey level on 8-bit data). Unshaded frames 1.05× faster on foot and
    /// engine, PSNR against the reference 0.1–0.2 dB lower (session 20).
    Nearest,
    /// The two entries around the position, interpolated, as the reference renderer.
    Linear,
}

impl TableLookup {
    pub fn parse(s: &str) -> Option<TableLookup> {
        match s {
            "nearest" => Some(TableLookup::Nearest),
            "linear" => Some(TableLookup::Linear),
            _ => None,
        }
    }
}

/// What makes an octree node empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Emptiness {
    /// Zero opacity over the node's value range under the current transfer function.
    Opacity,
    /// Node maximum below a raw-value threshold (the paper's alternative).
    RawBelow(i64),
}

#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    pub engine: EngineKind,
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Stop a ray once its opacity reaches this; `None` disables early termination.
    pub early_termination: Option<f64>,
    pub tile_size: u32,
    /// Approximation interval: traverse every k-th ray; 1 disables approximation.
    pub k: u32,
    pub refine: bool,
    /// Size of the refining bit table as a power of two.
    pub hash_bits: u32,
    pub hash_seed: u64,
    pub leaf_size: usize,
    pub bricked: bool,
    pub brick_size: usize,
    pub prefetch: bool,
    pub assignment: Assignment,
    pub pipeline: Pipeline,
    pub producers: usize,
    pub simd: SimdChoice,
    pub emptiness: Emptiness,
    /// How approximated subtiles find their leaves.
    pub approximation: Approximation,
    /// When the paper's Proposition 1 (checked every frame) lowers k.
    pub prop1: Prop1Policy,
    /// Drop samples in empty 4³ blocks inside occupied leaves before fetching their
    /// voxels (kernel/blocks.rs; DVR and MIP).
    pub block_mask: bool,
    /// Narrow the block mask to 2³ sub-blocks, tested on the voxels once per
    /// classification (kernel/blocks.rs).
    pub sub_blocks: bool,
    /// The producer tests each 8³ leaf's box of kept sub-blocks instead of the whole
    /// leaf (with the block mask; producer.rs).
    pub leaf_boxes: bool,
    /// The frustum scheme projects a 4³ or 2³ group of occupied, whole leaves as one box
    /// (producer.rs): the same rays meet it, with a fraction of the footprints.
    pub merged_leaves: bool,
    /// The bricked copy (`bricked`) allocated on transparent huge pages (Linux;
    /// kernel/huge_pages.rs). The linear layout reads the volume's own pages as they are.
    pub huge_pages: bool,
    /// DVR batches right after one the block mask kept whole skip its test (AVX-512 and
    /// AVX2; kernel/blocks.rs `TRUSTED_AFTER_FULL`): exact, 1–6 % faster frames, a few
    /// more samples evaluated.
    pub block_trust: bool,
    /// How the AVX2 path fetches voxels and table entries (the AVX-512 path always uses
    /// its gather instructions): the same pixels either way.
    pub gathers: Gathers,
    /// How the fast kernels read the classification table (the reference renderer
    /// always interpolates).
    pub table_lookup: TableLookup,
}

impl Default for RenderOptions {
    fn default() -> RenderOptions {
        RenderOptions {
            engine: EngineKind::Streaming,
            threads: None,
            early_termination: Some(0.99),
            tile_size: 16,
            k: 8,
            // Measured: with the block mask the refining hash skips nothing more and
            // costs 11–18 % of the frame (docs/performance.md), so it is opt-in.
            refine: false,
            hash_bits: 10,
            hash_seed: 0x5eed,
            leaf_size: 8,
            // Measured: bricks are 5–14 % faster than the linear layout here, but they
            // are a second copy of the volume (docs/kernel.md), so the paper's layout is
            // opt-in.
            bricked: false,
            brick_size: 32,
            // Measured: software prefetch is 0–3.5 % slower than the hardware
            // prefetcher alone here (docs/performance.md); the paper's technique is opt-in.
            prefetch: false,
            // Measured: a shared tile queue is 2–5 % faster than the paper's static
            // Z-order split on whole frames (docs/performance.md); static is opt-in.
            assignment: Assignment::Dynamic,
            pipeline: Pipeline::Fused,
            producers: 1,
            simd: SimdChoice::Auto,
            emptiness: Emptiness::Opacity,
            approximation: Approximation::Frustum,
            prop1: Prop1Policy::Auto,
            block_mask: true,
            sub_blocks: true,
            leaf_boxes: true,
            merged_leaves: true,
            huge_pages: true,
            block_trust: true,
            gathers: Gathers::Auto,
            table_lookup: TableLookup::Nearest,
        }
    }
}

impl RenderOptions {
    /// Checks ranges that do not depend on the image.
    pub fn validate(&self) -> Result<(), VolcastError> {
        let bad = |m: String| Err(VolcastError::InvalidOption(m));
        if self.threads == Some(0) {
            return bad("--threads must be at least 1".into());
        }
        if let Some(t) = self.threads {
            if t > 1024 {
                return bad(format!("--threads {t} is more than 1024"));
            }
        }
        if let Some(e) = self.early_termination {
            if !(e.is_finite() && e > 0.0 && e <= 1.0) {
                return bad(format!(
                    "--early-termination {e} must be in (0, 1] (or off)"
                ));
            }
        }
        if self.tile_size == 0 || self.tile_size > 4096 {
            return bad(format!(
                "--tile-size {} must be between 1 and 4096",
                self.tile_size
            ));
        }
        if self.k == 0 || self.k > 256 {
            return bad(format!("--k {} must be between 1 and 256", self.k));
        }
        if self.hash_bits == 0 || self.hash_bits > 24 {
            return bad(format!(
                "--hash-bits {} must be between 1 and 24",
                self.hash_bits
            ));
        }
        if !(self.leaf_size >= 2 && self.leaf_size <= 256 && self.leaf_size.is_power_of_two()) {
            return bad(format!(
                "--leaf-size {} must be a power of two from 2 to 256",
                self.leaf_size
            ));
        }
        if !(4..=256).contains(&self.brick_size) {
            return bad(format!(
                "--brick-size {} must be between 4 and 256",
                self.brick_size
            ));
        }
        if self.producers == 0 {
            return bad("--producers must be at least 1".into());
        }
        Ok(())
    }
}
