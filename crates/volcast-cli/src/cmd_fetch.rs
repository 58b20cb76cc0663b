//! `volcast fetch NAME`: download a dataset of the Open SciVis collection into a cache
//! folder, verifying its size and sha512.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use volcast_io::fetch::{self, FetchOptions, Fetched};

#[derive(Args, Debug)]
pub struct FetchArgs {
    /// Dataset name (foot, engine, aneurism, bonsai, …); omit with --list.
    #[arg(required_unless_present = "list")]
    pub name: Option<String>,
    /// List the datasets volcast knows.
    #[arg(long)]
    pub list: bool,
    /// Cache folder (default: $VOLCAST_CACHE, else the user's cache folder).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Download from this folder URL instead of the collection's (a mirror).
    #[arg(long, value_name = "URL")]
    pub base_url: Option<String>,
    /// Re-check the sha512 of a file already in the cache.
    #[arg(long)]
    pub verify: bool,
}

pub fn run(a: FetchArgs) -> Result<i32> {
    if a.list {
        for d in fetch::DATASETS {
            println!("{:<12} {:>12} bytes  {}", d.name, d.size, d.description);
        }
        return Ok(0);
    }
    let name = a
        .name
        .as_deref()
        .expect("clap requires a name without --list");
    let cache = a.cache.clone().unwrap_or_else(fetch::default_cache_dir);
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{msg} {bar:40} {bytes}/{total_bytes}  {eta} left")
            .expect("valid template"),
    );
    bar.set_message(name.to_string());
    let mut progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let result = fetch::fetch(
        name,
        &cache,
        FetchOptions {
            base_url: a.base_url.clone(),
            progress: Some(&mut progress),
            verify_cached: a.verify,
        },
    );
    bar.finish_and_clear();
    match result? {
        Fetched::Cached(p) => println!("{} (already in the cache, size checked)", p.display()),
        Fetched::Downloaded { path, resumed_from } => {
            if resumed_from > 0 {
                println!(
                    "{} (resumed at byte {resumed_from}, sha512 verified)",
                    path.display()
                );
            } else {
                println!("{} (downloaded, sha512 verified)", path.display());
            }
        }
    }
    Ok(0)
}
