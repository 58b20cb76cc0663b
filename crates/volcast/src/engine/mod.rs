//! The rendering engines. All share the sample grid of [`crate::ray`] and the table of
//! [`crate::classify`]; they differ in how much work they skip and how they schedule it.

pub mod audit;
pub mod bins;
pub mod conventional;
pub mod coverage;
pub mod plan;
pub mod ray_cycles;
pub mod reference;
pub mod streaming;
pub mod tile_sink;
