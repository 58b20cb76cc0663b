//! `volcast`: render volumes from the command line.
//!
//! Each subcommand lives in its own `cmd_*.rs`; errors print one line and exit with 2.

mod animation;
mod args;
mod cmd_bench;
mod cmd_compare;
mod cmd_fetch;
mod cmd_info;
mod cmd_orbit;
mod cmd_render;
mod cmd_tf;
mod cmd_view;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "volcast",
    version,
    about = "A fast, exact volume ray caster for CT, MRI, microscopy and simulation data",
    after_help = "Run `volcast render` with no input to render a built-in phantom to volcast.png."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a volume to a PNG image.
    Render(Box<cmd_render::RenderArgs>),
    /// Describe a volume: dims, type, spacing, value range, histogram.
    Info(cmd_info::InfoArgs),
    /// Render a turntable: N views around the volume as PNGs and an animated PNG.
    Orbit(Box<cmd_orbit::OrbitArgs>),
    /// Transfer functions: list the presets, show one as JSON.
    Tf(cmd_tf::TfArgs),
    /// Compare two PNG images: PSNR, SSIM and the largest channel error.
    Compare(cmd_compare::CompareArgs),
    /// Interactive viewer in the browser: orbit, transfer-function editor, save PNG.
    View(Box<cmd_view::ViewArgs>),
    /// Download a dataset of the Open SciVis collection, verifying its checksum.
    Fetch(cmd_fetch::FetchArgs),
    /// Benchmarks: the paper's protocol, scaling, and the comparison with VTK.
    Bench(cmd_bench::BenchArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => cmd_render::run(*a),
        Command::Info(a) => cmd_info::run(a),
        Command::Orbit(a) => cmd_orbit::run(*a),
        Command::Tf(a) => cmd_tf::run(a),
        Command::Compare(a) => cmd_compare::run(a),
        Command::View(a) => cmd_view::run(*a),
        Command::Fetch(a) => cmd_fetch::run(a),
        Command::Bench(a) => cmd_bench::run(a),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("volcast: error: {e:#}");
            std::process::exit(2);
        }
    }
}
