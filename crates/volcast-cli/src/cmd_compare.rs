//! `volcast compare A.png B.png`: how far apart two images are.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct CompareArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    /// Exit with 1 when the PSNR is below this many dB.
    #[arg(long, value_name = "DB")]
    pub min_psnr: Option<f64>,
}

pub fn run(a: CompareArgs) -> Result<i32> {
    let (wa, ha, pa) = volcast_io::read_png_rgba8(&a.a)?;
    let (wb, hb, pb) = volcast_io::read_png_rgba8(&a.b)?;
    if (wa, ha) != (wb, hb) {
        bail!(
            "{} is {wa}x{ha} but {} is {wb}x{hb}; images must be the same size",
            a.a.display(),
            a.b.display()
        );
    }
    let c = volcast::metrics::compare_rgba8(&pa, &pb, wa, ha);
    println!("psnr_db {:.3}", c.psnr_db);
    println!("ssim {:.5}", c.ssim);
    println!("max_channel_error {}", c.max_channel_error);
    if let Some(min) = a.min_psnr {
        if c.psnr_db < min {
            eprintln!("volcast: PSNR {:.2} dB is below {min} dB", c.psnr_db);
            return Ok(1);
        }
    }
    Ok(0)
}
