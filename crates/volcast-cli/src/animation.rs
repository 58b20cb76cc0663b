//! Animated PNG (APNG) output for turntables: every frame full size, looping forever.

use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};

/// Writes `frames` (8-bit RGBA, all `width × height`) as a looping APNG at `fps`,
/// through a temporary file renamed into place.
pub fn write_apng(
    path: &Path,
    width: u32,
    height: u32,
    frames: &[Vec<u8>],
    fps: u16,
) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let tmp = volcast_io::png_out::output_tempfile(dir, ".apng.tmp")
        .with_context(|| format!("{}: cannot create a file beside it", path.display()))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        let mut enc = png::Encoder::new(&mut w, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_animated(frames.len() as u32, 0)?;
        enc.set_frame_delay(1, fps.max(1))?;
        let mut writer = enc.write_header()?;
        for f in frames {
            writer.write_image_data(f)?;
        }
        writer.finish()?;
        w.flush()?;
    }
    tmp.persist(path)
        .map_err(|e| e.error)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}
