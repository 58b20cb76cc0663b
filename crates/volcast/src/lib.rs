//! volcast core: volumes, cameras, transfer functions and the ray-casting engines.
//!
//! No file formats, no command line, no printing: those live in `volcast-io` and
//! `volcast-cli`. One entry point renders: [`Renderer::render`].

pub mod approx;
pub mod bricks;
pub mod camera;
pub mod classify;
pub mod composite;
pub mod engine;
pub mod error;
pub mod frame;
pub mod interp;
pub mod kernel;
pub mod math;
pub mod metrics;
pub mod octree;
pub mod options;
pub mod phantom;
pub mod pixel_rows;
pub mod presets;
pub mod producer;
pub mod ray;
pub mod refine;
pub mod render;
pub mod samples;
pub mod scene;
pub mod segments;
pub mod shading;
pub mod stats;
pub mod tiles;
pub mod transfer;
pub mod volume;

pub use camera::{Camera, Projection};
pub use error::VolcastError;
pub use frame::Frame;
pub use options::{EngineKind, RenderOptions};
pub use render::Renderer;
pub use samples::{ByteOwner, Sample, Samples};
pub use scene::{Mode, Scene};
pub use shading::Lighting;
pub use stats::Stats;
pub use transfer::TransferFunction;
pub use volume::{Volume, VoxelAddress, VoxelData, VoxelType};
