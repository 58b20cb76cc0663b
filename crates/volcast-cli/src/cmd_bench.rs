//! `volcast bench`: the benchmark protocols of the `volcast-bench` crate
//! (docs/performance.md).

pub use volcast_bench::cli::{run, BenchArgs};
