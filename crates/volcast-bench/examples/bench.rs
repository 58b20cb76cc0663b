//! The `volcast bench` subcommands without the rest of the CLI:
//! `cargo run --release -p volcast-bench --example bench -- paper --quick`.

use clap::Parser;

#[derive(Parser)]
#[command(name = "volcast bench")]
struct Cli {
    #[command(flatten)]
    args: volcast_bench::cli::BenchArgs,
}

fn main() {
    match volcast_bench::cli::run(Cli::parse().args) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("volcast bench: error: {e:#}");
            std::process::exit(2);
        }
    }
}
