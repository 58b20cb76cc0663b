//! PNG images: frames written as 8-bit sRGB over a background, atomically (a temporary
//! file in the same folder, renamed into place), so a failed write leaves nothing behind.

use std::io::{BufWriter, Write};
use std::path::Path;

use volcast::Frame;

use crate::IoError;

/// Writes `frame` to `path` (over `background`, or with alpha when `None`).
pub fn write_png(path: &Path, frame: &Frame, background: Option<[f32; 3]>) -> Result<(), IoError> {
    let rgba = frame.to_rgba8(background);
    write_rgba8(path, frame.width(), frame.height(), &rgba)
}

/// Writes 8-bit RGBA pixels to `path` atomically.
pub fn write_rgba8(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<(), IoError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let tmp = output_tempfile(dir, ".png.tmp").map_err(|e| IoError::os(path, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        let mut enc = png::Encoder::new(&mut w, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = enc
            .write_header()
            .map_err(|e| IoError::invalid(path, format!("cannot encode PNG: {e}")))?;
        writer
            .write_image_data(rgba)
            .map_err(|e| IoError::invalid(path, format!("cannot encode PNG: {e}")))?;
        writer
            .finish()
            .map_err(|e| IoError::invalid(path, format!("cannot encode PNG: {e}")))?;
        w.flush().map_err(|e| IoError::os(path, e))?;
    }
    tmp.persist(path).map_err(|e| IoError::os(path, e.error))?;
    Ok(())
}

/// A temporary file in `dir` that becomes an output by renaming. It is created with the
/// permissions any new file gets (`0o666` less the umask), not the owner-only ones of a
/// temporary, so the renamed image is as readable as one written directly.
pub fn output_tempfile(dir: &Path, suffix: &str) -> std::io::Result<tempfile::NamedTempFile> {
    let mut b = tempfile::Builder::new();
    b.prefix(".volcast-").suffix(suffix);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(dir)
}

/// Reads a PNG as 8-bit RGBA: (width, height, pixels).
pub fn read_png_rgba8(path: &Path) -> Result<(u32, u32, Vec<u8>), IoError> {
    let file = std::fs::File::open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            IoError::NotFound(path.to_path_buf())
        } else {
            IoError::os(path, e)
        }
    })?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(
        png::Transformations::normalize_to_color8() | png::Transformations::ALPHA,
    );
    let mut reader = dec
        .read_info()
        .map_err(|e| IoError::invalid(path, format!("not a readable PNG: {e}")))?;
    let (w, h) = (reader.info().width, reader.info().height);
    if (w as u64) * (h as u64) > (1 << 28) {
        return Err(IoError::invalid(
            path,
            format!("image {w}x{h} is too large"),
        ));
    }
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| IoError::invalid(path, format!("PNG data is damaged: {e}")))?;
    buf.truncate(info.buffer_size());
    let rgba = match info.color_type {
        png::ColorType::Rgba => buf,
        png::ColorType::GrayscaleAlpha => buf
            .chunks_exact(2)
            .flat_map(|c| [c[0], c[0], c[0], c[1]])
            .collect(),
        other => {
            return Err(IoError::invalid(
                path,
                format!("unsupported PNG colour type {other:?}"),
            ))
        }
    };
    Ok((w, h, rgba))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_pixels_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.png");
        let mut f = Frame::new(2, 1);
        f.set(1, 0, [0.5, 0.25, 0.0, 0.5]);
        write_png(&p, &f, Some([0.0, 0.0, 0.0])).unwrap();
        let (w, h, px) = read_png_rgba8(&p).unwrap();
        assert_eq!((w, h), (2, 1));
        assert_eq!(px, vec![0, 0, 0, 255, 128, 64, 0, 255]);
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[cfg(unix)]
    #[test]
    fn the_image_gets_the_permissions_of_any_new_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.png");
        write_png(&p, &Frame::new(1, 1), None).unwrap();
        // A file created the ordinary way gets 0o666 less the umask.
        let plain = dir.path().join("plain");
        std::fs::File::create(&plain).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&p), mode(&plain));
    }

    #[test]
    fn failed_write_leaves_nothing() {
        let p = Path::new("/nonexistent-dir-volcast/x.png");
        assert!(write_png(p, &Frame::new(1, 1), None).is_err());
    }
}
