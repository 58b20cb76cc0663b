//! `volcast info`: what a volume file holds.

use anyhow::Result;
use clap::Args;

use crate::args::VolumeArgs;

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// A volume file or builtin:NAME.
    pub input: String,
    #[command(flatten)]
    pub volume: VolumeArgs,
}

const BINS: usize = 16;

pub fn run(a: InfoArgs) -> Result<i32> {
    let loaded = a.volume.load(&a.input)?;
    let v = &loaded.volume;
    let [x, y, z] = v.dims();
    let [sx, sy, sz] = v.spacing();
    let [ox, oy, oz] = v.origin();
    let (lo, hi) = v.value_range();
    println!("file       {}", a.input);
    println!("format     {}", loaded.format);
    println!("dims       {x}x{y}x{z}");
    if loaded.stored_type.is_empty() || loaded.stored_type == v.voxel_type().name() {
        println!("type       {}", v.voxel_type().name());
    } else {
        println!(
            "type       {} (stored as {})",
            v.voxel_type().name(),
            loaded.stored_type
        );
    }
    for note in &loaded.notes {
        println!("note       {note}");
    }
    println!("spacing    {sx} {sy} {sz}");
    println!("origin     {ox} {oy} {oz}");
    let d = v.direction();
    let fmt = |c: volcast::math::Vec3| format!("({:.3} {:.3} {:.3})", c.x, c.y, c.z);
    println!(
        "direction  i→{} j→{} k→{}",
        fmt(d.cols[0]),
        fmt(d.cols[1]),
        fmt(d.cols[2])
    );
    if !loaded.orientation.is_empty() {
        println!("orientation {}", loaded.orientation);
    }
    println!("voxels     {}", v.voxel_count());
    println!("bytes      {}", v.size_bytes());
    println!("range      {lo} .. {hi}");
    let hist = histogram(v, BINS);
    let peak = hist.iter().copied().max().unwrap_or(1).max(1);
    println!("histogram  ({BINS} bins, bar length ~ log count)");
    let width = (hi - lo) / BINS as f64;
    for (i, &count) in hist.iter().enumerate() {
        let bar_len = if count == 0 {
            0
        } else {
            (1.0 + 39.0 * (count as f64).ln() / (peak as f64).ln().max(1e-9)).round() as usize
        };
        println!(
            "  {:>12.6} {:>12}  {}",
            lo + width * i as f64,
            count,
            "#".repeat(bar_len.min(40))
        );
    }
    Ok(0)
}

/// Counts of voxels in `bins` equal bins over the value range (non-finite values left out).
pub fn histogram(v: &volcast::Volume, bins: usize) -> Vec<u64> {
    let (lo, hi) = v.value_range();
    let scale = if hi > lo {
        bins as f64 / (hi - lo)
    } else {
        0.0
    };
    let mut h = vec![0u64; bins];
    // Row order (a bricked volume's aprons would count twice).
    let linear = v.to_linear();
    let data = linear.data();
    for i in 0..v.voxel_count() {
        let x = data.get(i);
        if x.is_finite() {
            let b = (((x - lo) * scale) as usize).min(bins - 1);
            h[b] += 1;
        }
    }
    h
}
