//! Benchmark protocols of volcast (DESIGN.md §5): the paper's Table 2 and Figures 9–11,
//! scaling in image and volume size, and the comparison with VTK's ray casters.
//!
//! Every protocol measures its variants interleaved in one run (A B C A B C …) so that
//! drift of a shared machine cancels, and reports medians and ratios. Timings belong
//! here, never in tests.

pub mod charts;
pub mod cli;
pub mod datasets;
pub mod measure;
pub mod paper;
pub mod peer_runs;
pub mod peers;
pub mod scale;
pub mod summary;
pub mod system;
pub mod views;
